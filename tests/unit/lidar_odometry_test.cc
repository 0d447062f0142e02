// LiDAR front end end to end: extrinsics from UrbanNav's numbers, a ray-cast drive registered
// scan to map, the absolute ground constraint against injected vertical drift, the real scan.
#include "core/lidar/lidar_odometry.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>

#include "core/lidar/pcd.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/sim/lidar_street_scene.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// body_T_LiDAR from shared/data/urbannav_hk_20190428_tst/extrinsic.yaml, row-major as printed.
constexpr std::array<double, 16> kUrbanNavBodyTLidar = {
    2.67949e-08, -1, 0, 0, 1, 2.67949e-08, 0, 0, 0, 0, 1, -0.28, 0., 0., 0., 1};

TEST(LidarOdometry, ExtrinsicsFromUrbanNavMatrix) {
  const auto t = isometry_from_row_major(kUrbanNavBodyTLidar);
  ASSERT_TRUE(t.ok()) << t.error().message;
  // Hand derivation: the rotation block is a +90 deg yaw (cos = 2.7e-8 ~ 0, sin = 1), so the
  // LiDAR's x axis is the body's y axis; the LiDAR origin sits 0.28 m below the IMU origin.
  const Eigen::Vector3d p = *t * Eigen::Vector3d(10.0, 0.0, 0.0);
  EXPECT_NEAR(p.x(), 0.0, 1e-6);
  EXPECT_NEAR(p.y(), 10.0, 1e-9);
  EXPECT_NEAR(p.z(), -0.28, 1e-12);
  EXPECT_NEAR(t->linear().determinant(), 1.0, 1e-12);

  std::array<double, 16> bad = kUrbanNavBodyTLidar;
  bad[0] = 1.1;  // not a rotation
  EXPECT_FALSE(isometry_from_row_major(bad).ok());
  bad = kUrbanNavBodyTLidar;
  bad[15] = 2.0;
  EXPECT_FALSE(isometry_from_row_major(bad).ok());
  bad = kUrbanNavBodyTLidar;
  bad[0] = -2.67949e-08;
  bad[5] = -2.67949e-08;
  bad[10] = -1;  // a reflection (det -1) is no mounting
  EXPECT_FALSE(isometry_from_row_major(bad).ok());
  EXPECT_FALSE(isometry_from_row_major(std::span<const double>(bad.data(), 15)).ok());
}

testing::StreetScene busy_street() {
  testing::StreetScene s;
  // Parked vehicles every ~15 m on alternating sides: the along-street constraint.
  for (int k = -3; k < 12; ++k) {
    const double x = 15.0 * k;
    const double y = (k % 2 == 0) ? -8.0 : 5.5;
    s.boxes.emplace_back(Eigen::Vector3d(x, y, 0.0), Eigen::Vector3d(x + 4.5, y + 2.0, 1.6));
  }
  s.boxes.emplace_back(Eigen::Vector3d(40, -8, 0), Eigen::Vector3d(51, -5.5, 4.4));  // a bus
  // Shop-front columns, 0.8 m square, every 12 m along both facades (full height).
  for (int k = -4; k < 16; ++k) {
    const double x = 12.0 * k + 3.0;
    s.boxes.emplace_back(Eigen::Vector3d(x, -11.0, 0.0), Eigen::Vector3d(x + 0.8, -10.2, 35.0));
    s.boxes.emplace_back(Eigen::Vector3d(x + 6.0, 10.2, 0.0), Eigen::Vector3d(x + 6.8, 11.0, 35.0));
  }
  return s;
}

struct DriveResult {
  double max_xy_error_m = 0.0;
  double max_z_error_m = 0.0;
  double final_z_error_m = 0.0;
  int icp_accepted = 0;
  int ground_constrained = 0;
};

DriveResult drive(const testing::StreetScene& scene, const testing::MountedTrajectory& traj,
                  LidarOdometryOptions options, int scans, const Eigen::Vector3d& velocity_bias_m_s,
                  bool give_velocity) {
  LidarOdometry odo(options, traj.body_T_lidar);
  DriveResult out;
  const std::int64_t period = 100'000'000;
  const std::int64_t t_begin = 5'000'000'000;
  const auto att = testing::attitude_samples(traj.body, t_begin, t_begin + period * (scans + 1));
  Eigen::Vector3d p0 = Eigen::Vector3d::Zero();
  for (int k = 0; k < scans; ++k) {
    const std::int64_t t0 = t_begin + period * k;
    const auto scan = testing::cast_scan(scene, traj, t0, 1800, period, 0.01, 100.0, 100 + k);
    ScanInput in;
    in.cloud = &scan.cloud;
    in.attitude = att;
    if (give_velocity) in.velocity_enu_m_s = traj.body.v_m_s + velocity_bias_m_s;
    const ScanResult r = odo.process(in);
    const Eigen::Vector3d truth =
        traj.body.pose(static_cast<double>(r.t_ref_ns) * 1e-9).translation();
    if (k == 0) p0 = truth - r.world_T_body.translation();
    const Eigen::Vector3d err = r.world_T_body.translation() + p0 - truth;
    out.max_xy_error_m = std::max(out.max_xy_error_m, err.head<2>().norm());
    out.max_z_error_m = std::max(out.max_z_error_m, std::abs(err.z()));
    out.final_z_error_m = err.z();
    out.icp_accepted += (r.source == PoseSource::kIcp || r.source == PoseSource::kIcpDegenerate);
    out.ground_constrained += r.ground_constrained ? 1 : 0;
  }
  return out;
}

