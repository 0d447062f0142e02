// RTKLIB .pos writer (rnx2rtkp 2.4.3 layout) and reader.
#include "tools/lib/pos_format.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>

#include "core/geo/geodesy.h"
#include "drivers/io/file_reader.h"

namespace canyon {

namespace text {

std::vector<std::string_view> split_lines(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    start = end + 1;
  }
  return lines;
}

std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> tok;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    const std::size_t start = i;
    while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    if (i > start) tok.push_back(line.substr(start, i - start));
  }
  return tok;
}

std::vector<std::string_view> split_on(std::string_view line, char sep) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t end = line.find(sep, start);
    out.push_back(trim(line.substr(start, end == std::string_view::npos ? end : end - start)));
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

bool parse_double(std::string_view s, double* out) {
  if (s.empty() || s.size() > 63) return false;
  char buf[64];
  s.copy(buf, s.size());
  buf[s.size()] = '\0';
  char* end = nullptr;
  const double v = std::strtod(buf, &end);
  if (end != buf + s.size()) return false;
  *out = v;
  return true;
}

}  // namespace text

namespace {

using text::parse_double;
using text::split_lines;
using text::split_ws;
using text::trim;

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// Rounds to `decimals` digits of a second the way RTKLIB's time2str/time2gpst carry do: to nearest,
// with the carry into the next second/week handled by integer arithmetic.
std::int64_t round_ns(std::int64_t ns, int decimals) {
  std::int64_t unit = kNsPerSecond;
  for (int i = 0; i < decimals && unit > 1; ++i) unit /= 10;
  const std::int64_t half = unit / 2;
  const std::int64_t q = (ns >= 0 ? ns + half : ns - half) / unit;
  return q * unit;
}

// "2019/04/28 12:44:34.000" (time2str with n decimals), GPST calendar.
std::string calendar_string(GnssTime t, int decimals) {
  const GnssTime rounded = GnssTime::from_ns(round_ns(t.ns, decimals));
  // Whole seconds from the calendar; the fraction from the integer nanoseconds so that no
  // floating-point digit can flip. (GPST instants are after 1980, so ns is positive.)
  const std::int64_t whole_ns = rounded.ns - rounded.ns % kNsPerSecond;
  const CalendarTime cal = to_calendar(GnssTime::from_ns(whole_ns), TimeSystem::kGpst);
  const std::int64_t frac_ns = rounded.ns - whole_ns;
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%04d/%02d/%02d %02d:%02d:%02d", cal.year, cal.month, cal.day,
                cal.hour, cal.minute, static_cast<int>(std::lround(cal.second)));
  std::string out = buf;
  if (decimals > 0) {
    std::snprintf(buf, sizeof(buf), "%09lld", static_cast<long long>(frac_ns));
    out += '.';
    out.append(buf, static_cast<std::size_t>(decimals > 9 ? 9 : decimals));
  }
  return out;
}

void week_tow_rounded(GnssTime t, int decimals, int* week, double* tow_s) {
  const std::int64_t ns = round_ns(t.ns, decimals);
  std::int64_t w = ns / kNsPerWeek;
  std::int64_t rem = ns - w * kNsPerWeek;
  if (rem < 0) {
    rem += kNsPerWeek;
    --w;
  }
  *week = static_cast<int>(w);
  *tow_s = static_cast<double>(rem) * 1e-9;
}

std::string time_column(GnssTime t, const PosWriteOptions& o) {
  if (o.time_format == PosTimeFormat::kCalendar) return calendar_string(t, o.time_decimals);
  int week = 0;
  double tow = 0.0;
  week_tow_rounded(t, o.time_decimals, &week, &tow);
  char buf[64];
  const int width = 6 + (o.time_decimals <= 0 ? 0 : o.time_decimals + 1);
  std::snprintf(buf, sizeof(buf), "%4d %*.*f", week, width, o.time_decimals, tow);
  return buf;
}

// RTKLIB's SQRT(): negative or NaN variances print as 0.
double safe_sqrt(double v) { return (v < 0.0 || std::isnan(v)) ? 0.0 : std::sqrt(v); }

