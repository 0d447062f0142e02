// RTK-IG (seed B): GNSS-RTK, the IMU and (use_camera) the forward camera's visual landmarks
// tightly coupled in the fusion window.
// Each GNSS epoch is a keyframe at the epoch's time, tied to the previous one by the IMU
// preintegrated between them (EpochContext::imu_samples); its DD code, DD carrier and Doppler
// factors come from canyon's RTK front end without a filter (rtk::SdFrontEnd: SD formation,
// slips, locks), linearised at the epoch's code-only WLS; the SD ambiguities are the window's
// states, the only ones (no RTK EKF runs), and they are fixed by LAMBDA on the window's own
// information with RtkStage's wrong-fix protection (WindowOptions). The output is the newest
// keyframe's antenna through the window's 4-DOF link, quality fixed when the epoch's AR holds,
// float otherwise, with the window's marginal position covariance. With the camera, each keyframe
// also takes the epoch's feature frame (EpochContext::camera_features, the frame nearest the
// epoch) as the window's visual observations (SlidingWindow::add_visual: anchored inverse-depth
// landmarks, their reprojection factors in the same problem as the DD factors, so they reach the
// float ambiguities' information and LAMBDA).
//
// Body frame = the IMU's; world = ENU at the first epoch's code fix (the link's anchor). Until the
// window starts (it needs an IMU attitude and a code fix) and on epochs without a base, the
// output is the code-only WLS (quality single).
//
// Two halves joined by plain typed hand-offs, so that canyond can solve the window on a worker
// thread of its own (daemon/runtime/rtk_ig_worker.h) while `canyon solve` runs both in line
// (RtkIgStage):
//  * RtkIgFront, per epoch: the code WLS, the SDs (SdFrontEnd), the IMU preintegrated from the
//    newest keyframe to the epoch, the tilt -> an RtkIgKeyframe (fixed capacity, owns its data).
//  * RtkIgWindow: the one SlidingWindow (its ambiguities the only ones): adds the keyframe,
//    solves, AR -> an RtkIgSolution (the output state, and the newest keyframe the front end
//    preintegrates from next).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

#include "core/estimator/snapshot_stage.h"
#include "core/fusion/imu_preintegration.h"
#include "core/fusion/sliding_window.h"
#include "core/gnss/rtk/lambda.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "core/gnss/rtk/sd_front_end.h"
#include "core/gnss/spp.h"
#include "core/imu/imu_types.h"
#include "core/vision/pinhole_camera.h"

namespace canyon::fusion {

struct RtkIgOptions {
  rtk::RtkOptions rtk;   // the front end's part, spp, max_base_age_s, min_sats
  WindowOptions window;  // lever_arm_m: the GNSS antenna in the IMU frame; AR on
  ImuNoise noise;
  KeyframePrior first_keyframe;  // position_m from the first code fix's covariance
  // The IMU's own attitude (AHRS) as a tilt factor on each keyframe; 0 = not used.
  double ahrs_tilt_sigma_rad = 0.0035;
  // The epoch's code WLS (spp.h: Cauchy IRLS, then residual FDE) excluded a satellite: its SD code
  // and Doppler stay out of the window (code_ok false; its phase stays). The window's own
  // robust weights (WindowOptions::gnss_robust_loss) see one epoch at a time too, but about a
  // block median that a reflected reference and two or three NLOS in a block of five move.
  bool exclude_wls_fde = true;
  // A window that has seen no GNSS epoch for this long restarts at the next code fix.
  double max_gap_s = 30.0;
  // Seed B's forward camera: a keyframe takes the epoch's feature frame when its exposure is
  // within camera_max_offset_s of the epoch (the keyframe's pose is the epoch's: at 10 m/s,
  // 50 ms is 0.5 m along the track), its pixels undistorted into normalized coordinates by
  // `camera` (vision::PinholeCamera). The mount in the IMU frame and the focal length the
  // window whitens with are WindowOptions::camera and camera_focal_px
  // (config/seeda_config.h: seeda_rtk_ig_camera sets all of them).
  bool use_camera = false;
  vision::PinholeIntrinsics camera;
  double camera_max_offset_s = 0.05;

