// Scene ray casting: 2-D grid traversal over extruded buildings and trees, oriented bus boxes,
// the ground plane, and image-method facade reflections.
#include "tools/sim/scene.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <limits>

namespace canyon::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kEps_m = 1e-6;  // rays start this far off a surface they leave

constexpr float kTreeReflectivity = 0.3F;
constexpr float kGroundReflectivity = 0.15F;
constexpr float kBusReflectivity = 0.6F;

std::uint64_t splitmix(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

double unit_from(std::uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

bool point_in_polygon(const std::vector<Eigen::Vector2d>& poly, double x, double y) {
  bool inside = false;
  const std::size_t n = poly.size();
  for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[j];
    if ((a.y() > y) != (b.y() > y) && x < (b.x() - a.x()) * (y - a.y()) / (b.y() - a.y()) + a.x()) {
      inside = !inside;
    }
  }
  return inside;
}

// Parameter interval where the ray is inside the vertical infinite cylinder (centre c, radius
// r); false when it misses (or runs parallel to the axis outside it).
bool cylinder_interval(const Eigen::Vector2d& c, double r, const Eigen::Vector3d& o,
                       const Eigen::Vector3d& d, double* s0, double* s1) {
  const double ox = o.x() - c.x(), oy = o.y() - c.y();
  const double a = d.x() * d.x() + d.y() * d.y();
  const double cc = ox * ox + oy * oy - r * r;
  if (a < 1e-18) {
    if (cc > 0.0) return false;
    *s0 = -kInf;
    *s1 = kInf;
    return true;
  }
  const double b = ox * d.x() + oy * d.y();
  const double disc = b * b - a * cc;
  if (disc <= 0.0) return false;
  const double q = std::sqrt(disc);
  *s0 = (-b - q) / a;
  *s1 = (-b + q) / a;
  return true;
}

// Interval of the ray between two horizontal planes z0 < z1.
bool slab_z(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double z0, double z1, double* s0,
            double* s1) {
  if (std::fabs(d.z()) < 1e-18) {
    if (o.z() < z0 || o.z() > z1) return false;
    *s0 = -kInf;
    *s1 = kInf;
    return true;
  }
  const double a = (z0 - o.z()) / d.z(), b = (z1 - o.z()) / d.z();
  *s0 = std::min(a, b);
  *s1 = std::max(a, b);
  return true;
}

Eigen::Vector3d facing(const Eigen::Vector3d& n, const Eigen::Vector3d& d) {
  return n.dot(d) > 0.0 ? Eigen::Vector3d(-n) : n;
}

}  // namespace

bool tree_crown_interval(const Tree& t, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                         double* s0, double* s1) {
  if (t.crown == CrownShape::kSphere) {
    const Eigen::Vector3d c(t.xy_m.x(), t.xy_m.y(), t.crown_center_m);
    const Eigen::Vector3d oc = o - c;
    const double b = oc.dot(d);
    const double disc = b * b - (oc.squaredNorm() - t.crown_radius_m * t.crown_radius_m);
    if (disc <= 0.0) return false;
    const double q = std::sqrt(disc);
    *s0 = -b - q;
    *s1 = -b + q;
    return true;
  }
  double a0 = 0, a1 = 0, z0 = 0, z1 = 0;
  if (!cylinder_interval(t.xy_m, t.crown_radius_m, o, d, &a0, &a1)) return false;
  if (!slab_z(o, d, t.crown_bottom_m, t.crown_top_m, &z0, &z1)) return false;
  *s0 = std::max(a0, z0);
  *s1 = std::min(a1, z1);
  return *s0 < *s1;
}

bool intersect_wall(const Wall& wall, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                    double max_s, double* s) {
  const double dn = dir.x() * wall.normal.x() + dir.y() * wall.normal.y();
  if (std::fabs(dn) < 1e-15) return false;
  const double dist =
      (wall.a_m.x() - origin.x()) * wall.normal.x() + (wall.a_m.y() - origin.y()) * wall.normal.y();
  const double t = dist / dn;
  if (!(t > kEps_m) || t > max_s) return false;
  const double z = origin.z() + t * dir.z();
  if (z < 0.0 || z > wall.height_m) return false;
  const Eigen::Vector2d e = wall.b_m - wall.a_m;
  const double along = ((origin.x() + t * dir.x() - wall.a_m.x()) * e.x() +
                        (origin.y() + t * dir.y() - wall.a_m.y()) * e.y()) /
                       e.squaredNorm();
  if (along < 0.0 || along > 1.0) return false;
  *s = t;
  return true;
}

