// NMEA writer (drivers/nmea) and satellite CSV log (tools/lib) output formats.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/geo/geoid.h"
#include "daemon/runtime/output.h"
#include "drivers/nmea/nmea_writer.h"
#include "tools/lib/sat_log.h"

namespace canyon {
namespace {

// 12:35:19 UTC on Sunday 2019-04-28 is 12:35:37 GPST (18 leap seconds): week 2051, TOW 45337.
const GnssTime kT = GnssTime::from_week_tow(2051, 45337.0);

SatReport sat(Constellation c, int prn, bool used, double residual_m = 0.0) {
  SatReport r;
  r.sat = SatId{c, static_cast<std::uint8_t>(prn)};
  r.used = used;
  r.residual_m = residual_m;
  r.reason = used ? SatReason::kUsed : SatReason::kLowElevation;
  return r;
}

// The classic NMEA example position 48 deg 07.038' N, 11 deg 31.000' E, 545.4 m; ECEF from the
// WGS84 closed form with /usr/bin/python3: (4180483.8859, 851795.5236, 4725999.7687).
PositionSolution munich() {
  PositionSolution s;
  s.t = kT;
  s.status = SolutionStatus::kOk;
  s.ecef_m = Eigen::Vector3d(4180483.8859, 851795.5236, 4725999.7687);
  s.n_used = 8;
  s.hdop = 0.9;
  s.pdop = 1.8;
  s.vdop = 1.5;
  for (int prn = 1; prn <= 8; ++prn) s.sats.push_back(sat(Constellation::kGps, prn, true));
  return s;
}

// At lat = lon = 0 the ENU axes are ECEF +y, +z, +x: covariances and velocities by hand.
PositionSolution at_origin() {
  PositionSolution s = munich();
  s.ecef_m = Eigen::Vector3d(6378137.0, 0.0, 0.0);
  return s;
}

TEST(Nmea, ChecksumOfTheTextbookSentence) {
  // "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47" (NMEA reference example).
  EXPECT_EQ(nmea_checksum("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"), "47");
  EXPECT_EQ(nmea_sentence("AB"), "$AB*03\r\n");
}

// Expected sentences below, checksums included, were computed independently with
// /usr/bin/python3 (XOR of the characters between '$' and '*').
TEST(Nmea, Gga) {
  EXPECT_EQ(format_gga(munich(), {}),
            "$GPGGA,123519.00,4807.0380000,N,01131.0000000,E,1,08,0.9,545.400,M,0.000,M,,*52\r\n");
  NmeaOptions geoid;
  geoid.geoid_separation_m = 46.9;
  EXPECT_NE(format_gga(munich(), geoid).find(",498.500,M,46.900,M,"), std::string::npos);
  PositionSolution bad = munich();
  bad.status = SolutionStatus::kTooFewSignals;
  EXPECT_EQ(format_gga(bad, {}), "$GPGGA,123519.00,,,,,0,00,,,M,,M,,*45\r\n");
}

TEST(Nmea, RmcWithVelocity) {
  PositionSolution s = at_origin();
  s.has_velocity = true;
  s.vel_ecef_m_s = Eigen::Vector3d(0.0, 10.0 * 1852.0 / 3600.0, 0.0);  // 10 knots due east
  EXPECT_EQ(format_rmc(s, {}),
            "$GPRMC,123519.00,A,0000.0000000,N,00000.0000000,E,10.000,90.00,280419,,,A*6D\r\n");
  s.has_velocity = false;
  EXPECT_NE(format_rmc(s, {}).find(",E,,,280419,"), std::string::npos);
}

TEST(Nmea, GsaPerConstellation) {
  PositionSolution s = munich();
  s.sats = {sat(Constellation::kGps, 5, true), sat(Constellation::kBeidou, 14, true),
            sat(Constellation::kGps, 1, true), sat(Constellation::kGlonass, 7, true),
            sat(Constellation::kGps, 10, false)};
  EXPECT_EQ(format_gsa(s),
            "$GNGSA,A,3,01,05,,,,,,,,,,,1.8,0.9,1.5,1*31\r\n"
            "$GNGSA,A,3,71,,,,,,,,,,,,1.8,0.9,1.5,2*30\r\n"
            "$GNGSA,A,3,14,,,,,,,,,,,,1.8,0.9,1.5,4*35\r\n");
  EXPECT_EQ(nmea_talker(s), "GN");
}

TEST(Nmea, GstFromCovariance) {
  PositionSolution s = at_origin();
  // ENU variances e 4, n 1, u 9 -> ECEF diag (x = u, y = e, z = n).
  s.cov_ecef_m2 = Eigen::Vector3d(9.0, 4.0, 1.0).asDiagonal();
  s.sats = {sat(Constellation::kGps, 1, true, 3.0), sat(Constellation::kGps, 2, true, 4.0),
            sat(Constellation::kGps, 3, false, 100.0)};
  // RMS of used residuals sqrt((9 + 16) / 2) = 3.536; ellipse 2 x 1 with its major axis east.
  EXPECT_EQ(format_gst(s), "$GPGST,123519.00,3.536,2.000,1.000,90.0,1.000,2.000,3.000*63\r\n");
  // c_ee = c_nn = 2, c_en = 1: eigenvalues 3 and 1, major axis at 45 deg (north-east).
  s.cov_ecef_m2 << 1.0, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0, 1.0, 2.0;
  const std::string gst = format_gst(s);
  EXPECT_NE(gst.find(",1.732,1.000,45.0,1.414,1.414,1.000*"), std::string::npos) << gst;
}

TEST(Nmea, TimeRoundsToCentisecondsWithCarry) {
  PositionSolution s = munich();
  s.t = kT.plus_s(-0.004);  // 12:35:18.996 UTC prints as 12:35:19.00
  EXPECT_EQ(format_gga(s, {}).substr(0, 17), "$GPGGA,123519.00,");
  s.t = kT.plus_s(0.456);
  EXPECT_EQ(format_gga(s, {}).substr(0, 17), "$GPGGA,123519.46,");
}

TEST(SatLog, HeaderRowsAndExtraColumns) {
  PositionSolution e = munich();
  SatReport a = sat(Constellation::kGps, 5, true, -1.23456);
  a.el_rad = 0.5;  // 28.6479 deg
  a.az_rad = 3.14159265358979323846;
  a.cn0_dbhz = 42.0;
  a.weight = 0.25;
  SatReport b = sat(Constellation::kBeidou, 14, false, std::numeric_limits<double>::quiet_NaN());
  e.sats = {a, b};
  std::ostringstream out;
  std::vector<SatLogColumn> cols = default_sat_log_columns();
  cols.push_back({"nlos_prob", [](GnssTime, const PositionSolution&, const SatReport& s) {
                    return std::string(s.used ? "0.1" : "0.9");
                  }});
  SatLogWriter w(out, cols);
  w.write(kT, e);
  EXPECT_EQ(w.rows_written(), 2u);
  EXPECT_EQ(out.str(),
            "week,tow,sat,el_deg,az_deg,cn0_dbhz,residual_m,weight,used,reason,nlos_prob\n"
            "2051,45337.000,G05,28.65,180.00,42.0,-1.235,0.25,1,used,0.1\n"
            "2051,45337.000,C14,0.00,0.00,0.0,,0,0,low_elevation,0.9\n");
  std::ostringstream plain;
  SatLogWriter p(plain);
  EXPECT_EQ(plain.str(), "week,tow,sat,el_deg,az_deg,cn0_dbhz,residual_m,weight,used,reason\n");
  EXPECT_EQ(sat_log_header(), plain.str());
  // The time columns come from the given epoch tag, not from the (possibly failed) solution.
  PositionSolution failed;
  failed.sats = {a};
  EXPECT_EQ(format_sat_log_rows(GnssTime::from_week_tow(2051, 1.5), failed),
            "2051,1.500,G05,28.65,180.00,42.0,-1.235,0.25,1,used\n");
}

TEST(Nmea, EpochBundle) {
  const std::string all = format_nmea_epoch(munich());
  EXPECT_EQ(all.find("$GPGGA"), 0u);
  EXPECT_NE(all.find("\r\n$GPRMC"), std::string::npos);
  EXPECT_NE(all.find("\r\n$GPGSA"), std::string::npos);
  EXPECT_NE(all.find("\r\n$GPGST"), std::string::npos);
}

// ---- the 82-character limit on adversarial solutions ----

// Sentences of a text, each with its CRLF.
std::vector<std::string> sentences_of(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = text.find("\r\n", start);
    if (end == std::string::npos) {
      out.push_back(text.substr(start));  // no CRLF: fails the checks below
      break;
    }
    out.push_back(text.substr(start, end + 2 - start));
    start = end + 2;
  }
  return out;
}

// What NMEA 0183 requires of a sentence, checked without the writer's helpers: '$', printable
// ASCII, "*hh" with the XOR of the body, CRLF, at most 82 characters in all.
std::string sentence_problem(const std::string& s) {
  if (s.size() > 82) return "longer than 82 characters (" + std::to_string(s.size()) + ")";
  if (s.size() < 6 || s[0] != '$' || s.compare(s.size() - 2, 2, "\r\n") != 0) return "framing";
  const std::size_t star = s.size() - 5;
  if (s[star] != '*') return "no checksum";
  unsigned sum = 0;
  for (std::size_t i = 1; i < star; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c > 0x7e || c == '$' || c == '*') return "bad character";
    sum ^= c;
  }
  char hex[3];
  std::snprintf(hex, sizeof(hex), "%02X", sum);
  if (s.compare(star + 1, 2, hex) != 0) return "checksum";
  std::string lower = s;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower.find("nan") != std::string::npos || lower.find("inf") != std::string::npos) {
    return "non-finite number";
  }
  return "";
}

