// Solution-separation and covariance protection levels (see protection_level.h for the sources).
#include "core/integrity/protection_level.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/geo/geodesy.h"
#include "core/nlos/nlos_options.h"

namespace canyon {
namespace {

using O = IntegrityOptions;
constexpr std::array<ParamSpec<IntegrityOptions>, 24> kParams{{
    {"integrity_risk", "1", 1e-12, 0.1, &O::integrity_risk, false,
     "IR: probability per epoch that the error exceeds its protection level (H + V)"},
    {"horizontal_share", "1", 0.01, 0.99, &O::horizontal_share, false,
     "share of IR and of the false-alert rate given to the horizontal"},
    {"false_alert_rate", "1", 1e-12, 0.1, &O::false_alert_rate, false,
     "P_FA per epoch of the solution-separation tests (continuity)"},
    {"max_unmonitored_share", "1", 0.0, 0.99, &O::max_unmonitored_share, false,
     "unmonitored fault prior above this share of IR: protection level unavailable"},
    {"horizontal_alert_limit_m", "m", 0.1, 10000.0, &O::horizontal_alert_limit_m, false,
     "HAL: HPL above it raises the alert"},
    {"vertical_alert_limit_m", "m", 0.0, 10000.0, &O::vertical_alert_limit_m, false,
     "VAL: VPL above it raises the alert (0 = vertical not monitored)"},
    {"p_los", "1", 0.0, 0.5, &O::p_los, false, "fault prior of a satellite classified LOS"},
    {"p_multipath", "1", 0.0, 0.5, &O::p_multipath, false,
     "fault prior of a LOS satellite with a reflection beside it"},
    {"p_cnlos", "1", 0.0, 0.5, &O::p_cnlos, false,
     "fault prior of a corrected NLOS satellite (wrong reflector)"},
    {"p_nlos", "1", 0.0, 0.5, &O::p_nlos, false,
     "fault prior of a blocked satellite used de-weighted (r-wls, FNLOS)"},
    {"p_unknown", "1", 0.0, 0.5, &O::p_unknown, false,
     "fault prior of an unclassified satellite (undetected NLOS)"},
    {"risk_elevation_deg", "deg", 0.0, 90.0, &O::risk_elevation_deg, false,
     "below this elevation the prior rises towards the horizon"},
    {"risk_elevation_decades", "1", 0.0, 6.0, &O::risk_elevation_decades, false,
     "decades the prior rises from risk_elevation_deg to the horizon"},
    {"risk_cn0_dbhz", "dB-Hz", 0.0, 70.0, &O::risk_cn0_dbhz, false,
     "below this C/N0 the prior rises"},
    {"risk_cn0_span_db", "dB", 1.0, 60.0, &O::risk_cn0_span_db, false,
     "C/N0 drop over which the prior rises by risk_cn0_decades"},
    {"risk_cn0_decades", "1", 0.0, 6.0, &O::risk_cn0_decades, false,
     "decades the prior rises over risk_cn0_span_db"},
    {"p_max", "1", 1e-9, 0.5, &O::p_max, false, "cap of a satellite's fault prior"},
    {"p_constellation", "1", 0.0, 0.1, &O::p_constellation, false,
     "fault prior of a whole constellation"},
    {"pair_threshold", "1", 0.0, 0.5, &O::pair_threshold, false,
     "satellites with at least this prior get pair hypotheses"},
    {"max_pair_satellites", "1", 0.0, 16.0, &O::max_pair_satellites, true,
     "at most this many (the riskiest) satellites get pair hypotheses"},
    {"fault_groups", "1", 0.0, 12.0, &O::fault_groups, true,
     "when the pairs leave too much unmonitored: every pair of this many satellite groups "
     "(0 = off)"},
    {"cnlos_sigma_m", "m", 0.0, 100.0, &O::cnlos_sigma_m, false,
     "floor of the one-sigma uncertainty of a CR-WLS correction"},
    {"cnlos_sigma_fraction", "1", 0.0, 2.0, &O::cnlos_sigma_fraction, false,
     "CR-WLS correction uncertainty as a share of the corrected delay"},
    {"float_correlation_s", "s", 0.0, 3600.0, &O::float_correlation_s, false,
     "correlation time of an RTK float's code errors: its published covariance is scaled by "
     "their variance-of-the-mean factor over the filter's span (0 = off); default 30 s, the code "
     "errors' correlation time at the truth (canyon pr-errors --out, the mean autocorrelation's "
     "1/e lag) being 22 s on the Nagoya pair and 9 s on the TST2 F9P at 1 Hz, rounded up"},
}};

int clock_index(Constellation c) {
  switch (c) {
    case Constellation::kGps:
    case Constellation::kQzss:
      return 0;  // QZSS shares the GPS clock (as in the WLS stage)
    case Constellation::kGlonass:
      return 1;
    case Constellation::kGalileo:
      return 2;
    case Constellation::kBeidou:
      return 3;
    case Constellation::kSbas:
      return 4;
    case Constellation::kIrnss:
      return 5;
  }
  return 0;
}

// Wilson-Hilferty chi-square quantile at upper tail p.
double chi2_upper_quantile(int dof, double p) {
  const double k = static_cast<double>(dof);
  const double z = normal_tail_inverse(p);
  const double a = 2.0 / (9.0 * k);
  const double c = 1.0 - a + z * std::sqrt(a);
  return k * c * c * c;
}

constexpr double kDeg = 180.0 / std::numbers::pi;

// The overbound table's rows a signal of this class takes (see IntegrityOptions::nominal); the
// table falls back to its "all" rows for a class it has none of. Unclassified in a fix without
// NLOS aiding (`aided` false: no classifier ran) is every signal, the "all" rows' population;
// unclassified in an aided fix is what the classifier could not decide, its UNKNOWN rows.
OverboundClass overbound_class(const OverboundTable& t, LosClass c, bool aided) {
  switch (c) {
    case LosClass::kLos:
    case LosClass::kCnlos:  // corrected: what is left is a LOS-like error (+ the correction's)
      return OverboundClass::kLos;
    case LosClass::kMultipath:
      return OverboundClass::kMultipath;
    case LosClass::kNlos:
      return OverboundClass::kNlos;
    case LosClass::kFnlos:
      return t.has(OverboundClass::kFnlos) ? OverboundClass::kFnlos : OverboundClass::kNlos;
    case LosClass::kUnknown:
      return aided ? OverboundClass::kUnknown : OverboundClass::kAll;
  }
  return OverboundClass::kAll;
}

}  // namespace

std::span<const ParamSpec<IntegrityOptions>> integrity_params() { return kParams; }

bool IntegrityOptions::is_valid(std::string* error) const {
  return check_params(*this, integrity_params(), error);
}

double normal_tail(double x) { return 0.5 * std::erfc(x * M_SQRT1_2); }

double normal_tail_inverse(double p) {
  // Acklam's rational approximation of the normal quantile (relative error 1.15e-9), refined by
  // one Halley step on erfc.
  if (!(p > 0.0)) return INFINITY;
  if (!(p < 1.0)) return -INFINITY;
  static constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,
                                 -2.759285104469687e+02, 1.383577518672690e+02,
                                 -3.066479806614716e+01, 2.506628277459239e+00};
  static constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02,
                                 -1.556989798598866e+02, 6.680131188771972e+01,
                                 -1.328068155288572e+01};
  static constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01,
                                 -2.400758277161838e+00, -2.549732539343734e+00,
                                 4.374664141464968e+00,  2.938163982698783e+00};
  static constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01,
                                 2.445134137142996e+00, 3.754408661907416e+00};
  const double q_cdf = 1.0 - p;  // quantile of the CDF at 1 - p, computed on the smaller tail
  const double lo = std::min(p, q_cdf);
  double x = 0.0;
  if (lo < 0.02425) {
    const double q = std::sqrt(-2.0 * std::log(lo));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
    // x is the lower-tail quantile of lo (negative); the upper-tail quantile of p = lo is -x.
    x = (p < 0.5) ? -x : x;
  } else {
    const double q = q_cdf - 0.5;
    const double r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  }
  // Halley on f(x) = Q(x) - p: f' = -phi(x).
  const double e = normal_tail(x) - p;
  const double u = e * std::sqrt(2.0 * M_PI) * std::exp(0.5 * x * x);
  x = x + u / (1.0 - 0.5 * x * u);
  return x;
}

