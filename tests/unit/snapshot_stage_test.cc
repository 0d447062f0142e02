// EstimatorStage::predict() of the snapshot stages (core/estimator/snapshot_stage.h): the stage's
// own last solution moved forward, on real bytes (the bundled Nagoya rover, WLS stage).
#include "core/estimator/snapshot_stage.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/geo/geodesy.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/spp.h"
#include "core/imu/imu_types.h"
#include "rtk_test_support.h"
#include "test_data.h"

namespace canyon {
namespace {

constexpr std::int64_t kS = 1'000'000'000;

class SnapshotStageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    rover_ = rtk::testing::load_obs(testing::test_data("nagoya_static/rover.obs.gz"));
    eph_ = std::make_unique<EphemerisStore>(
        rtk::testing::load_nav(testing::test_data("nagoya_static/base.nav")));
    ASSERT_GT(rover_.epochs.size(), 10u);
  }
  EpochContext ctx(std::size_t i, const ImuSample* imu = nullptr) const {
    EpochContext c;
    c.rover = &rover_.epochs[i];
    c.ephemerides = eph_.get();
    c.imu = imu;
    return c;
  }
  RinexObsFile rover_;
  std::unique_ptr<EphemerisStore> eph_;
};

ImuSample heading(double yaw_rad) {
  ImuSample s;
  s.has_attitude = true;
  s.attitude = Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()));
  return s;
}

TEST_F(SnapshotStageTest, PredictsItsOwnLastSolutionWithinItsHorizon) {
  MotionHoldOptions hold;
  hold.max_age_s = 3.0;
  WlsStage wls(SppOptions{}, hold);
  PositionSolution out, pred;
  PredictionInfo info;
  // No state before the first solution.
  EXPECT_FALSE(wls.predict(rover_.epochs[0].t, nullptr, &pred, &info));
  wls.process(ctx(0), &out);
  ASSERT_EQ(out.status, SolutionStatus::kOk);
  ASSERT_TRUE(out.has_velocity);
  const GnssTime t0 = out.t;
  ASSERT_TRUE(wls.predict(t0.plus_s(1.5), nullptr, &pred, &info));
  EXPECT_DOUBLE_EQ(info.dt_s, 1.5);
  EXPECT_FALSE(info.used_imu);
  EXPECT_EQ(pred.quality, NavQuality::kHold);
  EXPECT_TRUE(pred.sats.empty());
  EXPECT_EQ(pred.t.ns, t0.ns + 3 * kS / 2);
  // The static antenna: the solution moved by its own Doppler velocity, a few cm/s.
  EXPECT_NEAR((pred.ecef_m - (out.ecef_m + out.vel_ecef_m_s * 1.5)).norm(), 0.0, 1e-6);
  EXPECT_LT((pred.ecef_m - out.ecef_m).norm(), 1.0);
  EXPECT_GT(pred.cov_enu_m2.trace(), out.cov_enu_m2.trace());
  // Not before the state, not beyond the horizon.
  EXPECT_FALSE(wls.predict(t0.plus_s(-0.1), nullptr, &pred, &info));
  EXPECT_FALSE(wls.predict(t0.plus_s(3.1), nullptr, &pred, &info));

  // A failed epoch (no satellites) leaves the state at the last solution.
  ObsEpoch empty;
  empty.t = rover_.epochs[1].t;
  EpochContext none = ctx(1);
  none.rover = &empty;
  wls.process(none, &out);
  EXPECT_NE(out.status, SolutionStatus::kOk);
  ASSERT_TRUE(wls.predict(t0.plus_s(2.0), nullptr, &pred, &info));
  EXPECT_DOUBLE_EQ(info.dt_s, 2.0);

  // The next solution becomes the state; reset() forgets it.
  wls.process(ctx(2), &out);
  ASSERT_EQ(out.status, SolutionStatus::kOk);
  ASSERT_TRUE(wls.predict(out.t.plus_s(0.5), nullptr, &pred, &info));
  EXPECT_DOUBLE_EQ(info.dt_s, 0.5);
  wls.reset();
  EXPECT_FALSE(wls.predict(out.t.plus_s(0.5), nullptr, &pred, &info));
}

TEST_F(SnapshotStageTest, TheEpochsImuAttitudeTurnsThePrediction) {
  WlsStage wls;
  PositionSolution out, pred;
  PredictionInfo info;
  const ImuSample at_fix = heading(0.3);
  wls.process(ctx(0, &at_fix), &out);
  ASSERT_EQ(out.status, SolutionStatus::kOk);
  const ImuSample later = heading(0.3 + M_PI / 2);
  ASSERT_TRUE(wls.predict(out.t.plus_s(1.0), &later, &pred, &info));
  EXPECT_TRUE(info.used_imu);
  EXPECT_EQ(pred.quality, NavQuality::kDeadReckoning);
  // The velocity turned by the heading change (90 deg about up) in the local frame.
  const Eigen::Vector3d llh = geo::ecef_to_llh(out.ecef_m);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  const Eigen::Vector3d v0 = r * out.vel_ecef_m_s, v1 = r * pred.vel_ecef_m_s;
  ASSERT_GT(v0.head<2>().norm(), 0.0);
  EXPECT_NEAR(v1.x(), -v0.y(), 1e-9);
  EXPECT_NEAR(v1.y(), v0.x(), 1e-9);
  // Without an attitude at the fix there is nothing to turn from: hold.
  WlsStage plain;
  plain.process(ctx(0), &out);
  ASSERT_TRUE(plain.predict(out.t.plus_s(1.0), &later, &pred, &info));
  EXPECT_FALSE(info.used_imu);
  EXPECT_EQ(pred.quality, NavQuality::kHold);
}

}  // namespace
}  // namespace canyon