std::vector<std::string> fields_of(const std::string& sentence) {
  std::vector<std::string> f;
  std::stringstream ss(sentence.substr(1, sentence.find('*') - 1));
  for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
  if (!sentence.empty() && sentence[sentence.find('*') - 1] == ',') f.push_back("");
  return f;
}

PositionSolution at_llh(double lat_deg, double lon_deg, double h_m) {
  PositionSolution s = munich();
  s.ecef_m = geo::llh_to_ecef(Eigen::Vector3d(lat_deg * M_PI / 180.0, lon_deg * M_PI / 180.0, h_m));
  return s;
}

// Every combination of hostile DOPs, heights, positions, satellite sets, velocities and
// covariances the estimator could hand over (diverged, held or broken solutions).
std::vector<PositionSolution> adversarial_solutions() {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> dops = {0.0,        -1.0,       0.04,  9.96, 99.94, 99.96,
                                    17037501.9, 77702375.9, 1e308, kInf, kNan};
  const std::vector<double> heights = {-1e7, -99999.5, -430.123, 0.0,  8848.8765,
                                       1e5,  999999.4, 1e7,      1e12, -6.3e6};
  const std::vector<std::pair<double, double>> places = {{22.30, 114.18},
                                                         {-89.999999, -179.999999},
                                                         {89.9999999, 179.9999999},
                                                         {-33.9, -70.7},
                                                         {0, 0}};
  std::vector<PositionSolution> out;
  int k = 0;
  for (const auto& [lat, lon] : places) {
    for (double h : heights) {
      for (double dop : dops) {
        PositionSolution s = at_llh(lat, lon, h);
        s.hdop = dop;
        s.pdop = dops[(k + 3) % dops.size()];
        s.vdop = dops[(k + 7) % dops.size()];
        s.n_used = std::array<int, 5>{-5, 0, 12, 99, 150}[k % 5];
        s.sats.clear();
        if (k % 3 != 0) {
          // Many satellites of every system (12 per GSA): 3-digit GLONASS/SBAS numbers.
          for (int prn = 1; prn <= 40; ++prn) s.sats.push_back(sat(Constellation::kGps, prn, true));
          for (int prn = 200; prn <= 255; ++prn) {
            s.sats.push_back(sat(Constellation::kGlonass, prn, true, 1e9));
            s.sats.push_back(sat(Constellation::kSbas, prn, true, -1e9));
          }
          for (int prn = 1; prn <= 63; ++prn) {
            s.sats.push_back(sat(Constellation::kBeidou, prn, true, kNan));
          }
          s.sats.push_back(sat(Constellation::kQzss, 199, true, 1e308));
        }
        s.has_velocity = true;
        s.vel_ecef_m_s =
            Eigen::Vector3d::Constant(std::array<double, 4>{1e9, -3e8, kNan, 0.0}[k % 4]);
        const double var = std::array<double, 5>{1e14, -1.0, kNan, kInf, 4e-6}[k % 5];
        s.cov_ecef_m2 = Eigen::Matrix3d::Identity() * var;
        s.cov_ecef_m2(0, 1) = s.cov_ecef_m2(1, 0) = var * 0.9;
        out.push_back(s);
        ++k;
      }
    }
  }
  // Positions that are not on the Earth at all: the centre, far away, non-finite.
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e12, 1e12, 1e12),
                                   Eigen::Vector3d(1e300, -1e300, 1e300),
                                   Eigen::Vector3d(kNan, 0, 0), Eigen::Vector3d(kInf, 1, 1)}) {
    PositionSolution s = munich();
    s.ecef_m = p;
    out.push_back(s);
  }
  return out;
}

