// Forward camera feature tracks (see forward_camera_sim.h).
#include "tools/sim/forward_camera_sim.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <optional>
#include <unordered_set>
#include <utility>

#include "tools/sim/fisheye_sim.h"

namespace canyon::sim {
namespace {

namespace fs = std::filesystem;
constexpr double kRadToDeg = 180.0 / std::numbers::pi;
// Surface landmarks are seen when the view makes less than acos(0.1) = 84 deg with the normal.
constexpr double kMinFacingCos = 0.1;
// The occlusion test stops this short of the landmark (its own surface must not hide it).
constexpr double kOcclusionMargin_m = 0.05;
constexpr int kRedetectGapFrames = 2;

bool inside_polygon(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& p) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[j];
    if ((a.y() > p.y()) != (b.y() > p.y()) &&
        p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x()) {
      in = !in;
    }
  }
  return in;
}

bool inside_any_building(const Scenario& sc, const Eigen::Vector2d& p) {
  return std::any_of(sc.buildings.begin(), sc.buildings.end(),
                     [&](const Building& b) { return inside_polygon(b.footprint_m, p); });
}

// Horizontal positions of the drive every ~1 m (for the road points and the pole clearance).
std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> drive_samples(const Trajectory& traj,
                                                                       double spacing_m) {
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> out;  // position, unit left
  double since = spacing_m;
  Eigen::Vector2d last = traj.at(0.0).pos_m.head<2>();
  for (double t = 0.0; t <= traj.duration_s(); t += 0.05) {
    const VehicleState s = traj.at(t);
    const Eigen::Vector2d p = s.pos_m.head<2>();
    since += (p - last).norm();
    last = p;
    if (since < spacing_m) continue;
    since = 0.0;
    const Eigen::Vector3d left = s.body_to_enu * Eigen::Vector3d::UnitY();
    Eigen::Vector2d l = left.head<2>();
    if (l.norm() < 1e-6) continue;
    out.emplace_back(p, l.normalized());
  }
  return out;
}

std::uint64_t cell_key(double x, double y, double cell) {
  const auto ix = static_cast<std::int64_t>(std::floor(x / cell)) + (1LL << 30);
  const auto iy = static_cast<std::int64_t>(std::floor(y / cell)) + (1LL << 30);
  return (static_cast<std::uint64_t>(ix) << 32) ^ static_cast<std::uint64_t>(iy);
}

}  // namespace

std::string_view to_string(LandmarkClass c) {
  switch (c) {
    case LandmarkClass::kFacade:
      return "facade";
    case LandmarkClass::kPole:
      return "pole";
    case LandmarkClass::kTrunk:
      return "trunk";
    case LandmarkClass::kCrown:
      return "crown";
    case LandmarkClass::kRoad:
      return "road";
    case LandmarkClass::kBus:
      return "bus";
  }
  return "?";
}

