// Robust single-point positioning: iterated WLS with IRLS M-estimation, residual FDE and Doppler
// velocity, as the "wls" estimator stage.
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
#include "core/gnss/ephemeris.h"
#include "core/gnss/pseudorange_model.h"
#include "core/gnss/solution.h"
#include "core/gnss/types.h"
#include "core/gnss/weighting.h"

namespace canyon {

enum class RobustLoss : std::uint8_t { kNone, kHuber, kCauchy };
std::string_view to_string(RobustLoss loss);

struct SppOptions {
  // Constellations to use. QZSS shares the GPS receiver clock (QZSST = GPST and the same L1 C/A
  // signal design); every other constellation gets its own clock unknown.
  bool use_gps = true;
  bool use_glonass = true;
  bool use_galileo = true;
  bool use_beidou = true;
  bool use_qzss = true;

  double elevation_mask_rad = 0.1745;  // 10 deg: low satellites are kept but de-weighted
  double cn0_mask_dbhz = 0.0;          // 0 = off; a C/N0 of 0 (unknown) never fails the mask
  WeightingOptions weighting;
  // Add the broadcast URA/SISA and the iono/tropo model residual variances to the code model,
  // as RTKLIB's varerr + vare + vion + vtrp does.
  bool use_model_variances = true;
  bool iono_correction = true;   // Klobuchar (BDS coefficients for BDS when broadcast)
  bool tropo_correction = true;  // Saastamoinen, standard atmosphere

  // IRLS M-estimator on standardised residuals u = v * sqrt(w) / sqrt(1 - h) / s, with the
  // robust scale s = max(1, 1.4826 * median |u|). Thresholds in units of s: Huber 1.345 and
  // Cauchy 2.385 give 95 % efficiency under Gaussian noise (Holland & Welsch 1977).
  RobustLoss robust_loss = RobustLoss::kCauchy;
  double robust_threshold = 2.385;
  int robust_max_iterations = 20;

  // Residual FDE: while the global test (sum of squared standardised residuals > chi-square
  // quantile at 1 - fde_false_alarm) fails, the worst standardised residual exceeds
  // fde_local_threshold and a redundancy of at least 2 remains, exclude it and re-solve.
  bool fde = true;
  double fde_false_alarm = 1e-3;
  double fde_local_threshold = 4.0;
  int fde_max_exclusions = 8;

  int max_iterations = 15;      // Gauss-Newton iterations per solve (from the Earth's centre 6-8)
  double convergence_m = 1e-4;  // position + clock update norm that ends Gauss-Newton

  // Doppler velocity: zenith sigma of the range rate of a strong signal; the C/N0 + elevation
  // shape of `weighting` scales it like the code variance.
  bool doppler_velocity = true;
  double doppler_zenith_sigma_m_s = 0.1;

  // The previous fix (propagated with its velocity) is the linearisation point when it is at most
  // this old; older fixes restart from the Earth's centre.
  double max_prediction_age_s = 30.0;
  // Without the motion prior (below): sigma of that prediction when it arbitrates between
  // robust starts (several satellite subsets that each fit): 1 s of unmodelled vehicle
  // acceleration plus Doppler velocity error is a few metres; 10 m keeps it a tie-breaker
  // between minima tens of metres apart, not a filter.
  double prediction_sigma_m = 10.0;

  // Motion prior (default on: road vehicles). The previous fix moved by its Doppler velocity is
  // a strong prior: Doppler is a carrier-phase rate, far less hurt by NLOS than the code, so the
  // propagated position is good to the previous fix's own error plus a metre or so. It enters
  // the normal equations (robust stage) as a 2-D pseudo-observation on the local horizontal
  // (the vertical is the height track's), with covariance
  //   P_pred = P_prev + P_vel dt^2 + (motion_accel_sigma_m_s2 dt^2 / 2)^2 I,
  // the last term an unknown constant acceleration over the interval (urban driving: braking,
  // pulling away and turning are 1-3 m/s^2). It weighs as in a Kalman update (times the epoch's
  // robust scale^2, so its share is right when the data are noisier than modelled) and carries
  // the same robust loss on its Mahalanobis distance, so in the multi-start it arbitrates
  // between satellite subsets that each fit. Two safeguards keep it from locking:
  //  - the fix's covariance is the bound that holds for any correlation between the prediction
  //    and the data (they share NLOS biases that persist for seconds): (1 + g) X + (1 + 1/g) Y
  //    over the data's and the prediction's shares (g = 1 is covariance intersection's 2 J^-1),
  //    so the chain never shrinks the covariance by counting the same errors twice;
  //  - the data-only fix is tested against the prediction (chi-square, 2 dof, at
  //    1 - fde_false_alarm); when inconsistent the prior is rejected (WlsDiagnostics), the epoch
  //    re-solved without it, and the next prediction starts from this epoch's data-only fix.
  bool motion_prior = true;
  double motion_accel_sigma_m_s2 = 2.0;

