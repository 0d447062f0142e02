// The fusion core's sliding window: keyframes (pose p, q body-to-world; motion v, b_a, b_g) tied by
// IMU factors (imu_factor.h), with position factors from GNSS (position_factor.h), solved by Ceres
// under an iteration and time budget. When the window is full the oldest keyframe is
// marginalized: every factor on it is linearized at the current estimate, the Schur complement
// of its 15 tangent dimensions becomes a prior on the next keyframe (a linear factor with a
// fixed linearization point, first-estimate style), and the information it held is kept.
// LiDAR (seed A's LIO) and visual / double-differenced GNSS factors (seed B) are further cost
// functors on the same keyframe blocks.
//
// Seed B's GNSS (dd_factor.h, doppler_factor.h): epochs hang off the keyframe before them (the
// IMU preintegrated from it to the epoch), their DD code, DD carrier and Doppler factors reach
// ECEF through the window's 4-DOF link state (gnss_link.h), each epoch has its clock drift
// state, and the SD carrier ambiguities are window states (cycles) that outlive keyframes: an
// ambiguity lives while its signal is tracked without a slip (canyon's RTK slip detection
// restarts it, SingleDifference::restarted) and while a factor in the window uses it. The
// marginalization prior is therefore over whatever the oldest keyframe's factors share with the
// rest of the window: the next keyframe, the link and the ambiguities still in use; those that
// retired with the marginalized keyframe are eliminated with it.
//
// World frame: a local level frame (ENU at the caller's origin) with gravity (0, 0, -g).
// Pure: no threads, clocks or I/O. Ceres allocates inside solve(); the window itself keeps its
// keyframes in a deque (stable addresses for the parameter blocks).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <deque>
#include <map>
#include <span>
#include <vector>

#include "core/fusion/dd_factor.h"
#include "core/fusion/doppler_factor.h"
#include "core/fusion/gnss_link.h"
#include "core/fusion/imu_preintegration.h"
#include "core/fusion/lidar_factor.h"
#include "core/fusion/vehicle_factor.h"
#include "core/fusion/visual_factor.h"
#include "core/gnss/rtk/lambda.h"
#include "core/gnss/rtk/sd_front_end.h"
#include "core/gnss/spp.h"
#include "core/vision/landmark_selection.h"

namespace ceres {
class CostFunction;
class Problem;
namespace internal {
class ResidualBlock;
}  // namespace internal
using ResidualBlockId = internal::ResidualBlock*;
}  // namespace ceres

namespace canyon::fusion {

struct KeyframeState {
  double t_s = 0.0;
  std::array<double, 7> pose{0, 0, 0, 0, 0, 0, 1};  // p (3), q (x y z w)
  std::array<double, 9> motion{};                   // v (3), b_a (3), b_g (3)

