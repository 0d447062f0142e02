// The forward camera's pinhole model (core/vision/pinhole_camera.h): against cv::projectPoints
// (an independent implementation of the same radial-tangential model), the undistortion's round
// trip over the image, the rejections, the option checks, and the UrbanNav calibration file read
// by the simulator's loader and by cv::FileStorage.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "config/forward_camera.h"
#include "core/vision/pinhole_camera.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/sim/forward_camera_sim.h"

namespace canyon::vision {
namespace {

PinholeCamera urbannav() {
  Result<PinholeCamera> c = PinholeCamera::create(PinholeIntrinsics{});
  EXPECT_TRUE(c.ok()) << c.error().message;
  return *c;
}

TEST(PinholeCamera, MatchesCvProjectPoints) {
  const PinholeCamera cam = urbannav();
  const PinholeIntrinsics& k = cam.intrinsics();
  // Points over the field of view at 2-80 m, a deterministic spread.
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 400; ++i) {
    const double x = -0.85 + 1.7 * std::fmod(i * 0.6180339887, 1.0);
    const double y = -0.52 + 1.04 * std::fmod(i * 0.7548776662, 1.0);
    const double z = 2.0 + 78.0 * std::fmod(i * 0.5698402910, 1.0);
    pts.emplace_back(x * z, y * z, z);
  }
  const cv::Matx33d kmat(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  const std::vector<double> dist = {k.k1, k.k2, k.p1, k.p2};
  std::vector<cv::Point2d> cv_px;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), kmat, dist, cv_px);
  int compared = 0;
  double worst = 0.0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    Eigen::Vector2d px;
    if (!cam.project(Eigen::Vector3d(pts[i].x, pts[i].y, pts[i].z), &px)) {
      // Outside the image: OpenCV's pixel must be too.
      const bool in = cv_px[i].x >= -0.5 && cv_px[i].x <= k.width - 0.5 && cv_px[i].y >= -0.5 &&
                      cv_px[i].y <= k.height - 0.5;
      EXPECT_FALSE(in) << i;
      continue;
    }
    ++compared;
    worst = std::max(worst, std::hypot(px.x() - cv_px[i].x, px.y() - cv_px[i].y));
  }
  EXPECT_GT(compared, 300);
  EXPECT_LT(worst, 1e-6);
}

TEST(PinholeCamera, NormalizedRoundTripOverTheImage) {
  const PinholeCamera cam = urbannav();
  double worst_px = 0.0, worst_ray = 0.0;
  int n = 0;
  for (double v = -0.5; v <= cam.height() - 0.5; v += 23.9) {
    for (double u = -0.5; u <= cam.width() - 0.5; u += 31.7) {
      const Eigen::Vector2d px(u, v);
      const Eigen::Vector2d xy = cam.normalized(px);
      Eigen::Vector2d back(1e9, 1e9);
      // (At the border the round trip may land 1e-12 px outside: project() says so, and
      // still writes the pixel.)
      static_cast<void>(cam.project(Eigen::Vector3d(xy.x(), xy.y(), 1.0), &back));
      worst_px = std::max(worst_px, (back - px).norm());
      const Eigen::Vector3d r = cam.ray(px);
      worst_ray = std::max(worst_ray, std::fabs(r.norm() - 1.0));
      Eigen::Vector2d via_ray(1e9, 1e9);
      static_cast<void>(cam.project(7.5 * r, &via_ray));
      worst_px = std::max(worst_px, (via_ray - px).norm());
      ++n;
    }
  }
  // The corners exactly.
  for (const Eigen::Vector2d& c :
       {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(cam.width() - 0.5, cam.height() - 0.5)}) {
    Eigen::Vector2d back(1e9, 1e9);
    const Eigen::Vector2d xy = cam.normalized(c);
    static_cast<void>(cam.project(Eigen::Vector3d(xy.x(), xy.y(), 1.0), &back));
    worst_px = std::max(worst_px, (back - c).norm());
  }
  EXPECT_GT(n, 2500);
  EXPECT_LT(worst_px, 1e-9);
  EXPECT_LT(worst_ray, 1e-12);
  // Undistortion moves the corners outwards (barrel distortion, k1 < 0).
  EXPECT_GT(cam.normalized(Eigen::Vector2d(-0.5, -0.5)).norm(),
            std::hypot(cam.intrinsics().cx / cam.intrinsics().fx,
                       cam.intrinsics().cy / cam.intrinsics().fy));
}

TEST(PinholeCamera, RejectsBehindOutsideAndBeyondTheCalibratedAngle) {
  const PinholeCamera cam = urbannav();
  Eigen::Vector2d px;
  EXPECT_TRUE(cam.project(Eigen::Vector3d(0.0, 0.0, 10.0), &px));
  EXPECT_NEAR(px.x(), cam.intrinsics().cx, 1e-12);
  EXPECT_FALSE(cam.project(Eigen::Vector3d(0.0, 0.0, -10.0), &px));  // behind
  EXPECT_FALSE(cam.project(Eigen::Vector3d(1.0, 0.0, 0.0), &px));    // 90 deg off axis
  EXPECT_FALSE(cam.project(Eigen::Vector3d(9.5, 0.0, 10.0), &px));   // right of the image
  EXPECT_FALSE(cam.project(Eigen::Vector3d(0.0, -6.0, 10.0), &px));  // above it
  // Far outside the field of view the polynomial folds back into the image: refused.
  EXPECT_FALSE(cam.project(Eigen::Vector3d(40.0, 0.0, 10.0), &px));
  EXPECT_GT(cam.max_radius(), 1.0);
}

