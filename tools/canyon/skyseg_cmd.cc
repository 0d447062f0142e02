// `canyon skyseg`: one image through the segmenter canyond's camera worker uses, the mask as PNG
// (255 sky, 0 non-sky); with --truth, the IoU against a reference mask.
#include "tools/canyon/skyseg_cmd.h"

#include <cstdio>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "core/vision/cv/unet_sky_segmenter.h"
#include "core/vision/otsu_sky_segmenter.h"

namespace canyon {
namespace {

struct SkysegArgs {
  std::string method = "unet";
  std::string model_path = "config/models/skyseg_unet.onnx";
  int net_size = 256;
  int threads = 1;
  std::string image_path;
  std::string truth_path;
  std::string out_path;
};

int run_skyseg(const SkysegArgs& a) {
  const cv::Mat img = cv::imread(a.image_path, cv::IMREAD_COLOR);
  if (img.empty()) {
    std::fprintf(stderr, "canyon skyseg: cannot read image %s\n", a.image_path.c_str());
    return 2;
  }
  std::unique_ptr<vision::SkySegmenter> seg;
  if (a.method == "otsu") {
    seg = std::make_unique<vision::OtsuSkySegmenter>(vision::OtsuOptions{img.cols, img.rows, {}});
  } else {
    auto u = vision::UnetSkySegmenter::create(
        {a.model_path, img.cols, img.rows, a.net_size, a.threads, true, {}});
    if (!u) {
      std::fprintf(stderr, "canyon skyseg: %s\n", u.error().message.c_str());
      return 2;
    }
    seg = std::move(u.value());
  }
  cv::Mat mask(img.size(), CV_8U);
  const vision::ImageView iv{img.cols, img.rows, img.channels(),
                             static_cast<std::ptrdiff_t>(img.step[0]), img.data};
  const vision::MaskView mv{mask.cols, mask.rows, static_cast<std::ptrdiff_t>(mask.step[0]),
                            mask.data};
  const vision::SegmentStatus st = seg->segment(iv, mv);
  if (st != vision::SegmentStatus::kOk) {
    std::fprintf(stderr, "canyon skyseg: %s: %s\n", a.image_path.c_str(),
                 std::string(vision::to_string(st)).c_str());
    return 1;
  }
  if (!cv::imwrite(a.out_path, mask)) {
    std::fprintf(stderr, "canyon skyseg: cannot write %s\n", a.out_path.c_str());
    return 1;
  }
  std::printf("%s: %s, sky fraction %.4f", a.image_path.c_str(), std::string(seg->name()).c_str(),
              cv::countNonZero(mask) / static_cast<double>(mask.total()));
  if (!a.truth_path.empty()) {
    const cv::Mat t8 = cv::imread(a.truth_path, cv::IMREAD_GRAYSCALE);
    if (t8.size() != mask.size()) {
      std::printf("\n");
      std::fprintf(stderr, "canyon skyseg: --truth %s is not a %dx%d mask\n", a.truth_path.c_str(),
                   mask.cols, mask.rows);
      return 2;
    }
    cv::Mat t = t8 > 127;
    const vision::MaskView tv{t.cols, t.rows, static_cast<std::ptrdiff_t>(t.step[0]), t.data};
    std::printf(", IoU %.4f", vision::sky_iou(mv, tv));
  }
  std::printf("\n");
  return 0;
}

}  // namespace

void add_skyseg_command(CLI::App& app) {
  auto args = std::make_shared<SkysegArgs>();
  CLI::App* cmd =
      app.add_subcommand("skyseg", "sky mask of a fisheye image (U-net or Otsu-blue) as PNG");
  cmd->add_option("--method", args->method, "unet (OpenCV dnn) or otsu (blue-channel baseline)")
      ->check(CLI::IsMember({"unet", "otsu"}))
      ->capture_default_str();
  cmd->add_option("--model", args->model_path, "U-net ONNX model")->capture_default_str();
  cmd->add_option("--net-size", args->net_size, "The model's square input size (px)")
      ->check(CLI::Range(8, 4096))
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "OpenCV threads (0: OpenCV's default)")
      ->check(CLI::Range(0, 64))
      ->capture_default_str();
  cmd->add_option("--image", args->image_path, "Upward fisheye image")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth", args->truth_path, "Reference mask (255 sky): print the IoU")
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out_path, "Output mask PNG (255 sky, 0 non-sky)")->required();
  cmd->callback([args] {
    const int rc = run_skyseg(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
