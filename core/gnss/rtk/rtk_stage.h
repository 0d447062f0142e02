// Carrier-phase RTK against a base receiver: DD float EKF, LAMBDA fix with validation, RTK-NE.
//
// Method (choices and why):
//  - Observables: single differences rover - base per satellite and frequency slot (see
//    double_difference.h for the codes per slot), double differenced against the highest-elevation
//    satellite of each constellation group and slot (seed B Eq. 3-6), separately for phase and
//    code. GPS, Galileo, BeiDou and QZSS; GLONASS is excluded (FDMA inter-frequency phase
//    biases make its DD ambiguities non-integer between unlike receivers). L1-only with
//    frequencies = 1, dual-frequency (L1/L2, E1/E5b, B1I/B2I) with 2.
//  - Satellite positions and clocks are computed for each receiver at its own transmit time
//    (its time tag minus its pseudorange / c minus the satellite clock), with the rover's IODE
//    for both, so the DD model holds for any baseline and base-data age; when the two transmit
//    times are within 1 ms (both receivers tag the same epoch) the base's state is the rover's
//    carried over by its velocity and clock drift (sub-micrometre). Saastamoinen
//    troposphere at each end; broadcast ionosphere is not applied (it cancels to the cm level
//    over the baselines this is for, < 10 km; longer baselines need an ionosphere state).
//  - Float estimator: an EKF over position, velocity (constant-velocity model, white
//    acceleration) and one ambiguity per satellite and slot, held as SINGLE-difference states
//    in cycles with the DD measurement matrix (RTKLIB's layout): a reference change needs no
//    state transformation, and a slip resets one state. Code and phase DDs update it with their
//    full DD covariance (the reference's SD variance correlates every row of a block), one
//    block (reference) after another; the code DDs, which see only the position, enter
//    together as one rank-3 update of their information; the rover's Doppler velocity (from
//    the WLS stage) updates the velocity. Ambiguities start at
//    (phase - code) / lambda with a 30-cycle sigma and carry a tiny random walk.
//  - Odometry (EpochContext::odometry, RTK-LIO): when the epoch carries the antenna's
//    displacement since the filter's previous epoch (the LIO's relative motion), the position
//    is predicted by it, P_pos += its covariance, instead of by the constant velocity and its
//    white acceleration; the velocity keeps its own model. The filter then carries the
//    position's information from epoch to epoch as a static receiver's does, limited by the
//    odometry's drift instead of by accel_sigma_m_s2 (RtkInfo::odometry says it was used).
//  - Cycle slips (cycle_slip.h) on rover and base: LLI bit 0, Doppler-predicted phase,
//    geometry-free jump, tracking gaps and code changes reset that ambiguity; LLI bit 1 (half
//    cycle) keeps the signal in the float but out of AR. A phase DD whose innovation exceeds
//    innovation_gate_sigma also resets its ambiguity (a slip no test saw).
//  - Integer AR: LAMBDA/MLAMBDA (lambda.h) on the DD ambiguities of fixable signals, accepted when
//    the ratio test passes (>= ratio_threshold, 3 by default) AND the bootstrapped success rate of
//    the decorrelated problem is >= min_success_rate. When the full set fails, partial AR drops
//    the satellites one at a time, lowest elevation first (their ambiguities are the noisiest
//    and the most multipath-prone), down to min_fix_ambiguities.
//  - Wrong-fix protection: the fixed solution's DD phase residuals must pass a chi-square test
//    (false alarm wrong_fix_false_alarm) on the phase covariance, and its DD code residuals the
//    same test on the code covariance (NLOS carriers fit a wrong fix; their pseudoranges do
//    not); a failed fix is output as float and never held. Both tests are of this epoch and
//    hold only as far as the code weight is right, and neither sees the failure of a deep
//    canyon: undetected NLOS bias code and phase by nearly constant excess paths, the float
//    (whose position at a standstill is the accumulated code) settles metres off with a
//    decimetre covariance, and a fix next to it fits this epoch's code and phase. So the
//    success-rate gate uses Qa scaled by the code's a-posteriori variance factor (chi^2 per
//    degree of freedom of the code-only DD least squares over the last
//    code_variance_time_constant_s, when > 1): the code's own residuals say how optimistic
//    the model behind Qa is, and the product is nearly independent of the code sigma chosen
//    (try_fix has the reasoning and the references).
//  - Fix-and-hold (optional): a validated fix feeds the integer DDs back as tight pseudo-
//    measurements.
//  - NLOS (RTK-NE): satellites excluded by the configured mask or classified NLOS by the aiding
//    input (SppAiding::weight_scale < 1) leave the float and AR sets; the WLS code solution
//    that seeds the filter uses the remodelling weights (weight_scale) for its pseudoranges.
//  - Pure and allocation-free after construction: all workspace is sized for kMaxAmbiguities.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/estimator/snapshot_stage.h"
#include "core/estimator/stage.h"
#include "core/gnss/rtk/cycle_slip.h"
#include "core/gnss/rtk/double_difference.h"
#include "core/gnss/rtk/lambda.h"
#include "core/gnss/rtk/sd_front_end.h"
#include "core/gnss/spp.h"
#include "core/gnss/weighting.h"

