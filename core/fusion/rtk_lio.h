// Seed A's first embodiment as a loop (FIG. 1, claims 1-5): RTK on the satellites that survive
// the NLOS detection on the LIO's point cloud map (PCM), the PCM's planes as "auxiliary landmark
// satellites" in the RTK float, and the RTK solution fed back to the PCM (claim 4).
//
//  - Landmarks (LandmarkSet): near-vertical planes of the PCM around the LiDAR, at most one per
//    azimuth sector (the sky's low-elevation directions a street never offers), each fitted to
//    the map's ICP voxel centroids and measured again in the newest scan: the mean of n . (R q)
//    over the scan points q on it is the LiDAR's signed distance to the plane, from the scan and
//    the attitude alone (not the LIO's position). With the plane's n . x = d in the map that is
//    a linear observation n . p_antenna = d - distance - n . R (lidar - antenna) of the antenna:
//    a "satellite" at the normal's azimuth and ~0 elevation without a clock. Its own variance is
//    the scan's (points, attitude x range, the extrapolation to the epoch); the map's
//    georeferencing uncertainty (the LIO's map-offset covariance) is common to all of them and
//    goes to the RTK stage once (LandmarkInput::map_cov_ecef_m2).
//  - The RTK stage uses them in the epoch's float, AR and output only (rtk_stage.h): the filter
//    stays GNSS-only, so the map's error is not taken as new information epoch after epoch.
//  - Odometry (RtkLioLoop::odometry_for()): the antenna's displacement since the previous epoch
//    from the LIO's own relative motion (LioSnapshot::odometry_T_imu, which the GNSS feedback
//    never moves: two absolute poses would differ by the corrections the RTK solution fed back
//    in between, and that information would come back to the filter twice), each end dead-
//    reckoned from its newest keyframe to the epoch. The RTK stage predicts its position by it
//    instead of its constant velocity (rtk_stage.h), so the float keeps what the earlier epochs
//    said about the position. Its covariance per axis: (odometry_sigma_fraction x distance)^2
//    (odometry_vertical_sigma_fraction for up) + odometry_floor_sigma_m^2 + each end's
//    extrapolation (odometry_velocity_sigma_m_s x dt)^2.
//  - Feedback (rtk_feedback()): a validated fix goes to the LIO with its covariance; a float goes
//    as the GNSS-only float (the landmarks' own map never corrects itself) with its covariance
//    scaled by the code's a-posteriori variance factor; an epoch whose fix the wrong-fix
//    protection rejected goes nowhere (its DDs disagree with themselves), nor does anything
//    else.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/estimator/stage.h"
#include "core/fusion/lio.h"
#include "core/fusion/lio_stage.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "core/nlos/aided_rtk.h"

namespace canyon::fusion {

struct LandmarkOptions {
  int sectors = 12;  // azimuth sectors around the LiDAR, one landmark each at most
  double min_range_m = 4.0;
  double max_range_m = 40.0;
  // Map points from this far below to this far above the LiDAR (ground and sky cut off).
  double min_height_m = -1.0;
  double max_height_m = 20.0;
  double fit_radius_m = 2.5;  // map points within this (horizontal) of the seed fit the plane
  int min_map_points = 12;    // ICP voxel centroids on the plane: well observed
  double max_plane_rms_m = 0.08;
  double max_normal_z = 0.3;  // near-vertical planes only (facades)
  // |cos| of the angle between the normal and the ray to the plane: a plane seen at grazing
  // incidence is measured poorly along its normal.
  double min_incidence_cos = 0.3;
  double scan_inlier_m = 0.2;  // scan points this close to the plane measure it
  int min_scan_points = 6;
  double point_sigma_m = 0.05;
  double attitude_sigma_rad = 0.003;
  double model_sigma_m = 0.05;      // the facade is not a plane (windows, ledges)
  double velocity_sigma_m_s = 0.1;  // the scan's keyframe extrapolated to the epoch
  double max_scan_age_s = 0.5;      // epochs further from the newest keyframe get none

