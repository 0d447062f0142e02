// Sky segmentation time per frame on one core (issue 18 target: <= 15 ms p99 at the deployed
// input size), p50/p99 over every timed frame:
//   BM_UnetNet256     the network alone at its deployed 256 x 256 input (the target)
//   BM_UnetFrame926   the whole segment() of a 926 x 926 frame: resize, normalize, net, resize
//                     back, threshold (what the camera worker pays)
//   BM_OtsuFrame926   the Otsu-blue baseline on the same frame
// The frame is the first real fisheye image of shared/data when present, else a synthetic one
// (timing does not depend on content). Exits 1 when BM_UnetNet256's p99 exceeds --max-p99-ms
// (default 15). --model=PATH times another exported model (default: the shipped one).
//   bench_skyseg [--max-p99-ms=15] [--model=PATH] [benchmark flags]
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/vision/cv/unet_sky_segmenter.h"
#include "core/vision/otsu_sky_segmenter.h"

namespace {

using canyon::vision::ImageView;
using canyon::vision::MaskView;

std::string& model_path() {
  static std::string p = std::string(CANYON_SOURCE_DIR) + "/config/models/skyseg_unet.onnx";
  return p;
}

std::map<std::string, double>& p99_by_name() {
  static std::map<std::string, double> m;
  return m;
}

cv::Mat frame_926() {
  const std::string real =
      std::string(CANYON_SHARED_DATA) + "/fisheye_sky_masks/280417_img_roi.jpg";
  cv::Mat img = std::filesystem::exists(real) ? cv::imread(real, cv::IMREAD_COLOR) : cv::Mat();
  if (img.empty()) {
    img.create(926, 926, CV_8UC3);
    cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(255));
  }
  return img;
}

// Nearest-rank percentile of sorted `v`.
double rank(const std::vector<double>& v, double p) {
  const auto r = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return v[std::max<std::size_t>(r, 1) - 1];
}

template <typename F>
void timed(benchmark::State& state, const char* name, F&& one_frame) {
  std::vector<double> ms;
  ms.reserve(4096);
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    if (!one_frame()) {
      state.SkipWithError("segmentation failed");
      return;
    }
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  state.counters["p50_ms"] = rank(ms, 50);
  state.counters["p99_ms"] = rank(ms, 99);
  state.counters["max_ms"] = ms.back();
  p99_by_name()[name] = rank(ms, 99);
}

std::unique_ptr<canyon::vision::UnetSkySegmenter> unet(int w, int h, benchmark::State& state) {
  auto r = canyon::vision::UnetSkySegmenter::create({model_path(), w, h, 256, 1, true, {}});
  if (!r.ok()) {
    state.SkipWithError(r.error().message.c_str());
    return nullptr;
  }
  return std::move(r.value());
}

void BM_UnetNet256(benchmark::State& state) {
  auto seg = unet(256, 256, state);
  if (!seg) return;
  cv::Mat small;
  cv::resize(frame_926(), small, cv::Size(256, 256), 0, 0, cv::INTER_AREA);
  cv::Mat blob;
  cv::Mat out;
  seg->normalize(small, canyon::vision::PixelOrder::kBgr, &blob);
  timed(state, "BM_UnetNet256", [&] { return seg->forward(blob, &out); });
}
BENCHMARK(BM_UnetNet256)->Unit(benchmark::kMillisecond)->MinTime(3.0)->UseRealTime();

void BM_UnetFrame926(benchmark::State& state) {
  const cv::Mat img = frame_926();
  auto seg = unet(img.cols, img.rows, state);
  if (!seg) return;
  cv::Mat mask(img.size(), CV_8U);
  const ImageView iv{img.cols, img.rows, 3, static_cast<std::ptrdiff_t>(img.step[0]), img.data};
  const MaskView mv{mask.cols, mask.rows, static_cast<std::ptrdiff_t>(mask.step[0]), mask.data};
  timed(state, "BM_UnetFrame926",
        [&] { return seg->segment(iv, mv) == canyon::vision::SegmentStatus::kOk; });
}
BENCHMARK(BM_UnetFrame926)->Unit(benchmark::kMillisecond)->MinTime(3.0)->UseRealTime();

void BM_OtsuFrame926(benchmark::State& state) {
  const cv::Mat img = frame_926();
  canyon::vision::OtsuSkySegmenter seg({img.cols, img.rows, {}});
  cv::Mat mask(img.size(), CV_8U);
  const ImageView iv{img.cols, img.rows, 3, static_cast<std::ptrdiff_t>(img.step[0]), img.data};
  const MaskView mv{mask.cols, mask.rows, static_cast<std::ptrdiff_t>(mask.step[0]), mask.data};
  timed(state, "BM_OtsuFrame926",
        [&] { return seg.segment(iv, mv) == canyon::vision::SegmentStatus::kOk; });
}
BENCHMARK(BM_OtsuFrame926)->Unit(benchmark::kMillisecond)->MinTime(1.0)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  double max_p99_ms = 15.0;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strncmp(argv[i], "--max-p99-ms=", 13) == 0) {
      max_p99_ms = std::atof(argv[i] + 13);
    } else if (std::strncmp(argv[i], "--model=", 8) == 0) {
      model_path() = argv[i] + 8;
    } else {
      args.push_back(argv[i]);
    }
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  int rc = 0;
  const auto it = p99_by_name().find("BM_UnetNet256");
  if (it == p99_by_name().end()) {
    std::fprintf(stderr, "BM_UnetNet256 did not run\n");
    return 1;
  }
  std::fprintf(stderr, "BM_UnetNet256 p99 %.2f ms (target %.1f ms): %s\n", it->second, max_p99_ms,
               it->second <= max_p99_ms ? "met" : "NOT met");
  if (it->second > max_p99_ms) rc = 1;
  return rc;
}