namespace canyon::rtk {

// RTKLIB's Q column meaning.
enum class RtkQuality : std::uint8_t { kNone = 0, kFixed = 1, kFloat = 2, kDgps = 4, kSingle = 5 };

struct RtkOptions {
  bool use_gps = true;
  bool use_galileo = true;
  bool use_beidou = true;
  bool use_qzss = true;
  int frequencies = 2;                 // 1 = L1 only, 2 = dual
  double elevation_mask_rad = 0.2618;  // 15 deg
  // Code SD variance = rover + base variance of this model. The zenith sigma of 0.3 m is
  // geodetic-receiver code (RTKLIB's 0.003 m x eratio 100); without C/N0 (RINEX 2 survey files)
  // the elevation model a = b = 0.3 m applies.
  WeightingOptions code_weighting = [] {
    WeightingOptions w;
    w.cn0_zenith_sigma_m = 0.3;
    return w;
  }();
  // Phase variance per receiver a^2 + b^2 / sin^2(el) (RTKLIB's defaults).
  double phase_sigma_a_m = 0.003;
  double phase_sigma_b_m = 0.003;
  double accel_sigma_m_s2 = 1.0;  // white acceleration of the constant-velocity model
  double init_position_sigma_m = 30.0;
  double init_velocity_sigma_m_s = 10.0;
  double ambiguity_init_sigma_cycles = 30.0;
  double ambiguity_walk_cycles_sqrt_s = 1e-4;
  // Innovation gate (|v| / sqrt(S)); phase rows beyond it reset their ambiguity, code rows are
  // dropped.
  double innovation_gate_sigma = 5.0;
  // Gate of the Doppler velocity update (3-D Mahalanobis distance of its innovation). Only gross
  // outliers: in a deep canyon the filter's own velocity drifts while the WLS's is NLOS-biased,
  // and a tight gate starves the filter of its only velocity input (simulated canyon2: 2D mean
  // 10.1 m with 20 sigma, 13.3 m with 5).
  double velocity_gate_sigma = 20.0;
  double ratio_threshold = 3.0;
  double min_success_rate = 0.99;
  int min_fix_ambiguities = 4;
  bool partial_ar = true;
  int max_partial_drops = 6;
  double ar_elevation_mask_rad = 0.2618;
  bool fix_and_hold = false;
  double hold_sigma_cycles = 0.01;
  bool wrong_fix_check = true;
  // 1e-3, not 1e-4: in simulated canyon 1 (RTK-NE) a fix 15 m off passed at 1e-4 (phase
  // statistic 26.6, threshold 28.4, 6 dof) after the same ambiguities had failed 4 epochs
  // running; the right fixes there and every Nagoya and GSI fix sit below 12 % of the threshold.
  double wrong_fix_false_alarm = 1e-3;
  // Success rate with the code's own a-posteriori variance factor (see "Wrong-fix protection"
  // above): Qa is scaled by max(1, sigma0^2), sigma0^2 = the code-only DD least-squares chi^2
  // per degree of freedom, accumulated over the recent epochs with exponential forgetting of
  // this time constant (0 = this epoch alone). Off: the success rate of the model's Qa.
  bool ar_code_variance_factor = true;
  double code_variance_time_constant_s = 30.0;
  double max_base_age_s = 30.0;
  // The filter restarts after a gap without an RTK epoch longer than this.
  double max_gap_s = 120.0;
  // A satellite whose ambiguity restarted fewer epochs ago than this is a phase reference only
  // when its block has no settled one (see select_references).
  int reference_min_lock_epochs = 10;
  // Fewer satellites than this in the DDs: the epoch's position would rest on the constant-
  // velocity prediction more than on its own data (in a deep canyon, for tens of seconds), so
  // it is reported as no solution (the filter keeps running). 5 = 3 position unknowns plus a
  // reference per constellation of a two-system receiver. RTKLIB likewise reports nothing
  // when its rover code solution fails its validation.
  int min_sats = 5;
  // The code-only fallback (quality single: no base, no DDs, or the update failed) is reported
  // only with GDOP up to this (RTKLIB's maxgdop default); above it the epoch is no solution
  // (singular_geometry). In a deep canyon the few satellites left can sit in the street's strip
  // of sky: simulated canyon 2, RTK-NE, 5 satellites, sigma 800 m, 3.3 km off.
  double max_single_gdop = 30.0;
  // Landmark rows (EpochContext::landmarks, RTK-LIO) beyond this many sigma of their innovation
  // are left out of the epoch (a plane measured on the wrong facade, a moved object).
  double landmark_gate_sigma = 4.0;
  SlipOptions slip;
  SppOptions spp;
  // Satellites left out of the DDs by configuration (e.g. known NLOS directions), on top of the
  // aiding's classes.
  std::vector<SatId> excluded_sats;

