// KML footprint and OBJ LOD1 mesh import into the simulator's extruded-prism scene.
#include "tools/sim/building_import.h"

#include <GeographicLib/LocalCartesian.hpp>
#include <GeographicLib/TransverseMercator.hpp>
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "drivers/io/file_reader.h"

namespace canyon::sim {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Footprint vertices closer than this are one vertex; rings enclosing less area are not a
// building (digitising slips, slivers between touching blocks).
constexpr double kSameVertexM = 1e-3;
constexpr double kMinAreaM2 = 0.01;

// Incremental "offset -> line" for error messages: offsets are asked in increasing order.
class LineCounter {
 public:
  explicit LineCounter(std::string_view text) : text_(text) {}
  int line_at(std::size_t pos) {
    if (pos < pos_) {
      pos_ = 0;
      line_ = 1;
    }
    pos = std::min(pos, text_.size());
    line_ += static_cast<int>(std::count(text_.begin() + static_cast<std::ptrdiff_t>(pos_),
                                         text_.begin() + static_cast<std::ptrdiff_t>(pos), '\n'));
    pos_ = pos;
    return line_;
  }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  int line_ = 1;
};

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f'; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

bool parse_double(std::string_view s, double* out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(*out);
}

// Removes the closing repeat and consecutive duplicates, makes the ring counter-clockwise.
// False when fewer than 3 vertices or no area remain.
bool clean_footprint(std::vector<Eigen::Vector2d>* ring) {
  std::vector<Eigen::Vector2d>& r = *ring;
  std::vector<Eigen::Vector2d> out;
  out.reserve(r.size());
  for (const Eigen::Vector2d& v : r) {
    if (out.empty() || (v - out.back()).norm() > kSameVertexM) out.push_back(v);
  }
  while (out.size() > 1 && (out.front() - out.back()).norm() <= kSameVertexM) out.pop_back();
  if (out.size() < 3) return false;
  double area2 = 0.0;
  for (std::size_t i = 0, j = out.size() - 1; i < out.size(); j = i++) {
    area2 += out[j].x() * out[i].y() - out[i].x() * out[j].y();
  }
  if (std::fabs(0.5 * area2) < kMinAreaM2) return false;
  if (area2 < 0.0) std::reverse(out.begin(), out.end());
  r = std::move(out);
  return true;
}

// ---- KML --------------------------------------------------------------------------------------

enum class AltitudeMode : std::uint8_t { kClampToGround, kRelativeToGround, kAbsolute, kOther };

struct PendingRing {
  std::vector<Eigen::Vector3d> lon_lat_h;  // degrees, degrees, metres
  int line = 0;
};

// Local name of a tag: "kml:Placemark" -> "Placemark".
std::string_view local_name(std::string_view qname) {
  const std::size_t colon = qname.rfind(':');
  return colon == std::string_view::npos ? qname : qname.substr(colon + 1);
}

}  // namespace

std::vector<Building> ImportReport::scene_buildings() const {
  std::vector<Building> out;
  out.reserve(buildings.size());
  for (const ImportedBuilding& b : buildings) out.push_back(b.building);
  return out;
}

Result<ImportReport> read_kml_buildings(const std::string& path,
                                        const Eigen::Vector3d& origin_llh) {
  Result<std::string> bytes = read_file(path);
  if (!bytes) return Error{path + ": " + bytes.error().message};
  return parse_kml_buildings(*bytes, path, origin_llh);
}

