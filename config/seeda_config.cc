// The seed-A parameter file: YAML through the options' parameter tables, with errors that name
// file:line:col, the key, the value and the allowed range.
#include "config/seeda_config.h"

#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <span>

#include "core/common/param_spec.h"
#include "core/geo/geodesy.h"

namespace canyon {
namespace {

std::string where(std::string_view origin, const YAML::Node& n) {
  std::string w(origin);
  const YAML::Mark m = n.Mark();
  if (m.line >= 0) w += ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
  return w;
}

// Reads the scalar keys of one section into `o` through its parameter table: the key must be in
// the table, the value a number inside the range (and whole where the table says so).
// `text_key` (optional) takes the section's keys that are not numbers first: true when it took
// the key, an error when its value is wrong.
template <typename Options>
using TextKey = Result<bool> (*)(const std::string& full, const YAML::Node& key,
                                 const YAML::Node& value, std::string_view origin, Options* o);
template <typename Options>
Result<bool> apply_section(const YAML::Node& node, std::span<const ParamSpec<Options>> specs,
                           std::string_view path, std::string_view origin, Options* o,
                           TextKey<Options> text_key = nullptr) {
  if (!node.IsMap())
    return Error{where(origin, node) + ": " + std::string(path) + ": expected a map"};
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    const std::string full = std::string(path) + "." + key;
    if (text_key != nullptr) {
      const Result<bool> took = text_key(full, kv.first, kv.second, origin, o);
      if (!took) return took.error();
      if (*took) continue;
    }
    const ParamSpec<Options>* s = find_param(specs, key);
    if (s == nullptr) return Error{where(origin, kv.first) + ": " + full + ": unknown key"};
    double v = 0.0;
    if (!kv.second.IsScalar() || !YAML::convert<double>::decode(kv.second, v)) {
      return Error{where(origin, kv.second) + ": " + full + ": expected a number"};
    }
    char buf[256];
    if (!(v >= s->min && v <= s->max)) {
      std::snprintf(buf, sizeof(buf), ": %s: %g outside [%g, %g] %.*s", full.c_str(), v, s->min,
                    s->max, static_cast<int>(s->unit.size()), s->unit.data());
      return Error{where(origin, kv.second) + buf};
    }
    if (s->integer && v != std::floor(v)) {
      std::snprintf(buf, sizeof(buf), ": %s: %g is not a whole number", full.c_str(), v);
      return Error{where(origin, kv.second) + buf};
    }
    o->*(s->member) = v;
  }
  return true;
}

// rtk_ig.robust_loss: a name, not a number.
Result<bool> rtk_ig_text_key(const std::string& full, const YAML::Node& key,
                             const YAML::Node& value, std::string_view origin, RtkIgConfig* o) {
  if (key.as<std::string>() != "robust_loss") return false;
  const std::string name = value.IsScalar() ? value.as<std::string>() : std::string();
  if (!parse_robust_loss(name, &o->robust_loss)) {
    return Error{where(origin, value) + ": " + full + ": '" + name +
                 "' is not none, huber or cauchy"};
  }
  return true;
}

constexpr ParamSpec<RtkIgConfig> kRtkIgParams[] = {
    {"robust_threshold", "1", 0.5, 10.0, &RtkIgConfig::robust_threshold, false,
     "the window's Huber / Cauchy threshold on the SD code and Doppler, in robust-scale units"},
    {"gate_false_alarm", "1", 0.0, 0.5, &RtkIgConfig::gate_false_alarm, false,
     "signals beyond the two-sided normal quantile of this false alarm (robust-scale units) "
     "leave the solve (0 = no gate)"},
    {"exclude_wls_fde", "1", 0.0, 1.0, &RtkIgConfig::exclude_wls_fde, true,
     "1: the code and Doppler of satellites the epoch's WLS excluded by FDE stay out"},
    {"code_variance_weighted", "1", 0.0, 1.0, &RtkIgConfig::code_variance_weighted, true,
     "1: the AR gate's code variance factor over the code the window weighted; 0: over the raw "
     "SDs"},
};

Result<Eigen::Isometry3d> read_matrix(const YAML::Node& n, std::string_view path,
                                      std::string_view origin) {
  // Accepts a plain list or an OpenCV-style {rows, cols, dt, data} map.
  const YAML::Node data = n.IsMap() ? n["data"] : n;
  if (!data.IsSequence() || data.size() != 16) {
    return Error{where(origin, n) + ": " + std::string(path) +
                 ": expected 16 numbers (row-major 4x4)"};
  }
  std::array<double, 16> m{};
  for (std::size_t i = 0; i < 16; ++i) {
    if (!YAML::convert<double>::decode(data[i], m[i])) {
      return Error{where(origin, data[i]) + ": " + std::string(path) + ": element " +
                   std::to_string(i) + " is not a number"};
    }
  }
  auto iso = isometry_from_row_major(m, 1e-4);
  if (!iso) return Error{where(origin, n) + ": " + std::string(path) + ": " + iso.error().message};
  return *iso;
}

}  // namespace

