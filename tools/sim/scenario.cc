// Scenario YAML loader: typed values, ranges with units, unknown keys rejected (see scenario.h).
#include "tools/sim/scenario.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <optional>
#include <set>
#include <string>
#include <utility>

#include "drivers/io/file_reader.h"

namespace canyon::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr std::string_view kSharedPrefix = "${CANYON_SHARED_DATA}";

std::string format_number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

std::string scalar_text(const YAML::Node& n) {
  if (n.IsScalar()) return n.Scalar();
  if (n.IsSequence()) return "a list";
  if (n.IsMap()) return "a map";
  return "null";
}

// Reads one YAML map: each getter marks its key as known; finish() rejects the others. The first
// error is kept (later calls are no-ops) so a loader reads straight through and checks once.
class MapReader {
 public:
  MapReader(const YAML::Node& node, std::string path, std::optional<Error>* error)
      : node_(node), path_(std::move(path)), error_(error) {
    if (!node_.IsMap() && !failed()) fail(where() + "expected a map, got " + scalar_text(node_));
  }

  bool failed() const { return error_->has_value(); }
  std::string key_path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }

  YAML::Node get(std::string_view key) {
    known_.insert(std::string(key));
    if (failed() || !node_.IsMap()) return YAML::Node();
    return node_[std::string(key)];
  }
  bool has(std::string_view key) {
    if (failed() || !node_.IsMap()) return false;
    const YAML::Node n = node_[std::string(key)];
    return n.IsDefined() && !n.IsNull();
  }

  // A number in [min, max] (unit for the message); absent keeps *out unless required.
  void number(std::string_view key, double min, double max, std::string_view unit, double* out,
              bool required = false) {
    const YAML::Node n = get(key);
    if (failed()) return;
    if (!n.IsDefined() || n.IsNull()) {
      if (required) {
        fail(key_path(key) + ": missing (a number in [" + format_number(min) + ", " +
             format_number(max) + "] " + std::string(unit) + ")");
      }
      return;
    }
    double v = 0.0;
    if (!n.IsScalar() || !YAML::convert<double>::decode(n, v) || !std::isfinite(v)) {
      fail(key_path(key) + ": '" + scalar_text(n) + "' is not a number");
      return;
    }
    if (v < min || v > max) {
      fail(key_path(key) + ": " + format_number(v) + " outside [" + format_number(min) + ", " +
           format_number(max) + "] " + std::string(unit));
      return;
    }
    *out = v;
  }

  void integer(std::string_view key, double min, double max, std::int64_t* out,
               bool required = false) {
    double v = static_cast<double>(*out);
    number(key, min, max, "1", &v, required);
    if (failed()) return;
    if (v != std::floor(v)) {
      fail(key_path(key) + ": " + format_number(v) + " is not a whole number");
      return;
    }
    *out = static_cast<std::int64_t>(v);
  }

  void boolean(std::string_view key, bool* out) {
    const YAML::Node n = get(key);
    if (failed() || !n.IsDefined() || n.IsNull()) return;
    bool v = false;
    if (!n.IsScalar() || !YAML::convert<bool>::decode(n, v)) {
      fail(key_path(key) + ": '" + scalar_text(n) + "' is not true/false");
      return;
    }
    *out = v;
  }

  void string(std::string_view key, std::string* out, bool required = false) {
    const YAML::Node n = get(key);
    if (failed()) return;
    if (!n.IsDefined() || n.IsNull()) {
      if (required) fail(key_path(key) + ": missing");
      return;
    }
    if (!n.IsScalar()) {
      fail(key_path(key) + ": expected text, got " + scalar_text(n));
      return;
    }
    *out = n.Scalar();
  }

  // A fixed-length list of numbers, each within [min, max].
  void vector(std::string_view key, int size, double min, double max, std::string_view unit,
              double* out, bool required = false) {
    const YAML::Node n = get(key);
    if (failed()) return;
    if (!n.IsDefined() || n.IsNull()) {
      if (required) fail(key_path(key) + ": missing (a list of " + std::to_string(size) + ")");
      return;
    }
    if (!n.IsSequence() || static_cast<int>(n.size()) != size) {
      fail(key_path(key) + ": expected a list of " + std::to_string(size) + " numbers");
      return;
    }
    for (int i = 0; i < size; ++i) {
      double v = 0.0;
      if (!n[i].IsScalar() || !YAML::convert<double>::decode(n[i], v) || !std::isfinite(v)) {
        fail(key_path(key) + "[" + std::to_string(i) + "]: '" + scalar_text(n[i]) +
             "' is not a number");
        return;
      }
      if (v < min || v > max) {
        fail(key_path(key) + "[" + std::to_string(i) + "]: " + format_number(v) + " outside [" +
             format_number(min) + ", " + format_number(max) + "] " + std::string(unit));
        return;
      }
      out[i] = v;
    }
  }

  void fail(std::string message) {
    if (!failed()) *error_ = Error{std::move(message)};
  }

  // Rejects keys no getter asked for.
  void finish() {
    if (failed() || !node_.IsMap()) return;
    for (auto it = node_.begin(); it != node_.end(); ++it) {
      const std::string key = it->first.Scalar();
      if (known_.count(key) == 0) {
        std::string allowed;
        for (const std::string& k : known_) allowed += (allowed.empty() ? "" : ", ") + k;
        fail(key_path(key) + ": unknown key (allowed: " + allowed + ")");
        return;
      }
    }
  }

 private:
  std::string where() const { return path_.empty() ? std::string() : path_ + ": "; }
  YAML::Node node_;
  std::string path_;
  std::optional<Error>* error_;
  std::set<std::string> known_;
};