bool image_reflection(const Wall& wall, const Eigen::Vector3d& p, const Eigen::Vector3d& u,
                      Reflection* out) {
  const Eigen::Vector3d n(wall.normal.x(), wall.normal.y(), 0.0);
  const double d = (p.x() - wall.a_m.x()) * n.x() + (p.y() - wall.a_m.y()) * n.y();
  const double c = u.dot(n);
  if (!(d > 0.0) || !(c > 1e-9)) return false;
  const Eigen::Vector3d image = p - 2.0 * d * n;
  const Eigen::Vector3d r = image + (d / c) * u;
  if (r.z() < 0.0 || r.z() > wall.height_m) return false;
  const Eigen::Vector2d e = wall.b_m - wall.a_m;
  const double along =
      ((r.x() - wall.a_m.x()) * e.x() + (r.y() - wall.a_m.y()) * e.y()) / e.squaredNorm();
  if (along < 0.0 || along > 1.0) return false;
  out->point_m = r;
  out->arrival_dir = (r - p).normalized();
  out->normal = n;
  out->excess_m = 2.0 * d * c;
  out->wall_id = wall.id;
  return true;
}

Scene::Scene(const Scenario& scenario) : trees_(scenario.trees), lanes_(scenario.bus_lanes) {
  Eigen::Vector2d lo(kInf, kInf), hi(-kInf, -kInf);
  for (const Building& b : scenario.buildings) {
    BuildingGeom g;
    g.poly = b.footprint_m;
    g.height_m = b.height_m;
    g.reflectivity = static_cast<float>(b.reflectivity);
    g.lo = g.hi = g.poly.front();
    for (const Eigen::Vector2d& v : g.poly) {
      g.lo = g.lo.cwiseMin(v);
      g.hi = g.hi.cwiseMax(v);
    }
    const std::size_t n = g.poly.size();
    for (std::size_t i = 0; i < n; ++i) {
      Wall w;
      w.a_m = g.poly[i];
      w.b_m = g.poly[(i + 1) % n];
      w.height_m = b.height_m;
      const Eigen::Vector2d e = (w.b_m - w.a_m).normalized();
      w.normal = Eigen::Vector2d(e.y(), -e.x());  // right of the edge: outward for CCW polygons
      w.id = static_cast<int>(walls_.size());
      g.wall_ids.push_back(w.id);
      walls_.push_back(w);
    }
    lo = lo.cwiseMin(g.lo);
    hi = hi.cwiseMax(g.hi);
    max_static_height_m_ = std::max(max_static_height_m_, b.height_m);
    buildings_.push_back(std::move(g));
  }
  for (const Tree& t : trees_) {
    const double r = std::max(t.crown_radius_m, t.trunk_radius_m);
    lo = lo.cwiseMin(t.xy_m - Eigen::Vector2d(r, r));
    hi = hi.cwiseMax(t.xy_m + Eigen::Vector2d(r, r));
    max_static_height_m_ = std::max(max_static_height_m_, t.crown_high_m());
  }
  for (int l = 0; l < static_cast<int>(lanes_.size()); ++l) {
    LaneGeom g;
    const Eigen::Vector2d e = lanes_[l].to_m - lanes_[l].from_m;
    g.length_m = e.norm();
    g.inv_length = 1.0 / g.length_m;
    g.dir = e * g.inv_length;
    const double r = std::hypot(0.5 * lanes_[l].length_m, 0.5 * lanes_[l].width_m);
    g.lo = lanes_[l].from_m.cwiseMin(lanes_[l].to_m) - Eigen::Vector2d(r, r);
    g.hi = lanes_[l].from_m.cwiseMax(lanes_[l].to_m) + Eigen::Vector2d(r, r);
    g.height_m = lanes_[l].height_m;
    lane_geom_.push_back(g);
    for (int k = 0; k < lanes_[l].count; ++k) {
      buses_.push_back(Bus{l, lanes_[l].offset_m + k * lanes_[l].spacing_m});
    }
  }
  if (buildings_.empty() && trees_.empty()) return;
  grid_lo_ = lo - Eigen::Vector2d(1.0, 1.0);
  const Eigen::Vector2d size = hi - lo + Eigen::Vector2d(2.0, 2.0);
  nx_ = std::max(1, static_cast<int>(std::ceil(size.x() / cell_m_)));
  ny_ = std::max(1, static_cast<int>(std::ceil(size.y() / cell_m_)));
  cells_.assign(static_cast<std::size_t>(nx_) * ny_, {});
  auto add = [&](Kind kind, int index, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    const int x0 = std::clamp(static_cast<int>((a.x() - grid_lo_.x()) / cell_m_), 0, nx_ - 1);
    const int x1 = std::clamp(static_cast<int>((b.x() - grid_lo_.x()) / cell_m_), 0, nx_ - 1);
    const int y0 = std::clamp(static_cast<int>((a.y() - grid_lo_.y()) / cell_m_), 0, ny_ - 1);
    const int y1 = std::clamp(static_cast<int>((b.y() - grid_lo_.y()) / cell_m_), 0, ny_ - 1);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x)
        cells_[static_cast<std::size_t>(y) * nx_ + x].push_back({kind, index});
    }
  };
  for (int i = 0; i < static_cast<int>(buildings_.size()); ++i) {
    add(Kind::kBuilding, i, buildings_[i].lo, buildings_[i].hi);
  }
  for (int i = 0; i < static_cast<int>(trees_.size()); ++i) {
    const double r = std::max(trees_[i].crown_radius_m, trees_[i].trunk_radius_m);
    add(Kind::kTree, i, trees_[i].xy_m - Eigen::Vector2d(r, r),
        trees_[i].xy_m + Eigen::Vector2d(r, r));
  }
}

