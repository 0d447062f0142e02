// Seed B's visual landmark factor (core/fusion/visual_factor.h) and the landmarks in the fusion
// window (SlidingWindow::add_visual): the factor's automatic Jacobians against central
// differences on the pose manifold at random states; then a synthetic street (8 m/s, a gentle
// weave, 150 static points on two facades and the road) seen by a 1920 x 1200, fx 1086 pinhole at
// 1 px noise, with a noisy, biased 200 Hz IMU and only the first keyframe's prior (no GNSS): the
// window's visual-inertial drift is measured against its IMU-only dead reckoning, with 10 % of the
// observations replaced by wrong pixels (against least squares on the same data), against the
// noise at the true state, and the marginalized 10-keyframe window against the batch of all
// keyframes.
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <span>
#include <vector>

#include "core/fusion/sliding_window.h"
#include "core/fusion/visual_factor.h"
#include "fusion_test_motion.h"
#include "tests/unit/cost_jacobian_check.h"

namespace canyon::fusion {
namespace {

// The factor's Jacobians (the two poses through the manifold's Plus Jacobian) against
// Richardson-extrapolated central differences; the largest |difference| over the block's largest
// |entry| (at least 1e-3 of the whitened residual's unit), per block. Steps: 1 cm, 1 mrad of
// quaternion tangent, 1e-4 of the ray and of the inverse depth (0.02 ... 0.2 /m).
std::vector<double> jacobian_errors(const ceres::CostFunction& cost,
                                    std::vector<std::vector<double>> params) {
  testing::JacobianCheck check;
  check.is_pose = [](std::size_t, int size) { return size == 7; };
  check.step = [](std::size_t, int k, bool pose) { return pose ? (k < 3 ? 1e-2 : 1e-3) : 1e-4; };
  check.floor = 1e-3;
  return testing::jacobian_errors(cost, std::move(params), check);
}

std::vector<double> pose_vector(const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  return {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
}

Eigen::Quaterniond random_rotation(std::mt19937* rng, double max_angle_rad) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(u(*rng), u(*rng), u(*rng)).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(max_angle_rad * u(*rng), axis));
}

TEST(VisualFactor, JacobiansMatchCentralDifferencesAtRandomStates) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double worst = 0.0;
  for (int trial = 0; trial < 50; ++trial) {
    CameraExtrinsic e;
    e.camera_to_body = random_rotation(&rng, M_PI);
    e.camera_in_body_m = Eigen::Vector3d(u(rng), u(rng), u(rng));
    // The anchor camera somewhere, the landmark 5-50 m in front of it, the observer a few metres
    // on and turned a little, so the landmark stays in front of it.
    const Eigen::Quaterniond qa = random_rotation(&rng, M_PI);
    const Eigen::Vector3d pa(20.0 * u(rng), 20.0 * u(rng), 2.0 * u(rng));
    const double depth = 27.5 + 22.5 * u(rng);
    const Eigen::Vector2d axy(0.6 * u(rng), 0.4 * u(rng));
    const Eigen::Quaterniond q_wc_a = qa * e.camera_to_body;
    const Eigen::Vector3d c_a = pa + qa * e.camera_in_body_m;
    const Eigen::Vector3d p_w = c_a + q_wc_a * (depth * Eigen::Vector3d(axy.x(), axy.y(), 1.0));
    const Eigen::Quaterniond q_wc_j = q_wc_a * random_rotation(&rng, 0.2);
    const Eigen::Vector3d c_j = c_a + q_wc_a * Eigen::Vector3d(2.0 * u(rng), u(rng), 4.0 * u(rng));
    const Eigen::Quaterniond qj = q_wc_j * e.camera_to_body.conjugate();
    const Eigen::Vector3d pj = c_j - qj * e.camera_in_body_m;
    const Eigen::Vector3d p_cj = q_wc_j.conjugate() * (p_w - c_j);
    ASSERT_GT(p_cj.z(), 1.0);
    const Eigen::Vector2d obs =
        Eigen::Vector2d(p_cj.x() / p_cj.z(), p_cj.y() / p_cj.z()) + 2e-3 * Eigen::Vector2d::Ones();
    const std::unique_ptr<ceres::CostFunction> c(VisualFactor::create(obs, e, 1.5 / 1086.0));
    ASSERT_EQ(c->num_residuals(), 2);
    const auto err = jacobian_errors(
        *c, {pose_vector(pa, qa), pose_vector(pj, qj), {axy.x(), axy.y(), 1.0 / depth}});
    for (std::size_t b = 0; b < err.size(); ++b) {
      EXPECT_LT(err[b], 1e-6) << "trial " << trial << " block " << b;
      worst = std::max(worst, err[b]);
    }
  }
  std::printf("[ visual ] worst relative Jacobian error over 50 random states: %.2e\n", worst);
}