double signed_area(const std::vector<Eigen::Vector2d>& p) {
  double a = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector2d& u = p[i];
    const Eigen::Vector2d& v = p[(i + 1) % p.size()];
    a += u.x() * v.y() - v.x() * u.y();
  }
  return 0.5 * a;
}

bool segments_cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                    const Eigen::Vector2d& d) {
  auto orient = [](const Eigen::Vector2d& p, const Eigen::Vector2d& q, const Eigen::Vector2d& r) {
    const double v = (q - p).x() * (r - p).y() - (q - p).y() * (r - p).x();
    return (v > 0.0) - (v < 0.0);
  };
  return orient(a, b, c) * orient(a, b, d) < 0 && orient(c, d, a) * orient(c, d, b) < 0;
}

constexpr double kScene_m = 5000.0;  // scene coordinates are bounded to +-5 km of the origin

void read_buildings(const YAML::Node& list, std::optional<Error>* err, Scenario* sc) {
  if (!list.IsDefined() || list.IsNull()) return;
  if (!list.IsSequence()) {
    *err = Error{"buildings: expected a list"};
    return;
  }
  for (std::size_t i = 0; i < list.size() && !err->has_value(); ++i) {
    const std::string path = "buildings[" + std::to_string(i) + "]";
    MapReader r(list[i], path, err);
    Building b;
    const YAML::Node fp = r.get("footprint_m");
    if (!r.failed()) {
      if (!fp.IsSequence() || fp.size() < 3) {
        r.fail(path + ".footprint_m: expected a list of >= 3 [x, y] vertices");
      } else {
        for (std::size_t k = 0; k < fp.size() && !r.failed(); ++k) {
          double xy[2] = {0, 0};
          const YAML::Node v = fp[k];
          bool ok = v.IsSequence() && v.size() == 2 && YAML::convert<double>::decode(v[0], xy[0]) &&
                    YAML::convert<double>::decode(v[1], xy[1]);
          if (!ok || !(std::fabs(xy[0]) <= kScene_m) || !(std::fabs(xy[1]) <= kScene_m)) {
            r.fail(path + ".footprint_m[" + std::to_string(k) +
                   "]: expected [x, y] with |x|, |y| <= 5000 m");
          }
          b.footprint_m.emplace_back(xy[0], xy[1]);
        }
      }
    }
    r.number("height_m", 0.5, 700.0, "m", &b.height_m, true);
    r.number("reflectivity", 0.0, 1.0, "1", &b.reflectivity);
    r.finish();
    if (r.failed()) return;
    const double area = signed_area(b.footprint_m);
    if (std::fabs(area) < 1.0) {
      r.fail(path + ".footprint_m: area " + format_number(std::fabs(area)) +
             " m^2 below 1 m^2 (degenerate)");
      return;
    }
    if (area < 0.0) std::reverse(b.footprint_m.begin(), b.footprint_m.end());
    const std::size_t n = b.footprint_m.size();
    for (std::size_t e = 0; e < n; ++e) {
      for (std::size_t f = e + 2; f < n; ++f) {
        if (e == 0 && f == n - 1) continue;
        if (segments_cross(b.footprint_m[e], b.footprint_m[(e + 1) % n], b.footprint_m[f],
                           b.footprint_m[(f + 1) % n])) {
          r.fail(path + ".footprint_m: edges " + std::to_string(e) + " and " + std::to_string(f) +
                 " cross (the polygon must be simple)");
          return;
        }
      }
    }
    sc->buildings.push_back(std::move(b));
  }
}

