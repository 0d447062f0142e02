// RINEX 2/3 navigation reader: GPS/QZSS/Galileo/BeiDou/IRNSS Keplerian and GLONASS records.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <utility>

#include "core/gnss/rinex.h"
#include "core/gnss/rinex_text.h"

namespace canyon {

using rinex_text::column;
using rinex_text::excerpt;
using rinex_text::Field;
using rinex_text::has_label;
using rinex_text::is_blank;
using rinex_text::LineCursor;
using rinex_text::parse_int;
using rinex_text::parse_real;
using rinex_text::trim;
using rinex_text::where;

namespace {

constexpr int kMaxRecordLines = 10;

struct NavHeader {
  double version = 0.0;
  char system = 'G';  // G R E C J S I, or M for mixed (RINEX 3)
  bool gps_alpha = false, gps_beta = false, bds_alpha = false, bds_beta = false;
  bool qzs_alpha = false, qzs_beta = false;
};

// The system of a RINEX 2 nav file: the type letter, the system named in the type text
// ("N: QZSS NAV DATA"), else the file name's extension letter (.yyq, .yyb, ...).
char v2_system(char type, std::string_view type_text, std::string_view file_name) {
  switch (type) {
    case 'G':
      return 'R';
    case 'H':
      return 'S';
    case 'E':
    case 'L':
      return 'E';
    case 'C':
    case 'B':
      return 'C';
    case 'J':
    case 'Q':
      return 'J';
    default:
      break;
  }
  for (const auto& [name, letter] : {std::pair<std::string_view, char>{"GLONASS", 'R'},
                                     {"GALILEO", 'E'},
                                     {"Galileo", 'E'},
                                     {"BEIDOU", 'C'},
                                     {"BDS", 'C'},
                                     {"QZSS", 'J'},
                                     {"IRNSS", 'I'}}) {
    if (type_text.find(name) != std::string_view::npos) return letter;
  }
  if (type_text.find("GPS") != std::string_view::npos) return 'G';
  const std::size_t dot = file_name.rfind('.');
  if (dot != std::string_view::npos && file_name.size() - dot == 4) {
    switch (file_name[dot + 3] | 0x20) {  // ".yyX"
      case 'g':
        return 'R';
      case 'e':
      case 'l':
        return 'E';
      case 'b':
      case 'c':
      case 'f':
        return 'C';
      case 'q':
      case 'j':
        return 'J';
      case 'h':
        return 'S';
      default:
        break;
    }
  }
  return 'G';
}

// One record: its first line and the continuation lines (first three columns blank).
struct Record {
  std::array<std::string_view, kMaxRecordLines> lines{};
  std::array<int, kMaxRecordLines> line_nos{};
  int n = 0;
};

class NavParser {
 public:
  NavParser(std::string_view text, std::string_view file) : cur_{text}, file_(file) {}
  Result<NavData> run();

 private:
  std::optional<Error> header();
  std::optional<Error> record(std::string_view first);
  std::optional<Error> kepler(const Record& rec, SatId sat, const CalendarTime& toc_cal);
  std::optional<Error> glonass(const Record& rec, SatId sat, const CalendarTime& toc_cal);
  Error error(int line_no, std::string_view reason) const {
    return Error{where(file_, line_no, reason)};
  }
  // Field k of record line `line` (line 0: k = 1..3 after the epoch; others k = 0..3).
  std::optional<Error> field(const Record& rec, int line, int k, double* out) const;