// The analytic Jacobians (VisualFactor::create) against the automatic ones (create_autodiff) in
// the ambient coordinates, residuals too, at random states whose quaternions are scaled off the
// unit sphere by up to 10 % (Ceres evaluates at whatever the blocks hold): the same function
// differentiated two ways agrees to rounding.
TEST(VisualFactor, AnalyticJacobiansEqualTheAutomaticOnes) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double worst = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    CameraExtrinsic e;
    e.camera_to_body = random_rotation(&rng, M_PI);
    e.camera_in_body_m = Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Quaterniond qa = random_rotation(&rng, M_PI), qj = random_rotation(&rng, M_PI);
    std::vector<double> a = pose_vector(Eigen::Vector3d(5 * u(rng), 5 * u(rng), u(rng)), qa);
    std::vector<double> j = pose_vector(Eigen::Vector3d(5 * u(rng), 5 * u(rng), u(rng)), qj);
    for (int k = 3; k < 7; ++k) {
      a[static_cast<std::size_t>(k)] *= 1.0 + 0.1 * u(rng);
      j[static_cast<std::size_t>(k)] *= 1.0 + 0.1 * u(rng);
    }
    const std::vector<double> lm{0.5 * u(rng), 0.5 * u(rng), 0.1 + 0.09 * u(rng)};
    const Eigen::Vector2d obs(0.3 * u(rng), 0.2 * u(rng));
    const std::unique_ptr<ceres::CostFunction> an(VisualFactor::create(obs, e, 1e-3));
    const std::unique_ptr<ceres::CostFunction> ad(VisualFactor::create_autodiff(obs, e, 1e-3));
    const double* params[3] = {a.data(), j.data(), lm.data()};
    std::array<double, 2> r_an{}, r_ad{};
    std::array<std::array<double, 14>, 2> j_an{}, j_ad{};
    std::array<double, 6> l_an{}, l_ad{};
    double* jac_an[3] = {j_an[0].data(), j_an[1].data(), l_an.data()};
    double* jac_ad[3] = {j_ad[0].data(), j_ad[1].data(), l_ad.data()};
    ASSERT_TRUE(an->Evaluate(params, r_an.data(), jac_an));
    ASSERT_TRUE(ad->Evaluate(params, r_ad.data(), jac_ad));
    auto rel = [](std::span<const double> x, std::span<const double> y) {
      double d = 0.0, m = 1e-12;
      for (std::size_t i = 0; i < x.size(); ++i) {
        d = std::max(d, std::fabs(x[i] - y[i]));
        m = std::max(m, std::fabs(y[i]));
      }
      return d / m;
    };
    for (const double err :
         {rel(r_an, r_ad), rel(j_an[0], j_ad[0]), rel(j_an[1], j_ad[1]), rel(l_an, l_ad)}) {
      EXPECT_LT(err, 1e-9) << "trial " << trial;
      worst = std::max(worst, err);
    }
  }
  std::printf("[ visual ] analytic vs automatic Jacobians, 200 states: worst relative %.2e\n",
              worst);
}

