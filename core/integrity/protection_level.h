// Horizontal and vertical protection levels: ARAIM-style solution separation for the snapshot
// least-squares rungs (WLS, CR-WLS), K-sigma from the covariance for the others.
//
// Sources and assumptions
// -----------------------
// The algorithm is the "baseline advanced RAIM user algorithm" of Blanch, Walter, Enge et al.
// (ION GNSS 2012; IEEE Trans. AES 51(1), 2015, "Baseline Advanced RAIM User Algorithm and
// Possible Improvements"):
//  - fault hypotheses k with prior probabilities P_k; for each, the subset solution x_k without
//    the satellites of k, its covariance sigma_k^2 and the separation x_k - x_0 with its own
//    covariance sigma_ss,k^2 (both from the satellites' error model, not from residuals);
//  - the test: |x_k,q - x_0,q| <= T_k,q = K_fa,q sigma_ss,k,q on every axis q (E, N; U when a
//    vertical alert limit is set), K_fa,q = Q^-1(P_FA,q / (2 N_k));
//  - the protection level per axis solves (half-interval search)
//      2 Q(PL / sigma_0,q) + sum_k P_k Q((PL - T_k,q) / sigma_k,q) = PHMI_q (1 - P_nm / IR)
//    with the horizontal budget split evenly over E and N, HPL = sqrt(PL_E^2 + PL_N^2);
//  - P_nm, the prior of the fault modes left unmonitored, must stay below a share of the
//    integrity risk IR, else the protection level is unavailable.
// Where canyon departs from it, and why:
//  - Priors per satellite come from its line-of-sight class (LiDAR / camera aiding), elevation
//    and C/N0 instead of a constant P_sat = 1e-5: in a street canyon undetected NLOS is the
//    dominant fault, it is far more likely than a satellite fault, and it is more likely at low
//    elevation and low C/N0 (the same dependence canyon's weighting model uses). The defaults are
//    engineering values, not fitted tables (the overbounding item is separate).
//  - Hypotheses: every single satellite, pairs among the riskiest satellites (those with a prior
//    of at least pair_threshold, at most max_pair_satellites of them: the pair count grows
//    quadratically), and each constellation (P_const). The unmonitored prior is computed from
//    the priors (Poisson-binomial): P(>= 2 faults) minus the monitored pairs' "exactly these two"
//    mass, plus the priors of hypotheses whose subset cannot be solved. Where that exceeds the
//    budget (many satellites at canyon priors, i.e. open sky) the pairs give way to fault groups
//    (Blanch et al. 2015's fault consolidation): satellites dealt round-robin by azimuth into
//    fault_groups groups, every pair of groups a hypothesis, so that every double fault is
//    monitored and only P(>= 3 faults) is left.
//  - Nominal error: the solution's own weights W (elevation + C/N0 model, NLOS scale, robust
//    down-weighting) with variance 1/w_i, at least sigma_ob^2 of an overbound table fitted to data
//    when one is configured (`nominal`: by class and elevation, core/integrity/overbound.h), plus
//    for corrected NLOS (CR-WLS) the uncertainty of the correction, max(cnlos_sigma_m,
//    cnlos_sigma_fraction * delay). No nominal bias term (ARAIM's
//    b_nom): the canyon biases are what the fault hypotheses model. The model is scaled per axis
//    so that sigma_0 is never below the published (honest) covariance, which carries the
//    estimator's a-posteriori variance factor and competing-hypothesis terms.
//  - Separations come from the post-fit residuals r of the published fix x: x_k - x = S_k r for
//    the linear subset estimator S_k, x_k - x_0 = (S_k - S_0) r. The WLS stage's height and motion
//    pseudo-observations are not in the per-satellite reports, so the monitored solutions are
//    satellite-only: the tests use x_k - x_0, and the known offset x - x_0 = -S_0 r is added to
//    the protection level of each axis.
//  - A position that is not a snapshot fix but has one behind it at the same epoch (RTK float,
//    the LIO's and the fusion window's outputs: EstimatorStage::snapshot_fix()) is bounded
//    through it (anchored separation): its error is the snapshot's plus the known difference d,
//    so the snapshot's per-axis levels plus |d| bound it at the same integrity risk, whatever its
//    own covariance claims. Conservative (the float is usually closer to the truth than the
//    snapshot) but it does not trust a covariance that undetected NLOS code makes optimistic: on
//    simulated canyon 1 the RTK float's 0.2 m sigma came with 7 m errors at every epoch.
//  - The covariance method (fixed RTK, holds, dead reckoning) is weaker: it assumes the published
//    covariance is Gaussian and honest and monitors no fault. HPL = sqrt(-2 ln PHMI_H) sigma_major
//    (the tail of a 2-D Gaussian beyond K times its major axis is at most exp(-K^2 / 2)), VPL =
//    Q^-1(PHMI_V / 2) sigma_U; for a fixed RTK solution the wrong-fix probability 1 - P_s
//    (bootstrapped success rate) is taken from the budget first.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "core/common/param_spec.h"
#include "core/gnss/solution.h"
#include "core/integrity/overbound.h"

