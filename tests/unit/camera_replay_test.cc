// Camera replay: the fisheye sky images as an image sequence with a sidecar, and a video file the
// test writes itself, checked for frame count, size, times and pixel content.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "drivers/camera/frame_pool.h"
#include "drivers/camera/replay_camera.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

class TempDir {
 public:
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "canyon_cam_XXXXXX").string();
    path_ = ::mkdtemp(tmpl.data());
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string file(const std::string& name) const { return (fs::path(path_) / name).string(); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return std::move(ss).str();
}

// Image sizes read from the files' own headers, not through OpenCV: PNG IHDR (big-endian width
// and height at bytes 16..23), JPEG SOF0/SOF2 segment (height, then width, after the precision).
cv::Size png_size(const std::string& b) {
  auto be32 = [&](std::size_t o) {
    return (static_cast<unsigned char>(b[o]) << 24) | (static_cast<unsigned char>(b[o + 1]) << 16) |
           (static_cast<unsigned char>(b[o + 2]) << 8) | static_cast<unsigned char>(b[o + 3]);
  };
  EXPECT_EQ(b.substr(12, 4), "IHDR");
  return cv::Size(be32(16), be32(20));
}
cv::Size jpeg_size(const std::string& b) {
  std::size_t i = 2;  // after SOI
  while (i + 9 < b.size()) {
    EXPECT_EQ(static_cast<unsigned char>(b[i]), 0xFF);
    const unsigned marker = static_cast<unsigned char>(b[i + 1]);
    const unsigned len =
        (static_cast<unsigned char>(b[i + 2]) << 8) | static_cast<unsigned char>(b[i + 3]);
    if (marker == 0xC0 || marker == 0xC2) {
      const int h =
          (static_cast<unsigned char>(b[i + 5]) << 8) | static_cast<unsigned char>(b[i + 6]);
      const int w =
          (static_cast<unsigned char>(b[i + 7]) << 8) | static_cast<unsigned char>(b[i + 8]);
      return cv::Size(w, h);
    }
    i += 2 + len;
  }
  ADD_FAILURE() << "no SOF marker";
  return {};
}

const char* kFisheye = "fisheye_sky_masks";
const char* kStems[] = {"280353", "280417", "280459", "280519", "280579", "280637"};

TEST(ImageSequence, FisheyeSkyImagesWithSidecar) {
  CANYON_REQUIRE_SHARED(std::string(kFisheye) + "/280353_img_roi.jpg");
  TempDir dir;
  // Frames 1/30 s apart from an arbitrary monotonic start, listed out of name order on purpose:
  // the sidecar, not the directory listing, decides the order.
  const std::vector<std::string> order = {"280417", "280353", "280459",
                                          "280519", "280637", "280579"};
  std::vector<std::int64_t> times;
  {
    std::ofstream csv(dir.file("frames.csv"));
    csv << "file,t_ns\r\n";
    for (std::size_t i = 0; i < order.size(); ++i) {
      times.push_back(123456789000LL + static_cast<std::int64_t>(i) * 33333333);
      csv << order[i] << "_img_roi.jpg," << times.back() << "\r\n";
    }
  }
  ImageSequenceSource src(ImageSequenceOptions{.directory = testing::shared_data(kFisheye),
                                               .sidecar = dir.file("frames.csv")});
  ASSERT_TRUE(src.open().ok());
  EXPECT_EQ(src.frame_count(), 6u);
  const cv::Size expect =
      jpeg_size(slurp(testing::shared_data(std::string(kFisheye) + "/280353_img_roi.jpg")));
  EXPECT_EQ(expect, cv::Size(926, 926));  // also what `file(1)` reports
  EXPECT_EQ(src.width(), expect.width);
  EXPECT_EQ(src.height(), expect.height);
  EXPECT_EQ(src.type(), CV_8UC3);

  FramePool pool(3, src.width(), src.height(), src.type());
  int n = 0;
  int slot = -1;
  FrameStatus st;
  while ((st = src.next(&pool, &slot)) == FrameStatus::kFrame) {
    const Frame& f = pool.frame(slot);
    const std::string file =
        testing::shared_data(std::string(kFisheye) + "/" + order[n] + "_img_roi.jpg");
    EXPECT_EQ(f.image.size(), jpeg_size(slurp(file)));
    EXPECT_EQ(f.info.rx_mono_ns, times[n]);
    EXPECT_EQ(f.info.index, static_cast<std::uint64_t>(n));
    // The frame is that file (decoded into the slot, not some other image).
    const cv::Mat direct = cv::imread(file, cv::IMREAD_COLOR);
    EXPECT_EQ(cv::norm(direct, f.image, cv::NORM_INF), 0.0) << file;
    pool.release(slot);
    ++n;
  }
  EXPECT_EQ(st, FrameStatus::kEnd);
  EXPECT_EQ(n, 6);
  EXPECT_EQ(pool.reallocations(), 0u);  // all images share the pool's size: decoded in place
  EXPECT_EQ(pool.dropped(), 0u);
}