// A street drive: 6-10 m/s along x (speeding up and slowing down at up to 1.1 m/s^2: a VIO's
// scale needs the accelerometer to see something), weaving 1.5 m, a little roll and pitch.
struct Street {
  Eigen::Vector3d p(double t) const {
    return {8.0 * t + 3.0 * std::sin(0.6 * t), 1.5 * std::sin(0.3 * t),
            1.5 + 0.1 * std::sin(0.5 * t)};
  }
  Eigen::Vector3d a(double t) const {
    return {-1.08 * std::sin(0.6 * t), -0.135 * std::sin(0.3 * t), -0.025 * std::sin(0.5 * t)};
  }
  Eigen::Vector3d v(double t) const {
    return {8.0 + 1.8 * std::cos(0.6 * t), 0.45 * std::cos(0.3 * t), 0.05 * std::cos(0.5 * t)};
  }
  Eigen::Vector3d phi(double t) const {
    return {0.02 * std::sin(0.9 * t), 0.015 * std::cos(0.7 * t), 0.056 * std::cos(0.3 * t)};
  }
  Eigen::Vector3d phi_dot(double t) const {
    return {0.018 * std::cos(0.9 * t), -0.0105 * std::sin(0.7 * t), -0.0168 * std::sin(0.3 * t)};
  }
  Eigen::Matrix3d r(double t) const { return so3_exp(phi(t)); }
  Eigen::Vector3d gyro(double t) const { return so3_right_jacobian(phi(t)) * phi_dot(t); }
  Eigen::Vector3d accel(double t) const { return r(t).transpose() * (a(t) - kGravity); }
};

// 150 static points: 55 on each facade (y = +-9 m, 0-12 m high), 40 on the road (z = 0).
std::vector<Eigen::Vector3d> street_points() {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> x(0.0, 190.0), h(0.0, 12.0), w(-6.0, 6.0);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 55; ++i) pts.emplace_back(x(rng), 9.0, h(rng));
  for (int i = 0; i < 55; ++i) pts.emplace_back(x(rng), -9.0, h(rng));
  for (int i = 0; i < 40; ++i) pts.emplace_back(x(rng), w(rng), 0.0);
  return pts;
}

// The test's own pinhole (UrbanNav-like: 1920 x 1200, fx = fy = 1086, principal point centred).
constexpr double kFx = 1086.0, kCx = 960.0, kCy = 600.0;
constexpr int kWidth = 1920, kHeight = 1200;

CameraExtrinsic street_camera() {
  CameraExtrinsic e = WindowOptions{}.camera;  // looking along the body's x, level
  // A little pitched down, as a dashboard camera is, mounted ahead and above the IMU.
  e.camera_to_body =
      e.camera_to_body * Eigen::Quaterniond(Eigen::AngleAxisd(-0.05, Eigen::Vector3d::UnitX()));
  e.camera_in_body_m = Eigen::Vector3d(0.8, 0.1, 0.4);
  return e;
}

struct VioConfig {
  bool vision = true;
  double outlier_fraction = 0.0;
  int max_keyframes = 10;
  double loss_px = 3.0, outlier_px = 6.0, gate_px = 30.0;
  int solve_every = 1;  // keyframes between solves (the batch: every third)
};

struct VioRun {
  double final_error_m = 0.0, distance_m = 0.0;
  double max_error_m = 0.0;
  int landmarks_max = 0, residuals = 0, outliers_dropped = 0, landmarks_dropped = 0;
  int wrong_observations = 0;
  // Whitened reprojection residuals at the true state (the true landmark depth, the noisy anchor
  // observation replaced by its true value): sum of squares and degrees of freedom.
  double truth_chi2 = 0.0, truth_chi2_noisy_anchor = 0.0;
  int truth_dof = 0;
  KeyframeState last;
};

