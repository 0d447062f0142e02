// The pure parts of sky segmentation: view checks, the lens circle, Otsu's threshold, IoU.
#include "core/vision/sky_segmenter.h"

#include <algorithm>
#include <cstdint>

namespace canyon::vision {

FisheyeCircle FisheyeCircle::inscribed(int width, int height) {
  return {0.5 * (width - 1), 0.5 * (height - 1), 0.5 * std::min(width, height)};
}

bool FisheyeCircle::contains(int x, int y) const {
  const double dx = x - cx_px;
  const double dy = y - cy_px;
  return dx * dx + dy * dy <= radius_px * radius_px;
}

SegmentStatus check_views(const ImageView& image, const MaskView& mask, int width, int height) {
  if (image.data == nullptr || mask.data == nullptr || image.width <= 0 || image.height <= 0 ||
      image.channels <= 0 || image.stride_bytes < std::ptrdiff_t{image.width} * image.channels ||
      mask.stride_bytes < mask.width) {
    return SegmentStatus::kNullData;
  }
  if (image.width != width || image.height != height) return SegmentStatus::kWrongImageSize;
  if (image.channels != 3) return SegmentStatus::kWrongChannels;
  if (mask.width != image.width || mask.height != image.height) {
    return SegmentStatus::kMaskSizeMismatch;
  }
  return SegmentStatus::kOk;
}

int otsu_threshold(const std::array<std::uint64_t, 256>& histogram) {
  double total = 0.0;
  double sum_all = 0.0;
  for (int v = 0; v < 256; ++v) {
    total += static_cast<double>(histogram[v]);
    sum_all += v * static_cast<double>(histogram[v]);
  }
  if (total == 0.0) return 0;
  double w0 = 0.0;
  double sum0 = 0.0;
  double best = -1.0;
  int best_t = 0;
  for (int t = 0; t < 256; ++t) {
    w0 += static_cast<double>(histogram[t]);
    sum0 += t * static_cast<double>(histogram[t]);
    const double w1 = total - w0;
    if (w0 == 0.0) continue;
    if (w1 == 0.0) break;
    const double m0 = sum0 / w0;
    const double m1 = (sum_all - sum0) / w1;
    const double between = w0 * w1 * (m0 - m1) * (m0 - m1);
    if (between > best) {
      best = between;
      best_t = t;
    }
  }
  // Single-valued histogram: the loop never found two classes; the value itself is the answer.
  if (best < 0.0) return static_cast<int>(sum_all / total);
  return best_t;
}

double sky_iou(const MaskView& a, const MaskView& b) {
  if (a.data == nullptr || b.data == nullptr || a.width != b.width || a.height != b.height ||
      a.width <= 0 || a.height <= 0) {
    return -1.0;
  }
  std::uint64_t inter = 0;
  std::uint64_t uni = 0;
  for (int y = 0; y < a.height; ++y) {
    const std::uint8_t* ra = a.data + y * a.stride_bytes;
    const std::uint8_t* rb = b.data + y * b.stride_bytes;
    for (int x = 0; x < a.width; ++x) {
      const bool sa = ra[x] != 0;
      const bool sb = rb[x] != 0;
      inter += static_cast<std::uint64_t>(sa && sb);
      uni += static_cast<std::uint64_t>(sa || sb);
    }
  }
  return uni == 0 ? 1.0 : static_cast<double>(inter) / static_cast<double>(uni);
}

}  // namespace canyon::vision
