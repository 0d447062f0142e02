// Deskew: slerp of AHRS samples and motion compensation of a ray-cast scan from a moving,
// turning vehicle, checked against the exact hit points.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/lidar/deskew.h"
#include "tools/sim/lidar_street_scene.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(LidarDeskew, SlerpBetweenSamplesAndHoldOutside) {
  // Yaw 0 at t = 0 and 90 deg at t = 100 ms: at 25 ms slerp gives exactly 22.5 deg.
  const std::vector<AttitudeSample> s = {
      {0, Eigen::Quaterniond::Identity()},
      {100'000'000, Eigen::Quaterniond(Eigen::AngleAxisd(90 * kDeg, Eigen::Vector3d::UnitZ()))}};
  Eigen::Quaterniond q;
  std::int64_t extrap = -1;
  ASSERT_TRUE(interpolate_attitude(s, 25'000'000, &q, &extrap));
  EXPECT_EQ(extrap, 0);
  const Eigen::AngleAxisd aa(q);
  EXPECT_NEAR(aa.angle(), 22.5 * kDeg, 1e-12);
  EXPECT_NEAR(aa.axis().z(), 1.0, 1e-12);
  // q and -q are one attitude: the interpolation must take the short way.
  std::vector<AttitudeSample> flipped = s;
  flipped[1].q_enu_body.coeffs() *= -1.0;
  ASSERT_TRUE(interpolate_attitude(flipped, 25'000'000, &q));
  EXPECT_NEAR(Eigen::AngleAxisd(q).angle(), 22.5 * kDeg, 1e-12);
  ASSERT_TRUE(interpolate_attitude(s, 130'000'000, &q, &extrap));
  EXPECT_EQ(extrap, 30'000'000);
  EXPECT_NEAR(Eigen::AngleAxisd(q).angle(), 90 * kDeg, 1e-12);
  EXPECT_FALSE(interpolate_attitude({}, 0, &q));
}

// Largest distance between the deskewed points placed with the reference pose and the exact
// hit points.
double max_error_m(const PointCloud& c, const Eigen::Isometry3d& world_T_lidar_ref,
                   const std::vector<Eigen::Vector3d>& truth) {
  double e = 0.0;
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    const LidarPoint& p = c.points[i];
    const Eigen::Vector3d w = world_T_lidar_ref * Eigen::Vector3d(p.x_m, p.y_m, p.z_m);
    e = std::max(e, (w - truth[i]).norm());
  }
  return e;
}

TEST(LidarDeskew, CompensatesTurningVehicleWithLeverArm) {
  testing::StreetScene scene;
  scene.boxes.emplace_back(Eigen::Vector3d(12, -8, 0), Eigen::Vector3d(23, -5.5, 4.4));
  testing::MountedTrajectory traj;
  traj.body.p0_m = Eigen::Vector3d(0, 0, 1.0);
  traj.body.v_m_s = Eigen::Vector3d(12.0, 1.0, 0.0);
  traj.body.yaw_rate_rad_s = 40 * kDeg;
  // UrbanNav-like mount: LiDAR turned 90 deg in yaw, 0.9 m above and 0.4 m ahead of the body.
  traj.body_T_lidar.linear() =
      Eigen::AngleAxisd(90 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  traj.body_T_lidar.translation() = Eigen::Vector3d(0.4, 0.0, 0.9);

  const std::int64_t t0 = 1'000'000'000;
  const auto scan = testing::cast_scan(scene, traj, t0);
  ASSERT_GT(scan.cloud.points.size(), 30000U);
  const auto att = testing::attitude_samples(traj.body, t0, t0 + 100'000'000);

  DeskewMotion m;
  m.attitude = att;
  m.body_T_lidar = traj.body_T_lidar;
  m.velocity_enu_m_s = traj.body.v_m_s;
  m.t_ref_ns = t0 + scan.cloud.points.back().dt_ns;
  PointCloud out;
  const DeskewStats st = deskew_scan(scan.cloud, m, DeskewOptions{}, &out);
  ASSERT_EQ(out.points.size(), scan.cloud.points.size());
  EXPECT_EQ(st.extrapolated, 0U);
  EXPECT_LT(st.pose_evaluations, scan.cloud.points.size() / 16);
  const Eigen::Isometry3d ref = traj.pose(static_cast<double>(m.t_ref_ns) * 1e-9);
  // Without deskew the scan smears by up to ~1.2 m of travel and 4 deg of turn.
  EXPECT_GT(max_error_m(scan.cloud, ref, scan.world), 1.0);
  // With it, what remains is float rounding and the 50 us pose step (40 deg/s * 50 us at 100 m).
  EXPECT_LT(max_error_m(out, ref, scan.world), 0.01);
  for (std::size_t i = 0; i < out.points.size(); i += 997) {
    EXPECT_EQ(out.points[i].ring, scan.cloud.points[i].ring);
    EXPECT_EQ(out.points[i].dt_ns, scan.cloud.points[i].dt_ns);
  }
}

TEST(LidarDeskew, FlagsPointsBeyondTheAttitudeSamples) {
  testing::StreetScene scene;
  testing::Trajectory traj;
  const auto scan = testing::cast_scan(scene, traj, 0, 360);
  // Samples end 40 ms into the 100 ms scan: points after 60 ms are > 20 ms past the last one.
  std::vector<AttitudeSample> att = {{-10'000'000, Eigen::Quaterniond::Identity()},
                                     {40'000'000, Eigen::Quaterniond::Identity()}};
  DeskewMotion m;
  m.attitude = att;
  m.t_ref_ns = 99'000'000;
  PointCloud out;
  const DeskewStats st = deskew_scan(scan.cloud, m, DeskewOptions{}, &out);
  std::size_t expected = 0;
  for (const LidarPoint& p : scan.cloud.points) expected += p.dt_ns > 60'000'000 ? 1 : 0;
  EXPECT_GT(expected, 0U);
  EXPECT_NEAR(static_cast<double>(st.extrapolated), static_cast<double>(expected),
              scan.cloud.points.size() / 360.0 * 2);  // the 50 us pose step rounds at the edge
}

}  // namespace
}  // namespace canyon