  // Covariance terms that residual statistics alone miss (the a-posteriori variance factor is
  // always applied): the spread of competing robust minima (other satellite subsets that also
  // fit, weighted by their likelihood), and the position effect of NLOS delays just too small to
  // be flagged on the accepted satellites, at the epoch's flagged fraction (large where the
  // redundancy is low and many satellites were down-weighted; nothing in a clean epoch). The
  // latter is kept out of the motion prior's chain: such biases persist, so they are common to
  // the prediction and the next epoch's data and enter each fix once, through its own term.
  bool honest_covariance = true;

  // One-sided outlier model. NLOS reception and multipath on a blocked direct path only lengthen
  // the measured range, so after the clock fit a genuine outlier shows a positive residual
  // (pseudorange minus model); code multipath with the direct path present is bounded to a few
  // metres of either sign. A large negative residual therefore means the clock (and with it the
  // height) was dragged by a group of delayed satellites. Negative standardised residuals are
  // judged against robust_threshold * negative_threshold_ratio (and FDE ranks them by
  // |u| / ratio), so the fit has to explain them instead of trimming them. 1 = symmetric.
  double negative_threshold_ratio = 2.0;

  // Height aiding (default on: kinematic road use; set false for aircraft/drones or static
  // surveys where the height is wanted unaided). A road vehicle's ellipsoidal height changes
  // slowly, while urban geometry leaves height and clock nearly collinear (all satellites above,
  // NLOS delays pull both), so a bad epoch diverges vertically first and drags the horizontal
  // with it. A 1-D track of the height (predicted with the Doppler vertical velocity, updated
  // with each fix's *unaided* height and its unaided vertical variance, innovation-gated) enters
  // the normal equations as a pseudo-observation on the local up axis. Its sigma grows with
  // time since the last accepted update at height_rate_sigma_m_s (road grades of a few percent
  // at urban speeds plus Doppler vertical velocity error), so the aid fades out in a long bad
  // stretch instead of locking a wrong height; good geometry outweighs it everywhere else.
  bool height_aiding = true;
  double height_rate_sigma_m_s = 0.5;
  double height_min_sigma_m = 1.0;  // floor of the track sigma (broadcast-orbit/tropo biases)
  double height_gate_sigma = 4.0;   // innovation gate of a track update, in sigma
  // A track not updated for this long (or across a gap with no fix) restarts from the next fix.
  double height_max_age_s = 120.0;

  bool is_valid(std::string* error) const;
};

// SppAiding (per-satellite NLOS aiding, EpochContext::aiding) is in core/estimator/stage.h.

// Per-epoch internals of the WLS stage that PositionSolution has no field for (yet).
struct WlsDiagnostics {
  bool height_aided = false;          // the height pseudo-observation was in the final fix
  double height_prior_m = 0.0;        // track height (ellipsoidal) it pulled towards
  double height_prior_sigma_m = 0.0;  // and its sigma
  double unaided_height_m = 0.0;      // the fix's height without the aid (NaN: not observable)
  double unaided_height_sigma_m = 0.0;
  bool height_track_updated = false;  // this fix passed the gate and updated the track
  // Motion prior (see SppOptions::motion_prior).
  bool motion_prior_available = false;    // a prediction with covariance existed this epoch
  bool motion_prior_used = false;         // it was in the final fix
  bool motion_prior_rejected = false;     // the data-only fix failed the consistency test
  double motion_prior_sigma_m = 0.0;      // horizontal sigma of the prediction, sqrt(trace)
  double motion_prior_mahalanobis = 0.0;  // data-only fix vs prediction, horizontal (2 dof)
  double variance_factor = 1.0;           // a-posteriori factor applied to the covariance
  double robust_scale = 1.0;              // robust scale of the standardised residuals
  double hypothesis_sigma_m = 0.0;        // spread of competing robust minima, sqrt(trace)
  double flagged_fraction = 0.0;          // down-weighted or excluded among tested satellites
};

// The "wls" stage: one robust SPP fix (and Doppler velocity) per epoch. Construct with validated
// options; process() allocates nothing after construction, provided the caller reuses `out`.
class WlsStage final : public SnapshotStage {
 public:
  explicit WlsStage(const SppOptions& options = SppOptions{},
                    const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "wls"; }

