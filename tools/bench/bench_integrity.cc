// Solution-separation protection levels per epoch: 40 satellites of four constellations, every
// single, pairs of the 16 riskiest and the constellations: 164 subsets (the target: <= 1
// ms).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "core/gnss/solution.h"
#include "core/integrity/protection_level.h"
#include "tools/bench/time_target.h"

namespace canyon {
namespace {

PositionSolution street_epoch(int n_sats, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> el(15.0, 85.0), az(0.0, 360.0), cn0(38.0, 50.0);
  std::normal_distribution<double> z;
  static constexpr Constellation kSys[] = {Constellation::kGps, Constellation::kGalileo,
                                           Constellation::kBeidou, Constellation::kGlonass};
  // A LiDAR-aided epoch: most satellites classified LOS, some corrected NLOS, a few unknown (the
  // protection level must be available, so the whole computation runs).
  static constexpr LosClass kCls[] = {LosClass::kLos,     LosClass::kLos,   LosClass::kLos,
                                      LosClass::kLos,     LosClass::kCnlos, LosClass::kLos,
                                      LosClass::kUnknown, LosClass::kLos};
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
    r.los_class = kCls[i % 8];
    if (r.los_class == LosClass::kCnlos) r.nlos_delay_m = 15.0;
    sol.sats.push_back(r);
  }
  return sol;
}

// Priors of a well-classified epoch: with the defaults, 40 satellites leave more than the
// budget unmonitored (pairs are formed for 16 only) and the search of the levels would be skipped.
IntegrityOptions bench_options() {
  IntegrityOptions o;
  o.p_los = 1e-4;
  o.p_unknown = 1e-4;
  o.p_cnlos = 1e-3;
  o.pair_threshold = 0.0;  // the worst case: pairs for all of the 16 riskiest
  return o;
}

// Args: satellites, seed of the street epoch.
void BM_ProtectionLevel(benchmark::State& state) {
  PositionSolution sol =
      street_epoch(static_cast<int>(state.range(0)), static_cast<std::uint32_t>(state.range(1)));
  IntegrityMonitor mon(bench_options());
  IntegrityInfo info;
  for (auto _ : state) {
    mon.compute(sol, true, &info);
    benchmark::DoNotOptimize(info.hpl_m);
  }
  state.counters["hypotheses"] = info.n_hypotheses;
  state.counters["hpl_m"] = info.hpl_m;
  state.SetLabel(std::string(info.text.view()));
}
BENCHMARK(BM_ProtectionLevel)->Args({40, 3})->Args({20, 5})->Unit(benchmark::kMillisecond);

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
