// Point-to-plane ICP: known offsets between ray-cast street scans, corridor degeneracy, and the
// real UrbanNav HDL-32E scan registered against itself moved by a known transform.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <numeric>
#include <random>
#include <vector>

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

// IcpTarget's searches (a hash grid of 1 m cells) against brute force: three planes, one of
// them sparse (2.5 m spacing: the 6 nearest lie several cells away) and far above with a few
// points over it, through negative coordinates, queries anywhere and reaches shorter and longer
// than a cell. The nearest target point (ties to the lower index) decides the answer: beyond the
// reach none; when its 6 nearest lie on one plane, that plane; when they straddle two, not planar.
TEST(LidarIcp, TargetSearchesAreExact) {
  struct Plane {
    Eigen::Vector3d n;
    double d;  // n . x = d
  };
  const std::array<Plane, 4> planes{{{Eigen::Vector3d::UnitZ(), 0.37},
                                     {Eigen::Vector3d(1.0, 0.2, 0.0).normalized(), 3.1},
                                     {Eigen::Vector3d::UnitZ(), 40.0},
                                     {Eigen::Vector3d::UnitZ(), 41.2}}};
  std::vector<Eigen::Vector3f> pts;
  std::vector<int> plane_of;
  // Planes 0 and 1 do not meet: the nearest points across them are over a metre apart, so six
  // nearest with one of the other plane among them are not a plane.
  for (double u = -6.0; u <= 6.0; u += 0.9) {
    for (double v = -6.0; v <= 6.0; v += 0.9) {
      if (u < 1.5) {
        pts.emplace_back(u, v, 0.37);
        plane_of.push_back(0);
      }
      const double z = 5.0 + 0.5 * v;  // 2 .. 8 m
      pts.emplace_back(3.1 * std::hypot(1.0, 0.2) - 0.2 * u, u, z);
      plane_of.push_back(1);
    }
  }
  for (double u = -10.0; u <= 10.0; u += 2.5) {
    for (double v = -10.0; v <= 10.0; v += 2.5) {
      pts.emplace_back(u, v, 40.0);
      plane_of.push_back(2);
    }
  }
  // Four points 1.2 m above the sparse plane: near them the six nearest straddle the two.
  for (const float x : {-3.2F, -1.9F}) {
    for (const float y : {6.1F, 7.4F}) {
      pts.emplace_back(x, y, 41.2F);
      plane_of.push_back(3);
    }
  }
  IcpTarget target;
  target.build(pts);
  IcpOptions o;
  o.knn = 6;
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::size_t> pick(0, 0);
  std::uniform_real_distribution<float> around(-1.6F, 1.6F);
  const std::array<double, 3> reaches{0.5, 1.0, 2.7};
  int matched = 0, beyond = 0, straddling = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    // Near a target point, closer or farther than the reach, often in another cell.
    const std::size_t seed_point = pick(rng, decltype(pick)::param_type(0, pts.size() - 1));
    const Eigen::Vector3f q =
        pts[seed_point] +
        (trial % 5 == 0 ? 2.0F : 1.0F) * Eigen::Vector3f(around(rng), around(rng), around(rng));
    o.max_correspondence_m = reaches[trial % 3];
    // Brute force: the nearest (lower index on ties), then its 6 nearest.
    std::size_t nn = 0;
    for (std::size_t i = 1; i < pts.size(); ++i) {
      if ((pts[i] - q).squaredNorm() < (pts[nn] - q).squaredNorm()) nn = i;
    }
    std::vector<std::size_t> order(pts.size());
    std::iota(order.begin(), order.end(), 0);
    std::partial_sort(order.begin(), order.begin() + 6, order.end(),
                      [&](std::size_t a, std::size_t b) {
                        const float da = (pts[a] - pts[nn]).squaredNorm();
                        const float db = (pts[b] - pts[nn]).squaredNorm();
                        return da < db || (da == db && a < b);
                      });
    bool one_plane = true;
    for (int j = 0; j < 6; ++j) one_plane = one_plane && plane_of[order[j]] == plane_of[nn];
    Eigen::Vector3d normal;
    double offset = 0.0;
    const bool got = target.match(q, o, &normal, &offset);
    if ((pts[nn] - q).norm() > o.max_correspondence_m) {
      EXPECT_FALSE(got) << "trial " << trial;
      ++beyond;
    } else if (!one_plane) {
      EXPECT_FALSE(got) << "trial " << trial;
      ++straddling;
    } else {
      ASSERT_TRUE(got) << "trial " << trial;
      const Plane& pl = planes[plane_of[nn]];
      const double sign = normal.dot(pl.n) > 0 ? 1.0 : -1.0;
      EXPECT_NEAR((sign * normal - pl.n).norm(), 0.0, 1e-4) << "trial " << trial;
      EXPECT_NEAR(-sign * offset, pl.d, 1e-3) << "trial " << trial;
      ++matched;
    }
  }
  std::printf("[ target search ] %d matched, %d beyond the reach, %d straddling two planes\n",
              matched, beyond, straddling);
  EXPECT_GT(matched, 300);
  EXPECT_GT(beyond, 300);
  EXPECT_GT(straddling, 20);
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
  moved.reserve(pts.size());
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