  bool is_valid(std::string* error) const;
};

// The SD front end's part of the options (formation, masks, weights, slips, locks).
SdFrontEndOptions sd_front_end_options(const RtkOptions& o);

// What process() did in the last epoch, beyond PositionSolution's fields.
struct RtkInfo {
  RtkQuality quality = RtkQuality::kNone;
  double ratio = 0.0;         // of the accepted (or last tried) AR attempt
  double success_rate = 0.0;  // bootstrapped, of the same
  double adop_cycles = 0.0;   // of the full ambiguity set
  double age_s = 0.0;         // rover time - base time
  int n_sats = 0;             // satellites in the DDs
  int n_phase_dd = 0;
  int n_code_dd = 0;
  int n_ambiguities = 0;      // DD ambiguities offered to AR
  int n_fixed = 0;            // fixed in the accepted subset
  int n_dropped = 0;          // satellites removed by partial AR
  int n_slips = 0;            // ambiguity resets this epoch
  int n_outliers = 0;         // innovation-gate rejections
  bool fix_rejected = false;  // the wrong-fix test rejected an otherwise accepted fix
  double fix_test_statistic = 0.0;
  double fix_test_threshold = 0.0;
  double fix_code_statistic = 0.0;  // the code DDs at the fixed position (same test)
  double fix_code_threshold = 0.0;
  // A-posteriori variance factor of the code DDs (chi^2 / dof of the code-only least squares,
  // forgotten over code_variance_time_constant_s) and the degrees of freedom behind it; the
  // success rate above is of Qa scaled by max(1, factor) when ar_code_variance_factor is on.
  double code_variance_factor = 0.0;
  double code_variance_dof = 0.0;
  double model_success_rate = 0.0;  // the same AR attempt with the model's Qa
  // Landmarks (EpochContext::landmarks): rows offered, rows used (the rest failed the gate), and
  // the HDOP of the DD satellites (one clock per constellation, unweighted) without and with the
  // used landmark rows (no clock: a plane's range has none); NaN where the geometry is singular.
  // The position was predicted by EpochContext::odometry (its interval matched the filter's).
  bool odometry = false;
  int n_landmarks_offered = 0;
  int n_landmarks = 0;
  double hdop_gnss = 0.0;
  double hdop_landmarks = 0.0;
};

inline constexpr int kMaxLandmarks = 16;
// Scratch of landmark_update() (sized once: the update allocates nothing).
struct LandmarkWork {
  LandmarkWork();
  Eigen::MatrixXd ph;  // P H^T, kMaxStates x kMaxLandmarks
  std::array<int, kMaxLandmarks> rows{};
};
// The landmark rows as one block update of a filter whose first 3 of its n states are the ECEF
// position: H = [U 0], R = diag(var_m2) + U map_cov U^T (the map's error once, shared by all
// rows). Rows whose innovation exceeds gate_sigma sigma (of their own S) are left out first.
// (x, P) are updated in place, P full symmetric; returns the rows used. At most kMaxLandmarks
// rows are read.
int landmark_update(const LandmarkInput& in, double gate_sigma, int n, Eigen::VectorXd* x,
                    Eigen::MatrixXd* p, LandmarkWork* work);

class RtkStage final : public SnapshotStage {
 public:
  explicit RtkStage(const RtkOptions& options = RtkOptions{},
                    const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "rtk"; }
  // ctx.base is the base epoch nearest the rover's and ctx.base_station its position (either
  // null or the base older than max_base_age_s: the code-only output, quality single, with the
  // reason); ctx.aiding's classes (RTK-NE) leave NLOS satellites out of the DDs: process().

