// Fisheye camera models: round trips, hand-derived pixels, option checks, and cv::fisheye (the
// Kannala-Brandt model of OpenCV's calib3d) as an independent reference.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <string>
#include <vector>

#include "core/vision/fisheye_camera.h"

namespace canyon::vision {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

FisheyeOptions kb_options() {
  FisheyeOptions o;
  o.model = FisheyeModel::kKannalaBrandt;
  o.width_px = 320;
  o.height_px = 300;
  o.f_px = 96.0;
  o.aspect = 1.04;
  o.cx_px = 161.3;
  o.cy_px = 148.2;
  o.fov_deg = 190.0;
  o.k1 = -0.021;
  o.k2 = 0.0043;
  o.k3 = -0.0011;
  o.k4 = 0.00012;
  return o;
}

FisheyeCamera make(const FisheyeOptions& o) {
  Result<FisheyeCamera> c = FisheyeCamera::create(o);
  EXPECT_TRUE(c.ok()) << (c.ok() ? "" : c.error().message);
  return *c;
}

Eigen::Vector3d dir_of(double theta, double phi) {
  return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

TEST(FisheyeCamera, RoundTripOverTheFieldOfView) {
  for (const FisheyeOptions& o : {FisheyeOptions{}, kb_options()}) {
    const FisheyeCamera cam = make(o);
    double worst_rad = 0.0;
    int n = 0;
    for (int i = 0; i <= 95; ++i) {
      const double theta = cam.half_fov_rad() * i / 95.0;
      for (int j = 0; j < 72; ++j) {
        const Eigen::Vector3d d = dir_of(theta, 2.0 * kPi * j / 72.0);
        const Pixel p = cam.project(d);
        ASSERT_TRUE(p.in_fov) << "theta " << theta / kDeg;
        Eigen::Vector3d back;
        ASSERT_TRUE(cam.unproject(p.u_px, p.v_px, &back)) << "theta " << theta / kDeg;
        EXPECT_NEAR(back.norm(), 1.0, 1e-12);
        worst_rad = std::max(worst_rad, angle_between(d, back));
        ++n;
      }
    }
    std::printf("%s: %d directions, worst round-trip error %.3g rad\n",
                std::string(to_string(o.model)).c_str(), n, worst_rad);
    EXPECT_LT(worst_rad, 1e-10);
    // Pixel -> ray -> pixel over the whole image.
    double worst_px = 0.0;
    for (int v = 0; v < cam.height(); v += 3) {
      for (int u = 0; u < cam.width(); u += 3) {
        Eigen::Vector3d ray;
        if (!cam.unproject(u, v, &ray)) continue;
        const Pixel p = cam.project(ray);
        EXPECT_TRUE(p.in_image);
        worst_px = std::max(worst_px, std::hypot(p.u_px - u, p.v_px - v));
      }
    }
    EXPECT_LT(worst_px, 1e-8);
  }
}

TEST(FisheyeCamera, ZenithIsThePrincipalPoint) {
  for (const FisheyeOptions& o : {FisheyeOptions{}, kb_options()}) {
    const FisheyeCamera cam = make(o);
    const Pixel p = cam.project(Eigen::Vector3d::UnitZ());
    EXPECT_DOUBLE_EQ(p.u_px, o.cx_px);
    EXPECT_DOUBLE_EQ(p.v_px, o.cy_px);
    EXPECT_TRUE(p.in_image);
    // A satellite at the zenith through any attitude whose body z is up and a mount looking up.
    const Eigen::Quaterniond heading(Eigen::AngleAxisd(1.234, Eigen::Vector3d::UnitZ()));
    const Pixel s =
        project_az_el(cam, 0.7, 90.0 * kDeg, heading,
                      Eigen::AngleAxisd(0.5 * kPi, Eigen::Vector3d::UnitZ()).toRotationMatrix());
    EXPECT_NEAR(s.u_px, o.cx_px, 1e-9);
    EXPECT_NEAR(s.v_px, o.cy_px, 1e-9);
  }
}

TEST(FisheyeCamera, KnownAzElGiveKnownPixels) {
  // Mount: camera z up, camera x = body y (left), camera y = -body x: forward is the image top.
  const Eigen::Matrix3d mount =
      Eigen::AngleAxisd(0.5 * kPi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  FisheyeOptions o;
  const FisheyeCamera cam = make(o);
  const double f = o.f_px;
  // Heading east (body = ENU): a satellite due east at 45 deg is straight ahead, 45 deg off the
  // axis: r = f pi / 4 above the centre.
  Pixel p = project_az_el(cam, 90.0 * kDeg, 45.0 * kDeg, Eigen::Quaterniond::Identity(), mount);
  EXPECT_NEAR(p.u_px, o.cx_px, 1e-9);
  EXPECT_NEAR(p.v_px, o.cy_px - f * kPi / 4.0, 1e-9);
  // Heading north (body x = north: yaw +90 deg): north at 30 deg elevation is ahead, 60 deg off.
  const Eigen::Quaterniond north(Eigen::AngleAxisd(0.5 * kPi, Eigen::Vector3d::UnitZ()));
  p = project_az_el(cam, 0.0, 30.0 * kDeg, north, mount);
  EXPECT_NEAR(p.u_px, o.cx_px, 1e-9);
  EXPECT_NEAR(p.v_px, o.cy_px - f * 60.0 * kDeg, 1e-9);
  // West on the horizon is the vehicle's left: camera +x, 90 deg off the axis.
  p = project_az_el(cam, 270.0 * kDeg, 0.0, north, mount);
  EXPECT_NEAR(p.u_px, o.cx_px + f * kPi / 2.0, 1e-9);
  EXPECT_NEAR(p.v_px, o.cy_px, 1e-9);
  EXPECT_TRUE(p.in_fov);
  // South at 20 deg is behind: below the centre by 70 deg.
  p = project_az_el(cam, 180.0 * kDeg, 20.0 * kDeg, north, mount);
  EXPECT_NEAR(p.u_px, o.cx_px, 1e-9);
  EXPECT_NEAR(p.v_px, o.cy_px + f * 70.0 * kDeg, 1e-9);
  // Nose up 10 deg (a rotation of -10 deg about body y, which points left) tilts the optical
  // axis 10 deg backwards: the satellite ahead moves 10 deg further from the centre.
  const Eigen::Quaterniond nose_up =
      north * Eigen::AngleAxisd(-10.0 * kDeg, Eigen::Vector3d::UnitY());
  p = project_az_el(cam, 0.0, 30.0 * kDeg, nose_up, mount);
  EXPECT_NEAR(p.u_px, o.cx_px, 1e-9);
  EXPECT_NEAR(p.v_px, o.cy_px - f * 70.0 * kDeg, 1e-9);
  // 3 deg below the horizon is outside a 185 deg lens, inside a 190 deg one.
  p = project_az_el(cam, 0.0, -3.0 * kDeg, north, mount);
  EXPECT_FALSE(p.in_fov);
  FisheyeOptions wide = o;
  wide.fov_deg = 190.0;
  wide.f_px = 76.0;  // the 190 deg circle (r = 126 px) inside the 256 px image
  p = project_az_el(make(wide), 0.0, -3.0 * kDeg, north, mount);
  EXPECT_TRUE(p.in_fov);
  EXPECT_TRUE(p.in_image);
}

TEST(FisheyeCamera, OutsideTheImageIsFlagged) {
  FisheyeOptions o;
  o.f_px = 120.0;  // the 185 deg circle (r = 194 px) overflows the 256 px image
  const FisheyeCamera cam = make(o);
  const Pixel corner_ok = cam.project(dir_of(60.0 * kDeg, 0.0));  // r = 125.7 px: inside
  EXPECT_TRUE(corner_ok.in_image);
  const Pixel out = cam.project(dir_of(80.0 * kDeg, 0.0));  // r = 167.6 px: beyond the edge
  EXPECT_TRUE(out.in_fov);
  EXPECT_FALSE(out.in_image);
  EXPECT_FALSE(cam.project(Eigen::Vector3d::Zero()).in_fov);
  EXPECT_FALSE(cam.project(-Eigen::Vector3d::UnitZ()).in_fov);
  Eigen::Vector3d ray;
  EXPECT_FALSE(cam.unproject(o.cx_px + 120.0 * 93.0 * kDeg, o.cy_px, &ray));
}

TEST(FisheyeCamera, KannalaBrandtWithZeroCoefficientsIsEquidistant) {
  FisheyeOptions eq = kb_options();
  eq.model = FisheyeModel::kEquidistant;
  FisheyeOptions kb = eq;
  kb.model = FisheyeModel::kKannalaBrandt;
  kb.k1 = kb.k2 = kb.k3 = kb.k4 = 0.0;
  const FisheyeCamera a = make(eq), b = make(kb);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d d = dir_of(a.half_fov_rad() * (i % 50) / 49.0, 0.37 * i);
    const Pixel pa = a.project(d), pb = b.project(d);
    EXPECT_DOUBLE_EQ(pa.u_px, pb.u_px);
    EXPECT_DOUBLE_EQ(pa.v_px, pb.v_px);
    Eigen::Vector3d ra, rb;
    ASSERT_TRUE(a.unproject(pa.u_px, pa.v_px, &ra));
    ASSERT_TRUE(b.unproject(pb.u_px, pb.v_px, &rb));
    EXPECT_LT(angle_between(ra, rb), 1e-14);
  }
}

TEST(FisheyeCamera, MatchesOpenCvFisheye) {
  const FisheyeOptions o = kb_options();
  const FisheyeCamera cam = make(o);
  const cv::Matx33d k(o.f_px, 0.0, o.cx_px, 0.0, o.f_px * o.aspect, o.cy_px, 0.0, 0.0, 1.0);
  const cv::Vec4d dist(o.k1, o.k2, o.k3, o.k4);
  std::vector<cv::Point3d> pts;
  std::vector<Eigen::Vector3d> dirs;
  // cv::fisheye takes theta = atan(r / z): points in front of the lens only.
  for (int i = 0; i <= 40; ++i) {
    for (int j = 0; j < 24; ++j) {
      const Eigen::Vector3d d = dir_of(88.0 * kDeg * i / 40.0, 2.0 * kPi * j / 24.0 + 0.1);
      dirs.push_back(d);
      pts.emplace_back(d.x() * 7.0, d.y() * 7.0, d.z() * 7.0);  // any range: only the ray counts
    }
  }
  std::vector<cv::Point2d> px;
  cv::fisheye::projectPoints(pts, px, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), k, dist);
  ASSERT_EQ(px.size(), dirs.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < dirs.size(); ++i) {
    const Pixel p = cam.project(dirs[i]);
    worst = std::max(worst, std::hypot(p.u_px - px[i].x, p.v_px - px[i].y));
  }
  std::printf("cv::fisheye::projectPoints vs ours: %zu points, worst %.3g px\n", dirs.size(),
              worst);
  EXPECT_LT(worst, 1e-9);
  // And the inverse: OpenCV's undistortPoints (its own fixed-point iteration) vs our Newton.
  std::vector<cv::Point2d> norm;
  cv::fisheye::undistortPoints(
      px, norm, k, dist, cv::noArray(), cv::noArray(),
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-14));
  double worst_rad = 0.0;
  for (std::size_t i = 0; i < dirs.size(); ++i) {
    if (std::acos(dirs[i].z()) > 80.0 * kDeg) continue;  // x / z blows up near 90 deg
    Eigen::Vector3d ray;
    ASSERT_TRUE(cam.unproject(px[i].x, px[i].y, &ray));
    const Eigen::Vector3d cv_ray = Eigen::Vector3d(norm[i].x, norm[i].y, 1.0).normalized();
    worst_rad = std::max(worst_rad, angle_between(ray, cv_ray));
  }
  std::printf("cv::fisheye::undistortPoints vs our unproject: worst %.3g rad\n", worst_rad);
  EXPECT_LT(worst_rad, 1e-7);
}