IntegrityMonitor::IntegrityMonitor(const IntegrityOptions& options) : options_(options) {
  g_.setZero();
  s0_.setZero();
  sk_.setZero();
}

double IntegrityMonitor::fault_prior(const SatReport& r) const {
  if (!r.used || !(r.weight > 0.0)) return 0.0;
  double p = options_.p_unknown;
  switch (r.los_class) {
    case LosClass::kLos:
      p = options_.p_los;
      break;
    case LosClass::kMultipath:
      p = options_.p_multipath;
      break;
    case LosClass::kCnlos:
      p = options_.p_cnlos;
      break;
    case LosClass::kNlos:
    case LosClass::kFnlos:
      p = options_.p_nlos;
      break;
    case LosClass::kUnknown:
      break;
  }
  const double el_deg = r.el_rad * 180.0 / M_PI;
  double r_el = 0.0;
  if (options_.risk_elevation_deg > 0.0) {
    r_el =
        std::clamp((options_.risk_elevation_deg - el_deg) / options_.risk_elevation_deg, 0.0, 1.0);
  }
  double r_cn0 = 0.0;
  if (r.cn0_dbhz > 0.0) {
    r_cn0 = std::clamp((options_.risk_cn0_dbhz - r.cn0_dbhz) / options_.risk_cn0_span_db, 0.0, 1.0);
  }
  p *= std::pow(10.0, options_.risk_elevation_decades * r_el + options_.risk_cn0_decades * r_cn0);
  return std::min(p, options_.p_max);
}