TEST(ImageSequence, MasksUnchangedAndFpsTimesWithoutSidecar) {
  CANYON_REQUIRE_SHARED(std::string(kFisheye) + "/280353_img_roi.png");
  // Only the PNG masks: copy them (links would do) to a temp dir without sidecar, 5 fps.
  TempDir dir;
  for (const char* stem : kStems) {
    fs::copy_file(testing::shared_data(std::string(kFisheye) + "/" + stem + "_img_roi.png"),
                  dir.file(std::string(stem) + "_img_roi.png"));
  }
  ImageSequenceSource src(ImageSequenceOptions{.directory = dir.path(),
                                               .sidecar = {},
                                               .fps = 5.0,
                                               .start_ns = 1000,
                                               .color = ImageColor::kUnchanged});
  ASSERT_TRUE(src.open().ok()) << src.last_error();
  EXPECT_EQ(src.frame_count(), 6u);
  EXPECT_EQ(src.type(), CV_8UC1);  // 8-bit grayscale masks stay single-channel
  FramePool pool(2, src.width(), src.height(), src.type());
  int slot = -1;
  for (int i = 0; i < 6; ++i) {
    ASSERT_EQ(src.next(&pool, &slot), FrameStatus::kFrame);
    const Frame& f = pool.frame(slot);
    EXPECT_EQ(f.image.size(), png_size(slurp(dir.file(std::string(kStems[i]) + "_img_roi.png"))));
    EXPECT_EQ(f.info.rx_mono_ns, 1000 + i * 200000000LL);  // name order, 1/5 s apart
    pool.release(slot);
  }
  EXPECT_EQ(src.next(&pool, &slot), FrameStatus::kEnd);
}

TEST(ImageSequence, FullPoolDropsAndCounts) {
  CANYON_REQUIRE_SHARED(std::string(kFisheye) + "/280353_img_roi.jpg");
  ImageSequenceSource src(ImageSequenceOptions{
      .directory = testing::shared_data(kFisheye), .sidecar = {}, .fps = 10.0});
  ASSERT_TRUE(src.open().ok());
  EXPECT_EQ(src.frame_count(), 13u);  // 6 jpg + 6 png masks + polyu_skyview.png
  FramePool pool(2, src.width(), src.height(), src.type());
  int a = -1, b = -1, c = -1;
  ASSERT_EQ(src.next(&pool, &a), FrameStatus::kFrame);
  ASSERT_EQ(src.next(&pool, &b), FrameStatus::kFrame);
  EXPECT_EQ(src.next(&pool, &c), FrameStatus::kDropped);  // consumer holds both slots
  EXPECT_EQ(pool.dropped(), 1u);
  pool.release(a);
  ASSERT_EQ(src.next(&pool, &c), FrameStatus::kFrame);
  EXPECT_EQ(c, a);
  EXPECT_EQ(pool.frame(c).info.index, 3u);  // frame 2 was the dropped one
}

TEST(ImageSequence, SidecarErrorsNameFileAndLine) {
  TempDir dir;
  {
    std::ofstream(dir.file("back.csv"))
        << "file,t_ns\n280353_img_roi.jpg,200\n280417_img_roi.jpg,100\n";
    std::ofstream(dir.file("bad.csv")) << "file,t_ns\n280353_img_roi.jpg,12x\n";
    std::ofstream(dir.file("missing.csv")) << "file,t_ns\nno_such.jpg,1\n";
  }
  auto back = parse_frame_sidecar(slurp(dir.file("back.csv")), "back.csv");
  ASSERT_FALSE(back.ok());
  EXPECT_NE(back.error().message.find("back.csv:3: t_ns 100 does not increase"), std::string::npos)
      << back.error().message;
  auto bad = parse_frame_sidecar(slurp(dir.file("bad.csv")), "bad.csv");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("bad.csv:2: t_ns '12x'"), std::string::npos);
  CANYON_REQUIRE_SHARED(kFisheye);
  ImageSequenceSource src(ImageSequenceOptions{.directory = testing::shared_data(kFisheye),
                                               .sidecar = dir.file("missing.csv")});
  auto r = src.open();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("no_such.jpg does not exist"), std::string::npos);
}