const char* constellation_long_name(Constellation c) {
  switch (c) {
    case Constellation::kGps:
      return "GPS";
    case Constellation::kGlonass:
      return "GLONASS";
    case Constellation::kGalileo:
      return "Galileo";
    case Constellation::kQzss:
      return "QZSS";
    case Constellation::kBeidou:
      return "BDS";
    case Constellation::kIrnss:
      return "NavIC";
    case Constellation::kSbas:
      return "SBAS";
  }
  return "";
}

}  // namespace

double signed_sqrt(double covariance) {
  if (std::isnan(covariance)) return 0.0;
  return covariance < 0.0 ? -std::sqrt(-covariance) : std::sqrt(covariance);
}

Eigen::Matrix3d enu_covariance_m2(const PositionSolution& sol) {
  const Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  return r * sol.cov_ecef_m2 * r.transpose();
}

std::string format_pos_header(const PosHeader& header, const PosWriteOptions& options) {
  const char* crlf = options.rtklib_line_endings ? "\r\n" : "\n";
  std::string out;
  char buf[256];
  out += "% program   : " + header.program + "\n";
  for (const std::string& f : header.inp_files) out += "% inp file  : " + f + "\n";
  const auto obs_line = [&](const char* what, GnssTime t) {
    int week = 0;
    double tow = 0.0;
    week_tow_rounded(t, 1, &week, &tow);
    std::snprintf(buf, sizeof(buf), "%% %s : %s GPST (week%04d %8.1fs)\n", what,
                  calendar_string(t, 1).c_str(), week, tow);
    out += buf;
  };
  if (header.obs_start) obs_line("obs start", *header.obs_start);
  if (header.obs_end) obs_line("obs end  ", *header.obs_end);
  if (header.options) {
    // outprcopts() writes these with CRLF, in this order, for the Single mode.
    const PosProcessingInfo& p = *header.options;
    out += "% pos mode  : " + p.pos_mode + crlf;
    std::snprintf(buf, sizeof(buf), "%% elev mask : %.1f deg%s", p.elev_mask_deg, crlf);
    out += buf;
    out += "% ionos opt : " + p.ionos_opt + crlf;
    out += "% tropo opt : " + p.tropo_opt + crlf;
    out += "% ephemeris : " + p.ephemeris + crlf;
    out += "% navi sys  :";
    static constexpr Constellation kOrder[] = {Constellation::kGps,     Constellation::kGlonass,
                                               Constellation::kGalileo, Constellation::kQzss,
                                               Constellation::kBeidou,  Constellation::kIrnss,
                                               Constellation::kSbas};
    for (Constellation c : kOrder) {
      for (Constellation s : p.navi_sys) {
        if (s == c) {
          out += ' ';
          out += constellation_long_name(c);
          break;
        }
      }
    }
    out += crlf;
  }
  out += "%\n";
  const bool xyz = options.coordinates == PosCoordinates::kXyz;
  out += xyz ? "% (x/y/z-ecef=WGS84" : "% (lat/lon/height=WGS84/ellipsoidal";
  out += ",Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)";
  out += crlf;
  const int time_width =
      (options.time_format == PosTimeFormat::kCalendar ? 16 : 8) + options.time_decimals + 1;
  std::snprintf(buf, sizeof(buf), "%%  %-*s ", time_width, "GPST");
  out += buf;
  if (xyz) {
    std::snprintf(buf, sizeof(buf), "%14s %14s %14s %3s %3s %8s %8s %8s %8s %8s %8s %6s %6s",
                  "x-ecef(m)", "y-ecef(m)", "z-ecef(m)", "Q", "ns", "sdx(m)", "sdy(m)", "sdz(m)",
                  "sdxy(m)", "sdyz(m)", "sdzx(m)", "age(s)", "ratio");
  } else {
    std::snprintf(buf, sizeof(buf), "%14s %14s %10s %3s %3s %8s %8s %8s %8s %8s %8s %6s %6s",
                  "latitude(deg)", "longitude(deg)", "height(m)", "Q", "ns", "sdn(m)", "sde(m)",
                  "sdu(m)", "sdne(m)", "sdeu(m)", "sdun(m)", "age(s)", "ratio");
  }
  out += buf;
  if (options.integrity_columns) {
    std::snprintf(buf, sizeof(buf), " %8s %8s %-9s", "hpl(m)", "vpl(m)", "integrity");
    out += buf;
  }
  out += crlf;
  return out;
}

