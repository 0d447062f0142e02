// Otsu-on-blue sky segmentation (the baseline the U-net must beat on every image).
#include "core/vision/otsu_sky_segmenter.h"

#include <array>
#include <cassert>
#include <cstddef>
#include <cstdint>

namespace canyon::vision {

OtsuSkySegmenter::OtsuSkySegmenter(const OtsuOptions& options)
    : width_(options.width), height_(options.height) {
  assert(width_ > 0 && height_ > 0);
  const FisheyeCircle c =
      options.circle.radius_px > 0.0 ? options.circle : FisheyeCircle::inscribed(width_, height_);
  circle_.resize(static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_));
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) {
      circle_[static_cast<std::size_t>(y) * width_ + x] = c.contains(x, y) ? 1 : 0;
    }
  }
}

SegmentStatus OtsuSkySegmenter::segment(const ImageView& image, const MaskView& mask) {
  const SegmentStatus status = check_views(image, mask, width_, height_);
  if (status != SegmentStatus::kOk) return status;
  const int blue = image.order == PixelOrder::kBgr ? 0 : 2;
  std::array<std::uint64_t, 256> hist{};
  for (int y = 0; y < height_; ++y) {
    const std::uint8_t* px = image.data + y * image.stride_bytes;
    const std::uint8_t* in = circle_.data() + static_cast<std::size_t>(y) * width_;
    for (int x = 0; x < width_; ++x) {
      if (in[x] != 0) ++hist[px[3 * x + blue]];
    }
  }
  const int t = otsu_threshold(hist);
  last_threshold_ = t;
  for (int y = 0; y < height_; ++y) {
    const std::uint8_t* px = image.data + y * image.stride_bytes;
    const std::uint8_t* in = circle_.data() + static_cast<std::size_t>(y) * width_;
    std::uint8_t* out = mask.data + y * mask.stride_bytes;
    for (int x = 0; x < width_; ++x) {
      out[x] = (in[x] != 0 && px[3 * x + blue] > t) ? kSky : kNotSky;
    }
  }
  return SegmentStatus::kOk;
}

}  // namespace canyon::vision