TEST(LidarOdometry, RegistersADriveThroughAStreet) {
  testing::MountedTrajectory traj;
  traj.body.p0_m = Eigen::Vector3d(0, 0, 1.6);
  traj.body.v_m_s = Eigen::Vector3d(8.0, 0.0, 0.0);
  traj.body.yaw_rate_rad_s = 2 * kDeg;
  traj.body_T_lidar = *isometry_from_row_major(kUrbanNavBodyTLidar);
  LidarOdometryOptions o;
  o.map.window_scans = 10;
  // With the fusion filter's velocity as the aid (exact here): 25 scans, 20 m of street.
  // (Without an aid the constant-velocity model starts from rest; see the along-street lag
  // noted in the odometry header.)
  const DriveResult r = drive(busy_street(), traj, o, 25, Eigen::Vector3d::Zero(), true);
  EXPECT_EQ(r.icp_accepted, 24);
  // Odometry drift budget: 1 % of the 20 m driven (measured: ~0.5 %, along the street, where
  // only the columns and parked cars constrain the registration).
  EXPECT_LT(r.max_xy_error_m, 0.01 * 20.0);
  EXPECT_LT(r.max_z_error_m, 0.03);
}

TEST(LidarOdometry, AbsoluteGroundHoldsHeightAgainstVerticalDrift) {
  // Motion-model-only odometry (registration off) with a 0.2 m/s vertical velocity bias: 1 m of
  // drift over 5 s unless the road fixes the height. The road climbs at 3 %.
  testing::StreetScene scene = busy_street();
  scene.ground_grade = 0.03;
  testing::MountedTrajectory traj;
  traj.body.p0_m = Eigen::Vector3d(0, 0, 1.6);
  traj.body.v_m_s = Eigen::Vector3d(8.0, 0.0, 0.24);
  traj.body.pitch_rad = -std::atan(0.03);  // nose up (y axis left: negative pitch lifts x)
  LidarOdometryOptions o;
  o.use_icp = 0;
  const Eigen::Vector3d bias(0.0, 0.0, 0.2);
  const DriveResult with = drive(scene, traj, o, 50, bias, true);
  EXPECT_EQ(with.ground_constrained, 50);
  EXPECT_LT(with.max_z_error_m, 0.03);
  o.use_ground_constraint = 0;
  const DriveResult without = drive(scene, traj, o, 50, bias, true);
  EXPECT_GT(without.final_z_error_m, 0.8);  // the drift the constraint removed
}

TEST(LidarOdometry, UrbanNavScanTwiceRegistersToIdentity) {
  CANYON_REQUIRE_SHARED("urbannav_lidar_frame/2.pcd.gz");
  const auto bytes = read_file(testing::shared_data("urbannav_lidar_frame/2.pcd.gz"));
  ASSERT_TRUE(bytes.ok()) << bytes.error().message;
  auto cloud = parse_pcd(*bytes);
  ASSERT_TRUE(cloud.ok()) << cloud.error().message;
  const Eigen::Isometry3d body_T_lidar = *isometry_from_row_major(kUrbanNavBodyTLidar);
  LidarOdometry odo(LidarOdometryOptions{}, body_T_lidar);
  const std::vector<AttitudeSample> att = {{0, Eigen::Quaterniond::Identity()}};
  ScanInput in;
  in.cloud = &*cloud;
  in.attitude = att;
  const ScanResult first = odo.process(in);
  EXPECT_EQ(first.source, PoseSource::kFirstScan);
  EXPECT_TRUE(first.ground.valid);
  EXPECT_GT(first.obstacle_points, 5000U);
  EXPECT_GT(first.ground_points, 100U);
  EXPECT_EQ(odo.map().size(), first.obstacle_points);
  cloud->t_start_mono_ns += 100'000'000;
  const ScanResult second = odo.process(in);
  EXPECT_EQ(second.source, PoseSource::kIcp);
  EXPECT_LT((second.world_T_lidar.translation() - first.world_T_lidar.translation()).norm(), 0.02);
  EXPECT_NEAR(second.ground_z_correction_m, 0.0, 0.02);
  // Same place: the keyframe policy (2 m spacing) replaces the live slot instead of opening one.
  EXPECT_EQ(odo.map().scans(), 1U);
  EXPECT_EQ(odo.map().size(), second.obstacle_points);
  LidarOdometryOptions every_scan;
  every_scan.keyframe_spacing_m = 0.0;
  LidarOdometry odo2(every_scan, body_T_lidar);
  cloud->t_start_mono_ns -= 100'000'000;
  odo2.process(in);
  cloud->t_start_mono_ns += 100'000'000;
  odo2.process(in);
  EXPECT_EQ(odo2.map().scans(), 2U);
}

TEST(LidarOdometry, OptionsTables) {
  LidarOdometryOptions o;
  std::string err;
  EXPECT_TRUE(o.is_valid(&err)) << err;
  o.use_icp = 0.5;
  EXPECT_FALSE(o.is_valid(&err));
  o = LidarOdometryOptions{};
  o.map.sliding_radius_m = -1;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_EQ(err.rfind("sliding_radius_m:", 0), 0U);
  for (const auto& s : lidar_odometry_params()) EXPECT_FALSE(s.doc.empty());
  for (const auto& s : sliding_window_map_params()) EXPECT_FALSE(s.doc.empty());
  for (const auto& s : icp_params()) EXPECT_NE(s.member, nullptr);
}

}  // namespace
}  // namespace canyon
