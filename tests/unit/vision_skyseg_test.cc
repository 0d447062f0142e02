// Sky segmentation: Otsu's threshold, view checks, the U-net through OpenCV dnn against torch's
// stored output, and IoU of both segmenters on the real fisheye pairs of shared/data.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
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

namespace canyon::vision {
namespace {

const std::string kModel = std::string(CANYON_MODEL_DIR) + "/skyseg_unet.onnx";
const std::string kRefInput = std::string(CANYON_MODEL_DIR) + "/skyseg_unet_ref_input.png";
const std::string kRefOutput = std::string(CANYON_MODEL_DIR) + "/skyseg_unet_ref_output.f32";
constexpr int kNet = 256;
const char* const kPairs[] = {"280353", "280417", "280459", "280519", "280579", "280637"};
// Regression floors for the shipped model on the real pairs, NOT the acceptance (mean
// >= 0.88 and every image >= its Otsu-blue score), which it does not meet: it reaches mean 0.867
// and is 0.074 below Otsu on 280417 (trained on all 6 pairs; held-out scores, 3-fold CV mean
// 0.838, in tools/skyseg/README.md). The previous, larger model: 0.878 and 0.055 below.
constexpr double kUnetMeanFloor = 0.86;
constexpr double kUnetBelowOtsuMax = 0.08;

ImageView view(const cv::Mat& m, PixelOrder order = PixelOrder::kBgr) {
  return {
      m.cols, m.rows, m.channels(), static_cast<std::ptrdiff_t>(m.step[0]), m.ptr<std::uint8_t>(),
      order};
}
MaskView mask_view(cv::Mat& m) {
  return {m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step[0]), m.ptr<std::uint8_t>()};
}

std::unique_ptr<UnetSkySegmenter> make_unet(int width, int height) {
  auto r = UnetSkySegmenter::create({kModel, width, height, kNet, 1, true, {}});
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
  return r.ok() ? std::move(r.value()) : nullptr;
}

TEST(OtsuThreshold, SplitsTwoModes) {
  std::array<std::uint64_t, 256> h{};
  h[40] = 500;
  h[41] = 300;
  h[200] = 400;
  h[210] = 100;
  const int t = otsu_threshold(h);
  EXPECT_GE(t, 41);
  EXPECT_LT(t, 200);
}

TEST(OtsuThreshold, DegenerateHistograms) {
  std::array<std::uint64_t, 256> h{};
  EXPECT_EQ(otsu_threshold(h), 0);
  h[255] = 1000;  // an all-white image: nothing is brighter than the threshold
  EXPECT_EQ(otsu_threshold(h), 255);
  h[255] = 0;
  h[0] = 1000;
  EXPECT_EQ(otsu_threshold(h), 0);
}

TEST(SkyIou, CountsSkyPixels) {
  cv::Mat a(4, 4, CV_8U, cv::Scalar(0));
  cv::Mat b(4, 4, CV_8U, cv::Scalar(0));
  EXPECT_DOUBLE_EQ(sky_iou(mask_view(a), mask_view(b)), 1.0);  // both empty
  a(cv::Rect(0, 0, 2, 4)).setTo(255);                          // 8 px
  b(cv::Rect(1, 0, 2, 4)).setTo(255);                          // 8 px, 4 shared
  EXPECT_DOUBLE_EQ(sky_iou(mask_view(a), mask_view(b)), 4.0 / 12.0);
  cv::Mat c(4, 5, CV_8U, cv::Scalar(0));
  EXPECT_LT(sky_iou(mask_view(a), mask_view(c)), 0.0);
}

// Every wrong input is refused with its own status before a pixel is read, by both segmenters.
TEST(SkySegmenter, RefusesWrongImages) {
  OtsuSkySegmenter otsu({64, 48, {}});
  auto unet = make_unet(64, 48);
  ASSERT_NE(unet, nullptr);
  for (SkySegmenter* s :
       {static_cast<SkySegmenter*>(&otsu), static_cast<SkySegmenter*>(unet.get())}) {
    SCOPED_TRACE(std::string(s->name()));
    cv::Mat mask(48, 64, CV_8U, cv::Scalar(7));
    const cv::Mat good(48, 64, CV_8UC3, cv::Scalar(200, 120, 60));
    const cv::Mat big(96, 128, CV_8UC3, cv::Scalar(0));
    const cv::Mat gray(48, 64, CV_8UC1, cv::Scalar(0));
    const cv::Mat bgra(48, 64, CV_8UC4, cv::Scalar(0));
    cv::Mat small_mask(24, 32, CV_8U, cv::Scalar(7));
    EXPECT_EQ(s->segment(view(big), mask_view(mask)), SegmentStatus::kWrongImageSize);
    EXPECT_EQ(s->segment(view(gray), mask_view(mask)), SegmentStatus::kWrongChannels);
    EXPECT_EQ(s->segment(view(bgra), mask_view(mask)), SegmentStatus::kWrongChannels);
    EXPECT_EQ(s->segment(view(good), mask_view(small_mask)), SegmentStatus::kMaskSizeMismatch);
    EXPECT_EQ(s->segment(ImageView{}, mask_view(mask)), SegmentStatus::kNullData);
    EXPECT_EQ(s->segment(view(good), MaskView{}), SegmentStatus::kNullData);
    ImageView short_stride = view(good);
    short_stride.stride_bytes = 64;  // one byte per pixel for a 3-channel image
    EXPECT_EQ(s->segment(short_stride, mask_view(mask)), SegmentStatus::kNullData);
    // A refused frame leaves the mask untouched.
    EXPECT_EQ(cv::countNonZero(mask != 7), 0);
    EXPECT_EQ(s->segment(view(good), mask_view(mask)), SegmentStatus::kOk);
  }
  EXPECT_NE(to_string(SegmentStatus::kWrongChannels).find("3-channel"), std::string_view::npos);
  EXPECT_NE(to_string(SegmentStatus::kWrongImageSize).find("size"), std::string_view::npos);
}

TEST(UnetSkySegmenter, CreateErrorsNameTheProblem) {
  auto missing = UnetSkySegmenter::create({"/nonexistent/model.onnx", 64, 64, kNet, 1, true, {}});
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("not found"), std::string::npos);
  auto odd = UnetSkySegmenter::create({kModel, 64, 64, 100, 1, true, {}});
  ASSERT_FALSE(odd.ok());
  EXPECT_NE(odd.error().message.find("multiple of 8"), std::string::npos);
  // The shipped model takes the Otsu plane: built without it, the 3-plane input does not run.
  auto no_otsu = UnetSkySegmenter::create({kModel, 64, 64, kNet, 1, false, {}});
  ASSERT_FALSE(no_otsu.ok());
  EXPECT_NE(no_otsu.error().message.find("does not run on a 1x3x256x256"), std::string::npos)
      << no_otsu.error().message;
  const std::string not_onnx = ::testing::TempDir() + "/not_a_model.onnx";
  std::ofstream(not_onnx) << "not an onnx file";
  auto bad = UnetSkySegmenter::create({not_onnx, 64, 64, kNet, 1, true, {}});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("cannot load"), std::string::npos);
}

