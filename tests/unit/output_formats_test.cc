// NMEA writer (drivers/nmea) and satellite CSV log (tools/lib) output formats.
#include "drivers/nmea/nmea_writer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <sstream>
#include <string>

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

}  // namespace
}  // namespace canyon
