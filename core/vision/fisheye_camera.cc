// Fisheye camera models: projection, Newton unprojection, option checks, satellite projection.
#include "core/vision/fisheye_camera.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "core/lidar/param_check.h"

namespace canyon::vision {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
using O = FisheyeOptions;
// A direction exactly on the FOV cone stays inside after a round trip through atan2.
constexpr double kEdgeTolerance_rad = 1e-12;

constexpr std::array<ParamSpec<O>, 11> kFisheyeParams{{
    {"width_px", "px", 16.0, 4096.0, &O::width_px, true, "image width"},
    {"height_px", "px", 16.0, 4096.0, &O::height_px, true, "image height"},
    {"f_px", "px", 1.0, 10000.0, &O::f_px, false, "focal length (r = f theta, equidistant)"},
    {"aspect", "1", 0.5, 2.0, &O::aspect, false, "fy / fx"},
    {"cx_px", "px", -0.5, 4095.5, &O::cx_px, false, "principal point, column"},
    {"cy_px", "px", -0.5, 4095.5, &O::cy_px, false, "principal point, row"},
    {"fov_deg", "deg", 180.0, 190.0, &O::fov_deg, false, "full field of view"},
    {"k1", "1", -1.0, 1.0, &O::k1, false, "Kannala-Brandt theta^3 coefficient"},
    {"k2", "1", -1.0, 1.0, &O::k2, false, "Kannala-Brandt theta^5 coefficient"},
    {"k3", "1", -1.0, 1.0, &O::k3, false, "Kannala-Brandt theta^7 coefficient"},
    {"k4", "1", -1.0, 1.0, &O::k4, false, "Kannala-Brandt theta^9 coefficient"},
}};

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

// d theta_d / d theta of the Kannala-Brandt polynomial.
double kb_slope(const O& o, double t) {
  const double t2 = t * t;
  return 1.0 + t2 * (3.0 * o.k1 + t2 * (5.0 * o.k2 + t2 * (7.0 * o.k3 + t2 * 9.0 * o.k4)));
}

}  // namespace

std::string_view to_string(FisheyeModel m) {
  return m == FisheyeModel::kKannalaBrandt ? "kannala_brandt" : "equidistant";
}

bool parse_fisheye_model(std::string_view text, FisheyeModel* out) {
  if (text == "equidistant") {
    *out = FisheyeModel::kEquidistant;
  } else if (text == "kannala_brandt") {
    *out = FisheyeModel::kKannalaBrandt;
  } else {
    return false;
  }
  return true;
}

std::span<const ParamSpec<FisheyeOptions>> fisheye_params() { return kFisheyeParams; }

bool FisheyeOptions::is_valid(std::string* error) const {
  if (!check_params(fisheye_params(), *this, error)) return false;
  auto fail = [&](const std::string& m) {
    if (error != nullptr) *error = m;
    return false;
  };
  if (cx_px > width_px - 0.5) {
    return fail("cx_px: " + number(cx_px) + " outside [-0.5, " + number(width_px - 0.5) +
                "] px (the image width)");
  }
  if (cy_px > height_px - 0.5) {
    return fail("cy_px: " + number(cy_px) + " outside [-0.5, " + number(height_px - 0.5) +
                "] px (the image height)");
  }
  if (model == FisheyeModel::kKannalaBrandt) {
    const double half = 0.5 * fov_deg * kDegToRad;
    constexpr int kSteps = 1000;
    for (int i = 0; i <= kSteps; ++i) {
      const double t = half * i / kSteps;
      if (!(kb_slope(*this, t) > 0.0)) {
        return fail("k1..k4: theta_d stops increasing at theta = " + number(t / kDegToRad) +
                    " deg, inside the field of view (" + number(fov_deg) +
                    " deg): the model does not invert there");
      }
    }
  }
  return true;
}

