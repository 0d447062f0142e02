// Point-to-plane ICP: known offsets between ray-cast street scans, corridor degeneracy, and the
// real UrbanNav HDL-32E scan registered against itself moved by a known transform.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/lidar/icp.h"
#include "core/lidar/pcd.h"
#include "core/lidar/voxel_filter.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/sim/lidar_street_scene.h"

namespace canyon {
namespace {

using testing::StreetScene;
using testing::Trajectory;

constexpr double kDeg = std::numbers::pi / 180.0;

Eigen::Isometry3d pose(double x, double y, double z, double yaw_deg, double pitch_deg = 0.0,
                       double roll_deg = 0.0) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.linear() = (Eigen::AngleAxisd(yaw_deg * kDeg, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(pitch_deg * kDeg, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll_deg * kDeg, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  p.translation() = Eigen::Vector3d(x, y, z);
  return p;
}

double rotation_error_deg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() / kDeg;
}

std::vector<Eigen::Vector3f> downsample(const std::vector<Eigen::Vector3f>& in, double voxel_m) {
  VoxelFilter f(VoxelFilterOptions{.voxel_m = voxel_m, .min_range_m = 0.0, .max_range_m = 1e5});
  std::vector<Eigen::Vector3f> out;
  f.filter(in, &out);
  return out;
}

// Scan taken from a static sensor at `p` (no motion during the scan).
testing::SyntheticScan scan_at(const StreetScene& scene, const Eigen::Isometry3d& p,
                               std::uint32_t seed) {
  Trajectory traj;
  traj.p0_m = p.translation();
  traj.yaw0_rad = std::atan2(p.linear()(1, 0), p.linear()(0, 0));
  return testing::cast_scan(scene, traj, 0, 1800, 100'000'000, 0.01, 100.0, seed);
}

std::vector<Eigen::Vector3f> to_world(const PointCloud& c, const Eigen::Isometry3d& p) {
  std::vector<Eigen::Vector3f> out;
  for (const LidarPoint& q : c.points) {
    out.push_back((p * Eigen::Vector3d(q.x_m, q.y_m, q.z_m)).cast<float>());
  }
  return out;
}

StreetScene street_with_buses() {
  StreetScene s;
  s.boxes.emplace_back(Eigen::Vector3d(12.0, -8.0, 0.0), Eigen::Vector3d(23.0, -5.5, 4.4));
  s.boxes.emplace_back(Eigen::Vector3d(-18.0, 4.0, 0.0), Eigen::Vector3d(-15.0, 7.0, 2.5));
  return s;
}

TEST(LidarIcp, RecoversKnownOffsetBetweenStreetScans) {
  const StreetScene scene = street_with_buses();
  const Eigen::Isometry3d pose_a = pose(0, 0, 1.9, 0);
  const Eigen::Isometry3d pose_b = pose(1.2, 0.3, 1.9, 3.0);
  const auto a = scan_at(scene, pose_a, 1);
  const auto b = scan_at(scene, pose_b, 2);  // other noise draws: no point is reused

  IcpTarget target;
  target.build(downsample(to_world(a.cloud, pose_a), 0.3));
  const auto source = downsample(testing::xyz(b.cloud), 0.3);

  // AHRS: true tilt, yaw 1 deg off; motion model 0.5 m short along the street, 0.3 m lateral.
  IcpPrior prior;
  prior.world_T_sensor = pose(0.7, 0.0, 1.9, 4.0);
  prior.has_attitude = true;
  IcpSolver solver;
  const IcpResult r = solver.align(source, &target, prior);

  EXPECT_EQ(r.status, IcpStatus::kConverged)
      << r.translation_eigen << " support " << r.weakest_axis_support;
  EXPECT_LT((r.world_T_sensor.translation() - pose_b.translation()).norm(), 0.05);
  EXPECT_LT(rotation_error_deg(r.world_T_sensor, pose_b), 0.2);
  EXPECT_GT(r.inlier_ratio, 0.7);
  EXPECT_LT(r.rmse_m, 0.05);
  EXPECT_EQ(r.degenerate_translation_dims, 0);
  EXPECT_GE(r.weakest_axis_support, IcpOptions{}.min_translation_support);
}

TEST(LidarIcp, FlagsCorridorDegeneracyAndKeepsPredictionAlongStreet) {
  // Two parallel walls and the road, nothing across the street: motion along x is unobservable.
  StreetScene scene;
  scene.half_width_m = 5.0;
  const Eigen::Isometry3d pose_a = pose(0, 0, 1.9, 0);
  const Eigen::Isometry3d pose_b = pose(1.0, 0.2, 1.9, 1.0);
  const auto a = scan_at(scene, pose_a, 3);
  const auto b = scan_at(scene, pose_b, 4);
  IcpTarget target;
  target.build(downsample(to_world(a.cloud, pose_a), 0.3));
  const auto source = downsample(testing::xyz(b.cloud), 0.3);

  IcpPrior prior;
  prior.world_T_sensor = pose(0.5, 0.0, 1.9, 1.0);  // motion model: 0.5 m along, 0.2 m lateral off
  prior.has_attitude = true;
  IcpSolver solver;
  const IcpResult r = solver.align(source, &target, prior);

  EXPECT_EQ(r.status, IcpStatus::kDegenerate);
  EXPECT_EQ(r.degenerate_translation_dims, 1);
  EXPECT_GT(std::abs(r.weakest_translation_axis.x()), 0.95);
  EXPECT_LT(r.translation_eigen, 1e-3);
  EXPECT_LT(r.weakest_axis_support, IcpOptions{}.min_translation_support);
  // The observable directions are registered; the unobservable one is the prediction's.
  EXPECT_NEAR(r.world_T_sensor.translation().y(), 0.2, 0.05);
  EXPECT_NEAR(r.world_T_sensor.translation().z(), 1.9, 0.05);
  EXPECT_NEAR(r.world_T_sensor.translation().x(), 0.5, 0.01);
}

TEST(LidarIcp, RejectsWhenNothingMatches) {
  StreetScene scene = street_with_buses();
  const auto a = scan_at(scene, pose(0, 0, 1.9, 0), 5);
  IcpTarget target;
  target.build(downsample(to_world(a.cloud, pose(0, 0, 1.9, 0)), 0.3));
  const auto source = downsample(testing::xyz(a.cloud), 0.3);
  IcpPrior prior;
  prior.world_T_sensor = pose(500.0, 0, 1.9, 0);  // far outside the map
  IcpSolver solver;
  const IcpResult r = solver.align(source, &target, prior);
  EXPECT_EQ(r.status, IcpStatus::kRejected);
  EXPECT_TRUE(r.world_T_sensor.isApprox(prior.world_T_sensor));
}

TEST(LidarIcp, UrbanNavScanAgainstItselfMovedByKnownTransform) {
  CANYON_REQUIRE_SHARED("urbannav_lidar_frame/2.pcd.gz");
  const auto bytes = read_file(testing::shared_data("urbannav_lidar_frame/2.pcd.gz"));
  ASSERT_TRUE(bytes.ok()) << bytes.error().message;
  const auto cloud = parse_pcd(*bytes);
  ASSERT_TRUE(cloud.ok()) << cloud.error().message;
  const std::vector<Eigen::Vector3f> pts = testing::xyz(*cloud);
  ASSERT_GT(pts.size(), 20000U);

  // world_T_b is the truth; the source is the scan seen from b, downsampled on its own grid, so
  // source and target points are different centroids of the same returns.
  const Eigen::Isometry3d world_T_b = pose(0.6, -0.4, 0.1, 2.5, -0.2, 0.3);
  std::vector<Eigen::Vector3f> moved;
  for (const auto& p : pts) moved.push_back((world_T_b.inverse() * p.cast<double>()).cast<float>());
  IcpTarget target;
  target.build(downsample(pts, 0.3));
  const auto source = downsample(moved, 0.3);

  IcpPrior prior;  // identity, no attitude prior: registration alone
  IcpSolver solver;
  const IcpResult r = solver.align(source, &target, prior);
  EXPECT_NE(r.status, IcpStatus::kRejected);
  EXPECT_LT((r.world_T_sensor.translation() - world_T_b.translation()).norm(), 0.05);
  EXPECT_LT(rotation_error_deg(r.world_T_sensor, world_T_b), 0.2);
  EXPECT_GT(r.inlier_ratio, 0.4);
}

TEST(LidarIcp, ParameterTableRejectsOutOfRange) {
  IcpOptions o;
  std::string err;
  EXPECT_TRUE(o.is_valid(&err)) << err;
  o.max_correspondence_m = -1.0;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_NE(err.find("max_correspondence_m"), std::string::npos);
  o = IcpOptions{};
  o.max_iterations = 2.5;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_NE(err.find("whole"), std::string::npos);
}

}  // namespace
}  // namespace canyon