std::string_view pos_integrity_word(const IntegrityInfo& info) {
  switch (info.status) {
    case IntegrityStatus::kOk:
      return "ok";
    case IntegrityStatus::kAlert:
      return info.separation_fault ? "fault" : "alert";
    case IntegrityStatus::kUnavailable:
      return "unavail";
  }
  return "unavail";
}

std::string format_pos_line(const PositionSolution& sol, PosQuality quality,
                            const PosWriteOptions& options) {
  // RTKLIB prints age and ratio; an SPP solution has neither (0.00, 0.0).
  return format_pos_line(sol, quality, options, PosRtkColumns{});
}

std::string format_pos_line(const PositionSolution& sol, PosQuality quality,
                            const PosWriteOptions& options, const PosRtkColumns& rtk) {
  return format_pos_line(sol, quality, options, rtk, IntegrityInfo{});
}

std::string format_pos_line(const PositionSolution& sol, PosQuality quality,
                            const PosWriteOptions& options, const PosRtkColumns& rtk,
                            const IntegrityInfo& integrity) {
  if (sol.status != SolutionStatus::kOk) return "";
  const std::string t = time_column(sol.t, options);
  const int q = static_cast<int>(quality);
  const int ns = sol.n_used;
  const double age_s = rtk.age_s;
  // rnx2rtkp caps the printed ratio at 999.9 so the column keeps its width.
  const double ratio = std::min(rtk.ratio, 999.9);
  char buf[512];
  if (options.coordinates == PosCoordinates::kXyz) {
    const Eigen::Matrix3d& p = sol.cov_ecef_m2;
    std::snprintf(buf, sizeof(buf),
                  "%s %14.4f %14.4f %14.4f %3d %3d %8.4f %8.4f %8.4f %8.4f %8.4f %8.4f %6.2f %6.1f",
                  t.c_str(), sol.ecef_m.x(), sol.ecef_m.y(), sol.ecef_m.z(), q, ns,
                  safe_sqrt(p(0, 0)), safe_sqrt(p(1, 1)), safe_sqrt(p(2, 2)), signed_sqrt(p(0, 1)),
                  signed_sqrt(p(1, 2)), signed_sqrt(p(2, 0)), age_s, ratio);
  } else {
    const Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
    const Eigen::Matrix3d c = enu_covariance_m2(sol);  // (0,1,2) = (e,n,u)
    std::snprintf(buf, sizeof(buf),
                  "%s %14.9f %14.9f %10.4f %3d %3d %8.4f %8.4f %8.4f %8.4f %8.4f %8.4f %6.2f %6.1f",
                  t.c_str(), llh.x() * kRadToDeg, llh.y() * kRadToDeg, llh.z(), q, ns,
                  safe_sqrt(c(1, 1)), safe_sqrt(c(0, 0)), safe_sqrt(c(2, 2)), signed_sqrt(c(1, 0)),
                  signed_sqrt(c(2, 0)), signed_sqrt(c(2, 1)), age_s, ratio);
  }
  std::string out = buf;
  if (options.integrity_columns) {
    const IntegrityInfo& in = integrity;
    const bool pl = in.status != IntegrityStatus::kUnavailable;
    std::snprintf(buf, sizeof(buf), " %8.2f %8.2f %-9s", pl ? std::min(in.hpl_m, 99999.99) : 0.0,
                  pl ? std::min(in.vpl_m, 99999.99) : 0.0,
                  std::string(pos_integrity_word(in)).c_str());
    out += buf;
  }
  out += options.rtklib_line_endings ? "\r\n" : "\n";
  return out;
}