Result<ImportReport> parse_kml_buildings(std::string_view text, const std::string& path,
                                         const Eigen::Vector3d& origin_llh) {
  LineCounter lines(text);
  const double h0 = origin_llh.z();
  const GeographicLib::LocalCartesian enu(origin_llh.x() * kRadToDeg, origin_llh.y() * kRadToDeg,
                                          h0, GeographicLib::Geocentric::WGS84());
  ImportReport rep;

  // Parser state: which elements we are inside (counts, since KML nests freely).
  int placemark_depth = 0, outer_depth = 0, inner_depth = 0, linestring_depth = 0;
  int polygon_depth = 0, name_depth = 0;
  std::string placemark_name;
  bool name_taken = false;
  AltitudeMode mode = AltitudeMode::kClampToGround;
  std::vector<PendingRing> pending;
  std::size_t text_start = 0;  // content start of <coordinates>, <altitudeMode>, <name>
  std::string_view open_text_tag;
  int geometry_line = 0;

  auto finish_geometry = [&](int line) -> Result<bool> {
    for (PendingRing& ring : pending) {
      ++rep.rings;
      if (ring.lon_lat_h.size() >= 2 &&
          (ring.lon_lat_h.front() - ring.lon_lat_h.back()).head<2>().norm() > 1e-12) {
        ++rep.rings_closed_here;  // clean_footprint treats every ring as closed
      }
      if (mode == AltitudeMode::kClampToGround) {
        return Error{path + ":" + std::to_string(ring.line) + ": placemark '" + placemark_name +
                     "': altitudeMode clampToGround (the KML default) gives no roof height; "
                     "need absolute or relativeToGround"};
      }
      if (mode == AltitudeMode::kOther) {
        return Error{path + ":" + std::to_string(line) + ": placemark '" + placemark_name +
                     "': unsupported altitudeMode (absolute or relativeToGround)"};
      }
      double top_m = -std::numeric_limits<double>::infinity();
      ImportedBuilding b;
      b.name = placemark_name;
      b.source_line = ring.line;
      b.base_h_m = kNaN;
      b.own_height_m = kNaN;
      std::vector<Eigen::Vector2d> fp;
      fp.reserve(ring.lon_lat_h.size());
      for (const Eigen::Vector3d& v : ring.lon_lat_h) {
        top_m = std::max(top_m, v.z());
        double x = 0, y = 0, z = 0;
        // Footprints on the origin's ground: the vertical walls stand on z = 0.
        enu.Forward(v.y(), v.x(), h0, x, y, z);
        fp.emplace_back(x, y);
      }
      if (mode == AltitudeMode::kAbsolute) {
        b.roof_h_m = top_m;
        b.building.height_m = top_m - h0;
      } else {
        b.roof_h_m = h0 + top_m;
        b.building.height_m = top_m;
      }
      if (!clean_footprint(&fp)) {
        ++rep.degenerate;
        continue;
      }
      if (!(b.building.height_m > 0.0)) {
        ++rep.below_ground;
        continue;
      }
      b.building.footprint_m = std::move(fp);
      rep.buildings.push_back(std::move(b));
    }
    pending.clear();
    return true;
  };

  std::size_t i = 0;
  while (i < text.size()) {
    const std::size_t lt = text.find('<', i);
    if (lt == std::string_view::npos) break;
    if (text.compare(lt, 4, "<!--") == 0) {
      const std::size_t end = text.find("-->", lt + 4);
      if (end == std::string_view::npos) {
        return Error{path + ":" + std::to_string(lines.line_at(lt)) + ": unterminated comment"};
      }
      i = end + 3;
      continue;
    }
    if (text.compare(lt, 9, "<![CDATA[") == 0) {
      const std::size_t end = text.find("]]>", lt + 9);
      if (end == std::string_view::npos) {
        return Error{path + ":" + std::to_string(lines.line_at(lt)) + ": unterminated CDATA"};
      }
      i = end + 3;
      continue;
    }
    const std::size_t gt = text.find('>', lt + 1);
    if (gt == std::string_view::npos) {
      return Error{path + ":" + std::to_string(lines.line_at(lt)) + ": unterminated tag"};
    }
    i = gt + 1;
    std::string_view tag = text.substr(lt + 1, gt - lt - 1);
    if (tag.empty() || tag.front() == '?' || tag.front() == '!') continue;
    const bool closing = tag.front() == '/';
    if (closing) tag.remove_prefix(1);
    const bool self_closing = !closing && tag.back() == '/';
    std::size_t name_end = 0;
    while (name_end < tag.size() && !is_space(tag[name_end]) && tag[name_end] != '/') ++name_end;
    const std::string_view name = local_name(tag.substr(0, name_end));
    if (self_closing) continue;

    if (!closing) {
      if (name == "Placemark") {
        ++placemark_depth;
        if (placemark_depth == 1) {
          ++rep.placemarks;
          placemark_name.clear();
          name_taken = false;
        }
      } else if (name == "outerBoundaryIs") {
        ++outer_depth;
      } else if (name == "innerBoundaryIs") {
        ++inner_depth;
      } else if (name == "LineString" || name == "LinearRing" || name == "Polygon") {
        if (name == "LineString") ++linestring_depth;
        if (name == "Polygon") ++polygon_depth;
        if (name != "LinearRing" && linestring_depth + polygon_depth == 1) {
          mode = AltitudeMode::kClampToGround;
          geometry_line = lines.line_at(lt);
        }
      } else if (name == "name") {
        ++name_depth;
      }
      if (name == "coordinates" || name == "altitudeMode" || name == "name") {
        text_start = i;
        open_text_tag = name;
      }
      continue;
    }

    // Closing tags.
    if (name == open_text_tag &&
        (name == "coordinates" || name == "altitudeMode" || name == "name")) {
      const std::string_view content = text.substr(text_start, lt - text_start);
      open_text_tag = {};
      if (name == "name") {
        --name_depth;
        if (placemark_depth > 0 && !name_taken) {
          placemark_name = std::string(trim(content));
          name_taken = true;
        }
        continue;
      }
      if (name == "altitudeMode") {
        const std::string_view m = trim(content);
        mode = m == "absolute"           ? AltitudeMode::kAbsolute
               : m == "relativeToGround" ? AltitudeMode::kRelativeToGround
               : m == "clampToGround"    ? AltitudeMode::kClampToGround
                                         : AltitudeMode::kOther;
        continue;
      }
      // <coordinates>: a footprint when it is a LineString's or an outer boundary's.
      const bool wanted = placemark_depth > 0 && inner_depth == 0 &&
                          (outer_depth > 0 || (linestring_depth > 0 && polygon_depth == 0));
      if (!wanted) continue;
      PendingRing ring;
      ring.line = lines.line_at(text_start);
      std::size_t p = 0;
      while (p < content.size()) {
        while (p < content.size() && is_space(content[p])) ++p;
        if (p >= content.size()) break;
        std::size_t q = p;
        while (q < content.size() && !is_space(content[q])) ++q;
        const std::string_view tuple = content.substr(p, q - p);
        std::array<double, 3> c{0.0, 0.0, 0.0};
        int n = 0;
        std::size_t a = 0;
        bool ok = true;
        while (ok && a <= tuple.size()) {
          std::size_t comma = tuple.find(',', a);
          if (comma == std::string_view::npos) comma = tuple.size();
          if (n >= 3 ||
              !parse_double(tuple.substr(a, comma - a), &c[static_cast<std::size_t>(n)])) {
            ok = false;
            break;
          }
          ++n;
          a = comma + 1;
        }
        const int line = lines.line_at(text_start + p);
        if (!ok || n < 2) {
          return Error{path + ":" + std::to_string(line) + ": placemark '" + placemark_name +
                       "': bad coordinate tuple '" + std::string(tuple) +
                       "' (expected lon,lat[,h])"};
        }
        if (std::fabs(c[1]) > 90.0 || std::fabs(c[0]) > 180.0 || std::fabs(c[2]) > 1e4) {
          return Error{path + ":" + std::to_string(line) + ": placemark '" + placemark_name +
                       "': coordinate '" + std::string(tuple) +
                       "' is not lon,lat in degrees with a height within 10 km"};
        }
        ring.lon_lat_h.emplace_back(c[0], c[1], c[2]);
        p = q;
      }
      if (ring.lon_lat_h.empty()) {
        return Error{path + ":" + std::to_string(ring.line) + ": placemark '" + placemark_name +
                     "': empty <coordinates>"};
      }
      pending.push_back(std::move(ring));
      continue;
    }
    if (name == "Placemark") {
      placemark_depth = std::max(0, placemark_depth - 1);
    } else if (name == "outerBoundaryIs") {
      outer_depth = std::max(0, outer_depth - 1);
    } else if (name == "innerBoundaryIs") {
      inner_depth = std::max(0, inner_depth - 1);
    } else if (name == "LineString" || name == "Polygon") {
      if (name == "LineString") linestring_depth = std::max(0, linestring_depth - 1);
      if (name == "Polygon") polygon_depth = std::max(0, polygon_depth - 1);
      if (linestring_depth + polygon_depth == 0) {
        Result<bool> r = finish_geometry(geometry_line);
        if (!r) return r.error();
      }
    }
  }
  if (rep.buildings.empty()) {
    return Error{path +
                 ": no building footprint (Placemark LineString or Polygon outer "
                 "boundary with coordinates) found"};
  }
  return rep;
}

