// NLOS detection + reflector correction for 40 satellites on the LiDAR sliding-window map: a
// ~1 M-point street map (the target size) and the map a simulated canyon-1 drive builds.
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <random>
#include <vector>

#include "core/lidar/lidar_odometry.h"
#include "core/lidar/sliding_window_map.h"
#include "core/nlos/detect.h"
#include "core/nlos/nlos_options.h"
#include "core/nlos/occupancy.h"
#include "core/nlos/reflect.h"
#include "tools/bench/street_drive.h"

namespace {

using canyon::OccupancyQuery;

constexpr int kScans = 40;

// A street 20 m wide between 35 m facades (300 m long), two double-decker buses and a tree,
// sampled at 0.15 m with 3 cm jitter: ~1 M points, about what a 0.15-0.2 m voxel-filtered
// sliding window of HDL-32E scans holds.
std::vector<Eigen::Vector3f> street_points() {
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> jitter(-0.03f, 0.03f);
  std::vector<Eigen::Vector3f> pts;
  const float s = 0.15f, ground = -1.8f;
  for (float x : {-10.0f, 10.0f}) {
    for (float y = -150.0f; y <= 150.0f; y += s) {
      for (float z = ground; z <= ground + 35.0f; z += s) {
        pts.emplace_back(x + jitter(rng), y + jitter(rng), z + jitter(rng));
      }
    }
  }
  for (float y0 : {-14.0f, 20.0f}) {  // buses 11 x 2.5 x 4.4 m, sides and roof
    for (float y = y0; y <= y0 + 11.0f; y += s) {
      for (float z = ground + 0.3f; z <= ground + 4.4f; z += s) {
        pts.emplace_back(2.0f, y, z);
        pts.emplace_back(4.5f, y, z);
      }
      for (float x = 2.0f; x <= 4.5f; x += s) pts.emplace_back(x, y, ground + 4.4f);
    }
  }
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int i = 0; i < 20000; ++i) {  // tree crown: a 3 m ball 8 m up, 6 m west
    Eigen::Vector3f d(u(rng), u(rng), u(rng));
    if (d.squaredNorm() > 1.0f) continue;
    pts.push_back(Eigen::Vector3f(-6.0f, 30.0f, 8.0f) + 3.0f * d);
  }
  return pts;
}

struct SatDir {
  double az_rad, el_rad;
};

std::vector<SatDir> forty_satellites() {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> az(0.0, 2.0 * std::numbers::pi);
  std::uniform_real_distribution<double> sin_el(std::sin(10.0 * std::numbers::pi / 180.0), 1.0);
  std::vector<SatDir> out;
  for (int i = 0; i < 40; ++i) out.push_back({az(rng), std::asin(sin_el(rng))});
  return out;
}

// Exactness check of the map against brute force on random queries (run once at start-up).
bool map_matches_brute_force(const canyon::SlidingWindowMap& map,
                             const std::vector<Eigen::Vector3f>& pts) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> x(-12.0f, 12.0f), y(-40.0f, 40.0f), z(-2.0f, 35.0f);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d q(x(rng), y(rng), z(rng));
    for (double r : {1.0, 4.0}) {
      int brute = 0;
      for (const auto& p : pts)
        brute += (p - q.cast<float>()).squaredNorm() <= static_cast<float>(r * r);
      if (map.count_within(q, r, 1 << 30) != brute) return false;
    }
  }
  return true;
}

// The march with empty-space skipping (the map's ray candidates) against Eq. 3-5 taken
// literally (every search point counted), on the satellites' rays and a ring of 2-deg rays at
// three elevations from the antenna (run once at start-up).
bool march_matches_plain_march(const canyon::SlidingWindowMap& map) {
  const canyon::RayMarcher marcher(&map, canyon::NlosOptions{});
  std::vector<Eigen::Vector3d> dirs;
  for (const SatDir& s : forty_satellites())
    dirs.push_back(canyon::enu_direction(s.az_rad, s.el_rad));
  for (double el_deg : {12.0, 35.0, 60.0}) {
    for (int i = 0; i < 180; ++i) {
      dirs.push_back(canyon::enu_direction(i * 2.0 * std::numbers::pi / 180.0,
                                           el_deg * std::numbers::pi / 180.0));
    }
  }
  int blocked = 0;
  for (const Eigen::Vector3d& d : dirs) {
    const canyon::RayResult a = marcher.march(Eigen::Vector3d::Zero(), d);
    const canyon::RayResult b = marcher.march_plain(Eigen::Vector3d::Zero(), d);
    if (a.blocked != b.blocked || (a.blocked && a.distance_m != b.distance_m)) return false;
    blocked += a.blocked ? 1 : 0;
  }
  return blocked > 0 && blocked < static_cast<int>(dirs.size());  // not a vacuous comparison
}

// The points as N_sw = 40 scans of a sliding-window map (every 40th point in one scan, so a
// cell's points come from all slots, as with a moving LiDAR), checked once against brute force.
const canyon::SlidingWindowMap& shared_map() {
  static const canyon::SlidingWindowMap map = [] {
    const std::vector<Eigen::Vector3f> pts = street_points();
    canyon::SlidingWindowMapOptions o;
    o.window_scans = kScans;
    o.max_points_per_scan = 1 << 16;
    canyon::SlidingWindowMap m(o);
    std::vector<Eigen::Vector3f> scan;
    for (int k = 0; k < kScans; ++k) {
      scan.clear();
      for (std::size_t i = static_cast<std::size_t>(k); i < pts.size(); i += kScans) {
        scan.push_back(pts[i]);
      }
      m.insert(scan, {}, Eigen::Isometry3d::Identity());
    }
    if (m.size() != pts.size() || !map_matches_brute_force(m, pts)) {
      std::fprintf(stderr, "bench_nlos: sliding-window map disagrees with brute force\n");
      std::abort();
    }
    if (!march_matches_plain_march(m)) {
      std::fprintf(stderr, "bench_nlos: indexed ray march disagrees with the plain march\n");
      std::abort();
    }
    return m;
  }();
  return map;
}

