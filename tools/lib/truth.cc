// Ground-truth readers: GraphGNSSLib csv, PPC reference.csv, SPAN text, libRSF point3, .pos,
// static.
#include "tools/lib/truth.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "core/geo/geodesy.h"
#include "drivers/io/file_reader.h"
#include "tools/lib/pos_format.h"

namespace canyon {
namespace {

using text::parse_double;
using text::split_lines;
using text::split_on;
using text::split_ws;
using text::trim;

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

Eigen::Vector3d llh_deg_to_ecef(double lat_deg, double lon_deg, double h_m) {
  return geo::llh_to_ecef(Eigen::Vector3d(lat_deg * kDegToRad, lon_deg * kDegToRad, h_m));
}

std::string line_error(TruthFormat f, int line_no, const std::string& what) {
  return std::string(to_string(f)) + " line " + std::to_string(line_no) + ": " + what;
}

bool all_numeric(const std::vector<std::string_view>& tok) {
  double v = 0.0;
  for (std::string_view t : tok) {
    if (!parse_double(t, &v)) return false;
  }
  return !tok.empty();
}

// The instant with this time of week nearest to `ref` (within half a week).
GnssTime nearest_week(double tow_s, GnssTime ref) {
  GnssTime best = GnssTime::from_week_tow(ref.week(), tow_s);
  for (int dw : {-1, 1}) {
    const GnssTime c = GnssTime::from_week_tow(ref.week() + dw, tow_s);
    if (std::fabs(c - ref) < std::fabs(best - ref)) best = c;
  }
  return best;
}

Result<Truth> parse_graph_gnss_csv(std::string_view text, const TruthOptions& opt) {
  struct Row {
    double c0, c1, lat, lon, h;
  };
  std::vector<Row> rows;
  int line_no = 0;
  for (std::string_view raw : split_lines(text)) {
    ++line_no;
    if (trim(raw).empty()) continue;
    const auto f = split_on(raw, ',');
    Row r{};
    if (f.size() < 5 || !parse_double(f[0], &r.c0) || !parse_double(f[1], &r.c1) ||
        !parse_double(f[2], &r.lat) || !parse_double(f[3], &r.lon) || !parse_double(f[4], &r.h)) {
      return Error{line_error(TruthFormat::kGraphGnssCsv, line_no, "expected week,tow,lat,lon,h")};
    }
    rows.push_back(r);
  }
  // "tow,tow,..." rows (hk_20200603) are told apart from "week,tow,..." by the first column
  // repeating the second on every row; a real week column never does over a whole run.
  const bool tow_only = !rows.empty() && std::all_of(rows.begin(), rows.end(),
                                                     [](const Row& r) { return r.c0 == r.c1; });
  if (tow_only && !opt.reference_time) {
    return Error{
        "GraphGNSSLib csv without a week column (tow,tow,lat,lon,h): a reference time is "
        "needed to resolve the GPS week"};
  }
  Truth truth;
  truth.format = TruthFormat::kGraphGnssCsv;
  for (const Row& r : rows) {
    const GnssTime t = tow_only
                           ? nearest_week(r.c1, *opt.reference_time)
                           : GnssTime::from_week_tow(static_cast<int>(std::lround(r.c0)), r.c1);
    truth.epochs.push_back({t, llh_deg_to_ecef(r.lat, r.lon, r.h)});
  }
  return truth;
}

Result<Truth> parse_ppc_csv(std::string_view text) {
  const auto lines = split_lines(text);
  std::size_t first = 0;
  while (first < lines.size() && trim(lines[first]).empty()) ++first;
  if (first == lines.size()) return Error{"PPC reference.csv: empty"};
  const auto header = split_on(lines[first], ',');
  int i_tow = -1, i_week = -1, i_lat = -1, i_lon = -1, i_h = -1, i_x = -1, i_y = -1, i_z = -1;
  for (int i = 0; i < static_cast<int>(header.size()); ++i) {
    const std::string_view h = header[i];
    const auto has = [&](std::string_view s) { return h.find(s) != std::string_view::npos; };
    if (has("TOW"))
      i_tow = i;
    else if (has("Week"))
      i_week = i;
    else if (has("Latitude"))
      i_lat = i;
    else if (has("Longitude"))
      i_lon = i;
    else if (has("Height"))
      i_h = i;
    else if (has("ECEF X"))
      i_x = i;
    else if (has("ECEF Y"))
      i_y = i;
    else if (has("ECEF Z"))
      i_z = i;
  }
  const bool have_ecef = i_x >= 0 && i_y >= 0 && i_z >= 0;
  const bool have_llh = i_lat >= 0 && i_lon >= 0 && i_h >= 0;
  if (i_tow < 0 || i_week < 0 || (!have_ecef && !have_llh)) {
    return Error{"PPC reference.csv: header lacks GPS TOW / GPS Week / position columns"};
  }
  Truth truth;
  truth.format = TruthFormat::kPpcReferenceCsv;
  for (std::size_t n = first + 1; n < lines.size(); ++n) {
    if (trim(lines[n]).empty()) continue;
    const auto f = split_on(lines[n], ',');
    const auto get = [&](int i, double* v) {
      return i >= 0 && i < static_cast<int>(f.size()) && parse_double(f[i], v);
    };
    double tow = 0, week = 0, a = 0, b = 0, c = 0;
    const bool ok = get(i_tow, &tow) && get(i_week, &week) &&
                    (have_ecef ? (get(i_x, &a) && get(i_y, &b) && get(i_z, &c))
                               : (get(i_lat, &a) && get(i_lon, &b) && get(i_h, &c)));
    if (!ok) {
      return Error{line_error(TruthFormat::kPpcReferenceCsv, static_cast<int>(n) + 1, "bad row")};
    }
    const Eigen::Vector3d ecef = have_ecef ? Eigen::Vector3d(a, b, c) : llh_deg_to_ecef(a, b, c);
    truth.epochs.push_back(
        {GnssTime::from_week_tow(static_cast<int>(std::lround(week)), tow), ecef});
  }
  return truth;
}

double dms_to_deg(double d, double m, double s, bool negative) {
  return (std::fabs(d) + m / 60.0 + s / 3600.0) * (negative ? -1.0 : 1.0);
}

Result<Truth> parse_span_text(std::string_view text) {
  Truth truth;
  truth.format = TruthFormat::kSpanText;
  int line_no = 0;
  for (std::string_view raw : split_lines(text)) {
    ++line_no;
    const auto tok = split_ws(raw);
    double v = 0.0;
    // The two header lines ("UTCTime Week ..." and "(sec) (weeks) ...") start with a word.
    if (tok.empty() || !parse_double(tok[0], &v)) continue;
    double week = 0, tow = 0, lad = 0, lam = 0, las = 0, lod = 0, lom = 0, los = 0, h = 0;
    if (tok.size() < 10 || !parse_double(tok[1], &week) || !parse_double(tok[2], &tow) ||
        !parse_double(tok[3], &lad) || !parse_double(tok[4], &lam) || !parse_double(tok[5], &las) ||
        !parse_double(tok[6], &lod) || !parse_double(tok[7], &lom) || !parse_double(tok[8], &los) ||
        !parse_double(tok[9], &h)) {
      return Error{line_error(TruthFormat::kSpanText, line_no,
                              "expected UTCTime Week GPSTime LatD M S LonD M S H-Ell ...")};
    }
    const double lat = dms_to_deg(lad, lam, las, tok[3].front() == '-');
    const double lon = dms_to_deg(lod, lom, los, tok[6].front() == '-');
    truth.epochs.push_back({GnssTime::from_week_tow(static_cast<int>(std::lround(week)), tow),
                            llh_deg_to_ecef(lat, lon, h)});
  }
  return truth;
}

Result<Truth> parse_librsf(std::string_view text, const TruthOptions& opt) {
  if (!opt.t0) {
    return Error{
        "libRSF point3 ground truth has relative time stamps: give t0 (for smartLoc, the "
        "RINEX obs file of the run or its TIME OF FIRST OBS)"};
  }
  Truth truth;
  truth.format = TruthFormat::kLibRsfPoint3;
  int line_no = 0;
  for (std::string_view raw : split_lines(text)) {
    ++line_no;
    const auto tok = split_ws(raw);
    if (tok.empty() || tok[0] != "point3") continue;
    double t = 0, x = 0, y = 0, z = 0;
    if (tok.size() < 5 || !parse_double(tok[1], &t) || !parse_double(tok[2], &x) ||
        !parse_double(tok[3], &y) || !parse_double(tok[4], &z)) {
      return Error{line_error(TruthFormat::kLibRsfPoint3, line_no, "expected point3 t X Y Z")};
    }
    // The stamps went through float32 (0.29999995231628 is float(0.3)); the receiver tags they
    // stand for have millisecond resolution, so snap to the millisecond.
    const std::int64_t rel_ms = std::llround(t * 1e3);
    truth.epochs.push_back(
        {GnssTime::from_ns(opt.t0->ns + rel_ms * 1'000'000), Eigen::Vector3d(x, y, z)});
  }
  return truth;
}

Result<Truth> parse_rtklib_truth(std::string_view text, const TruthOptions& opt) {
  Result<std::vector<PosRecord>> recs = parse_pos(text);
  if (!recs) return recs.error();
  Truth truth;
  truth.format = TruthFormat::kRtklibPos;
  for (const PosRecord& r : *recs) {
    if (opt.pos_max_quality > 0 && (r.q < 1 || r.q > opt.pos_max_quality)) continue;
    truth.epochs.push_back({r.t, r.ecef_m});
  }
  return truth;
}

Result<Truth> parse_static(std::string_view text) {
  for (std::string_view raw : split_lines(text)) {
    std::string cleaned(raw);
    std::replace(cleaned.begin(), cleaned.end(), ',', ' ');
    const auto tok = split_ws(cleaned);
    if (tok.empty()) continue;
    double a = 0, b = 0, c = 0;
    if (tok.size() != 3 || !parse_double(tok[0], &a) || !parse_double(tok[1], &b) ||
        !parse_double(tok[2], &c)) {
      return Error{"static position: expected 'lat_deg lon_deg h_m' or 'X Y Z'"};
    }
    Truth truth;
    truth.format = TruthFormat::kStaticPoint;
    truth.is_static = true;
    // A geodetic triple has |lat| <= 90, |lon| <= 360 and a height far below 100 km; an ECEF point
    // on Earth breaks at least one of those (its norm is ~6,370 km).
    const bool llh = std::fabs(a) <= 90.0 && std::fabs(b) <= 360.0 && std::fabs(c) < 1e5;
    const bool ecef = !llh;
    truth.epochs.push_back(
        {GnssTime{}, ecef ? Eigen::Vector3d(a, b, c) : llh_deg_to_ecef(a, b, c)});
    return truth;
  }
  return Error{"static position: empty file"};
}

void sort_unique(Truth* truth) {
  std::stable_sort(truth->epochs.begin(), truth->epochs.end(),
                   [](const TruthEpoch& a, const TruthEpoch& b) { return a.t < b.t; });
  truth->epochs.erase(
      std::unique(truth->epochs.begin(), truth->epochs.end(),
                  [](const TruthEpoch& a, const TruthEpoch& b) { return a.t == b.t; }),
      truth->epochs.end());
}

}  // namespace

std::string_view to_string(TruthFormat f) {
  switch (f) {
    case TruthFormat::kAuto:
      return "auto";
    case TruthFormat::kGraphGnssCsv:
      return "graphgnss-csv";
    case TruthFormat::kPpcReferenceCsv:
      return "ppc-csv";
    case TruthFormat::kSpanText:
      return "span-text";
    case TruthFormat::kLibRsfPoint3:
      return "librsf";
    case TruthFormat::kRtklibPos:
      return "pos";
    case TruthFormat::kStaticPoint:
      return "static";
  }
  return "?";
}

std::optional<TruthFormat> truth_format_from_string(std::string_view s) {
  for (TruthFormat f :
       {TruthFormat::kAuto, TruthFormat::kGraphGnssCsv, TruthFormat::kPpcReferenceCsv,
        TruthFormat::kSpanText, TruthFormat::kLibRsfPoint3, TruthFormat::kRtklibPos,
        TruthFormat::kStaticPoint}) {
    if (to_string(f) == s) return f;
  }
  return std::nullopt;
}

TruthFormat detect_truth_format(std::string_view text) {
  const auto lines = split_lines(text);
  std::vector<std::string_view> content;
  for (std::string_view l : lines) {
    if (!trim(l).empty()) content.push_back(trim(l));
    if (content.size() >= 3) break;
  }
  if (content.empty()) return TruthFormat::kAuto;
  const std::string_view first = content.front();
  if (first.front() == '%') return TruthFormat::kRtklibPos;
  if (first.substr(0, 6) == "point3") return TruthFormat::kLibRsfPoint3;
  if (first.find("TOW") != std::string_view::npos && first.find(',') != std::string_view::npos) {
    return TruthFormat::kPpcReferenceCsv;
  }
  if (first.find("UTCTime") != std::string_view::npos) return TruthFormat::kSpanText;
  if (first.find(',') != std::string_view::npos && all_numeric(split_on(first, ',')) &&
      split_on(first, ',').size() == 5) {
    return TruthFormat::kGraphGnssCsv;
  }
  const auto tok = split_ws(first);
  if (tok.size() == 3 && all_numeric(tok) && content.size() == 1) return TruthFormat::kStaticPoint;
  double c0 = 0.0, week = 0.0, tow = 0.0;
  // SPAN rows start with the UTC time as Unix seconds (~1.6e9), then the GPS week and TOW.
  if (tok.size() >= 10 && all_numeric({tok.begin(), tok.begin() + 10}) &&
      parse_double(tok[0], &c0) && parse_double(tok[1], &week) && parse_double(tok[2], &tow) &&
      c0 > 1e8 && week >= 0 && week < 10000 && tow >= 0 && tow < 604800) {
    return TruthFormat::kSpanText;
  }
  // A .pos file whose '%' header was stripped: calendar time, or "week tow lat lon h Q ns".
  if (tok.size() >= 5 && tok[0].find('/') != std::string_view::npos) return TruthFormat::kRtklibPos;
  if (tok.size() >= 7 && all_numeric({tok.begin(), tok.begin() + 7}) &&
      parse_double(tok[0], &week) && parse_double(tok[1], &tow) && week >= 0 && week < 10000 &&
      week == std::floor(week) && tow >= 0 && tow <= 604800) {
    return TruthFormat::kRtklibPos;
  }
  return TruthFormat::kAuto;
}

Result<Truth> parse_truth(std::string_view text, const TruthOptions& options) {
  TruthFormat f = options.format;
  if (f == TruthFormat::kAuto) f = detect_truth_format(text);
  Result<Truth> truth = Error{"unrecognised ground-truth format"};
  switch (f) {
    case TruthFormat::kAuto:
      break;
    case TruthFormat::kGraphGnssCsv:
      truth = parse_graph_gnss_csv(text, options);
      break;
    case TruthFormat::kPpcReferenceCsv:
      truth = parse_ppc_csv(text);
      break;
    case TruthFormat::kSpanText:
      truth = parse_span_text(text);
      break;
    case TruthFormat::kLibRsfPoint3:
      truth = parse_librsf(text, options);
      break;
    case TruthFormat::kRtklibPos:
      truth = parse_rtklib_truth(text, options);
      break;
    case TruthFormat::kStaticPoint:
      truth = parse_static(text);
      break;
  }
  if (!truth) return truth;
  if (truth->epochs.empty()) return Error{std::string(to_string(f)) + ": no epochs"};
  sort_unique(&*truth);
  return truth;
}

Result<Truth> read_truth_file(const std::string& path, const TruthOptions& options) {
  Result<std::string> text = read_file(path);
  if (!text) return Error{path + ": " + text.error().message};
  Result<Truth> truth = parse_truth(*text, options);
  if (!truth) return Error{path + ": " + truth.error().message};
  return truth;
}

namespace {

Result<GnssTime> parse_rinex_time_record(std::string_view line) {
  int y = 0, mo = 0, d = 0, h = 0, mi = 0;
  double s = 0.0;
  const std::string fields(line.substr(0, std::min<std::size_t>(43, line.size())));
  if (std::sscanf(fields.c_str(), "%d %d %d %d %d %lf", &y, &mo, &d, &h, &mi, &s) != 6) {
    return Error{"RINEX: bad TIME OF FIRST/LAST OBS record"};
  }
  const std::string_view sys = line.size() >= 51 ? trim(line.substr(48, 3)) : std::string_view{};
  TimeSystem ts = TimeSystem::kGpst;  // RINEX default for GPS and mixed files
  if (sys == "GLO")
    ts = TimeSystem::kUtc;  // RINEX "GLO" epochs are tagged in UTC(SU)
  else if (sys == "BDT")
    ts = TimeSystem::kBdt;
  const CalendarTime cal{y, mo, d, h, mi, s};
  GnssTime t = from_calendar(cal, ts);
  return t;
}

}  // namespace

Result<ObsSpan> parse_rinex_obs_span(std::string_view text) {
  std::optional<GnssTime> first, last;
  for (std::string_view line : split_lines(text)) {
    if (line.size() < 61) {
      continue;
    }
    const std::string_view label = trim(line.substr(60));
    if (label == "TIME OF FIRST OBS" || label == "TIME OF LAST OBS") {
      Result<GnssTime> t = parse_rinex_time_record(line);
      if (!t) return t.error();
      (label == "TIME OF FIRST OBS" ? first : last) = *t;
    } else if (label == "END OF HEADER") {
      break;
    }
  }
  if (!first) return Error{"RINEX obs header has no TIME OF FIRST OBS"};
  return ObsSpan{*first, last};
}

Result<ObsSpan> read_rinex_obs_span(const std::string& path) {
  Result<std::string> text = read_file(path);
  if (!text) return Error{path + ": " + text.error().message};
  Result<ObsSpan> span = parse_rinex_obs_span(*text);
  if (!span) return Error{path + ": " + span.error().message};
  return span;
}

Result<GnssTime> parse_time_spec(const std::string& spec) {
  std::error_code ec;
  if (std::filesystem::is_regular_file(spec, ec)) {
    Result<ObsSpan> span = read_rinex_obs_span(spec);
    if (!span) return span.error();
    return span->first;
  }
  std::string s = spec;
  if (s.size() >= 10 && (s[4] == '/' || s[4] == '-')) {
    for (char& c : s) {
      if (c == '-') c = '/';
      if (c == 'T') c = ' ';
    }
    int y = 0, mo = 0, d = 0, h = 0, mi = 0;
    double sec = 0.0;
    const int n = std::sscanf(s.c_str(), "%d/%d/%d %d:%d:%lf", &y, &mo, &d, &h, &mi, &sec);
    if (n < 3) return Error{"time '" + spec + "': expected YYYY/MM/DD hh:mm:ss"};
    return from_calendar(CalendarTime{y, mo, d, h, mi, sec}, TimeSystem::kGpst);
  }
  std::replace(s.begin(), s.end(), ',', ' ');
  std::replace(s.begin(), s.end(), ':', ' ');
  const auto tok = split_ws(s);
  double week = 0.0, tow = 0.0;
  if (tok.size() != 2 || !parse_double(tok[0], &week) || !parse_double(tok[1], &tow)) {
    return Error{"time '" + spec +
                 "': expected WEEK,TOW or YYYY/MM/DD hh:mm:ss or a RINEX obs file"};
  }
  return GnssTime::from_week_tow(static_cast<int>(std::lround(week)), tow);
}

}  // namespace canyon