Result<std::vector<Building>> import_kml(const std::string& path,
                                         const Eigen::Vector3d& origin_llh) {
  Result<ImportReport> r = read_kml_buildings(path, origin_llh);
  if (!r) return r.error();
  return r->scene_buildings();
}

// ---- projected CRS ----------------------------------------------------------------------------

Result<ProjectedCrs> projected_crs(int epsg) {
  // Japan Plane Rectangular CS origins (lat deg, lon deg + min / 60), zones I..XIX.
  static constexpr std::array<std::array<double, 3>, 19> kJapanZones = {{
      {33, 129, 30}, {33, 131, 0},  {36, 132, 10}, {33, 133, 30}, {36, 134, 20},
      {36, 136, 0},  {36, 137, 10}, {36, 138, 30}, {36, 139, 50}, {40, 140, 50},
      {44, 140, 15}, {44, 142, 15}, {44, 144, 15}, {26, 142, 0},  {26, 127, 30},
      {26, 124, 0},  {26, 131, 0},  {20, 136, 0},  {26, 154, 0},
  }};
  ProjectedCrs c;
  c.epsg = epsg;
  if (epsg >= 6669 && epsg <= 6687) {
    const auto& z = kJapanZones[static_cast<std::size_t>(epsg - 6669)];
    c.lat0_deg = z[0];
    c.lon0_deg = z[1] + z[2] / 60.0;
    c.k0 = 0.9999;
    return c;
  }
  const bool north = epsg >= 32601 && epsg <= 32660;
  const bool south = epsg >= 32701 && epsg <= 32760;
  if (north || south) {
    const int zone = epsg % 100;
    c.lat0_deg = 0.0;
    c.lon0_deg = -183.0 + 6.0 * zone;
    c.k0 = 0.9996;
    c.false_easting_m = 500000.0;
    c.false_northing_m = south ? 10000000.0 : 0.0;
    return c;
  }
  return Error{"EPSG:" + std::to_string(epsg) +
               " not supported (JGD2011 Japan Plane Rectangular 6669-6687, WGS 84 UTM "
               "32601-32660 / 32701-32760)"};
}