constexpr int kKeyframes = 30;
constexpr double kKeyframeDt_s = 0.5;

VioRun run_vio(const VioConfig& cfg) {
  const Street tr;
  const Eigen::Vector3d ba(0.03, -0.02, 0.04), bg(0.002, -0.0015, 0.001);
  std::mt19937 rng(23);
  std::mt19937 pix_rng(29);
  std::normal_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  WindowOptions o;
  o.max_keyframes = cfg.max_keyframes;
  o.max_solver_time_s = kNoSolverBudget_s;
  if (cfg.max_keyframes == 0) o.max_iterations = 50;
  const double pix_sigma = 1.0;
  o.camera = street_camera();
  o.camera_focal_px = kFx;
  o.visual_sigma_px = 1.0;
  o.visual_loss_px = cfg.loss_px;
  o.visual_outlier_px = cfg.outlier_px;
  o.visual_gate_px = cfg.gate_px;
  SlidingWindow w(o);
  KeyframeState first;
  for (int i = 0; i < 3; ++i) {
    first.pose[i] = tr.p(0)(i);
    first.motion[i] = tr.v(0)(i) + 0.1 * unit(rng);
  }
  const Eigen::Quaterniond q0(tr.r(0));
  first.pose[3] = q0.x();
  first.pose[4] = q0.y();
  first.pose[5] = q0.z();
  first.pose[6] = q0.w();
  KeyframePrior prior;  // the weak first prior: 1 m, 0.1 rad, 0.5 m/s, biases 0.1 / 0.002
  w.start(first, prior);
  const std::vector<Eigen::Vector3d> pts = street_points();
  const CameraExtrinsic cam = o.camera;
  const double sigma_n = 1.0 / kFx;
  VioRun out;
  // Each point's first observation (its true normalized coordinates) and the keyframe's truth.
  std::map<std::size_t, std::pair<Eigen::Vector2d, double>> first_seen;  // xy, t
  std::map<std::size_t, Eigen::Vector2d> first_noisy;
  auto observe = [&](double t, std::vector<VisualObservation>* obs) {
    const Eigen::Matrix3d r_wb = tr.r(t);
    const Eigen::Matrix3d r_wc = r_wb * cam.camera_to_body.toRotationMatrix();
    const Eigen::Vector3d c = tr.p(t) + r_wb * cam.camera_in_body_m;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3d pc = r_wc.transpose() * (pts[i] - c);
      if (pc.z() < 1.0 || pc.z() > 60.0) continue;
      const double u = kFx * pc.x() / pc.z() + kCx, v = kFx * pc.y() / pc.z() + kCy;
      if (u < 0 || v < 0 || u >= kWidth || v >= kHeight) continue;
      const Eigen::Vector2d xy_true(pc.x() / pc.z(), pc.y() / pc.z());
      double un = u + pix_sigma * unit(pix_rng), vn = v + pix_sigma * unit(pix_rng);
      if (uni(pix_rng) < cfg.outlier_fraction) {
        un = uni(pix_rng) * kWidth;
        vn = uni(pix_rng) * kHeight;
        ++out.wrong_observations;
      } else if (first_seen.contains(i)) {
        // The residual at the truth: the true landmark (its true ray and inverse depth in the
        // camera that saw it first) through the true poses.
        const auto& [axy, ta] = first_seen[i];
        const Eigen::Matrix3d r_wa = tr.r(ta);
        const Eigen::Vector3d ca = tr.p(ta) + r_wa * cam.camera_in_body_m;
        const double depth =
            ((r_wa * cam.camera_to_body.toRotationMatrix()).transpose() * (pts[i] - ca)).z();
        const Eigen::Quaterniond qa(r_wa), qj(r_wb);
        const std::vector<double> pa = pose_vector(tr.p(ta), qa), pj = pose_vector(tr.p(t), qj);
        const std::array<double, 3> lm{axy.x(), axy.y(), 1.0 / depth};
        const VisualFactor f(Eigen::Vector2d((un - kCx) / kFx, (vn - kCy) / kFx), cam, sigma_n);
        Eigen::Vector2d res;
        f(pa.data(), pj.data(), lm.data(), res.data());
        out.truth_chi2 += res.squaredNorm();
        out.truth_dof += 2;
        // VINS-Mono's model: the ray fixed at the anchor's noisy observation.
        const std::array<double, 3> lm_vins{first_noisy[i].x(), first_noisy[i].y(), 1.0 / depth};
        f(pa.data(), pj.data(), lm_vins.data(), res.data());
        out.truth_chi2_noisy_anchor += res.squaredNorm();
      } else {
        // The first sighting: the anchor factor's residual at the true ray.
        const AnchorFactor f(xy_true, sigma_n);
        const std::array<double, 3> lm{(un - kCx) / kFx, (vn - kCy) / kFx, 1.0};
        Eigen::Vector2d res;
        f(lm.data(), res.data());
        out.truth_chi2 += res.squaredNorm();
        out.truth_dof += 2;
      }
      if (!first_seen.contains(i)) {
        first_seen[i] = {xy_true, t};
        first_noisy[i] = Eigen::Vector2d((un - kCx) / kFx, (vn - kCy) / kFx);
      }
      obs->push_back({i, Eigen::Vector2d((un - kCx) / kFx, (vn - kCy) / kFx)});
    }
  };
  if (cfg.vision) {
    std::vector<VisualObservation> obs;
    observe(0.0, &obs);
    w.add_visual(obs);
  }
  for (int k = 1; k <= kKeyframes; ++k) {
    const double t0 = (k - 1) * kKeyframeDt_s, t1 = k * kKeyframeDt_s;
    const Samples s = sample(tr, t0, t1, ba, bg, &rng);
    ImuPreintegration pre(w.newest().accel_bias(), w.newest().gyro_bias());
    for (std::size_t i = 0; i + 1 < s.accel.size(); ++i)
      pre.integrate(s.accel[i], s.gyro[i], s.accel[i + 1], s.gyro[i + 1], s.dt);
    w.add_keyframe(t1, pre);
    if (cfg.vision) {
      std::vector<VisualObservation> obs;
      observe(t1, &obs);
      w.add_visual(obs);
    }
    if (k % cfg.solve_every != 0 && k != kKeyframes) continue;
    const SolveReport r = w.solve();
    EXPECT_TRUE(r.usable) << k;
    out.landmarks_max = std::max(out.landmarks_max, r.n_landmarks);
    out.residuals += r.n_visual_residuals;
    out.outliers_dropped += r.n_visual_outliers;
    out.landmarks_dropped += r.n_landmarks_dropped;
    out.max_error_m = std::max(out.max_error_m, (w.newest().position() - tr.p(t1)).norm());
  }
  const double t_end = kKeyframes * kKeyframeDt_s;
  out.final_error_m = (w.newest().position() - tr.p(t_end)).norm();
  out.distance_m = 0.0;
  for (int i = 0; i < 300; ++i) {
    out.distance_m += (tr.p(t_end * (i + 1) / 300.0) - tr.p(t_end * i / 300.0)).norm();
  }
  out.last = w.newest();
  return out;
}

