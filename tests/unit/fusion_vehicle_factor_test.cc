// The vehicle's non-holonomic constraint (core/fusion/vehicle_factor.h): its Jacobians (automatic)
// against central differences on the pose manifold, its residual against the vehicle velocity
// computed here from the frames, and in the window: a lateral velocity cannot stand against it,
// while without it the IMU alone keeps the lateral velocity it was started with.
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>

#include "core/fusion/lio.h"
#include "core/fusion/sliding_window.h"
#include "core/fusion/vehicle_factor.h"

namespace canyon::fusion {
namespace {

using PoseManifold =
    ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;

// The IMU mounted yawed 90 deg and rolled 180 deg in the vehicle, 1.2 m ahead of its origin.
VehicleConstraint mounted(double lateral_sigma, double vertical_sigma) {
  VehicleConstraint c;
  c.imu_R_vehicle = (Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()) *
                     Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
                        .toRotationMatrix();
  c.imu_p_vehicle_m = Eigen::Vector3d(-0.3, -1.2, 0.4);
  c.body_rate_rad_s = Eigen::Vector3d(0.02, -0.01, 0.3);
  c.lateral_sigma_m_s = lateral_sigma;
  c.vertical_sigma_m_s = vertical_sigma;
  return c;
}

std::array<double, 7> pose_of(const Eigen::Quaterniond& q, const Eigen::Vector3d& p) {
  return {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
}

TEST(VehicleVelocityFactor, JacobiansMatchCentralDifferences) {
  const VehicleConstraint c = mounted(0.05, 0.2);
  std::unique_ptr<ceres::CostFunction> cost(VehicleVelocityFactor::create(c));
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  const PoseManifold manifold;
  for (int trial = 0; trial < 5; ++trial) {
    const Eigen::Quaterniond q = Eigen::Quaterniond(
        Eigen::AngleAxisd(3.0 * n(rng), Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized()));
    std::array<double, 7> pose = pose_of(q, Eigen::Vector3d(100 * n(rng), 50 * n(rng), n(rng)));
    std::array<double, 9> motion{};
    for (int i = 0; i < 9; ++i) motion[i] = (i < 3 ? 8.0 : 0.05) * n(rng);
    const double* params[] = {pose.data(), motion.data()};
    Eigen::Matrix<double, 2, 7, Eigen::RowMajor> j_pose;
    Eigen::Matrix<double, 2, 9, Eigen::RowMajor> j_motion;
    double* jac[] = {j_pose.data(), j_motion.data()};
    Eigen::Vector2d r;
    ASSERT_TRUE(cost->Evaluate(params, r.data(), jac));
    Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus;
    manifold.PlusJacobian(pose.data(), plus.data());
    const Eigen::Matrix<double, 2, 6> analytic_pose = j_pose * plus;
    // Central differences: the pose through the manifold's Plus, the motion directly.
    const double h = 1e-6;
    Eigen::Matrix<double, 2, 6> numeric_pose;
    for (int k = 0; k < 6; ++k) {
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      std::array<double, 7> pp, pm;
      d(k) = h;
      manifold.Plus(pose.data(), d.data(), pp.data());
      d(k) = -h;
      manifold.Plus(pose.data(), d.data(), pm.data());
      Eigen::Vector2d rp, rm;
      const double* a[] = {pp.data(), motion.data()};
      const double* b[] = {pm.data(), motion.data()};
      cost->Evaluate(a, rp.data(), nullptr);
      cost->Evaluate(b, rm.data(), nullptr);
      numeric_pose.col(k) = (rp - rm) / (2.0 * h);
    }
    Eigen::Matrix<double, 2, 9> numeric_motion;
    for (int k = 0; k < 9; ++k) {
      std::array<double, 9> mp = motion, mm = motion;
      mp[k] += h;
      mm[k] -= h;
      Eigen::Vector2d rp, rm;
      const double* a[] = {pose.data(), mp.data()};
      const double* b[] = {pose.data(), mm.data()};
      cost->Evaluate(a, rp.data(), nullptr);
      cost->Evaluate(b, rm.data(), nullptr);
      numeric_motion.col(k) = (rp - rm) / (2.0 * h);
    }
    EXPECT_LE((analytic_pose - numeric_pose).norm(), 1e-6 * numeric_pose.norm()) << trial;
    EXPECT_LE((Eigen::Matrix<double, 2, 9>(j_motion) - numeric_motion).norm(),
              1e-6 * numeric_motion.norm())
        << trial;
  }
}

// The residual is the vehicle origin's lateral and vertical velocity over their sigmas: zero for
// a vehicle driving forward (the IMU, ahead of the origin, swings sideways in the turn), v / sigma
// for one sliding sideways or climbing off its road.
TEST(VehicleVelocityFactor, ForwardMotionSatisfiesItLateralMotionCannot) {
  const VehicleConstraint c = mounted(0.05, 0.2);
  const VehicleVelocityFactor f(c);
  const Eigen::Quaterniond world_q_imu(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
                                       Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitY()));
  const std::array<double, 7> pose = pose_of(world_q_imu, Eigen::Vector3d(10, 20, 3));
  const Eigen::Matrix3d world_r_vehicle = world_q_imu.toRotationMatrix() * c.imu_R_vehicle;
  // The IMU's world velocity for a vehicle origin moving at u (vehicle frame): the origin's
  // velocity less the rotation's swing of the lever arm.
  auto imu_velocity = [&](const Eigen::Vector3d& u) {
    return Eigen::Vector3d(world_r_vehicle * u -
                           world_q_imu * c.body_rate_rad_s.cross(c.imu_p_vehicle_m));
  };
  auto residual = [&](const Eigen::Vector3d& u) {
    std::array<double, 9> motion{};
    const Eigen::Vector3d v = imu_velocity(u);
    for (int i = 0; i < 3; ++i) motion[i] = v(i);
    Eigen::Vector2d r;
    f(pose.data(), motion.data(), r.data());
    return r;
  };
  EXPECT_LT(residual(Eigen::Vector3d(12.0, 0.0, 0.0)).norm(), 1e-12);
  EXPECT_LT(residual(Eigen::Vector3d(-3.0, 0.0, 0.0)).norm(), 1e-12);
  const Eigen::Vector2d lateral = residual(Eigen::Vector3d(12.0, 0.4, 0.0));
  EXPECT_NEAR(lateral(0), 0.4 / 0.05, 1e-9);
  EXPECT_NEAR(lateral(1), 0.0, 1e-9);
  const Eigen::Vector2d vertical = residual(Eigen::Vector3d(12.0, 0.0, -0.3));
  EXPECT_NEAR(vertical(0), 0.0, 1e-9);
  EXPECT_NEAR(vertical(1), -0.3 / 0.2, 1e-9);
  // A sigma of 0 drops its row.
  const VehicleVelocityFactor lateral_only(mounted(0.05, 0.0));
  std::array<double, 9> motion{};
  const Eigen::Vector3d v = imu_velocity(Eigen::Vector3d(12.0, 0.4, -0.3));
  for (int i = 0; i < 3; ++i) motion[i] = v(i);
  Eigen::Vector2d r;
  lateral_only(pose.data(), motion.data(), r.data());
  EXPECT_NEAR(r(0), 0.4 / 0.05, 1e-9);
  EXPECT_EQ(r(1), 0.0);
}

// A level vehicle coasting east at 10 m/s (the IMU reads gravity alone), started in the window
// with a wrong 0.5 m/s northward (lateral) velocity, a loose velocity prior and a tight attitude
// one (with a free heading the vehicle could turn onto the velocity instead). The IMU cannot
// tell a constant velocity error from the truth: without the constraint the window keeps it; with
// it, and through the marginalization of 40 keyframes into a 10-keyframe window, the lateral
// velocity goes and the forward speed is left alone.
TEST(VehicleVelocityFactor, TheWindowCannotKeepALateralVelocity) {
  auto run = [](bool constrained) {
    WindowOptions wo;
    wo.max_solver_time_s = kNoSolverBudget_s;
    SlidingWindow w(wo);
    KeyframeState s;
    s.motion[0] = 10.0;
    s.motion[1] = 0.5;  // wrong: the vehicle heads east
    KeyframePrior prior;
    prior.velocity_m_s = 1.0;
    prior.attitude_rad = 1e-3;  // the heading known (a LIO's map): the velocity must turn
    w.start(s, prior);
    const Eigen::Vector3d f(0.0, 0.0, wo.gravity_m_s2), zero = Eigen::Vector3d::Zero();
    for (int k = 1; k <= 40; ++k) {
      ImuPreintegration pre(w.newest().accel_bias(), w.newest().gyro_bias());
      for (int i = 0; i < 10; ++i) pre.integrate(f, zero, f, zero, 0.01);
      w.add_keyframe(0.1 * k, pre);
      if (constrained) {
        VehicleConstraint c;
        c.lateral_sigma_m_s = 0.01;
        w.set_vehicle_constraint(c);
      }
      EXPECT_TRUE(w.solve().usable);
    }
    return w.newest().velocity();
  };
  const Eigen::Vector3d free = run(false), held = run(true);
  EXPECT_GT(free.y(), 0.4);
  EXPECT_LT(std::abs(held.y()), 0.05);
  EXPECT_NEAR(held.x(), 10.0, 0.05);
}

// A LIO started at rest with the real TST drive's first CR-WLS Doppler velocity (0.05 m/s across
// the AHRS heading: 5 sigma of the constraint; 0.42 m/s vertical; sigma 1.03 m/s): the start solve
// must converge, where the constraint is met by moving that loose velocity, not by tilting the
// window. On the real drive the window's 10 iterations stopped half way with a 2.3 deg tilt
// (gravity turned into the lateral velocity), the first map slot froze it and the accelerometer
// bias took 0.36 m/s^2 of gravity (LIO-aided CR-WLS on TST 49 m instead of 7.35 m). Here the
// truncated solve's path tilts less (the real IMU's noise is not simulated), but it stops short
// of the optimum all the same.
TEST(VehicleVelocityFactor, LioStartSolveConvergesAtRestWithALooseGnssVelocity) {
  struct Start {
    double tilt_deg, cost;
    int iterations;
  };
  auto start = [](int start_iterations) {
    LioOptions o;  // the constraint on (lateral 0.01 m/s)
    o.start_iterations = start_iterations;
    o.window.max_solver_time_s = kNoSolverBudget_s;
    LioEstimator lio(o, Eigen::Isometry3d::Identity());
    const Eigen::Quaterniond q(Eigen::AngleAxisd(-2.3, Eigen::Vector3d::UnitZ()));  // the AHRS
    const Eigen::Quaterniond q_true =  // 0.23 deg of AHRS tilt error
        q * Eigen::Quaterniond(Eigen::AngleAxisd(0.004, Eigen::Vector3d(1, 1, 0).normalized()));
    const std::int64_t t0 = 1'000'000'000;
    for (int i = 0; i <= 11; ++i) {  // 100 Hz at rest, to the first sample past the scan
      ImuSample s;
      s.gnss_time_ns = t0 + i * 10'000'000LL;
      s.accel_m_s2 = q_true.conjugate() * Eigen::Vector3d(0.0, 0.0, o.window.gravity_m_s2) +
                     Eigen::Vector3d(0.02, -0.02, 0.02);
      s.attitude = q;
      s.has_accel = s.has_gyro = s.has_attitude = true;
      lio.add_imu(s);
    }
    const Eigen::Vector3d v_doppler =
        q * Eigen::Vector3d(0.0, -0.05, 0.0) + Eigen::Vector3d(0.0, 0.0, -0.42);
    lio.add_velocity(t0, v_doppler, Eigen::Matrix3d::Identity() * 1.057);
    PointCloud cloud;  // one revolution of a 20 m cylinder (not matched: no map yet)
    cloud.t_start_mono_ns = t0 + 5'000'000;
    for (int i = 0; i < 2000; ++i) {
      const double a = 2.0 * M_PI * i / 2000.0;
      LidarPoint p;
      p.x_m = static_cast<float>(20.0 * std::cos(a));
      p.y_m = static_cast<float>(20.0 * std::sin(a));
      p.z_m = static_cast<float>((i % 16) * 0.5 - 1.5);
      p.dt_ns = static_cast<std::int32_t>(i * 50'000);
      cloud.points.push_back(p);
    }
    const LioScanReport rep = lio.add_scan(cloud);
    EXPECT_TRUE(rep.started);
    EXPECT_TRUE(rep.solve.usable);
    const Eigen::Vector3d up = lio.window().newest().attitude() * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d ahrs_up = q * Eigen::Vector3d::UnitZ();
    return Start{std::acos(std::clamp(up.dot(ahrs_up), -1.0, 1.0)) * 180.0 / M_PI,
                 rep.solve.final_cost, rep.solve.iterations};
  };
  const Start converged = start(LioOptions{}.start_iterations);
  const Start truncated = start(WindowOptions{}.max_iterations);
  std::printf(
      "[ lio start ] after the start solve: tilt %.3f deg, cost %.6f, %d iterations; "
      "with the window's budget %.3f deg, %.6f, %d\n",
      converged.tilt_deg, converged.cost, converged.iterations, truncated.tilt_deg, truncated.cost,
      truncated.iterations);
  EXPECT_LT(converged.iterations, LioOptions{}.start_iterations);  // converged, not stopped
  EXPECT_LT(converged.tilt_deg, 0.1);
  // The case needs it: the window's own budget stops before the optimum.
  EXPECT_GT(truncated.cost, 1.05 * converged.cost);
}

}  // namespace
}  // namespace canyon::fusion