namespace canyon {

// Whether a solution may be used, as its protection levels say. The strings are stable: JSON,
// .pos, DDS, CAN and NMEA map them.
enum class IntegrityStatus : std::uint8_t {
  kUnavailable,  // no protection level (no fix, too few satellites, unmonitored faults too likely)
  kOk,           // HPL <= HAL (and VPL <= VAL when monitored), no subset separated
  kAlert,        // do not use: a protection level exceeds its alert limit or a test failed
};
std::string_view to_string(IntegrityStatus s);  // "unavailable", "ok", "alert"

// How the protection levels were formed (solution separation is the strong one).
enum class IntegrityMethod : std::uint8_t {
  kNone,
  kSolutionSeparation,  // snapshot least squares (WLS, CR-WLS): ARAIM-style fault hypotheses
  kCovariance,  // K sigma from the published covariance (hold, no snapshot fix): no fault model
  // RTK float, LIO, fusion: solution separation on the epoch's snapshot fix plus the known
  // distance from it to the published position (never below the covariance level)
  kAnchoredSeparation,
};
// "none", "solution_separation", "covariance", "anchored_separation"
std::string_view to_string(IntegrityMethod m);

// Protection levels of one solution. hpl_m and vpl_m are 0 when not computed; `text` says "ok",
// "alert: HPL 14.2 m > AL 10 m", "alert: C14 separates ..." or why not ("unavailable: ...").
struct IntegrityInfo {
  IntegrityStatus status = IntegrityStatus::kUnavailable;
  IntegrityMethod method = IntegrityMethod::kNone;
  double hpl_m = 0.0;
  double vpl_m = 0.0;
  int n_hypotheses = 0;           // fault hypotheses monitored (solution separation)
  double p_unmonitored = 0.0;     // prior of the fault modes left unmonitored (RTK: wrong fix)
  bool separation_fault = false;  // a subset solution separated beyond its threshold
  double chi2_ratio = 0.0;        // residual chi-square over its threshold (> 1: inconsistent)
  ReasonText text;
};

struct IntegrityOptions {
  // Budgets per epoch.
  double integrity_risk = 1e-4;        // IR: probability of an error beyond the PL (H + V)
  double horizontal_share = 0.5;       // of IR and of the false-alert budget given to horizontal
  double false_alert_rate = 1e-3;      // continuity: P_FA of the separation tests
  double max_unmonitored_share = 0.5;  // P_nm above this share of IR: unavailable
  // Alert limits.
  double horizontal_alert_limit_m = 10.0;
  double vertical_alert_limit_m = 0.0;  // 0: vertical not monitored (road use), VPL still given
  // Fault priors per satellite and epoch, by class.
  double p_los = 1e-3;        // the aiding saw the direct path (LiDAR / camera miss)
  double p_multipath = 1e-2;  // direct path with a reflection beside it
  double p_cnlos = 1e-2;      // corrected NLOS: the reflector (delay) is wrong
  double p_nlos = 5e-2;       // blocked, used de-weighted (r-wls, FNLOS)
  double p_unknown = 1e-3;    // not classified (no aiding): undetected NLOS
  // Undetected-NLOS risk: the class prior is multiplied by 10^(d_el r_el + d_cn0 r_cn0), r_el
  // rising linearly from 0 at risk_elevation_deg to 1 at the horizon and r_cn0 from 0 at
  // risk_cn0_dbhz to 1 at risk_cn0_dbhz - risk_cn0_span_db (unknown C/N0: 0); capped at p_max.
  double risk_elevation_deg = 30.0;
  double risk_elevation_decades = 1.0;
  double risk_cn0_dbhz = 40.0;
  double risk_cn0_span_db = 15.0;
  double risk_cn0_decades = 1.0;
  double p_max = 0.2;
  // A whole constellation (clock/orbit upload). ARAIM ISMs give 1e-8 (GPS) to 1e-4 (Galileo,
  // early); 1e-5 here: a weak second constellation that cannot be separated then costs 10 % of IR.
  double p_constellation = 1e-5;
  // Pairs for the riskiest satellites.
  double pair_threshold = 1e-3;
  double max_pair_satellites = 16;
  // Fault groups: where the pairs leave more multiple faults unmonitored than the budget allows,
  // the satellites are dealt round-robin by azimuth into this many groups (at most a third of the
  // satellites) and every pair of groups is a hypothesis instead (0 = off).
  double fault_groups = 8;
  // Uncertainty of a CR-WLS correction (one sigma).
  double cnlos_sigma_m = 2.0;
  double cnlos_sigma_fraction = 0.25;
  // Time-correlated errors of an RTK float (IntegrityMonitor::float_variance_factor): the filter
  // averages its code as if every epoch were independent, so at 1 Hz its covariance shrinks as
  // 1/n while code multipath correlated over tens of seconds does not average away (Nagoya, float
  // forced: 1.6 cm sigma, 2-8 cm errors). The published float covariance and its covariance
  // level are scaled by the variance-of-the-mean factor of a first-order Gauss-Markov error of
  // this correlation time over the filter's span; never the filter's state, its ambiguity search
  // or a fixed solution. 0 = off. Default 30 s: measured, see the key's doc (integrity_params).
  double float_correlation_s = 30.0;
  // Nominal error overbounds from data (config/integrity/overbound_*.csv; empty: the weights
  // alone). A signal's class picks its rows: LOS and corrected NLOS the LOS rows, multipath the
  // MULTIPATH rows, NLOS the NLOS rows, FNLOS its own (else the NLOS) rows, unclassified the
  // UNKNOWN rows in an NLOS-aided fix (kSingleAided: what its classifier left undecided) and the
  // "all" rows in a fix without aiding (every signal is unclassified there); a class without rows
  // takes the "all" rows. canyond's and canyon solve's default is a shipped street table with
  // the covariance inflated (config/canyond_config.h: default_integrity_options()); an
  // IntegrityOptions{} has none.
  OverboundTable nominal;
  // Publish at least the nominal model's covariance (IntegrityMonitor::inflate_covariance): a
  // solution-separation fix whose covariance is below the model's all-in-view one (per the
  // horizontal trace and the vertical variance) is scaled up to it. With a fitted table this makes
  // the published sigma an overbound too, not only the protection level.
  bool inflate_covariance = false;

