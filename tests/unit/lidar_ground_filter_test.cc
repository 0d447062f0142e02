// Ground removal on ray-cast streets: counts of road and facade/box returns against the truth.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/lidar/ground_filter.h"
#include "tools/sim/lidar_street_scene.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Counts {
  std::size_t ground = 0, ground_removed = 0;
  std::size_t above = 0, above_kept = 0;  // obstacle returns higher than the slope band
  std::size_t low = 0, low_kept = 0;      // obstacle returns within 0.5 m of the road
};

Counts count(const testing::SyntheticScan& scan, const GroundSplit& split, double grade) {
  Counts c;
  for (std::size_t i = 0; i < scan.labels.size(); ++i) {
    const bool g = split.is_ground[i] != 0;
    if (scan.labels[i] == testing::Surface::kGround) {
      ++c.ground;
      c.ground_removed += g ? 1 : 0;
      continue;
    }
    const double h = scan.world[i].z() - grade * scan.world[i].x();
    if (h > 0.5) {
      ++c.above;
      c.above_kept += g ? 0 : 1;
    } else {
      ++c.low;
      c.low_kept += g ? 0 : 1;
    }
  }
  return c;
}

void check(const testing::StreetScene& scene, const testing::Trajectory& traj,
           const Eigen::Matrix3d& r_level, double lidar_height_m) {
  const auto scan = testing::cast_scan(scene, traj, 0, 1800, 100'000'000, 0.02);
  GroundFilter f;
  GroundSplit split;
  f.split(scan.cloud, r_level, &split);
  const Counts c = count(scan, split, scene.ground_grade);
  ASSERT_GT(c.ground, 10000U);
  ASSERT_GT(c.above, 10000U);
  // Facade/box returns above the slope band stay (all but range-noise strays), the road goes.
  EXPECT_GE(static_cast<double>(c.above_kept), 0.999 * c.above);
  EXPECT_GT(static_cast<double>(c.ground_removed), 0.995 * c.ground);
  // The feet of walls and the bus (within 0.5 m of the road) are where road and obstacle meet;
  // most of them stay obstacles.
  EXPECT_GT(static_cast<double>(c.low_kept), 0.5 * c.low);
  EXPECT_EQ(split.ground.size() + split.obstacles.size(), scan.cloud.points.size());
  ASSERT_TRUE(split.plane.valid);
  // Height of the LiDAR above the road plane, measured perpendicular to the road.
  const double perpendicular =
      lidar_height_m / std::sqrt(1.0 + scene.ground_grade * scene.ground_grade);
  EXPECT_NEAR(split.plane.offset_m, perpendicular, 0.03);
  // The plane normal (LiDAR frame) rotated to the world is the road's normal.
  const Eigen::Vector3d n_w = traj.pose(0.0).linear() * split.plane.normal_lidar;
  const Eigen::Vector3d n_true = Eigen::Vector3d(-scene.ground_grade, 0, 1).normalized();
  EXPECT_LT(std::acos(std::min(1.0, n_w.dot(n_true))), 0.3 * kDeg);
}

testing::StreetScene street() {
  testing::StreetScene s;
  s.boxes.emplace_back(Eigen::Vector3d(8, -8, 0), Eigen::Vector3d(19, -5.5, 4.4));  // a bus
  s.boxes.emplace_back(Eigen::Vector3d(-9, 4, 0), Eigen::Vector3d(-5, 6, 1.5));     // a car
  return s;
}

TEST(LidarGroundFilter, LevelSensorFlatStreet) {
  testing::Trajectory traj;
  check(street(), traj, Eigen::Matrix3d::Identity(), 1.9);
}

TEST(LidarGroundFilter, PitchedSensorIsLevelledWithTheAhrs) {
  testing::Trajectory traj;
  traj.pitch_rad = 6 * kDeg;
  traj.yaw0_rad = 30 * kDeg;
  check(street(), traj, traj.pose(0.0).linear(), 1.9);
}

TEST(LidarGroundFilter, GradedRoad) {
  testing::StreetScene s = street();
  s.ground_grade = 0.06;  // 6 %: a steep Hong Kong street
  testing::Trajectory traj;
  traj.pitch_rad = std::atan(0.06);  // the car follows the road
  check(s, traj, traj.pose(0.0).linear(), 1.9);
}

TEST(LidarGroundFilter, NoRoadMeansNoGround) {
  testing::StreetScene s = street();
  s.ground = false;
  s.facade_bottom_m = -1000.0;  // a canyon with no floor in sight
  testing::Trajectory traj;
  const auto scan = testing::cast_scan(s, traj, 0, 900);
  GroundFilter f;
  GroundSplit split;
  f.split(scan.cloud, Eigen::Matrix3d::Identity(), &split);
  // Box tops are horizontal but few and far apart; walls are vertical: no road plane at all
  // would be best, and whatever plane is found must not swallow the walls.
  std::size_t wall_as_ground = 0;
  for (std::size_t i = 0; i < scan.labels.size(); ++i) {
    if (scan.labels[i] == testing::Surface::kFacade && split.is_ground[i]) ++wall_as_ground;
  }
  EXPECT_LT(wall_as_ground, scan.labels.size() / 100);
}

TEST(LidarGroundFilter, OptionsTable) {
  GroundFilterOptions o;
  std::string err;
  EXPECT_TRUE(o.is_valid(&err)) << err;
  o.slope_band_m = 0.1;  // below ground_height_m
  EXPECT_FALSE(o.is_valid(&err));
  o = GroundFilterOptions{};
  o.ransac_iterations = 0;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_EQ(err.rfind("ransac_iterations:", 0), 0U);
}

}  // namespace
}  // namespace canyon