  Eigen::Vector3d position() const { return {pose[0], pose[1], pose[2]}; }
  Eigen::Quaterniond attitude() const { return {pose[6], pose[3], pose[4], pose[5]}; }
  Eigen::Vector3d velocity() const { return {motion[0], motion[1], motion[2]}; }
  Eigen::Vector3d accel_bias() const { return {motion[3], motion[4], motion[5]}; }
  Eigen::Vector3d gyro_bias() const { return {motion[6], motion[7], motion[8]}; }
};

// State s moved by an IMU preintegration from it under gravity (world frame): SlidingWindow's
// prediction of its next keyframe, and RTK-IG's of its newest solution to a later epoch.
KeyframeState propagate_keyframe(const KeyframeState& s, const ImuPreintegration& pre,
                                 const Eigen::Vector3d& gravity_m_s2);

// Initial uncertainty of the first keyframe (1 sigma per axis).
struct KeyframePrior {
  double position_m = 1.0;
  double attitude_rad = 0.1;
  double velocity_m_s = 0.5;
  double accel_bias_m_s2 = 0.1;
  double gyro_bias_rad_s = 0.002;
};

// A solver time budget that never binds: offline solves and --fast replays stay deterministic
// (a wall-clock budget stops a solve at another iteration whenever the machine is loaded).
inline constexpr double kNoSolverBudget_s = 1e9;

struct WindowOptions {
  int max_keyframes = 10;  // keyframes kept; the oldest beyond is marginalized (0 = keep all)
  int max_iterations = 10;
  double max_solver_time_s = 0.03;  // wall clock; kNoSolverBudget_s: the iterations alone
  double gravity_m_s2 = 9.80665;
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();  // GNSS antenna in the body frame
  bool newest_covariance = false;  // solve() also computes the newest position's covariance
  // A keyframe whose bias estimate has moved this far from its IMU factor's linearisation point
  // has the interval integrated again at the estimate before the solve (the bias Jacobians
  // are first order: at 2e-3 rad/s over 1 s the rotation's second-order term is ~1e-6 rad).
  double reintegrate_gyro_bias_rad_s = 2e-3;
  double reintegrate_accel_bias_m_s2 = 0.05;
  // Seed B's GNSS factors. The link's initial prior (world frame = ENU at the anchor, so zero) and
  // each new SD ambiguity's, at (phase - code) / lambda (the DDs leave one common ambiguity per
  // block unobserved; this prior holds it, as the RTK EKF's initial sigma does).
  double link_yaw_sigma_rad = 0.05;
  double link_translation_sigma_m = 1.0;
  double ambiguity_init_sigma_cycles = 30.0;
  // Weight ratios to the code sigma (seed B's k factors): SD phase sigma = SD code sigma /
  // phase_sigma_ratio; Doppler sigma (m/s) = the rover's code sigma (m) / doppler_sigma_ratio.
  double phase_sigma_ratio = 100.0;
  double doppler_sigma_ratio = 3.0;
  // Integer ambiguity resolution on the window's own information after each solve (kYes): the
  // float SD ambiguities' covariance from the whole window's Gauss-Newton information, the
  // newest epoch's DD ambiguities by canyon's LAMBDA (rtk/lambda.h) with the ratio and
  // bootstrapped success-rate gates, partial AR dropping the lowest satellites; an accepted
  // fix holds its DDs as constraints (hold_sigma_cycles) until a slip retires an ambiguity, and
  // the window is solved again with them.
  bool resolve_ambiguities = false;
  double ar_ratio = 3.0;
  double ar_min_success_rate = 0.99;
  int ar_min_ambiguities = 4;
  int ar_max_drops = 6;
  double hold_sigma_cycles = 1e-3;
  // The wrong-fix protection of canyon's RTK (rtk_stage.h, "Wrong-fix protection"), reused: the
  // success rate of Qa scaled by the code's a-posteriori variance factor (rtk::CodeVarianceFactor
  // over the epochs' SDs, forgotten over code_variance_time_constant_s), and a fix whose newest
  // epoch's DD code or DD carrier residuals fail a chi-square test (false alarm
  // wrong_fix_false_alarm, rtk::chi2_upper_quantile) after the fixed solve is taken back: its
  // holds go and the window returns to the float.
  // ar_code_variance_weighted: the factor's chi^2 is the window's own code model, each epoch's
  // code DD blocks with the robust weights (gnss_robust_loss, the gate) the solve gives them, at
  // the window's estimate when the epoch is first solved (its IMU prediction), less the three
  // position degrees of freedom; a gated signal's row is not counted. Without it (the RTK
  // stage's form) the factor is over every SD the front end formed, NLOS and FDE exclusions
  // included, which the window has already taken out: on canyon 1 it was 5-20 and the success
  // rate of a 0.1-cycle ADOP float below 0.3.
  bool ar_code_variance_factor = true;
  bool ar_code_variance_weighted = true;
  double code_variance_time_constant_s = 30.0;
  bool wrong_fix_check = true;
  double wrong_fix_false_alarm = 1e-3;
  // Robust GNSS code and Doppler (NLOS): before every solve each epoch's single differences are
  // re-weighted at the window's current estimate (IRLS across the solves: a new epoch at its IMU
  // prediction, an old one at the window's latest estimate), with the loss and threshold of
  // canyon's WLS (spp.h: Cauchy 2.385 in units of the robust scale s = max(1, 1.4826 median
  // |u|)). u = (r - m) / sigma per signal, r its SD code residual (Doppler: range-rate residual)
  // at the estimate, m the median of r over its DD block (Doppler: over the epoch), which takes
  // out the receiver clock (drift) the DDs cancel. The weight w divides the signal's SD variance
  // before the DD covariance is formed, so a reflected reference down-weights its whole block
  // (the DDs then carry it as the common term) and an NLOS satellite only its own row.
  // A signal beyond the gate (|u| / s above the two-sided normal quantile of
  // gnss_gate_false_alarm, sqrt(rtk::chi2_upper_quantile(1, alpha)): 3.29 at 1e-3) is left out
  // of that solve (weight 1e-6), as the WLS's FDE and RtkStage's innovation gate leave out theirs;
  // the loss alone keeps a 30 m reflection at half weight when s is 3 (measured on seedb1).
  // kNone and gnss_gate_false_alarm 0: every signal at its model sigma.
  RobustLoss gnss_robust_loss = RobustLoss::kCauchy;
  double gnss_robust_threshold = 2.385;
  double gnss_gate_false_alarm = 1e-3;
  // Seed B's visual landmarks (visual_factor.h, add_visual). The camera's mount (default: looking
  // along the body's x, level: camera x = -body y, camera y = -body z), the reprojection sigma
  // on the image (whitened on the normalized plane by sigma / focal), a robust loss at scale
  // visual_loss_px (Cauchy: a wrong match hundreds of pixels off pulls with c^2 / r, next to
  // nothing; Huber: with c, three times an inlier's pull at c = 3 sigma), and after each solve an
  // observation whose reprojection error exceeds visual_outlier_px is dropped (its landmark too
  // when it keeps fewer than two keyframes or when half of its observations fail). A track becomes
  // a landmark once two keyframes see it with min_parallax_deg between their rays (DLT
  // triangulation from the window's current poses) at an anchor depth in (min_depth_m,
  // max_depth_m); at most max_landmarks at a time.
  CameraExtrinsic camera{Eigen::Quaterniond(Eigen::Matrix3d{{0, 0, 1}, {-1, 0, 0}, {0, -1, 0}}),
                         Eigen::Vector3d::Zero()};
  double visual_sigma_px = 1.5;
  double camera_focal_px = 1086.16;  // the UrbanNav camera's fx
  enum class VisualLoss : std::uint8_t { kCauchy, kHuber };
  VisualLoss visual_loss = VisualLoss::kCauchy;
  double visual_loss_px = 3.0;
  double visual_outlier_px = 6.0;
  // Before each solve, at the predicted state (the new keyframe's pose propagated by the IMU),
  // observations of landmarks further than this from their prediction are dropped: a wrong
  // match far off never enters the solve. At triangulation each observation must reproject
  // within visual_outlier_px.
  double visual_gate_px = 30.0;
  double min_parallax_deg = 1.0;
  double min_depth_m = 1.0;
  double max_depth_m = 150.0;
  int max_landmarks = 200;
  // Seed B's low-lying selection ([0140]-[0142], vision::assess_landmark) before a track becomes
  // a landmark: its views at the window's current poses must pass the stationarity test and stay
  // below visual_selection.max_elevation_deg; a track that fails waits (more views may pass).
  bool visual_low_lying = false;
  vision::LandmarkSelectionOptions visual_selection{.min_views = 3};
};

struct SolveReport {
  bool usable = false;
  int iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double solver_time_s = 0.0;
  int reintegrated = 0;  // IMU intervals integrated again at moved biases before the solve
  // Ambiguity resolution (WindowOptions::resolve_ambiguities).
  bool fixed = false;
  int n_ambiguities = 0;  // DD ambiguities of the newest epoch offered
  int n_fixed = 0;        // in the accepted subset
  double ratio = 0.0, success_rate = 0.0;
  double adop_cycles = 0.0;  // of the full offered set, the window's information with its holds
  // ADOP of the same set on the float information (the window's factors without the holds): how
  // well the window alone determines the ambiguities this epoch.
  double adop_float_cycles = 0.0;
  double model_success_rate = 0.0;    // the accepted (or last tried) attempt with the model's Qa
  double code_variance_factor = 0.0;  // rtk::CodeVarianceFactor::factor() at this epoch
  bool fix_rejected = false;          // the residual test took a fix back
  double fix_code_statistic = 0.0, fix_code_threshold = 0.0;
  double fix_phase_statistic = 0.0, fix_phase_threshold = 0.0;
  // Visual landmarks (add_visual): in the solve, their reprojection residuals, the observations
  // and landmarks the outlier test dropped after it, and the landmarks triangulated before it.
  int n_landmarks = 0;
  int n_visual_residuals = 0;
  int n_visual_outliers = 0;
  int n_landmarks_dropped = 0;
  int n_landmarks_created = 0;
  // The Ceres problem of the (last) solve: residual and parameter blocks, the tangent-space
  // parameters, the residuals, and the GNSS factors among the blocks (DD code, DD carrier, Doppler,
  // holds excluded, initial link / ambiguity priors included).
  int n_residual_blocks = 0;
  int n_parameter_blocks = 0;
  int n_effective_parameters = 0;
  int n_residuals = 0;
  int n_gnss_residual_blocks = 0;
};

class SlidingWindow {
 public:
  explicit SlidingWindow(const WindowOptions& options = WindowOptions{});

