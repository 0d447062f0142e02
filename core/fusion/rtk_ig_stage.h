// RTK-IG (seed B without the camera): GNSS-RTK and the IMU tightly coupled in the fusion window.
// Each GNSS epoch is a keyframe at the epoch's time, tied to the previous one by the IMU
// preintegrated between them (EpochContext::imu_samples); its DD code, DD carrier and Doppler
// factors come from canyon's RTK front end without a filter (rtk::SdFrontEnd: SD formation,
// slips, locks), linearised at the epoch's code-only WLS; the SD ambiguities are the window's
// states, the only ones (no RTK EKF runs), and they are fixed by LAMBDA on the window's own
// information with RtkStage's wrong-fix protection (WindowOptions). The output is the newest
// keyframe's antenna through the window's 4-DOF link, quality fixed when the epoch's AR holds,
// float otherwise, with the window's marginal position covariance.
//
// Body frame = the IMU's; world = ENU at the first epoch's code fix (the link's anchor). Until the
// window starts (it needs an IMU attitude and a code fix) and on epochs without a base, the
// output is the code-only WLS (quality single).
#pragma once

#include <Eigen/Core>
#include <string_view>

#include "core/estimator/snapshot_stage.h"
#include "core/fusion/imu_preintegration.h"
#include "core/fusion/sliding_window.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "core/gnss/rtk/sd_front_end.h"
#include "core/gnss/spp.h"
#include "core/imu/imu_types.h"

namespace canyon::fusion {

struct RtkIgOptions {
  rtk::RtkOptions rtk;   // the front end's part, spp, max_base_age_s, min_sats
  WindowOptions window;  // lever_arm_m: the GNSS antenna in the IMU frame; AR on
  ImuNoise noise;
  KeyframePrior first_keyframe;  // position_m from the first code fix's covariance
  // The IMU's own attitude (AHRS) as a tilt factor on each keyframe; 0 = not used.
  double ahrs_tilt_sigma_rad = 0.0035;
  // A window that has seen no GNSS epoch for this long restarts at the next code fix.
  double max_gap_s = 30.0;

  static RtkIgOptions defaults();
};

// What the last epoch did.
struct RtkIgInfo {
  bool window_epoch = false;  // the output is the window's (else the code-only WLS's)
  SolveReport report;
  int n_sds = 0;
  int n_slips = 0;
};

class RtkIgStage final : public SnapshotStage {
 public:
  explicit RtkIgStage(const RtkIgOptions& options,
                      const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "rtk-ig"; }
  void set_initial_position(const Eigen::Vector3d& ecef_m) { wls_.set_initial_position(ecef_m); }
  const RtkIgInfo& info() const { return info_; }
  const SlidingWindow& window() const { return window_; }
  const PositionSolution* snapshot_fix() const override {
    return spp_.status == SolutionStatus::kOk ? &spp_ : nullptr;
  }

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;
  // The samples up to t_ns into pre_ (from cursor_ns_), the last one held to t_ns.
  void integrate_to(std::span<const ImuSample> samples, std::int64_t t_ns);
  bool start(const EpochContext& ctx);

  RtkIgOptions options_;
  WlsStage wls_;
  rtk::SdFrontEnd front_;
  SlidingWindow window_;
  ImuPreintegration pre_;
  PositionSolution spp_;
  RtkIgInfo info_;
  bool have_sample_ = false;
  ImuSample last_sample_;
  std::int64_t cursor_ns_ = 0;  // pre_ integrates from here (the newest keyframe's time)
  std::int64_t t_ref_ns_ = 0;   // window time 0
  std::int64_t last_gnss_ns_ = 0;
};

}  // namespace canyon::fusion