// The map a drive through the seed's canyon 1 leaves: default LiDAR odometry (voxel filter,
// ground removal, ICP, 40 keyframes 2 m apart) over 12 s of simulated HDL-32E scans.
struct DriveMap {
  std::unique_ptr<canyon::LidarOdometry> odometry;
  Eigen::Vector3d antenna_m = Eigen::Vector3d::Zero();
};
const DriveMap& drive_map() {
  static const DriveMap d = [] {
    const canyon::bench::StreetDrive drive = canyon::bench::make_street_drive(120);
    DriveMap out;
    canyon::LidarOdometryOptions o;
    out.odometry = std::make_unique<canyon::LidarOdometry>(o, drive.traj.body_T_lidar);
    Eigen::Matrix3d enu_from_lidar = Eigen::Matrix3d::Identity();
    for (const auto& s : drive.scans) {
      canyon::ScanInput in;
      in.cloud = &s.cloud;
      in.attitude = drive.attitude;
      const canyon::ScanResult r = out.odometry->process(in);
      enu_from_lidar = r.world_T_lidar.linear();
    }
    out.antenna_m = canyon::antenna_in_map(canyon::NlosOptions{}, enu_from_lidar);
    return out;
  }();
  return d;
}

struct EpochCounts {
  int nlos = 0, cnlos = 0;
  long long queries = 0, ring = 0;
};

EpochCounts detect_and_correct(const canyon::RayMarcher& marcher, canyon::ReflectorSearch* search,
                               const std::vector<SatDir>& sats, const Eigen::Vector3d& antenna) {
  EpochCounts c;
  for (const SatDir& s : sats) {
    const canyon::RayResult r = marcher.march(antenna, canyon::enu_direction(s.az_rad, s.el_rad));
    c.queries += r.queries;
    if (!r.blocked) continue;
    ++c.nlos;
    const canyon::Reflection refl = search->search(antenna, s.az_rad, s.el_rad);
    c.queries += refl.queries;
    c.ring += refl.ring_queries;
    if (refl.found) ++c.cnlos;
    benchmark::DoNotOptimize(refl.excess_m);
  }
  return c;
}

void report(benchmark::State& state, const OccupancyQuery& map, const EpochCounts& c) {
  state.counters["points"] = static_cast<double>(map.size());
  state.counters["nlos"] = c.nlos;
  state.counters["cnlos"] = c.cnlos;
  state.counters["queries"] = static_cast<double>(c.queries);
  state.counters["ring_queries"] = static_cast<double>(c.ring);
}

// One epoch (40 satellites: detection, and the reflector search for each NLOS one) on the
// 1 M-point map. state.range(0): azimuth resolution in tenths of a degree (default 2 deg).
void BM_NlosDetectAndCorrect40(benchmark::State& state) {
  const canyon::SlidingWindowMap& map = shared_map();
  canyon::NlosOptions options;
  options.azimuth_resolution_deg = static_cast<double>(state.range(0)) / 10.0;
  canyon::RayMarcher marcher(&map, options);
  canyon::ReflectorSearch search(&marcher);
  const std::vector<SatDir> sats = forty_satellites();
  EpochCounts c;
  for (auto _ : state) c = detect_and_correct(marcher, &search, sats, Eigen::Vector3d::Zero());
  report(state, map, c);
}
BENCHMARK(BM_NlosDetectAndCorrect40)->Arg(10)->Arg(20)->Unit(benchmark::kMillisecond);

// The same epoch on the map of the simulated drive, from the antenna at the newest scan.
void BM_NlosDetectAndCorrect40Drive(benchmark::State& state) {
  const DriveMap& d = drive_map();
  const canyon::NlosOptions options;
  canyon::RayMarcher marcher(&d.odometry->map(), options);
  canyon::ReflectorSearch search(&marcher);
  const std::vector<SatDir> sats = forty_satellites();
  EpochCounts c;
  for (auto _ : state) c = detect_and_correct(marcher, &search, sats, d.antenna_m);
  report(state, d.odometry->map(), c);
}
BENCHMARK(BM_NlosDetectAndCorrect40Drive)->Unit(benchmark::kMillisecond);

void BM_NlosDetectOnly40(benchmark::State& state) {
  const canyon::SlidingWindowMap& map = shared_map();
  canyon::RayMarcher marcher(&map, canyon::NlosOptions{});
  const std::vector<SatDir> sats = forty_satellites();
  for (auto _ : state) {
    int nlos = 0;
    for (const SatDir& s : sats) {
      nlos +=
          marcher.march(Eigen::Vector3d::Zero(), canyon::enu_direction(s.az_rad, s.el_rad)).blocked;
    }
    benchmark::DoNotOptimize(nlos);
  }
}
BENCHMARK(BM_NlosDetectOnly40)->Unit(benchmark::kMicrosecond);

void BM_ElevationMask360(benchmark::State& state) {
  const canyon::SlidingWindowMap& map = shared_map();
  canyon::RayMarcher marcher(&map, canyon::NlosOptions{});
  std::array<double, canyon::kMaskBins> mask{};
  for (auto _ : state) {
    canyon::elevation_mask_deg(marcher, Eigen::Vector3d::Zero(), mask);
    benchmark::DoNotOptimize(mask[0]);
  }
  state.counters["max_mask_deg"] = *std::max_element(mask.begin(), mask.end());
}
BENCHMARK(BM_ElevationMask360)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
