// The forward camera's calibration from its camera.yaml (see forward_camera.h).
#include "config/forward_camera.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <optional>
#include <sstream>
#include <utility>

namespace canyon {

Result<CameraCalibration> parse_camera_yaml(std::string_view text, const std::string& name) {
  std::string body(text);
  // cv::FileStorage's "%YAML:1.0" directive is not YAML 1.2: drop it.
  if (body.rfind("%YAML", 0) == 0) {
    const std::size_t nl = body.find('\n');
    body = nl == std::string::npos ? std::string() : body.substr(nl + 1);
  }
  YAML::Node root;
  try {
    root = YAML::Load(body);
  } catch (const YAML::Exception& e) {
    return Error{name + ": " + e.what()};
  }
  if (!root.IsMap()) return Error{name + ": expected a map (model_type, image_width, ...)"};
  CameraCalibration c;
  auto number = [&](const YAML::Node& parent, const std::string& key, const std::string& path,
                    double* out, bool required) -> std::optional<Error> {
    const YAML::Node n = parent[key];
    if (!n.IsDefined() || n.IsNull()) {
      if (required) return Error{name + ": " + path + ": missing"};
      return std::nullopt;
    }
    double v = 0.0;
    if (!n.IsScalar() || !YAML::convert<double>::decode(n, v) || !std::isfinite(v)) {
      return Error{name + ": " + path + ": '" + (n.IsScalar() ? n.Scalar() : "?") +
                   "' is not a number"};
    }
    *out = v;
    return std::nullopt;
  };
  if (root["model_type"].IsDefined() && root["model_type"].IsScalar() &&
      root["model_type"].Scalar() != "PINHOLE") {
    return Error{name + ": model_type: '" + root["model_type"].Scalar() +
                 "' is not PINHOLE (the only model read)"};
  }
  double w = 0, h = 0;
  vision::PinholeIntrinsics& k = c.intrinsics;
  if (auto e = number(root, "image_width", "image_width", &w, true)) return *e;
  if (auto e = number(root, "image_height", "image_height", &h, true)) return *e;
  if (w != std::floor(w) || h != std::floor(h) || w < 16 || h < 16 || w > 8192 || h > 8192) {
    return Error{name + ": image_width/image_height: " + std::to_string(w) + " x " +
                 std::to_string(h) + " not whole numbers in [16, 8192]"};
  }
  k.width = static_cast<int>(w);
  k.height = static_cast<int>(h);
  const YAML::Node dist = root["distortion_parameters"];
  const YAML::Node proj = root["projection_parameters"];
  if (!dist.IsMap()) return Error{name + ": distortion_parameters: missing (k1 k2 p1 p2)"};
  if (!proj.IsMap()) return Error{name + ": projection_parameters: missing (fx fy cx cy)"};
  const std::pair<const char*, double*> dkeys[] = {
      {"k1", &k.k1}, {"k2", &k.k2}, {"p1", &k.p1}, {"p2", &k.p2}};
  for (const auto& [key, out] : dkeys) {
    if (auto e = number(dist, key, std::string("distortion_parameters.") + key, out, true)) {
      return *e;
    }
  }
  const std::pair<const char*, double*> pkeys[] = {
      {"fx", &k.fx}, {"fy", &k.fy}, {"cx", &k.cx}, {"cy", &k.cy}};
  for (const auto& [key, out] : pkeys) {
    if (auto e = number(proj, key, std::string("projection_parameters.") + key, out, true)) {
      return *e;
    }
  }
  std::string err;
  if (!k.is_valid(&err)) return Error{name + ": " + err};
  if (auto e = number(root, "rate_hz", "rate_hz", &c.rate_hz, false)) return *e;
  if (auto e = number(root, "pixel_sigma_px", "pixel_sigma_px", &c.pixel_sigma_px, false)) {
    return *e;
  }
  const YAML::Node m = root["body_T_cam"];
  if (m.IsDefined() && !m.IsNull()) {
    const YAML::Node data = m["data"];
    if (!data.IsSequence() || data.size() != 16) {
      return Error{name + ": body_T_cam.data: expected 16 numbers (a 4x4 row-major matrix)"};
    }
    Eigen::Matrix4d mat;
    for (int i = 0; i < 16; ++i) {
      double v = 0.0;
      if (!data[i].IsScalar() || !YAML::convert<double>::decode(data[i], v) || !std::isfinite(v)) {
        return Error{name + ": body_T_cam.data[" + std::to_string(i) + "]: not a number"};
      }
      mat(i / 4, i % 4) = v;
    }
    const Eigen::Matrix3d r = mat.topLeftCorner<3, 3>();
    if ((r * r.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 || r.determinant() < 0 ||
        (mat.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-12) {
      return Error{name + ": body_T_cam: not a rigid transform"};
    }
    c.has_body_T_cam = true;
    c.camera_to_body.matrix() = mat;
  }
  return c;
}

Result<CameraCalibration> load_camera_yaml(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{path + ": cannot open"};
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_camera_yaml(std::move(ss).str(), path);
}

}  // namespace canyon