  // "key: value outside [min, max] unit".
  bool is_valid(std::string* error) const;
  bool operator==(const IntegrityOptions&) const = default;
};
std::span<const ParamSpec<IntegrityOptions>> integrity_params();

// The standard normal tail Q(x) = P(Z > x) and its inverse (p in (0, 1)).
double normal_tail(double x);
double normal_tail_inverse(double p);

// The monitor: holds the scratch of one epoch (sized at construction, nothing allocated after).
class IntegrityMonitor {
 public:
  explicit IntegrityMonitor(const IntegrityOptions& options = IntegrityOptions{});
  const IntegrityOptions& options() const { return options_; }

  // Solution separation for single / single_aided fixes whose satellite reports carry the fix's
  // own post-fit residuals (`snapshot_residuals`: the WLS and CR-WLS stages; not a fusion or LIO
  // stage, whose position is not that fix); anchored separation for any other position with a
  // snapshot fix of the same epoch behind it (`snapshot`: EstimatorStage::snapshot_fix(); RTK
  // float, LIO, fusion) unless it is a fixed RTK solution; covariance-based otherwise (fixed RTK,
  // holds, dead reckoning); unavailable without a fix.
  void compute(const PositionSolution& sol, bool snapshot_residuals, IntegrityInfo* out) {
    compute(sol, snapshot_residuals, nullptr, out);
  }
  void compute(const PositionSolution& sol, bool snapshot_residuals,
               const PositionSolution* snapshot, IntegrityInfo* out);
  void solution_separation(const PositionSolution& sol, IntegrityInfo* out);
  // A position `sol` that is not the snapshot fix `snapshot` of its epoch: its error is the
  // snapshot's plus the known difference d = sol - snapshot, so the snapshot's solution-separation
  // levels moved out by |d| per axis bound it, whatever sol's own covariance claims (an RTK float
  // on undetected NLOS code settles metres off with a decimetre covariance). The levels are never
  // below sol's covariance level; inflate_covariance() then publishes at least the snapshot model's
  // covariance plus d d^T.
  void anchored_separation(const PositionSolution& sol, const PositionSolution& snapshot,
                           IntegrityInfo* out);
  // The covariance level of sol with its covariance scaled by var_factor (the float's factor).
  void covariance_based(const PositionSolution& sol, IntegrityInfo* out,
                        double var_factor = 1.0) const;
  // For an RTK float with its filter span (sol.rtk): the variance of the mean of n = span / dt + 1
  // samples of a first-order Gauss-Markov error (correlation time tau =
  // options().float_correlation_s, rho = exp(-dt / tau)) over that of n independent ones,
  //   f = 1 + 2 sum_{k=1}^{n-1} (1 - k / n) rho^k   (1 <= f <= min(n, (1 + rho) / (1 - rho))),
  // the factor by which the filter's white-noise covariance understates its error. 1 otherwise.
  double float_variance_factor(const PositionSolution& sol) const;
  // After compute() on the same solution: scales an RTK float's cov_enu_m2 by its
  // float_variance_factor(), and with options().inflate_covariance scales it (horizontal block and
  // vertical separately, the shape kept) up to the nominal model's covariance of the last solution
  // separation; nothing otherwise or when the published one is already larger.
  void inflate_covariance(PositionSolution* sol) const;

