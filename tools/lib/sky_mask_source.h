// Sky masks for the camera NLOS evidence of `canyon solve`: where they come from (the
// simulator's true masks now, a segmenter's output later: both are a SkyMaskSource) and which
// one an epoch uses (the newest not later than the epoch, within an age limit).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "config/sky_camera.h"
#include "core/common/result.h"
#include "core/lidar/deskew.h"
#include "core/nlos/camera_nlos.h"
#include "core/time/gnss_time.h"
#include "core/vision/fisheye_camera.h"
#include "core/vision/sky_segmenter.h"

namespace canyon {

// One mask: 8-bit, row-major (width bytes per row), >= 128 = sky; its exposure time in GPST ns.
struct SkyMaskFrame {
  std::vector<std::uint8_t> pixels;
  int width = 0, height = 0;
  std::int64_t t_ns = 0;
};

// Masks in time order. A segmenter plugs in here: its source reads the images (images.csv) and
// returns its thresholded output with the image's time.
class SkyMaskSource {
 public:
  virtual ~SkyMaskSource() = default;
  // The next mask into *out (its buffer reused), false at the end.
  virtual Result<bool> next(SkyMaskFrame* out) = 0;
  virtual std::string describe() const = 0;
};

// Mask PNGs listed in DIR/masks.csv ("file,t_ns", t_ns in Unix UTC ns: the simulator's fisheye/
// folder, the clock of lidar.pcap's records), read by drivers/camera's ImageSequenceSource with
// their stored 8-bit single channel; times turned into GPST ns.
Result<std::unique_ptr<SkyMaskSource>> open_mask_sequence(const std::string& dir);

// A segmenter for images of one size (the camera's); the caller picks which (U-net, Otsu-blue).
using SkySegmenterFactory =
    std::function<Result<std::unique_ptr<vision::SkySegmenter>>(int width, int height)>;

// The sky camera's images listed in DIR/images.csv (same clock as masks.csv), each segmented by
// the factory's segmenter into its mask: the camera pipeline as it runs without a true mask.
Result<std::unique_ptr<SkyMaskSource>> open_segmented_sequence(const std::string& dir,
                                                               SkySegmenterFactory factory);

struct CameraAidingStats {
  std::size_t masks_read = 0;
  std::size_t masks_unused = 0;  // superseded before any epoch used them
  std::size_t epochs_with_mask = 0;
  std::size_t epochs_mask_too_old = 0;  // newest mask older than the limit: LiDAR only
  std::size_t epochs_no_mask = 0;       // no mask yet at the epoch: LiDAR only
  std::size_t epochs_no_attitude = 0;   // no attitude within 0.5 s of the epoch: LiDAR only
  double max_age_used_s = 0.0;
};

// Per-epoch driver of the camera side: reads masks up to the epoch and points a SkyMaskInput at
// the newest one not later than it, with the body attitude at the epoch (slerp of the AHRS).
class CameraAiding {
 public:
  static Result<std::unique_ptr<CameraAiding>> create(
      std::unique_ptr<SkyMaskSource> source, const SkyCameraModel& camera,
      std::int64_t max_mask_age_ns = kDefaultMaxMaskAgeNs);

  // True with a mask in *out for the epoch at t (out->mask.data null otherwise); an error on a
  // read failure or a mask whose size is not the camera's.
  Result<bool> advance_to(GnssTime t, std::span<const AttitudeSample> attitude, SkyMaskInput* out);

  const CameraAidingStats& stats() const { return stats_; }
  const vision::FisheyeCamera& camera() const { return camera_; }

 private:
  CameraAiding(std::unique_ptr<SkyMaskSource> source, const vision::FisheyeCamera& camera,
               const Eigen::Matrix3d& camera_to_body, std::int64_t max_age_ns);
  std::unique_ptr<SkyMaskSource> source_;
  vision::FisheyeCamera camera_;
  Eigen::Matrix3d camera_to_body_;
  std::int64_t max_age_ns_;
  SkyMaskFrame current_, pending_;
  bool have_current_ = false, have_pending_ = false, at_end_ = false;
  bool current_used_ = false;
  CameraAidingStats stats_;
};

}  // namespace canyon
