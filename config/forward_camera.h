// The forward camera's calibration from its camera.yaml (the UrbanNav camera_intrinsics.yaml
// layout that `canyon sim` writes into camera/), one reader for the simulator's tests and
// `canyon solve --camera` (RTK-IG's visual landmarks).
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <string_view>

#include "core/common/result.h"
#include "core/vision/pinhole_camera.h"

namespace canyon {

struct CameraCalibration {
  vision::PinholeIntrinsics intrinsics;
  bool has_body_T_cam = false;
  // Camera (OpenCV axes: x right, y down, z forward) -> vehicle body (x forward, y left, z up,
  // origin the GNSS antenna).
  Eigen::Isometry3d camera_to_body = Eigen::Isometry3d::Identity();
  double rate_hz = 0.0;         // 0: not given
  double pixel_sigma_px = 0.0;  // 0: not given
};

// Reads the UrbanNav camera_intrinsics.yaml layout (cv::FileStorage YAML: a "%YAML:1.0" first
// line, model_type PINHOLE, image_width/height, distortion_parameters {k1 k2 p1 p2},
// projection_parameters {fx fy cx cy}) and, when present, body_T_cam (an opencv-matrix 4x4),
// rate_hz and pixel_sigma_px. Errors name `name` and the key.
Result<CameraCalibration> parse_camera_yaml(std::string_view text, const std::string& name);
// The same from a file.
Result<CameraCalibration> load_camera_yaml(const std::string& path);

}  // namespace canyon