std::span<const ParamSpec<RtkIgConfig>> rtk_ig_params() { return kRtkIgParams; }

bool parse_robust_loss(std::string_view name, RobustLoss* out) {
  if (name == "none") {
    *out = RobustLoss::kNone;
  } else if (name == "huber") {
    *out = RobustLoss::kHuber;
  } else if (name == "cauchy") {
    *out = RobustLoss::kCauchy;
  } else {
    return false;
  }
  return true;
}

SeedaConfig default_seeda_config() {
  SeedaConfig c;
  // UrbanNav-HK-Data20190428 extrinsic.yaml, body_T_LiDAR (body = the Xsens IMU).
  static constexpr std::array<double, 16> kUrbanNavBodyTLidar = {
      2.67949e-08, -1, 0, 0, 1, 2.67949e-08, 0, 0, 0, 0, 1, -0.28, 0, 0, 0, 1};
  c.body_T_lidar = *isometry_from_row_major(kUrbanNavBodyTLidar, 1e-4);
  return c;
}

Result<SeedaConfig> parse_seeda_config(std::string_view yaml_text, std::string_view origin) {
  SeedaConfig c = default_seeda_config();
  try {
    const YAML::Node root = YAML::Load(std::string(yaml_text));
    if (root.IsNull()) return c;
    if (!root.IsMap()) return Error{std::string(origin) + ": expected a map at the top level"};
    for (const auto& kv : root) {
      const std::string section = kv.first.as<std::string>();
      const YAML::Node& n = kv.second;
      Result<bool> r = true;
      if (section == "nlos") {
        r = apply_section(n, nlos_params(), "nlos", origin, &c.nlos);
      } else if (section == "camera") {
        r = apply_section(n, camera_nlos_params(), "camera", origin, &c.camera);
      } else if (section == "weighting") {
        r = apply_section(n, cn0_weighting_params(), "weighting", origin, &c.weighting);
        c.weighting_given = true;
      } else if (section == "lidar") {
        if (!n.IsMap()) return Error{where(origin, n) + ": lidar: expected a map"};
        for (const auto& sub : n) {
          const std::string name = sub.first.as<std::string>();
          const std::string path = "lidar." + name;
          if (name == "odometry") {
            r = apply_section(sub.second, lidar_odometry_params(), path, origin, &c.lidar);
          } else if (name == "deskew") {
            r = apply_section(sub.second, deskew_params(), path, origin, &c.lidar.deskew);
          } else if (name == "voxel") {
            r = apply_section(sub.second, voxel_filter_params(), path, origin, &c.lidar.voxel);
          } else if (name == "ground_voxel") {
            r = apply_section(sub.second, voxel_filter_params(), path, origin,
                              &c.lidar.ground_voxel);
          } else if (name == "ground") {
            r = apply_section(sub.second, ground_filter_params(), path, origin, &c.lidar.ground);
          } else if (name == "icp") {
            r = apply_section(sub.second, icp_params(), path, origin, &c.lidar.icp);
          } else if (name == "map") {
            r = apply_section(sub.second, sliding_window_map_params(), path, origin, &c.lidar.map);
          } else {
            return Error{where(origin, sub.first) + ": " + path +
                         ": unknown section (odometry, deskew, voxel, ground_voxel, ground, icp, "
                         "map)"};
          }
          if (!r) return r.error();
        }
      } else if (section == "rtk_ig") {
        r = apply_section(n, rtk_ig_params(), "rtk_ig", origin, &c.rtk_ig, &rtk_ig_text_key);
      } else if (section == "extrinsic") {
        if (!n.IsMap()) return Error{where(origin, n) + ": extrinsic: expected a map"};
        for (const auto& sub : n) {
          const std::string name = sub.first.as<std::string>();
          if (name == "body_T_lidar") {
            auto m = read_matrix(sub.second, "extrinsic.body_T_lidar", origin);
            if (!m) return m.error();
            c.body_T_lidar = *m;
          } else if (name == "body_T_imu") {
            auto m = read_matrix(sub.second, "extrinsic.body_T_imu", origin);
            if (!m) return m.error();
            c.body_T_imu = *m;
          } else {
            return Error{where(origin, sub.first) + ": extrinsic." + name +
                         ": unknown key (body_T_lidar, body_T_imu)"};
          }
        }
      } else {
        return Error{where(origin, kv.first) + ": " + section +
                     ": unknown section (lidar, nlos, camera, weighting, extrinsic, rtk_ig)"};
      }
      if (!r) return r.error();
    }
  } catch (const YAML::Exception& ex) {
    std::string w(origin);
    if (ex.mark.line >= 0)
      w += ":" + std::to_string(ex.mark.line + 1) + ":" + std::to_string(ex.mark.column + 1);
    return Error{w + ": " + ex.msg};
  }
  // Cross-field checks (e.g. step vs radius) of the options structs themselves.
  std::string err;
  if (!c.lidar.is_valid(&err)) return Error{std::string(origin) + ": lidar: " + err};
  if (!c.nlos.is_valid(&err)) return Error{std::string(origin) + ": nlos: " + err};
  return c;
}