TEST(PinholeCamera, OptionErrorsNameTheKey) {
  std::string e;
  PinholeIntrinsics k;
  k.fx = 0.0;
  EXPECT_FALSE(k.is_valid(&e));
  EXPECT_EQ(e, "fx: 0 outside [1, 100000] px");
  k = PinholeIntrinsics{};
  k.cx = 5000.0;
  EXPECT_FALSE(k.is_valid(&e));
  EXPECT_EQ(e, "cx: 5000 outside [-0.5, 1919.5] px");
  k = PinholeIntrinsics{};
  k.k1 = -1.0;  // r (1 - r^2) stops increasing at r = 0.58, inside the image
  EXPECT_FALSE(k.is_valid(&e));
  EXPECT_NE(e.find("k1: -1"), std::string::npos) << e;
  EXPECT_FALSE(PinholeCamera::create(k).ok());
}

// The UrbanNav calibration: the camera.yaml loader (config/forward_camera.h) and cv::FileStorage
// read the same numbers, and they are the compiled-in defaults.
TEST(PinholeCamera, UrbanNavCalibrationFile) {
  const std::string rel = "urbannav_hk_20190428_tst/camera_intrinsics.yaml";
  CANYON_REQUIRE_SHARED(rel);
  const std::string path = ::canyon::testing::shared_data(rel);
  Result<std::string> text = read_file(path);
  ASSERT_TRUE(text.ok());
  Result<::canyon::CameraCalibration> c = ::canyon::parse_camera_yaml(*text, path);
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_FALSE(c->has_body_T_cam);
  cv::FileStorage fsr(path, cv::FileStorage::READ);
  ASSERT_TRUE(fsr.isOpened());
  const PinholeIntrinsics& k = c->intrinsics;
  const PinholeIntrinsics d;
  EXPECT_EQ(k.width, static_cast<int>(fsr["image_width"]));
  EXPECT_EQ(k.height, static_cast<int>(fsr["image_height"]));
  EXPECT_EQ(k.fx, static_cast<double>(fsr["projection_parameters"]["fx"]));
  EXPECT_EQ(k.fy, static_cast<double>(fsr["projection_parameters"]["fy"]));
  EXPECT_EQ(k.cx, static_cast<double>(fsr["projection_parameters"]["cx"]));
  EXPECT_EQ(k.cy, static_cast<double>(fsr["projection_parameters"]["cy"]));
  EXPECT_EQ(k.k1, static_cast<double>(fsr["distortion_parameters"]["k1"]));
  EXPECT_EQ(k.k2, static_cast<double>(fsr["distortion_parameters"]["k2"]));
  EXPECT_EQ(k.p1, static_cast<double>(fsr["distortion_parameters"]["p1"]));
  EXPECT_EQ(k.p2, static_cast<double>(fsr["distortion_parameters"]["p2"]));
  for (const auto& [a, b] : {std::pair{k.fx, d.fx},
                             {k.fy, d.fy},
                             {k.cx, d.cx},
                             {k.cy, d.cy},
                             {k.k1, d.k1},
                             {k.k2, d.k2},
                             {k.p1, d.p1},
                             {k.p2, d.p2}}) {
    EXPECT_EQ(a, b);
  }
  EXPECT_EQ(k.width, d.width);
  EXPECT_EQ(k.height, d.height);
}

// The simulator's camera.yaml: cv::FileStorage reads it (the layout a cv-based solver expects)
// and the loader gives back the intrinsics and body_T_cam it was written from.
TEST(PinholeCamera, SimCameraYamlRoundTrip) {
  sim::ForwardCameraOptions o;
  o.intrinsics.fx = 1000.25;
  o.intrinsics.k2 = 0.01;
  o.rate_hz = 15.0;
  o.camera_to_body.translation() = Eigen::Vector3d(0.5, -0.25, 0.125);
  const std::string text = sim::camera_yaml_text(o);
  Result<::canyon::CameraCalibration> c = ::canyon::parse_camera_yaml(text, "camera.yaml");
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_EQ(c->intrinsics.fx, 1000.25);
  EXPECT_EQ(c->intrinsics.k2, 0.01);
  EXPECT_EQ(c->rate_hz, 15.0);
  EXPECT_EQ(c->pixel_sigma_px, 1.0);
  ASSERT_TRUE(c->has_body_T_cam);
  EXPECT_LT((c->camera_to_body.matrix() - o.camera_to_body.matrix()).norm(), 1e-15);
  cv::FileStorage fsr(text, cv::FileStorage::READ | cv::FileStorage::MEMORY);
  ASSERT_TRUE(fsr.isOpened());
  cv::Mat m;
  fsr["body_T_cam"] >> m;
  ASSERT_EQ(m.rows, 4);
  EXPECT_EQ(m.at<double>(0, 2), 1.0);  // optical axis = body forward
  EXPECT_EQ(m.at<double>(1, 3), -0.25);
  EXPECT_EQ(static_cast<double>(fsr["projection_parameters"]["fx"]), 1000.25);
  // Errors name the key.
  Result<::canyon::CameraCalibration> bad =
      ::canyon::parse_camera_yaml("image_width: 640\nimage_height: 480\n", "x.yaml");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, "x.yaml: distortion_parameters: missing (k1 k2 p1 p2)");
  std::string t2 = text;
  t2.replace(t2.find("fx: 1000.25"), 11, "fx: -3");
  bad = ::canyon::parse_camera_yaml(t2, "y.yaml");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, "y.yaml: fx: -3 outside [1, 100000] px");
}

}  // namespace
}  // namespace canyon::vision
