// NMEA-0183 sentence formatting (GGA, RMC, GSA, GST) from PositionSolution.
#include "drivers/nmea/nmea_writer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <vector>

#include "core/geo/geodesy.h"

namespace canyon {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadToDeg = 180.0 / kPi;
constexpr double kMetresPerSecondPerKnot = 1852.0 / 3600.0;

// UTC calendar of the solution time rounded to 10 ms (the resolution NMEA time carries). The
// leap-second offset is a whole number of seconds, so rounding in GPST is rounding in UTC.
CalendarTime utc_calendar(GnssTime t) {
  const std::int64_t unit = kNsPerSecond / 100;
  const std::int64_t rounded = ((t.ns + unit / 2) / unit) * unit;
  return to_calendar(GnssTime::from_ns(rounded), TimeSystem::kUtc);
}

std::string hhmmss(const CalendarTime& c) {
  char buf[32];
  // The second carries its 10 ms fraction; print it through integer centiseconds so 59.995 can
  // never print as "60.00".
  const long cs = std::lround(c.second * 100.0);
  std::snprintf(buf, sizeof(buf), "%02d%02d%02ld.%02ld", c.hour, c.minute, cs / 100, cs % 100);
  return buf;
}

// "ddmm.mmmmmmm" / "dddmm.mmmmmmm" with the carry of 59.99999999 minutes done in integers.
std::string nmea_angle(double deg, int deg_digits) {
  const long long total = std::llround(std::fabs(deg) * 60.0 * 1e7);  // 1e-7 minutes
  const long long d = total / (60LL * 10'000'000LL);
  const long long rem = total - d * 60LL * 10'000'000LL;
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%0*lld%02lld.%07lld", deg_digits, d, rem / 10'000'000LL,
                rem % 10'000'000LL);
  return buf;
}

const char* talker_of(Constellation c) {
  switch (c) {
    case Constellation::kGps:
      return "GP";
    case Constellation::kGlonass:
      return "GL";
    case Constellation::kGalileo:
      return "GA";
    case Constellation::kBeidou:
      return "GB";
    case Constellation::kQzss:
      return "GQ";
    case Constellation::kIrnss:
      return "GI";
    case Constellation::kSbas:
      return "GP";  // SBAS ranging is reported with GPS
  }
  return "GN";
}

// NMEA 4.10 GSA system id.
int system_id(Constellation c) {
  switch (c) {
    case Constellation::kGps:
    case Constellation::kSbas:  // SBAS ranging goes with GPS
      return 1;
    case Constellation::kGlonass:
      return 2;
    case Constellation::kGalileo:
      return 3;
    case Constellation::kBeidou:
      return 4;
    case Constellation::kQzss:
      return 5;
    case Constellation::kIrnss:
      return 6;
  }
  return 0;
}

// Satellite numbers as NMEA numbers them: SBAS 33-64 (PRN - 87), GLONASS 65-96 (slot + 64).
int nmea_sat_number(SatId s) {
  switch (s.sys) {
    case Constellation::kSbas:
      return s.prn + 100 - 87;
    case Constellation::kGlonass:
      return s.prn + 64;
    default:
      return s.prn;
  }
}

std::vector<Constellation> used_constellations(const PositionSolution& sol) {
  std::vector<Constellation> out;
  for (const SatReport& r : sol.sats) {
    if (!r.used) continue;
    // SBAS goes with GPS: they share the GPS talker and system id.
    const Constellation c = r.sat.sys == Constellation::kSbas ? Constellation::kGps : r.sat.sys;
    if (std::find(out.begin(), out.end(), c) == out.end()) out.push_back(c);
  }
  std::sort(out.begin(), out.end());
  return out;
}

Eigen::Vector3d llh_deg(const PositionSolution& sol) {
  Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
  llh.x() *= kRadToDeg;
  llh.y() *= kRadToDeg;
  return llh;
}

// DOPs are x.x with at most two integer digits: 99.9 is the conventional "huge / unknown"
// (receivers send it for a geometry they cannot use); clamped before rounding so that 99.96
// cannot print as 100.0.
std::string dop_field(double dop) {
  if (!(dop > 0.0) || !std::isfinite(dop)) return "";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f", std::min(dop, 99.9));
  return buf;
}

// Lengths in metres (GST sigmas and RMS) as %.3f with at most four integer digits.
constexpr double kMaxMetresField = 9999.999;
std::string metres_field(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3f", std::clamp(v, 0.0, kMaxMetresField));
  return buf;
}

// GGA altitude and geoid separation ranges (NMEA gives no width; these bound the sentence).
constexpr double kMinAltitudeM = -99999.0;
constexpr double kMaxAltitudeM = 999999.0;
constexpr double kMaxSeparationM = 999.0;

}  // namespace

std::string nmea_checksum(std::string_view body) {
  unsigned char sum = 0;
  for (char c : body) sum ^= static_cast<unsigned char>(c);
  char buf[4];
  std::snprintf(buf, sizeof(buf), "%02X", sum);
  return buf;
}

