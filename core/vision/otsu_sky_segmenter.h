// The classical baseline: Otsu's threshold on the blue channel inside the fisheye circle (pure:
// it needs no OpenCV, so canyon_core has it and it stays selectable without the dnn target).
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

#include "core/vision/sky_segmenter.h"

namespace canyon::vision {

struct OtsuOptions {
  int width = 0;  // image size the segmenter is built for [px]
  int height = 0;
  FisheyeCircle circle;  // radius 0: the circle inscribed in the image
};

// Sky = blue > t, t = Otsu's threshold of the blue values inside the circle; outside is non-sky.
// Bright sky is blue-rich, facades and foliage are not; it fails on white facades, glass that
// reflects the sky and bright haze, which is why the U-net exists.
class OtsuSkySegmenter final : public SkySegmenter {
 public:
  explicit OtsuSkySegmenter(const OtsuOptions& options);

  SegmentStatus segment(const ImageView& image, const MaskView& mask) override;
  int width() const override { return width_; }
  int height() const override { return height_; }
  std::string_view name() const override { return "otsu-blue"; }
  // The threshold the last segment() used (blue > threshold is sky).
  int last_threshold() const { return last_threshold_; }

 private:
  int width_;
  int height_;
  std::vector<std::uint8_t> circle_;  // width x height, 1 inside the lens circle
  int last_threshold_ = 0;
};

}  // namespace canyon::vision