TEST(Nmea, EverySentenceWithin82CharactersOnAdversarialSolutions) {
  // A geoid whose N runs to the extremes (-999.5 and 5000 m, beyond any real one), and none.
  const std::vector<float> wild = {-999.5F, 5000.0F, -999.5F, 5000.0F, 3.25F,   -7.75F,
                                   3.25F,   -7.75F,  5000.0F, -999.5F, 5000.0F, -999.5F};
  const geo::GeoidGrid wild_grid{-90.0, -180.0, 90.0, 90.0, 3, 4, wild};
  ASSERT_TRUE(wild_grid.valid());
  std::size_t longest = 0, n = 0;
  for (const PositionSolution& s : adversarial_solutions()) {
    for (int variant = 0; variant < 3; ++variant) {
      NmeaOptions o;
      o.fix_quality = variant == 0 ? 4 : 1;
      if (variant == 1) o.geoid = &wild_grid;
      if (variant == 2) o.geoid_separation_m = -1e9;
      for (const std::string& line : sentences_of(format_nmea_epoch(s, o))) {
        longest = std::max(longest, line.size());
        ++n;
        EXPECT_EQ(sentence_problem(line), "") << line;
      }
    }
  }
  // canyond's own framing (daemon/runtime/output.h): fixes, holds, predictions and every
  // no-solution reason with its $PCNYN sentence, half of them with the extreme geoid.
  const std::vector<PositionSolution> hostile = adversarial_solutions();
  for (std::size_t i = 0; i < hostile.size(); ++i) {
    runtime::PublishedSolution p;
    p.solution = hostile[i];
    p.solution.t = GnssTime::from_week_tow(9999, 604799.999);
    p.kind = static_cast<runtime::OutputKind>(i % 4);
    p.predicted = p.kind == runtime::OutputKind::kHold || p.kind == runtime::OutputKind::kPredicted;
    p.reason = static_cast<runtime::NoFixReason>(i % 6);
    p.stage_status = static_cast<SolutionStatus>(i % 5);
    for (const std::string& line :
         sentences_of(runtime::format_nmea_output(p, i % 2 == 0 ? &wild_grid : nullptr))) {
      longest = std::max(longest, line.size());
      ++n;
      EXPECT_EQ(sentence_problem(line), "") << line;
    }
  }
  std::printf("%zu sentences, longest %zu characters\n", n, longest);
  EXPECT_LE(longest, kNmeaMaxSentenceChars);
}