  // A first linearisation point (e.g. the RINEX APPROX POSITION XYZ); not needed for
  // convergence, it only saves iterations on the first epoch.
  void set_initial_position(const Eigen::Vector3d& ecef_m);
  const SppOptions& options() const { return options_; }
  // Internals of the last process() call (height aiding state).
  const WlsDiagnostics& diagnostics() const { return diag_; }

  // Maximum unknowns: x, y, z and clocks of GPS(+QZSS), GLONASS, Galileo, BeiDou.
  static constexpr int kMaxClocks = 4;
  static constexpr int kMaxUnknowns = 3 + kMaxClocks;
  using Matrix = Eigen::Matrix<double, kMaxUnknowns, kMaxUnknowns>;
  using Vector = Eigen::Matrix<double, kMaxUnknowns, 1>;

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;
  struct Candidate {
    int report_index = 0;
    SatId sat;
    int clock = 0;  // clock column - 3
    double pr_m = 0.0;
    double doppler_hz = 0.0;
    double cn0_dbhz = 0.0;
    double freq_hz = 0.0;
    double tgd_m = 0.0;
    double aiding_scale = 1.0;
    SatState st;
    PseudorangeVarianceTerms var_terms;  // C/N0 part of the code model (fixed over the epoch)
    // Ionosphere at iono_pos_m_ (see linearise()).
    double iono_m = 0.0;
    double iono_var_m2 = 0.0;
    // Per iteration.
    Eigen::Vector3d los = Eigen::Vector3d::Zero();  // unit vector receiver -> satellite
    double sin_el = 1.0;
    double el_rad = 0.0, az_rad = 0.0;  // at the last ionosphere refresh / final fix only
    double residual_m = 0.0;
    double var_m2 = 1.0;        // model variance
    double robust = 1.0;        // M-estimator weight factor in (0, 1]
    double leverage = 0.0;      // hat-matrix diagonal
    double std_residual = 0.0;  // standardised residual (before the robust scale)
    bool masked = false;        // below the elevation mask at the current iterate
    bool excluded = false;      // excluded by FDE
    double weight() const { return aiding_scale * robust / var_m2; }
    bool active() const { return !masked && !excluded; }
  };

  // Normal equations in block form. Every pseudorange row is (-los, e_clock): N has a 3x3
  // position block, a 3-vector and a scalar per clock and no clock-clock coupling, so it is
  // accumulated with 10 multiply-adds per satellite (49 dense) and the clocks are eliminated in
  // closed form (Schur complement on the position block).
  struct BlockNormal {
    std::array<double, 9> pp{};                          // position block (row-major, symmetric)
    std::array<std::array<double, 3>, kMaxClocks> pc{};  // position-clock coupling per clock
    std::array<double, kMaxClocks> cc{};                 // clock diagonal
    std::array<double, 3> bp{};
    std::array<double, kMaxClocks> bc{};
    std::array<bool, kMaxClocks> used{};
    int rows = 0;
    int unknowns = 3;
  };
  // Of the active candidates, plus the height pseudo-observation and the motion prior when
  // active and wanted.
  void block_normal(BlockNormal* n, bool with_height = true, bool with_prior = true) const;
  // Solution and inverse of N (each when non-null; N^-1 is formed either way for the check);
  // false when N is not positive definite or its 1-norm reciprocal condition number is below
  // min_rcond.
  static bool solve_block(const BlockNormal& n, Vector* dx, Matrix* inv, double min_rcond);
  // The part of solve_block the update needs: S^-1 of the Schur complement S = P - B D^-1 B^T
  // (false when S or D is not positive definite), the reduced right-hand side and D^-1.
  struct BlockFactor {
    std::array<double, 9> si{};
    std::array<double, 3> r{};
    std::array<double, kMaxClocks> d_inv{};
  };
  static bool factor_block(const BlockNormal& n, BlockFactor* f);
  static void block_dx(const BlockNormal& n, const BlockFactor& f, Vector* dx);
  // Elevation and azimuth of every candidate at x_ (for the reports).
  void compute_az_el();
  // Broadcast ionosphere (and its variance, el and az) of every candidate at x_ (geodetic llh).
  void refresh_iono(const EpochContext& ctx, const Eigen::Vector3d& llh);