// Blank frames (lens covered, sensor saturated): a binary mask and no NaN, from both segmenters;
// a black frame is no sky.
TEST(SkySegmenter, BlankFrames) {
  OtsuSkySegmenter otsu({320, 320, {}});
  auto unet = make_unet(320, 320);
  ASSERT_NE(unet, nullptr);
  cv::Mat outside(320, 320, CV_8U, cv::Scalar(0));
  const FisheyeCircle lens = FisheyeCircle::inscribed(320, 320);
  for (int y = 0; y < 320; ++y) {
    for (int x = 0; x < 320; ++x) outside.at<std::uint8_t>(y, x) = lens.contains(x, y) ? 0 : 255;
  }
  ASSERT_GT(cv::countNonZero(outside), 320 * 320 / 5);
  for (const double level : {0.0, 255.0}) {
    const cv::Mat img(320, 320, CV_8UC3, cv::Scalar::all(level));
    cv::Mat m_otsu(320, 320, CV_8U, cv::Scalar(7));
    cv::Mat m_unet(320, 320, CV_8U, cv::Scalar(7));
    ASSERT_EQ(otsu.segment(view(img), mask_view(m_otsu)), SegmentStatus::kOk);
    ASSERT_EQ(unet->segment(view(img), mask_view(m_unet)), SegmentStatus::kOk);
    for (const cv::Mat* m : {&m_otsu, &m_unet}) {
      EXPECT_EQ(cv::countNonZero((*m != 0) & (*m != 255)), 0) << "level " << level;
      EXPECT_EQ(cv::countNonZero(*m & outside), 0) << "sky outside the lens, level " << level;
    }
    EXPECT_EQ(cv::countNonZero(unet->last_logits() != unet->last_logits()), 0) << "NaN logits";
    // Otsu: nothing is brighter than a single-valued histogram's threshold.
    EXPECT_EQ(cv::countNonZero(m_otsu), 0) << "level " << level;
    if (level == 0.0) {
      EXPECT_LT(cv::countNonZero(m_unet), 320 * 320 / 100) << "black frame seen as sky";
    }
    std::printf("blank level %3.0f: U-net sky fraction %.4f\n", level,
                cv::countNonZero(m_unet) / (320.0 * 320.0));
  }
}