template <typename Visit>
void Scene::traverse(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_s,
                     Visit&& visit) const {
  if (nx_ == 0) return;
  double s0 = 0.0, s1 = max_s;
  const double lo[2] = {grid_lo_.x(), grid_lo_.y()};
  const double hi[2] = {grid_lo_.x() + nx_ * cell_m_, grid_lo_.y() + ny_ * cell_m_};
  for (int a = 0; a < 2; ++a) {
    if (std::fabs(d[a]) < 1e-15) {
      if (o[a] < lo[a] || o[a] > hi[a]) return;
      continue;
    }
    const double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    s0 = std::max(s0, std::min(ta, tb));
    s1 = std::min(s1, std::max(ta, tb));
  }
  // Static objects live between the ground and max_static_height_m_.
  if (d.z() > 0.0) {
    s1 = std::min(s1, (max_static_height_m_ - o.z()) / d.z());
  } else if (d.z() < 0.0) {
    s1 = std::min(s1, -o.z() / d.z());
    if (o.z() > max_static_height_m_) s0 = std::max(s0, (max_static_height_m_ - o.z()) / d.z());
  } else if (o.z() > max_static_height_m_ || o.z() < 0.0) {
    return;
  }
  if (!(s0 <= s1)) return;
  const double px = o.x() + s0 * d.x(), py = o.y() + s0 * d.y();
  int ix = std::clamp(static_cast<int>(std::floor((px - lo[0]) / cell_m_)), 0, nx_ - 1);
  int iy = std::clamp(static_cast<int>(std::floor((py - lo[1]) / cell_m_)), 0, ny_ - 1);
  int step_x = 0, step_y = 0;
  double tmax_x = kInf, tmax_y = kInf, tdelta_x = kInf, tdelta_y = kInf;
  if (d.x() > 1e-15) {
    step_x = 1;
    tmax_x = (lo[0] + (ix + 1) * cell_m_ - o.x()) / d.x();
    tdelta_x = cell_m_ / d.x();
  } else if (d.x() < -1e-15) {
    step_x = -1;
    tmax_x = (lo[0] + ix * cell_m_ - o.x()) / d.x();
    tdelta_x = -cell_m_ / d.x();
  }
  if (d.y() > 1e-15) {
    step_y = 1;
    tmax_y = (lo[1] + (iy + 1) * cell_m_ - o.y()) / d.y();
    tdelta_y = cell_m_ / d.y();
  } else if (d.y() < -1e-15) {
    step_y = -1;
    tmax_y = (lo[1] + iy * cell_m_ - o.y()) / d.y();
    tdelta_y = -cell_m_ / d.y();
  }
  for (;;) {
    const double s_exit = std::min(tmax_x, tmax_y);
    if (!visit(cells_[static_cast<std::size_t>(iy) * nx_ + ix], s_exit)) return;
    if (s_exit >= s1) return;
    if (tmax_x < tmax_y) {
      ix += step_x;
      tmax_x += tdelta_x;
    } else {
      iy += step_y;
      tmax_y += tdelta_y;
    }
    if (ix < 0 || ix >= nx_ || iy < 0 || iy >= ny_) return;
  }
}

