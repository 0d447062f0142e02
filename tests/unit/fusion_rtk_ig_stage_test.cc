// RTK-IG (core/fusion/rtk_ig_stage.h) on the Nagoya static pair's first 30 epochs, fed the
// receivers' known motion as a 100 Hz static IMU stream (specific force (0, 0, g) in a level body,
// no rotation, attitude identity): the stage's own output (the window's antenna through its link)
// fixes after the window has settled and sits at the surveyed rover position; no EKF runs (the
// stage has none), so the fixes are the window's. Before the window starts (no IMU attitude yet)
// the output is the code-only fix.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

#include "core/fusion/rtk_ig_stage.h"
#include "tests/unit/rtk_test_support.h"
#include "tests/unit/test_data.h"

namespace canyon::fusion {
namespace {

// A static IMU at 100 Hz from 0.1 s before t0_ns to t1_ns (the Nagoya pair is a static antenna).
std::vector<ImuSample> static_imu(std::int64_t t0_ns, std::int64_t t1_ns, double gravity_m_s2) {
  std::vector<ImuSample> imu;
  for (std::int64_t t = t0_ns - 100'000'000; t <= t1_ns; t += 10'000'000) {
    ImuSample s;
    s.gnss_time_ns = t;
    s.accel_m_s2 = Eigen::Vector3d(0.0, 0.0, gravity_m_s2);
    s.has_accel = s.has_gyro = s.has_attitude = true;
    imu.push_back(s);
  }
  return imu;
}

// MatRTKLIB's static Nagoya pair with a static IMU over its first kEpochs epochs, and each
// epoch's context: its base epoch, the station, and the IMU samples since the previous epoch
// (none at epoch 0: the code fix).
struct NagoyaPair {
  static constexpr int kEpochs = 30;
  explicit NagoyaPair(double gravity_m_s2)
      : dir(canyon::testing::shared_data("matrtklib_static_nagoya_rtk/")),
        rover(rtk::testing::load_obs(dir + "rover.obs.gz")),
        base(rtk::testing::load_obs(dir + "base.obs.gz")),
        eph(rtk::testing::load_nav(dir + "base.nav")),
        truth(rtk::testing::read_position_file(dir + "rover_position.txt")) {
    station.ecef_m = rtk::testing::read_position_file(dir + "base_position.txt");
    if (static_cast<int>(rover.epochs.size()) >= kEpochs) {
      imu = static_imu(rover.epochs[0].t.ns, rover.epochs[kEpochs - 1].t.ns, gravity_m_s2);
    }
  }
  // In epoch order (the cursors move forward).
  EpochContext context(const ObsEpoch& e, int k) {
    EpochContext ctx;
    ctx.rover = &e;
    ctx.base = rtk::testing::nearest_base_epoch(base, e.t, &bi);
    ctx.base_station = &station;
    ctx.ephemerides = &eph;
    const std::size_t i0 = ii;
    while (ii < imu.size() && imu[ii].gnss_time_ns <= e.t.ns) ++ii;
    if (k > 0) ctx.imu_samples = std::span<const ImuSample>(imu.data() + i0, ii - i0);
    return ctx;
  }
  std::string dir;
  RinexObsFile rover, base;
  EphemerisStore eph;
  Eigen::Vector3d truth;
  BaseStation station;
  std::vector<ImuSample> imu;
  std::size_t bi = 0, ii = 0;
};

TEST(RtkIgStage, NagoyaStaticPairFixesInTheWindow) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  RtkIgOptions o = RtkIgOptions::defaults();
  o.window.max_keyframes = 5;
  o.window.max_solver_time_s = kNoSolverBudget_s;
  o.first_keyframe.velocity_m_s = 0.01;
  NagoyaPair pair(o.window.gravity_m_s2);
  RtkIgStage stage(o);
  const int n_epochs = NagoyaPair::kEpochs;
  ASSERT_GE(static_cast<int>(pair.rover.epochs.size()), n_epochs);
  int fixed = 0, window_epochs = 0, fixed_after_10 = 0;
  double sum_2d = 0.0, max_2d = 0.0;
  PositionSolution sol;
  for (int k = 0; k < n_epochs; ++k) {
    const ObsEpoch& e = pair.rover.epochs[static_cast<std::size_t>(k)];
    const EpochContext ctx = pair.context(e, k);
    stage.process(ctx, &sol);
    ASSERT_EQ(sol.status, SolutionStatus::kOk) << k;
    if (k == 0) {
      EXPECT_FALSE(stage.info().window_epoch);
      EXPECT_EQ(sol.quality, NavQuality::kSingle);
      continue;
    }
    ASSERT_TRUE(stage.info().window_epoch) << k;
    ++window_epochs;
    const bool fix = sol.quality == NavQuality::kRtkFixed;
    fixed += fix ? 1 : 0;
    if (k >= 10) fixed_after_10 += fix ? 1 : 0;
    // Every window epoch reports its float ADOP.
    EXPECT_GT(stage.info().report.adop_float_cycles, 0.0) << k;
    if (!fix) continue;
    const Eigen::Vector3d enu = geo::ecef_to_enu(sol.ecef_m, pair.truth);
    sum_2d += std::hypot(enu.x(), enu.y());
    max_2d = std::max(max_2d, std::hypot(enu.x(), enu.y()));
  }
  const double mean_2d = fixed > 0 ? sum_2d / fixed : 1e9;
  std::printf("[ rtk-ig nagoya ] %d/%d window epochs fixed, fixed 2D mean %.4f m, max %.4f m\n",
              fixed, window_epochs, mean_2d, max_2d);
  EXPECT_EQ(fixed_after_10, n_epochs - 10);
  EXPECT_LE(mean_2d, 0.003);
  EXPECT_LE(max_2d, 0.01);
}

// One satellite's rover pseudoranges 80 m long in every epoch (a reflected path: seed B's street
// draws 15 + Exp(80) m), the same 30 Nagoya epochs. Without a robust window the 80 m enters at
// its code sigma and pulls the float by metres (80 m over a dozen satellites' code). With the
// window's own gate (the WLS's FDE left off, so the window's part is what is tested) the
// satellite leaves the code and the float stays at the clean pair's decimetres.
struct InjectedRun {
  int fixed_after_10 = 0;  // reported
  double mean_2d_m = 1e9;  // of every window epoch after 10, fixed or float
  double fixed_max_2d_m = 0.0;
  double max_code_variance_factor = 0.0;  // of the epochs after 10
};
InjectedRun run_with_injected_code_error(const RtkIgOptions& o, double error_m) {
  NagoyaPair pair(o.window.gravity_m_s2);
  RtkIgStage stage(o);
  const int n_epochs = NagoyaPair::kEpochs;
  // The third satellite of the first epoch (not the highest: the reference is kept clean so the
  // row is one satellite's, as a reflected non-reference is).
  const SatId bad = pair.rover.epochs[0].sats[2].sat;
  InjectedRun out;
  double sum_2d = 0.0;
  int n_2d = 0;
  PositionSolution sol;
  for (int k = 0; k < n_epochs; ++k) {
    ObsEpoch e = pair.rover.epochs[static_cast<std::size_t>(k)];
    for (SatObs& so : e.sats) {
      if (so.sat != bad) continue;
      for (std::size_t j = 0; j < so.n_signals; ++j) so.signals[j].pseudorange_m += error_m;
    }
    const EpochContext ctx = pair.context(e, k);
    stage.process(ctx, &sol);
    if (k < 10 || !stage.info().window_epoch) continue;
    const bool fix = sol.quality == NavQuality::kRtkFixed;
    out.fixed_after_10 += fix ? 1 : 0;
    const Eigen::Vector3d enu = geo::ecef_to_enu(sol.ecef_m, pair.truth);
    sum_2d += std::hypot(enu.x(), enu.y());
    ++n_2d;
    if (fix) out.fixed_max_2d_m = std::max(out.fixed_max_2d_m, std::hypot(enu.x(), enu.y()));
    out.max_code_variance_factor =
        std::max(out.max_code_variance_factor, stage.info().report.code_variance_factor);
  }
  if (n_2d > 0) out.mean_2d_m = sum_2d / n_2d;
  return out;
}

TEST(RtkIgStage, WindowGateKeepsAnInjected80mCodeErrorOut) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  RtkIgOptions o = RtkIgOptions::defaults();
  o.window.max_keyframes = 5;
  o.window.max_solver_time_s = kNoSolverBudget_s;
  o.first_keyframe.velocity_m_s = 0.01;
  o.exclude_wls_fde = false;
  const InjectedRun robust = run_with_injected_code_error(o, 80.0);
  o.window.gnss_robust_loss = RobustLoss::kNone;
  o.window.gnss_gate_false_alarm = 0.0;
  const InjectedRun plain = run_with_injected_code_error(o, 80.0);
  std::printf("[ rtk-ig 80 m ] robust: %d/20 fixed, 2D mean %.4f m; plain: %d/20, %.4f m\n",
              robust.fixed_after_10, robust.mean_2d_m, plain.fixed_after_10, plain.mean_2d_m);
  EXPECT_LE(robust.mean_2d_m, 0.5);
  // The same run without the window's robust weights: the error is in (the check that the test
  // can fail), and the gate takes out at least 90 % of it.
  EXPECT_GE(plain.mean_2d_m, 2.0);
  EXPECT_LE(robust.mean_2d_m, 0.1 * plain.mean_2d_m);
}

