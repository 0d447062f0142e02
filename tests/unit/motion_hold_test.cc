// MotionHold (core/estimator/motion_hold.h): the last fix propagated by its velocity, turned by
// the IMU heading change; hand-worked cases.
#include "core/estimator/motion_hold.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/geo/geodesy.h"

namespace canyon {
namespace {

constexpr std::int64_t kS = 1'000'000'000;

PositionSolution fix_at(const Eigen::Vector3d& llh_rad, const Eigen::Vector3d& v_enu) {
  PositionSolution s;
  s.status = SolutionStatus::kOk;
  s.quality = NavQuality::kSingle;
  s.t = GnssTime{1000 * kS};
  s.ecef_m = geo::llh_to_ecef(llh_rad);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh_rad.x(), llh_rad.y());
  s.vel_ecef_m_s = r.transpose() * v_enu;
  s.has_velocity = true;
  s.cov_enu_m2 = Eigen::Matrix3d::Identity() * 4.0;
  s.cov_ecef_m2 = r.transpose() * s.cov_enu_m2 * r;
  s.vel_cov_ecef_m2_s2 = Eigen::Matrix3d::Identity() * 0.01;
  s.sats.resize(3);
  return s;
}

ImuSample heading(double yaw_rad) {
  ImuSample s;
  s.has_attitude = true;
  s.attitude = Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()));
  return s;
}

const Eigen::Vector3d kLlh(0.39, 1.99, 20.0);

Eigen::Vector3d enu_of(const PositionSolution& s, const PositionSolution& origin) {
  return geo::ecef_to_enu(s.ecef_m, origin.ecef_m);
}

TEST(MotionHold, StraightOnWithoutImuAndCovarianceGrows) {
  MotionHold hold(MotionHoldOptions{5.0, 2.0});
  const PositionSolution f = fix_at(kLlh, Eigen::Vector3d(10.0, 0.0, 0.0));
  hold.on_fix(f, 50 * kS, nullptr);
  PositionSolution out;
  double dt = 0.0;
  bool imu = true;
  ASSERT_TRUE(hold.predict(52 * kS, nullptr, &out, &dt, &imu));
  EXPECT_DOUBLE_EQ(dt, 2.0);
  EXPECT_FALSE(imu);
  EXPECT_EQ(out.quality, NavQuality::kHold);
  EXPECT_TRUE(out.sats.empty());
  EXPECT_EQ(out.n_used, 0);
  EXPECT_EQ(out.t.ns, f.t.ns + 2 * kS);
  const Eigen::Vector3d d = enu_of(out, f);
  EXPECT_NEAR(d.x(), 20.0, 1e-6);
  EXPECT_NEAR(d.y(), 0.0, 1e-6);
  // 4 m^2 + (0.5 a dt^2)^2 + sigma_v^2 dt^2 = 4 + 16 + 0.04 east.
  EXPECT_NEAR(out.cov_enu_m2(0, 0), 4.0 + 16.0 + 0.04, 1e-9);
}

TEST(MotionHold, ImuHeadingTurnsTheChordAndTheVelocity) {
  MotionHold hold;
  const PositionSolution f = fix_at(kLlh, Eigen::Vector3d(10.0, 0.0, 0.0));
  const ImuSample at_fix = heading(0.3);
  hold.on_fix(f, 50 * kS, &at_fix);
  // A 90 deg left turn over 2 s at 10 m/s: chord along the mean heading (45 deg), length 20 m.
  const ImuSample now = heading(0.3 + M_PI / 2);
  PositionSolution out;
  double dt = 0.0;
  bool imu = false;
  ASSERT_TRUE(hold.predict(52 * kS, &now, &out, &dt, &imu));
  EXPECT_TRUE(imu);
  EXPECT_EQ(out.quality, NavQuality::kDeadReckoning);
  const Eigen::Vector3d d = enu_of(out, f);
  EXPECT_NEAR(d.x(), 20.0 * std::cos(M_PI / 4), 1e-6);
  EXPECT_NEAR(d.y(), 20.0 * std::sin(M_PI / 4), 1e-6);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(kLlh.x(), kLlh.y());
  const Eigen::Vector3d v = r * out.vel_ecef_m_s;
  EXPECT_NEAR(v.x(), 0.0, 1e-9);
  EXPECT_NEAR(v.y(), 10.0, 1e-9);
}

TEST(MotionHold, NothingBeforeTheFixAfterTheLimitOrWithoutOne) {
  MotionHold hold(MotionHoldOptions{3.0, 2.0});
  PositionSolution out;
  double dt = 0.0;
  bool imu = false;
  EXPECT_FALSE(hold.predict(10 * kS, nullptr, &out, &dt, &imu));
  hold.on_fix(fix_at(kLlh, Eigen::Vector3d::Zero()), 50 * kS, nullptr);
  EXPECT_FALSE(hold.predict(49 * kS, nullptr, &out, &dt, &imu));
  EXPECT_TRUE(hold.predict(53 * kS, nullptr, &out, &dt, &imu));
  EXPECT_FALSE(hold.predict(53 * kS + 1, nullptr, &out, &dt, &imu));
}

}  // namespace
}  // namespace canyon
