// U-net sky segmentation through OpenCV dnn (CPU backend, threads set explicitly).
#include "core/vision/cv/unet_sky_segmenter.h"

#include <cassert>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace canyon::vision {

namespace {

bool is_logit_shape(const cv::Mat& m, int n) {
  return m.dims == 4 && m.size[0] == 1 && m.size[1] == 1 && m.size[2] == n && m.size[3] == n &&
         m.type() == CV_32F;
}

}  // namespace

Result<std::unique_ptr<UnetSkySegmenter>> UnetSkySegmenter::create(const UnetOptions& options) {
  if (options.width <= 0 || options.height <= 0) {
    return Error{"unet sky segmenter: image size " + std::to_string(options.width) + "x" +
                 std::to_string(options.height) + " must be positive"};
  }
  if (options.net_size <= 0 || options.net_size % 8 != 0) {
    return Error{"unet sky segmenter: net_size " + std::to_string(options.net_size) +
                 " must be a positive multiple of 8"};
  }
  if (!std::filesystem::exists(options.model_path)) {
    return Error{"unet sky segmenter: model file not found: " + options.model_path};
  }
  if (options.threads > 0) cv::setNumThreads(options.threads);
  cv::dnn::Net net;
  try {
    net = cv::dnn::readNetFromONNX(options.model_path);
  } catch (const std::exception& e) {
    return Error{"unet sky segmenter: cannot load " + options.model_path + ": " + e.what()};
  }
  if (net.empty()) return Error{"unet sky segmenter: empty network in " + options.model_path};
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  std::unique_ptr<UnetSkySegmenter> seg(new UnetSkySegmenter(net, options));
  // One run on a zero frame: checks the model against net_size and lets OpenCV allocate its
  // layer buffers now rather than on the first camera frame.
  seg->blob_.setTo(0.0F);
  try {
    seg->net_.setInput(seg->blob_);
    seg->net_.forward(seg->out_);
  } catch (const std::exception& e) {
    return Error{"unet sky segmenter: " + options.model_path + " does not run on a 1x" +
                 std::to_string(seg->input_channels()) + "x" + std::to_string(options.net_size) +
                 "x" + std::to_string(options.net_size) + " input: " + e.what()};
  }
  if (!is_logit_shape(seg->out_, options.net_size)) {
    return Error{
        "unet sky segmenter: " + options.model_path +
        " output is not one 1x1xNxN float logit map for N = " + std::to_string(options.net_size)};
  }
  return seg;
}

// cv::dnn::Net is a shared handle (no move constructor): the copy shares the loaded network.
UnetSkySegmenter::UnetSkySegmenter(const cv::dnn::Net& net, const UnetOptions& options)
    : net_(net), width_(options.width), height_(options.height), net_size_(options.net_size) {
  if (options.otsu_channel) {
    otsu_ = std::make_unique<OtsuSkySegmenter>(OtsuOptions{net_size_, net_size_, {}});
    otsu_small_.create(net_size_, net_size_, CV_8U);
  }
  small_.create(net_size_, net_size_, CV_8UC3);
  const int blob_shape[] = {1, input_channels(), net_size_, net_size_};
  blob_.create(4, blob_shape, CV_32F);
  const int out_shape[] = {1, 1, net_size_, net_size_};
  out_.create(4, out_shape, CV_32F);
  logits_full_.create(height_, width_, CV_32F);
  const FisheyeCircle c =
      options.circle.radius_px > 0.0 ? options.circle : FisheyeCircle::inscribed(width_, height_);
  circle_.create(height_, width_, CV_8U);
  for (int y = 0; y < height_; ++y) {
    auto* row = circle_.ptr<std::uint8_t>(y);
    for (int x = 0; x < width_; ++x) row[x] = c.contains(x, y) ? kSky : kNotSky;
  }
}

void UnetSkySegmenter::normalize(const cv::Mat& small, PixelOrder order, cv::Mat* blob) {
  const int n = net_size_;
  const int blob_shape[] = {1, input_channels(), n, n};
  blob->create(4, blob_shape, CV_32F);  // no-op when already of this shape
  // Plane c of the blob is R, G, B for c = 0, 1, 2 (torch was trained on RGB).
  const int src_ch[3] = {order == PixelOrder::kBgr ? 2 : 0, 1, order == PixelOrder::kBgr ? 0 : 2};
  auto* planes = blob->ptr<float>();
  const std::size_t plane = static_cast<std::size_t>(n) * n;
  for (int y = 0; y < n; ++y) {
    const auto* px = small.ptr<std::uint8_t>(y);
    for (int x = 0; x < n; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * n + x;
      for (int c = 0; c < 3; ++c) {
        planes[c * plane + i] = (static_cast<float>(px[3 * x + src_ch[c]]) - kMean) * kScale;
      }
    }
  }
  if (!otsu_) return;
  const ImageView iv{
      n, n, 3, static_cast<std::ptrdiff_t>(small.step[0]), small.ptr<std::uint8_t>(), order};
  const MaskView mv{n, n, static_cast<std::ptrdiff_t>(otsu_small_.step[0]),
                    otsu_small_.ptr<std::uint8_t>()};
  [[maybe_unused]] const SegmentStatus st = otsu_->segment(iv, mv);
  assert(st == SegmentStatus::kOk);  // the views are ours, of the built-for size
  float* otsu_plane = planes + 3 * plane;
  for (int y = 0; y < n; ++y) {
    const auto* m = otsu_small_.ptr<std::uint8_t>(y);
    for (int x = 0; x < n; ++x) {
      otsu_plane[static_cast<std::size_t>(y) * n + x] = (static_cast<float>(m[x]) - kMean) * kScale;
    }
  }
}

bool UnetSkySegmenter::forward(const cv::Mat& blob, cv::Mat* logits) {
  if (blob.dims != 4 || blob.size[0] != 1 || blob.size[1] != input_channels() ||
      blob.size[2] != net_size_ || blob.size[3] != net_size_ || blob.type() != CV_32F) {
    return false;
  }
  try {
    net_.setInput(blob);
    net_.forward(*logits);
  } catch (const std::exception&) {
    return false;
  }
  return is_logit_shape(*logits, net_size_);
}

SegmentStatus UnetSkySegmenter::segment(const ImageView& image, const MaskView& mask) {
  const SegmentStatus status = check_views(image, mask, width_, height_);
  if (status != SegmentStatus::kOk) return status;
  // Views on the caller's memory: no copy, no allocation.
  const cv::Mat src(height_, width_, CV_8UC3, const_cast<std::uint8_t*>(image.data),
                    static_cast<std::size_t>(image.stride_bytes));
  cv::Mat dst(height_, width_, CV_8U, mask.data, static_cast<std::size_t>(mask.stride_bytes));
  cv::resize(src, small_, small_.size(), 0, 0, cv::INTER_AREA);
  normalize(small_, image.order, &blob_);
  if (!forward(blob_, &out_)) return SegmentStatus::kInferenceFailed;
  const cv::Mat logit(net_size_, net_size_, CV_32F, out_.ptr<float>());
  cv::resize(logit, logits_full_, logits_full_.size(), 0, 0, cv::INTER_LINEAR);
  cv::compare(logits_full_, 0.0, dst, cv::CMP_GT);  // 255 where sky
  cv::bitwise_and(dst, circle_, dst);
  return SegmentStatus::kOk;
}

}  // namespace canyon::vision