  // The first keyframe and its prior.
  void start(const KeyframeState& first, const KeyframePrior& prior);
  // A keyframe after the newest, with the IMU preintegrated between them (linearized at the newest
  // keyframe's biases); its initial estimate is the newest state propagated by `pre`.
  void add_keyframe(double t_s, const ImuPreintegration& pre);
  // A GNSS antenna position of the newest keyframe (world frame, covariance in m^2).
  void add_position(const Eigen::Vector3d& position_m, const Eigen::Matrix3d& cov_m2);
  // An AHRS attitude of the newest keyframe: its tilt (roll, pitch) enters, not its heading.
  void add_tilt(const Eigen::Quaterniond& body_to_world, double sigma_rad);
  // A vehicle motion constraint (no lateral / vertical velocity, vehicle_factor.h) on the
  // newest keyframe, replacing the one it had.
  void set_vehicle_constraint(const VehicleConstraint& c);
  // Keyframe i's LiDAR factor (its scan's plane matches), replacing the one it had: a LIO
  // associates again after each solve, as an ICP between iterations.
  void set_lidar(int i, const LidarScanCost& cost);
  // The newest keyframe's image features (one per track; a track seen again replaces its
  // observation). Each track's observations wait until it can be triangulated (see
  // WindowOptions::min_parallax_deg), then it is a landmark: its ray and inverse depth in its
  // anchor (the oldest keyframe that sees it) are a window state, every later observation a
  // VisualFactor. Marginalizing the anchor moves the landmark's anchor to its next keyframe
  // (marginalize_oldest has why); a landmark seen by fewer than two keyframes waits again.
  void add_visual(std::span<const VisualObservation> obs);
  int landmarks() const;
  // Track `id`'s landmark in the world frame (its anchor's pose and inverse depth), false when
  // the track is not a landmark.
  bool landmark_position(std::uint64_t id, Eigen::Vector3d* p_world_m) const;
  // Seed B: GNSS factors map into ECEF through the link at this anchor (call once, before the
  // first epoch; the link starts at zero: the world frame is ENU at the anchor).
  void set_enu_anchor(const Eigen::Vector3d& origin_ecef_m);
  // A GNSS epoch on the newest keyframe: pre from it to the epoch (empty at the keyframe), the
  // gyro rate at the epoch, the epoch's single differences from canyon's RTK front end
  // (RtkStage::single_differences: its slip flags restart the ambiguities).
  void add_gnss_epoch(const ImuPreintegration& pre, const Eigen::Vector3d& gyro_rad_s,
                      std::span<const rtk::SingleDifference> sd);
  const std::array<double, kLinkSize>& link() const { return link_; }
  const EnuAnchor& anchor() const { return anchor_; }
  // The current SD ambiguity of (sat, slot), false when none is active.
  bool ambiguity(SatId sat, int slot, double* cycles) const;
  int ambiguities_in_use() const;
  // Moves every keyframe, the marginalization prior and the LiDAR factors' map by delta (world
  // frame): the map and its window re-anchored (seed A's claim 4). GNSS position and tilt
  // factors stay where they are.
  void translate(const Eigen::Vector3d& delta_m);
  // Solves the window, then (kYes) marginalizes down to max_keyframes. max_iterations > 0
  // replaces options.max_iterations for this solve (the time budget still applies).
  enum class Marginalize : std::uint8_t { kNo, kYes };
  SolveReport solve(Marginalize marginalize = Marginalize::kYes, int max_iterations = 0);