  // The prior fault probability of one satellite of a solution (0 when not used).
  double fault_prior(const SatReport& r) const;

  static constexpr int kMaxSats = 96;
  static constexpr int kMaxClocks = 6;  // GPS+QZSS, GLONASS, Galileo, BeiDou, SBAS, IRNSS
  static constexpr int kN = 3 + kMaxClocks;
  static constexpr int kMaxPairSats = 16;
  static constexpr int kMaxFaultGroups = 12;
  static constexpr int kMaxHypotheses = kMaxSats + kMaxPairSats * (kMaxPairSats - 1) / 2 + 7;

  // Per hypothesis of the last solution_separation() (tests, logs).
  struct Hypothesis {
    std::array<std::int16_t, 2> sats{-1, -1};   // indices into the used satellites (-1: none)
    int constellation = -1;                     // clock index of a constellation fault, else -1
    std::array<std::int8_t, 2> groups{-1, -1};  // a pair of fault groups (-1: none)
    double prior = 0.0;
    bool solvable = false;
    Eigen::Vector3d separation_m = Eigen::Vector3d::Zero();  // x_k - x_0 (ENU)
    Eigen::Vector3d sigma_ss_m = Eigen::Vector3d::Zero();    // of the separation
    Eigen::Vector3d sigma_m = Eigen::Vector3d::Zero();       // of x_k
    Eigen::Vector3d threshold_m = Eigen::Vector3d::Zero();   // T_k
  };
  std::span<const Hypothesis> hypotheses() const { return {hyp_.data(), n_hyp_}; }
  // The all-in-view sigma per ENU axis of the last solution_separation().
  const Eigen::Vector3d& sigma0_m() const { return sigma0_m_; }
  // Report indices (into sol.sats) of the used satellites, in the order hypotheses index them.
  std::span<const int> used_reports() const { return {used_.data(), n_used_}; }