  // Gauss-Newton from x_; false on too few signals / singular geometry (status set).
  bool gauss_newton(const EpochContext& ctx, int* iterations, SolutionStatus* status);
  // Residuals, masks and variances at x_.
  void linearise(const EpochContext& ctx);
  // Motion prior: prediction and covariance at the start of the epoch, activation in the
  // robust stage, and the consistency test of the final fix (false: reject the prior).
  void predict_motion(GnssTime t);
  void activate_prior();
  bool prior_consistent();
  // Height track: prediction to this epoch, and update from the final fix.
  void predict_height(GnssTime t);
  void update_height(const Eigen::Vector3d& llh, double chi2_factor);
  // Robust threshold for a standardised residual of this sign (one-sided outlier model).
  double threshold_for(double z) const;
  // Leverages and standardised residuals with the current weights; returns the robust scale
  // (with_scale; else 1).
  double standardise(bool with_scale = true);
  // Robust factors from the residuals at x_ with a fixed scale; true when they stopped changing.
  bool robust_reweight(double scale);
  double robust_cost(double scale) const;
  // Whitened rows (sqrt(w) h, sqrt(w) residual) of the active candidates.
  int collect_rows();
  bool lmeds_start(Vector* x_start, double* scale);
  // The LS fix passes the global and local residual tests at the model scale (after
  // standardise()): LMedS has nothing to find.
  bool ls_fit_consistent() const;
  // Residuals moved to x_ + dx along the Jacobian at the last linearisation (x_ not changed).
  void advance_linear(const Vector& dx);
  // IRLS with the fixed scale_ from the current x_ and weights.
  bool irls(const EpochContext& ctx, int* iterations, SolutionStatus* status);
  // From the converged LS fix in x_: multi-start IRLS; sets scale_.
  bool robust_solve(const EpochContext& ctx, int* iterations, SolutionStatus* status);
  // robust_solve (or plain LS) followed by residual FDE; false when the fit failed.
  bool robust_fde(const EpochContext& ctx, int* iterations, SolutionStatus* status);
  void fill_solution(const EpochContext& ctx, int iterations, PositionSolution* out);
  // Position covariance of biases the robust loss could not detect (see honest_covariance).
  Eigen::Matrix3d undetected_bias_cov();
  void solve_velocity(PositionSolution* out);
  // Range-rate row (h over vx vy vz drift, and observed minus modelled at zero velocity); false
  // when the candidate is not used or has no Doppler.
  bool doppler_row(const Candidate& c, Eigen::Vector4d* h, double* y) const;
  double chi2_quantile(int dof) const;