Result<SeedaConfig> load_seeda_config(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{path + ": cannot open the seed-A configuration"};
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return Error{path + ": read error"};
  return parse_seeda_config(text, path);
}

Result<NlosStageOptions> seeda_stage_options(const SeedaConfig& config, NlosMode mode,
                                             const SppOptions& spp, NlosSensorMode sensor) {
  NlosStageOptions so;
  so.mode = mode;
  so.nlos = config.nlos;
  so.spp = spp;
  if (config.weighting_given) {
    const WeightingModel model = so.spp.weighting.model;
    so.spp.weighting = config.weighting;
    so.spp.weighting.model = model;
  }
  so.sensor = sensor;
  so.camera = config.camera;
  std::string err;
  if (!so.is_valid(&err)) return Error{"invalid NLOS stage options: " + err};
  return so;
}

fusion::LioOptions seeda_lio_options(const SeedaConfig& config,
                                     const Eigen::Vector3d& approx_ecef_m,
                                     double max_solver_time_s) {
  fusion::LioOptions o;
  if (approx_ecef_m.norm() > 6.0e6) {
    const Eigen::Vector3d llh = geo::ecef_to_llh(approx_ecef_m);
    o.window.gravity_m_s2 = geo::normal_gravity_m_s2(llh.x(), llh.z());
  }
  o.window.lever_arm_m = config.body_T_imu.inverse().translation();
  o.vehicle.imu_T_vehicle = config.body_T_imu.inverse();  // the body frame is the vehicle's
  // The non-holonomic constraint stays off where fixes feed the LIO back (canyond, canyon solve
  // --lio). On the real TST drive LIO-aided CR-WLS went from 7.35 m to 49.1 m 2-D mean with it:
  // segment 1's start solve stopped at 10 iterations with the window tilted 2.3 deg (the
  // Doppler start velocity's lateral component turned into gravity), frozen by the map; with
  // the start solve converged (LioOptions::start_iterations) segment 1 is 2.79 m as without it,
  // but segment 2 (a restart at 10.8 m/s) is 13.8 m against 12.0 m without (all: 8.23 m): its
  // gyro bias runs to 0.01 rad/s within 0.4 s of the restart and the tilt to 3 deg.
  o.vehicle.lateral_sigma_m_s = 0.0;
  o.window.newest_covariance = true;
  o.window.max_solver_time_s = max_solver_time_s;
  return o;
}