void read_trees(const YAML::Node& list, std::optional<Error>* err, Scenario* sc) {
  if (!list.IsDefined() || list.IsNull()) return;
  if (!list.IsSequence()) {
    *err = Error{"trees: expected a list"};
    return;
  }
  for (std::size_t i = 0; i < list.size() && !err->has_value(); ++i) {
    const std::string path = "trees[" + std::to_string(i) + "]";
    MapReader r(list[i], path, err);
    Tree t;
    double xy[2] = {0, 0};
    r.vector("xy_m", 2, -kScene_m, kScene_m, "m", xy, true);
    t.xy_m = Eigen::Vector2d(xy[0], xy[1]);
    r.number("trunk_radius_m", 0.0, 2.0, "m", &t.trunk_radius_m);
    std::string shape = "sphere";
    r.string("crown", &shape);
    if (!r.failed() && shape != "sphere" && shape != "cylinder") {
      std::string msg = path;
      msg += ".crown: '";
      msg += shape;
      msg += "' is not one of sphere, cylinder";
      r.fail(msg);
    }
    t.crown = shape == "cylinder" ? CrownShape::kCylinder : CrownShape::kSphere;
    r.number("crown_radius_m", 0.2, 20.0, "m", &t.crown_radius_m);
    r.number("crown_center_m", 0.5, 60.0, "m", &t.crown_center_m);
    r.number("crown_bottom_m", 0.0, 60.0, "m", &t.crown_bottom_m);
    r.number("crown_top_m", 0.5, 80.0, "m", &t.crown_top_m);
    r.number("attenuation_db", 0.0, 40.0, "dB", &t.attenuation_db);
    r.number("lidar_hit_probability", 0.0, 1.0, "1", &t.lidar_hit_probability);
    r.finish();
    if (r.failed()) return;
    if (t.crown == CrownShape::kCylinder && !(t.crown_top_m > t.crown_bottom_m)) {
      r.fail(path + ".crown_top_m: " + format_number(t.crown_top_m) +
             " must be above crown_bottom_m " + format_number(t.crown_bottom_m));
      return;
    }
    if (t.crown == CrownShape::kSphere && t.crown_center_m - t.crown_radius_m < 0.0) {
      r.fail(path + ".crown_center_m: " + format_number(t.crown_center_m) +
             " puts the crown below the ground (radius " + format_number(t.crown_radius_m) + ")");
      return;
    }
    sc->trees.push_back(t);
  }
}

void read_gnss_outages(const YAML::Node& list, std::optional<Error>* err, Scenario* sc) {
  if (!list.IsDefined() || list.IsNull()) return;
  if (!list.IsSequence()) {
    *err = Error{"gnss_outages: expected a list of {start_s, duration_s}"};
    return;
  }
  for (std::size_t i = 0; i < list.size() && !err->has_value(); ++i) {
    MapReader r(list[i], "gnss_outages[" + std::to_string(i) + "]", err);
    Scenario::Outage o;
    r.number("start_s", 0.0, 86400.0, "s", &o.start_s, true);
    r.number("duration_s", 0.0, 3600.0, "s", &o.duration_s, true);
    r.finish();
    if (r.failed()) return;
    sc->gnss_outages.push_back(o);
  }
}

void read_bus_lanes(const YAML::Node& list, std::optional<Error>* err, Scenario* sc) {
  if (!list.IsDefined() || list.IsNull()) return;
  if (!list.IsSequence()) {
    *err = Error{"bus_lanes: expected a list"};
    return;
  }
  for (std::size_t i = 0; i < list.size() && !err->has_value(); ++i) {
    const std::string path = "bus_lanes[" + std::to_string(i) + "]";
    MapReader r(list[i], path, err);
    BusLane l;
    double a[2] = {0, 0}, b[2] = {0, 0};
    r.vector("from_m", 2, -kScene_m, kScene_m, "m", a, true);
    r.vector("to_m", 2, -kScene_m, kScene_m, "m", b, true);
    l.from_m = Eigen::Vector2d(a[0], a[1]);
    l.to_m = Eigen::Vector2d(b[0], b[1]);
    r.number("speed_m_s", 0.0, 30.0, "m/s", &l.speed_m_s);
    std::int64_t count = l.count;
    r.integer("count", 0, 100, &count);
    l.count = static_cast<int>(count);
    r.number("spacing_m", 0.0, 10000.0, "m", &l.spacing_m);
    r.number("offset_m", -10000.0, 10000.0, "m", &l.offset_m);
    r.number("length_m", 2.0, 30.0, "m", &l.length_m);
    r.number("width_m", 1.0, 4.0, "m", &l.width_m);
    r.number("height_m", 1.0, 6.0, "m", &l.height_m);
    r.finish();
    if (r.failed()) return;
    if ((l.to_m - l.from_m).norm() < l.length_m) {
      r.fail(path + ".to_m: lane length " + format_number((l.to_m - l.from_m).norm()) +
             " m is shorter than a bus (" + format_number(l.length_m) + " m)");
      return;
    }
    sc->bus_lanes.push_back(l);
  }
}

