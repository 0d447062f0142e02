// Sky segmentation of an upward fisheye image behind one interface (no OpenCV types here).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace canyon::vision {

enum class PixelOrder : std::uint8_t { kBgr, kRgb };

// A caller-owned 8-bit image: row y starts at data + y * stride_bytes.
struct ImageView {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::ptrdiff_t stride_bytes = 0;
  const std::uint8_t* data = nullptr;
  PixelOrder order = PixelOrder::kBgr;  // of a 3-channel image (OpenCV frames are BGR)
};

// A caller-owned mask the segmenter writes: 255 sky, 0 non-sky (incl. outside the lens circle).
struct MaskView {
  int width = 0;
  int height = 0;
  std::ptrdiff_t stride_bytes = 0;
  std::uint8_t* data = nullptr;
};

inline constexpr std::uint8_t kSky = 255;
inline constexpr std::uint8_t kNotSky = 0;

enum class SegmentStatus : std::uint8_t {
  kOk,
  kNullData,          // image or mask has no pixels (null data, zero size, stride too small)
  kWrongImageSize,    // the image is not the size the segmenter was built for
  kWrongChannels,     // not a 3-channel colour image
  kMaskSizeMismatch,  // the mask is not the image's size
  kInferenceFailed,   // the network threw or returned an unexpected shape
};

constexpr std::string_view to_string(SegmentStatus s) {
  switch (s) {
    case SegmentStatus::kOk:
      return "ok";
    case SegmentStatus::kNullData:
      return "image or mask has no pixel data (null pointer, zero size or stride below a row)";
    case SegmentStatus::kWrongImageSize:
      return "image size differs from the size the segmenter was built for";
    case SegmentStatus::kWrongChannels:
      return "image is not a 3-channel 8-bit colour image";
    case SegmentStatus::kMaskSizeMismatch:
      return "mask size differs from the image size";
    case SegmentStatus::kInferenceFailed:
      return "network inference failed";
  }
  return "unknown status";
}

// Where the lens images the sky: a circle in pixel coordinates (pixel centres at integers).
struct FisheyeCircle {
  double cx_px = 0.0;
  double cy_px = 0.0;
  double radius_px = 0.0;

  // The circle inscribed in a width x height image (the usual crop of a sky camera).
  static FisheyeCircle inscribed(int width, int height);
  bool contains(int x, int y) const;
};

// Writes a sky mask for one frame. Built for one image size (the camera's); segment() allocates
// nothing and returns a status, never throws. One instance per thread.
class SkySegmenter {
 public:
  virtual ~SkySegmenter() = default;
  virtual SegmentStatus segment(const ImageView& image, const MaskView& mask) = 0;
  virtual int width() const = 0;
  virtual int height() const = 0;
  virtual std::string_view name() const = 0;
};

// The checks every segmenter makes before touching pixels, in the order of the statuses above.
SegmentStatus check_views(const ImageView& image, const MaskView& mask, int width, int height);

// Otsu's threshold of a 256-bin histogram: the t maximising the between-class variance of
// {v <= t} and {v > t}. An empty or single-valued histogram gives that value (or 0 if empty).
int otsu_threshold(const std::array<std::uint64_t, 256>& histogram);

// Intersection over union of the sky (non-zero) pixels of two masks of one size; 1 when both
// are empty. Returns a negative value when the sizes differ or a mask has no data.
double sky_iou(const MaskView& a, const MaskView& b);

}  // namespace canyon::vision
