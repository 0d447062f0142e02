// The sky camera's model and mount from YAML.
#include "config/sky_camera.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/lidar/lidar_odometry.h"

namespace canyon {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

// A sequence of n numbers each in [lo, hi].
Result<bool> numbers_of(const YAML::Node& node, const std::string& key, std::size_t n, double lo,
                        double hi, double* out) {
  if (!node.IsSequence() || node.size() != n) {
    return Error{key + ": expected a list of " + std::to_string(n) + " numbers"};
  }
  for (std::size_t i = 0; i < n; ++i) {
    double v = 0.0;
    try {
      v = node[i].as<double>();
    } catch (const YAML::Exception&) {
      return Error{key + "[" + std::to_string(i) + "]: not a number"};
    }
    if (!(v >= lo && v <= hi)) {
      return Error{key + "[" + std::to_string(i) + "]: " + num(v) + " outside [" + num(lo) + ", " +
                   num(hi) + "]"};
    }
    out[i] = v;
  }
  return true;
}

Result<Eigen::Isometry3d> read_mount(const YAML::Node& m, const std::string& key) {
  if (!m.IsMap()) return Error{key + ": expected a map (translation_m, rpy_deg | matrix)"};
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  if (m["matrix"]) {
    double v[16];
    if (auto r = numbers_of(m["matrix"], key + ".matrix", 16, -1e3, 1e3, v); !r) return r.error();
    // The same check and re-orthonormalisation as the seed-A extrinsics.
    auto iso = isometry_from_row_major(v);
    if (!iso) return Error{key + ".matrix: " + iso.error().message};
    return *iso;
  }
  double t[3] = {0, 0, 0}, rpy[3] = {0, 0, 0};
  for (const auto& kv : m) {
    const std::string k = kv.first.as<std::string>();
    std::string path = key;
    path.append(".").append(k);
    Result<bool> r = true;
    if (k == "translation_m") {
      r = numbers_of(kv.second, path, 3, -10.0, 10.0, t);
    } else if (k == "rpy_deg") {
      r = numbers_of(kv.second, path, 3, -360.0, 360.0, rpy);
    } else {
      r = Error{path.append(": unknown key (translation_m, rpy_deg, matrix)")};
    }
    if (!r) return r.error();
  }
  const double d = kPi / 180.0;
  pose.linear() = (Eigen::AngleAxisd(rpy[2] * d, Eigen::Vector3d::UnitZ()) *
                   Eigen::AngleAxisd(rpy[1] * d, Eigen::Vector3d::UnitY()) *
                   Eigen::AngleAxisd(rpy[0] * d, Eigen::Vector3d::UnitX()))
                      .toRotationMatrix();
  pose.translation() = Eigen::Vector3d(t[0], t[1], t[2]);
  return pose;
}

Result<SkyCameraModel> read_camera(const YAML::Node& node, const std::string& key) {
  SkyCameraModel out;
  if (!node.IsMap()) return Error{key + ": expected a map of the camera keys"};
  bool has_cx = false, has_cy = false;
  for (const auto& kv : node) {
    const std::string k = kv.first.as<std::string>();
    std::string path = key;
    path.append(".").append(k);
    if (k == "enabled" || k == "rate_hz" || k == "seed" || k == "threads") continue;  // sim's
    if (k == "model") {
      const std::string m = kv.second.as<std::string>("");
      if (!vision::parse_fisheye_model(m, &out.camera.model)) {
        return Error{
            path.append(": '").append(m).append("' is not one of equidistant, kannala_brandt")};
      }
      continue;
    }
    if (k == "mount") {
      auto mount = read_mount(kv.second, path);
      if (!mount) return mount.error();
      out.camera_to_body = *mount;
      continue;
    }
    const ParamSpec<vision::FisheyeOptions>* spec = find_param(vision::fisheye_params(), k);
    if (spec == nullptr) return Error{path + ": unknown key"};
    double v = 0.0;
    try {
      v = kv.second.as<double>();
    } catch (const YAML::Exception&) {
      return Error{path + ": not a number"};
    }
    if (spec->integer && v != std::floor(v)) return Error{path + ": " + num(v) + " is not whole"};
    out.camera.*(spec->member) = v;
    has_cx = has_cx || k == "cx_px";
    has_cy = has_cy || k == "cy_px";
  }
  // The principal point follows the image size unless given.
  if (!has_cx) out.camera.cx_px = 0.5 * (out.camera.width_px - 1.0);
  if (!has_cy) out.camera.cy_px = 0.5 * (out.camera.height_px - 1.0);
  std::string e;
  if (!out.camera.is_valid(&e)) return Error{key + "." + e};
  return out;
}

}  // namespace

Eigen::Isometry3d SkyCameraModel::default_camera_to_body() {
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = Eigen::AngleAxisd(0.5 * kPi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  m.translation() = Eigen::Vector3d(0.0, 0.0, 0.1);
  return m;
}

Result<SkyCameraModel> parse_sky_camera(std::string_view yaml_text, const std::string& name) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    return Error{name + ": " + e.what()};
  }
  const bool scenario = root.IsMap() && root["fisheye"];
  auto cam = read_camera(scenario ? root["fisheye"] : root, "fisheye");
  if (!cam) return Error{name + ": " + cam.error().message};
  return cam;
}

Result<SkyCameraModel> load_sky_camera(const std::string& fisheye_yaml,
                                       const std::string& images_dir) {
  const std::string path = !fisheye_yaml.empty()
                               ? fisheye_yaml
                               : (std::filesystem::path(images_dir) / ".." / "scenario.yaml")
                                     .lexically_normal()
                                     .string();
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return Error{fisheye_yaml.empty()
                     ? "the sky camera's model: no camera file given and no " + path
                     : path + ": cannot open"};
  }
  std::ostringstream ss;
  ss << in.rdbuf();
  const std::string text = std::move(ss).str();
  if (fisheye_yaml.empty()) {
    // A scenario without a fisheye section has no sky camera.
    try {
      const YAML::Node root = YAML::Load(text);
      if (!root.IsMap() || !root["fisheye"]) return Error{path + ": no fisheye section"};
    } catch (const YAML::Exception& e) {
      return Error{path + ": " + e.what()};
    }
  }
  return parse_sky_camera(text, path);
}

}  // namespace canyon