  bool started() const { return !keyframes_.empty(); }
  int size() const { return static_cast<int>(keyframes_.size()); }
  const KeyframeState& newest() const { return keyframes_.back().state; }
  const KeyframeState& keyframe(int i) const {
    return keyframes_[static_cast<std::size_t>(i)].state;
  }
  // The newest state moved to t_s by an IMU preintegration from it (prediction, dead reckoning).
  KeyframeState propagate(const ImuPreintegration& pre) const;
  const Eigen::Vector3d& gravity() const { return gravity_; }
  // The newest keyframe's position covariance (world frame, m^2) of the last solve() with
  // Marginalize::kYes and newest_covariance on, marginalized over the window
  // (ceres::Covariance); zero otherwise.
  const Eigen::Matrix3d& newest_position_cov() const { return newest_cov_; }
  const WindowOptions& options() const { return options_; }

 private:
  struct GnssEpoch {
    EpochLink link;
    std::vector<DdBlock> code, phase;
    std::vector<std::vector<int>> phase_amb;  // per phase block: ambiguity slots, ref first
    std::vector<DopplerObs> doppler;
    std::array<double, 1> drift_m_s{};
    // Robust weights (WindowOptions::gnss_robust_loss) of the code blocks' signals (per block:
    // the reference, then its satellites) and of the Doppler rows; 1 = the model sigma.
    std::vector<std::vector<double>> code_w;
    std::vector<double> doppler_w;
    // Time since the previous GNSS epoch; counted: in the code variance factor.
    double dt_s = 0.0;
    bool counted = false;
  };
  struct Ambiguity {
    SatId sat;
    int slot = 0;
    std::array<double, 1> cycles{};
    double init_cycles = 0.0;
    bool in_use = false;        // slot taken
    bool active = false;        // the signal's current ambiguity
    bool prior_folded = false;  // its initial prior went into the marginalization prior
    int refs = 0;               // factors in the window that use it
  };
  struct Keyframe {
    KeyframeState state;
    std::vector<ImuPreintegration> imu_to_next;  // 0 or 1 (the newest has none)
    std::vector<std::pair<Eigen::Vector3d, Eigen::Matrix3d>> positions;
    std::vector<std::pair<Eigen::Quaterniond, double>> tilts;
    std::vector<LidarScanCost> lidar;        // 0 or 1
    std::vector<VehicleConstraint> vehicle;  // 0 or 1
    std::deque<GnssEpoch> gnss;              // deque: the drift blocks keep their addresses
    std::uint64_t serial = 0;                // visual observations name their keyframe by it
  };
  // Linear prior r = S (x [-] x0) + e on the blocks the marginalized keyframes shared with the
  // window (the oldest keyframe's pose and motion, the link, ambiguities); [-] is the pose
  // manifold's Minus for pose blocks.
  struct PriorBlock {
    double* ptr = nullptr;
    int size = 0;
    bool pose = false;
    std::vector<double> x0;
  };
  struct Prior {
    std::vector<PriorBlock> blocks;
    Eigen::MatrixXd sqrt_h;
    Eigen::VectorXd e;
  };
  void marginalize_oldest();
  int new_ambiguity(SatId sat, int slot, double init_cycles);
  // A factor and its parameter blocks (the caller owns the cost).
  struct Term {
    ceres::CostFunction* cost;
    std::vector<double*> blocks;
  };
  // Keyframe k's GNSS factors; the initial priors of the link and the ambiguities the terms use
  // that no marginalization has taken yet (fold: this one does).
  void gnss_factors(Keyframe& k, std::vector<Term>* out);
  // The robust weights of every epoch in the window at the current estimate.
  void reweight_gnss();
  // The code variance factor (ar_code_variance_weighted) over the epochs not yet counted.
  void count_code_variance();
  void initial_gnss_priors(std::vector<Term>* terms, bool fold);
  // Visual tracks: each keyframe's observation (oldest first); a landmark's anchor is the first.
  struct TrackObs {
    std::uint64_t kf = 0;
    Eigen::Vector2d xy;
  };
  struct Track {
    std::vector<TrackObs> obs;
    bool landmark = false;
    std::array<double, 3> lm{};  // anchor camera: x, y (normalized), inverse depth
  };
  const Keyframe* keyframe_of(std::uint64_t serial) const;
  Keyframe* keyframe_of(std::uint64_t serial);
  // Tracks that can now be triangulated become landmarks; returns how many.
  int triangulate_tracks();
  // Landmark t's factors: its anchor's observation (AnchorFactor), then a VisualFactor per later
  // observation.
  void visual_factors(Track& t, std::vector<Term>* out);
  // Drops the observations reprojecting further than limit_px and landmarks out of the depth
  // range (after a solve at visual_outlier_px, before it at visual_gate_px).
  void reject_visual_outliers(double limit_px, SolveReport* report);
  std::map<std::uint64_t, Track> tracks_;  // map: the inverse depth blocks keep their addresses
  std::uint64_t next_serial_ = 0;