double per_100m(const VioRun& r) { return 100.0 * r.final_error_m / r.distance_m; }

TEST(VisualWindow, VioDriftIsSmallAndFarBelowImuDeadReckoning) {
  const VioRun vio = run_vio({});
  VioConfig imu_cfg;
  imu_cfg.vision = false;
  const VioRun imu = run_vio(imu_cfg);
  std::printf(
      "[ vio ] %.0f m in %.0f s: VIO final error %.3f m (%.2f m / 100 m, max %.3f m), "
      "IMU-only %.3f m (%.2f m / 100 m); up to %d landmarks, %d visual residuals, %d "
      "observations dropped\n",
      vio.distance_m, kKeyframes * kKeyframeDt_s, vio.final_error_m, per_100m(vio), vio.max_error_m,
      imu.final_error_m, per_100m(imu), vio.landmarks_max, vio.residuals, vio.outliers_dropped);
  EXPECT_GT(vio.landmarks_max, 40);
  // A VIO at 1 px drifts ~0.1-1.5 % of the distance (VINS-Mono's figures on KITTI-like
  // drives); the IMU alone, with its unknown 0.05 m/s^2 accelerometer and 2.7 mrad/s gyro bias,
  // metres.
  EXPECT_LT(per_100m(vio), 1.5);
  EXPECT_LT(vio.final_error_m, 0.1 * imu.final_error_m);
}