namespace {

enum class PosTimeScale { kGpst, kUtc, kJst };
enum class PosLayout { kLlhDeg, kLlhDms, kXyz, kEnu, kUnknown };

struct PosColumns {
  PosTimeScale scale = PosTimeScale::kGpst;
  PosLayout layout = PosLayout::kUnknown;
  bool integrity = false;  // canyon's hpl(m) vpl(m) integrity columns follow ratio
};

// The column-header line: "%  GPST   latitude(deg) ..." (after '%', first word is the time scale).
bool parse_column_header(std::string_view line, PosColumns* cols) {
  const bool has_coord = line.find("latitude(") != std::string_view::npos ||
                         line.find("x-ecef(m)") != std::string_view::npos ||
                         line.find("e-baseline(m)") != std::string_view::npos;
  if (!has_coord) return false;
  cols->integrity = line.find("hpl(m)") != std::string_view::npos;
  if (line.find("UTC") != std::string_view::npos) {
    cols->scale = PosTimeScale::kUtc;
  } else if (line.find("JST") != std::string_view::npos) {
    cols->scale = PosTimeScale::kJst;
  } else {
    cols->scale = PosTimeScale::kGpst;
  }
  if (line.find("latitude(deg)") != std::string_view::npos) {
    cols->layout = PosLayout::kLlhDeg;
  } else if (line.find("latitude(d") != std::string_view::npos) {
    cols->layout = PosLayout::kLlhDms;
  } else if (line.find("x-ecef(m)") != std::string_view::npos) {
    cols->layout = PosLayout::kXyz;
  } else {
    cols->layout = PosLayout::kEnu;
  }
  return true;
}

bool parse_time(const std::vector<std::string_view>& tok, PosTimeScale scale, GnssTime* t) {
  if (tok.size() < 2) return false;
  if (tok[0].find('/') != std::string_view::npos) {
    int y = 0, mo = 0, d = 0, h = 0, mi = 0;
    double s = 0.0;
    const std::string date(tok[0]), tod(tok[1]);
    if (std::sscanf(date.c_str(), "%d/%d/%d", &y, &mo, &d) != 3) return false;
    if (std::sscanf(tod.c_str(), "%d:%d:%lf", &h, &mi, &s) != 3) return false;
    const CalendarTime cal{y, mo, d, h, mi, s};
    switch (scale) {
      case PosTimeScale::kGpst:
        *t = from_calendar(cal, TimeSystem::kGpst);
        break;
      case PosTimeScale::kUtc:
        *t = from_calendar(cal, TimeSystem::kUtc);
        break;
      case PosTimeScale::kJst:
        *t = from_calendar(cal, TimeSystem::kUtc).plus_s(-9.0 * 3600.0);
        break;
    }
    return true;
  }
  double week = 0.0, tow = 0.0;
  if (!parse_double(tok[0], &week) || !parse_double(tok[1], &tow)) return false;
  // rnx2rtkp converts the instant to UTC/JST before splitting it into week and seconds.
  GnssTime tt = GnssTime::from_week_tow(static_cast<int>(std::lround(week)), tow);
  if (scale == PosTimeScale::kJst) tt = tt.plus_s(-9.0 * 3600.0);
  if (scale != PosTimeScale::kGpst) {
    tt = GnssTime::from_ns(tt.ns + gpst_minus_utc_s_at_utc(tt.ns) * kNsPerSecond);
  }
  *t = tt;
  return true;
}

// "22 18 04.31949" style degrees; the sign sits on the degrees token (also for "-0").
bool parse_dms(std::string_view d, std::string_view m, std::string_view s, double* deg) {
  double dv = 0.0, mv = 0.0, sv = 0.0;
  if (!parse_double(d, &dv) || !parse_double(m, &mv) || !parse_double(s, &sv)) return false;
  const bool negative = !d.empty() && d.front() == '-';
  *deg = (std::fabs(dv) + mv / 60.0 + sv / 3600.0) * (negative ? -1.0 : 1.0);
  return true;
}

}  // namespace