TEST(Nmea, HugeDopsAreClampedTo99Point9) {
  PositionSolution s = munich();
  s.hdop = 17037501.9;  // the GGA
  s.pdop = 77702375.9;  // the hold-epoch GSA
  s.vdop = 99.96;       // would round to 100.0
  const std::vector<std::string> gga = fields_of(format_gga(s, {}));
  ASSERT_GE(gga.size(), 9u);
  EXPECT_EQ(gga[8], "99.9");
  const std::vector<std::string> gsa = fields_of(format_gsa(s));
  ASSERT_EQ(gsa.size(), 18u);
  EXPECT_EQ(gsa[15], "99.9");  // PDOP
  EXPECT_EQ(gsa[16], "99.9");  // HDOP
  EXPECT_EQ(gsa[17], "99.9");  // VDOP
  s.hdop = -2.0;
  s.n_used = -3;
  const std::vector<std::string> neg = fields_of(format_gga(s, {}));
  EXPECT_EQ(neg[7], "00");
  EXPECT_EQ(neg[8], "");
}

TEST(Nmea, GgaAltitudeIsAboveTheGeoidAndAddsBackToTheEllipsoidalHeight) {
  // A constant geoid: N = 30.2504 everywhere (2 x 2 nodes spanning the globe).
  const std::vector<float> flat = {30.2504F, 30.2504F, 30.2504F, 30.2504F};
  const geo::GeoidGrid g{-90.0, -180.0, 180.0, 180.0, 2, 2, flat};
  ASSERT_TRUE(g.valid());
  const double n = static_cast<double>(30.2504F);
  NmeaOptions o;
  o.geoid = &g;
  for (const double h : {-420.0, 0.0, 12.3456, 545.4, 8848.8765, 99999.0}) {
    const PositionSolution s = at_llh(22.3, 114.18, h);
    const std::string gga = format_gga(s, o);
    ASSERT_EQ(sentence_problem(gga), "") << gga;
    const std::vector<std::string> f = fields_of(gga);
    ASSERT_EQ(f.size(), 15u) << gga;
    const std::size_t decimals = f[9].size() - f[9].find('.') - 1;
    const double alt = std::stod(f[9]), sep = std::stod(f[11]);
    // The separation is N at the printed resolution; the altitude is h - that separation.
    EXPECT_NEAR(sep, n, 0.5 * std::pow(10.0, -static_cast<double>(decimals)) + 1e-9) << gga;
    EXPECT_NEAR(alt + sep, h, 0.5 * std::pow(10.0, -static_cast<double>(decimals)) + 1e-6) << gga;
    EXPECT_EQ(f[10], "M");
    EXPECT_EQ(f[12], "M");
    if (h == 545.4) {
      EXPECT_EQ(f[9] + "," + f[11], "515.150,30.250") << gga;
    }
  }
  // Without a model: the ellipsoidal height and a separation of 0, as before.
  EXPECT_NE(format_gga(munich(), {}).find(",545.400,M,0.000,M,"), std::string::npos);
}

}  // namespace
}  // namespace canyon
