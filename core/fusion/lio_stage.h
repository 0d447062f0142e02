// The LIO-aided rung (seed A, claims 1 and 4): a GNSS stage (CR-WLS) whose fixes feed the
// LiDAR-inertial odometry's map offset (lio.h), and whose output is the LIO's position at the
// epoch: on a fix, the LIO's (smoother, the map's drift corrected by every fix so far); through a
// GNSS loss, the LIO's dead reckoning (quality dead_reckoning, the reason says how far it has
// gone since the last fix). Before the LIO is placed by a fix, or when its newest keyframe is not
// within max_lio_age_s of the epoch (a LiDAR gap), the GNSS stage's output as it is.
//
// The LIO is reached through LioLink: `canyon solve` calls the LioEstimator directly
// (DirectLioLink); canyond runs it on its LiDAR worker and hands the fixes over a queue. The same
// stage decides what is published in both.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/estimator/snapshot_stage.h"
#include "core/fusion/lio.h"

namespace canyon::fusion {

// The LIO's newest keyframe as the aided stage reads it.
struct LioSnapshot {
  bool placed = false;    // LioEstimator::placed()
  std::int64_t t_ns = 0;  // the newest keyframe's time (GNSS time)
  Eigen::Isometry3d world_T_imu = Eigen::Isometry3d::Identity();
  Eigen::Vector3d velocity_m_s = Eigen::Vector3d::Zero();
  Eigen::Matrix3d position_cov_m2 = Eigen::Matrix3d::Zero();
  double distance_since_fix_m = 0.0;
  // LioEstimator::odometry_T_imu() and starts(): the LIO's relative motion (RTK-LIO's odometry).
  Eigen::Isometry3d odometry_T_imu = Eigen::Isometry3d::Identity();
  std::size_t starts = 0;
};

// A GNSS fix for the LIO, in its world frame (ENU at the first fix).
struct LioGnssFix {
  std::int64_t t_ns = 0;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov_m2 = Eigen::Matrix3d::Identity();
  bool has_velocity = false;
  Eigen::Vector3d velocity_m_s = Eigen::Vector3d::Zero();
  Eigen::Matrix3d velocity_cov_m2_s2 = Eigen::Matrix3d::Identity();
};

// The newest state of `lio` (placed false before its first keyframe).
LioSnapshot snapshot_of(const LioEstimator& lio);
// `fix` into `lio` (position, and velocity when it has one); enters with the next scan.
void give_fix(LioEstimator* lio, const LioGnssFix& fix);

class LioLink {
 public:
  virtual ~LioLink() = default;
  // The newest state; false while there is none.
  virtual bool latest(LioSnapshot* out) const = 0;
  // A fix for the next scan's keyframe.
  virtual void add_fix(const LioGnssFix& fix) = 0;
};

// The LIO on the caller's thread (`canyon solve`): the scans are fed elsewhere, in time order.
class DirectLioLink final : public LioLink {
 public:
  explicit DirectLioLink(LioEstimator* lio) : lio_(lio) {}
  bool latest(LioSnapshot* out) const override;
  void add_fix(const LioGnssFix& fix) override { give_fix(lio_, fix); }

 private:
  LioEstimator* lio_;
};

struct LioStageOptions {
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();  // the antenna in the IMU frame
  // The newest keyframe is used for an epoch up to this long after it (extrapolated with its
  // velocity) and 50 ms before it.
  double max_lio_age_s = 0.5;
  // A fix's velocity without a covariance enters with this one sigma per axis.
  double default_velocity_sigma_m_s = 0.3;
};

class LioAidedStage final : public SnapshotStage {
 public:
  // `gnss` and `link` are the caller's and outlive the stage.
  LioAidedStage(EstimatorStage* gnss, LioLink* link, const LioStageOptions& options,
                const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "lio"; }
  const EstimatorStage& gnss() const { return *gnss_; }
  const PositionSolution* snapshot_fix() const override {
    return snapshot_fix_behind(*gnss_, gnss_fix_);
  }
  // Epochs published from the LIO on a fix, and as dead reckoning.
  std::uint64_t lio_fixes() const { return lio_fixes_; }
  std::uint64_t lio_dead_reckoning() const { return lio_dead_reckoning_; }

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  // Resets the GNSS stage; the origin stays (it is the LIO's world frame, which goes on).
  void reset_solver() override { gnss_->reset(); }

  EstimatorStage* gnss_;
  PositionSolution gnss_fix_;  // the GNSS stage's solution of the last epoch
  LioLink* link_;
  LioStageOptions options_;
  bool have_origin_ = false;
  Eigen::Vector3d origin_ecef_m_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d ecef_to_enu_ = Eigen::Matrix3d::Identity();
  std::uint64_t lio_fixes_ = 0;
  std::uint64_t lio_dead_reckoning_ = 0;
};

}  // namespace canyon::fusion