  void set_initial_position(const Eigen::Vector3d& ecef_m) { wls_.set_initial_position(ecef_m); }
  const RtkInfo& info() const { return info_; }
  // The last epoch's single differences (with slip resets in `fresh`): the fusion window's DD
  // factors are formed from them (core/fusion/dd_factor.h).
  std::span<const SingleDifference> single_differences() const { return sd_; }
  // The float of the last epoch from the GNSS alone (before landmark rows), ECEF, and its
  // position covariance: what a map may be corrected with (RTK-LIO's feedback) without taking
  // back its own landmarks. Valid when info().quality is fixed or float.
  const Eigen::Vector3d& gnss_float_ecef_m() const { return gnss_float_m_; }
  const Eigen::Matrix3d& gnss_float_cov_ecef_m2() const { return gnss_float_cov_m2_; }
  const RtkOptions& options() const { return options_; }
  // The epoch's code-only WLS (the filter's seed): what the integrity monitor anchors the float
  // and fixed positions to.
  const PositionSolution* snapshot_fix() const override {
    return spp_.status == SolutionStatus::kOk ? &spp_ : nullptr;
  }

  static constexpr int kMaxStates = 6 + kMaxAmbiguities;
  static constexpr int kMaxRows = 2 * kMaxAmbiguities + 3;

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;

  // odometry: the displacement over this interval (null: the constant-velocity model).
  void predict(double dt_s, const OdometryInput* odometry);
  void initialise(const PositionSolution& spp);
  int add_ambiguity(int sat_index, int slot);
  void remove_ambiguity(int state);
  void reset_ambiguity(int state, double value_cycles);
  void drop_stale_ambiguities(GnssTime t);
  // One EKF update with the DDs (and the Doppler velocity); false when nothing was usable.
  bool update(const PositionSolution& spp, const Eigen::Vector3d& lin_pos);
  // LAMBDA on the fixable DD ambiguities with partial AR; true with fix_pos_ set on success.
  bool resolve(const Eigen::Vector3d& lin_pos);
  bool try_fix(int n, const Eigen::Vector3d& lin_pos);
  bool validate_fix(int n, const Eigen::Vector3d& lin_pos);
  void hold(int n);
  void fill(const EpochContext& ctx, const PositionSolution& spp, bool fixed,
            PositionSolution* out);
  double chi2_quantile(int dof) const;

  RtkOptions options_;
  // *out = the code-only fix, quality single unless it fails or its GDOP is over the limit.
  void single_fallback(std::string_view why, PositionSolution* out);
  WlsStage wls_;
  // SDs, slips and locks (shared with the fusion window's modes); the EKF maps each signal the
  // front end tracks to one of its ambiguity states.
  SdFrontEnd front_;
  // This epoch's code-only DD least squares over every SD (the filter's innovation gate
  // notwithstanding), behind info_.code_variance_factor.
  CodeVarianceFactor code_variance_;
  LambdaSolver lambda_;
  Eigen::Vector3d base_pos_m_ = Eigen::Vector3d::Zero();
  std::array<bool, kMaxSatIndex> in_dd_{};  // fill(): the satellite is in the DDs