  SppOptions options_;
  std::vector<Candidate> cand_;
  // Quantile at 1 - fde_false_alarm per dof; 0 = not computed yet (see chi2_quantile).
  mutable std::array<double, 256> chi2_table_{};
  Vector x_ = Vector::Zero();  // x, y, z, clocks (m)
  std::array<bool, kMaxClocks> clock_used_{};
  Matrix n_inv_ = Matrix::Zero();
  double sin_mask_ = 0.0;  // sin(elevation_mask_rad)
  // Ionosphere cache: the broadcast delays of all candidates at iono_pos_m_, refreshed when the
  // iterate is more than kIonoRefresh_m from it (see linearise()).
  bool iono_valid_ = false;
  IonoSource iono_source_ = IonoSource::kOff;  // of the last refresh_iono
  // linearise() at an x_ equal to lin_x_ (bit for bit) reproduces its outputs, so it is skipped:
  // every Gauss-Newton run ends with a linearisation at the solution, and the next one (after a
  // re-weighting) starts there.
  bool lin_valid_ = false;
  Vector lin_x_ = Vector::Zero();
  Eigen::Vector3d iono_pos_m_ = Eigen::Vector3d::Zero();
  double scale_ = 1.0;  // robust scale of the current epoch (>= 1: the model sigma is the floor)
  // LMedS subsets per epoch. Fewer, adaptively (RANSAC's N = log(1 - P) / log(1 - w^p) at the
  // inlier share w of the best subset so far), was tried: 8 % fewer instructions on UrbanNav
  // TST, but Smartloc Berlin's 3-D mean error grew from 35.5 to 39.1 m.
  static constexpr int kLmedsTrials = 64;
  // IRLS steps move the residuals linearly until the position has drifted this far from the last
  // exact linearisation. What that leaves out over 0.1 m: the line-of-sight change (0.1 m over
  // 20,000 km: 2.5e-10 m), the Sagnac term's gradient (< 1e-6 m), the troposphere's height
  // gradient (0.3 mm/m at the zenith, < 1.5 mm/m at a 10 deg mask: < 0.15 mm) and the
  // elevation-dependent variances and masks (elevations change by < 2e-8 rad).
  static constexpr double kLinearDrift_m = 0.1;
  // Scratch, sized once (members, not stack). A whitened row sqrt(w) (-los, e_clock), sqrt(w) v.
  struct Row {
    std::array<double, 3> a{};  // sqrt(w) (-los)
    double sw = 0.0;            // sqrt(w): the clock coefficient
    double y = 0.0;
    int clock = 0;
  };
  std::array<Row, kMaxSatIndex> rows_{};
  std::array<int, kMaxSatIndex> rows_idx_{};
  std::array<double, kMaxSatIndex> best_robust_{};
  bool have_prediction_ = false;
  Eigen::Vector3d predicted_pos_m_ = Eigen::Vector3d::Zero();

  // Motion prior of the current epoch: rows e, n of the local horizontal at the prediction;
  // information of P_pred (2x2); lambda scaling it in the normal equations (scale^2); robust
  // factor; residual prediction minus iterate (set by linearise()).
  bool prior_available_ = false;  // prediction and covariance exist
  bool prior_active_ = false;     // in the normal equations (available, enabled, not rejected)
  Eigen::Matrix<double, 2, 3> prior_rows_ = Eigen::Matrix<double, 2, 3>::Zero();
  Eigen::Matrix2d prior_cov_m2_ = Eigen::Matrix2d::Identity();
  Eigen::Matrix2d prior_info_ = Eigen::Matrix2d::Identity();
  double prior_lambda_ = 0.0;
  double prior_robust_ = 1.0;
  Eigen::Vector2d prior_residual_m_ = Eigen::Vector2d::Zero();
  Eigen::Matrix3d hypothesis_cov_m2_ = Eigen::Matrix3d::Zero();  // see robust_solve()

  // Height pseudo-observation at the current iterate (set by linearise()).
  bool height_active_ = false;  // track valid this epoch and the iterate near the surface
  Eigen::Vector3d up_ = Eigen::Vector3d::Zero();
  double height_residual_m_ = 0.0;  // track height minus iterate height
  double height_prior_var_m2_ = 0.0;
  WlsDiagnostics diag_;

  // State between epochs.
  bool height_track_valid_ = false;
  GnssTime height_t_;       // time of the last accepted update
  GnssTime height_pred_t_;  // time the track was last propagated to
  double height_track_m_ = 0.0;
  double height_track_var_m2_ = 0.0;
  bool have_prev_ = false;
  GnssTime prev_t_;
  Eigen::Vector3d prev_pos_m_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d prev_vel_m_s_ = Eigen::Vector3d::Zero();
  bool prev_has_vel_ = false;
  double prev_vel_up_var_m2_s2_ = 0.0;
  bool prev_has_cov_ = false;
  Eigen::Matrix3d prev_cov_ecef_m2_ = Eigen::Matrix3d::Zero();  // chain part, see fill_solution
  Eigen::Matrix3d chain_cov_ecef_m2_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d prev_vel_cov_ecef_m2_s2_ = Eigen::Matrix3d::Zero();
  GnssTime ctx_t_;          // receiver time tag of the epoch being processed
  bool ctx_aided_ = false;  // the epoch being processed has an SppAiding
  std::array<double, kMaxClocks> prev_clock_m_{};
  Eigen::Vector3d initial_pos_m_ = Eigen::Vector3d::Zero();
};

}  // namespace canyon