bool Scene::hit_building(const BuildingGeom& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                         double max_s, RayHit* hit) const {
  // Bounding-box slab test first: most candidates in a cell are missed.
  double s0 = 0.0, s1 = max_s;
  for (int a = 0; a < 2; ++a) {
    if (std::fabs(d[a]) < 1e-15) {
      if (o[a] < b.lo[a] || o[a] > b.hi[a]) return false;
      continue;
    }
    const double ta = (b.lo[a] - o[a]) / d[a], tb = (b.hi[a] - o[a]) / d[a];
    s0 = std::max(s0, std::min(ta, tb));
    s1 = std::min(s1, std::max(ta, tb));
    if (s0 > s1) return false;
  }
  if (o.z() > b.height_m && d.z() >= 0.0) return false;
  double best = max_s;
  bool found = false;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  Surface surface = Surface::kFacade;
  for (int id : b.wall_ids) {
    double s = 0.0;
    if (intersect_wall(walls_[id], o, d, best, &s)) {
      best = s;
      found = true;
      normal = Eigen::Vector3d(walls_[id].normal.x(), walls_[id].normal.y(), 0.0);
      surface = Surface::kFacade;
    }
  }
  if (std::fabs(d.z()) > 1e-15) {
    const double s = (b.height_m - o.z()) / d.z();
    if (s > kEps_m && s < best && point_in_polygon(b.poly, o.x() + s * d.x(), o.y() + s * d.y())) {
      best = s;
      found = true;
      normal = Eigen::Vector3d::UnitZ();
      surface = Surface::kRoof;
    }
  }
  if (!found) return false;
  hit->range_m = best;
  hit->normal = facing(normal, d);
  hit->surface = surface;
  hit->reflectivity = b.reflectivity;
  return true;
}

bool Scene::hit_tree(const Tree& t, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                     double max_s, double t_s, RayHit* hit) const {
  bool found = false;
  double best = max_s;
  // Trunk: a solid vertical cylinder from the ground to the crown.
  double a0 = 0, a1 = 0, z0 = 0, z1 = 0;
  if (t.trunk_radius_m > 0.0 && cylinder_interval(t.xy_m, t.trunk_radius_m, o, d, &a0, &a1) &&
      slab_z(o, d, 0.0, t.crown_low_m(), &z0, &z1)) {
    const double s = std::max(a0, z0);
    if (s > kEps_m && s < std::min(a1, z1) && s < best) {
      best = s;
      found = true;
      const Eigen::Vector3d p = o + s * d;
      Eigen::Vector3d n(p.x() - t.xy_m.x(), p.y() - t.xy_m.y(), 0.0);
      if (s == z0 && a0 < z0) n = Eigen::Vector3d::UnitZ();
      hit->normal = facing(n.normalized(), d);
    }
  }
  // Crown: a random scatterer. Whether and where a ray returns is a hash of the ray, so a cast
  // is a pure function of its arguments (deterministic and thread-compatible).
  double c0 = 0, c1 = 0;
  if (t.lidar_hit_probability > 0.0 && tree_crown_interval(t, o, d, &c0, &c1)) {
    c0 = std::max(c0, kEps_m);
    c1 = std::min(c1, best);
    if (c1 > c0) {
      const double frac = (c1 - c0) / (2.0 * t.crown_radius_m);
      const double p_hit = 1.0 - std::pow(1.0 - t.lidar_hit_probability, frac);
      std::uint64_t h = splitmix(std::bit_cast<std::uint64_t>(o.x()));
      h = splitmix(h ^ std::bit_cast<std::uint64_t>(o.y()));
      h = splitmix(h ^ std::bit_cast<std::uint64_t>(o.z()));
      h = splitmix(h ^ std::bit_cast<std::uint64_t>(d.x()));
      h = splitmix(h ^ std::bit_cast<std::uint64_t>(d.y()));
      h = splitmix(h ^ std::bit_cast<std::uint64_t>(d.z()));
      h = splitmix(h ^ std::bit_cast<std::uint64_t>(t_s));
      if (unit_from(h) < p_hit) {
        best = c0 + unit_from(splitmix(h)) * (c1 - c0);
        found = true;
        hit->normal = -d;
      }
    }
  }
  if (!found) return false;
  hit->range_m = best;
  hit->surface = Surface::kTree;
  hit->reflectivity = kTreeReflectivity;
  return true;
}