TEST(FisheyeCamera, OptionErrorsNameKeyValueAndRange) {
  auto error_of = [](const FisheyeOptions& o) {
    std::string e;
    EXPECT_FALSE(o.is_valid(&e));
    EXPECT_FALSE(FisheyeCamera::create(o).ok());
    return e;
  };
  FisheyeOptions o;
  std::string e;
  EXPECT_TRUE(o.is_valid(&e)) << e;
  o.width_px = 8;
  e = error_of(o);
  EXPECT_EQ(e.rfind("width_px: 8", 0), 0U) << e;
  EXPECT_NE(e.find("outside [16"), std::string::npos) << e;
  EXPECT_NE(e.find("px"), std::string::npos) << e;
  o = FisheyeOptions{};
  o.width_px = 255.5;
  EXPECT_NE(error_of(o).find("not a whole number"), std::string::npos);
  o = FisheyeOptions{};
  o.fov_deg = 200.0;
  e = error_of(o);
  EXPECT_EQ(e.rfind("fov_deg: 200", 0), 0U) << e;
  EXPECT_NE(e.find("190"), std::string::npos) << e;
  o = FisheyeOptions{};
  o.cx_px = 300.0;
  EXPECT_EQ(error_of(o).rfind("cx_px: 300 outside [-0.5, 255.5] px", 0), 0U) << error_of(o);
  o = FisheyeOptions{};
  o.f_px = std::nan("");
  EXPECT_EQ(error_of(o).rfind("f_px:", 0), 0U);
  // theta_d = theta (1 - 0.4 theta^2) peaks at theta = 0.91 rad (52 deg): not invertible.
  o = FisheyeOptions{};
  o.model = FisheyeModel::kKannalaBrandt;
  o.k1 = -0.4;
  e = error_of(o);
  EXPECT_EQ(e.rfind("k1..k4:", 0), 0U) << e;
  // The same k1 is harmless to the equidistant model, which ignores it.
  o.model = FisheyeModel::kEquidistant;
  EXPECT_TRUE(o.is_valid(&e)) << e;
  FisheyeModel m{};
  EXPECT_TRUE(parse_fisheye_model("kannala_brandt", &m));
  EXPECT_EQ(m, FisheyeModel::kKannalaBrandt);
  EXPECT_FALSE(parse_fisheye_model("fisheye", &m));
}

}  // namespace
}  // namespace canyon::vision