TEST(VisualWindow, RobustLossKeepsTheDriftWithTenPercentWrongObservations) {
  VioConfig bad;
  bad.outlier_fraction = 0.1;
  const VioRun robust = run_vio(bad);
  // The same data without the robust loss, the gate and the outlier test.
  VioConfig plain = bad;
  plain.loss_px = plain.outlier_px = plain.gate_px = 1e9;
  const VioRun least_squares = run_vio(plain);
  std::printf(
      "[ vio ] 10 %% wrong pixels (%d): final error %.3f m (%.2f m / 100 m), %d observations "
      "and %d landmarks dropped; without the robust loss and the outlier tests %.3f m (%.2f "
      "m / 100 m)\n",
      robust.wrong_observations, robust.final_error_m, per_100m(robust), robust.outliers_dropped,
      robust.landmarks_dropped, least_squares.final_error_m, per_100m(least_squares));
  EXPECT_GT(robust.wrong_observations, 100);
  EXPECT_GT(robust.outliers_dropped, 20);
  EXPECT_LT(per_100m(robust), 2.5);
  EXPECT_LT(robust.final_error_m, 0.5 * least_squares.final_error_m);
}

TEST(VisualWindow, ResidualsAtTheTrueStateMatchTheNoise) {
  const VioRun r = run_vio({});
  const double chi2_dof = r.truth_chi2 / r.truth_dof;
  std::printf(
      "[ vio ] reprojection chi-square at the truth: %.3f per dof over %d dof (%.3f with the "
      "ray held at the anchor's noisy observation, VINS-Mono's model)\n",
      chi2_dof, r.truth_dof, r.truth_chi2_noisy_anchor / r.truth_dof);
  ASSERT_GT(r.truth_dof, 1000);
  // 1 px noise whitened by 1 px / fx: chi-square per dof 1 within 4 standard deviations.
  EXPECT_NEAR(chi2_dof, 1.0, 4.0 * std::sqrt(2.0 / r.truth_dof));
}

// The marginalization (anchors moving to the next keyframe, keyframe 0's observations dropped,
// the prior on keyframe 1 alone) against the batch of all 31 keyframes and every observation:
// the window loses one observation per landmark and marginalization and linearizes the prior
// once, so it may be a little worse than the batch, not drift away from it.
TEST(VisualWindow, MarginalizedWindowStaysNearTheBatch) {
  VioConfig batch_cfg;
  batch_cfg.max_keyframes = 0;
  batch_cfg.solve_every = 3;
  const VioRun batch = run_vio(batch_cfg);
  const VioRun window = run_vio({});
  const double d = (window.last.position() - batch.last.position()).norm();
  std::printf(
      "[ vio ] final errors: marginalized 10-keyframe window %.3f m, the %d-keyframe batch "
      "%.3f m (%.3f m apart)\n",
      window.final_error_m, kKeyframes + 1, batch.final_error_m, d);
  EXPECT_LT(window.final_error_m, 1.5 * batch.final_error_m);
  EXPECT_LT(per_100m(batch), 1.5);
}

}  // namespace
}  // namespace canyon::fusion