Scene::BusPose Scene::bus_pose(const Bus& b, double t_s) const {
  const BusLane& l = lanes_[b.lane];
  const LaneGeom& g = lane_geom_[b.lane];
  double along = b.offset_m + l.speed_m_s * t_s;
  along -= g.length_m * std::floor(along * g.inv_length);
  BusPose p;
  p.heading = g.dir;
  p.center_m = l.from_m + g.dir * along;
  p.half_length_m = 0.5 * l.length_m;
  p.half_width_m = 0.5 * l.width_m;
  p.height_m = l.height_m;
  return p;
}

std::vector<Scene::BusPose> Scene::buses_at(double t_s) const {
  std::vector<BusPose> out;
  out.reserve(buses_.size());
  for (const Bus& b : buses_) out.push_back(bus_pose(b, t_s));
  return out;
}

bool Scene::cast_buses(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_s, double t_s,
                       RayHit* hit) const {
  bool found = false;
  double best = max_s;
  // Lanes the ray cannot meet within best (2-D box and bus height) skip all their buses.
  std::array<bool, 64> lane_near{};
  const std::size_t n_lanes = std::min<std::size_t>(lane_geom_.size(), lane_near.size());
  for (std::size_t l = 0; l < n_lanes; ++l) {
    const LaneGeom& g = lane_geom_[l];
    double s0 = 0.0, s1 = best;
    bool hit = true;
    for (int a = 0; a < 3 && hit; ++a) {
      const double lo = a < 2 ? g.lo[a] : 0.0, hi = a < 2 ? g.hi[a] : g.height_m;
      if (std::fabs(d[a]) < 1e-15) {
        hit = o[a] >= lo && o[a] <= hi;
        continue;
      }
      const double ta = (lo - o[a]) / d[a], tb = (hi - o[a]) / d[a];
      s0 = std::max(s0, std::min(ta, tb));
      s1 = std::min(s1, std::max(ta, tb));
      hit = s0 <= s1;
    }
    lane_near[l] = hit;
  }
  for (const Bus& bus : buses_) {
    if (static_cast<std::size_t>(bus.lane) < n_lanes && !lane_near[bus.lane]) continue;
    const BusPose b = bus_pose(bus, t_s);
    // Cheap reject: the ray's closest approach to the bus centre (2-D) beyond its half diagonal.
    const double rx = b.center_m.x() - o.x(), ry = b.center_m.y() - o.y();
    const double dxy2 = d.x() * d.x() + d.y() * d.y();
    const double r2 = b.half_length_m * b.half_length_m + b.half_width_m * b.half_width_m;
    if (dxy2 > 1e-18) {
      const double along = std::clamp((rx * d.x() + ry * d.y()) / dxy2, 0.0, best);
      const double cx = rx - along * d.x(), cy = ry - along * d.y();
      if (cx * cx + cy * cy > r2) continue;
    } else if (rx * rx + ry * ry > r2) {
      continue;
    }
    // Ray in the bus frame (x along the heading, y left, z up), then a slab test.
    const Eigen::Vector2d rel(o.x() - b.center_m.x(), o.y() - b.center_m.y());
    const Eigen::Vector2d left(-b.heading.y(), b.heading.x());
    const double lo_[3] = {-b.half_length_m, -b.half_width_m, 0.0};
    const double hi_[3] = {b.half_length_m, b.half_width_m, b.height_m};
    const double ol[3] = {rel.dot(b.heading), rel.dot(left), o.z()};
    const double dl[3] = {d.x() * b.heading.x() + d.y() * b.heading.y(),
                          d.x() * left.x() + d.y() * left.y(), d.z()};
    double s0 = -kInf, s1 = kInf;
    int axis = -1;
    bool miss = false;
    for (int a = 0; a < 3; ++a) {
      if (std::fabs(dl[a]) < 1e-15) {
        if (ol[a] < lo_[a] || ol[a] > hi_[a]) miss = true;
        continue;
      }
      const double ta = (lo_[a] - ol[a]) / dl[a], tb = (hi_[a] - ol[a]) / dl[a];
      const double near = std::min(ta, tb);
      if (near > s0) {
        s0 = near;
        axis = a;
      }
      s1 = std::min(s1, std::max(ta, tb));
    }
    if (miss || axis < 0 || s0 > s1 || !(s0 > kEps_m) || s0 >= best) continue;
    best = s0;
    found = true;
    Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
    if (axis == 0) n = Eigen::Vector3d(b.heading.x(), b.heading.y(), 0.0);
    if (axis == 1) n = Eigen::Vector3d(left.x(), left.y(), 0.0);
    hit->range_m = s0;
    hit->normal = facing(n, d);
    hit->surface = Surface::kBus;
    hit->reflectivity = kBusReflectivity;
  }
  return found;
}