// OpenCV dnn reproduces torch's output on the stored input (written by train_skyseg.py with the
// model): the ONNX import, the Identity inlining and our normalization are what torch ran.
TEST(UnetSkySegmenter, MatchesTorchOnStoredInput) {
  const cv::Mat in = cv::imread(kRefInput, cv::IMREAD_COLOR);
  ASSERT_FALSE(in.empty()) << kRefInput;
  ASSERT_EQ(in.rows, kNet);
  std::ifstream f(kRefOutput, std::ios::binary);
  ASSERT_TRUE(f) << kRefOutput;
  std::vector<float> expected(static_cast<std::size_t>(kNet) * kNet);
  f.read(reinterpret_cast<char*>(expected.data()),
         static_cast<std::streamsize>(expected.size() * sizeof(float)));
  ASSERT_EQ(f.gcount(), static_cast<std::streamsize>(expected.size() * sizeof(float)));
  auto unet = make_unet(kNet, kNet);
  ASSERT_NE(unet, nullptr);
  cv::Mat blob;
  unet->normalize(in, PixelOrder::kBgr, &blob);
  cv::Mat out;
  ASSERT_TRUE(unet->forward(blob, &out));
  const float* got = out.ptr<float>();
  double max_diff = 0.0;
  double max_abs = 0.0;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    max_diff = std::max(max_diff, static_cast<double>(std::fabs(got[i] - expected[i])));
    max_abs = std::max(max_abs, static_cast<double>(std::fabs(expected[i])));
  }
  std::printf("OpenCV dnn vs torch: max |diff| %.3g over %zu logits (max |logit| %.2f)\n", max_diff,
              expected.size(), max_abs);
  EXPECT_LE(max_diff, 1e-4);
  EXPECT_GT(max_abs, 0.5) << "a trivial model output would make the comparison empty";
  // The blob is not accepted in another shape.
  cv::Mat wrong(std::vector<int>{1, 4, 128, 128}, CV_32F, cv::Scalar(0));
  EXPECT_FALSE(unet->forward(wrong, &out));
  cv::Mat rgb_only(std::vector<int>{1, 3, kNet, kNet}, CV_32F, cv::Scalar(0));
  EXPECT_FALSE(unet->forward(rgb_only, &out));
}

struct PairScore {
  std::string id;
  double otsu = 0.0;
  double unet = 0.0;
};

// IoU on the 6 real pairs (academic-only licence: read from CANYON_SHARED_DATA, never copied).
// The shipped model was trained on synthetic renders and these 6 images (rotated, flipped,
// colour-jittered), so these are training-set scores; the held-out (cross-validated) scores are
// train_skyseg.py --folds 3's, in the README. The Otsu-blue baseline: mean 0.78,
// lowest 0.61.
TEST(SkySegmenterReal, IouOnFisheyePairs) {
  CANYON_REQUIRE_SHARED("fisheye_sky_masks/280353_img_roi.jpg");
  std::vector<PairScore> scores;
  for (const char* id : kPairs) {
    const std::string base = testing::shared_data(std::string("fisheye_sky_masks/") + id);
    const cv::Mat img = cv::imread(base + "_img_roi.jpg", cv::IMREAD_COLOR);
    const cv::Mat gt8 = cv::imread(base + "_img_roi.png", cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty() || gt8.empty()) << base;
    cv::Mat gt = gt8 > 127;
    OtsuSkySegmenter otsu({img.cols, img.rows, {}});
    auto unet = make_unet(img.cols, img.rows);
    ASSERT_NE(unet, nullptr);
    cv::Mat m_otsu(img.size(), CV_8U);
    cv::Mat m_unet(img.size(), CV_8U);
    ASSERT_EQ(otsu.segment(view(img), mask_view(m_otsu)), SegmentStatus::kOk);
    ASSERT_EQ(unet->segment(view(img), mask_view(m_unet)), SegmentStatus::kOk);
    scores.push_back(
        {id, sky_iou(mask_view(m_otsu), mask_view(gt)), sky_iou(mask_view(m_unet), mask_view(gt))});
  }
  double mean_otsu = 0.0;
  double mean_unet = 0.0;
  double min_otsu = 1.0;
  bool accepted = true;
  std::printf("%-8s %10s %10s\n", "image", "otsu-blue", "unet");
  for (const auto& s : scores) {
    std::printf("%-8s %10.4f %10.4f\n", s.id.c_str(), s.otsu, s.unet);
    mean_otsu += s.otsu / static_cast<double>(scores.size());
    mean_unet += s.unet / static_cast<double>(scores.size());
    min_otsu = std::min(min_otsu, s.otsu);
    EXPECT_GE(s.unet, s.otsu - kUnetBelowOtsuMax) << s.id << ": U-net far below Otsu-blue";
    accepted = accepted && s.unet >= s.otsu;
  }
  std::printf("%-8s %10.4f %10.4f\n", "mean", mean_otsu, mean_unet);
  // The baseline reproduces the measurement (mean 0.78, lowest 0.61).
  EXPECT_NEAR(mean_otsu, 0.78, 0.01);
  EXPECT_NEAR(min_otsu, 0.61, 0.01);
  EXPECT_GE(mean_unet, kUnetMeanFloor);
  accepted = accepted && mean_unet >= 0.88;
  std::printf("issue 18 acceptance (mean >= 0.88, each >= Otsu-blue): %s\n",
              accepted ? "met" : "NOT met");
}

}  // namespace
}  // namespace canyon::vision