std::string nmea_sentence(std::string_view body) {
  std::string out = "$";
  out.append(body);
  out += '*';
  out += nmea_checksum(body);
  out += "\r\n";
  return out;
}

std::string nmea_talker(const PositionSolution& sol) {
  const std::vector<Constellation> c = used_constellations(sol);
  if (c.size() == 1) return talker_of(c.front());
  return "GN";
}

std::string format_gga(const PositionSolution& sol, const NmeaOptions& options) {
  const std::string talker = nmea_talker(sol);
  const std::string time = hhmmss(utc_calendar(sol.t));
  const Eigen::Vector3d llh =
      sol.status == SolutionStatus::kOk
          ? llh_deg(sol)
          : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  if (!llh.allFinite()) {
    return nmea_sentence(talker + "GGA," + time + ",,,,,0,00,,,M,,M,,");
  }
  double separation_m = options.geoid_separation_m;
  if (options.geoid != nullptr) {
    const double n = geo::geoid_undulation_m(*options.geoid, llh.x(), llh.y());
    if (std::isfinite(n)) separation_m = n;
  }
  if (!std::isfinite(separation_m)) separation_m = 0.0;
  separation_m = std::clamp(separation_m, -kMaxSeparationM, kMaxSeparationM);
  char head[160];
  std::snprintf(head, sizeof(head), "%sGGA,%s,%s,%c,%s,%c,%d,%02d,%s,", talker.c_str(),
                time.c_str(), nmea_angle(llh.x(), 2).c_str(), llh.x() >= 0 ? 'N' : 'S',
                nmea_angle(llh.y(), 3).c_str(), llh.y() >= 0 ? 'E' : 'W', options.fix_quality,
                std::clamp(sol.n_used, 0, 99), dop_field(sol.hdop).c_str());
  // '$' + head + altitude + ",M," + separation + ",M,," + "*hh\r\n".
  const std::size_t fixed = 1 + std::strlen(head) + 3 + 4 + 5;
  char altitude[32];
  char separation[32];
  // Millimetres when they fit, else fewer decimals for both. The separation is rounded first
  // and the altitude taken against the rounded value, so altitude + separation reproduces the
  // ellipsoidal height at the printed resolution. (0.0 is added to turn -0 into 0.)
  for (int decimals = 3; decimals >= 0; --decimals) {
    const double scale = std::pow(10.0, decimals);
    const double sep = std::round(separation_m * scale) / scale + 0.0;
    const double alt = std::clamp(llh.z() - sep, kMinAltitudeM, kMaxAltitudeM) + 0.0;
    std::snprintf(altitude, sizeof(altitude), "%.*f", decimals, alt);
    std::snprintf(separation, sizeof(separation), "%.*f", decimals, sep);
    if (fixed + std::strlen(altitude) + std::strlen(separation) <= kNmeaMaxSentenceChars) break;
  }
  return nmea_sentence(std::string(head) + altitude + ",M," + separation + ",M,,");
}

std::string format_rmc(const PositionSolution& sol, const NmeaOptions& options) {
  const std::string talker = nmea_talker(sol);
  const CalendarTime cal = utc_calendar(sol.t);
  char date[16];
  std::snprintf(date, sizeof(date), "%02d%02d%02d", cal.day, cal.month, cal.year % 100);
  if (sol.status != SolutionStatus::kOk) {
    return nmea_sentence(talker + "RMC," + hhmmss(cal) + ",V,,,,,,," + date + ",,,N");
  }
  const Eigen::Vector3d llh = llh_deg(sol);
  if (!llh.allFinite()) {
    return nmea_sentence(talker + "RMC," + hhmmss(cal) + ",V,,,,,,," + date + ",,,N");
  }
  std::string speed, course;
  if (sol.has_velocity) {
    const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x() / kRadToDeg, llh.y() / kRadToDeg);
    const Eigen::Vector3d v = r * sol.vel_ecef_m_s;
    if (v.allFinite()) {
      char b[32];
      // At most 9999.999 kn (5 km/s): a larger figure is a broken velocity, not a vehicle.
      std::snprintf(b, sizeof(b), "%.3f",
                    std::min(std::hypot(v.x(), v.y()) / kMetresPerSecondPerKnot, 9999.999));
      speed = b;
      double dir = std::atan2(v.x(), v.y()) * kRadToDeg;
      if (dir < 0.0) dir += 360.0;
      if (std::round(dir * 100.0) >= 36000.0) dir = 0.0;  // 359.996 prints as 0.00, not 360.00
      std::snprintf(b, sizeof(b), "%.2f", dir);
      course = b;
    }
  }
  // NMEA 2.3 mode indicator from the GGA quality.
  char mode = 'A';
  switch (options.fix_quality) {
    case 0:
      mode = 'N';
      break;
    case 2:
      mode = 'D';
      break;
    case 4:
      mode = 'R';
      break;
    case 5:
      mode = 'F';
      break;
    case 6:
      mode = 'E';
      break;
    default:
      mode = 'A';
  }
  char buf[256];
  std::snprintf(buf, sizeof(buf), "%sRMC,%s,A,%s,%c,%s,%c,%s,%s,%s,,,%c", talker.c_str(),
                hhmmss(cal).c_str(), nmea_angle(llh.x(), 2).c_str(), llh.x() >= 0 ? 'N' : 'S',
                nmea_angle(llh.y(), 3).c_str(), llh.y() >= 0 ? 'E' : 'W', speed.c_str(),
                course.c_str(), date, mode);
  return nmea_sentence(buf);
}

