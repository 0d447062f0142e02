// The U-net sky segmenter: an ONNX model (tools/skyseg/train_skyseg.py) run by OpenCV dnn on CPU.
#pragma once

#include <memory>
#include <opencv2/core/mat.hpp>
#include <opencv2/dnn/dnn.hpp>
#include <string>
#include <string_view>

#include "core/common/result.h"
#include "core/vision/otsu_sky_segmenter.h"
#include "core/vision/sky_segmenter.h"

namespace canyon::vision {

struct UnetOptions {
  std::string model_path;  // config/models/skyseg_unet.onnx
  int width = 0;           // image size the segmenter is built for [px]
  int height = 0;
  int net_size = 256;  // the model's square input [px], as exported
  // OpenCV's worker threads, set with cv::setNumThreads at create(): a process-wide setting.
  // 1 keeps segmentation on its worker's core (the speed target is for one core); 0 leaves
  // OpenCV's setting as it is.
  int threads = 1;
  // The model's 4th input plane is the Otsu-blue mask of the resized image (the shipped model
  // has it: it learns where the blue cue is right and where it fails, e.g. white facades).
  bool otsu_channel = true;
  FisheyeCircle circle;  // radius 0: the circle inscribed in the image; outside is never sky
};

// The preprocessing of training, exactly: resize to net_size x net_size (cv::INTER_AREA), planes
// R, G, B and (otsu_channel) the OtsuSkySegmenter mask of that small image, each
// x' = (x - 127.5) / 63.75, NCHW float; the output is a 1 x 1 x net_size x net_size sky logit,
// resized to the image (cv::INTER_LINEAR); sky where logit > 0 inside the lens circle (a blank
// white frame is not sky beyond the lens, whatever the network says). All buffers are allocated and
// the network run once at create(), so a frame of the built-for size reuses them.
class UnetSkySegmenter final : public SkySegmenter {
 public:
  static constexpr float kMean = 127.5F;
  static constexpr float kScale = 1.0F / 63.75F;

  // Loads the model, checks its output shape on one zero frame; errors name the file and why.
  static Result<std::unique_ptr<UnetSkySegmenter>> create(const UnetOptions& options);

  SegmentStatus segment(const ImageView& image, const MaskView& mask) override;
  int width() const override { return width_; }
  int height() const override { return height_; }
  std::string_view name() const override { return "unet"; }

  // The network alone on a normalized 1 x C x N x N blob; *logits gets 1 x 1 x N x N. For the
  // torch-vs-OpenCV test and the benchmark. False (and nothing written) if the shape is wrong.
  bool forward(const cv::Mat& blob, cv::Mat* logits);
  // Writes the normalized blob of a net_size x net_size 8-bit 3-channel image into *blob
  // (1 x C x N x N float, C = 3 or 4 with the Otsu plane; allocated here once).
  void normalize(const cv::Mat& small, PixelOrder order, cv::Mat* blob);
  int input_channels() const { return otsu_ ? 4 : 3; }
  int net_size() const { return net_size_; }
  // The full-resolution logit map of the last segment() (height x width float).
  const cv::Mat& last_logits() const { return logits_full_; }

 private:
  UnetSkySegmenter(const cv::dnn::Net& net, const UnetOptions& options);

  cv::dnn::Net net_;
  int width_;
  int height_;
  int net_size_;
  std::unique_ptr<OtsuSkySegmenter> otsu_;  // on the small image; null without the Otsu plane
  cv::Mat otsu_small_;                      // net_size x net_size CV_8U
  cv::Mat small_;                           // net_size x net_size CV_8UC3
  cv::Mat blob_;                            // 1 x C x N x N float
  cv::Mat out_;                             // 1 x 1 x N x N float
  cv::Mat logits_full_;                     // height x width float
  cv::Mat circle_;                          // height x width CV_8U, 255 inside the lens circle
};

}  // namespace canyon::vision