std::string_view to_string(IntegrityStatus s) {
  switch (s) {
    case IntegrityStatus::kUnavailable:
      return "unavailable";
    case IntegrityStatus::kOk:
      return "ok";
    case IntegrityStatus::kAlert:
      return "alert";
  }
  return "unavailable";
}

std::string_view to_string(IntegrityMethod m) {
  switch (m) {
    case IntegrityMethod::kNone:
      return "none";
    case IntegrityMethod::kSolutionSeparation:
      return "solution_separation";
    case IntegrityMethod::kCovariance:
      return "covariance";
    case IntegrityMethod::kAnchoredSeparation:
      return "anchored_separation";
  }
  return "none";
}

double IntegrityMonitor::float_variance_factor(const PositionSolution& sol) const {
  const double tau = options_.float_correlation_s;
  const double dt = sol.rtk.epoch_interval_s;
  if (published_quality(sol) != NavQuality::kRtkFloat || !sol.rtk.valid || !(tau > 0.0) ||
      !(dt > 0.0) || !(sol.rtk.filter_span_s >= 0.0)) {
    return 1.0;
  }
  const double n = sol.rtk.filter_span_s / dt + 1.0;
  const double rho = std::exp(-dt / tau);
  const double q = 1.0 - rho;
  if (q < 1e-9) return n;  // fully correlated: n samples are worth one
  // sum_{k=1}^{n-1} rho^k and sum_{k=1}^{n-1} k rho^k in closed form.
  const double rn1 = std::pow(rho, n - 1.0);
  const double s1 = rho * (1.0 - rn1) / q;
  const double s2 = rho * (1.0 - n * rn1 + (n - 1.0) * rn1 * rho) / (q * q);
  const double f = 1.0 + 2.0 * (s1 - s2 / n);
  return std::clamp(f, 1.0, n);
}

void IntegrityMonitor::inflate_covariance(PositionSolution* sol) const {
  Eigen::Vector3d s = Eigen::Vector3d::Constant(float_factor_);
  if (options_.inflate_covariance) s = s.cwiseProduct(inflate2_);
  if (s == Eigen::Vector3d::Ones()) return;
  const Eigen::Vector3d d = s.cwiseSqrt();
  sol->cov_enu_m2 = d.asDiagonal() * sol->cov_enu_m2 * d.asDiagonal();
  // The ECEF covariance is the same matrix in the other frame: enu = R ecef.
  const Eigen::Vector3d llh = geo::ecef_to_llh(sol->ecef_m);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh[0], llh[1]);
  sol->cov_ecef_m2 = r.transpose() * sol->cov_enu_m2 * r;
}

void IntegrityMonitor::compute(const PositionSolution& sol, bool snapshot_residuals,
                               const PositionSolution* snapshot, IntegrityInfo* info) {
  IntegrityInfo& out = *info;
  out = IntegrityInfo{};
  inflate2_.setOnes();
  float_factor_ = 1.0;
  if (sol.status != SolutionStatus::kOk) {
    out.text.set("unavailable: no fix");
    return;
  }
  const NavQuality q = published_quality(sol);
  if ((q == NavQuality::kSingle || q == NavQuality::kSingleAided) && snapshot_residuals &&
      !sol.sats.empty()) {
    solution_separation(sol, &out);
  } else if (snapshot != nullptr && snapshot != &sol && q != NavQuality::kRtkFixed &&
             snapshot->status == SolutionStatus::kOk && !snapshot->sats.empty()) {
    anchored_separation(sol, *snapshot, &out);
  } else {
    float_factor_ = float_variance_factor(sol);
    covariance_based(sol, &out, float_factor_);
  }
  if (!std::isfinite(out.hpl_m) || !std::isfinite(out.vpl_m)) {
    const IntegrityMethod method = out.method;
    out = IntegrityInfo{};
    out.method = method;
    out.text.set("unavailable: protection level not finite");
  }
}

bool IntegrityMonitor::subset_estimator(const Hypothesis& h,
                                        Eigen::Matrix<double, 3, kMaxSats>* s) {
  MatN n = n0_;
  std::array<int, kMaxClocks> left{};
  const auto excluded = [&](std::size_t i) {
    return static_cast<int>(i) == h.sats[0] || static_cast<int>(i) == h.sats[1] ||
           clock_[i] == h.constellation ||
           (h.groups[0] >= 0 && (group_[i] == h.groups[0] || group_[i] == h.groups[1]));
  };
  for (std::size_t i = 0; i < n_used_; ++i) {
    if (excluded(i)) {
      n.noalias() -= w_[i] * g_.col(static_cast<Eigen::Index>(i)) *
                     g_.col(static_cast<Eigen::Index>(i)).transpose();
    } else {
      ++left[clock_[i]];
    }
  }
  int rows = 0, unknowns = 3;
  for (int c = 0; c < kMaxClocks; ++c) {
    rows += left[c];
    if (left[c] > 0) {
      ++unknowns;
    } else {
      // A clock no satellite of the subset observes leaves the problem.
      n.row(3 + c).setZero();
      n.col(3 + c).setZero();
      n(3 + c, 3 + c) = 1.0;
    }
  }
  if (rows < unknowns) return false;
  const Eigen::LDLT<MatN> ldlt(n);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  const auto& dv = ldlt.vectorD();
  const double dmax = dv.maxCoeff();
  if (!(dv.minCoeff() > dmax * 1e-12)) return false;
  // Position rows of N^-1: solve N X = I for the first three columns (N symmetric).
  Eigen::Matrix<double, kN, 3> e = Eigen::Matrix<double, kN, 3>::Zero();
  e(0, 0) = e(1, 1) = e(2, 2) = 1.0;
  const Eigen::Matrix<double, kN, 3> ninv3 = ldlt.solve(e);
  for (std::size_t i = 0; i < n_used_; ++i) {
    const auto ii = static_cast<Eigen::Index>(i);
    if (excluded(i)) {
      s->col(ii).setZero();
    } else {
      s->col(ii).noalias() = w_[i] * (ninv3.transpose() * g_.col(ii));
    }
  }
  return true;
}