Result<FisheyeCamera> FisheyeCamera::create(const FisheyeOptions& options) {
  std::string error;
  if (!options.is_valid(&error)) return Error{error};
  FisheyeCamera c;
  c.o_ = options;
  c.width_ = static_cast<int>(options.width_px);
  c.height_ = static_cast<int>(options.height_px);
  c.half_fov_rad_ = 0.5 * options.fov_deg * kDegToRad;
  c.max_theta_d_rad_ = c.distort(c.half_fov_rad_);
  return c;
}

double FisheyeCamera::distort(double theta_rad) const {
  if (o_.model == FisheyeModel::kEquidistant) return theta_rad;
  const double t2 = theta_rad * theta_rad;
  return theta_rad * (1.0 + t2 * (o_.k1 + t2 * (o_.k2 + t2 * (o_.k3 + t2 * o_.k4))));
}

double FisheyeCamera::undistort(double theta_d_rad) const {
  if (o_.model == FisheyeModel::kEquidistant) return theta_d_rad;
  // theta_d is increasing on [0, half_fov] (checked at creation), so Newton from theta = theta_d
  // converges there in a few steps; the loop is bounded for inputs beyond it.
  double t = theta_d_rad;
  for (int i = 0; i < 50; ++i) {
    const double step = (distort(t) - theta_d_rad) / kb_slope(o_, t);
    t -= step;
    if (std::fabs(step) < 1e-15) break;
  }
  return t;
}

Pixel FisheyeCamera::project(const Eigen::Vector3d& d) const {
  Pixel p;
  const double rxy = std::hypot(d.x(), d.y());
  if (!(rxy > 0.0 || d.z() > 0.0)) return p;  // zero vector or straight backwards
  const double theta = std::atan2(rxy, d.z());
  const double theta_d = distort(theta);
  double cos_phi = 1.0, sin_phi = 0.0;
  if (rxy > 0.0) {
    cos_phi = d.x() / rxy;
    sin_phi = d.y() / rxy;
  }
  p.u_px = o_.cx_px + o_.f_px * theta_d * cos_phi;
  p.v_px = o_.cy_px + o_.f_px * o_.aspect * theta_d * sin_phi;
  p.in_fov = theta <= half_fov_rad_ + kEdgeTolerance_rad;
  p.in_image = p.in_fov && p.u_px >= -0.5 && p.u_px <= width_ - 0.5 && p.v_px >= -0.5 &&
               p.v_px <= height_ - 0.5;
  return p;
}

bool FisheyeCamera::unproject(double u_px, double v_px, Eigen::Vector3d* ray) const {
  const double mx = (u_px - o_.cx_px) / o_.f_px;
  const double my = (v_px - o_.cy_px) / (o_.f_px * o_.aspect);
  const double theta_d = std::hypot(mx, my);
  if (theta_d > max_theta_d_rad_ + kEdgeTolerance_rad) return false;
  const double theta = undistort(theta_d);
  const double s = std::sin(theta);
  if (theta_d > 0.0) {
    *ray = Eigen::Vector3d(s * mx / theta_d, s * my / theta_d, std::cos(theta));
  } else {
    *ray = Eigen::Vector3d::UnitZ();
  }
  return true;
}

Eigen::Vector3d enu_from_az_el(double az_rad, double el_rad) {
  const double c = std::cos(el_rad);
  return {c * std::sin(az_rad), c * std::cos(az_rad), std::sin(el_rad)};
}

Pixel project_az_el(const FisheyeCamera& camera, double az_rad, double el_rad,
                    const Eigen::Quaterniond& body_to_enu, const Eigen::Matrix3d& camera_to_body) {
  const Eigen::Vector3d d_enu = enu_from_az_el(az_rad, el_rad);
  const Eigen::Vector3d d_cam = camera_to_body.transpose() * (body_to_enu.conjugate() * d_enu);
  return camera.project(d_cam);
}

}  // namespace canyon::vision