bool Scene::cast(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit,
                 double max_range_m, double t_s, RayHit* hit) const {
  double best = max_range_m;
  bool found = false;
  RayHit h;
  traverse(origin_m, dir_unit, best, [&](const std::vector<Object>& cell, double s_exit) {
    for (const Object& obj : cell) {
      const bool ok = obj.kind == Kind::kBuilding
                          ? hit_building(buildings_[obj.index], origin_m, dir_unit, best, &h)
                          : hit_tree(trees_[obj.index], origin_m, dir_unit, best, t_s, &h);
      if (ok && h.range_m < best) {
        best = h.range_m;
        *hit = h;
        found = true;
      }
    }
    return !(found && best <= s_exit);
  });
  if (cast_buses(origin_m, dir_unit, best, t_s, &h) && h.range_m < best) {
    best = h.range_m;
    *hit = h;
    found = true;
  }
  if (dir_unit.z() < 0.0 && origin_m.z() > 0.0) {
    const double s = -origin_m.z() / dir_unit.z();
    if (s < best) {
      hit->range_m = s;
      hit->normal = Eigen::Vector3d::UnitZ();
      hit->surface = Surface::kGround;
      hit->reflectivity = kGroundReflectivity;
      found = true;
    }
  }
  return found;
}

bool Scene::blocked(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit, double max_s,
                    double t_s) const {
  RayHit h;
  if (cast_buses(origin_m, dir_unit, max_s, t_s, &h)) return true;
  bool any = false;
  traverse(origin_m, dir_unit, max_s, [&](const std::vector<Object>& cell, double) {
    for (const Object& obj : cell) {
      if (obj.kind == Kind::kBuilding &&
          hit_building(buildings_[obj.index], origin_m, dir_unit, max_s, &h)) {
        any = true;
        return false;
      }
    }
    return true;
  });
  return any;
}

bool Scene::first_facade_hit(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit,
                             double max_s, FacadeHit* hit) const {
  double best = max_s;
  int best_wall = -1;
  traverse(origin_m, dir_unit, max_s, [&](const std::vector<Object>& cell, double s_exit) {
    for (const Object& obj : cell) {
      if (obj.kind != Kind::kBuilding) continue;
      for (int id : buildings_[obj.index].wall_ids) {
        double s = 0.0;
        if (intersect_wall(walls_[id], origin_m, dir_unit, best, &s)) {
          best = s;
          best_wall = id;
        }
      }
    }
    // A hit inside this cell is final; one beyond it may still be beaten by a nearer cell's.
    return !(best_wall >= 0 && best <= s_exit);
  });
  if (best_wall < 0) return false;
  hit->range_m = best;
  hit->point_m = origin_m + best * dir_unit;
  hit->wall_id = best_wall;
  return true;
}