std::vector<Landmark> generate_landmarks(const Scenario& sc, const Scene& scene,
                                         const Trajectory& trajectory,
                                         const ForwardCameraOptions& o) {
  // Its own stream (the tracker's is Rng(o.seed)).
  Rng rng(o.seed ^ 0x6C616E646D61726BULL);
  std::vector<Landmark> out;
  auto add = [&](LandmarkClass cls, const Eigen::Vector3d& p, const Eigen::Vector3d& n,
                 int bus = -1) {
    Landmark l;
    l.cls = cls;
    l.pos_m = p;
    l.normal = n;
    l.bus = bus;
    l.strength = rng.uniform();
    out.push_back(l);
  };
  // Facades: a jittered grid over every wall, ground to roof.
  const double fs_m = o.facade_spacing_m;
  for (const Wall& w : scene.walls()) {
    if (w.id < 0) continue;
    const Eigen::Vector2d e = w.b_m - w.a_m;
    const double len = e.norm();
    if (len < 0.5 || w.height_m < 0.6) continue;
    const int nh = std::max(1, static_cast<int>(std::floor(len / fs_m)));
    const int nv = std::max(1, static_cast<int>(std::floor(w.height_m / fs_m)));
    const Eigen::Vector3d n(w.normal.x(), w.normal.y(), 0.0);
    for (int i = 0; i < nh; ++i) {
      for (int j = 0; j < nv; ++j) {
        const double s =
            std::clamp((i + 0.5 + 0.6 * (rng.uniform() - 0.5)) * len / nh, 0.2, len - 0.2);
        const double z = std::clamp((j + 0.5 + 0.6 * (rng.uniform() - 0.5)) * w.height_m / nv, 0.3,
                                    w.height_m - 0.3);
        const Eigen::Vector2d xy = w.a_m + e * (s / len);
        add(LandmarkClass::kFacade, Eigen::Vector3d(xy.x(), xy.y(), z), n);
      }
    }
  }
  const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> drive =
      drive_samples(trajectory, 1.0);
  auto near_drive = [&](const Eigen::Vector2d& p, double r) {
    return std::any_of(drive.begin(), drive.end(),
                       [&](const auto& d) { return (d.first - p).norm() < r; });
  };
  // Lamp posts in front of the facades, clear of trees, buildings and the drive.
  for (const Wall& w : scene.walls()) {
    if (w.id < 0) continue;
    const Eigen::Vector2d e = w.b_m - w.a_m;
    const double len = e.norm();
    for (double s = 0.5 * o.pole_spacing_m; s < len; s += o.pole_spacing_m) {
      const Eigen::Vector2d xy = w.a_m + e * (s / len) + 1.5 * w.normal;
      if (inside_any_building(sc, xy) || near_drive(xy, 2.5)) continue;
      const bool by_tree = std::any_of(sc.trees.begin(), sc.trees.end(),
                                       [&](const Tree& t) { return (t.xy_m - xy).norm() < 1.5; });
      if (by_tree) continue;
      for (const double z : {0.8, 2.5, 4.5, 7.0}) {
        add(LandmarkClass::kPole, Eigen::Vector3d(xy.x(), xy.y(), z), Eigen::Vector3d::Zero());
      }
    }
  }
  // Trees: points up the trunk, and on the crown's surface.
  for (const Tree& t : sc.trees) {
    const double top = t.crown_low_m() - 0.2;
    for (int i = 0; i < 4 && top > 0.5; ++i) {
      const double z = 0.5 + (top - 0.5) * i / 3.0;
      add(LandmarkClass::kTrunk, Eigen::Vector3d(t.xy_m.x(), t.xy_m.y(), z),
          Eigen::Vector3d::Zero());
    }
    for (int i = 0; i < 8; ++i) {
      const double az = 2.0 * std::numbers::pi * (i + rng.uniform()) / 8.0;
      const Eigen::Vector3d h(std::cos(az), std::sin(az), 0.0);
      if (t.crown == CrownShape::kSphere) {
        const double el = (rng.uniform() - 0.3) * 0.9;  // mostly the crown's lower half
        const Eigen::Vector3d n = (h * std::cos(el) + Eigen::Vector3d::UnitZ() * std::sin(el));
        const Eigen::Vector3d c(t.xy_m.x(), t.xy_m.y(), t.crown_center_m);
        add(LandmarkClass::kCrown, c + t.crown_radius_m * n, n);
      } else {
        const double z = t.crown_bottom_m + (t.crown_top_m - t.crown_bottom_m) * rng.uniform();
        const Eigen::Vector3d p(t.xy_m.x() + t.crown_radius_m * h.x(),
                                t.xy_m.y() + t.crown_radius_m * h.y(), z);
        add(LandmarkClass::kCrown, p, h);
      }
    }
  }
  // Lane markings along the drive (one point per ~road_spacing_m cell of the road).
  std::unordered_set<std::uint64_t> road_cells;
  const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> road =
      drive_samples(trajectory, o.road_spacing_m);
  for (const auto& [p, left] : road) {
    for (const double off : {-5.25, -1.75, 1.75, 5.25}) {
      const Eigen::Vector2d xy = p + off * left;
      if (!road_cells.insert(cell_key(xy.x(), xy.y(), 0.8 * o.road_spacing_m)).second) continue;
      if (inside_any_building(sc, xy)) continue;
      add(LandmarkClass::kRoad, Eigen::Vector3d(xy.x(), xy.y(), 0.0), Eigen::Vector3d::UnitZ());
    }
  }
  // Buses: a grid on each of the four sides, in the bus frame.
  const std::vector<Scene::BusPose> buses = scene.buses_at(0.0);
  const int per_side = o.bus_points_per_side;
  const int rows = std::min(3, per_side), cols = rows > 0 ? (per_side + rows - 1) / rows : 0;
  for (int b = 0; b < static_cast<int>(buses.size()) && per_side > 0; ++b) {
    const Scene::BusPose& bp = buses[b];
    const double hl = bp.half_length_m, hw = bp.half_width_m;
    // Sides: right (-y), front (+x), left (+y), rear (-x).
    const Eigen::Vector3d normals[4] = {-Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitX(),
                                        Eigen::Vector3d::UnitY(), -Eigen::Vector3d::UnitX()};
    for (int side = 0; side < 4; ++side) {
      const double half = side % 2 == 0 ? hl : hw;
      for (int i = 0; i < per_side; ++i) {
        const int c = i % cols, r = i / cols;
        const double along = -half + 2.0 * half * (c + 0.5) / cols;
        const double z = 0.5 + (bp.height_m - 0.8) * (r + 0.5) / rows;
        Eigen::Vector3d p;
        if (side == 0) p = Eigen::Vector3d(along, -hw, z);
        if (side == 1) p = Eigen::Vector3d(hl, along, z);
        if (side == 2) p = Eigen::Vector3d(-along, hw, z);
        if (side == 3) p = Eigen::Vector3d(-hl, -along, z);
        add(LandmarkClass::kBus, p, normals[side], b);
      }
    }
  }
  return out;
}