// The same 80 m on one satellite, now for the ambiguities: the AR gate's code variance factor is
// over the code the window weighted (WindowOptions::ar_code_variance_weighted), so the gated
// satellite leaves it as it leaves the solve, and the float, as good as the clean pair's, fixes
// to the same millimetres. Over the raw SDs (the RTK stage's form, the option off) the 80 m row
// makes the factor hundreds and no epoch fixes: the check that the test can fail.
TEST(RtkIgStage, AmbiguitiesFixWithAnInjected80mCodeErrorGated) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  RtkIgOptions o = RtkIgOptions::defaults();
  o.window.max_keyframes = 5;
  o.window.max_solver_time_s = kNoSolverBudget_s;
  o.first_keyframe.velocity_m_s = 0.01;
  o.exclude_wls_fde = false;
  const InjectedRun weighted = run_with_injected_code_error(o, 80.0);
  o.window.ar_code_variance_weighted = false;
  const InjectedRun raw = run_with_injected_code_error(o, 80.0);
  std::printf(
      "[ rtk-ig 80 m AR ] weighted factor: %d/20 fixed (max %.4f m), factor max %.2f; raw SDs: "
      "%d/20, factor max %.1f\n",
      weighted.fixed_after_10, weighted.fixed_max_2d_m, weighted.max_code_variance_factor,
      raw.fixed_after_10, raw.max_code_variance_factor);
  // The clean pair fixes 20/20 at <= 1 cm (NagoyaStaticPairFixesInTheWindow).
  EXPECT_GE(weighted.fixed_after_10, 18);
  EXPECT_LE(weighted.fixed_max_2d_m, 0.01);
  // A correct code model's factor is about 1 (chi^2 per degree of freedom); 3 leaves room for
  // the Nagoya pair's own multipath.
  EXPECT_LE(weighted.max_code_variance_factor, 3.0);
  EXPECT_GE(raw.max_code_variance_factor, 10.0);
  EXPECT_LE(raw.fixed_after_10, 2);
}

}  // namespace
}  // namespace canyon::fusion