namespace {

// GRS80 for JGD2011; WGS84 for UTM (the flattenings differ in the 10th digit: 0.1 mm).
const GeographicLib::TransverseMercator& projection_of(const ProjectedCrs& crs) {
  static const GeographicLib::TransverseMercator kJgd(6378137.0, 1.0 / 298.257222101, 0.9999);
  static const GeographicLib::TransverseMercator kUtm(6378137.0, 1.0 / 298.257223563, 0.9996);
  return crs.epsg >= 32601 ? kUtm : kJgd;
}

double origin_northing(const ProjectedCrs& crs) {
  double x = 0, y = 0;
  projection_of(crs).Forward(crs.lon0_deg, crs.lat0_deg, crs.lon0_deg, x, y);
  return y;
}

}  // namespace

Eigen::Vector2d grid_to_geodetic_deg(const ProjectedCrs& crs, double easting_m, double northing_m) {
  double lat = 0, lon = 0;
  projection_of(crs).Reverse(crs.lon0_deg, easting_m - crs.false_easting_m,
                             northing_m - crs.false_northing_m + origin_northing(crs), lat, lon);
  return {lat, lon};
}

Eigen::Vector2d geodetic_to_grid(const ProjectedCrs& crs, double lat_deg, double lon_deg) {
  double x = 0, y = 0;
  projection_of(crs).Forward(crs.lon0_deg, lat_deg, lon_deg, x, y);
  return {x + crs.false_easting_m, y - origin_northing(crs) + crs.false_northing_m};
}