Result<ForwardCameraSim> ForwardCameraSim::create(const Scene& scene,
                                                  std::vector<Landmark> landmarks,
                                                  const ForwardCameraOptions& options) {
  Result<vision::PinholeCamera> cam = vision::PinholeCamera::create(options.intrinsics);
  if (!cam) return Error{"camera." + cam.error().message};
  if (!(options.rate_hz >= 0.5 && options.rate_hz <= 60.0)) {
    return Error{"camera.rate_hz: " + std::to_string(options.rate_hz) + " outside [0.5, 60] Hz"};
  }
  if (options.max_features < 1) {
    return Error{"camera.max_features: " + std::to_string(options.max_features) +
                 " outside [1, 5000]"};
  }
  ForwardCameraSim s(scene, *cam, options);
  s.landmarks_ = std::move(landmarks);
  s.live_track_.assign(s.landmarks_.size(), -1);
  s.cooldown_until_.assign(s.landmarks_.size(), 0);
  return s;
}

Eigen::Isometry3d ForwardCameraSim::camera_to_enu(const VehicleState& state) const {
  Eigen::Isometry3d body = Eigen::Isometry3d::Identity();
  body.linear() = state.body_to_enu.toRotationMatrix();
  body.translation() = state.pos_m;
  return body * o_.camera_to_body;
}

Eigen::Vector3d ForwardCameraSim::world(const Landmark& l,
                                        const std::vector<Scene::BusPose>& buses) const {
  if (l.bus < 0) return l.pos_m;
  const Scene::BusPose& b = buses[static_cast<std::size_t>(l.bus)];
  const Eigen::Vector2d left(-b.heading.y(), b.heading.x());
  const Eigen::Vector2d xy = b.center_m + b.heading * l.pos_m.x() + left * l.pos_m.y();
  return Eigen::Vector3d(xy.x(), xy.y(), l.pos_m.z());
}

