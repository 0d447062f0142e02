// Pinhole camera with radial-tangential distortion (see pinhole_camera.h).
#include "core/vision/pinhole_camera.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace canyon::vision {
namespace {

std::string number_text(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

bool check(const char* key, double v, double lo, double hi, const char* unit, std::string* error) {
  if (std::isfinite(v) && v >= lo && v <= hi) return true;
  if (error != nullptr) {
    *error = std::string(key) + ": " + number_text(v) + " outside [" + number_text(lo) + ", " +
             number_text(hi) + "] " + unit;
  }
  return false;
}

// Distorted normalized radius of the image corner farthest from the principal point.
double corner_radius(const PinholeIntrinsics& k) {
  double r = 0.0;
  for (const double u : {-0.5, k.width - 0.5}) {
    for (const double v : {-0.5, k.height - 0.5}) {
      r = std::max(r, std::hypot((u - k.cx) / k.fx, (v - k.cy) / k.fy));
    }
  }
  return r;
}

// The undistorted radius out to which the radial part r (1 + k1 r^2 + k2 r^4) keeps a slope
// above 0.05 and first exceeds 1.1 x the corner radius (plus the tangential terms' reach);
// 0 when the slope falls first (the distortion folds inside the image).
double one_to_one_radius(const PinholeIntrinsics& k) {
  const double target = 1.1 * corner_radius(k) + 3.0 * (std::fabs(k.p1) + std::fabs(k.p2));
  constexpr double kStep = 1e-3;
  for (double r = 0.0; r < 50.0; r += kStep) {
    const double r2 = r * r;
    const double slope = 1.0 + 3.0 * k.k1 * r2 + 5.0 * k.k2 * r2 * r2;
    if (slope < 0.05) return 0.0;
    if (r * (1.0 + k.k1 * r2 + k.k2 * r2 * r2) >= target) return r;
  }
  return 0.0;
}

}  // namespace

bool PinholeIntrinsics::is_valid(std::string* error) const {
  if (!check("width_px", width, 16, 8192, "px", error) ||
      !check("height_px", height, 16, 8192, "px", error) ||
      !check("fx", fx, 1.0, 1e5, "px", error) || !check("fy", fy, 1.0, 1e5, "px", error) ||
      !check("cx", cx, -0.5, width - 0.5, "px", error) ||
      !check("cy", cy, -0.5, height - 0.5, "px", error) ||
      !check("k1", k1, -2.0, 2.0, "1", error) || !check("k2", k2, -2.0, 2.0, "1", error) ||
      !check("p1", p1, -0.5, 0.5, "1", error) || !check("p2", p2, -0.5, 0.5, "1", error)) {
    return false;
  }
  if (one_to_one_radius(*this) <= 0.0) {
    if (error != nullptr) {
      *error = "k1: " + number_text(k1) + " with k2 " + number_text(k2) +
               " folds the image over (the radial distortion stops increasing inside it)";
    }
    return false;
  }
  return true;
}

Result<PinholeCamera> PinholeCamera::create(const PinholeIntrinsics& intrinsics) {
  std::string e;
  if (!intrinsics.is_valid(&e)) return Error{e};
  PinholeCamera c;
  c.k_ = intrinsics;
  c.max_radius_ = one_to_one_radius(intrinsics);
  return c;
}

Eigen::Vector2d PinholeCamera::distort(const Eigen::Vector2d& xy, Eigen::Matrix2d* jac) const {
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + k_.k1 * r2 + k_.k2 * r2 * r2;
  Eigen::Vector2d d(x * radial + 2.0 * k_.p1 * x * y + k_.p2 * (r2 + 2.0 * x * x),
                    y * radial + k_.p1 * (r2 + 2.0 * y * y) + 2.0 * k_.p2 * x * y);
  if (jac != nullptr) {
    const double dradial = k_.k1 + 2.0 * k_.k2 * r2;  // d radial / d r2
    (*jac)(0, 0) = radial + 2.0 * x * x * dradial + 2.0 * k_.p1 * y + 6.0 * k_.p2 * x;
    (*jac)(0, 1) = 2.0 * x * y * dradial + 2.0 * k_.p1 * x + 2.0 * k_.p2 * y;
    (*jac)(1, 0) = 2.0 * x * y * dradial + 2.0 * k_.p1 * x + 2.0 * k_.p2 * y;
    (*jac)(1, 1) = radial + 2.0 * y * y * dradial + 6.0 * k_.p1 * y + 2.0 * k_.p2 * x;
  }
  return d;
}

bool PinholeCamera::in_image(const Eigen::Vector2d& px) const {
  return px.x() >= -0.5 && px.x() <= k_.width - 0.5 && px.y() >= -0.5 && px.y() <= k_.height - 0.5;
}

bool PinholeCamera::project(const Eigen::Vector3d& p_cam, Eigen::Vector2d* px) const {
  if (!(p_cam.z() > 1e-3)) return false;
  const Eigen::Vector2d xy(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z());
  if (!(xy.norm() <= max_radius_)) return false;
  const Eigen::Vector2d d = distort(xy);
  *px = Eigen::Vector2d(k_.fx * d.x() + k_.cx, k_.fy * d.y() + k_.cy);
  return in_image(*px);
}

Eigen::Vector2d PinholeCamera::normalized(const Eigen::Vector2d& px) const {
  const Eigen::Vector2d target((px.x() - k_.cx) / k_.fx, (px.y() - k_.cy) / k_.fy);
  Eigen::Vector2d xy = target;
  for (int it = 0; it < 30; ++it) {
    Eigen::Matrix2d jac;
    const Eigen::Vector2d r = distort(xy, &jac) - target;
    if (r.squaredNorm() < 1e-32) break;
    const double det = jac(0, 0) * jac(1, 1) - jac(0, 1) * jac(1, 0);
    if (!(std::fabs(det) > 1e-12)) break;
    const Eigen::Vector2d step((jac(1, 1) * r.x() - jac(0, 1) * r.y()) / det,
                               (jac(0, 0) * r.y() - jac(1, 0) * r.x()) / det);
    xy -= step;
    if (step.squaredNorm() < 1e-34) break;
  }
  return xy;
}

Eigen::Vector3d PinholeCamera::ray(const Eigen::Vector2d& px) const {
  const Eigen::Vector2d xy = normalized(px);
  return Eigen::Vector3d(xy.x(), xy.y(), 1.0).normalized();
}

}  // namespace canyon::vision
