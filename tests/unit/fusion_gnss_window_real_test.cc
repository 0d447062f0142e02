// Seed B's window on the real static pairs (issue 22's GNSS + IMU acceptance): DD code, DD
// carrier and Doppler factors with ambiguity resolution on the window's information, canyon's
// RTK front end without its filter (rtk::SdFrontEnd: formation, slips, locks; the code-only WLS as
// the linearisation point), so the window's states are the only ambiguities. Neither pair has an
// IMU: the window is fed a
// static zero-motion stream (100 Hz, specific force (0, 0, g) in a level body, no rotation), the
// receivers' known motion model. Keyframe per epoch, 5 kept.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

#include "core/fusion/sliding_window.h"
#include "tests/unit/rtk_test_support.h"
#include "tests/unit/test_data.h"

namespace canyon::fusion {
namespace {

struct WindowEpoch {
  bool fixed = false;
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
  double adop_cycles = 0.0;
  double adop_float_cycles = 0.0;
  double ratio = 0.0;
  int n_amb = 0;
  bool rejected = false;
};

std::vector<WindowEpoch> run_window(const RinexObsFile& rover, const RinexObsFile& base,
                                    const EphemerisStore& eph, const Eigen::Vector3d& base_pos,
                                    const rtk::RtkOptions& ro) {
  WindowOptions wo;
  // 5 keyframes: 8.5 s for Nagoya's 301 epochs here (10: 301/301 fixed too, at twice the time).
  wo.max_keyframes = 5;
  wo.max_solver_time_s = kNoSolverBudget_s;
  wo.resolve_ambiguities = true;
  SlidingWindow w(wo);
  WlsStage wls(ro.spp);
  rtk::SdFrontEnd front(rtk::sd_front_end_options(ro));
  BaseStation station;
  station.ecef_m = base_pos;
  std::vector<WindowEpoch> out;
  PositionSolution sol;
  std::size_t bi = 0;
  GnssTime t_prev;
  for (const ObsEpoch& e : rover.epochs) {
    EpochContext ctx;
    ctx.rover = &e;
    ctx.base = rtk::testing::nearest_base_epoch(base, e.t, &bi);
    ctx.base_station = &station;
    ctx.ephemerides = &eph;
    wls.process(ctx, &sol);
    if (ctx.base == nullptr || sol.status != SolutionStatus::kOk) continue;
    if (!front.form(ctx, base_pos, sol.ecef_m)) continue;
    front.track(e.t, ctx.base->t);
    const ImuPreintegration none(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
    if (!w.started()) {
      w.set_enu_anchor(sol.ecef_m);
      KeyframePrior p;
      p.position_m = 10.0;
      p.velocity_m_s = 0.01;
      w.start(KeyframeState{}, p);
    } else {
      // The zero-motion stream between the epochs.
      const double dt = e.t - t_prev;
      const int steps = std::max(1, static_cast<int>(std::lround(dt * 100.0)));
      ImuPreintegration pre(w.newest().accel_bias(), w.newest().gyro_bias());
      const Eigen::Vector3d f(0.0, 0.0, wo.gravity_m_s2), zero = Eigen::Vector3d::Zero();
      for (int i = 0; i < steps; ++i) pre.integrate(f, zero, f, zero, dt / steps);
      w.add_keyframe(w.newest().t_s + dt, pre);
    }
    t_prev = e.t;
    w.add_gnss_epoch(none, Eigen::Vector3d::Zero(), front.single_differences());
    const SolveReport r = w.solve();
    EpochLink at;
    at.anchor = w.anchor();
    WindowEpoch we;
    antenna_ecef<double>(at, w.newest().pose.data(), w.newest().motion.data(), w.link().data(),
                         &we.ecef_m, nullptr);
    we.fixed = r.usable && r.fixed;
    we.adop_cycles = r.adop_cycles;
    we.adop_float_cycles = r.adop_float_cycles;
    we.rejected = r.fix_rejected;
    we.ratio = r.ratio;
    we.n_amb = r.n_ambiguities;
    out.push_back(we);
  }
  return out;
}

TEST(FusionGnssWindowReal, NagoyaStaticPair) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  const std::string dir = canyon::testing::shared_data("matrtklib_static_nagoya_rtk/");
  const RinexObsFile rover = rtk::testing::load_obs(dir + "rover.obs.gz");
  const RinexObsFile base = rtk::testing::load_obs(dir + "base.obs.gz");
  const EphemerisStore eph(rtk::testing::load_nav(dir + "base.nav"));
  const Eigen::Vector3d truth = rtk::testing::read_position_file(dir + "rover_position.txt");
  const auto sol =
      run_window(rover, base, eph, rtk::testing::read_position_file(dir + "base_position.txt"),
                 rtk::RtkOptions{});
  int fixed = 0, rejected = 0, adop_below = 0;
  double sum_2d = 0.0, max_2d = 0.0;
  std::vector<double> adop_float;
  for (const WindowEpoch& e : sol) {
    fixed += e.fixed ? 1 : 0;
    rejected += e.rejected ? 1 : 0;
    if (e.n_amb > 0 && e.adop_float_cycles > 0.0) adop_float.push_back(e.adop_float_cycles);
    // Without the holds the window knows its ambiguities less well, never better.
    if (e.adop_float_cycles > 0.0 && e.adop_float_cycles < e.adop_cycles * (1.0 - 1e-9))
      ++adop_below;
    const Eigen::Vector3d enu = geo::ecef_to_enu(e.ecef_m, truth);
    sum_2d += std::hypot(enu.x(), enu.y());
    max_2d = std::max(max_2d, std::hypot(enu.x(), enu.y()));
  }
  const double mean_2d = sol.empty() ? 1e9 : sum_2d / static_cast<double>(sol.size());
  std::sort(adop_float.begin(), adop_float.end());
  const double median_adop = adop_float.empty() ? 0.0 : adop_float[adop_float.size() / 2];
  std::printf(
      "[ nagoya window ] %d/%zu fixed of %zu epochs, 2D mean %.4f m, max %.4f m; %d fixes "
      "rejected by the residual test; float ADOP median %.4f cycles\n",
      fixed, sol.size(), rover.epochs.size(), mean_2d, max_2d, rejected, median_adop);
  EXPECT_GE(fixed, 298);
  EXPECT_EQ(adop_below, 0);
  // Every epoch with ambiguities reports its float ADOP.
  EXPECT_GE(adop_float.size(), sol.size() - 2);
  EXPECT_LE(mean_2d, 0.003);
}

// GSI's 3.3 km L1/L2 GPS baseline, 120 epochs 30 s apart. The reference: the mean of canyon's RTK
// EKF's fixed epochs (rtk_gsi_test checks those against rnx2rtkp's static solution).
TEST(FusionGnssWindowReal, GsiStaticBaseline) {
  CANYON_REQUIRE_SHARED("rtklib_gsi_2005_static_baseline/07590920.05o");
  const std::string dir = canyon::testing::shared_data("rtklib_gsi_2005_static_baseline/");
  const RinexObsFile rover = rtk::testing::load_obs(dir + "07590920.05o");
  const RinexObsFile base = rtk::testing::load_obs(dir + "30400920.05o");
  const EphemerisStore eph(rtk::testing::load_nav(dir + "07590920.05n"));
  rtk::RtkOptions o;
  o.use_galileo = o.use_beidou = o.use_qzss = false;
  o.spp.use_glonass = o.spp.use_galileo = o.spp.use_beidou = o.spp.use_qzss = false;
  Eigen::Vector3d ekf_mean = Eigen::Vector3d::Zero();
  int ekf_fixed = 0;
  for (const auto& e : rtk::testing::run_rtk(rover, base, eph, base.header.approx_pos_m, o))
    if (e.q == rtk::RtkQuality::kFixed) {
      ekf_mean += e.ecef_m;
      ++ekf_fixed;
    }
  ASSERT_GT(ekf_fixed, 0);
  ekf_mean /= ekf_fixed;
  const auto sol = run_window(rover, base, eph, base.header.approx_pos_m, o);
  int fixed = 0, rejected = 0;
  double sum_3d = 0.0, max_3d = 0.0;
  for (const WindowEpoch& e : sol) {
    rejected += e.rejected ? 1 : 0;
    if (!e.fixed) continue;
    ++fixed;
    sum_3d += (e.ecef_m - ekf_mean).norm();
    max_3d = std::max(max_3d, (e.ecef_m - ekf_mean).norm());
  }
  const double mean_3d = fixed > 0 ? sum_3d / fixed : 1e9;
  std::printf(
      "[ gsi window ] %d/%zu fixed of %zu epochs (RTK EKF %d), fixed 3D mean %.4f m, max "
      "%.4f m from the EKF's fixed mean; %d fixes rejected by the residual test\n",
      fixed, sol.size(), rover.epochs.size(), ekf_fixed, mean_3d, max_3d, rejected);
  EXPECT_GE(fixed, 118);
  EXPECT_LE(mean_3d, 0.02);
}

}  // namespace
}  // namespace canyon::fusion