Eigen::Vector3d ForwardCameraSim::world_normal(const Landmark& l,
                                               const std::vector<Scene::BusPose>& buses) const {
  if (l.bus < 0) return l.normal;
  const Scene::BusPose& b = buses[static_cast<std::size_t>(l.bus)];
  const Eigen::Vector2d left(-b.heading.y(), b.heading.x());
  const Eigen::Vector2d xy = b.heading * l.normal.x() + left * l.normal.y();
  return Eigen::Vector3d(xy.x(), xy.y(), l.normal.z());
}

Eigen::Vector3d ForwardCameraSim::landmark_position(std::uint32_t id, double t_s) const {
  const Landmark& l = landmarks_.at(id);
  if (l.bus < 0) return l.pos_m;
  return world(l, scene_->buses_at(t_s));
}

void ForwardCameraSim::step(std::int64_t t_ns, double t_s, const VehicleState& state,
                            vision::FeatureFrame* out, std::vector<Mismatch>* mismatches) {
  out->t_ns = t_ns;
  out->features.clear();
  const Eigen::Isometry3d cam_to_enu = camera_to_enu(state);
  const Eigen::Matrix3d enu_to_cam = cam_to_enu.linear().transpose();
  const Eigen::Vector3d c = cam_to_enu.translation();
  const std::vector<Scene::BusPose> buses = scene_->buses_at(t_s);
  const double max2 = o_.max_range_m * o_.max_range_m, min2 = o_.min_range_m * o_.min_range_m;
  struct Visible {
    std::uint32_t id;
    Eigen::Vector2d px;
    Eigen::Vector3d p;
  };
  std::vector<Visible> visible;
  std::vector<std::int64_t> visible_index(landmarks_.size(), -1);
  for (std::uint32_t id = 0; id < landmarks_.size(); ++id) {
    const Landmark& l = landmarks_[id];
    const Eigen::Vector3d p = world(l, buses);
    const Eigen::Vector3d d = p - c;
    const double r2 = d.squaredNorm();
    if (r2 > max2 || r2 < min2) continue;
    Eigen::Vector2d px;
    if (!camera_.project(enu_to_cam * d, &px)) continue;
    const double r = std::sqrt(r2);
    if (l.normal.squaredNorm() > 0.0 && -world_normal(l, buses).dot(d) < kMinFacingCos * r) {
      continue;
    }
    if (scene_->blocked(c, d / r, r - kOcclusionMargin_m, t_s)) continue;
    visible_index[id] = static_cast<std::int64_t>(visible.size());
    visible.push_back({id, px, p});
  }
  // Live tracks go on (or drop out); the kept ones longest first, at min distance.
  std::vector<std::uint32_t> tracked;
  for (std::uint32_t id = 0; id < landmarks_.size(); ++id) {
    const std::int64_t t = live_track_[id];
    if (t < 0) continue;
    if (visible_index[id] < 0) {
      live_track_[id] = -1;
      cooldown_until_[id] = frame_ + 1;
      continue;
    }
    if (rng_.uniform() < o_.dropout_probability) {
      live_track_[id] = -1;
      cooldown_until_[id] = frame_ + kRedetectGapFrames + 1;
      continue;
    }
    tracked.push_back(id);
  }
  std::stable_sort(tracked.begin(), tracked.end(), [&](std::uint32_t a, std::uint32_t b) {
    const TrackTruth& ta = tracks_[static_cast<std::size_t>(live_track_[a])];
    const TrackTruth& tb = tracks_[static_cast<std::size_t>(live_track_[b])];
    return ta.length != tb.length ? ta.length > tb.length : ta.track_id < tb.track_id;
  });
  // Min-distance mask on a grid of min_distance_px cells.
  const double cell = std::max(1.0, o_.min_distance_px);
  const int gw = static_cast<int>(std::ceil((camera_.width() + 1.0) / cell)) + 1;
  const int gh = static_cast<int>(std::ceil((camera_.height() + 1.0) / cell)) + 1;
  std::vector<std::vector<Eigen::Vector2d>> grid(static_cast<std::size_t>(gw) * gh);
  auto cell_of = [&](const Eigen::Vector2d& px, int* gx, int* gy) {
    *gx = std::clamp(static_cast<int>((px.x() + 0.5) / cell), 0, gw - 1);
    *gy = std::clamp(static_cast<int>((px.y() + 0.5) / cell), 0, gh - 1);
  };
  auto free_at = [&](const Eigen::Vector2d& px) {
    if (o_.min_distance_px <= 0.0) return true;
    int gx = 0, gy = 0;
    cell_of(px, &gx, &gy);
    for (int y = std::max(0, gy - 1); y <= std::min(gh - 1, gy + 1); ++y) {
      for (int x = std::max(0, gx - 1); x <= std::min(gw - 1, gx + 1); ++x) {
        for (const Eigen::Vector2d& q : grid[static_cast<std::size_t>(y) * gw + x]) {
          if ((q - px).squaredNorm() < o_.min_distance_px * o_.min_distance_px) return false;
        }
      }
    }
    return true;
  };
  auto occupy = [&](const Eigen::Vector2d& px) {
    int gx = 0, gy = 0;
    cell_of(px, &gx, &gy);
    grid[static_cast<std::size_t>(gy) * gw + gx].push_back(px);
  };
  std::vector<std::uint32_t> accepted;
  for (const std::uint32_t id : tracked) {
    const Eigen::Vector2d& px = visible[static_cast<std::size_t>(visible_index[id])].px;
    if (static_cast<int>(accepted.size()) < o_.max_features && free_at(px)) {
      occupy(px);
      accepted.push_back(id);
    } else {
      live_track_[id] = -1;
      cooldown_until_[id] = frame_ + 1;
    }
  }
  // New detections, strongest corner first.
  if (static_cast<int>(accepted.size()) < o_.max_features) {
    std::vector<std::uint32_t> fresh;
    for (const Visible& v : visible) {
      if (live_track_[v.id] < 0 && cooldown_until_[v.id] <= frame_) fresh.push_back(v.id);
    }
    std::stable_sort(fresh.begin(), fresh.end(), [&](std::uint32_t a, std::uint32_t b) {
      return landmarks_[a].strength > landmarks_[b].strength;
    });
    for (const std::uint32_t id : fresh) {
      if (static_cast<int>(accepted.size()) >= o_.max_features) break;
      const Visible& v = visible[static_cast<std::size_t>(visible_index[id])];
      if (!free_at(v.px)) continue;
      occupy(v.px);
      accepted.push_back(id);
      TrackTruth t;
      t.track_id = tracks_.size();
      t.landmark_id = id;
      t.cls = landmarks_[id].cls;
      t.first_pos_m = v.p;
      t.moving = landmarks_[id].bus >= 0;
      t.height_m = v.p.z();
      const Eigen::Vector3d d = v.p - c;
      t.elevation_deg = std::atan2(d.z(), d.head<2>().norm()) * kRadToDeg;
      t.max_elevation_deg = t.elevation_deg;
      t.first_t_ns = t_ns;
      live_track_[id] = static_cast<std::int64_t>(tracks_.size());
      tracks_.push_back(t);
    }
  }
  // Observations: noise, mismatches.
  const double w = camera_.width(), h = camera_.height();
  for (const std::uint32_t id : accepted) {
    TrackTruth& t = tracks_[static_cast<std::size_t>(live_track_[id])];
    ++t.length;
    const Visible& v = visible[static_cast<std::size_t>(visible_index[id])];
    const Eigen::Vector3d d = v.p - c;
    t.max_elevation_deg =
        std::max(t.max_elevation_deg, std::atan2(d.z(), d.head<2>().norm()) * kRadToDeg);
    Eigen::Vector2d px = v.px + o_.pixel_sigma_px * Eigen::Vector2d(rng_.normal(), rng_.normal());
    if (o_.mismatch_probability > 0.0 && rng_.uniform() < o_.mismatch_probability) {
      Mismatch m;
      m.t_ns = t_ns;
      m.track_id = t.track_id;
      m.true_u_px = v.px.x();
      m.true_v_px = v.px.y();
      if (visible.size() >= 2) {
        auto other = static_cast<std::size_t>(
            rng_.integer(0, static_cast<std::int64_t>(visible.size()) - 2));
        if (other >= static_cast<std::size_t>(visible_index[id])) ++other;
        px = visible[other].px;
        m.source_landmark = visible[other].id;
      } else {
        const double a = 2.0 * std::numbers::pi * rng_.uniform();
        px = v.px + (10.0 + 40.0 * rng_.uniform()) * Eigen::Vector2d(std::cos(a), std::sin(a));
      }
      mismatches->push_back(m);
    }
    px.x() = std::clamp(px.x(), -0.5, w - 0.5);
    px.y() = std::clamp(px.y(), -0.5, h - 0.5);
    out->features.push_back({t.track_id, px.x(), px.y()});
  }
  ++frame_;
}