void read_trajectory(const YAML::Node& node, std::optional<Error>* err, Scenario* sc) {
  MapReader r(node, "trajectory", err);
  TrajectorySpec& t = sc->trajectory;
  r.number("antenna_height_m", 0.1, 50.0, "m", &t.antenna_height_m);
  r.number("turn_radius_m", 1.0, 200.0, "m", &t.turn_radius_m);
  r.number("max_accel_m_s2", 0.1, 10.0, "m/s^2", &t.max_accel_m_s2);
  r.number("max_lateral_accel_m_s2", 0.1, 10.0, "m/s^2", &t.max_lateral_accel_m_s2);
  const YAML::Node wps = r.get("waypoints");
  if (!r.failed() && (!wps.IsSequence() || wps.size() < 1)) {
    r.fail("trajectory.waypoints: expected a list of >= 1 waypoints");
  }
  for (std::size_t i = 0; !r.failed() && i < wps.size(); ++i) {
    MapReader w(wps[i], "trajectory.waypoints[" + std::to_string(i) + "]", err);
    Waypoint p;
    double xy[2] = {0, 0};
    w.vector("xy_m", 2, -kScene_m, kScene_m, "m", xy, true);
    p.xy_m = Eigen::Vector2d(xy[0], xy[1]);
    w.number("speed_m_s", 0.0, 40.0, "m/s", &p.speed_m_s);
    w.number("stop_s", 0.0, 86400.0, "s", &p.stop_s);
    w.finish();
    if (!t.waypoints.empty() && (p.xy_m - t.waypoints.back().xy_m).norm() < 0.5) {
      w.fail("trajectory.waypoints[" + std::to_string(i) +
             "].xy_m: less than 0.5 m from the previous waypoint");
    }
    t.waypoints.push_back(p);
  }
  r.finish();
}

void read_receiver(const YAML::Node& node, std::optional<Error>* err, ReceiverModel* m) {
  if (!node.IsDefined() || node.IsNull()) return;
  MapReader r(node, "receiver", err);
  r.number("cn0_zenith_dbhz", 20.0, 60.0, "dB-Hz", &m->cn0_zenith_dbhz);
  r.number("cn0_horizon_dbhz", 10.0, 60.0, "dB-Hz", &m->cn0_horizon_dbhz);
  r.number("cn0_noise_db", 0.0, 5.0, "dB", &m->cn0_noise_db);
  r.number("acquisition_threshold_dbhz", 10.0, 50.0, "dB-Hz", &m->acquisition_threshold_dbhz);
  r.number("tracking_threshold_dbhz", 10.0, 50.0, "dB-Hz", &m->tracking_threshold_dbhz);
  r.number("elevation_mask_deg", 0.0, 45.0, "deg", &m->elevation_mask_deg);
  r.number("reflection_loss_db", 0.5, 30.0, "dB", &m->reflection_loss_db);
  r.number("max_reflection_distance_m", 1.0, 2000.0, "m", &m->max_reflection_distance_m);
  r.boolean("bus_reflections", &m->bus_reflections);
  r.number("two_bounce_distance_m", 0.0, 200.0, "m", &m->two_bounce_distance_m);
  r.boolean("edge_diffraction", &m->edge_diffraction);
  r.number("diffraction_loss_db", 0.0, 30.0, "dB", &m->diffraction_loss_db);
  r.number("cn0_fade_sigma_db", 0.0, 10.0, "dB", &m->cn0_fade_sigma_db);
  r.number("cn0_fade_tau_s", 0.1, 3600.0, "s", &m->cn0_fade_tau_s);
  r.boolean("diffuse_scattering", &m->diffuse_scattering);
  r.number("scatter_loss_db", 0.0, 40.0, "dB", &m->scatter_loss_db);
  r.number("scatter_excess_min_m", 0.0, 500.0, "m", &m->scatter_excess_min_m);
  r.number("scatter_excess_mean_m", 0.1, 500.0, "m", &m->scatter_excess_mean_m);
  r.number("blocker_rate_hz", 0.0, 1.0, "1/s", &m->blocker_rate_hz);
  r.number("blocker_max_elevation_deg", 1.0, 90.0, "deg", &m->blocker_max_elevation_deg);
  r.number("blocker_duration_s", 0.1, 600.0, "s", &m->blocker_duration_s);
  r.number("blocker_loss_db", 0.0, 60.0, "dB", &m->blocker_loss_db);
  r.number("dll_bandwidth_hz", 0.05, 10.0, "Hz", &m->dll_bandwidth_hz);
  r.number("correlator_spacing_chips", 0.05, 1.0, "chip", &m->correlator_spacing_chips);
  r.number("integration_time_s", 0.001, 0.02, "s", &m->integration_time_s);
  r.number("pll_bandwidth_hz", 1.0, 50.0, "Hz", &m->pll_bandwidth_hz);
  r.number("doppler_noise_hz", 0.0, 10.0, "Hz", &m->doppler_noise_hz);
  r.number("clock_bias_s", -1e-3, 1e-3, "s", &m->clock_bias_s);
  r.number("clock_drift_s_s", -1e-6, 1e-6, "s/s", &m->clock_drift_s_s);
  r.number("clock_bias_rw_s", 0.0, 1e-6, "s/sqrt(s)", &m->clock_bias_rw_s);
  r.number("clock_drift_rw_s_s", 0.0, 1e-8, "s/s/sqrt(s)", &m->clock_drift_rw_s_s);
  r.finish();
  if (r.failed()) return;
  if (m->cn0_horizon_dbhz > m->cn0_zenith_dbhz) {
    r.fail("receiver.cn0_horizon_dbhz: " + format_number(m->cn0_horizon_dbhz) +
           " above cn0_zenith_dbhz " + format_number(m->cn0_zenith_dbhz));
  } else if (m->tracking_threshold_dbhz > m->acquisition_threshold_dbhz) {
    r.fail("receiver.tracking_threshold_dbhz: " + format_number(m->tracking_threshold_dbhz) +
           " above acquisition_threshold_dbhz " + format_number(m->acquisition_threshold_dbhz));
  }
}

