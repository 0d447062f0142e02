// Sliding-window map: count_within against brute force, exact eviction, radius pruning.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "core/lidar/sliding_window_map.h"

namespace canyon {
namespace {

struct TestScan {
  std::vector<Eigen::Vector3f> obstacles;  // LiDAR frame
  std::vector<Eigen::Vector3f> ground;
  Eigen::Isometry3d world_T_lidar = Eigen::Isometry3d::Identity();
};

// Points on two facades and a box, plus scattered clutter, seen from a pose along a street.
TestScan make_scan(int k, std::mt19937* rng) {
  TestScan s;
  s.world_T_lidar.linear() =
      Eigen::AngleAxisd(0.02 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  s.world_T_lidar.translation() = Eigen::Vector3d(1.5 * k, 0.1 * k, 1.9);
  std::uniform_real_distribution<float> u(-1.0F, 1.0F);
  const Eigen::Isometry3d lidar_T_world = s.world_T_lidar.inverse();
  for (int i = 0; i < 4000; ++i) {
    Eigen::Vector3d w;
    switch (i % 4) {
      case 0:
        w = Eigen::Vector3d(1.5 * k + 40.0 * u(*rng), 11.0, 10.0 + 10.0 * u(*rng));
        break;
      case 1:
        w = Eigen::Vector3d(1.5 * k + 40.0 * u(*rng), -11.0, 10.0 + 10.0 * u(*rng));
        break;
      case 2:
        w = Eigen::Vector3d(15.0 + 2.0 * u(*rng), -6.0 + u(*rng), 2.0 + 2.0 * u(*rng));
        break;
      default:
        w = Eigen::Vector3d(30.0 * u(*rng), 10.0 * u(*rng), 5.0 + 5.0 * u(*rng));
        break;
    }
    s.obstacles.push_back((lidar_T_world * w).cast<float>());
  }
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d w(1.5 * k + 30.0 * u(*rng), 10.0 * u(*rng), 0.0);
    s.ground.push_back((lidar_T_world * w).cast<float>());
  }
  return s;
}

// The scan's points in the world frame as the map must hold them: within the sliding radius
// (horizontally) of the scan's own centre and of the newest centre.
std::vector<Eigen::Vector3d> expected_points(const std::vector<TestScan>& scans, std::size_t first,
                                             double radius_m) {
  const Eigen::Vector3d newest = scans.back().world_T_lidar.translation();
  std::vector<Eigen::Vector3d> out;
  for (std::size_t k = first; k < scans.size(); ++k) {
    const Eigen::Vector3d c = scans[k].world_T_lidar.translation();
    for (const auto& p : scans[k].obstacles) {
      const Eigen::Vector3d w = scans[k].world_T_lidar * p.cast<double>();
      if (std::hypot(w.x() - c.x(), w.y() - c.y()) > radius_m) continue;
      if (std::hypot(w.x() - newest.x(), w.y() - newest.y()) > radius_m) continue;
      out.push_back(w);
    }
  }
  return out;
}

// Same multiset of points up to float rounding: every expected point pairs with a distinct map
// point within 1e-4 m (sorted by x, searched in a 1e-4 m window).
void expect_same_points(const std::vector<Eigen::Vector3d>& want,
                        const std::vector<Eigen::Vector3f>& got_f) {
  ASSERT_EQ(want.size(), got_f.size());
  std::vector<Eigen::Vector3d> got;
  for (const auto& p : got_f) got.push_back(p.cast<double>());
  std::sort(got.begin(), got.end(), [](const auto& a, const auto& b) { return a.x() < b.x(); });
  std::vector<bool> used(got.size(), false);
  for (std::size_t i = 0; i < want.size(); ++i) {
    const Eigen::Vector3d& w = want[i];
    auto it = std::lower_bound(got.begin(), got.end(), w.x() - 1e-4,
                               [](const Eigen::Vector3d& a, double x) { return a.x() < x; });
    bool found = false;
    for (; it != got.end() && it->x() <= w.x() + 1e-4; ++it) {
      const auto j = static_cast<std::size_t>(it - got.begin());
      if (!used[j] && (*it - w).norm() < 1e-4) {
        used[j] = true;
        found = true;
        break;
      }
    }
    ASSERT_TRUE(found) << "expected point " << i << " (" << w.transpose() << ") not in the map";
  }
}

TEST(LidarSwm, EvictionKeepsExactlyTheLastNswScans) {
  SlidingWindowMapOptions o;
  o.window_scans = 4;
  SlidingWindowMap map(o);
  std::mt19937 rng(7);
  std::vector<TestScan> scans;
  for (int k = 0; k < 11; ++k) {
    scans.push_back(make_scan(k, &rng));
    const SwmInsertStats st =
        map.insert(scans.back().obstacles, scans.back().ground, scans.back().world_T_lidar);
    EXPECT_EQ(st.inserted, scans.back().obstacles.size());
    EXPECT_EQ(st.evicted, k >= 4 ? scans[k - 4].obstacles.size() : 0U) << k;
    const std::size_t first = k >= 3 ? static_cast<std::size_t>(k - 3) : 0U;
    EXPECT_EQ(map.scans(), std::min<std::size_t>(k + 1, 4));
    std::vector<Eigen::Vector3f> got;
    map.copy_points(&got);
    expect_same_points(expected_points(scans, first, o.sliding_radius_m), got);
    EXPECT_EQ(map.size(), got.size());
    EXPECT_TRUE(map.origin_world().isApprox(scans.back().world_T_lidar.translation()));
  }
  map.clear();
  EXPECT_EQ(map.size(), 0U);
  EXPECT_EQ(map.cells(), 0U);
  EXPECT_EQ(map.count_within(Eigen::Vector3d::Zero(), 100.0, 1 << 30), 0);
}

TEST(LidarSwm, ReplaceNewestKeepsTheKeyframesAndTheLiveScan) {
  // Keyframe policy: scans 0, 3, 6 open slots, the others replace the newest slot. The window
  // (3 slots) must then hold the last two keyframes' final scans and the live scan.
  SlidingWindowMapOptions o;
  o.window_scans = 3;
  SlidingWindowMap map(o);
  std::mt19937 rng(5);
  std::vector<TestScan> scans;
  std::vector<int> slot_scan;  // per open slot, the scan it holds now
  for (int k = 0; k < 10; ++k) {
    scans.push_back(make_scan(k, &rng));
    const bool replace = k % 3 != 0;
    const SwmInsertStats st = map.insert(scans.back().obstacles, scans.back().ground,
                                         scans.back().world_T_lidar, replace);
    if (replace) {
      EXPECT_EQ(st.evicted, scans[static_cast<std::size_t>(slot_scan.back())].obstacles.size());
      slot_scan.back() = k;
    } else {
      const std::size_t evicted =
          slot_scan.size() >= 3
              ? scans[static_cast<std::size_t>(slot_scan[slot_scan.size() - 3])].obstacles.size()
              : 0U;
      EXPECT_EQ(st.evicted, evicted) << k;
      slot_scan.push_back(k);
    }
    EXPECT_EQ(map.scans(), std::min<std::size_t>(slot_scan.size(), 3));
    const Eigen::Vector3d newest = scans.back().world_T_lidar.translation();
    std::vector<Eigen::Vector3d> want;
    for (std::size_t i = slot_scan.size() > 3 ? slot_scan.size() - 3 : 0; i < slot_scan.size();
         ++i) {
      const TestScan& sc = scans[static_cast<std::size_t>(slot_scan[i])];
      const Eigen::Vector3d c = sc.world_T_lidar.translation();
      for (const auto& pl : sc.obstacles) {
        const Eigen::Vector3d w = sc.world_T_lidar * pl.cast<double>();
        if (std::hypot(w.x() - c.x(), w.y() - c.y()) > o.sliding_radius_m) continue;
        if (std::hypot(w.x() - newest.x(), w.y() - newest.y()) > o.sliding_radius_m) continue;
        want.push_back(w);
      }
    }
    std::vector<Eigen::Vector3f> got;
    map.copy_points(&got);
    expect_same_points(want, got);
    EXPECT_TRUE(map.origin_world().isApprox(scans.back().world_T_lidar.translation()));
  }
}

TEST(LidarSwm, CountWithinMatchesBruteForce) {
  SlidingWindowMapOptions o;
  o.window_scans = 5;
  SlidingWindowMap map(o);
  std::mt19937 rng(11);
  std::vector<TestScan> scans;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> ur(0.05, 3.5);
  int nonzero = 0;
  for (int k = 0; k < 9; ++k) {
    scans.push_back(make_scan(k, &rng));
    map.insert(scans.back().obstacles, scans.back().ground, scans.back().world_T_lidar);
    const auto truth = expected_points(scans, k >= 4 ? k - 4 : 0, o.sliding_radius_m);
    const Eigen::Vector3d origin = scans.back().world_T_lidar.translation();
    for (int q = 0; q < 300; ++q) {
      // Queries near the facades, the box and in free space; ENU offsets from the newest centre.
      Eigen::Vector3d p_w;
      if (q % 3 == 0) {
        p_w = truth[static_cast<std::size_t>(q * 37) % truth.size()] +
              Eigen::Vector3d(u(rng), u(rng), u(rng));
      } else {
        p_w = origin + Eigen::Vector3d(25.0 * u(rng), 12.0 * u(rng), 10.0 + 10.0 * u(rng));
      }
      const double r = ur(rng);
      int brute = 0;
      for (const auto& t : truth) brute += (t - p_w).norm() <= r ? 1 : 0;
      const Eigen::Vector3d rel = p_w - origin;
      ASSERT_EQ(map.count_within(rel, r, 1 << 30), brute) << "scan " << k << " query " << q;
      ASSERT_EQ(map.count_within(rel, r, 3), std::min(brute, 3));
      nonzero += brute > 0 ? 1 : 0;
    }
  }
  EXPECT_GT(nonzero, 500);  // the comparison is not all zeros
}

TEST(LidarSwm, DropsPointsBeyondTheSlidingRadius) {
  SlidingWindowMapOptions o;
  o.window_scans = 3;
  o.sliding_radius_m = 50.0;
  SlidingWindowMap map(o);
  // Scan 0 at the origin: one point 45 m behind (kept), one 60 m ahead (dropped at insertion).
  TestScan a;
  a.obstacles = {Eigen::Vector3f(-45.0F, 0.0F, 5.0F), Eigen::Vector3f(60.0F, 0.0F, 5.0F),
                 Eigen::Vector3f(10.0F, 3.0F, 5.0F)};
  SwmInsertStats st = map.insert(a.obstacles, {}, a.world_T_lidar);
  EXPECT_EQ(st.inserted, 2U);
  EXPECT_EQ(st.beyond_radius, 1U);
  // Scan 1, 20 m ahead: the point at x = -45 is now 65 m from the newest centre and goes.
  TestScan b;
  b.world_T_lidar.translation() = Eigen::Vector3d(20.0, 0.0, 0.0);
  b.obstacles = {Eigen::Vector3f(1.0F, 1.0F, 1.0F)};
  st = map.insert(b.obstacles, {}, b.world_T_lidar);
  EXPECT_EQ(st.pruned, 1U);
  EXPECT_EQ(map.size(), 2U);
  EXPECT_EQ(map.count_within(Eigen::Vector3d(-65.0, 0.0, 5.0), 1.0, 10), 0);
  EXPECT_EQ(map.count_within(Eigen::Vector3d(-10.0, 3.0, 5.0), 0.01, 10), 1);
  EXPECT_EQ(map.count_within(Eigen::Vector3d(1.0, 1.0, 1.0), 0.01, 10), 1);
}

TEST(LidarSwm, IcpTargetsAreVoxelCentroidsOfObstaclesAndGround) {
  SlidingWindowMapOptions o;
  o.icp_voxel_m = 1.0;
  SlidingWindowMap map(o);
  // Two obstacle points in voxel (2,0,1) and one ground point in voxel (0,0,-1).
  const std::vector<Eigen::Vector3f> obs = {Eigen::Vector3f(2.2F, 0.5F, 1.5F),
                                            Eigen::Vector3f(2.6F, 0.7F, 1.1F)};
  const std::vector<Eigen::Vector3f> gnd = {Eigen::Vector3f(0.5F, 0.5F, -0.5F)};
  map.insert(obs, gnd, Eigen::Isometry3d::Identity());
  std::vector<Eigen::Vector3f> t;
  map.icp_targets(&t);
  ASSERT_EQ(t.size(), 2U);
  std::sort(t.begin(), t.end(), [](const auto& a, const auto& b) { return a.x() < b.x(); });
  EXPECT_NEAR(t[0].z(), -0.5, 1e-6);
  EXPECT_NEAR(t[1].x(), 2.4, 1e-6);
  EXPECT_NEAR(t[1].y(), 0.6, 1e-6);
  EXPECT_NEAR(t[1].z(), 1.3, 1e-6);
  EXPECT_EQ(map.size(), 2U);  // ground is not occupancy
}

TEST(LidarSwm, OptionsTable) {
  SlidingWindowMapOptions o;
  std::string err;
  EXPECT_TRUE(o.is_valid(&err)) << err;
  o.window_scans = 0;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_EQ(err.rfind("window_scans:", 0), 0U) << err;
  o = SlidingWindowMapOptions{};
  o.window_scans = 1000;
  o.max_points_per_scan = 16777216;
  EXPECT_FALSE(o.is_valid(&err));
}

}  // namespace
}  // namespace canyon