std::string camera_yaml_text(const ForwardCameraOptions& o) {
  const vision::PinholeIntrinsics& k = o.intrinsics;
  char buf[2048];
  const Eigen::Matrix4d m = o.camera_to_body.matrix();
  std::snprintf(buf, sizeof(buf),
                "%%YAML:1.0\n---\n"
                "# canyon sim forward camera (tools/sim/forward_camera_sim.h): the UrbanNav\n"
                "# camera_intrinsics.yaml layout; body_T_cam = camera -> body (x forward, y left,\n"
                "# z up, origin the GNSS antenna); camera axes x right, y down, z forward.\n"
                "model_type: PINHOLE\ncamera_name: camera\nimage_width: %d\nimage_height: %d\n"
                "distortion_parameters:\n   k1: %.9g\n   k2: %.9g\n   p1: %.9g\n   p2: %.9g\n"
                "projection_parameters:\n   fx: %.10g\n   fy: %.10g\n   cx: %.10g\n   cy: %.10g\n"
                "rate_hz: %.10g\npixel_sigma_px: %.10g\n"
                "body_T_cam: !!opencv-matrix\n   rows: 4\n   cols: 4\n   dt: d\n"
                "   data: [ %.17g, %.17g, %.17g, %.17g,\n           %.17g, %.17g, %.17g, %.17g,\n"
                "           %.17g, %.17g, %.17g, %.17g,\n           %.17g, %.17g, %.17g, %.17g ]\n",
                k.width, k.height, k.k1, k.k2, k.p1, k.p2, k.fx, k.fy, k.cx, k.cy, o.rate_hz,
                o.pixel_sigma_px, m(0, 0), m(0, 1), m(0, 2), m(0, 3), m(1, 0), m(1, 1), m(1, 2),
                m(1, 3), m(2, 0), m(2, 1), m(2, 2), m(2, 3), m(3, 0), m(3, 1), m(3, 2), m(3, 3));
  return buf;
}