 private:
  using MatN = Eigen::Matrix<double, kN, kN>;
  using VecN = Eigen::Matrix<double, kN, 1>;
  // Position rows of the subset estimator S_k = (N_k^-1 G^T W_k)[0:3] into s (3 x n columns,
  // zero for excluded satellites); false when the subset is singular.
  bool subset_estimator(const Hypothesis& h, Eigen::Matrix<double, 3, kMaxSats>* s);
  // What the levels are for when it is not the fix itself (anchored separation).
  struct Published {
    const Eigen::Matrix3d* cov_enu_m2 = nullptr;            // null: the fix's own
    Eigen::Vector3d moved_enu_m = Eigen::Vector3d::Zero();  // published position - fix
    double hpl_floor_m = 0.0;  // the published position's covariance levels
    double vpl_floor_m = 0.0;
  };
  void separate(const PositionSolution& fix, const Published& pub, IntegrityInfo* out);
  double axis_pl(int axis, double phmi) const;

  IntegrityOptions options_;
  std::size_t n_used_ = 0;
  std::array<int, kMaxSats> used_{};
  std::array<double, kMaxSats> w_{};       // estimator weight 1/m^2
  std::array<double, kMaxSats> var_m2_{};  // integrity model variance (unscaled)
  std::array<double, kMaxSats> prior_{};
  std::array<double, kMaxSats> resid_m_{};
  std::array<int, kMaxSats> clock_{};
  std::array<std::int8_t, kMaxSats> group_{};  // fault group of each used satellite (when grouped)
  Eigen::Matrix<double, kN, kMaxSats> g_;      // geometry rows as columns
  MatN n0_ = MatN::Zero();
  std::array<bool, kMaxClocks> clock_used_{};
  Eigen::Matrix<double, 3, kMaxSats> s0_;
  Eigen::Matrix<double, 3, kMaxSats> sk_;
  std::array<Hypothesis, kMaxHypotheses> hyp_{};
  std::size_t n_hyp_ = 0;
  std::array<int, kMaxPairSats> risky_{};
  Eigen::Vector3d sigma0_m_ = Eigen::Vector3d::Zero();
  // Variance factors (E and N share one) from the published covariance up to the model's, of the
  // last solution separation; 1 when none.
  Eigen::Vector3d inflate2_ = Eigen::Vector3d::Ones();
  double float_factor_ = 1.0;  // float_variance_factor() of the last compute()
  Eigen::Matrix3d float_cov_enu_m2_ = Eigen::Matrix3d::Zero();  // its scaled covariance
  Eigen::Vector3d offset_m_ = Eigen::Vector3d::Zero();  // published fix - all-in-view LS (ENU)
  Eigen::Vector3d scale2_ = Eigen::Vector3d::Ones();    // per-axis variance scale
};

}  // namespace canyon
