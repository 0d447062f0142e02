// Sliding-window map index (superblocks, dense superblock grid, ray candidates) against brute
// force on random maps, through eviction, replace_newest, clear() and the hash-table fallback.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <vector>

#include "core/lidar/sliding_window_map.h"
#include "core/nlos/detect.h"
#include "core/nlos/nlos_options.h"

namespace canyon {
namespace {

// A scan of walls, boxes and scatter around a pose moving along +x, in the LiDAR frame;
// coordinates straddle zero so negative cell/superblock indices are exercised.
std::vector<Eigen::Vector3f> make_scan(const Eigen::Isometry3d& world_T_lidar, std::mt19937* rng,
                                       double far_m = 0.0) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d c = world_T_lidar.translation();
  const Eigen::Isometry3d lidar_T_world = world_T_lidar.inverse();
  std::vector<Eigen::Vector3f> out;
  for (int i = 0; i < 3000; ++i) {
    Eigen::Vector3d w;
    switch (i % 5) {
      case 0:  // wall y = 9.5
        w = Eigen::Vector3d(c.x() + 30.0 * u(*rng), 9.5 + 0.02 * u(*rng), 8.0 + 8.0 * u(*rng));
        break;
      case 1:  // wall x = -17.3 (a cross street's end)
        w = Eigen::Vector3d(-17.3 + 0.02 * u(*rng), 10.0 * u(*rng), 6.0 + 6.0 * u(*rng));
        break;
      case 2:  // a box straddling a superblock boundary (x = 16, z = 0)
        w = Eigen::Vector3d(16.0 + 1.5 * u(*rng), -4.0 + u(*rng), 1.0 * u(*rng));
        break;
      case 3:  // a small dense cluster (a pole)
        w = Eigen::Vector3d(c.x() + 3.0 + 0.1 * u(*rng), -2.0 + 0.1 * u(*rng), 3.0 * u(*rng));
        break;
      default:  // scatter
        w = c + Eigen::Vector3d(25.0 * u(*rng), 12.0 * u(*rng), 6.0 * u(*rng));
        break;
    }
    out.push_back((lidar_T_world * w).cast<float>());
  }
  if (far_m > 0.0) {  // outliers far apart in all three axes
    for (int i = 0; i < 20; ++i) {
      const Eigen::Vector3d w =
          c + Eigen::Vector3d(far_m * u(*rng), far_m * u(*rng), far_m * u(*rng));
      out.push_back((lidar_T_world * w).cast<float>());
    }
  }
  return out;
}

Eigen::Isometry3d pose(int k) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(0.03 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  t.translation() = Eigen::Vector3d(1.7 * k - 20.0, 0.2 * k, 1.8);
  return t;
}

// Brute-force count in the query frame (offsets from the newest LiDAR centre).
int brute_count(const std::vector<Eigen::Vector3f>& world, const Eigen::Vector3d& origin,
                const Eigen::Vector3d& p_m, double r) {
  const Eigen::Vector3d c = p_m + origin;
  int n = 0;
  for (const auto& q : world) n += (q.cast<double>() - c).squaredNorm() <= r * r ? 1 : 0;
  return n;
}

struct IndexStats {
  long long samples = 0;     // search points examined
  long long candidates = 0;  // of which named by ray_candidates
  long long occupied = 0;    // with a point within the radius (brute force)
};

// Every search point with a point within the radius must be a candidate; count_within and
// maybe_occupied must agree with brute force.
void check_map(const SlidingWindowMap& map, std::mt19937* rng, IndexStats* st) {
  std::vector<Eigen::Vector3f> world;
  map.copy_points(&world);
  ASSERT_EQ(world.size(), map.size());
  const Eigen::Vector3d origin = map.origin_world();
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> ur(0.1, 5.0);
  std::uniform_real_distribution<double> ustep(0.3, 1.6);
  std::uniform_int_distribution<int> ufirst(0, 20), ucount(1, 64);
  for (int q = 0; q < 60; ++q) {
    // Counts: around map points, and anywhere (including far outside the map).
    Eigen::Vector3d p = Eigen::Vector3d(30.0 * u(*rng), 15.0 * u(*rng), 10.0 * u(*rng));
    if (q % 2 == 0 && !world.empty()) {
      p = world[static_cast<std::size_t>(q * 7919) % world.size()].cast<double>() - origin +
          Eigen::Vector3d(u(*rng), u(*rng), u(*rng));
    }
    const double r = ur(*rng);
    const int brute = brute_count(world, origin, p, r);
    ASSERT_EQ(map.count_within(p, r, 1 << 30), brute) << "query " << q;
    ASSERT_EQ(map.count_within(p, r, 4), std::min(brute, 4));
    if (brute > 0) {
      ASSERT_TRUE(map.maybe_occupied(p, r));
    }
  }
  for (int q = 0; q < 40; ++q) {
    const Eigen::Vector3d o(5.0 * u(*rng), 5.0 * u(*rng), 2.0 * u(*rng));
    Eigen::Vector3d d(u(*rng), u(*rng), 0.6 * u(*rng));
    if (q % 8 == 0) d = Eigen::Vector3d(1.0, 0.0, 0.0);  // axis-parallel: zero components
    if (q % 8 == 1) d = Eigen::Vector3d(0.0, -1.0, 0.0);
    d.normalize();
    const double step = ustep(*rng), r = ur(*rng);
    const int k_first = ufirst(*rng), count = ucount(*rng);
    std::uint64_t mask = 0;
    ASSERT_TRUE(map.ray_candidates(o, d, step, k_first, count, r, &mask));
    if (count < 64) {
      ASSERT_EQ(mask >> count, 0U) << "bits beyond the window";
    }
    for (int i = 0; i < count; ++i) {
      const int k = k_first + i;
      const Eigen::Vector3d x = o + (k * step) * d;
      const bool named = ((mask >> i) & 1U) != 0;
      const int n = brute_count(world, origin, x, r);
      if (n > 0) {
        ASSERT_TRUE(named) << "ray " << q << " point " << k << ": " << n << " points within " << r
                           << " m but not a candidate";
      }
      ++st->samples;
      st->candidates += named ? 1 : 0;
      st->occupied += n > 0 ? 1 : 0;
    }
  }
}

TEST(LidarSwmIndex, CandidatesAndCountsMatchBruteForceThroughEvictionAndReplace) {
  SlidingWindowMapOptions o;
  o.window_scans = 6;
  o.sliding_radius_m = 60.0;
  SlidingWindowMap map(o);
  std::mt19937 rng(5);
  IndexStats st;
  for (int k = 0; k < 24; ++k) {
    const Eigen::Isometry3d t = pose(k);
    const auto scan = make_scan(t, &rng);
    const SwmInsertStats s = map.insert(scan, {}, t, /*replace_newest=*/k % 4 == 3);
    if (k >= 8) {  // the window is full (one replace at k = 3): eviction is exercised
      ASSERT_GT(s.evicted, 0U) << k;
    }
    if (k % 3 == 2) check_map(map, &rng, &st);
  }
  map.clear();
  EXPECT_EQ(map.size(), 0U);
  std::uint64_t mask = 1;
  EXPECT_TRUE(map.ray_candidates(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 1.0, 1, 16, 1.0,
                                 &mask));
  EXPECT_EQ(mask, 0U);  // empty map: no candidate
  for (int k = 0; k < 4; ++k) map.insert(make_scan(pose(k), &rng), {}, pose(k));
  check_map(map, &rng, &st);
  // The test is not vacuous: points are often occupied, and the index names far fewer
  // points than it examines (it is a filter, not "everything").
  EXPECT_GT(st.occupied, st.samples / 20);
  EXPECT_LT(st.candidates, st.samples * 3 / 4);
  EXPECT_GE(st.candidates, st.occupied);
}

TEST(LidarSwmIndex, HashFallbackWhenTheSuperblockGridWouldBeHuge) {
  // Outliers thousands of metres apart on all axes make the dense superblock grid too large
  // (> 2^18 entries), so queries go through the hash table; answers must not change.
  SlidingWindowMapOptions o;
  o.window_scans = 4;
  o.sliding_radius_m = 5000.0;
  SlidingWindowMap map(o);
  std::mt19937 rng(8);
  IndexStats st;
  for (int k = 0; k < 7; ++k) {
    map.insert(make_scan(pose(k), &rng, /*far_m=*/3000.0), {}, pose(k));
    check_map(map, &rng, &st);
  }
  EXPECT_GT(st.occupied, 0);
}

TEST(LidarSwmIndex, IndexedMarchEqualsPlainMarchAndResumes) {
  SlidingWindowMapOptions o;
  o.window_scans = 8;
  SlidingWindowMap map(o);
  std::mt19937 rng(13);
  for (int k = 0; k < 10; ++k) map.insert(make_scan(pose(k), &rng), {}, pose(k), k % 3 == 2);
  const NlosOptions opt;
  RayMarcher m(&map, opt);
  std::uniform_real_distribution<double> az(0.0, 2.0 * std::numbers::pi), el(0.0, 1.4);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int blocked = 0;
  long long q_indexed = 0, q_plain = 0;
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d origin(2.0 * u(rng), 2.0 * u(rng), u(rng));
    const Eigen::Vector3d d = enu_direction(az(rng), el(rng));
    const RayResult a = m.march(origin, d);
    const RayResult b = m.march_plain(origin, d);
    ASSERT_EQ(a.blocked, b.blocked) << i;
    if (a.blocked) {
      ASSERT_EQ(a.distance_m, b.distance_m) << i;
      ++blocked;
    }
    // The same ray resumed in 4 m rounds (the reflector search's lockstep) stops at the same k.
    RayMarcher::State s;
    for (double t = 4.0; !s.done; t += 4.0) m.advance(origin, d, t, &s);
    ASSERT_EQ(s.blocked, b.blocked) << i;
    if (s.blocked) {
      ASSERT_EQ(s.k * opt.step_m, b.distance_m) << i;
    }
    q_indexed += a.queries;
    q_plain += b.queries;
  }
  EXPECT_GT(blocked, 30);
  EXPECT_LT(blocked, 290);
  EXPECT_LT(q_indexed, q_plain / 2);  // the index is what makes the march cheap
}

}  // namespace
}  // namespace canyon