  bool is_valid(std::string* error) const;
};

// One plane of the map, in the LIO's world frame (ENU at its origin).
struct Landmark {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();  // towards the LiDAR
  double d_m = 0.0;                                   // n . x = d
  Eigen::Vector3d centre_m = Eigen::Vector3d::Zero();
  int map_points = 0;
  double rms_m = 0.0;
  int scan_points = 0;
  double distance_m = 0.0;  // the LiDAR's distance to it, measured in the scan
};

// The scan half of the landmarks (LandmarkSet::measure): the planes of the LIO's map its newest
// scan measured, and the LIO's state at that scan. It changes only with a scan, so canyond makes
// it on the LiDAR worker after each one and an epoch turns it into ranges (LandmarkSet::ranges_at)
// on the estimator thread; `canyon solve` does both at the epoch, with the same numbers.
struct LandmarkScan {
  std::int64_t t_ns = 0;                               // the newest keyframe
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();  // the map offset not yet fed back
  Eigen::Matrix3d offset_cov_m2 = Eigen::Matrix3d::Zero();
  Eigen::Vector3d lidar_minus_antenna_m = Eigen::Vector3d::Zero();  // world frame
  Eigen::Vector3d velocity_m_s = Eigen::Vector3d::Zero();
  int n = 0;
  std::array<Landmark, rtk::kMaxLandmarks> landmarks{};
  std::array<double, rtk::kMaxLandmarks> mean_range_m{};  // of the scan points on each
};

class LandmarkSet {
 public:
  explicit LandmarkSet(const LandmarkOptions& options = LandmarkOptions{});

  // The landmarks of the LIO's map and newest scan for the GNSS epoch at t_ns, as ranges in
  // ECEF (the LIO's world is ENU at origin_ecef_m, rotated by ecef_to_enu; lever_arm_m is the
  // antenna in the IMU frame). *out points into this object until the next call. Returns the
  // number of landmarks (0 when the LIO is not placed or its newest scan is too old).
  // measure() then ranges_at().
  int build(const LioEstimator& lio, std::int64_t t_ns, const Eigen::Vector3d& lever_arm_m,
            const Eigen::Vector3d& origin_ecef_m, const Eigen::Matrix3d& ecef_to_enu,
            LandmarkInput* out);
  // The scan half: false (out->n = 0) when the LIO is not placed or has no map yet.
  bool measure(const LioEstimator& lio, const Eigen::Vector3d& lever_arm_m, LandmarkScan* out);
  // The epoch half: scan's landmarks as ranges for the epoch at t_ns (none when the scan is more
  // than max_scan_age_s from it). Allocates nothing; *out points into this object.
  int ranges_at(const LandmarkScan& scan, std::int64_t t_ns, const Eigen::Vector3d& origin_ecef_m,
                const Eigen::Matrix3d& ecef_to_enu, LandmarkInput* out);
  // The landmarks of the last ranges_at() (or build()).
  std::span<const Landmark> landmarks() const { return landmarks_; }
  const LandmarkOptions& options() const { return options_; }

 private:
  // The best plane of one sector's map points (indices into targets_), false when none passes.
  bool fit_sector(const Eigen::Vector3d& lidar_m, std::span<const int> points, Landmark* out);

  LandmarkOptions options_;
  std::vector<Eigen::Vector3f> targets_;
  std::vector<std::vector<int>> sector_points_;
  std::vector<float> ranges_;
  std::vector<Landmark> landmarks_;
  std::vector<LandmarkRange> ranges_out_;
  LandmarkScan scan_;  // build()'s
};

// The LIO as the RTK-LIO loop reaches it: the LIO-aided stage's link (newest keyframe, fixes in)
// and the newest scan's landmarks. `canyon solve` calls the LIO directly (DirectRtkLioLink);
// canyond's LiDAR worker measures the landmarks after each scan and hands them over
// (runtime::LidarNlosAiding).
class RtkLioLink : public LioLink {
 public:
  // The newest scan's landmarks; false while there are none (out->n = 0).
  virtual bool landmarks(LandmarkScan* out) = 0;
};

class DirectRtkLioLink final : public RtkLioLink {
 public:
  DirectRtkLioLink(LioEstimator* lio, const LandmarkOptions& options,
                   const Eigen::Vector3d& lever_arm_m)
      : lio_(lio), set_(options), lever_arm_m_(lever_arm_m) {}
  bool latest(LioSnapshot* out) const override;
  void add_fix(const LioGnssFix& fix) override { give_fix(lio_, fix); }
  bool landmarks(LandmarkScan* out) override { return set_.measure(*lio_, lever_arm_m_, out); }

