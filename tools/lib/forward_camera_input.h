// The forward camera's folder for `canyon solve --mode rtk-ig --camera DIR` (the simulator's
// camera/, or any front end's tracks in its layout): DIR/features.csv through drivers/camera's
// FeatureCsvParser, its t_ns (Unix UTC ns, the clock of the sky camera's images.csv and
// lidar.pcap's records) moved onto GPST as tools/lib/sky_mask_source does, and DIR/camera.yaml
// (config/forward_camera.h).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "config/forward_camera.h"
#include "core/common/result.h"
#include "core/vision/feature_frame.h"

namespace canyon {

struct ForwardCameraInput {
  std::vector<vision::FeatureFrame> frames;  // t_ns in GPST ns, in time order
  CameraCalibration calibration;
  std::int64_t bad_lines = 0;  // of features.csv, skipped
  std::string first_bad;
};

// Unix UTC ns -> GPST ns (GnssTime::ns).
std::int64_t unix_utc_to_gpst_ns(std::int64_t unix_ns);

// An error names the file; a folder without frames is one.
Result<ForwardCameraInput> load_forward_camera_dir(const std::string& dir);

// The index of the frame nearest t_ns (GPST) from `from` on (frames in time order; the caller
// moves `from` forward epoch by epoch); frames.size() when there is none.
std::size_t nearest_frame(const std::vector<vision::FeatureFrame>& frames, std::size_t from,
                          std::int64_t t_ns);

}  // namespace canyon
