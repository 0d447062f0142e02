// SWM update per HDL-32E-size scan: deskew + downsample + ground removal + ICP + insert/evict.
#include <benchmark/benchmark.h>

#include <memory>
#include <vector>

#include "core/lidar/lidar_odometry.h"
#include "tools/bench/street_drive.h"

namespace canyon {
namespace {

// 16 s at 8 m/s: the default window (40 keyframes 2 m apart) fills after ~100 scans.
constexpr int kDriveScans = 160;

const bench::StreetDrive& drive() {
  static const bench::StreetDrive d = bench::make_street_drive(kDriveScans);
  return d;
}

void BM_SwmUpdate(benchmark::State& state) {
  const bench::StreetDrive& d = drive();
  LidarOdometryOptions o;
  o.map.window_scans = static_cast<double>(state.range(0));
  std::unique_ptr<LidarOdometry> odo;
  int next = 0;
  std::size_t points = 0;
  int accepted = 0;
  int processed = 0;
  auto restart = [&] {
    odo = std::make_unique<LidarOdometry>(o, d.traj.body_T_lidar);
    // Warm up until the window is full, so every timed scan also evicts one.
    for (next = 0; next < kDriveScans / 2 ||
                   (next < kDriveScans - 20 && odo->map().scans() < o.map.window_scans);
         ++next) {
      ScanInput in;
      in.cloud = &d.scans[next].cloud;
      in.attitude = d.attitude;
      odo->process(in);
    }
  };
  restart();
  for (auto _ : state) {
    if (next == kDriveScans) {
      state.PauseTiming();
      restart();
      state.ResumeTiming();
    }
    ScanInput in;
    in.cloud = &d.scans[next].cloud;
    in.attitude = d.attitude;
    const ScanResult r = odo->process(in);
    points += d.scans[next].cloud.points.size();
    accepted += r.source == PoseSource::kIcp || r.source == PoseSource::kIcpDegenerate;
    ++processed;
    ++next;
    benchmark::DoNotOptimize(r);
  }
  state.counters["points_per_scan"] = static_cast<double>(points) / processed;
  state.counters["map_points"] = static_cast<double>(odo->map().size());
  state.counters["icp_accepted_share"] = static_cast<double>(accepted) / processed;
}
BENCHMARK(BM_SwmUpdate)->Arg(10)->Arg(40)->Unit(benchmark::kMillisecond);

// NLOS-style occupancy queries on the full map (ray march points at 1 m radius).
void BM_SwmCountWithin(benchmark::State& state) {
  const bench::StreetDrive& d = drive();
  LidarOdometryOptions o;
  LidarOdometry odo(o, d.traj.body_T_lidar);
  for (int k = 0; k < kDriveScans; ++k) {
    ScanInput in;
    in.cloud = &d.scans[k].cloud;
    in.attitude = d.attitude;
    odo.process(in);
  }
  int i = 0;
  for (auto _ : state) {
    const double a = 0.01 * (i++ % 628);
    const Eigen::Vector3d p(15.0 * std::cos(a), 15.0 * std::sin(a), 5.0 + (i % 20));
    benchmark::DoNotOptimize(odo.map().count_within(p, 1.0, 5));
  }
  state.counters["map_points"] = static_cast<double>(odo.map().size());
}
BENCHMARK(BM_SwmCountWithin);

}  // namespace
}  // namespace canyon

BENCHMARK_MAIN();