  static RtkIgOptions defaults();
};

// What the last epoch did.
struct RtkIgInfo {
  bool window_epoch = false;  // the output is the window's (else the code-only WLS's)
  SolveReport report;
  int n_sds = 0;
  int n_slips = 0;
  int n_visual = 0;  // the camera's features this keyframe took
};

// SDs one epoch can hand over (SdFrontEnd forms at most this many).
inline constexpr int kRtkIgMaxSds = rtk::kMaxAmbiguities;
// IMU steps a hand-off's preintegration holds without allocating (10 s at 400 Hz).
inline constexpr std::size_t kRtkIgImuSteps = 4096;
// Features one keyframe can hand over (the simulator's front end keeps 150 per frame); a denser
// frame hands over its first ones.
inline constexpr int kRtkIgMaxFeatures = 512;

// Front half -> window half: one epoch's keyframe. Owns everything (no pointer into the front
// end); its preintegration is reserved at construction, so assigning one allocates nothing.
struct RtkIgKeyframe {
  RtkIgKeyframe();
  std::uint64_t window_id = 0;  // the window it belongs to (each start makes a new one)
  std::uint64_t seq = 0;        // hand-off number (from 1)
  std::int64_t t_ns = 0;        // GPST of the epoch
  double t_s = 0.0;             // window time
  // The first keyframe of a new window (then `pre` is unused).
  bool start = false;
  Eigen::Vector3d anchor_ecef_m = Eigen::Vector3d::Zero();
  KeyframeState first;
  KeyframePrior prior;
  ImuPreintegration pre;  // from the window's newest keyframe to this one
  bool has_tilt = false;
  Eigen::Quaterniond tilt = Eigen::Quaterniond::Identity();
  bool has_gnss = false;  // SDs formed
  Eigen::Vector3d gyro_rad_s = Eigen::Vector3d::Zero();
  int n_sds = 0;
  int n_slips = 0;
  std::array<rtk::SingleDifference, kRtkIgMaxSds> sds{};
  // The camera's features at the epoch (undistorted normalized coordinates).
  int n_visual = 0;
  std::array<VisualObservation, kRtkIgMaxFeatures> visual{};
};

// Window half -> front half and output: the window after one keyframe. Plain values.
struct RtkIgSolution {
  std::uint64_t window_id = 0;
  std::uint64_t seq = 0;  // the keyframe's
  std::int64_t t_ns = 0;
  bool started = false;  // the window is alive after this keyframe (else it was dropped)
  bool usable = false;   // the output below is the window's
  SolveReport report;
  int n_sds = 0;
  int n_slips = 0;
  int n_visual = 0;
  KeyframeState newest;  // world frame
  std::array<double, kLinkSize> link{};
  EnuAnchor anchor;
  Eigen::Vector3d gravity_m_s2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();  // the antenna
  Eigen::Vector3d vel_ecef_m_s = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov_world_m2 = Eigen::Matrix3d::Zero();  // newest position, world frame
  bool cov_ok = false;
};

// The per-epoch front half. Knows the window only through the solutions it is given back.
class RtkIgFront {
 public:
  explicit RtkIgFront(const RtkIgOptions& options);

  void set_initial_position(const Eigen::Vector3d& ecef_m) { wls_.set_initial_position(ecef_m); }
  void reset();
  // One epoch (ctx.rover and ctx.ephemerides non-null): the code fix (spp()), then, when the
  // epoch makes a keyframe, *out and true. `may_hand` false (no room for a hand-off): the
  // epoch's IMU is kept for the next keyframe, as on an epoch without a base.
  bool measure(const EpochContext& ctx, bool may_hand, RtkIgKeyframe* out);
  // The window half's result for a keyframe handed over (in order; later ones may follow).
  void on_solution(const RtkIgSolution& s);
  const PositionSolution& spp() const { return spp_; }
  bool spp_ok() const { return spp_.status == SolutionStatus::kOk && spp_.ecef_m.allFinite(); }
  bool started() const { return started_; }
  std::uint64_t window_id() const { return window_id_; }

 private:
  void integrate_to(std::span<const ImuSample> samples, std::int64_t t_ns);
  bool start(const EpochContext& ctx, RtkIgKeyframe* out);

  // The keyframe's visual observations from the epoch's feature frame (use_camera).
  void take_features(const EpochContext& ctx, RtkIgKeyframe* out) const;

  RtkIgOptions options_;
  std::optional<vision::PinholeCamera> camera_;  // use_camera with valid intrinsics
  WlsStage wls_;
  rtk::SdFrontEnd front_;
  ImuPreintegration pre_;
  PositionSolution spp_;
  bool have_sample_ = false;
  ImuSample last_sample_;
  bool started_ = false;         // a window was started and not known to be dropped
  std::uint64_t window_id_ = 0;  // the newest started
  std::uint64_t seq_ = 0;
  std::int64_t cursor_ns_ = 0;  // pre_ integrates from here (the newest keyframe's time)
  std::int64_t t_ref_ns_ = 0;   // window time 0
  std::int64_t last_gnss_ns_ = 0;
  // The newest keyframe known (the first one, or the newest solution's): the prediction the
  // SDs are formed at when there is no code fix.
  bool have_newest_ = false;
  KeyframeState newest_;
  std::array<double, kLinkSize> link_{};
  EnuAnchor anchor_;
  Eigen::Vector3d gravity_m_s2_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d last_lin_ecef_m_ = Eigen::Vector3d::Zero();  // the previous keyframe's SDs'
};

// The window half: the one sliding window of RTK-IG.
class RtkIgWindow {
 public:
  explicit RtkIgWindow(const RtkIgOptions& options);
  void reset();
  // Adds the keyframe (a keyframe of a window that is not this one's is dropped: started false),
  // solves, resolves the ambiguities.
  void process(const RtkIgKeyframe& k, RtkIgSolution* out);
  const SlidingWindow& window() const { return window_; }

 private:
  RtkIgOptions options_;
  SlidingWindow window_;
  std::uint64_t window_id_ = 0;
};

// The epoch's output from a window solution (usable) at the epoch of ctx (its base age and
// station), cov_world_m2 rotated into ENU by the link's yaw; `fallback_cov_enu_m2` when the
// window has none.
void rtk_ig_output(const RtkIgSolution& s, const EpochContext& ctx,
                   const Eigen::Matrix3d& fallback_cov_enu_m2, PositionSolution* out);

// Both halves in line (`canyon solve --mode rtk-ig`).
class RtkIgStage final : public SnapshotStage {
 public:
  explicit RtkIgStage(const RtkIgOptions& options,
                      const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "rtk-ig"; }
  void set_initial_position(const Eigen::Vector3d& ecef_m) { front_.set_initial_position(ecef_m); }
  const RtkIgInfo& info() const { return info_; }
  const SlidingWindow& window() const { return window_.window(); }
  const PositionSolution* snapshot_fix() const override {
    return front_.spp().status == SolutionStatus::kOk ? &front_.spp() : nullptr;
  }

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;

  RtkIgFront front_;
  RtkIgWindow window_;
  RtkIgKeyframe key_;
  RtkIgSolution sol_;
  RtkIgInfo info_;
};

}  // namespace canyon::fusion