namespace {

// Parses one data line; on failure returns the reason.
std::optional<std::string> parse_pos_line(std::string_view line, const PosColumns& cols,
                                          PosRecord* rec) {
  // RTKLIB -s lets the separator be ','; times never contain one, so it is safe to blank out.
  std::string cleaned(line);
  for (char& ch : cleaned) {
    if (ch == ',') ch = ' ';
  }
  const std::vector<std::string_view> tok = split_ws(cleaned);
  if (!parse_time(tok, cols.scale, &rec->t)) return "cannot read the time";
  PosLayout layout = cols.layout;
  if (layout == PosLayout::kUnknown) {
    // No column header: a latitude is never beyond 90, an ECEF coordinate always is.
    double first = 0.0;
    if (tok.size() < 5 || !parse_double(tok[2], &first)) return "too few fields";
    layout = std::fabs(first) > 1000.0 ? PosLayout::kXyz : PosLayout::kLlhDeg;
  }
  if (layout == PosLayout::kEnu) {
    return "e/n/u-baseline solutions cannot be read without the base position";
  }
  std::size_t k = 2;
  const std::size_t coord_fields = layout == PosLayout::kLlhDms ? 7 : 3;
  if (tok.size() < k + coord_fields + 2) return "too few fields";
  bool ok = true;
  if (layout == PosLayout::kXyz) {
    double x = 0, y = 0, z = 0;
    ok = parse_double(tok[k], &x) && parse_double(tok[k + 1], &y) && parse_double(tok[k + 2], &z);
    rec->ecef_m = Eigen::Vector3d(x, y, z);
    const Eigen::Vector3d llh = geo::ecef_to_llh(rec->ecef_m);
    rec->lat_deg = llh.x() * kRadToDeg;
    rec->lon_deg = llh.y() * kRadToDeg;
    rec->h_m = llh.z();
  } else {
    if (layout == PosLayout::kLlhDms) {
      ok = parse_dms(tok[k], tok[k + 1], tok[k + 2], &rec->lat_deg) &&
           parse_dms(tok[k + 3], tok[k + 4], tok[k + 5], &rec->lon_deg) &&
           parse_double(tok[k + 6], &rec->h_m);
    } else {
      ok = parse_double(tok[k], &rec->lat_deg) && parse_double(tok[k + 1], &rec->lon_deg) &&
           parse_double(tok[k + 2], &rec->h_m);
    }
    rec->ecef_m = geo::llh_to_ecef(
        Eigen::Vector3d(rec->lat_deg * kDegToRad, rec->lon_deg * kDegToRad, rec->h_m));
  }
  k += coord_fields;
  double q = 0.0, ns = 0.0;
  ok = ok && parse_double(tok[k], &q) && parse_double(tok[k + 1], &ns);
  if (!ok) return "bad number";
  rec->q = static_cast<int>(std::lround(q));
  rec->ns = static_cast<int>(std::lround(ns));
  k += 2;
  // Standard deviations, age and ratio are optional in hand-made files.
  for (double* f : {&rec->sdn_m, &rec->sde_m, &rec->sdu_m}) {
    if (k < tok.size()) parse_double(tok[k], f);
    ++k;
  }
  if (k < tok.size()) parse_double(tok[k], &rec->sdne_m);
  k += 3;  // the signed off-diagonal terms (sdne kept: the 2-D covariance)
  if (k < tok.size()) parse_double(tok[k], &rec->age_s);
  if (k + 1 < tok.size()) parse_double(tok[k + 1], &rec->ratio);
  k += 2;
  if (cols.integrity && k + 2 < tok.size() && parse_double(tok[k], &rec->hpl_m) &&
      parse_double(tok[k + 1], &rec->vpl_m)) {
    rec->has_integrity = true;
    const std::string_view w = tok[k + 2];
    rec->separation_fault = w == "fault";
    rec->integrity = w == "ok"                      ? IntegrityStatus::kOk
                     : w == "alert" || w == "fault" ? IntegrityStatus::kAlert
                                                    : IntegrityStatus::kUnavailable;
  }
  return std::nullopt;
}

}  // namespace

Result<std::vector<PosRecord>> parse_pos(std::string_view text) {
  const std::vector<std::string_view> lines = split_lines(text);
  std::size_t last_content = 0;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (!trim(lines[i]).empty()) last_content = i;
  }
  std::vector<PosRecord> out;
  PosColumns cols;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string_view line = trim(lines[i]);
    if (line.empty()) continue;
    if (line.front() == '%') {
      parse_column_header(line, &cols);
      continue;
    }
    PosRecord rec;
    if (const std::optional<std::string> err = parse_pos_line(line, cols, &rec)) {
      // A logger stopped mid-line leaves a cut last line (two files in shared/data end so);
      // anything malformed before it is a real error.
      if (i == last_content) break;
      return Error{"pos line " + std::to_string(i + 1) + ": " + *err};
    }
    out.push_back(rec);
  }
  return out;
}

Result<std::vector<PosRecord>> read_pos_file(const std::string& path) {
  Result<std::string> text = read_file(path);
  if (!text) return Error{path + ": " + text.error().message};
  Result<std::vector<PosRecord>> recs = parse_pos(*text);
  if (!recs) return Error{path + ": " + recs.error().message};
  return recs;
}

}  // namespace canyon
