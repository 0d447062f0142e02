// Fisheye camera models (equidistant, Kannala-Brandt) and satellite az/el -> pixel projection.
//
// Camera frame as OpenCV's: x right and y down in the image, z along the optical axis. Pixel
// coordinates have the centre of the top-left pixel at (0, 0). A unit direction d makes the angle
// theta = atan2(|d_xy|, d_z) with the axis and phi = atan2(d_y, d_x) around it; its pixel is
//   u = cx + f theta_d cos(phi),  v = cy + f aspect theta_d sin(phi)
// with theta_d = theta (equidistant, r = f theta) or
// theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8) (Kannala-Brandt), which
// is cv::fisheye's model with fx = f, fy = f aspect and no skew. Directions beyond half the field
// of view (theta > fov/2, up to 95 deg: 190 deg lenses see below their own horizon) are invalid.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "core/common/param_spec.h"
#include "core/common/result.h"

namespace canyon::vision {

enum class FisheyeModel : std::uint8_t { kEquidistant, kKannalaBrandt };
std::string_view to_string(FisheyeModel m);
// "equidistant" / "kannala_brandt"; false for anything else.
bool parse_fisheye_model(std::string_view text, FisheyeModel* out);

struct FisheyeOptions {
  FisheyeModel model = FisheyeModel::kEquidistant;
  double width_px = 256;  // whole numbers
  double height_px = 256;
  double f_px = 79.0;    // 185 deg across 256 px: 128 / (92.5 deg in rad) = 79.3
  double aspect = 1.0;   // fy / fx
  double cx_px = 127.5;  // principal point (the image centre by default)
  double cy_px = 127.5;
  double fov_deg = 185.0;  // full field of view, a cone around the optical axis
  // Kannala-Brandt coefficients (ignored by the equidistant model).
  double k1 = 0.0, k2 = 0.0, k3 = 0.0, k4 = 0.0;

  // Every number inside its range, the principal point inside the image and, for
  // Kannala-Brandt, theta_d increasing over the field of view (else unproject is not unique);
  // otherwise false with "key: value outside [min, max] unit" (or why) in *error.
  bool is_valid(std::string* error) const;
};
std::span<const ParamSpec<FisheyeOptions>> fisheye_params();

struct Pixel {
  double u_px = 0.0, v_px = 0.0;
  bool in_fov = false;    // theta <= fov / 2
  bool in_image = false;  // in_fov and inside [-0.5, width - 0.5] x [-0.5, height - 0.5]
};

class FisheyeCamera {
 public:
  static Result<FisheyeCamera> create(const FisheyeOptions& options);

  // d need not be normalised (only its direction counts); the zero vector is invalid.
  Pixel project(const Eigen::Vector3d& dir_camera) const;
  // Unit ray in the camera frame through pixel (u, v); false when the pixel lies outside the
  // field of view (or beyond the last theta_d the model reaches).
  bool unproject(double u_px, double v_px, Eigen::Vector3d* ray_camera) const;

  // theta_d(theta) and its inverse (Newton on theta for Kannala-Brandt).
  double distort(double theta_rad) const;
  double undistort(double theta_d_rad) const;

  const FisheyeOptions& options() const { return o_; }
  int width() const { return width_; }
  int height() const { return height_; }
  double half_fov_rad() const { return half_fov_rad_; }

 private:
  FisheyeCamera() = default;
  FisheyeOptions o_;
  int width_ = 0, height_ = 0;
  double half_fov_rad_ = 0.0;
  double max_theta_d_rad_ = 0.0;  // distort(half_fov_rad_)
};

// Unit ENU direction of azimuth az (clockwise from north) and elevation el.
Eigen::Vector3d enu_from_az_el(double az_rad, double el_rad);

// Pixel of a satellite at (az, el) seen from a camera with attitude body_to_enu (the vehicle)
// and camera_to_body (the mount). Satellites are at infinity: the lever arm does not enter.
Pixel project_az_el(const FisheyeCamera& camera, double az_rad, double el_rad,
                    const Eigen::Quaterniond& body_to_enu, const Eigen::Matrix3d& camera_to_body);

}  // namespace canyon::vision