 private:
  LioEstimator* lio_;
  LandmarkSet set_;
  Eigen::Vector3d lever_arm_m_;
};

enum class RtkFeedback : std::uint8_t { kNone, kFixed, kFloat };
struct FeedbackDecision {
  RtkFeedback kind = RtkFeedback::kNone;
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov_ecef_m2 = Eigen::Matrix3d::Zero();
};
// What the map may take from one RTK epoch (see the header comment): sol and info the RTK
// stage's output and RtkInfo, gnss_float its GNSS-only float (RtkStage::gnss_float_*).
// Without a validated fix the map takes one epoch's worth of GNSS information, not the
// filter's: the float's covariance has accumulated every epoch since the start, and the LIO
// integrates the epochs itself, so a filtered float fed epoch after epoch would count the same
// code many times over (and in a canyon those codes share their NLOS biases).
enum class FloatFeedback : std::uint8_t {
  kNone,              // fixes only
  kFloat,             // the GNSS-only float with its covariance x the code variance factor
  kFloatSnapshotCov,  // the same position with the snapshot code solution's covariance (if larger)
  kSnapshot,          // the snapshot code solution itself (the classifier's NLOS-excluded WLS)
};
// snapshot: the epoch's code-only solution on the same satellites (null: none).
FeedbackDecision rtk_feedback(const PositionSolution& sol, const rtk::RtkInfo& info,
                              const Eigen::Vector3d& gnss_float_ecef_m,
                              const Eigen::Matrix3d& gnss_float_cov_ecef_m2,
                              const PositionSolution* snapshot, FloatFeedback mode);

struct RtkLioOptions {
  LandmarkOptions landmarks;
  bool use_landmarks = true;
  FloatFeedback float_feedback = FloatFeedback::kFloatSnapshotCov;
  // A float's (or snapshot's) covariance for the map is multiplied by this: their errors in a
  // canyon are NLOS biases that last as long as the street (simulated canyon 1: the float is
  // 7.7 m off for the first 60 s, 1.0 m in the last 130), while the LIO's map offset takes
  // every position as independent, so without it the map believes the first minute's bias
  // (and its landmarks hold the float to it). 1 = as stated.
  double float_feedback_cov_scale = 30.0;
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();  // the antenna in the IMU frame
  double max_lio_age_s = 0.5;  // dead reckoning from a keyframe up to this old
  // The LIO's displacement as the RTK filter's motion model (see the header comment). Off by
  // default: measured on simulated canyon 1 it makes the float worse, not better (2-D mean
  // 4.19 -> 5.37 m, seed 1, sliding-window classes): the float then keeps the first minutes'
  // NLOS-biased codes (an along-street bias of ~5 m) long after the constant-velocity float
  // has left them behind; the codes' errors in a street last minutes, they are not white.
  bool use_odometry = false;
  // One sigma per axis per metre driven between two epochs: the LIO's drift_sigma_fraction
  // (3 sigma of its worst 100 m on canyon 1 without GNSS, 0.65 %; mean 0.07 %).
  double odometry_sigma_fraction = 0.0025;
  // The same for the vertical: the LIO's height drifts more (simulated canyon 1, seed 1: 3.7 m
  // over 642 m, 0.57 %, systematic, against 0.044 % along and 0.02 deg of yaw horizontally),
  // and a flat street's ground plane does not hold it.
  double odometry_vertical_sigma_fraction = 0.01;
  double odometry_floor_sigma_m = 0.02;      // keyframe pose noise, per axis
  double odometry_velocity_sigma_m_s = 0.1;  // a keyframe extrapolated to the epoch