  LineCursor cur_;
  std::string_view file_;
  NavHeader h_;
  NavData nav_;
};

std::optional<Error> NavParser::field(const Record& rec, int line, int k, double* out) const {
  const bool v3 = h_.version >= 3.0;
  const std::size_t start = line == 0 ? (v3 ? 23 : 22) + 19 * static_cast<std::size_t>(k - 1)
                                      : (v3 ? 4 : 3) + 19 * static_cast<std::size_t>(k);
  const std::string_view text = column(rec.lines[static_cast<std::size_t>(line)], start, 19);
  *out = 0.0;  // blank (spare or omitted) fields read as zero
  if (parse_real(text, out) == Field::kBad) {
    return error(rec.line_nos[static_cast<std::size_t>(line)],
                 "unreadable number '" + excerpt(text) + "'");
  }
  return std::nullopt;
}

std::optional<Error> NavParser::header() {
  std::string_view line;
  if (!cur_.next(&line)) return error(1, "empty file");
  if (rinex_text::is_crinex(line)) {
    return error(1, "Hatanaka-compressed (CRINEX) file; decompress it with crx2rnx first");
  }
  if (!has_label(line, "RINEX VERSION / TYPE")) {
    return error(1, "not a RINEX file (no RINEX VERSION / TYPE on the first line)");
  }
  if (parse_real(column(line, 0, 9), &h_.version) != Field::kOk) {
    return error(1, "unreadable RINEX version '" + excerpt(column(line, 0, 9)) + "'");
  }
  const char type = line.size() > 20 ? line[20] : ' ';
  const std::string_view type_text = column(line, 20, 40);
  if (type == 'M' || type_text.find("METEOROLOGICAL") != std::string_view::npos) {
    return error(1, "meteorological RINEX file (METEOROLOGICAL DATA), not navigation data");
  }
  if (type == 'O' || type_text.find("OBSERVATION") != std::string_view::npos) {
    return error(1, "observation RINEX file, not navigation data");
  }
  if (type_text.find("CLOCK") != std::string_view::npos) {
    return error(1, "clock RINEX file, not navigation data");
  }
  if (h_.version < 2.0 || h_.version >= 4.0) {
    return error(1, "unsupported navigation RINEX version " +
                        std::string(trim(column(line, 0, 9))) + " (2.x and 3.x are read)");
  }
  if (h_.version >= 3.0) {
    if (type != 'N' && type != 'G' && type != 'H' && type != 'E' && type != 'C' && type != 'J') {
      return error(1, "RINEX file type '" + std::string(1, type) + "', not navigation data");
    }
    const char sys = line.size() > 40 ? line[40] : ' ';
    h_.system = type == 'N' ? (sys == ' ' ? 'M' : sys) : v2_system(type, "", "");
  } else {
    if (type != 'N' && type != 'G' && type != 'H' && type != 'E' && type != 'L' && type != 'C' &&
        type != 'B' && type != 'J' && type != 'Q') {
      return error(1, "RINEX file type '" + std::string(1, type) + "', not navigation data");
    }
    h_.system = v2_system(type, type_text, file_);
  }
  while (cur_.next(&line)) {
    if (has_label(line, "END OF HEADER")) return std::nullopt;
    if (has_label(line, "COMMENT")) continue;
    const int ln = cur_.line_no;
    if (has_label(line, "ION ALPHA") || has_label(line, "ION BETA")) {
      // RINEX 2 Galileo files put NeQuick coefficients under ION ALPHA: GPS files only.
      if (h_.system != 'G') continue;
      const bool alpha = has_label(line, "ION ALPHA");
      std::array<double, 4>& dst = alpha ? nav_.gps_iono.alpha : nav_.gps_iono.beta;
      for (std::size_t k = 0; k < 4; ++k) {
        if (parse_real(column(line, 2 + 12 * k, 12), &dst[k]) != Field::kOk) {
          return error(ln, "unreadable Klobuchar coefficient '" +
                               excerpt(column(line, 2 + 12 * k, 12)) + "'");
        }
      }
      (alpha ? h_.gps_alpha : h_.gps_beta) = true;
    } else if (has_label(line, "IONOSPHERIC CORR")) {
      const std::string_view kind = column(line, 0, 4);
      const bool gps = kind == "GPSA" || kind == "GPSB";
      const bool bds = kind == "BDSA" || kind == "BDSB";
      const bool qzs = kind == "QZSA" || kind == "QZSB";
      if (!gps && !bds && !qzs) continue;  // GAL NeQuick, IRNSS
      const bool alpha = kind[3] == 'A';
      KlobucharParams& p = gps ? nav_.gps_iono : bds ? nav_.bds_iono : nav_.qzss_iono;
      std::array<double, 4>& dst = alpha ? p.alpha : p.beta;
      for (std::size_t k = 0; k < 4; ++k) {
        if (parse_real(column(line, 5 + 12 * k, 12), &dst[k]) != Field::kOk) {
          return error(ln, "unreadable Klobuchar coefficient '" +
                               excerpt(column(line, 5 + 12 * k, 12)) + "'");
        }
      }
      if (gps) (alpha ? h_.gps_alpha : h_.gps_beta) = true;
      if (bds) (alpha ? h_.bds_alpha : h_.bds_beta) = true;
      if (qzs) (alpha ? h_.qzs_alpha : h_.qzs_beta) = true;
    } else if (has_label(line, "LEAP SECONDS")) {
      int leap = 0;
      if (parse_int(column(line, 0, 6), &leap) != Field::kOk || leap < 0 || leap >= 100) {
        return error(ln, "unreadable LEAP SECONDS '" + excerpt(column(line, 0, 6)) + "'");
      }
      // BeiDou files (and 3.04 "BDS" entries) count BDT - UTC, 14 s less than GPST - UTC.
      const std::string_view ts = trim(column(line, 24, 3));
      const bool bdt = ts == "BDS" || ts == "BDT" || (ts.empty() && h_.system == 'C');
      nav_.leap_seconds = leap + (bdt ? 14 : 0);
    }
  }
  return error(cur_.line_no, "no END OF HEADER before the end of the file");
}

// toe as the week/TOW instant nearest to toc (weeks in files are sometimes mod 1024 or off).
GnssTime nearest_week_tow(GnssTime toc, double tow_s) {
  GnssTime best = GnssTime::from_week_tow(toc.week(), tow_s);
  for (int dw : {-1, 1}) {
    const GnssTime t = GnssTime::from_week_tow(toc.week() + dw, tow_s);
    if (std::abs(t - toc) < std::abs(best - toc)) best = t;
  }
  return best;
}

GnssTime nearest_bdt_week_sow(GnssTime toc, double sow_s) {
  int week = 0;
  double sow = 0.0;
  to_bdt_week_sow(toc, &week, &sow);
  GnssTime best = from_bdt_week_sow(week, sow_s);
  for (int dw : {-1, 1}) {
    const GnssTime t = from_bdt_week_sow(week + dw, sow_s);
    if (std::abs(t - toc) < std::abs(best - toc)) best = t;
  }
  return best;
}

std::optional<Error> NavParser::kepler(const Record& rec, SatId sat, const CalendarTime& toc_cal) {
  if (rec.n < 8) {
    return error(
        rec.line_nos[static_cast<std::size_t>(rec.n - 1)],
        sat.to_string() + " record has " + std::to_string(rec.n - 1) + " orbit lines, 7 expected");
  }
  KeplerEphemeris e;
  e.sat = sat;
  std::array<std::array<double, 4>, 8> f{};
  for (int line = 0; line < 8; ++line) {
    for (int k = line == 0 ? 1 : 0; k < 4; ++k) {
      if (auto err = field(rec, line, k,
                           &f[static_cast<std::size_t>(line)][static_cast<std::size_t>(k)])) {
        return err;
      }
    }
  }
  e.af0_s = f[0][1];
  e.af1 = f[0][2];
  e.af2_per_s = f[0][3];
  e.iode = f[1][0];
  e.crs_m = f[1][1];
  e.delta_n_rad_s = f[1][2];
  e.m0_rad = f[1][3];
  e.cuc_rad = f[2][0];
  e.e = f[2][1];
  e.cus_rad = f[2][2];
  e.sqrt_a = f[2][3];
  e.toe_s = f[3][0];
  e.cic_rad = f[3][1];
  e.omega0_rad = f[3][2];
  e.cis_rad = f[3][3];
  e.i0_rad = f[4][0];
  e.crc_m = f[4][1];
  e.omega_rad = f[4][2];
  e.omega_dot_rad_s = f[4][3];
  e.idot_rad_s = f[5][0];
  e.codes_on_l2 = f[5][1];
  e.sv_accuracy_m = f[6][0];
  e.health = f[6][1];
  e.tgd_s[0] = f[6][2];
  switch (sat.sys) {
    case Constellation::kGps:
    case Constellation::kQzss:
      e.iodc = f[6][3];
      e.fit_interval_h = f[7][1];
      break;
    case Constellation::kGalileo:
      e.tgd_s[1] = f[6][3];
      break;
    case Constellation::kBeidou:
      e.tgd_s[1] = f[6][3];
      e.iodc = f[7][1];  // AODC
      break;
    default:
      break;
  }
  if (!(e.toe_s >= 0.0 && e.toe_s <= 604800.0)) {
    return error(rec.line_nos[3],
                 sat.to_string() + " toe " + std::to_string(e.toe_s) + " s outside the week");
  }
  TimeSystem ts = TimeSystem::kGpst;
  if (sat.sys == Constellation::kGalileo) ts = TimeSystem::kGst;
  if (sat.sys == Constellation::kQzss) ts = TimeSystem::kQzsst;
  if (sat.sys == Constellation::kBeidou) ts = TimeSystem::kBdt;
  e.toc = from_calendar(toc_cal, ts);
  e.toe = sat.sys == Constellation::kBeidou ? nearest_bdt_week_sow(e.toc, e.toe_s)
                                            : nearest_week_tow(e.toc, e.toe_s);
  e.week = e.toe.week();
  nav_.kepler.push_back(e);
  return std::nullopt;
}

std::optional<Error> NavParser::glonass(const Record& rec, SatId sat, const CalendarTime& toc_cal) {
  if (rec.n < 4) {
    return error(
        rec.line_nos[static_cast<std::size_t>(rec.n - 1)],
        sat.to_string() + " record has " + std::to_string(rec.n - 1) + " orbit lines, 3 expected");
  }
  std::array<std::array<double, 4>, 4> f{};
  for (int line = 0; line < 4; ++line) {
    for (int k = line == 0 ? 1 : 0; k < 4; ++k) {
      if (auto err = field(rec, line, k,
                           &f[static_cast<std::size_t>(line)][static_cast<std::size_t>(k)])) {
        return err;
      }
    }
  }
  GlonassEphemeris g;
  g.sat = sat;
  g.tau_n_s = f[0][1];
  g.gamma_n = f[0][2];
  g.tof_s = std::fmod(f[0][3], 86400.0);  // RINEX 3 gives seconds of the UTC week
  if (g.tof_s < 0.0) g.tof_s += 86400.0;
  for (std::size_t i = 0; i < 3; ++i) {
    g.pos_m[i] = f[i + 1][0] * 1e3;
    g.vel_m_s[i] = f[i + 1][1] * 1e3;
    g.acc_m_s2[i] = f[i + 1][2] * 1e3;
  }
  const double health = f[1][3], channel = f[2][3], age = f[3][3];
  if (!(channel >= -7.0 && channel <= 13.0) || channel != std::floor(channel)) {
    return error(rec.line_nos[2], sat.to_string() + " frequency channel " +
                                      std::to_string(channel) + " outside [-7, 13]");
  }
  if (!(health >= 0.0 && health <= 255.0) || !(age >= 0.0 && age <= 255.0)) {
    return error(rec.line_nos[1], sat.to_string() + " health or age of data out of range");
  }
  g.freq_channel = static_cast<int>(channel);
  g.health = static_cast<int>(health);
  g.age_days = static_cast<int>(age);
  // The epoch is UTC(SU) (without the 3 h of GLONASST): GPST = UTC + leap seconds.
  if (nav_.leap_seconds >= 0) {
    g.toe = from_calendar(toc_cal, TimeSystem::kGpst);
    g.toe.ns += static_cast<std::int64_t>(nav_.leap_seconds) * kNsPerSecond;
  } else {
    g.toe = from_calendar(toc_cal, TimeSystem::kUtc);
  }
  nav_.glonass.push_back(g);
  return std::nullopt;
}

std::optional<Error> NavParser::record(std::string_view first) {
  Record rec;
  rec.lines[0] = first;
  rec.line_nos[0] = cur_.line_no;
  rec.n = 1;
  std::string_view line;
  // Continuation lines start with 3 (RINEX 2) or 4 (RINEX 3) blanks; a 3.05 GLONASS record's
  // extra line or filled spare lines are consumed the same way.
  while (cur_.peek(&line) && line.size() > 3 && is_blank(line.substr(0, 3)) && !is_blank(line)) {
    cur_.next(&line);
    if (rec.n < kMaxRecordLines) {
      rec.lines[static_cast<std::size_t>(rec.n)] = line;
      rec.line_nos[static_cast<std::size_t>(rec.n)] = cur_.line_no;
      ++rec.n;
    }
  }
  const bool v3 = h_.version >= 3.0;
  std::optional<SatId> sat;
  int year = 0, month = 0, day = 0, hour = 0, minute = 0;
  double second = 0.0;
  bool ok = true;
  if (v3) {
    sat = SatId::parse(column(first, 0, 3));
    ok = parse_int(column(first, 3, 5), &year) == Field::kOk &&
         parse_int(column(first, 8, 3), &month) == Field::kOk &&
         parse_int(column(first, 11, 3), &day) == Field::kOk &&
         parse_int(column(first, 14, 3), &hour) == Field::kOk &&
         parse_int(column(first, 17, 3), &minute) == Field::kOk &&
         parse_real(column(first, 20, 3), &second) == Field::kOk;
  } else {
    int prn = 0;
    if (parse_int(column(first, 0, 2), &prn) == Field::kOk && prn > 0 && prn < 100) {
      char buf[4] = {h_.system, static_cast<char>('0' + prn / 10),
                     static_cast<char>('0' + prn % 10), 0};
      sat = SatId::parse(std::string_view(buf, 3));
    }
    ok = parse_int(column(first, 2, 3), &year) == Field::kOk &&
         parse_int(column(first, 5, 3), &month) == Field::kOk &&
         parse_int(column(first, 8, 3), &day) == Field::kOk &&
         parse_int(column(first, 11, 3), &hour) == Field::kOk &&
         parse_int(column(first, 14, 3), &minute) == Field::kOk &&
         parse_real(column(first, 17, 5), &second) == Field::kOk;
    if (year >= 0 && year < 100) year += year < 80 ? 2000 : 1900;
  }
  if (!sat) {
    return error(rec.line_nos[0], "unreadable satellite in '" + excerpt(first) + "'");
  }
  if (!ok || !(second >= 0.0 && second < 61.0) ||
      !rinex_text::valid_calendar(year, month, day, hour, minute, static_cast<int>(second))) {
    return error(rec.line_nos[0], "unreadable epoch in '" + excerpt(first) + "'");
  }
  const CalendarTime toc{year, month, day, hour, minute, second};
  switch (sat->sys) {
    case Constellation::kGlonass:
      return glonass(rec, *sat, toc);
    case Constellation::kSbas:
      return std::nullopt;  // SBAS GEO records are not used
    default:
      return kepler(rec, *sat, toc);
  }
}

Result<NavData> NavParser::run() {
  if (auto err = header()) return *err;
  std::string_view line;
  while (cur_.next(&line)) {
    if (is_blank(line)) continue;
    if (line.size() >= 3 && is_blank(line.substr(0, 3))) {
      return error(cur_.line_no, "orbit line without a record start: '" + excerpt(line) + "'");
    }
    if (auto err = record(line)) return *err;
  }
  nav_.gps_iono.valid = h_.gps_alpha && h_.gps_beta;
  nav_.bds_iono.valid = h_.bds_alpha && h_.bds_beta;
  nav_.qzss_iono.valid = h_.qzs_alpha && h_.qzs_beta;
  if (!nav_.gps_iono.valid) nav_.gps_iono = KlobucharParams{};
  if (!nav_.bds_iono.valid) nav_.bds_iono = KlobucharParams{};
  if (!nav_.qzss_iono.valid) nav_.qzss_iono = KlobucharParams{};
  return std::move(nav_);
}

}  // namespace

Result<NavData> parse_rinex_nav(std::string_view text, const std::string& file_name) {
  NavParser parser(text, file_name);
  return parser.run();
}

void merge_nav(NavData* into, const NavData& from) {
  into->kepler.insert(into->kepler.end(), from.kepler.begin(), from.kepler.end());
  into->glonass.insert(into->glonass.end(), from.glonass.begin(), from.glonass.end());
  if (!into->gps_iono.valid && from.gps_iono.valid) into->gps_iono = from.gps_iono;
  if (!into->bds_iono.valid && from.bds_iono.valid) into->bds_iono = from.bds_iono;
  if (!into->qzss_iono.valid && from.qzss_iono.valid) into->qzss_iono = from.qzss_iono;
  if (into->leap_seconds < 0) into->leap_seconds = from.leap_seconds;
}

}  // namespace canyon