double IntegrityMonitor::axis_pl(int axis, double phmi) const {
  // Half-interval search of 2 Q(PL / s0) + sum_k P_k Q((PL - T_k) / s_k) = phmi.
  const double s0 = sigma0_m_[axis];
  auto excess = [&](double pl) {
    double v = 2.0 * normal_tail(pl / s0);
    for (std::size_t k = 0; k < n_hyp_; ++k) {
      const Hypothesis& h = hyp_[k];
      if (!h.solvable || h.prior <= 0.0) continue;
      v += h.prior * normal_tail((pl - h.threshold_m[axis]) / h.sigma_m[axis]);
    }
    return v - phmi;
  };
  // Upper bound: every term given an equal share of the budget.
  const double share = phmi / static_cast<double>(n_hyp_ + 1);
  double hi = normal_tail_inverse(0.5 * share) * s0;
  for (std::size_t k = 0; k < n_hyp_; ++k) {
    const Hypothesis& h = hyp_[k];
    if (!h.solvable || h.prior <= 0.0) continue;
    const double ratio = share / h.prior;
    const double kmd = ratio < 0.5 ? normal_tail_inverse(ratio) : 0.0;
    hi = std::max(hi, h.threshold_m[axis] + kmd * h.sigma_m[axis]);
  }
  double lo = 0.0;
  for (int it = 0; it < 60 && hi - lo > 1e-3; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (excess(mid) > 0.0) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return hi;
}

void IntegrityMonitor::solution_separation(const PositionSolution& sol, IntegrityInfo* out) {
  separate(sol, Published{}, out);
}

void IntegrityMonitor::anchored_separation(const PositionSolution& sol,
                                           const PositionSolution& snapshot, IntegrityInfo* out) {
  IntegrityInfo cov;
  float_factor_ = float_variance_factor(sol);
  float_cov_enu_m2_ = float_factor_ * sol.cov_enu_m2;
  covariance_based(sol, &cov, float_factor_);
  Published pub;
  // The published covariance the model's inflation starts from: the float's scaled one.
  pub.cov_enu_m2 = &float_cov_enu_m2_;
  const Eigen::Vector3d llh = geo::ecef_to_llh(snapshot.ecef_m);
  pub.moved_enu_m = geo::ecef_to_enu_rotation(llh[0], llh[1]) * (sol.ecef_m - snapshot.ecef_m);
  if (cov.status != IntegrityStatus::kUnavailable) {
    pub.hpl_floor_m = cov.hpl_m;
    pub.vpl_floor_m = cov.vpl_m;
  }
  separate(snapshot, pub, out);
  out->method = IntegrityMethod::kAnchoredSeparation;
}

void IntegrityMonitor::separate(const PositionSolution& sol, const Published& published,
                                IntegrityInfo* out) {
  *out = IntegrityInfo{};
  out->method = IntegrityMethod::kSolutionSeparation;
  inflate2_.setOnes();
  n_used_ = 0;
  n_hyp_ = 0;
  n0_.setZero();
  clock_used_.fill(false);
  const bool aided = published_quality(sol) == NavQuality::kSingleAided;
  for (std::size_t j = 0; j < sol.sats.size(); ++j) {
    const SatReport& r = sol.sats[j];
    if (r.kind != SatKind::kSatellite || !r.used || !(r.weight > 0.0) ||
        !std::isfinite(r.residual_m) || !std::isfinite(r.el_rad) || !std::isfinite(r.az_rad)) {
      continue;
    }
    if (n_used_ == static_cast<std::size_t>(kMaxSats)) break;  // more are not monitored
    const std::size_t i = n_used_++;
    const auto ii = static_cast<Eigen::Index>(i);
    used_[i] = static_cast<int>(j);
    w_[i] = r.weight;
    double var = 1.0 / r.weight;
    if (!options_.nominal.empty()) {
      const double s_ob = options_.nominal.sigma_m(
          overbound_class(options_.nominal, r.los_class, aided), r.el_rad * kDeg);
      if (std::isfinite(s_ob)) var = std::max(var, s_ob * s_ob);
    }
    if (r.los_class == LosClass::kCnlos && std::isfinite(r.nlos_delay_m)) {
      const double sc = std::max(options_.cnlos_sigma_m,
                                 options_.cnlos_sigma_fraction * std::abs(r.nlos_delay_m));
      var += sc * sc;
    }
    var_m2_[i] = var;
    prior_[i] = fault_prior(r);
    resid_m_[i] = r.residual_m;
    clock_[i] = clock_index(r.sat.sys);
    clock_used_[clock_[i]] = true;
    const double ce = std::cos(r.el_rad);
    g_.col(ii).setZero();
    g_(0, ii) = -ce * std::sin(r.az_rad);
    g_(1, ii) = -ce * std::cos(r.az_rad);
    g_(2, ii) = -std::sin(r.el_rad);
    g_(3 + clock_[i], ii) = 1.0;
    n0_.noalias() += r.weight * g_.col(ii) * g_.col(ii).transpose();
  }
  int n_clocks = 0;
  for (bool u : clock_used_) n_clocks += u ? 1 : 0;
  const int unknowns = 3 + n_clocks;
  // inflate_covariance(): the published covariance (the fix's, or the anchored position's) up to
  // a model covariance of the fix (horizontal trace h, vertical v) plus d d^T for an anchored one
  // (its error is the fix's plus the known d).
  const Eigen::Matrix3d& fix_cov = sol.cov_enu_m2;
  const Eigen::Matrix3d& pub = published.cov_enu_m2 != nullptr ? *published.cov_enu_m2 : fix_cov;
  const Eigen::Vector3d& d = published.moved_enu_m;
  const auto inflate_to = [&](double h_model, double v_model) {
    const double h_pub = pub(0, 0) + pub(1, 1);
    if (!(std::isfinite(h_pub) && h_pub > 0.0 && std::isfinite(pub(2, 2)) && pub(2, 2) > 0.0)) {
      return;
    }
    const double ih = (h_model + d.x() * d.x() + d.y() * d.y()) / h_pub;
    const double iv = (v_model + d.z() * d.z()) / pub(2, 2);
    if (std::isfinite(ih) && std::isfinite(iv)) {
      inflate2_ = Eigen::Vector3d(std::max(1.0, ih), std::max(1.0, ih), std::max(1.0, iv));
    }
  };
  // Without redundancy no fault can be detected (no level), but the fix's nominal covariance is
  // still bounded. Where the satellites alone cannot form it (the WLS stage's height row made the
  // fix), the fix's covariance times the largest ratio of model to weight variance bounds it:
  // W_model >= W / max_i(var_i w_i).
  const auto bound_by_ratio = [&] {
    double ratio = 1.0;
    for (std::size_t i = 0; i < n_used_; ++i) ratio = std::max(ratio, var_m2_[i] * w_[i]);
    inflate_to(ratio * (fix_cov(0, 0) + fix_cov(1, 1)), ratio * fix_cov(2, 2));
  };
  const auto no_redundancy = [&] {
    out->text.format("unavailable: %d satellites for %d unknowns", static_cast<int>(n_used_),
                     unknowns);
  };
  if (static_cast<int>(n_used_) < unknowns) {
    bound_by_ratio();
    no_redundancy();
    return;
  }
  Hypothesis all;
  if (!subset_estimator(all, &s0_)) {
    bound_by_ratio();
    out->text.set("unavailable: singular geometry");
    return;
  }
  // Nominal covariance of the all-in-view fix and the scale that keeps it at or above the
  // published covariance.
  Eigen::Matrix3d p0 = Eigen::Matrix3d::Zero();
  double chi2 = 0.0;
  for (std::size_t i = 0; i < n_used_; ++i) {
    const auto col = s0_.col(static_cast<Eigen::Index>(i));
    p0.noalias() += var_m2_[i] * col * col.transpose();
    chi2 += resid_m_[i] * resid_m_[i] / var_m2_[i];
  }
  // The published fix minus the satellite-only all-in-view LS (S_0 r): the WLS stage's height and
  // motion pseudo-observations pull it. Separations are taken from the LS (x_k - x_0), and the
  // offset is added to the protection levels as a known bias.
  // An anchored position adds its known distance from the fix.
  offset_m_ = published.moved_enu_m;
  for (std::size_t i = 0; i < n_used_; ++i) {
    offset_m_ -= s0_.col(static_cast<Eigen::Index>(i)) * resid_m_[i];
  }
  const double h_model = p0(0, 0) + p0(1, 1);
  const double h_fix = fix_cov(0, 0) + fix_cov(1, 1);
  const double sh = std::isfinite(h_fix) && h_model > 0.0 ? std::max(1.0, h_fix / h_model) : 1.0;
  const double sv = std::isfinite(fix_cov(2, 2)) && p0(2, 2) > 0.0
                        ? std::max(1.0, fix_cov(2, 2) / p0(2, 2))
                        : 1.0;
  scale2_ = Eigen::Vector3d(sh, sh, sv);
  inflate_to(h_model, p0(2, 2));
  for (int a = 0; a < 3; ++a) sigma0_m_[a] = std::sqrt(p0(a, a) * scale2_[a]);
  const int dof = static_cast<int>(n_used_) - unknowns;
  if (dof == 0) {
    no_redundancy();
    return;
  }
  out->chi2_ratio = chi2 / chi2_upper_quantile(dof, options_.false_alert_rate);

  // Priors: fault-free mass and odds for the "exactly these two" pair mass.
  double log_p0 = 0.0;
  for (std::size_t i = 0; i < n_used_; ++i) log_p0 += std::log1p(-prior_[i]);
  const double p_none = std::exp(log_p0);
  double p_one = 0.0;
  for (std::size_t i = 0; i < n_used_; ++i) p_one += p_none * prior_[i] / (1.0 - prior_[i]);
  double p_nm = std::max(0.0, 1.0 - p_none - p_one);  // two or more faults, before pairs

  // Hypotheses: singles, pairs of the riskiest, constellations.
  for (std::size_t i = 0; i < n_used_; ++i) {
    if (prior_[i] <= 0.0) continue;
    Hypothesis& h = hyp_[n_hyp_++];
    h = Hypothesis{};
    h.sats[0] = static_cast<std::int16_t>(i);
    h.prior = prior_[i];
  }
  std::size_t n_risky = 0;
  const auto max_pairs = static_cast<std::size_t>(options_.max_pair_satellites);
  for (std::size_t i = 0; i < n_used_; ++i) {
    if (prior_[i] < options_.pair_threshold || prior_[i] <= 0.0) continue;
    // Keep the riskiest max_pairs: insertion into a list sorted by prior, descending.
    std::size_t pos = n_risky;
    while (pos > 0 && prior_[risky_[pos - 1]] < prior_[i]) --pos;
    if (pos >= max_pairs) continue;
    const std::size_t end = std::min(n_risky, max_pairs - 1);
    for (std::size_t k = end; k > pos; --k) risky_[k] = risky_[k - 1];
    risky_[pos] = static_cast<int>(i);
    n_risky = std::min(n_risky + 1, max_pairs);
  }
  for (std::size_t a = 0; a < n_risky; ++a) {
    for (std::size_t b = a + 1; b < n_risky; ++b) {
      const int ia = risky_[a], ib = risky_[b];
      Hypothesis& h = hyp_[n_hyp_++];
      h = Hypothesis{};
      h.sats[0] = static_cast<std::int16_t>(ia);
      h.sats[1] = static_cast<std::int16_t>(ib);
      h.prior = prior_[ia] * prior_[ib];
      p_nm -= p_none * prior_[ia] / (1.0 - prior_[ia]) * prior_[ib] / (1.0 - prior_[ib]);
    }
  }
  p_nm = std::max(0.0, p_nm);
  // Fault groups (Blanch et al. 2015's fault consolidation): where the riskiest pairs leave more
  // multiple faults unmonitored than the budget allows (open sky: 30-45 satellites at the canyon
  // priors), the satellites are dealt round-robin by azimuth into G groups (each spread over the
  // sky) and every pair of groups becomes a hypothesis instead of the pairs: any faults within two
  // groups are monitored, only faults in three or more groups stay unmonitored. Each multiple
  // fault's mass goes to exactly one group pair: faults in groups a and b to (a, b), two or more
  // in group a alone to (a, a + 1). With q_g = P(no fault in g), r_g = (1 - q_g) / q_g and o_i the
  // satellites' odds: P(faults in exactly a, b) = p_none r_a r_b, P(>= 2 in a alone) = p_none
  // (r_a - sum_{i in a} o_i).
  // Groups of at least two satellites, and every pair of groups leaving a subset with two more
  // satellites than unknowns.
  const int n_groups = static_cast<int>(options_.fault_groups);
  const int n_sats = static_cast<int>(n_used_);
  const bool groups_fit = n_groups >= 3 && n_sats >= 2 * n_groups &&
                          n_sats - 2 * ((n_sats + n_groups - 1) / n_groups) >= unknowns + 2;
  if (p_nm > options_.max_unmonitored_share * options_.integrity_risk && groups_fit) {
    std::array<int, kMaxSats> order{};
    for (std::size_t i = 0; i < n_used_; ++i) order[i] = static_cast<int>(i);
    std::sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n_used_),
              [&](int x, int y) { return sol.sats[used_[x]].az_rad < sol.sats[used_[y]].az_rad; });
    for (std::size_t k = 0; k < n_used_; ++k) {
      group_[order[k]] = static_cast<std::int8_t>(static_cast<int>(k) % n_groups);
    }
    std::array<double, kMaxFaultGroups> log_q{}, odds{};
    for (std::size_t i = 0; i < n_used_; ++i) {
      log_q[group_[i]] += std::log1p(-prior_[i]);
      odds[group_[i]] += prior_[i] / (1.0 - prior_[i]);
    }
    std::array<double, kMaxFaultGroups> r{};
    double sum_r = 0.0, sum_r2 = 0.0;
    for (int g = 0; g < n_groups; ++g) {
      r[g] = std::expm1(-log_q[g]);
      sum_r += r[g];
      sum_r2 += r[g] * r[g];
    }
    const double p_nm_groups =
        std::max(0.0, 1.0 - p_none * (1.0 + sum_r + 0.5 * (sum_r * sum_r - sum_r2)));
    if (p_nm_groups < p_nm) {
      n_hyp_ -= n_risky * (n_risky - 1) / 2;  // the pairs go
      for (int ga = 0; ga < n_groups; ++ga) {
        for (int gb = ga + 1; gb < n_groups; ++gb) {
          Hypothesis& h = hyp_[n_hyp_++];
          h = Hypothesis{};
          h.groups = {static_cast<std::int8_t>(ga), static_cast<std::int8_t>(gb)};
          h.prior = p_none * r[ga] * r[gb];
          if (gb == ga + 1) h.prior += p_none * std::max(0.0, r[ga] - odds[ga]);
          if (ga == 0 && gb == n_groups - 1) {
            h.prior += p_none * std::max(0.0, r[gb] - odds[gb]);  // (G - 1, 0)
          }
        }
      }
      p_nm = p_nm_groups;
    }
  }
  if (n_clocks > 1 && options_.p_constellation > 0.0) {
    for (int c = 0; c < kMaxClocks; ++c) {
      if (!clock_used_[c]) continue;
      Hypothesis& h = hyp_[n_hyp_++];
      h = Hypothesis{};
      h.constellation = c;
      h.prior = options_.p_constellation;
    }
  } else if (options_.p_constellation > 0.0) {
    p_nm += options_.p_constellation;  // one constellation: its fault cannot be separated
  }

  // Subset solutions, separations and thresholds.
  const double pfa_h_axis = options_.false_alert_rate * options_.horizontal_share * 0.5;
  const double pfa_v = options_.false_alert_rate * (1.0 - options_.horizontal_share);
  const double n_tests = static_cast<double>(std::max<std::size_t>(n_hyp_, 1));
  const double kfa_h = normal_tail_inverse(pfa_h_axis / (2.0 * n_tests));
  const double kfa_v = normal_tail_inverse(pfa_v / (2.0 * n_tests));
  const bool test_vertical = options_.vertical_alert_limit_m > 0.0;
  int worst = -1;
  double worst_ratio = 1.0;
  int worst_axis = 0;
  for (std::size_t k = 0; k < n_hyp_; ++k) {
    Hypothesis& h = hyp_[k];
    h.solvable = subset_estimator(h, &sk_);
    if (!h.solvable) {
      p_nm += h.prior;
      continue;
    }
    Eigen::Matrix3d pk = Eigen::Matrix3d::Zero();
    Eigen::Matrix3d pss = Eigen::Matrix3d::Zero();
    Eigen::Vector3d dx = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n_used_; ++i) {
      const auto ii = static_cast<Eigen::Index>(i);
      const Eigen::Vector3d sk = sk_.col(ii);
      const Eigen::Vector3d d = sk - s0_.col(ii);
      pk.noalias() += var_m2_[i] * sk * sk.transpose();
      pss.noalias() += var_m2_[i] * d * d.transpose();
      dx.noalias() += d * resid_m_[i];
    }
    h.separation_m = dx;
    for (int a = 0; a < 3; ++a) {
      h.sigma_m[a] = std::sqrt(pk(a, a) * scale2_[a]);
      h.sigma_ss_m[a] = std::sqrt(pss(a, a) * scale2_[a]);
      h.threshold_m[a] = (a < 2 ? kfa_h : kfa_v) * h.sigma_ss_m[a];
      if (a == 2 && !test_vertical) continue;
      const double ratio = std::abs(dx[a]) / std::max(h.threshold_m[a], 1e-9);
      if (ratio > worst_ratio) {
        worst_ratio = ratio;
        worst = static_cast<int>(k);
        worst_axis = a;
      }
    }
  }
  out->n_hypotheses = static_cast<int>(n_hyp_);
  out->p_unmonitored = p_nm;

  const double ir = options_.integrity_risk;
  const double budget = std::max(0.0, 1.0 - p_nm / ir);
  const double phmi_h = ir * options_.horizontal_share * budget;
  const double phmi_v = ir * (1.0 - options_.horizontal_share) * budget;
  if (budget > 0.0) {
    const double pe = axis_pl(0, 0.5 * phmi_h) + std::abs(offset_m_.x());
    const double pn = axis_pl(1, 0.5 * phmi_h) + std::abs(offset_m_.y());
    out->hpl_m = std::max(std::hypot(pe, pn), published.hpl_floor_m);
    out->vpl_m = std::max(axis_pl(2, phmi_v) + std::abs(offset_m_.z()), published.vpl_floor_m);
  }
  if (p_nm > options_.max_unmonitored_share * ir) {
    out->status = IntegrityStatus::kUnavailable;
    out->text.format("unavailable: unmonitored faults %.1e > %.1e", p_nm,
                     options_.max_unmonitored_share * ir);
    return;
  }
  if (worst >= 0) {
    const Hypothesis& h = hyp_[static_cast<std::size_t>(worst)];
    out->separation_fault = true;
    out->status = IntegrityStatus::kAlert;
    static constexpr char kAxis[] = {'E', 'N', 'U'};
    if (h.constellation >= 0) {
      out->text.format("alert: constellation %d separates %.1f m > %.1f m (%c)", h.constellation,
                       std::abs(h.separation_m[worst_axis]), h.threshold_m[worst_axis],
                       kAxis[worst_axis]);
    } else if (h.groups[0] >= 0) {
      out->text.format("alert: satellite groups %d+%d separate %.1f m > %.1f m (%c)", h.groups[0],
                       h.groups[1], std::abs(h.separation_m[worst_axis]), h.threshold_m[worst_axis],
                       kAxis[worst_axis]);
    } else {
      const SatId s0 = sol.sats[used_[h.sats[0]]].sat;
      if (h.sats[1] >= 0) {
        const SatId s1 = sol.sats[used_[h.sats[1]]].sat;
        out->text.format("alert: %c%02d+%c%02d separate %.1f m > %.1f m (%c)",
                         constellation_letter(s0.sys), s0.prn, constellation_letter(s1.sys), s1.prn,
                         std::abs(h.separation_m[worst_axis]), h.threshold_m[worst_axis],
                         kAxis[worst_axis]);
      } else {
        out->text.format("alert: %c%02d separates %.1f m > %.1f m (%c)",
                         constellation_letter(s0.sys), s0.prn, std::abs(h.separation_m[worst_axis]),
                         h.threshold_m[worst_axis], kAxis[worst_axis]);
      }
    }
    return;
  }
  if (out->hpl_m > options_.horizontal_alert_limit_m) {
    out->status = IntegrityStatus::kAlert;
    out->text.format("alert: HPL %.1f m > AL %g m", out->hpl_m, options_.horizontal_alert_limit_m);
    return;
  }
  if (test_vertical && out->vpl_m > options_.vertical_alert_limit_m) {
    out->status = IntegrityStatus::kAlert;
    out->text.format("alert: VPL %.1f m > AL %g m", out->vpl_m, options_.vertical_alert_limit_m);
    return;
  }
  out->status = IntegrityStatus::kOk;
  out->text.set("ok");
}

