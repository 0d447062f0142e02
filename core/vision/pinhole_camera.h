// Pinhole camera with radial-tangential (Brown-Conrady, OpenCV's k1 k2 p1 p2) distortion: the
// forward camera of UrbanNav-HK-Data20190428 and of the simulator's feature tracks.
//
// Camera frame as OpenCV's: x right, y down, z forward (the optical axis). Pixel coordinates have
// the centre of the top-left pixel at (0, 0). A point p (z > 0) has the normalized coordinates
// x = p_x / p_z, y = p_y / p_z; with r^2 = x^2 + y^2 its distorted coordinates are
//   x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)
//   y_d = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y
// and its pixel u = fx x_d + cx, v = fy y_d + cy (cv::projectPoints with these four
// coefficients). The defaults are the UrbanNav calibration (camera_intrinsics.yaml of the 2019
// TST data: 1920 x 1200, fx 1086.16).
#pragma once

#include <Eigen/Core>
#include <string>

#include "core/common/result.h"

namespace canyon::vision {

struct PinholeIntrinsics {
  int width = 1920, height = 1200;
  double fx = 1086.160899, fy = 1090.242963;
  double cx = 940.067502, cy = 586.740077;
  double k1 = -0.109203, k2 = 0.063536, p1 = -0.003427, p2 = -0.000629;

  // Sizes in [16, 8192] px, focal lengths in [1, 1e5] px, the principal point inside the image,
  // |k1|, |k2| <= 2, |p1|, |p2| <= 0.5, and the distortion one-to-one over the image (its
  // Jacobian keeps a positive determinant out to the corners); otherwise false with
  // "key: value outside [min, max] unit" (or why) in *error.
  bool is_valid(std::string* error) const;
};

class PinholeCamera {
 public:
  static Result<PinholeCamera> create(const PinholeIntrinsics& intrinsics);

  // Pixel of the camera-frame point p_cam; false when it is not in front of the camera (z <= 1 mm
  // ahead), when it lies beyond the distortion's one-to-one zone (a wide angle the calibration
  // does not cover) or when the pixel falls outside [-0.5, width - 0.5] x [-0.5, height - 0.5].
  // *px is written in every case where z > 0 and the point is inside the one-to-one zone.
  bool project(const Eigen::Vector3d& p_cam, Eigen::Vector2d* px) const;
  // Undistorted normalized coordinates (x, y) = (X / Z, Y / Z) of pixel px: Newton's method on
  // the distortion (converges to 1e-15 in a few steps inside the image).
  Eigen::Vector2d normalized(const Eigen::Vector2d& px) const;
  // Unit ray (camera frame) through pixel px.
  Eigen::Vector3d ray(const Eigen::Vector2d& px) const;

  // The distortion on normalized coordinates, and its 2x2 Jacobian when jac is not null.
  Eigen::Vector2d distort(const Eigen::Vector2d& xy, Eigen::Matrix2d* jac = nullptr) const;
  bool in_image(const Eigen::Vector2d& px) const;

  const PinholeIntrinsics& intrinsics() const { return k_; }
  int width() const { return k_.width; }
  int height() const { return k_.height; }
  // Largest undistorted radius sqrt(x^2 + y^2) project() accepts.
  double max_radius() const { return max_radius_; }

 private:
  PinholeCamera() = default;
  PinholeIntrinsics k_;
  double max_radius_ = 0.0;
};

}  // namespace canyon::vision