  // Filter state: [pos 3, vel 3, SD ambiguities (cycles)].
  bool initialised_ = false;
  GnssTime t_prev_;
  GnssTime t_start_;   // the filter's (re)start
  double dt_s_ = 0.0;  // this epoch's interval (0 at a start)
  int n_states_ = 6;
  Eigen::VectorXd x_;
  Eigen::VectorXd x0_;  // x before this epoch's update (the innovations' linearisation)
  Eigen::MatrixXd p_;
  std::array<std::array<int, kMaxFrequencies>, kMaxSatIndex> amb_state_{};
  struct AmbInfo {
    int sat_index = 0;
    int slot = 0;
    GnssTime last_seen;
  };
  std::array<AmbInfo, kMaxAmbiguities> amb_info_{};

  // Per epoch.
  std::span<SingleDifference> sd_;    // front_'s
  std::span<const SatGeometry> geo_;  // front_'s
  std::vector<DoubleDifference> dd_;
  int n_dd_ = 0;
  References refs_;
  // EKF workspace. One DD row of H: 3 position entries, and for phase +lambda_i at the
  // satellite's SD ambiguity and -lambda_r at the reference's (no dense H: at most 5 non-zeros).
  struct DdRow {
    int dd = 0;  // index into dd_
    std::array<double, 3> a{};
    int ci = -1, cr = -1;  // ambiguity states (phase rows)
    double li = 0.0, lr = 0.0;
    double var = 0.0, var_ref = 0.0;  // SD variances of the satellite and the reference
  };
  std::array<DdRow, kMaxRows> rows_{};
  // Row c of P (from its lower triangle) into out[0, n).
  void gather_row(int c, int n, double* out) const;
  // The updates with one phase block, all code rows, the Doppler velocity; each ends in
  // kalman_rows with H P in hp_, S in s_ and the innovations in y_. False: S not positive
  // definite.
  bool phase_block(int a0, int len, int n);
  bool code_update(int a0, int a1, int n);
  bool velocity_update(const PositionSolution& spp, int n);
  bool kalman_rows(int len, int n);
  // hp_: rows of H P (row-major, so that a row and W's rows are contiguous); s_: S packed
  // len x len; prow_: gathered rows of P and scratch.
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> hp_;
  Eigen::MatrixXd s_, prow_;
  Eigen::VectorXd v_, y_;
  // AR workspace: DD ambiguity k = x[amb_i_[k]] - x[amb_r_[k]], of SD amb_sd_[k].
  std::array<int, kMaxAmbiguities> amb_i_{}, amb_r_{}, amb_sd_{}, amb_dd_{};
  std::array<bool, kMaxAmbiguities> amb_use_{};
  Eigen::VectorXd a_sel_, b_;
  Eigen::MatrixXd qa_, qxa_, cand_, g_;
  Eigen::Vector3d fix_pos_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d fix_cov_ = Eigen::Matrix3d::Zero();
  int n_sel_ = 0;
  std::array<int, kMaxAmbiguities> sel_{};
  // (sat, slot) pairs of the last LAMBDA problem, to warm-start the next one on the same set.
  std::array<std::int64_t, kMaxAmbiguities> lambda_prev_key_{};
  int n_lambda_prev_ = 0;
  RtkInfo info_;
  PositionSolution spp_;
  // Landmarks: the filter before their rows (restored after the epoch's AR and output, so the
  // map's error never accumulates in the filter), the GNSS-only float, HDOP workspace.
  void landmark_hdop(const EpochContext& ctx);
  // The landmarks offered as their own kind of report (SatKind::kLandmark) after the satellites.
  void landmark_reports(const EpochContext& ctx, PositionSolution* out) const;
  Eigen::VectorXd x_saved_;
  Eigen::MatrixXd p_saved_;
  LandmarkWork landmark_work_;
  static constexpr int kHdopColumns = 3 + 7;  // E, N, U, a clock per constellation
  Eigen::MatrixXd hdop_h_;
  Eigen::Vector3d gnss_float_m_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d gnss_float_cov_m2_ = Eigen::Matrix3d::Zero();
  mutable std::array<double, kMaxRows + 1> chi2_cache_{};
};

}  // namespace canyon::rtk