void IntegrityMonitor::covariance_based(const PositionSolution& sol, IntegrityInfo* out,
                                        double var_factor) const {
  *out = IntegrityInfo{};
  out->method = IntegrityMethod::kCovariance;
  const Eigen::Matrix3d c = var_factor * sol.cov_enu_m2;
  if (!c.allFinite() || !(c(0, 0) > 0.0) || !(c(1, 1) > 0.0) || !(c(2, 2) > 0.0)) {
    out->text.set("unavailable: no covariance");
    return;
  }
  const double ir = options_.integrity_risk;
  double p_used = 0.0;
  if (published_quality(sol) == NavQuality::kRtkFixed) {
    const double p_wf = sol.rtk.valid && sol.rtk.success_rate > 0.0
                            ? std::max(0.0, 1.0 - sol.rtk.success_rate)
                            : 1.0;
    out->p_unmonitored = p_wf;
    if (p_wf > options_.max_unmonitored_share * ir) {
      out->text.format("unavailable: wrong-fix probability %.1e > %.1e", p_wf,
                       options_.max_unmonitored_share * ir);
      return;
    }
    p_used = p_wf;
  }
  const double budget = 1.0 - p_used / ir;
  const double phmi_h = ir * options_.horizontal_share * budget;
  const double phmi_v = ir * (1.0 - options_.horizontal_share) * budget;
  const double a = 0.5 * (c(0, 0) + c(1, 1));
  const double b = 0.5 * (c(0, 0) - c(1, 1));
  const double major2 = a + std::sqrt(b * b + c(0, 1) * c(0, 1));
  out->hpl_m = std::sqrt(-2.0 * std::log(phmi_h)) * std::sqrt(major2);
  out->vpl_m = normal_tail_inverse(0.5 * phmi_v) * std::sqrt(c(2, 2));
  if (out->hpl_m > options_.horizontal_alert_limit_m) {
    out->status = IntegrityStatus::kAlert;
    out->text.format("alert: HPL %.1f m > AL %g m", out->hpl_m, options_.horizontal_alert_limit_m);
    return;
  }
  if (options_.vertical_alert_limit_m > 0.0 && out->vpl_m > options_.vertical_alert_limit_m) {
    out->status = IntegrityStatus::kAlert;
    out->text.format("alert: VPL %.1f m > AL %g m", out->vpl_m, options_.vertical_alert_limit_m);
    return;
  }
  out->status = IntegrityStatus::kOk;
  out->text.set("ok");
}

}  // namespace canyon
