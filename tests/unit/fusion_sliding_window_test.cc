// The fusion window (core/fusion/sliding_window.h) on the analytic motion with a noisy, biased
// 200 Hz IMU and 1 m GNSS positions at 1 Hz: it beats the GNSS alone, estimates the gyro bias,
// dead-reckons through a GNSS gap, and its marginalized 10-keyframe window gives the newest state
// of the full batch (all keyframes, nothing marginalized) to centimetres.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/fusion/sliding_window.h"
#include "fusion_test_motion.h"

namespace canyon::fusion {
namespace {

struct WindowRun {
  std::vector<double> err_m;       // newest keyframe's position error after each solve
  std::vector<double> gnss_err_m;  // the GNSS position's own error
  double gyro_bias_err = 0.0;
  double outage_end_err_m = 0.0;
  KeyframeState last;
};

// 60 keyframes 1 s apart; GNSS missing from `gap_from` for `gap_len` keyframes.
WindowRun run_window(int max_keyframes, int gap_from, int gap_len) {
  const Trajectory tr;
  const Eigen::Vector3d ba(0.03, -0.02, 0.04), bg(0.002, -0.0015, 0.001);
  std::mt19937 rng(11);
  std::normal_distribution<double> unit(0.0, 1.0);
  const double gnss_sigma = 1.0;
  WindowOptions o;
  o.max_keyframes = max_keyframes;
  if (max_keyframes == 0) {  // the batch: solved to convergence, whatever it takes
    o.max_iterations = 100;
    o.max_solver_time_s = 60.0;
  }
  SlidingWindow w(o);
  KeyframeState first;
  first.t_s = 0.0;
  for (int i = 0; i < 3; ++i) {
    first.pose[i] = tr.p(0)(i) + gnss_sigma * unit(rng);
    first.motion[i] = tr.v(0)(i) + 0.3 * unit(rng);
  }
  const Eigen::Quaterniond q0 = Eigen::Quaterniond(tr.r(0)) * Eigen::Quaterniond(Eigen::AngleAxisd(
                                                                  0.03, Eigen::Vector3d::UnitZ()));
  first.pose[3] = q0.x();
  first.pose[4] = q0.y();
  first.pose[5] = q0.z();
  first.pose[6] = q0.w();
  w.start(first, KeyframePrior{});
  WindowRun out;
  for (int k = 1; k <= 60; ++k) {
    const Samples s = sample(tr, k - 1.0, k, ba, bg, &rng);
    ImuPreintegration pre(w.newest().accel_bias(), w.newest().gyro_bias());
    for (std::size_t i = 0; i + 1 < s.accel.size(); ++i)
      pre.integrate(s.accel[i], s.gyro[i], s.accel[i + 1], s.gyro[i + 1], s.dt);
    w.add_keyframe(k, pre);
    const bool gap = k >= gap_from && k < gap_from + gap_len;
    if (!gap) {
      Eigen::Vector3d z = tr.p(k);
      for (int i = 0; i < 3; ++i) z(i) += gnss_sigma * unit(rng);
      w.add_position(z, Eigen::Matrix3d::Identity() * gnss_sigma * gnss_sigma);
      out.gnss_err_m.push_back((z - tr.p(k)).norm());
    }
    const SolveReport r = w.solve();
    EXPECT_TRUE(r.usable) << k;
    const double e = (w.newest().position() - tr.p(k)).norm();
    out.err_m.push_back(e);
    if (k == gap_from + gap_len - 1) out.outage_end_err_m = e;
  }
  out.last = w.newest();
  out.gyro_bias_err = (w.newest().gyro_bias() - bg).norm();
  return out;
}

double rms_after(const std::vector<double>& v, std::size_t from) {
  double s = 0.0;
  for (std::size_t i = from; i < v.size(); ++i) s += v[i] * v[i];
  return std::sqrt(s / static_cast<double>(v.size() - from));
}

TEST(SlidingWindow, BeatsTheGnssAloneAndEstimatesTheGyroBias) {
  const WindowRun r = run_window(10, 1000, 0);
  const double window_rms = rms_after(r.err_m, 20), gnss_rms = rms_after(r.gnss_err_m, 20);
  std::printf(
      "[ window ] newest keyframe 3-D RMS %.3f m against the GNSS's %.3f m; gyro bias "
      "error %.2e rad/s\n",
      window_rms, gnss_rms, r.gyro_bias_err);
  EXPECT_LT(window_rms, 0.6 * gnss_rms);
  EXPECT_LT(r.gyro_bias_err, 1e-3);  // of a 2.7 mrad/s bias
}

TEST(SlidingWindow, DeadReckonsThroughAGnssGap) {
  const WindowRun r = run_window(10, 40, 5);
  std::printf("[ window ] after 5 s without GNSS: %.3f m\n", r.outage_end_err_m);
  EXPECT_LT(r.outage_end_err_m, 1.5);
}

TEST(SlidingWindow, MarginalizationKeepsTheBatchSolution) {
  const WindowRun batch = run_window(0, 1000, 0);
  const WindowRun window = run_window(10, 1000, 0);
  const double d = (window.last.position() - batch.last.position()).norm();
  std::printf(
      "[ window ] newest state: marginalized 10-keyframe window vs the 60-keyframe batch "
      "%.3f m (errors %.3f / %.3f m)\n",
      d, window.err_m.back(), batch.err_m.back());
  EXPECT_LT(d, 0.05);
}

}  // namespace
}  // namespace canyon::fusion
