// Sky segmentation on simulator renders the shipped U-net never saw: `canyon sim --fisheye` of
// preset canyon2 (12.1 m street between 65 m buildings) at seed 7. The model was trained on
// canyon1 at seeds 2-5 and the sensor-only TST scene at seeds 1-2 (tools/skyseg/README.md), so
// both the street and the seed are held out. Scored against the simulator's true masks, with
// Otsu-blue on the same frames as the baseline.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "core/vision/cv/unet_sky_segmenter.h"
#include "core/vision/otsu_sky_segmenter.h"
#include "core/vision/sky_segmenter.h"
#include "tests/unit/test_data.h"
#include "tests/unit/text_util.h"

namespace canyon::vision {
namespace {

namespace fs = std::filesystem;

const std::string kModel = std::string(CANYON_MODEL_DIR) + "/skyseg_unet.onnx";
constexpr int kNet = 256;
// Regression floor for the shipped model on these frames, NOT the target (IoU >= 0.97),
// which it does not meet: measured 0.510 pooled over the 31 frames (per-frame mean 0.577; the
// previous model, which never saw a canyon-sim render, 0.490 / 0.526; tools/skyseg/README.md has
// the whole 166-frame held-out set). Otsu-blue scores 0.329 / 0.466 on the same frames.
constexpr double kUnetPooledFloor = 0.49;

ImageView view(const cv::Mat& m) {
  return {m.cols,
          m.rows,
          m.channels(),
          static_cast<std::ptrdiff_t>(m.step[0]),
          m.ptr<std::uint8_t>(),
          PixelOrder::kBgr};
}
MaskView mask_view(cv::Mat& m) {
  return {m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step[0]), m.ptr<std::uint8_t>()};
}

struct Tally {
  double inter = 0.0, uni = 0.0, frame_sum = 0.0;
  int frames = 0;
  void add(const cv::Mat& pred, const cv::Mat& truth) {
    const double i = cv::countNonZero(pred & truth);
    const double u = cv::countNonZero(pred | truth);
    inter += i;
    uni += u;
    frame_sum += u > 0.0 ? i / u : 1.0;
    ++frames;
  }
  double pooled() const { return uni > 0.0 ? inter / uni : 1.0; }
  double mean() const { return frames > 0 ? frame_sum / frames : 0.0; }
};

TEST(SkySegmenterSim, HeldOutStreetAndSeed) {
  const std::string bin = std::string(CANYON_BIN_DIR) + "/canyon";
  const fs::path dir = fs::temp_directory_path() / ("skyseg_sim_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "cam.yaml") << "rate_hz: 0.5\n";
  // 60 s of the drive, a frame every 2 s: the first 31 frames of the README's held-out set.
  ASSERT_EQ(testing::run_quiet(bin + " sim --preset canyon2 --seed 7 --nav " +
                               testing::test_data("nagoya_static/base.nav") +
                               " --start 2024-06-24T08:10:00 --duration 60 --no-lidar --no-imu" +
                               " --fisheye " + (dir / "cam.yaml").string() + " --out " +
                               (dir / "sim").string()),
            0);
  auto unet = UnetSkySegmenter::create({kModel, kNet, kNet, kNet, 1, true, {}});
  ASSERT_TRUE(unet.ok()) << unet.error().message;
  OtsuSkySegmenter otsu({kNet, kNet, {}});
  Tally t_unet, t_otsu;
  cv::Mat m_unet(kNet, kNet, CV_8U);
  cv::Mat m_otsu(kNet, kNet, CV_8U);
  for (int k = 0;; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.png", k);
    const fs::path img_path = dir / "sim" / "fisheye" / (std::string("img_") + name);
    if (!fs::exists(img_path)) break;
    const cv::Mat img = cv::imread(img_path.string(), cv::IMREAD_COLOR);
    const cv::Mat gt8 = cv::imread(
        (dir / "sim" / "fisheye" / (std::string("mask_") + name)).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty() || gt8.empty()) << img_path;
    ASSERT_EQ(img.cols, kNet);
    const cv::Mat gt = gt8 > 127;
    ASSERT_EQ((*unet)->segment(view(img), mask_view(m_unet)), SegmentStatus::kOk);
    ASSERT_EQ(otsu.segment(view(img), mask_view(m_otsu)), SegmentStatus::kOk);
    t_unet.add(m_unet, gt);
    t_otsu.add(m_otsu, gt);
  }
  fs::remove_all(dir);
  ASSERT_EQ(t_unet.frames, 31);
  std::printf(
      "canyon2 seed 7, %d frames: U-net IoU pooled %.4f (per-frame mean %.4f), Otsu-blue "
      "%.4f (%.4f)\n",
      t_unet.frames, t_unet.pooled(), t_unet.mean(), t_otsu.pooled(), t_otsu.mean());
  std::printf("issue 18 simulator target (IoU >= 0.97): %s\n",
              t_unet.pooled() >= 0.97 ? "met" : "NOT met");
  // The learned segmenter must beat the blue threshold on renders it never saw ...
  EXPECT_GT(t_unet.pooled(), t_otsu.pooled() + 0.1);
  EXPECT_GT(t_unet.mean(), t_otsu.mean());
  // ... and not fall below what the shipped model measured.
  EXPECT_GE(t_unet.pooled(), kUnetPooledFloor);
}

}  // namespace
}  // namespace canyon::vision
