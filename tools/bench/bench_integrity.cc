// Solution-separation protection levels per epoch: 40 satellites of four constellations, every
// single, pairs of the 16 riskiest and the constellations (the target: <= 1 ms).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <random>
#include <vector>

#include "core/gnss/solution.h"
#include "core/integrity/protection_level.h"
#include "tools/bench/time_target.h"

namespace canyon {
namespace {

PositionSolution street_epoch(int n_sats, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> el(8.0, 85.0), az(0.0, 360.0), cn0(22.0, 50.0);
  std::normal_distribution<double> z;
  static constexpr Constellation kSys[] = {Constellation::kGps, Constellation::kGalileo,
                                           Constellation::kBeidou, Constellation::kGlonass};
  static constexpr LosClass kCls[] = {LosClass::kLos, LosClass::kLos, LosClass::kUnknown,
                                      LosClass::kCnlos, LosClass::kFnlos};
  PositionSolution sol;
  sol.status = SolutionStatus::kOk;
  sol.quality = NavQuality::kSingleAided;
  sol.cov_enu_m2 = Eigen::Vector3d(4.0, 4.0, 16.0).asDiagonal();
  for (int i = 0; i < n_sats; ++i) {
    SatReport r;
    r.sat = SatId{kSys[i % 4], static_cast<std::uint8_t>(1 + i / 4)};
    r.el_rad = el(rng) * M_PI / 180.0;
    r.az_rad = az(rng) * M_PI / 180.0;
    r.cn0_dbhz = cn0(rng);
    const double sigma = 1.0 / std::sin(r.el_rad);
    r.weight = 1.0 / (sigma * sigma);
    r.residual_m = sigma * z(rng);
    r.used = true;
    r.los_class = kCls[i % 5];
    if (r.los_class == LosClass::kCnlos) r.nlos_delay_m = 15.0;
    sol.sats.push_back(r);
  }
  return sol;
}

void BM_ProtectionLevel40(benchmark::State& state) {
  PositionSolution sol = street_epoch(40, 3);
  IntegrityMonitor mon;
  IntegrityInfo info;
  for (auto _ : state) {
    mon.compute(sol, true, &info);
    benchmark::DoNotOptimize(info.hpl_m);
  }
  state.counters["hypotheses"] = info.n_hypotheses;
  state.counters["hpl_m"] = info.hpl_m;
}
BENCHMARK(BM_ProtectionLevel40)->Unit(benchmark::kMillisecond);

void BM_ProtectionLevel20(benchmark::State& state) {
  PositionSolution sol = street_epoch(20, 5);
  IntegrityMonitor mon;
  IntegrityInfo info;
  for (auto _ : state) {
    mon.compute(sol, true, &info);
    benchmark::DoNotOptimize(info.hpl_m);
  }
  state.counters["hypotheses"] = info.n_hypotheses;
}
BENCHMARK(BM_ProtectionLevel20)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace canyon

// The target is 1 ms per epoch unless --max-s= says otherwise (time_target.h reads the reported
// time as milliseconds: the benchmarks report in ms).
int main(int argc, char** argv) {
  std::vector<char*> args(argv, argv + argc);
  bool has_target = false;
  for (char* a : args) has_target = has_target || std::strncmp(a, "--max-s=", 8) == 0;
  static char default_target[] = "--max-s=0.001";
  if (!has_target) args.push_back(default_target);
  return canyon::bench::run_with_time_target(static_cast<int>(args.size()), args.data(),
                                             "per epoch");
}