// Writes `n` frames of 64x48 whose grey level encodes the index, MJPG in AVI: OpenCV's built-in
// writer, available in Debian's build without FFmpeg or GStreamer encoders.
std::string write_video(const TempDir& dir, int n, double fps) {
  const std::string path = dir.file("clip.avi");
  cv::VideoWriter w(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps, cv::Size(64, 48), true);
  EXPECT_TRUE(w.isOpened()) << "OpenCV cannot write MJPG/AVI here";
  for (int i = 0; i < n; ++i) w.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar::all(20 * i)));
  w.release();
  return path;
}

TEST(VideoFile, FpsDerivedTimesFromTheContainer) {
  TempDir dir;
  const std::string path = write_video(dir, 12, 25.0);
  VideoFileSource src(VideoFileOptions{.path = path, .sidecar = {}, .start_ns = 5000000000LL});
  ASSERT_TRUE(src.open().ok()) << src.last_error();
  EXPECT_DOUBLE_EQ(src.fps(), 25.0);
  EXPECT_EQ(src.width(), 64);
  EXPECT_EQ(src.height(), 48);
  FramePool pool(2, src.width(), src.height(), src.type());
  int slot = -1;
  int n = 0;
  FrameStatus st;
  while ((st = src.next(&pool, &slot)) == FrameStatus::kFrame) {
    const Frame& f = pool.frame(slot);
    EXPECT_EQ(f.image.size(), cv::Size(64, 48));
    EXPECT_EQ(f.info.rx_mono_ns, 5000000000LL + n * 40000000LL);  // 1/25 s
    EXPECT_NEAR(cv::mean(f.image)[0], 20.0 * n, 3.0);  // MJPG is lossy, a flat frame barely so
    pool.release(slot);
    ++n;
  }
  EXPECT_EQ(st, FrameStatus::kEnd);
  EXPECT_EQ(n, 12);
  EXPECT_EQ(pool.reallocations(), 0u);
}

TEST(VideoFile, SidecarTimesAndMismatches) {
  TempDir dir;
  const std::string path = write_video(dir, 5, 10.0);
  const std::int64_t t[] = {100, 1100, 1900, 3000, 4200};  // irregular, as a real camera
  {
    std::ofstream csv(dir.file("ok.csv"));
    csv << "frame,t_ns\n";
    for (int i = 0; i < 5; ++i) csv << i << "," << t[i] << "\n";
    std::ofstream(dir.file("short.csv")) << "frame,t_ns\n0,1\n1,2\n2,3\n";
    std::ofstream(dir.file("long.csv")) << "frame,t_ns\n0,1\n1,2\n2,3\n3,4\n4,5\n5,6\n";
    std::ofstream(dir.file("gap.csv")) << "frame,t_ns\n0,1\n2,2\n";
  }
  {
    VideoFileSource src(VideoFileOptions{.path = path, .sidecar = dir.file("ok.csv")});
    ASSERT_TRUE(src.open().ok());
    FramePool pool(1, src.width(), src.height(), src.type());
    int slot = -1;
    for (int i = 0; i < 5; ++i) {
      ASSERT_EQ(src.next(&pool, &slot), FrameStatus::kFrame);
      EXPECT_EQ(pool.frame(slot).info.rx_mono_ns, t[i]);
      pool.release(slot);
    }
    EXPECT_EQ(src.next(&pool, &slot), FrameStatus::kEnd);
  }
  auto run = [&](const std::string& csv) {
    VideoFileSource src(VideoFileOptions{.path = path, .sidecar = dir.file(csv)});
    auto r = src.open();
    if (!r.ok()) return r.error().message;
    FramePool pool(1, src.width(), src.height(), src.type());
    int slot = -1;
    FrameStatus st;
    while ((st = src.next(&pool, &slot)) == FrameStatus::kFrame) pool.release(slot);
    return st == FrameStatus::kError ? src.last_error() : std::string("no error");
  };
  EXPECT_NE(run("short.csv").find("frame 3 has no time"), std::string::npos) << run("short.csv");
  EXPECT_NE(run("long.csv").find("video ends after 5 frames but"), std::string::npos)
      << run("long.csv");
  EXPECT_NE(run("gap.csv").find("expected frame 1"), std::string::npos) << run("gap.csv");
  VideoFileSource missing(VideoFileOptions{.path = dir.file("none.avi"), .sidecar = {}});
  auto m = missing.open();
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().message.find("none.avi: no such video file"), std::string::npos);
}

}  // namespace
}  // namespace canyon
