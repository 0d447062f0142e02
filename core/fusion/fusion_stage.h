// The fusion rung: a GNSS stage (WLS, CR-WLS) and the IMU fused in the sliding window
// (sliding_window.h), loosely coupled: each epoch becomes a keyframe tied to the previous one by
// the IMU preintegrated between them (EpochContext::imu_samples), with the GNSS stage's fix as a
// position factor (antenna lever arm, the fix's covariance). Through a GNSS loss the window goes
// on with IMU factors alone: the output is the newest keyframe, quality dead_reckoning, with the
// window's own marginal covariance, until max_dead_reckoning_s; then the rung declines with the
// reason and the ladder steps down. Tightly coupled factors (pseudoranges, double differences,
// LiDAR) are the next cost functors on the same window.
//
// World frame: ENU at the first fix. The IMU's attitude output initialises the first keyframe.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <string_view>

#include "core/estimator/snapshot_stage.h"
#include "core/fusion/imu_preintegration.h"
#include "core/fusion/sliding_window.h"
#include "core/imu/imu_types.h"

namespace canyon::fusion {

struct FusionStageOptions {
  WindowOptions window;  // lever_arm_m: the GNSS antenna in the IMU frame
  ImuNoise noise;
  KeyframePrior first_keyframe;  // position_m is taken from the first fix's covariance
  double max_dead_reckoning_s = 30.0;
  // The IMU's own attitude output (AHRS) as a tilt factor on every keyframe; 0 = not used.
  double ahrs_tilt_sigma_rad = 0.0035;
};

class FusionStage final : public SnapshotStage {
 public:
  FusionStage(std::unique_ptr<EstimatorStage> gnss, const FusionStageOptions& options,
              const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "fusion"; }
  const SlidingWindow& window() const { return window_; }
  const EstimatorStage& gnss() const { return *gnss_; }
  const PositionSolution* snapshot_fix() const override {
    return snapshot_fix_behind(*gnss_, gnss_fix_);
  }

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;
  // Integrates the epoch's IMU samples into pre_; false when none could be used.
  bool integrate(std::span<const ImuSample> samples);
  // The window's newest keyframe as the antenna position at GNSS time t into *out.
  void publish(const GnssTime& t, const Eigen::Matrix3d& cov_enu_m2, PositionSolution* out) const;
  double seconds(std::int64_t gnss_ns) const {
    return static_cast<double>(gnss_ns - t_ref_ns_) * 1e-9;
  }

  std::unique_ptr<EstimatorStage> gnss_;
  PositionSolution gnss_fix_;  // the GNSS stage's solution of the last epoch
  FusionStageOptions options_;
  SlidingWindow window_;
  ImuPreintegration pre_;
  bool have_sample_ = false;
  ImuSample last_sample_;
  std::int64_t t_ref_ns_ = 0;
  Eigen::Vector3d origin_ecef_m_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d ecef_to_enu_ = Eigen::Matrix3d::Identity();
  double last_gnss_s_ = 0.0;  // keyframe time of the newest position factor
};

}  // namespace canyon::fusion