fusion::RtkLioOptions seeda_rtk_lio_options(const fusion::LioOptions& lio, bool landmarks,
                                            fusion::FloatFeedback float_feedback) {
  fusion::RtkLioOptions o;
  o.lever_arm_m = lio.window.lever_arm_m;
  o.use_landmarks = landmarks;
  o.float_feedback = float_feedback;
  return o;
}

fusion::RtkIgOptions seeda_rtk_ig_options(const SeedaConfig& config, const rtk::RtkOptions& rtk,
                                          const Eigen::Vector3d& approx_ecef_m,
                                          double max_solver_time_s) {
  fusion::RtkIgOptions o = fusion::RtkIgOptions::defaults();
  const fusion::LioOptions lio = seeda_lio_options(config, approx_ecef_m, max_solver_time_s);
  o.rtk = rtk;
  o.window.gravity_m_s2 = lio.window.gravity_m_s2;
  o.window.lever_arm_m = lio.window.lever_arm_m;
  o.window.max_solver_time_s = max_solver_time_s;
  o.noise = lio.noise;
  // AR gates and the wrong-fix protection as the RTK stage's.
  o.window.ar_ratio = rtk.ratio_threshold;
  o.window.ar_min_success_rate = rtk.min_success_rate;
  o.window.ar_min_ambiguities = rtk.min_fix_ambiguities;
  o.window.ar_max_drops = rtk.partial_ar ? rtk.max_partial_drops : 0;
  o.window.ar_code_variance_factor = rtk.ar_code_variance_factor;
  o.window.code_variance_time_constant_s = rtk.code_variance_time_constant_s;
  o.window.wrong_fix_check = rtk.wrong_fix_check;
  o.window.wrong_fix_false_alarm = rtk.wrong_fix_false_alarm;
  o.window.gnss_robust_loss = config.rtk_ig.robust_loss;
  o.window.gnss_robust_threshold = config.rtk_ig.robust_threshold;
  o.window.gnss_gate_false_alarm = config.rtk_ig.gate_false_alarm;
  o.window.ar_code_variance_weighted = config.rtk_ig.code_variance_weighted != 0.0;
  o.exclude_wls_fde = config.rtk_ig.exclude_wls_fde != 0.0;
  return o;
}

void seeda_rtk_ig_camera(const SeedaConfig& config, const CameraCalibration& camera,
                         fusion::RtkIgOptions* o) {
  o->use_camera = true;
  o->camera = camera.intrinsics;
  o->window.camera_focal_px = camera.intrinsics.fx;
  o->window.visual_selection.focal_px = camera.intrinsics.fx;
  if (camera.has_body_T_cam) {
    const Eigen::Isometry3d imu_T_cam = config.body_T_imu.inverse() * camera.camera_to_body;
    o->window.camera.camera_to_body = Eigen::Quaterniond(imu_T_cam.rotation()).normalized();
    o->window.camera.camera_in_body_m = imu_T_cam.translation();
  } else {
    o->window.camera.camera_to_body = Eigen::Quaterniond(config.body_T_imu.rotation()).conjugate() *
                                      fusion::WindowOptions{}.camera.camera_to_body;
    o->window.camera.camera_in_body_m = Eigen::Vector3d::Zero();
  }
}

}  // namespace canyon