  bool is_valid(std::string* error) const;
};

struct RtkLioStats {
  std::size_t epochs = 0;
  std::size_t epochs_with_landmarks = 0;
  std::size_t fed_fixed = 0, fed_float = 0, not_fed = 0, rejected_fixes_not_fed = 0;
  std::size_t dead_reckoning = 0;
  std::size_t landmark_rows = 0;         // rows the RTK float used (fixed and float epochs)
  std::size_t epochs_with_odometry = 0;  // odometry_for() gave a displacement
};

// The loop around an RTK stage and a LIO (the caller feeds the LIO its scans and IMU, and gives
// the stage the PCM's NLOS classes): landmarks before the stage, feedback and dead reckoning
// after it.
class RtkLioLoop {
 public:
  // `link` is the caller's and outlives the loop.
  RtkLioLoop(const RtkLioOptions& options, RtkLioLink* link);

  // The landmarks for the epoch at t (null: none; before the first feedback the LIO has no
  // world frame).
  const LandmarkInput* landmarks_for(GnssTime t);
  // The antenna's displacement from the previous call's epoch to t by the LIO's relative motion
  // (null: off, no world frame yet, no fresh keyframe at either end, or a LIO restart between
  // them). Call once per epoch, before the stage.
  const OdometryInput* odometry_for(GnssTime t);
  // After the stage: the feedback into the LIO (entering with its next scan); when the stage
  // gave no solution, *sol becomes the LIO's dead reckoning if it is placed and fresh. Returns
  // the feedback decision.
  // snapshot: as for rtk_feedback().
  FeedbackDecision after_epoch(GnssTime t, const rtk::RtkStage& rtk,
                               const PositionSolution* snapshot, PositionSolution* sol);

  const RtkLioStats& stats() const { return stats_; }
  const LandmarkSet& landmark_set() const { return set_; }

 private:
  RtkLioOptions options_;
  RtkLioLink* link_;
  LandmarkSet set_;
  LandmarkScan scan_;
  LandmarkInput input_;
  OdometryInput odometry_;
  // The previous epoch's antenna by the odometry (LIO world frame) and its extrapolation sigma.
  bool have_odometry_ = false;
  GnssTime odometry_t_;
  Eigen::Vector3d odometry_antenna_m_ = Eigen::Vector3d::Zero();
  double odometry_extrapolation_m_ = 0.0;
  std::size_t odometry_starts_ = 0;
  bool have_origin_ = false;
  Eigen::Vector3d origin_ecef_m_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d ecef_to_enu_ = Eigen::Matrix3d::Identity();
  RtkLioStats stats_;
};

// The RTK-LIO rung (canyond's estimator.rtk_lio): RTK-NE (the classes of the epoch's LiDAR map
// out of the DDs, core/nlos/aided_rtk.h) with the loop around it. Its output is the RTK stage's,
// or the LIO's dead reckoning when RTK has none. The same loop `canyon solve --mode rtk-lio`
// runs around its RTK stage (with --rtk-lio-classes window: the same classes).
class RtkLioStage final : public SnapshotStage {
 public:
  // `link` is the caller's and outlives the stage.
  RtkLioStage(const rtk::RtkOptions& rtk, const NlosStageOptions& classify,
              const RtkLioOptions& options, RtkLioLink* link,
              const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "rtk-lio"; }
  void set_initial_position(const Eigen::Vector3d& ecef_m) { rtk_.set_initial_position(ecef_m); }
  const NlosAidedRtk& rtk() const { return rtk_; }
  const RtkLioLoop& loop() const { return loop_; }
  const PositionSolution* snapshot_fix() const override { return rtk_.snapshot_fix(); }

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  // The loop's origin stays (it is the LIO's world frame, which goes on).
  void reset_solver() override { rtk_.reset(); }

  NlosAidedRtk rtk_;
  RtkLioLoop loop_;
};

}  // namespace canyon::fusion