double Scene::foliage_loss_db(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit,
                              double max_s) const {
  double loss_db = 0.0;
  for (const Tree& t : trees_) {
    double s0 = 0, s1 = 0;
    if (t.attenuation_db <= 0.0 || !tree_crown_interval(t, origin_m, dir_unit, &s0, &s1)) continue;
    s0 = std::max(s0, 0.0);
    s1 = std::min(s1, max_s);
    if (s1 > s0) loss_db += t.attenuation_db * (s1 - s0) / (2.0 * t.crown_radius_m);
  }
  return loss_db;
}

void Scene::bus_walls(double t_s, std::vector<Wall>* out) const {
  const std::vector<BusPose> poses = buses_at(t_s);
  for (int i = 0; i < static_cast<int>(poses.size()); ++i) {
    const BusPose& b = poses[i];
    const Eigen::Vector2d f = b.heading * b.half_length_m;
    const Eigen::Vector2d l = Eigen::Vector2d(-b.heading.y(), b.heading.x()) * b.half_width_m;
    // Counter-clockwise corners: rear-right, front-right, front-left, rear-left.
    const Eigen::Vector2d c[4] = {b.center_m - f - l, b.center_m + f - l, b.center_m + f + l,
                                  b.center_m - f + l};
    for (int k = 0; k < 4; ++k) {
      Wall w;
      w.a_m = c[k];
      w.b_m = c[(k + 1) % 4];
      w.height_m = b.height_m;
      const Eigen::Vector2d e = (w.b_m - w.a_m).normalized();
      w.normal = Eigen::Vector2d(e.y(), -e.x());
      w.id = -(1 + 4 * i + k);
      out->push_back(w);
    }
  }
}

void Scene::reflections(const Eigen::Vector3d& p, const Eigen::Vector3d& u, double t_s,
                        double max_distance_m, bool with_buses,
                        std::vector<Reflection>* out) const {
  std::vector<Wall> moving;
  if (with_buses) bus_walls(t_s, &moving);
  auto consider = [&](const Wall& w, bool bus) {
    const double d = (p.x() - w.a_m.x()) * w.normal.x() + (p.y() - w.a_m.y()) * w.normal.y();
    if (d <= 0.0 || d > max_distance_m) return;
    Reflection r;
    if (!image_reflection(w, p, u, &r)) return;
    const double leg_m = (r.point_m - p).norm();
    if (leg_m > 2.0 * max_distance_m) return;
    // Both legs must be clear: receiver -> reflection point, and reflection point -> satellite.
    if (blocked(p, r.arrival_dir, leg_m - 1e-3, t_s)) return;
    const Eigen::Vector3d n(w.normal.x(), w.normal.y(), 0.0);
    const Eigen::Vector3d start = r.point_m + 1e-3 * n;
    if (blocked(start, u, kInf, t_s)) return;
    r.foliage_db = foliage_loss_db(p, r.arrival_dir, leg_m) + foliage_loss_db(start, u, kInf);
    r.bus = bus;
    out->push_back(r);
  };
  for (const Wall& w : walls_) consider(w, false);
  for (const Wall& w : moving) consider(w, true);
}

