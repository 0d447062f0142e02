// The sky camera's model and mount from YAML (the keys of a scenario's fisheye section), one
// reader for canyond (estimator.camera_fisheye) and `canyon solve --fisheye`.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <string_view>

#include "core/common/result.h"
#include "core/vision/fisheye_camera.h"

namespace canyon {

struct SkyCameraModel {
  vision::FisheyeOptions camera;
  // Camera (OpenCV axes) -> body. The default looks straight up with the vehicle's forward at
  // the top of the image (camera x = body y, camera y = -body x), 10 cm above the antenna: the
  // simulator's default mount.
  Eigen::Isometry3d camera_to_body = default_camera_to_body();
  static Eigen::Isometry3d default_camera_to_body();
};

// `yaml_text` is a map of the camera keys (model, width_px ... k4 with vision::fisheye_params()'s
// ranges, mount: {translation_m, rpy_deg} or {matrix}), or a document with them under `fisheye:`
// (a scenario). The simulator's own keys (enabled, rate_hz, seed, threads) are accepted and
// ignored; any other key is an error naming it. Errors start with `name`.
Result<SkyCameraModel> parse_sky_camera(std::string_view yaml_text, const std::string& name);

// From the file `fisheye_yaml`, else (empty) from the fisheye section of the scenario.yaml of
// the simulator's folder that holds `images_dir` (images_dir/../scenario.yaml).
Result<SkyCameraModel> load_sky_camera(const std::string& fisheye_yaml,
                                       const std::string& images_dir);

}  // namespace canyon