  WindowOptions options_;
  Eigen::Vector3d gravity_;
  std::deque<Keyframe> keyframes_;
  Prior prior_;
  Eigen::Matrix3d newest_cov_ = Eigen::Matrix3d::Zero();
  bool gnss_ = false;
  EnuAnchor anchor_;
  std::array<double, kLinkSize> link_{};
  bool link_prior_folded_ = false;
  std::deque<Ambiguity> ambs_;  // deque: the ambiguity blocks keep their addresses
  struct Hold {
    int amb = -1, ref = -1;  // ambiguities
    double dd_cycles = 0.0;  // the fixed integer N_amb - N_ref
  };
  std::vector<Hold> holds_;
  rtk::LambdaSolver lambda_;
  rtk::CodeVarianceFactor code_variance_;
  double last_gnss_t_s_ = 0.0;
  bool have_gnss_t_ = false;
  // LAMBDA on the newest epoch's DD ambiguities; new holds are appended to holds_. float_info:
  // the problem's information without the holds (ADOP).
  void resolve(ceres::Problem* problem, const std::vector<ceres::ResidualBlockId>& hold_ids,
               SolveReport* report);
  // The newest GNSS epoch's DD code and carrier chi-square at the current state (whitened
  // residuals); false when either exceeds its threshold.
  bool fix_residuals_pass(SolveReport* report);
  std::array<std::array<int, rtk::kMaxFrequencies>, kMaxSatIndex> active_amb_{};
};

}  // namespace canyon::fusion