// ---- OBJ --------------------------------------------------------------------------------------

namespace {

struct KeyHash {
  std::size_t operator()(const std::array<std::int64_t, 3>& k) const {
    std::uint64_t h = 1469598103934665603ULL;
    for (std::int64_t v : k) {
      h ^= static_cast<std::uint64_t>(v) + 0x9E3779B97F4A7C15ULL + (h << 6) + (h >> 2);
    }
    return static_cast<std::size_t>(h);
  }
};

int find_root(std::vector<int>* parent, int a) {
  std::vector<int>& p = *parent;
  while (p[static_cast<std::size_t>(a)] != a) {
    p[static_cast<std::size_t>(a)] = p[static_cast<std::size_t>(p[static_cast<std::size_t>(a)])];
    a = p[static_cast<std::size_t>(a)];
  }
  return a;
}

struct Triangle {
  std::array<int, 3> v{};  // welded vertex indices
  int line = 0;
};

}  // namespace

Result<ImportReport> read_obj_buildings(const std::string& path, int epsg,
                                        const Eigen::Vector3d& origin_llh, double geoid_offset_m) {
  Result<ProjectedCrs> crs = projected_crs(epsg);
  if (!crs) return Error{path + ": " + crs.error().message};
  if (!(std::fabs(geoid_offset_m) <= 200.0)) {
    return Error{path + ": geoid offset " + std::to_string(geoid_offset_m) +
                 " m outside [-200, 200] m"};
  }
  Result<std::string> bytes = read_file(path);
  if (!bytes) return Error{path + ": " + bytes.error().message};
  return parse_obj_buildings(*bytes, path, epsg, origin_llh, geoid_offset_m);
}