std::string format_gsa(const PositionSolution& sol) {
  const std::vector<Constellation> systems = used_constellations(sol);
  const bool multi = systems.size() > 1;
  const int fix = sol.status == SolutionStatus::kOk ? 3 : 1;
  std::string out;
  const auto emit = [&](const std::string& talker, const std::vector<int>& sats, int sys_id) {
    std::string body = talker + "GSA,A," + std::to_string(fix);
    char b[16];
    for (int i = 0; i < 12; ++i) {
      body += ',';
      if (i < static_cast<int>(sats.size())) {
        std::snprintf(b, sizeof(b), "%02d", sats[static_cast<std::size_t>(i)]);
        body += b;
      }
    }
    for (double dop : {sol.pdop, sol.hdop, sol.vdop}) {
      body += ',';
      body += dop_field(dop);
    }
    if (sys_id > 0) {
      body += ',';
      body += std::to_string(sys_id);
    }
    out += nmea_sentence(body);
  };
  if (systems.empty()) {
    emit(nmea_talker(sol), {}, 0);
    return out;
  }
  for (Constellation c : systems) {
    std::vector<int> sats;
    for (const SatReport& r : sol.sats) {
      const Constellation rc = r.sat.sys == Constellation::kSbas ? Constellation::kGps : r.sat.sys;
      // Three digits at most (QZSS 193..202): twelve of them keep the sentence within 82.
      const int number = nmea_sat_number(r.sat);
      if (r.used && rc == c && number >= 1 && number <= 999) sats.push_back(number);
    }
    std::sort(sats.begin(), sats.end());
    for (std::size_t i = 0; i < sats.size(); i += 12) {
      const std::vector<int> chunk(sats.begin() + static_cast<long>(i),
                                   sats.begin() + static_cast<long>(std::min(i + 12, sats.size())));
      emit(multi ? "GN" : talker_of(c), chunk, multi ? system_id(c) : 0);
    }
  }
  return out;
}

std::string format_gst(const PositionSolution& sol) {
  const std::string talker = nmea_talker(sol);
  const std::string time = hhmmss(utc_calendar(sol.t));
  if (sol.status != SolutionStatus::kOk) {
    return nmea_sentence(talker + "GST," + time + ",,,,,,,");
  }
  double sum_sq = 0.0;
  int n = 0;
  for (const SatReport& r : sol.sats) {
    if (r.used && std::isfinite(r.residual_m)) {
      sum_sq += r.residual_m * r.residual_m;
      ++n;
    }
  }
  std::string rms;
  if (n > 0) rms = metres_field(std::sqrt(sum_sq / n));
  // The ECEF covariance rotated to ENU at the fix (the same rotation the .pos writer uses).
  const Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  const Eigen::Matrix3d c = r * sol.cov_ecef_m2 * r.transpose();
  const double ee = c(0, 0), nn = c(1, 1), en = c(0, 1);
  // Eigenvalues of the horizontal 2x2 block, and the major axis direction measured from north
  // towards east: theta = atan2(2 c_en, c_nn - c_ee) / 2.
  const double mean = 0.5 * (ee + nn);
  const double radius = std::sqrt(0.25 * (nn - ee) * (nn - ee) + en * en);
  double orient_deg = 0.5 * std::atan2(2.0 * en, nn - ee) * kRadToDeg;
  if (orient_deg < 0.0) orient_deg += 180.0;
  if (!std::isfinite(orient_deg)) orient_deg = 0.0;
  char orient[16];
  std::snprintf(orient, sizeof(orient), "%.1f", orient_deg);
  // A NaN covariance has no sigma: the field stays empty rather than printing "nan".
  const auto sigma = [](double variance) {
    return std::isfinite(variance) ? metres_field(std::sqrt(std::max(0.0, variance)))
                                   : std::string();
  };
  const std::string body = talker + "GST," + time + "," + rms + "," + sigma(mean + radius) + "," +
                           sigma(mean - radius) + "," + orient + "," + sigma(nn) + "," + sigma(ee) +
                           "," + sigma(c(2, 2));
  return nmea_sentence(body);
}

std::string format_nmea_epoch(const PositionSolution& sol, const NmeaOptions& options) {
  return format_gga(sol, options) + format_rmc(sol, options) + format_gsa(sol) + format_gst(sol);
}

}  // namespace canyon