// An extrinsic: either {matrix: 16 numbers row-major} or {translation_m, rpy_deg}.
void read_pose(const YAML::Node& node, const std::string& path, std::optional<Error>* err,
               Eigen::Isometry3d* out) {
  if (!node.IsDefined() || node.IsNull()) return;
  MapReader r(node, path, err);
  if (r.has("matrix")) {
    double m[16];
    r.vector("matrix", 16, -1e3, 1e3, "1", m, true);
    r.finish();
    if (r.failed()) return;
    Eigen::Matrix4d mat;
    for (int i = 0; i < 16; ++i) mat(i / 4, i % 4) = m[i];
    const Eigen::Matrix3d rot = mat.topLeftCorner<3, 3>();
    const double ortho = (rot * rot.transpose() - Eigen::Matrix3d::Identity()).norm();
    if (ortho > 1e-6 || rot.determinant() < 0.0 ||
        (mat.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-12) {
      r.fail(path + ".matrix: not a rigid transform (|R R^T - I| = " + format_number(ortho) +
             ", last row must be 0 0 0 1)");
      return;
    }
    // Re-orthonormalise the 6-digit rotations of calibration files.
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(rot, Eigen::ComputeFullU | Eigen::ComputeFullV);
    out->linear() = svd.matrixU() * svd.matrixV().transpose();
    out->translation() = mat.topRightCorner<3, 1>();
    return;
  }
  double t[3] = {0, 0, 0}, rpy[3] = {0, 0, 0};
  r.vector("translation_m", 3, -10.0, 10.0, "m", t);
  r.vector("rpy_deg", 3, -360.0, 360.0, "deg", rpy);
  r.finish();
  if (r.failed()) return;
  const Eigen::Matrix3d rot = (Eigen::AngleAxisd(rpy[2] * kDegToRad, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(rpy[1] * kDegToRad, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(rpy[0] * kDegToRad, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
  *out = Eigen::Isometry3d::Identity();
  out->linear() = rot;
  out->translation() = Eigen::Vector3d(t[0], t[1], t[2]);
}

// The sky camera's section (see scenario.h); the intrinsics' ranges are those of
// vision::fisheye_params(), the same table the camera model checks.
void read_fisheye(const YAML::Node& node, const std::string& path, std::optional<Error>* err,
                  FisheyeSimOptions* f) {
  if (!node.IsDefined() || node.IsNull()) return;
  MapReader r(node, path, err);
  r.boolean("enabled", &f->enabled);
  r.number("rate_hz", 0.1, 30.0, "Hz", &f->rate_hz);
  std::string model(vision::to_string(f->camera.model));
  r.string("model", &model);
  if (!r.failed() && !vision::parse_fisheye_model(model, &f->camera.model)) {
    r.fail(path + ".model: '" + model + "' is not one of equidistant, kannala_brandt");
  }
  const bool has_cx = r.has("cx_px"), has_cy = r.has("cy_px");
  for (const ParamSpec<vision::FisheyeOptions>& spec : vision::fisheye_params()) {
    double* v = &(f->camera.*spec.member);
    r.number(spec.key, spec.min, spec.max, spec.unit, v);
    if (!r.failed() && spec.integer && *v != std::floor(*v)) {
      r.fail(r.key_path(spec.key) + ": " + format_number(*v) + " is not a whole number");
    }
  }
  // The principal point follows the image size unless given.
  if (!has_cx) f->camera.cx_px = 0.5 * (f->camera.width_px - 1.0);
  if (!has_cy) f->camera.cy_px = 0.5 * (f->camera.height_px - 1.0);
  read_pose(r.get("mount"), path + ".mount", err, &f->camera_to_body);
  r.finish();
  if (r.failed()) return;
  std::string e;
  if (!f->camera.is_valid(&e)) r.fail(path + "." + e);
}

// The forward camera's section (see scenario.h); the intrinsics are checked by
// vision::PinholeIntrinsics::is_valid, the mount like the fisheye's.
void read_camera(const YAML::Node& node, const std::string& path, std::optional<Error>* err,
                 ForwardCameraOptions* c) {
  if (!node.IsDefined() || node.IsNull()) return;
  MapReader r(node, path, err);
  r.boolean("enabled", &c->enabled);
  r.number("rate_hz", 0.5, 60.0, "Hz", &c->rate_hz);
  vision::PinholeIntrinsics& k = c->intrinsics;
  std::int64_t w = k.width, h = k.height;
  r.integer("width_px", 16, 8192, &w);
  r.integer("height_px", 16, 8192, &h);
  k.width = static_cast<int>(w);
  k.height = static_cast<int>(h);
  r.number("fx", 1.0, 1e5, "px", &k.fx);
  r.number("fy", 1.0, 1e5, "px", &k.fy);
  r.number("cx", -0.5, 8192.0, "px", &k.cx);
  r.number("cy", -0.5, 8192.0, "px", &k.cy);
  r.number("k1", -2.0, 2.0, "1", &k.k1);
  r.number("k2", -2.0, 2.0, "1", &k.k2);
  r.number("p1", -0.5, 0.5, "1", &k.p1);
  r.number("p2", -0.5, 0.5, "1", &k.p2);
  {
    // {translation_m, rpy_deg}: rpy turns the forward-looking axes (rpy 0 = the default's
    // level forward view); {matrix}: the whole camera -> body transform.
    const YAML::Node mount = r.get("mount");
    if (mount.IsDefined() && !mount.IsNull()) {
      const bool full = mount.IsMap() && mount["matrix"].IsDefined();
      Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
      read_pose(mount, path + ".mount", err, &m);
      if (!full) m.linear() = m.linear() * ForwardCameraOptions::default_camera_to_body().linear();
      c->camera_to_body = m;
    }
  }
  r.number("max_range_m", 2.0, 500.0, "m", &c->max_range_m);
  r.number("min_range_m", 0.1, 50.0, "m", &c->min_range_m);
  r.number("pixel_sigma_px", 0.0, 20.0, "px", &c->pixel_sigma_px);
  r.number("dropout_probability", 0.0, 1.0, "1", &c->dropout_probability);
  r.number("mismatch_probability", 0.0, 0.5, "1", &c->mismatch_probability);
  std::int64_t n = c->max_features;
  r.integer("max_features", 1, 5000, &n);
  c->max_features = static_cast<int>(n);
  r.number("min_distance_px", 0.0, 500.0, "px", &c->min_distance_px);
  r.number("facade_spacing_m", 0.5, 100.0, "m", &c->facade_spacing_m);
  r.number("road_spacing_m", 0.5, 100.0, "m", &c->road_spacing_m);
  r.number("pole_spacing_m", 2.0, 1000.0, "m", &c->pole_spacing_m);
  std::int64_t b = c->bus_points_per_side;
  r.integer("bus_points_per_side", 0, 100, &b);
  c->bus_points_per_side = static_cast<int>(b);
  r.finish();
  if (r.failed()) return;
  std::string e;
  if (!k.is_valid(&e)) {
    r.fail(path + "." + e);
  } else if (!(c->min_range_m < c->max_range_m)) {
    r.fail(path + ".min_range_m: " + format_number(c->min_range_m) + " not below max_range_m " +
           format_number(c->max_range_m));
  }
}

std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t stream) {
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ULL * (stream + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

}  // namespace

Result<GnssTime> parse_iso_gpst(std::string_view text) {
  int y = 0, mo = 0, d = 0, h = 0, mi = 0;
  double s = 0.0;
  std::string str(text);
  for (char& c : str) {
    if (c == 'T' || c == '/' || c == ':' || c == '-') c = ' ';
  }
  char tail = 0;
  const int n = std::sscanf(str.c_str(), "%d %d %d %d %d %lf %c", &y, &mo, &d, &h, &mi, &s, &tail);
  if (n != 6 || y < 1980 || y > 2100 || mo < 1 || mo > 12 || d < 1 || d > 31 || h < 0 || h > 23 ||
      mi < 0 || mi > 59 || !(s >= 0.0 && s < 60.0)) {
    std::string msg(1, '\'');
    msg.append(text.data(), text.size());
    msg += "' is not a GPST time YYYY-MM-DDThh:mm:ss[.fff]";
    return Error{msg};
  }
  return from_calendar(CalendarTime{y, mo, d, h, mi, s}, TimeSystem::kGpst);
}

Result<std::string> resolve_data_path(const std::string& raw, const ScenarioPaths& paths) {
  std::string p = raw;
  if (p.rfind(kSharedPrefix, 0) == 0) {
    if (paths.shared_data_dir.empty()) {
      return Error{"'" + raw + "' needs the shared-data folder (--shared-data DIR)"};
    }
    std::string rest = p.substr(kSharedPrefix.size());
    while (!rest.empty() && rest.front() == '/') rest.erase(rest.begin());
    return (std::filesystem::path(paths.shared_data_dir) / rest).string();
  }
  const std::filesystem::path fp(p);
  if (fp.is_relative() && !paths.base_dir.empty()) {
    return (std::filesystem::path(paths.base_dir) / fp).string();
  }
  return p;
}

Result<Scenario> parse_scenario(std::string_view yaml_text, const ScenarioPaths& paths) {
  YAML::Node root;
  try {
    // yaml-cpp reports syntax errors by exception; this is the one place they are caught.
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    return Error{std::string("scenario YAML: ") + e.what()};
  }
  std::optional<Error> err;
  Scenario sc;
  sc.text = std::string(yaml_text);
  sc.paths = paths;
  MapReader r(root, "", &err);
  r.string("name", &sc.name);
  {
    MapReader o(r.get("origin"), "origin", &err);
    double lat = 0, lon = 0;
    o.number("lat_deg", -85.0, 85.0, "deg", &lat, true);
    o.number("lon_deg", -180.0, 180.0, "deg", &lon, true);
    o.number("h_m", -500.0, 9000.0, "m", &sc.h0_m, true);
    o.finish();
    sc.lat0_rad = lat * kDegToRad;
    sc.lon0_rad = lon * kDegToRad;
  }
  std::string start;
  r.string("start_gpst", &start, true);
  if (!r.failed()) {
    Result<GnssTime> t = parse_iso_gpst(start);
    if (!t) return Error{"start_gpst: " + t.error().message};
    sc.start = *t;
  }
  r.number("duration_s", 1.0, 86400.0, "s", &sc.duration_s, true);
  r.number("interval_s", 0.05, 60.0, "s", &sc.interval_s);
  {
    const YAML::Node nav = r.get("nav");
    if (!r.failed()) {
      std::vector<std::string> raw;
      if (nav.IsScalar()) {
        raw.push_back(nav.Scalar());
      } else if (nav.IsSequence() && nav.size() > 0) {
        for (const YAML::Node& n : nav) {
          if (!n.IsScalar()) {
            r.fail("nav: expected file names");
            break;
          }
          raw.push_back(n.Scalar());
        }
      } else {
        r.fail("nav: missing (one or more broadcast RINEX navigation files)");
      }
      sc.nav_paths_raw = raw;
    }
  }
  {
    const YAML::Node sys = r.get("systems");
    if (!r.failed() && sys.IsDefined() && !sys.IsNull()) {
      if (!sys.IsSequence() || sys.size() == 0) {
        r.fail("systems: expected a non-empty list of gps, beidou, galileo, qzss");
      } else {
        sc.use_gps = sc.use_beidou = sc.use_galileo = sc.use_qzss = false;
        for (const YAML::Node& n : sys) {
          const std::string s = n.IsScalar() ? n.Scalar() : "";
          if (s == "gps") {
            sc.use_gps = true;
          } else if (s == "beidou") {
            sc.use_beidou = true;
          } else if (s == "galileo") {
            sc.use_galileo = true;
          } else if (s == "qzss") {
            sc.use_qzss = true;
          } else {
            r.fail("systems: '" + scalar_text(n) +
                   "' is not one of gps, beidou, galileo, qzss (GLONASS FDMA is not simulated)");
            break;
          }
        }
      }
    }
  }
  std::int64_t seed = 1;
  r.integer("seed", 0, 9007199254740992.0, &seed);
  sc.seed = static_cast<std::uint64_t>(seed);
  if (!err) read_buildings(r.get("buildings"), &err, &sc);
  if (!err) read_trees(r.get("trees"), &err, &sc);
  if (!err) read_bus_lanes(r.get("bus_lanes"), &err, &sc);
  if (!err) read_gnss_outages(r.get("gnss_outages"), &err, &sc);
  if (!err) read_trajectory(r.get("trajectory"), &err, &sc);
  if (!err) read_receiver(r.get("receiver"), &err, &sc.receiver);
  if (!err) {
    const YAML::Node a = r.get("atmosphere");
    if (a.IsDefined() && !a.IsNull()) {
      MapReader m(a, "atmosphere", &err);
      m.number("iono_model_error", -0.9, 5.0, "1", &sc.atmosphere.iono_model_error);
      m.number("tropo_model_error", -0.5, 1.0, "1", &sc.atmosphere.tropo_model_error);
      m.finish();
    }
  }
  if (!err) {
    const YAML::Node b = r.get("base");
    if (b.IsDefined() && !b.IsNull()) {
      MapReader m(b, "base", &err);
      double lat = 0, lon = 0;
      m.number("lat_deg", -85.0, 85.0, "deg", &lat, true);
      m.number("lon_deg", -180.0, 180.0, "deg", &lon, true);
      m.number("h_m", -500.0, 9000.0, "m", &sc.base_h_m, true);
      m.finish();
      sc.base_lat_rad = lat * kDegToRad;
      sc.base_lon_rad = lon * kDegToRad;
      sc.has_base = true;
    }
  }
  if (!err) {
    const YAML::Node m = r.get("mount");
    if (m.IsDefined() && !m.IsNull()) {
      MapReader mr(m, "mount", &err);
      read_pose(mr.get("lidar_to_body"), "mount.lidar_to_body", &err, &sc.mount.lidar_to_body);
      read_pose(mr.get("imu_to_body"), "mount.imu_to_body", &err, &sc.mount.imu_to_body);
      mr.finish();
    }
  }
  sc.lidar.seed = mix_seed(sc.seed, 1);
  sc.imu.seed = mix_seed(sc.seed, 2);
  if (!err) {
    const YAML::Node l = r.get("lidar");
    if (l.IsDefined() && !l.IsNull()) {
      MapReader m(l, "lidar", &err);
      m.number("range_noise_m", 0.0, 1.0, "m", &sc.lidar.range_noise_m);
      m.number("max_range_m", 5.0, 200.0, "m", &sc.lidar.max_range_m);
      m.number("rpm", 300.0, 1200.0, "rpm", &sc.lidar.rpm);
      std::string cal;
      m.string("calibration", &cal);
      m.finish();
      if (!err && !cal.empty()) {
        Result<std::string> p = resolve_data_path(cal, paths);
        if (!p) return Error{"lidar.calibration: " + p.error().message};
        sc.lidar.calibration_path = *p;
      }
    }
  }
  if (!err) {
    const YAML::Node i = r.get("imu");
    if (i.IsDefined() && !i.IsNull()) {
      MapReader m(i, "imu", &err);
      m.number("rate_hz", 1.0, 1000.0, "Hz", &sc.imu.rate_hz);
      m.number("gyro_noise_rad_s", 0.0, 0.1, "rad/s", &sc.imu.gyro_noise_rad_s);
      m.number("accel_noise_m_s2", 0.0, 2.0, "m/s^2", &sc.imu.accel_noise_m_s2);
      m.number("gyro_bias_rad_s", 0.0, 0.1, "rad/s", &sc.imu.gyro_bias_rad_s);
      m.number("accel_bias_m_s2", 0.0, 2.0, "m/s^2", &sc.imu.accel_bias_m_s2);
      m.number("roll_pitch_sigma_rad", 0.0, 0.2, "rad", &sc.imu.roll_pitch_sigma_rad);
      m.number("heading_drift_rad_per_s", 0.0, 0.1, "rad/s", &sc.imu.heading_drift_rad_per_s);
      m.finish();
    }
  }
  sc.fisheye.seed = mix_seed(sc.seed, 3);
  if (!err) read_fisheye(r.get("fisheye"), "fisheye", &err, &sc.fisheye);
  sc.camera.seed = mix_seed(sc.seed, 4);
  if (!err) read_camera(r.get("camera"), "camera", &err, &sc.camera);
  r.finish();
  if (err) return *err;
  sc.fisheye.t0 = sc.start;
  sc.camera.t0 = sc.start;
  sc.lidar.t0 = sc.start;
  sc.imu.t0 = sc.start;
  for (const std::string& raw : sc.nav_paths_raw) {
    Result<std::string> p = resolve_data_path(raw, paths);
    if (!p) return Error{"nav: " + p.error().message};
    sc.nav_paths.push_back(*p);
  }
  return sc;
}

Result<FisheyeSimOptions> parse_fisheye_options(std::string_view yaml_text,
                                                const std::string& name) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    return Error{name + ": " + e.what()};
  }
  std::optional<Error> err;
  FisheyeSimOptions f;
  f.enabled = true;
  read_fisheye(root, "fisheye", &err, &f);
  if (err) return Error{name + ": " + err->message};
  return f;
}

Result<ReceiverModel> parse_receiver_options(std::string_view yaml_text, const std::string& name,
                                             const ReceiverModel& base) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    return Error{name + ": " + e.what()};
  }
  if (!root.IsMap()) return Error{name + ": expected a map of the receiver section's keys"};
  std::optional<Error> err;
  ReceiverModel m = base;
  read_receiver(root, &err, &m);
  if (err) return Error{name + ": " + err->message};
  return m;
}

Result<Scenario> load_scenario(const std::string& path, const std::string& shared_data_dir) {
  Result<std::string> text = read_file(path);
  if (!text) return Error{path + ": " + text.error().message};
  ScenarioPaths paths;
  paths.base_dir = std::filesystem::path(path).parent_path().string();
  paths.shared_data_dir = shared_data_dir;
  Result<Scenario> sc = parse_scenario(*text, paths);
  if (!sc) return Error{path + ": " + sc.error().message};
  sc->source_path = path;
  return sc;
}

}  // namespace canyon::sim