void Scene::double_reflections(const Eigen::Vector3d& p, const Eigen::Vector3d& u, double t_s,
                               double max_distance_m, std::vector<Reflection>* out) const {
  auto mirror = [](const Wall& w, const Eigen::Vector3d& q) {
    const Eigen::Vector3d n(w.normal.x(), w.normal.y(), 0.0);
    const double d = (q.x() - w.a_m.x()) * n.x() + (q.y() - w.a_m.y()) * n.y();
    return Eigen::Vector3d(q - 2.0 * d * n);
  };
  // Where the segment from q along dir (parameter in (0, max_t]) crosses the wall's rectangle.
  auto on_wall = [](const Wall& w, const Eigen::Vector3d& q, const Eigen::Vector3d& dir,
                    double max_t, Eigen::Vector3d* hit) {
    const double dn = dir.x() * w.normal.x() + dir.y() * w.normal.y();
    if (std::fabs(dn) < 1e-12) return false;
    const double t = ((w.a_m.x() - q.x()) * w.normal.x() + (w.a_m.y() - q.y()) * w.normal.y()) / dn;
    if (!(t > 0.0) || t > max_t) return false;
    *hit = q + t * dir;
    if (hit->z() < 0.0 || hit->z() > w.height_m) return false;
    const Eigen::Vector2d e = w.b_m - w.a_m;
    const double along =
        ((hit->x() - w.a_m.x()) * e.x() + (hit->y() - w.a_m.y()) * e.y()) / e.squaredNorm();
    return along >= 0.0 && along <= 1.0;
  };
  std::vector<int> near;
  for (const Wall& w : walls_) {
    const double d = (p.x() - w.a_m.x()) * w.normal.x() + (p.y() - w.a_m.y()) * w.normal.y();
    if (d <= 0.0 || d > max_distance_m) continue;
    // Distance from the receiver to the wall segment, not just its plane.
    const Eigen::Vector2d e = w.b_m - w.a_m;
    const double along = std::clamp(
        ((p.x() - w.a_m.x()) * e.x() + (p.y() - w.a_m.y()) * e.y()) / e.squaredNorm(), 0.0, 1.0);
    const Eigen::Vector2d c = w.a_m + along * e;
    if (std::hypot(p.x() - c.x(), p.y() - c.y()) <= max_distance_m) near.push_back(w.id);
  }
  for (int ia : near) {
    const Wall& a = walls_[ia];
    const Eigen::Vector3d p1 = mirror(a, p);
    for (int ib : near) {
      if (ib == ia) continue;
      const Wall& b = walls_[ib];
      const Eigen::Vector3d nb(b.normal.x(), b.normal.y(), 0.0);
      if (!(u.dot(nb) > 1e-9)) continue;
      // p1 must lie in front of B for a second image behind it.
      const double d1 = (p1.x() - b.a_m.x()) * nb.x() + (p1.y() - b.a_m.y()) * nb.y();
      if (!(d1 > 0.0)) continue;
      const Eigen::Vector3d p2 = mirror(b, p1);
      // Ray from the satellite towards p2 meets B at R_B = p2 + (d1 / u.n_B) u.
      const Eigen::Vector3d rb = p2 + (d1 / u.dot(nb)) * u;
      Eigen::Vector3d hb;
      if (!on_wall(b, p2, u, 2.0 * d1 / u.dot(nb), &hb)) continue;
      // From R_B (in front of A) towards p1 it must meet A on the wall, in front of B.
      const Eigen::Vector3d na(a.normal.x(), a.normal.y(), 0.0);
      if (!((rb.x() - a.a_m.x()) * na.x() + (rb.y() - a.a_m.y()) * na.y() > 0.0)) continue;
      Eigen::Vector3d ha;
      if (!on_wall(a, rb, p1 - rb, 1.0, &ha)) continue;
      if (!((ha.x() - b.a_m.x()) * nb.x() + (ha.y() - b.a_m.y()) * nb.y() > 0.0)) continue;
      const Eigen::Vector3d leg1 = ha - p, leg2 = rb - ha;
      const double l1 = leg1.norm(), l2 = leg2.norm();
      if (l1 < 1e-6 || l2 < 1e-6) continue;
      if (blocked(p, leg1 / l1, l1 - 1e-3, t_s)) continue;
      if (blocked(ha + 1e-3 * na, leg2 / l2, l2 - 2e-3, t_s)) continue;
      const Eigen::Vector3d start = rb + 1e-3 * nb;
      if (blocked(start, u, kInf, t_s)) continue;
      Reflection r;
      r.point_m = ha;
      r.arrival_dir = leg1 / l1;
      r.normal = na;
      r.excess_m = (p - p2).dot(u);
      r.wall_id = ib;
      r.wall_id2 = ia;
      r.foliage_db = foliage_loss_db(p, r.arrival_dir, l1) + foliage_loss_db(ha, leg2 / l2, l2) +
                     foliage_loss_db(start, u, kInf);
      out->push_back(r);
    }
  }
}

}  // namespace canyon::sim