Result<ForwardCameraReport> write_forward_camera(const Scenario& sc, const Scene& scene,
                                                 const Trajectory& trajectory,
                                                 const ForwardCameraOptions& o,
                                                 const std::string& dir) {
  const auto c0 = std::chrono::steady_clock::now();
  Result<ForwardCameraSim> sim =
      ForwardCameraSim::create(scene, generate_landmarks(sc, scene, trajectory, o), o);
  if (!sim) return sim.error();
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Error{dir + ": " + ec.message()};
  std::string features =
      "# t_ns: exposure time, Unix UTC ns (the clock of fisheye/images.csv, lidar.pcap)\n"
      "t_ns,track_id,u_px,v_px\n";
  std::string poses = "t_ns,week,tow,e_m,n_m,u_m,qw,qx,qy,qz  (camera -> ENU)\n";
  std::vector<Mismatch> mismatches;
  ForwardCameraReport rep;
  std::int64_t n_features = 0;
  const double period_ns = 1e9 / o.rate_hz;
  vision::FeatureFrame frame;
  char buf[256];
  double tracking_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
  for (std::int64_t k = 0;; ++k) {
    const std::int64_t t_ns = std::llround(static_cast<double>(k) * period_ns);
    const double t_s = static_cast<double>(t_ns) * 1e-9;
    if (t_s > trajectory.duration_s() + 1e-9) break;
    const VehicleState state = trajectory.at(std::min(t_s, trajectory.duration_s()));
    const std::int64_t unix_ns = scenario_unix_ns(o.t0, t_ns);
    const auto s0 = std::chrono::steady_clock::now();
    sim->step(unix_ns, t_s, state, &frame, &mismatches);
    tracking_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - s0).count();
    for (const vision::FeatureObservation& f : frame.features) {
      std::snprintf(buf, sizeof(buf), "%lld,%llu,%.3f,%.3f\n", static_cast<long long>(unix_ns),
                    static_cast<unsigned long long>(f.track_id), f.u_px, f.v_px);
      features += buf;
    }
    n_features += static_cast<std::int64_t>(frame.features.size());
    const Eigen::Isometry3d pose = sim->camera_to_enu(state);
    const Eigen::Quaterniond q(pose.linear());
    const GnssTime gt{o.t0.ns + t_ns};
    std::snprintf(buf, sizeof(buf), "%lld,%d,%.6f,%.4f,%.4f,%.4f,%.9f,%.9f,%.9f,%.9f\n",
                  static_cast<long long>(unix_ns), gt.week(), gt.tow_s(), pose.translation().x(),
                  pose.translation().y(), pose.translation().z(), q.w(), q.x(), q.y(), q.z());
    poses += buf;
    ++rep.frames;
  }
  std::string tracks =
      "track_id,landmark_id,class,e_m,n_m,u_m,moving,height_m,elevation_deg,first_t_ns,length,"
      "max_elevation_deg\n";
  for (const TrackTruth& t : sim->tracks()) {
    std::snprintf(buf, sizeof(buf), "%llu,%u,%s,%.4f,%.4f,%.4f,%d,%.4f,%.3f,%lld,%d,%.3f\n",
                  static_cast<unsigned long long>(t.track_id), t.landmark_id,
                  std::string(to_string(t.cls)).c_str(), t.first_pos_m.x(), t.first_pos_m.y(),
                  t.first_pos_m.z(), t.moving ? 1 : 0, t.height_m, t.elevation_deg,
                  static_cast<long long>(t.first_t_ns), t.length, t.max_elevation_deg);
    tracks += buf;
  }
  std::string mm = "t_ns,track_id,true_u_px,true_v_px,source_landmark\n";
  for (const Mismatch& m : mismatches) {
    std::snprintf(buf, sizeof(buf), "%lld,%llu,%.3f,%.3f,%lld\n", static_cast<long long>(m.t_ns),
                  static_cast<unsigned long long>(m.track_id), m.true_u_px, m.true_v_px,
                  static_cast<long long>(m.source_landmark));
    mm += buf;
  }
  auto write_text = [&](const char* file, const std::string& text) -> Result<bool> {
    const std::string path = (fs::path(dir) / file).string();
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (f == nullptr) return Error{path + ": cannot write"};
    const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
    if (std::fclose(f) != 0 || !ok) return Error{path + ": write failed"};
    return true;
  };
  for (const auto& [file, text] :
       {std::pair<const char*, const std::string*>{"features.csv", &features},
        {"tracks.csv", &tracks},
        {"mismatches.csv", &mm},
        {"poses.csv", &poses}}) {
    if (auto r = write_text(file, *text); !r) return r.error();
  }
  if (auto r = write_text("camera.yaml", camera_yaml_text(o)); !r) return r.error();
  rep.features_per_frame =
      rep.frames > 0 ? static_cast<double>(n_features) / static_cast<double>(rep.frames) : 0.0;
  rep.tracks = static_cast<std::int64_t>(sim->tracks().size());
  rep.landmarks = static_cast<std::int64_t>(sim->landmarks().size());
  rep.mismatches = static_cast<std::int64_t>(mismatches.size());
  rep.tracking_ms = tracking_s * 1e3;
  return rep;
}

}  // namespace canyon::sim
