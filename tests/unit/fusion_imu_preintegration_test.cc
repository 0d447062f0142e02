// IMU preintegration and the IMU factor (core/fusion): on an analytic trajectory whose exact
// angular rate and specific force are sampled at 200 Hz, the true keyframe states satisfy the
// preintegrated increments; the bias Jacobians are the derivatives of re-integration (numeric
// central differences); the propagated covariance matches Monte Carlo noise (NEES); a Ceres solve
// of the factor recovers the second keyframe with the bias correction.
#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "core/fusion/imu_factor.h"
#include "core/fusion/imu_preintegration.h"
#include "drivers/io/file_reader.h"
#include "drivers/xsens/mtdata2.h"
#include "drivers/xsens/xsens_parser.h"
#include "fusion_test_motion.h"
#include "test_data.h"

namespace canyon::fusion {
namespace {

ImuPreintegration integrate(const Samples& s, const Eigen::Vector3d& ba, const Eigen::Vector3d& bg,
                            const ImuNoise& noise = ImuNoise{}) {
  ImuPreintegration pre(ba, bg, noise);
  for (std::size_t k = 0; k + 1 < s.accel.size(); ++k) {
    EXPECT_TRUE(pre.integrate(s.accel[k], s.gyro[k], s.accel[k + 1], s.gyro[k + 1], s.dt));
  }
  return pre;
}

TEST(ImuPreintegration, TrueStatesSatisfyTheIncrements) {
  const Trajectory tr;
  const double t0 = 3.0, t1 = 4.0;
  const Samples s = sample(tr, t0, t1, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  const ImuPreintegration pre = integrate(s, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  EXPECT_NEAR(pre.dt_s(), 1.0, 1e-12);
  const double T = pre.dt_s();
  const Eigen::Matrix3d ri = tr.r(t0);
  const Eigen::Vector3d e_r = so3_log(pre.delta_r().transpose() * ri.transpose() * tr.r(t1));
  const Eigen::Vector3d e_v =
      ri.transpose() * (tr.v(t1) - tr.v(t0) - kGravity * T) - pre.delta_v_m_s();
  const Eigen::Vector3d e_p =
      ri.transpose() * (tr.p(t1) - tr.p(t0) - tr.v(t0) * T - 0.5 * kGravity * T * T) -
      pre.delta_p_m();
  std::printf(
      "[ preintegration ] 1 s at 200 Hz: rotation %.2e rad, velocity %.2e m/s, "
      "position %.2e m\n",
      e_r.norm(), e_v.norm(), e_p.norm());
  // Mid-point integration of a smooth motion: second order in the step.
  EXPECT_LT(e_r.norm(), 1e-6);
  EXPECT_LT(e_v.norm(), 1e-5);
  EXPECT_LT(e_p.norm(), 1e-5);
  // The increments are not trivially small: the check above has something to find.
  EXPECT_GT(so3_log(pre.delta_r()).norm(), 0.2);
  EXPECT_GT(pre.delta_p_m().norm(), 5.0);
}

TEST(ImuPreintegration, BiasJacobiansAreTheDerivativesOfReintegration) {
  const Trajectory tr;
  const Eigen::Vector3d ba(0.05, -0.03, 0.02), bg(0.002, -0.001, 0.003);
  const Samples s = sample(tr, 1.0, 2.5, ba, bg);
  const ImuPreintegration pre = integrate(s, ba, bg);
  const double h = 1e-5;
  Eigen::Matrix3d n_r_bg, n_v_ba, n_v_bg, n_p_ba, n_p_bg;
  for (int c = 0; c < 3; ++c) {
    const Eigen::Vector3d e = Eigen::Vector3d::Unit(c) * h;
    const ImuPreintegration ap = integrate(s, ba + e, bg), am = integrate(s, ba - e, bg);
    const ImuPreintegration gp = integrate(s, ba, bg + e), gm = integrate(s, ba, bg - e);
    n_v_ba.col(c) = (ap.delta_v_m_s() - am.delta_v_m_s()) / (2 * h);
    n_p_ba.col(c) = (ap.delta_p_m() - am.delta_p_m()) / (2 * h);
    n_v_bg.col(c) = (gp.delta_v_m_s() - gm.delta_v_m_s()) / (2 * h);
    n_p_bg.col(c) = (gp.delta_p_m() - gm.delta_p_m()) / (2 * h);
    n_r_bg.col(c) = (so3_log(pre.delta_r().transpose() * gp.delta_r()) -
                     so3_log(pre.delta_r().transpose() * gm.delta_r())) /
                    (2 * h);
  }
  auto rel = [](const Eigen::Matrix3d& analytic, const Eigen::Matrix3d& numeric) {
    return (analytic - numeric).norm() / numeric.norm();
  };
  std::printf(
      "[ bias jacobians ] relative error r_bg %.1e v_ba %.1e v_bg %.1e p_ba %.1e "
      "p_bg %.1e\n",
      rel(pre.j_r_bg(), n_r_bg), rel(pre.j_v_ba(), n_v_ba), rel(pre.j_v_bg(), n_v_bg),
      rel(pre.j_p_ba(), n_p_ba), rel(pre.j_p_bg(), n_p_bg));
  EXPECT_LT(rel(pre.j_r_bg(), n_r_bg), 1e-6);
  EXPECT_LT(rel(pre.j_v_ba(), n_v_ba), 1e-6);
  EXPECT_LT(rel(pre.j_v_bg(), n_v_bg), 1e-6);
  EXPECT_LT(rel(pre.j_p_ba(), n_p_ba), 1e-6);
  EXPECT_LT(rel(pre.j_p_bg(), n_p_bg), 1e-6);
  // First-order correction against re-integration for a bias step of 0.02 m/s^2, 0.5 mrad/s.
  const Eigen::Vector3d dba(0.02, -0.01, 0.015), dbg(5e-4, -3e-4, 4e-4);
  const ImuPreintegration re = integrate(s, ba + dba, bg + dbg);
  EXPECT_LT((pre.corrected_delta_p(ba + dba, bg + dbg) - re.delta_p_m()).norm(), 1e-4);
  EXPECT_LT((pre.corrected_delta_v(ba + dba, bg + dbg) - re.delta_v_m_s()).norm(), 1e-4);
  EXPECT_LT(so3_log(pre.corrected_delta_r(bg + dbg).transpose() * re.delta_r()).norm(), 1e-7);
}

// reintegrate() is a fresh integration of the same samples at the new biases (to the bit); the
// first-order correction it replaces in the window is printed for a bias step past the window's
// thresholds (0.06 m/s^2, 3.7 mrad/s over 2 s).
TEST(ImuPreintegration, ReintegrationEqualsAFreshIntegrationAtTheNewBiases) {
  const Trajectory tr;
  const Eigen::Vector3d ba(0.05, -0.03, 0.02), bg(0.002, -0.001, 0.003);
  const Samples s = sample(tr, 1.0, 3.0, ba, bg);
  ImuPreintegration pre = integrate(s, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  const ImuPreintegration at_zero = pre;
  const ImuPreintegration fresh = integrate(s, ba, bg);
  pre.reintegrate(ba, bg);
  EXPECT_EQ(pre.dt_s(), fresh.dt_s());
  EXPECT_EQ((pre.delta_p_m() - fresh.delta_p_m()).norm(), 0.0);
  EXPECT_EQ((pre.delta_v_m_s() - fresh.delta_v_m_s()).norm(), 0.0);
  EXPECT_EQ((pre.delta_r() - fresh.delta_r()).norm(), 0.0);
  EXPECT_EQ((pre.covariance() - fresh.covariance()).norm(), 0.0);
  EXPECT_EQ((pre.j_p_bg() - fresh.j_p_bg()).norm(), 0.0);
  const double first_order_p = (at_zero.corrected_delta_p(ba, bg) - fresh.delta_p_m()).norm();
  std::printf(
      "[ reintegration ] first-order correction over a %.1f mrad/s gyro bias step: %.2e m "
      "in dp over %.1f s\n",
      1e3 * bg.norm(), first_order_p, fresh.dt_s());
  // Twice: the recorded steps survive a reintegration.
  pre.reintegrate(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  EXPECT_EQ((pre.delta_p_m() - at_zero.delta_p_m()).norm(), 0.0);
}

TEST(ImuPreintegration, CovarianceMatchesMonteCarloNoise) {
  const Trajectory tr;
  ImuNoise noise;  // the defaults, an MTi-class unit
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  const Samples clean = sample(tr, 0.0, 1.0, zero, zero);
  const ImuPreintegration ref = integrate(clean, zero, zero, noise);
  const Eigen::Matrix<double, 9, 9> info = ref.covariance().inverse();
  std::mt19937 rng(7);
  const int runs = 400;
  double nees_sum = 0.0;
  for (int i = 0; i < runs; ++i) {
    const Samples s = sample(tr, 0.0, 1.0, zero, zero, &rng, noise);
    const ImuPreintegration pre = integrate(s, zero, zero, noise);
    Eigen::Matrix<double, 9, 1> e;
    e.segment<3>(ImuPreintegration::kRot) = so3_log(ref.delta_r().transpose() * pre.delta_r());
    e.segment<3>(ImuPreintegration::kVel) = pre.delta_v_m_s() - ref.delta_v_m_s();
    e.segment<3>(ImuPreintegration::kPos) = pre.delta_p_m() - ref.delta_p_m();
    nees_sum += e.dot(info * e);
  }
  const double nees = nees_sum / runs;
  std::printf("[ preintegration covariance ] mean NEES %.2f over %d runs (dof 9)\n", nees, runs);
  // chi^2(9) mean 9, standard error of the mean sqrt(18 / 400) = 0.21.
  EXPECT_GT(nees, 9.0 - 1.1);
  EXPECT_LT(nees, 9.0 + 1.1);
}

TEST(ImuFactor, SmallAtTheTruthAndASolveRecoversKeyframeJ) {
  const Trajectory tr;
  const double t0 = 2.0, t1 = 3.0;
  const Eigen::Vector3d ba_true(0.04, -0.02, 0.03), bg_true(0.001, 0.002, -0.0015);
  const Samples s = sample(tr, t0, t1, ba_true, bg_true);
  // Linearised at zero bias: the factor's first-order correction has to carry the true bias.
  const ImuPreintegration pre = integrate(s, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  auto pose_of = [&](double t) {
    Eigen::Matrix<double, 7, 1> x;
    x.head<3>() = tr.p(t);
    x.tail<4>() = Eigen::Quaterniond(tr.r(t)).coeffs();
    return x;
  };
  auto motion_of = [&](double t) {
    Eigen::Matrix<double, 9, 1> x;
    x << tr.v(t), ba_true, bg_true;
    return x;
  };
  Eigen::Matrix<double, 7, 1> pi = pose_of(t0), pj = pose_of(t1);
  Eigen::Matrix<double, 9, 1> mi = motion_of(t0), mj = motion_of(t1);
  const ImuFactor factor(pre, kGravity);
  Eigen::Matrix<double, 15, 1> r;
  ASSERT_TRUE(factor(pi.data(), mi.data(), pj.data(), mj.data(), r.data()));
  // Whitened: at the truth (biases 0.04 m/s^2, 2 mrad/s off the linearisation point) well
  // inside one sigma.
  std::printf("[ imu factor ] whitened residual at the truth %.3f (15 dof)\n", r.norm());
  EXPECT_LT(r.norm(), 1.0);

  // Keyframe i held (pose, velocity, biases), j perturbed by metres and degrees: the solve puts
  // j where the preintegration, corrected to i's biases, says, which is the truth.
  Eigen::Matrix<double, 7, 1> pj0 = pj;
  pj0.head<3>() += Eigen::Vector3d(1.5, -2.0, 0.7);
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, 0.2, 0.9).normalized();
  pj0.tail<4>() =
      (Eigen::Quaterniond(pj.tail<4>()) * Eigen::Quaterniond(Eigen::AngleAxisd(0.1, axis)))
          .coeffs();
  Eigen::Matrix<double, 9, 1> mj0 = mj;
  mj0.head<3>() += Eigen::Vector3d(0.5, 0.3, -0.2);
  mj0.tail<6>().setZero();
  ceres::Problem problem;
  problem.AddParameterBlock(
      pi.data(), 7,
      new ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>());
  problem.AddParameterBlock(
      pj0.data(), 7,
      new ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>());
  problem.AddResidualBlock(ImuFactor::create(pre, kGravity), nullptr, pi.data(), mi.data(),
                           pj0.data(), mj0.data());
  problem.SetParameterBlockConstant(pi.data());
  problem.SetParameterBlockConstant(mi.data());
  ceres::Solver::Options options;
  options.max_num_iterations = 50;
  options.function_tolerance = 1e-16;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-16;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.FullReport();
  const double e_p = (pj0.head<3>() - pj.head<3>()).norm();
  const double e_v = (mj0.head<3>() - mj.head<3>()).norm();
  const double e_r =
      Eigen::Quaterniond(pj0.tail<4>()).angularDistance(Eigen::Quaterniond(pj.tail<4>()));
  std::printf("[ imu factor solve ] %d iterations, keyframe j off by %.2e m, %.2e m/s, %.2e rad\n",
              static_cast<int>(summary.iterations.size()), e_p, e_v, e_r);
  // The first-order bias correction over 0.04 m/s^2 and 2 mrad/s, the integration's own error.
  EXPECT_LT(e_p, 1e-3);
  EXPECT_LT(e_v, 1e-3);
  EXPECT_LT(e_r, 1e-5);
  EXPECT_LT((mj0.tail<6>() - mi.tail<6>()).norm(), 1e-6);  // the random walk's mean
}

// Real bytes: the MTi recording of ../shared/data (47.5 s at 100 Hz, hand-held, rates up to
// 5.5 rad/s). Its gyros preintegrated over 1 s windows turn as the device's own attitude output
// (its AHRS filter, gyros plus accelerometer and magnetometer corrections) says.
TEST(ImuPreintegration, RealXsensRotationFollowsTheDevicesAttitude) {
  const std::string rel =
      "xsens_mtdata2/markvilar_20260503_204234_xsensmti_with_gnss_recording.bin.gz";
  CANYON_REQUIRE_SHARED(rel);
  auto bin = read_file(canyon::testing::shared_data(rel));
  ASSERT_TRUE(bin.ok());
  struct Sink : xsens::XsensSink {
    void on_mtdata2(const xsens::MtData2& m) override {
      if (!m.has(xsens::DataType::kSampleTimeFine) || !m.has(xsens::DataType::kRateOfTurn) ||
          !m.has(xsens::DataType::kQuaternion)) {
        return;
      }
      samples.push_back(xsens::to_imu_sample(m, 0));
      stf.push_back(m.sample_time_fine);
    }
    std::vector<ImuSample> samples;
    std::vector<std::uint32_t> stf;
  } sink;
  xsens::XsensParser parser(&sink);
  parser.feed(std::as_bytes(std::span(bin->data(), bin->size())));
  ASSERT_GT(sink.samples.size(), 4000u);
  std::vector<double> err_deg, turn_deg;
  const std::size_t window = 100;
  for (std::size_t i = 0; i + window < sink.samples.size(); i += window / 2) {
    ImuPreintegration pre(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
    for (std::size_t k = i; k < i + window; ++k) {
      const double dt = static_cast<double>(sink.stf[k + 1] - sink.stf[k]) * 1e-4;
      pre.integrate(sink.samples[k].accel_m_s2, sink.samples[k].gyro_rad_s,
                    sink.samples[k + 1].accel_m_s2, sink.samples[k + 1].gyro_rad_s, dt);
    }
    const Eigen::Matrix3d device =
        (sink.samples[i].attitude.conjugate() * sink.samples[i + window].attitude)
            .toRotationMatrix();
    err_deg.push_back(so3_log(pre.delta_r().transpose() * device).norm() * 180.0 / M_PI);
    turn_deg.push_back(so3_log(device).norm() * 180.0 / M_PI);
  }
  auto quantile = [](std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
  };
  // The windows that turn (the rest are at rest, where the error is the gyro bias, zero here).
  std::vector<double> turning_err, turning_rel;
  for (std::size_t k = 0; k < err_deg.size(); ++k) {
    if (turn_deg[k] < 10.0) continue;
    turning_err.push_back(err_deg[k]);
    turning_rel.push_back(err_deg[k] / turn_deg[k]);
  }
  ASSERT_GE(turning_err.size(), 5u);
  std::printf(
      "[ xsens mti ] %zu windows of 1 s, %zu turning > 10 deg (max %.1f deg): "
      "preintegrated vs device attitude %.2f deg median (%.1f %% of the turn), %.2f deg "
      "max; at rest %.2f deg median\n",
      err_deg.size(), turning_err.size(), quantile(turn_deg, 1.0), quantile(turning_err, 0.5),
      100.0 * quantile(turning_rel, 0.5), quantile(turning_err, 1.0), quantile(err_deg, 0.5));
  EXPECT_LT(quantile(turning_rel, 0.5), 0.03);
  EXPECT_LT(quantile(turning_err, 1.0), 3.0);
  EXPECT_LT(quantile(err_deg, 0.5), 1.0);
}

}  // namespace
}  // namespace canyon::fusion