Result<ImportReport> parse_obj_buildings(std::string_view text, const std::string& path, int epsg,
                                         const Eigen::Vector3d& origin_llh, double geoid_offset_m) {
  Result<ProjectedCrs> crs = projected_crs(epsg);
  if (!crs) return Error{path + ": " + crs.error().message};
  if (!(std::fabs(geoid_offset_m) <= 200.0)) {
    return Error{path + ": geoid offset " + std::to_string(geoid_offset_m) +
                 " m outside [-200, 200] m"};
  }
  std::vector<Eigen::Vector3d> welded;  // grid easting, northing, orthometric height
  std::vector<int> weld_of;             // OBJ vertex (0-based) -> welded index
  std::unordered_map<std::array<std::int64_t, 3>, int, KeyHash> weld_index;
  std::vector<Triangle> tris;
  std::vector<int> face;
  ImportReport rep;

  int line_no = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    std::string_view line = text.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    line = trim(line);
    if (line.size() < 2 || line[0] == '#') continue;
    const bool is_v = line[0] == 'v' && is_space(line[1]);
    const bool is_f = line[0] == 'f' && is_space(line[1]);
    if (!is_v && !is_f) continue;  // vt, vn, o, g, s, usemtl, mtllib, l ...: not geometry we use
    std::string_view rest = trim(line.substr(2));
    auto where = [&]() { return path + ":" + std::to_string(line_no) + ": "; };
    if (is_v) {
      std::array<double, 3> c{};
      for (int k = 0; k < 3; ++k) {
        std::size_t q = 0;
        while (q < rest.size() && !is_space(rest[q])) ++q;
        if (q == 0 || !parse_double(rest.substr(0, q), &c[static_cast<std::size_t>(k)])) {
          return Error{where() + "vertex needs 3 numbers: '" + std::string(line) + "'"};
        }
        rest = trim(rest.substr(q));
      }
      // Grid coordinates beyond 10,000 km or heights beyond 10 km are no building.
      if (std::fabs(c[0]) > 1e7 || std::fabs(c[1]) > 2e7 || std::fabs(c[2]) > 1e4) {
        return Error{where() + "vertex outside any projected grid: '" + std::string(line) + "'"};
      }
      // Weld at 1 mm: FME writes each prism's own vertices, touching blocks repeat positions.
      const std::array<std::int64_t, 3> key = {
          std::llround(c[0] * 1000.0), std::llround(c[1] * 1000.0), std::llround(c[2] * 1000.0)};
      auto [it, inserted] = weld_index.try_emplace(key, static_cast<int>(welded.size()));
      if (inserted) welded.emplace_back(c[0], c[1], c[2]);
      weld_of.push_back(it->second);
      continue;
    }
    face.clear();
    while (!rest.empty()) {
      std::size_t q = 0;
      while (q < rest.size() && !is_space(rest[q])) ++q;
      std::string_view tok = rest.substr(0, q);
      rest = trim(rest.substr(q));
      const std::size_t slash = tok.find('/');
      if (slash != std::string_view::npos) tok = tok.substr(0, slash);
      long long idx = 0;
      const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), idx);
      if (r.ec != std::errc() || r.ptr != tok.data() + tok.size() || idx == 0) {
        return Error{where() + "bad face vertex index '" + std::string(tok) + "'"};
      }
      const long long n = static_cast<long long>(weld_of.size());
      const long long zero_based = idx > 0 ? idx - 1 : n + idx;
      if (zero_based < 0 || zero_based >= n) {
        return Error{where() + "face vertex " + std::to_string(idx) + " not defined (" +
                     std::to_string(n) + " vertices so far)"};
      }
      face.push_back(weld_of[static_cast<std::size_t>(zero_based)]);
    }
    if (face.size() < 3) return Error{where() + "face with fewer than 3 vertices"};
    for (std::size_t k = 1; k + 1 < face.size(); ++k) {
      tris.push_back(Triangle{{face[0], face[k], face[k + 1]}, line_no});
    }
  }
  rep.faces = static_cast<int>(tris.size());
  if (tris.empty()) return Error{path + ": no faces"};

  // Connected components over shared (welded) vertices.
  std::vector<int> parent(welded.size());
  std::iota(parent.begin(), parent.end(), 0);
  for (const Triangle& t : tris) {
    const int a = find_root(&parent, t.v[0]);
    for (int k = 1; k < 3; ++k) {
      const int b = find_root(&parent, t.v[static_cast<std::size_t>(k)]);
      if (a != b) parent[static_cast<std::size_t>(b)] = a;
    }
  }
  std::unordered_map<int, int> component_of_root;
  std::vector<std::vector<int>> components;  // triangle indices
  for (int i = 0; i < static_cast<int>(tris.size()); ++i) {
    const int root = find_root(&parent, tris[static_cast<std::size_t>(i)].v[0]);
    auto [it, inserted] = component_of_root.try_emplace(root, static_cast<int>(components.size()));
    if (inserted) components.emplace_back();
    components[static_cast<std::size_t>(it->second)].push_back(i);
  }
  rep.components = static_cast<int>(components.size());

  const double h0 = origin_llh.z();
  const GeographicLib::LocalCartesian enu(origin_llh.x() * kRadToDeg, origin_llh.y() * kRadToDeg,
                                          h0, GeographicLib::Geocentric::WGS84());
  struct UpFace {
    double z = 0.0;
    int tri = 0;
  };
  std::vector<UpFace> up;
  std::unordered_map<std::uint64_t, int> directed;  // edge (a, b) -> count in this group
  auto edge_key = [](int a, int b) {
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) |
           static_cast<std::uint32_t>(b);
  };
  for (std::size_t c = 0; c < components.size(); ++c) {
    const std::vector<int>& comp = components[c];
    double base = std::numeric_limits<double>::infinity();
    up.clear();
    for (int ti : comp) {
      const Triangle& t = tris[static_cast<std::size_t>(ti)];
      const Eigen::Vector3d& a = welded[static_cast<std::size_t>(t.v[0])];
      const Eigen::Vector3d& b = welded[static_cast<std::size_t>(t.v[1])];
      const Eigen::Vector3d& d = welded[static_cast<std::size_t>(t.v[2])];
      base = std::min({base, a.z(), b.z(), d.z()});
      const Eigen::Vector3d n = (b - a).cross(d - a);
      const double len = n.norm();
      // Roof faces: normal within ~8 deg of straight up (LOD1 roofs are flat).
      if (len > 1e-9 && n.z() > 0.99 * len) up.push_back({(a.z() + b.z() + d.z()) / 3.0, ti});
    }
    std::sort(up.begin(), up.end(), [](const UpFace& x, const UpFace& y) { return x.z < y.z; });
    std::size_t g0 = 0;
    while (g0 < up.size()) {
      // One roof level: faces within 5 cm of the previous one.
      std::size_t g1 = g0 + 1;
      while (g1 < up.size() && up[g1].z - up[g1 - 1].z < 0.05) ++g1;
      directed.clear();
      double z_sum = 0.0;
      for (std::size_t k = g0; k < g1; ++k) {
        const Triangle& t = tris[static_cast<std::size_t>(up[k].tri)];
        z_sum += up[k].z;
        for (int e = 0; e < 3; ++e) {
          ++directed[edge_key(t.v[static_cast<std::size_t>(e)],
                              t.v[static_cast<std::size_t>((e + 1) % 3)])];
        }
      }
      const double roof_z = z_sum / static_cast<double>(g1 - g0);
      const int first_line = tris[static_cast<std::size_t>(up[g0].tri)].line;
      // Boundary edges: an edge whose reverse no face of the level uses.
      std::unordered_map<int, std::vector<int>> next_of;
      for (const auto& [key, count] : directed) {
        const int a = static_cast<int>(key >> 32);
        const int b = static_cast<int>(key & 0xFFFFFFFFULL);
        if (directed.count(edge_key(b, a)) != 0) continue;
        for (int k = 0; k < count; ++k) next_of[a].push_back(b);
      }
      // Chain the boundary edges into rings.
      while (!next_of.empty()) {
        auto start_it = next_of.begin();
        const int start = start_it->first;
        std::vector<int> ring{start};
        int cur = start;
        for (std::size_t guard = 0; guard <= directed.size() + 1; ++guard) {
          auto it = next_of.find(cur);
          if (it == next_of.end()) break;
          const int nxt = it->second.back();
          it->second.pop_back();
          if (it->second.empty()) next_of.erase(it);
          if (nxt == start) break;
          ring.push_back(nxt);
          cur = nxt;
        }
        if (ring.size() < 3) {
          ++rep.degenerate;
          continue;
        }
        double area2 = 0.0;
        for (std::size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
          const Eigen::Vector3d& p = welded[static_cast<std::size_t>(ring[j])];
          const Eigen::Vector3d& q = welded[static_cast<std::size_t>(ring[i])];
          area2 += p.x() * q.y() - q.x() * p.y();
        }
        if (area2 <= 0.0) continue;  // a hole (courtyard) of the level: filled
        ImportedBuilding b;
        b.name = "component " + std::to_string(c + 1);
        b.source_line = first_line;
        b.base_h_m = base + geoid_offset_m;
        b.roof_h_m = roof_z + geoid_offset_m;
        b.own_height_m = roof_z - base;
        b.building.height_m = b.roof_h_m - h0;
        std::vector<Eigen::Vector2d> fp;
        fp.reserve(ring.size());
        for (int vi : ring) {
          const Eigen::Vector3d& g = welded[static_cast<std::size_t>(vi)];
          const Eigen::Vector2d ll = grid_to_geodetic_deg(*crs, g.x(), g.y());
          double x = 0, y = 0, z = 0;
          enu.Forward(ll.x(), ll.y(), h0, x, y, z);
          fp.emplace_back(x, y);
        }
        if (!clean_footprint(&fp)) {
          ++rep.degenerate;
          continue;
        }
        if (!(b.building.height_m > 0.0)) {
          ++rep.below_ground;
          continue;
        }
        b.building.footprint_m = std::move(fp);
        rep.buildings.push_back(std::move(b));
      }
      g0 = g1;
    }
  }
  if (rep.buildings.empty()) {
    return Error{path +
                 ": no building prism (no upward-facing roof faces above the origin's "
                 "ground)"};
  }
  return rep;
}

Result<std::vector<Building>> import_obj(const std::string& path, int epsg,
                                         const Eigen::Vector3d& origin_llh, double geoid_offset_m) {
  Result<ImportReport> r = read_obj_buildings(path, epsg, origin_llh, geoid_offset_m);
  if (!r) return r.error();
  return r->scene_buildings();
}

}  // namespace canyon::sim
