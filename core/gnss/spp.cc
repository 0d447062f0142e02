// Robust single-point positioning: iterated WLS with IRLS M-estimation, residual FDE and Doppler
// velocity, as the "wls" estimator stage.
#include "core/gnss/spp.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "core/gnss/spp_terms.h"

namespace canyon {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kMadToSigma = 1.4826;
// A satellite whose robust factor fell below this is reported as kDownweighted; smaller
// reductions are the M-estimator's ordinary trimming of inliers.
constexpr double kDownweightedFactor = 0.5;
// Below this 1 - h the residual has no redundancy (e.g. the only satellite of a constellation,
// which fixes its own clock): it cannot be tested, so it is never standardised or excluded.
constexpr double kMinRedundancy = 1e-6;
// Reciprocal condition number below which the normal matrix is taken as singular.
constexpr double kMinRcond = 1e-12;
// LMedS subsets (p rows for p unknowns) with a reciprocal condition number below this say nothing.
constexpr double kLmedsMinRcond = 1e-9;

bool check_range(const char* key, double value, double min, double max, const char* unit,
                 std::string* error) {
  if (value >= min && value <= max) return true;
  if (error != nullptr) {
    char buf[160];
    std::snprintf(buf, sizeof(buf), "%s: %g outside [%g, %g] %s", key, value, min, max, unit);
    *error = buf;
  }
  return false;
}

bool system_enabled(const SppOptions& o, Constellation c) {
  switch (c) {
    case Constellation::kGps:
      return o.use_gps;
    case Constellation::kGlonass:
      return o.use_glonass;
    case Constellation::kGalileo:
      return o.use_galileo;
    case Constellation::kBeidou:
      return o.use_beidou;
    case Constellation::kQzss:
      return o.use_qzss;
    default:
      return false;
  }
}

double robust_factor(RobustLoss loss, double z, double k) {
  const double a = std::fabs(z);
  switch (loss) {
    case RobustLoss::kNone:
      return 1.0;
    case RobustLoss::kHuber:
      return a <= k ? 1.0 : k / a;
    case RobustLoss::kCauchy:
      return 1.0 / (1.0 + (z / k) * (z / k));
  }
  return 1.0;
}

// Median of the first n values, reordering them (n small; nth_element allocates nothing).
double median_inplace(double* v, int n) {
  if (n <= 0) return 0.0;
  std::nth_element(v, v + n / 2, v + n);
  const double hi = v[n / 2];
  if (n % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v, v + n / 2));
}

// Regularised lower incomplete gamma P(a, x) (Numerical Recipes 6.2: series below a + 1,
// Lentz continued fraction above).
double gamma_p(double a, double x) {
  if (x <= 0.0) return 0.0;
  const double gln = std::lgamma(a);
  if (x < a + 1.0) {
    double ap = a, sum = 1.0 / a, del = sum;
    for (int n = 0; n < 500; ++n) {
      ap += 1.0;
      del *= x / ap;
      sum += del;
      if (std::fabs(del) < std::fabs(sum) * 1e-15) break;
    }
    return sum * std::exp(-x + a * std::log(x) - gln);
  }
  constexpr double kTiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / kTiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 500; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::fabs(del - 1.0) < 1e-15) break;
  }
  return 1.0 - std::exp(-x + a * std::log(x) - gln) * h;
}

// Chi-square quantile: x with P(dof/2, x/2) = p, by bisection (run once per dof at construction).
double chi2_inverse(double p, int dof) {
  double lo = 0.0, hi = std::max(10.0, 10.0 * dof);
  while (gamma_p(0.5 * dof, 0.5 * hi) < p) hi *= 2.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    // lo and hi adjacent: every further step leaves them as they are.
    if (mid == lo || mid == hi) break;
    (gamma_p(0.5 * dof, 0.5 * mid) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// Inverse of a symmetric 4x4 matrix by Cholesky (the Doppler normal matrix, solved once per
// re-weighting); false when it is not positive definite or its exact 1-norm reciprocal condition
// number is below min_rcond.
bool invert_spd4(const Eigen::Matrix4d& a, Eigen::Matrix4d* inv, double min_rcond) {
  double l[4][4] = {};
  for (int j = 0; j < 4; ++j) {
    double d = a(j, j);
    for (int k = 0; k < j; ++k) d -= l[j][k] * l[j][k];
    if (!(d > 0.0)) return false;
    l[j][j] = std::sqrt(d);
    for (int i = j + 1; i < 4; ++i) {
      double v = a(i, j);
      for (int k = 0; k < j; ++k) v -= l[i][k] * l[j][k];
      l[i][j] = v / l[j][j];
    }
  }
  double m[4][4] = {};  // L^-1, lower triangular
  for (int j = 0; j < 4; ++j) {
    m[j][j] = 1.0 / l[j][j];
    for (int i = j + 1; i < 4; ++i) {
      double v = 0.0;
      for (int k = j; k < i; ++k) v -= l[i][k] * m[k][j];
      m[i][j] = v / l[i][i];
    }
  }
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j <= i; ++j) {
      double v = 0.0;
      for (int k = i; k < 4; ++k) v += m[k][i] * m[k][j];
      (*inv)(i, j) = v;
      (*inv)(j, i) = v;
    }
  }
  const double rcond =
      1.0 / (a.cwiseAbs().colwise().sum().maxCoeff() * inv->cwiseAbs().colwise().sum().maxCoeff());
  return rcond >= min_rcond;
}

// geo::azimuth_elevation from the ENU vector (the caller rotates with its cached frame).
geo::AzEl az_el_enu(const Eigen::Vector3d& enu) {
  const double horizontal_m = std::hypot(enu.x(), enu.y());
  geo::AzEl out;
  out.el_rad = std::atan2(enu.z(), horizontal_m);
  double az = horizontal_m > 0.0 ? std::atan2(enu.x(), enu.y()) : 0.0;
  if (az < 0.0) az += 2.0 * std::numbers::pi;
  if (az >= 2.0 * std::numbers::pi) az = 0.0;
  out.az_rad = az;
  return out;
}

// The aiding's class and delay of rep.sat into the report (unknown / NaN without).
void label_from_aiding(const SppAiding* aiding, SatReport* rep) {
  if (aiding == nullptr) return;
  const auto i = static_cast<std::size_t>(rep->sat.index());
  if (i < aiding->los_class.size()) rep->los_class = aiding->los_class[i];
  if (i < aiding->class_sensor.size()) rep->class_sensor = aiding->class_sensor[i];
  if (i < aiding->pseudorange_correction_m.size() &&
      std::isfinite(aiding->pseudorange_correction_m[i]))
    rep->nlos_delay_m = aiding->pseudorange_correction_m[i];
}

}  // namespace

std::string_view to_string(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone:
      return "none";
    case RobustLoss::kHuber:
      return "huber";
    case RobustLoss::kCauchy:
      return "cauchy";
  }
  return "unknown";
}

bool SppOptions::is_valid(std::string* error) const {
  if (!weighting.is_valid(error)) {
    if (error != nullptr) *error = "weighting." + *error;
    return false;
  }
  if (!use_gps && !use_glonass && !use_galileo && !use_beidou && !use_qzss) {
    if (error != nullptr) *error = "use_*: no constellation enabled";
    return false;
  }
  if (robust_loss != RobustLoss::kNone && robust_loss != RobustLoss::kHuber &&
      robust_loss != RobustLoss::kCauchy) {
    if (error != nullptr) *error = "robust_loss: unknown loss";
    return false;
  }
  return check_range("elevation_mask_rad", elevation_mask_rad, 0.0, 1.4, "rad", error) &&
         check_range("cn0_mask_dbhz", cn0_mask_dbhz, 0.0, 60.0, "dB-Hz", error) &&
         check_range("robust_threshold", robust_threshold, 0.5, 20.0, "sigma", error) &&
         check_range("robust_max_iterations", robust_max_iterations, 1, 100, "", error) &&
         check_range("fde_false_alarm", fde_false_alarm, 1e-9, 0.2, "", error) &&
         check_range("fde_local_threshold", fde_local_threshold, 1.0, 100.0, "sigma", error) &&
         check_range("fde_max_exclusions", fde_max_exclusions, 0, 64, "", error) &&
         check_range("max_iterations", max_iterations, 2, 100, "", error) &&
         check_range("convergence_m", convergence_m, 1e-8, 1.0, "m", error) &&
         check_range("doppler_zenith_sigma_m_s", doppler_zenith_sigma_m_s, 1e-4, 100.0, "m/s",
                     error) &&
         check_range("max_prediction_age_s", max_prediction_age_s, 0.0, 3600.0, "s", error) &&
         check_range("prediction_sigma_m", prediction_sigma_m, 0.1, 1e4, "m", error) &&
         check_range("motion_accel_sigma_m_s2", motion_accel_sigma_m_s2, 0.01, 100.0, "m/s^2",
                     error) &&
         check_range("negative_threshold_ratio", negative_threshold_ratio, 1.0, 10.0, "", error) &&
         check_range("height_rate_sigma_m_s", height_rate_sigma_m_s, 0.01, 100.0, "m/s", error) &&
         check_range("height_min_sigma_m", height_min_sigma_m, 0.01, 100.0, "m", error) &&
         check_range("height_gate_sigma", height_gate_sigma, 1.0, 100.0, "sigma", error) &&
         check_range("height_max_age_s", height_max_age_s, 1.0, 3600.0, "s", error);
}

WlsStage::WlsStage(const SppOptions& options, const MotionHoldOptions& prediction)
    : SnapshotStage(prediction), options_(options) {
  // A satellite appears at most once per epoch, so kMaxSatIndex bounds the candidates.
  cand_.reserve(kMaxSatIndex);
  sin_mask_ = std::sin(options_.elevation_mask_rad);
  // The chi-square table is filled on first use of each dof (chi2_quantile): an epoch needs a
  // few dozen of its 255 entries.
}

void WlsStage::reset_solver() {
  have_prev_ = false;
  height_track_valid_ = false;
  height_active_ = false;
  prev_has_vel_ = false;
  prev_has_cov_ = false;
  prior_available_ = false;
  prior_active_ = false;
  prev_clock_m_.fill(0.0);
}

void WlsStage::set_initial_position(const Eigen::Vector3d& ecef_m) { initial_pos_m_ = ecef_m; }

double WlsStage::chi2_quantile(int dof) const {
  if (dof <= 0) return 0.0;
  if (dof < static_cast<int>(chi2_table_.size())) {
    if (!(chi2_table_[dof] > 0.0))
      chi2_table_[dof] = chi2_inverse(1.0 - options_.fde_false_alarm, dof);
    return chi2_table_[dof];
  }
  // Wilson-Hilferty beyond the table (never reached with a few dozen satellites).
  const int last_dof = static_cast<int>(chi2_table_.size()) - 1;
  const double last = static_cast<double>(last_dof);
  const double z = std::cbrt(chi2_quantile(last_dof) / last) - 1.0 + 2.0 / (9.0 * last);
  const double s = std::sqrt(2.0 / (9.0 * last));
  const double zq = z / s;
  const double t = 1.0 - 2.0 / (9.0 * dof) + zq * std::sqrt(2.0 / (9.0 * dof));
  return dof * t * t * t;
}

// The ionosphere is refreshed when the iterate has moved this far from where it was evaluated.
// Over 100 m the receiver's latitude and longitude change by 1.6e-5 rad and the local vertical
// turns by as much, so every elevation changes by at most ~2e-5 rad. The Klobuchar delay then
// changes by < 2e-4 m: its slant factor 1 + 16 (0.53 - el/pi)^3 by < 1e-4 relative at 10 deg,
// the local time of the pierce point by 0.2 s of a >= 20 h cosine (< 2e-5 relative), and the
// amplitude polynomials in geomagnetic latitude (semicircles) by ~5e-5 semicircle (< 1e-4
// relative); all relative to a slant delay of at most ~10 m at Hong Kong's solar maximum. The
// iono variance (half the delay, squared) changes by the same fraction. The height does not
// enter the model at all. The troposphere (strongly height-dependent: -0.27 mm per metre at the
// zenith) and the elevations, masks and code variances are evaluated exactly at every iterate.
constexpr double kIonoRefresh_m = 100.0;

void WlsStage::linearise(const EpochContext& ctx) {
  const Eigen::Vector3d pos = x_.head<3>();
  if (lin_valid_ && x_ == lin_x_) {
    // Same point: satellites, masks, variances, residuals and the height row are as they were;
    // only the prior may have been (de)activated since.
    if (prior_active_) prior_residual_m_ = prior_rows_ * (predicted_pos_m_ - pos);
    return;
  }
  lin_valid_ = true;
  lin_x_ = x_;
  GeodeticFrame frame;
  if (!geodetic_frame(pos, &frame)) {
    const Eigen::Vector3d llh = geo::ecef_to_llh(pos);
    frame = {std::sin(llh.x()), std::cos(llh.x()), std::sin(llh.y()), std::cos(llh.y()), llh.z()};
  }
  // Masks and atmosphere only mean something once the iterate is near the Earth's surface.
  const bool near_surface = pos.norm() > 6.0e6 && frame.h_m > -1.0e4 && frame.h_m < 1.0e5;
  // sin(el) is the local up vector dotted with the unit line of sight (the ENU rotation keeps
  // the norm), so neither a per-satellite geodetic conversion nor atan2/sin is needed; sin is
  // monotonic over elevations, so masks compare sines.
  const Eigen::Vector3d up(frame.cos_lat * frame.cos_lon, frame.cos_lat * frame.sin_lon,
                           frame.sin_lat);
  if (!near_surface) {
    iono_valid_ = false;
  } else if (!iono_valid_ || (pos - iono_pos_m_).squaredNorm() > kIonoRefresh_m * kIonoRefresh_m) {
    refresh_iono(ctx, geo::ecef_to_llh(pos));
    iono_valid_ = true;
    iono_pos_m_ = pos;
  }
  const SaastamoinenZenith tropo_zenith =
      near_surface && options_.tropo_correction
          ? saastamoinen_zenith(1.0 - 2.0 * frame.sin_lat * frame.sin_lat, frame.h_m)
          : SaastamoinenZenith{};
  const double px = pos.x(), py = pos.y(), pz = pos.z();
  for (Candidate& c : cand_) {
    const double dx = c.st.pos_m.x() - px, dy = c.st.pos_m.y() - py, dz = c.st.pos_m.z() - pz;
    const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
    const double inv_r = 1.0 / r;
    c.los = Eigen::Vector3d(dx * inv_r, dy * inv_r, dz * inv_r);
    const double range_m =
        r + kOmegaEarth_rad_s * (c.st.pos_m.x() * py - c.st.pos_m.y() * px) / kSpeedOfLight_m_s;
    double iono_m = 0.0, tropo_m = 0.0, iono_var_m2 = 0.0, tropo_var_m2 = 0.0;
    if (near_surface) {
      c.sin_el = (up.x() * dx + up.y() * dy + up.z() * dz) * inv_r;
      c.masked = c.sin_el < sin_mask_;
      iono_m = c.iono_m;
      iono_var_m2 = c.iono_var_m2;
      if (options_.tropo_correction) {
        tropo_m = saastamoinen_slant_m(tropo_zenith, c.sin_el);
        // tropo_variance_m2 in terms of sin(el).
        const double sigma_m = kTropoZenithSigma_m / ((c.sin_el > 0.0 ? c.sin_el : 0.0) + 0.1);
        tropo_var_m2 = sigma_m * sigma_m;
      }
    } else {
      c.sin_el = 1.0;
      c.masked = false;
    }
    c.var_m2 = pseudorange_variance_m2(c.var_terms, c.sin_el);
    if (options_.use_model_variances) c.var_m2 += c.st.variance_m2 + iono_var_m2 + tropo_var_m2;
    const double model_m = range_m + x_(3 + c.clock) - kSpeedOfLight_m_s * c.st.clock_bias_s +
                           c.tgd_m + iono_m + tropo_m;
    c.residual_m = c.pr_m - model_m;
  }
  // Height pseudo-observation: the track height minus the iterate's ellipsoidal height, with the
  // local up unit vector as its (position) Jacobian. Only near the surface, where "up" means it.
  height_active_ = options_.height_aiding && height_track_valid_ && near_surface;
  if (height_active_) {
    up_ = up;
    height_residual_m_ = height_track_m_ - frame.h_m;
  }
  // The prior is linear in position (fixed horizontal rows at the prediction).
  if (prior_active_) prior_residual_m_ = prior_rows_ * (predicted_pos_m_ - pos);
}

void WlsStage::refresh_iono(const EpochContext& ctx, const Eigen::Vector3d& llh) {
  const EphemerisStore& eph = *ctx.ephemerides;
  const GnssTime t = ctx.rover->t;
  const Eigen::Vector3d pos = x_.head<3>();
  const Eigen::Matrix3d rot = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  const BroadcastIono iono = choose_broadcast_iono(eph.nav());
  iono_source_ = options_.iono_correction ? iono.source : IonoSource::kOff;
  for (Candidate& c : cand_) {
    const geo::AzEl ae = az_el_enu(rot * (c.st.pos_m - pos));
    c.el_rad = ae.el_rad;
    c.az_rad = ae.az_rad;
    c.iono_m = 0.0;
    c.iono_var_m2 = kIonoUnmodelledSigma_m * kIonoUnmodelledSigma_m;
    if (!options_.iono_correction) continue;
    c.iono_m =
        broadcast_iono_delay_m(iono, c.sat.sys, t, llh.x(), llh.y(), c.az_rad, c.el_rad, c.freq_hz);
    c.iono_var_m2 = iono_variance_m2(c.iono_m);
  }
}

void WlsStage::compute_az_el() {
  const Eigen::Vector3d pos = x_.head<3>();
  const Eigen::Vector3d llh = geo::ecef_to_llh(pos);
  const bool near_surface = pos.norm() > 6.0e6 && llh.z() > -1.0e4 && llh.z() < 1.0e5;
  const Eigen::Matrix3d rot = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  for (Candidate& c : cand_) {
    if (near_surface) {
      const geo::AzEl ae = az_el_enu(rot * (c.st.pos_m - pos));
      c.el_rad = ae.el_rad;
      c.az_rad = ae.az_rad;
    } else {
      c.el_rad = std::numbers::pi / 2.0;
      c.az_rad = 0.0;
    }
  }
}

void WlsStage::predict_height(GnssTime t) {
  if (!height_track_valid_) return;
  if (std::fabs(t - height_t_) > options_.height_max_age_s) {
    height_track_valid_ = false;
    return;
  }
  const double dt = t - height_pred_t_;
  // Doppler vertical velocity carries the track over grades; without it the height is held.
  // Either way the unmodelled climb rate (and the velocity's own error) widens the track.
  const double rate_var = options_.height_rate_sigma_m_s * options_.height_rate_sigma_m_s +
                          (prev_has_vel_ ? prev_vel_up_var_m2_s2_ : 0.0);
  if (prev_has_vel_ && std::fabs(t - prev_t_) <= options_.max_prediction_age_s) {
    const Eigen::Vector3d llh = geo::ecef_to_llh(prev_pos_m_);
    const double clat = std::cos(llh.x());
    const Eigen::Vector3d up(clat * std::cos(llh.y()), clat * std::sin(llh.y()), std::sin(llh.x()));
    height_track_m_ += up.dot(prev_vel_m_s_) * dt;
  }
  height_track_var_m2_ += rate_var * dt * dt;
  height_track_var_m2_ =
      std::max(height_track_var_m2_, options_.height_min_sigma_m * options_.height_min_sigma_m);
  height_pred_t_ = t;
}

void WlsStage::update_height(const Eigen::Vector3d& llh, double chi2_factor) {
  diag_.unaided_height_m = kNan;
  diag_.unaided_height_sigma_m = kNan;
  if (!options_.height_aiding) return;
  // The unaided fix from the aided one: at the aided optimum the data gradient balances the
  // prior's, so one Gauss-Newton step of the data alone moves x by -N_u^-1 u r / var_h.
  BlockNormal n;
  block_normal(&n, /*with_height=*/false);
  if (n.rows < n.unknowns) return;  // the fix exists only thanks to the aid: nothing to learn
  Matrix inv;
  if (!solve_block(n, nullptr, &inv, kMinRcond)) return;
  const double clat = std::cos(llh.x());
  const Eigen::Vector3d u(clat * std::cos(llh.y()), clat * std::sin(llh.y()), std::sin(llh.x()));
  const double var_u = u.dot(inv.topLeftCorner<3, 3>() * u);
  if (!(var_u > 0.0) || !std::isfinite(var_u)) return;
  double h_u = llh.z();
  if (height_active_) h_u -= var_u / height_prior_var_m2_ * height_residual_m_;
  // Unaided variance widened by the epoch's a-posteriori factor and floored: urban NLOS biases
  // the height coherently, which no formal variance shows.
  const double r = var_u * chi2_factor + options_.height_min_sigma_m * options_.height_min_sigma_m;
  diag_.unaided_height_m = h_u;
  diag_.unaided_height_sigma_m = std::sqrt(r);
  const GnssTime t = ctx_t_;
  if (!height_track_valid_) {
    height_track_valid_ = true;
    height_track_m_ = h_u;
    height_track_var_m2_ = r;
    height_t_ = t;
    height_pred_t_ = t;
    diag_.height_track_updated = true;
    return;
  }
  const double innov = h_u - height_track_m_;
  const double s = height_track_var_m2_ + r;
  if (innov * innov > options_.height_gate_sigma * options_.height_gate_sigma * s) return;
  const double k = height_track_var_m2_ / s;
  height_track_m_ += k * innov;
  height_track_var_m2_ *= 1.0 - k;
  height_t_ = t;
  height_pred_t_ = t;
  diag_.height_track_updated = true;
}

void WlsStage::predict_motion(GnssTime t) {
  prior_available_ = false;
  prior_active_ = false;
  if (!options_.motion_prior || !have_prediction_ || !prev_has_cov_) return;
  const double dt = t - prev_t_;
  // Previous fix error, Doppler velocity error over dt, and an unknown constant acceleration
  // over the interval (displacement a dt^2 / 2).
  const double accel_m = 0.5 * options_.motion_accel_sigma_m_s2 * dt * dt;
  const Eigen::Matrix3d p = prev_cov_ecef_m2_ + prev_vel_cov_ecef_m2_s2_ * (dt * dt) +
                            accel_m * accel_m * Eigen::Matrix3d::Identity();
  const Eigen::Vector3d llh = geo::ecef_to_llh(predicted_pos_m_);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  prior_rows_ = r.topRows<2>();
  prior_cov_m2_ = prior_rows_ * p * prior_rows_.transpose();
  if (!prior_cov_m2_.allFinite() || !(prior_cov_m2_.determinant() > 0.0)) return;
  prior_info_ = prior_cov_m2_.inverse();
  prior_available_ = true;
  diag_.motion_prior_available = true;
  diag_.motion_prior_sigma_m = std::sqrt(prior_cov_m2_.trace());
}

void WlsStage::activate_prior() {
  // The prior enters at its own information, as in a Kalman update, scaled by the epoch's
  // robust scale squared: the data's normal equations carry the model weights while their
  // actual variance is scale^2 times larger, so this keeps the prior's share of the fix right.
  prior_active_ = prior_available_ && !diag_.motion_prior_rejected;
  prior_lambda_ = prior_active_ ? scale_ * scale_ : 0.0;
  prior_robust_ = 1.0;
}

bool WlsStage::prior_consistent() {
  // The data-only fix from the aided one: at the optimum the data gradient balances the
  // prior's, so one Gauss-Newton step of the data alone moves x by -N_d^-1 b_prior.
  BlockNormal n;
  block_normal(&n, /*with_height=*/true, /*with_prior=*/false);
  const int unknowns = n.unknowns;
  Matrix inv;
  if (!solve_block(n, nullptr, &inv, kMinRcond)) {
    return true;  // the data alone cannot be tested against it
  }
  const Eigen::Matrix2d w = prior_lambda_ * prior_robust_ * prior_info_;
  // b_prior has only a position part.
  const Eigen::Vector3d b_prior = prior_rows_.transpose() * (w * prior_residual_m_);
  const Eigen::Vector3d dx_pos = -(inv.topLeftCorner<3, 3>() * b_prior);
  // Innovation of the data-only fix, with its covariance inflated by the epoch's variance
  // factor (as the reported covariance is) plus the prediction's.
  double chi2 = 0.0;
  int m = 0;
  for (const Candidate& c : cand_) {
    if (!c.active() || !(c.weight() > 0.0)) continue;
    chi2 += c.weight() * c.residual_m * c.residual_m;
    ++m;
  }
  const double vf = std::max({1.0, scale_ * scale_, m > unknowns ? chi2 / (m - unknowns) : 1.0});
  const Eigen::Vector2d nu = prior_rows_ * dx_pos - prior_residual_m_;
  const Eigen::Matrix2d s =
      prior_rows_ * inv.topLeftCorner<3, 3>() * prior_rows_.transpose() * vf + prior_cov_m2_;
  const double d2 = nu.dot(s.inverse() * nu);
  diag_.motion_prior_mahalanobis = std::sqrt(d2);
  return d2 <= chi2_quantile(2);
}

double WlsStage::threshold_for(double z) const {
  return z < 0.0 ? options_.robust_threshold * options_.negative_threshold_ratio
                 : options_.robust_threshold;
}

void WlsStage::block_normal(BlockNormal* n, bool with_height, bool with_prior) const {
  *n = BlockNormal{};
  for (const Candidate& c : cand_) {
    if (!c.active()) continue;
    const double w = c.weight();
    if (!(w > 0.0)) continue;
    const double lx = c.los.x(), ly = c.los.y(), lz = c.los.z();
    const double wx = w * lx, wy = w * ly, wz = w * lz;
    n->pp[0] += wx * lx;
    n->pp[1] += wx * ly;
    n->pp[2] += wx * lz;
    n->pp[4] += wy * ly;
    n->pp[5] += wy * lz;
    n->pp[8] += wz * lz;
    std::array<double, 3>& pc = n->pc[c.clock];
    pc[0] -= wx;
    pc[1] -= wy;
    pc[2] -= wz;
    n->cc[c.clock] += w;
    const double wr = w * c.residual_m;
    n->bp[0] -= wr * lx;
    n->bp[1] -= wr * ly;
    n->bp[2] -= wr * lz;
    n->bc[c.clock] += wr;
    n->used[c.clock] = true;
    ++n->rows;
  }
  if (with_height && height_active_) {
    const double w = 1.0 / height_prior_var_m2_;
    for (int a = 0; a < 3; ++a) {
      for (int b = a; b < 3; ++b) n->pp[3 * a + b] += w * up_(a) * up_(b);
      n->bp[a] += w * up_(a) * height_residual_m_;
    }
    ++n->rows;
  }
  if (with_prior && prior_active_ && prior_lambda_ > 0.0) {
    // Not counted in rows: the prior sharpens a fix, it never makes one out of too few signals.
    // R^T W R and R^T W r for the 2x3 rows R, W = lambda rho P^-1 (symmetric 2x2).
    const double k = prior_lambda_ * prior_robust_;
    const double w00 = k * prior_info_(0, 0), w01 = k * prior_info_(0, 1);
    const double w11 = k * prior_info_(1, 1);
    const double* rr = prior_rows_.data();  // column-major 2x3: rr[2 c + row]
    const double r0 = prior_residual_m_(0), r1 = prior_residual_m_(1);
    const double wr0 = w00 * r0 + w01 * r1, wr1 = w01 * r0 + w11 * r1;
    for (int a = 0; a < 3; ++a) {
      const double ea = rr[2 * a], na = rr[2 * a + 1];
      const double wa0 = w00 * ea + w01 * na, wa1 = w01 * ea + w11 * na;  // (W R)_a
      for (int b = a; b < 3; ++b) n->pp[3 * a + b] += wa0 * rr[2 * b] + wa1 * rr[2 * b + 1];
      n->bp[a] += ea * wr0 + na * wr1;
    }
  }
  n->pp[3] = n->pp[1];
  n->pp[6] = n->pp[2];
  n->pp[7] = n->pp[5];
  for (int j = 0; j < kMaxClocks; ++j) n->unknowns += n->used[j] ? 1 : 0;
}

bool WlsStage::factor_block(const BlockNormal& n, BlockFactor* f) {
  // N = [P B; B^T D], D diagonal over the used clocks (an absent clock is an identity row, as in
  // the dense form: its update is 0). With S = P - B D^-1 B^T:
  //   N^-1 = [S^-1, -S^-1 B D^-1; -D^-1 B^T S^-1, D^-1 + D^-1 B^T S^-1 B D^-1].
  std::array<double, 9> s = n.pp;
  std::array<double, 3>& r = f->r;
  std::array<double, kMaxClocks>& d_inv = f->d_inv;
  r = n.bp;
  d_inv.fill(0.0);
  for (int j = 0; j < kMaxClocks; ++j) {
    if (!n.used[j]) continue;
    if (!(n.cc[j] > 0.0)) return false;
    d_inv[j] = 1.0 / n.cc[j];
    const std::array<double, 3>& b = n.pc[j];
    for (int a = 0; a < 3; ++a) {
      for (int c = 0; c < 3; ++c) s[3 * a + c] -= b[a] * b[c] * d_inv[j];
      r[a] -= b[a] * n.bc[j] * d_inv[j];
    }
  }
  // Cholesky of the 3x3 Schur complement, then its inverse.
  const double l00_2 = s[0];
  if (!(l00_2 > 0.0)) return false;
  const double l00 = std::sqrt(l00_2);
  const double l10 = s[3] / l00, l20 = s[6] / l00;
  const double l11_2 = s[4] - l10 * l10;
  if (!(l11_2 > 0.0)) return false;
  const double l11 = std::sqrt(l11_2);
  const double l21 = (s[7] - l20 * l10) / l11;
  const double l22_2 = s[8] - l20 * l20 - l21 * l21;
  if (!(l22_2 > 0.0)) return false;
  const double l22 = std::sqrt(l22_2);
  // L^-1 (lower triangular), S^-1 = L^-T L^-1.
  const double m00 = 1.0 / l00, m11 = 1.0 / l11, m22 = 1.0 / l22;
  const double m10 = -l10 * m00 * m11;
  const double m21 = -l21 * m11 * m22;
  const double m20 = -(l20 * m00 + l21 * m10) * m22;
  std::array<double, 9>& si = f->si;
  si[0] = m00 * m00 + m10 * m10 + m20 * m20;
  si[1] = m10 * m11 + m20 * m21;
  si[2] = m20 * m22;
  si[4] = m11 * m11 + m21 * m21;
  si[5] = m21 * m22;
  si[8] = m22 * m22;
  si[3] = si[1];
  si[6] = si[2];
  si[7] = si[5];
  return true;
}

void WlsStage::block_dx(const BlockNormal& n, const BlockFactor& f, Vector* dx) {
  const std::array<double, 9>& si = f.si;
  const std::array<double, 3>& r = f.r;
  double* x = dx->data();
  for (int a = 0; a < 3; ++a) x[a] = si[3 * a] * r[0] + si[3 * a + 1] * r[1] + si[3 * a + 2] * r[2];
  for (int j = 0; j < kMaxClocks; ++j) {
    const std::array<double, 3>& b = n.pc[j];
    x[3 + j] = n.used[j] ? (n.bc[j] - b[0] * x[0] - b[1] * x[1] - b[2] * x[2]) * f.d_inv[j] : 0.0;
  }
}

bool WlsStage::solve_block(const BlockNormal& n, Vector* dx, Matrix* inv, double min_rcond) {
  BlockFactor f;
  if (!factor_block(n, &f)) return false;
  const std::array<double, 9>& si = f.si;
  const std::array<double, kMaxClocks>& d_inv = f.d_inv;
  // Inverse: the position block S^-1, each clock's coupling g_j = -S^-1 b_j / d_j, and the
  // clock block c_jk = D^-1 + D^-1 B^T S^-1 B D^-1 = delta_jk / d_j - g_j^T b_k / d_k.
  std::array<std::array<double, 3>, kMaxClocks> g{};
  std::array<std::array<double, kMaxClocks>, kMaxClocks> cc{};
  for (int j = 0; j < kMaxClocks; ++j) {
    if (!n.used[j]) continue;
    const std::array<double, 3>& b = n.pc[j];
    for (int a = 0; a < 3; ++a) {
      g[j][a] = -(si[3 * a] * b[0] + si[3 * a + 1] * b[1] + si[3 * a + 2] * b[2]) * d_inv[j];
    }
  }
  for (int j = 0; j < kMaxClocks; ++j) {
    if (!n.used[j]) continue;
    for (int k = j; k < kMaxClocks; ++k) {
      if (!n.used[k]) continue;
      const std::array<double, 3>& bk = n.pc[k];
      double v = -(g[j][0] * bk[0] + g[j][1] * bk[1] + g[j][2] * bk[2]) * d_inv[k];
      if (k == j) v += d_inv[j];
      cc[j][k] = v;
      cc[k][j] = v;
    }
  }
  // Reciprocal condition number in the 1-norm (what LDLT::rcond() estimates), exact here. An
  // absent clock's identity row has column sum 1 in N and in N^-1.
  double n_norm = 0.0, inv_norm = 0.0;
  for (int a = 0; a < 3; ++a) {
    double col = std::fabs(n.pp[3 * a]) + std::fabs(n.pp[3 * a + 1]) + std::fabs(n.pp[3 * a + 2]);
    double col_inv = std::fabs(si[3 * a]) + std::fabs(si[3 * a + 1]) + std::fabs(si[3 * a + 2]);
    for (int j = 0; j < kMaxClocks; ++j) {
      col += std::fabs(n.pc[j][a]);
      col_inv += std::fabs(g[j][a]);
    }
    n_norm = std::max(n_norm, col);
    inv_norm = std::max(inv_norm, col_inv);
  }
  for (int j = 0; j < kMaxClocks; ++j) {
    if (!n.used[j]) {
      n_norm = std::max(n_norm, 1.0);
      inv_norm = std::max(inv_norm, 1.0);
      continue;
    }
    const double col =
        std::fabs(n.pc[j][0]) + std::fabs(n.pc[j][1]) + std::fabs(n.pc[j][2]) + n.cc[j];
    double col_inv = std::fabs(g[j][0]) + std::fabs(g[j][1]) + std::fabs(g[j][2]);
    for (int k = 0; k < kMaxClocks; ++k) col_inv += std::fabs(cc[j][k]);
    n_norm = std::max(n_norm, col);
    inv_norm = std::max(inv_norm, col_inv);
  }
  if (!(1.0 / (n_norm * inv_norm) >= min_rcond)) return false;
  if (inv != nullptr) {
    Matrix& m = *inv;
    m.setZero();
    for (int a = 0; a < 3; ++a) {
      for (int c = 0; c < 3; ++c) m(a, c) = si[3 * a + c];
    }
    for (int j = 0; j < kMaxClocks; ++j) {
      if (!n.used[j]) {
        m(3 + j, 3 + j) = 1.0;
        continue;
      }
      for (int a = 0; a < 3; ++a) {
        m(a, 3 + j) = g[j][a];
        m(3 + j, a) = g[j][a];
      }
      for (int k = 0; k < kMaxClocks; ++k) {
        if (n.used[k]) m(3 + j, 3 + k) = cc[j][k];
      }
    }
  }
  if (dx != nullptr) block_dx(n, f, dx);
  return true;
}

bool WlsStage::gauss_newton(const EpochContext& ctx, int* iterations, SolutionStatus* status) {
  BlockNormal n;
  Vector dx;
  for (int it = 0; it < options_.max_iterations; ++it) {
    linearise(ctx);
    block_normal(&n);
    ++*iterations;
    if (n.rows < n.unknowns) {
      *status = SolutionStatus::kTooFewSignals;
      return false;
    }
    if (!solve_block(n, &dx, nullptr, kMinRcond)) {
      *status = SolutionStatus::kSingular;
      return false;
    }
    x_ += dx;
    if (!x_.allFinite()) {
      *status = SolutionStatus::kSingular;
      return false;
    }
    if (dx.norm() < options_.convergence_m) {
      // Final linearisation at the solution, so residuals and weights describe it.
      linearise(ctx);
      block_normal(&n);
      if (n.rows < n.unknowns) {
        *status = SolutionStatus::kTooFewSignals;
        return false;
      }
      if (!solve_block(n, nullptr, &n_inv_, kMinRcond)) {
        *status = SolutionStatus::kSingular;
        return false;
      }
      clock_used_ = n.used;
      *status = SolutionStatus::kOk;
      return true;
    }
  }
  *status = SolutionStatus::kNotConverged;
  return false;
}

double WlsStage::standardise(bool with_scale) {
  // Scratch for the median: the candidates' own storage is reused through std_residual copies.
  std::array<double, kMaxSatIndex> abs_u;
  int n = 0;
  for (Candidate& c : cand_) {
    c.leverage = 0.0;
    c.std_residual = 0.0;
    if (!c.active()) continue;
    // h^T N^-1 h for h = (-los, e_clock): only the position block, the clock's column and its
    // diagonal of N^-1 are touched.
    const double* m = n_inv_.data();  // column-major 7x7, symmetric
    const double lx = c.los.x(), ly = c.los.y(), lz = c.los.z();
    const int k = 3 + c.clock;
    const double quad = lx * (m[0] * lx + 2.0 * (m[1] * ly + m[2] * lz)) +
                        ly * (m[8] * ly + 2.0 * m[9] * lz) + lz * m[16] * lz;
    const double cross = lx * m[k * 7] + ly * m[k * 7 + 1] + lz * m[k * 7 + 2];
    const double w = c.weight();
    c.leverage = w * (quad - 2.0 * cross + m[k * 7 + k]);
    const double redundancy = 1.0 - c.leverage;
    if (redundancy < kMinRedundancy) continue;
    // Standardised with the model (not the robust) weight, so the M-estimator's own down-weighting
    // does not hide an outlier from the next re-weighting or from FDE.
    c.std_residual = c.residual_m / std::sqrt(c.var_m2 / c.aiding_scale * redundancy);
    abs_u[n++] = std::fabs(c.std_residual);
  }
  // The a-priori model is the floor: the robust scale only grows when the whole epoch is noisier
  // than modelled (urban multipath), so outliers are judged against the bulk of the satellites.
  // The median is a selection over all satellites: skipped when the caller has its own scale.
  if (!with_scale) return 1.0;
  return std::max(1.0, kMadToSigma * median_inplace(abs_u.data(), n));
}

bool WlsStage::robust_reweight(double scale) {
  standardise(/*with_scale=*/false);
  double max_change = 0.0;
  for (Candidate& c : cand_) {
    if (!c.active()) continue;
    const double f = c.leverage >= 1.0 - kMinRedundancy
                         ? 1.0
                         : robust_factor(options_.robust_loss, c.std_residual / scale,
                                         threshold_for(c.std_residual));
    // Floor keeps N well conditioned when Cauchy sends a weight towards 0.
    const double f_floored = std::max(f, 1e-6);
    max_change = std::max(max_change, std::fabs(f_floored - c.robust));
    c.robust = f_floored;
  }
  if (prior_active_) {
    // Against its own covariance, not the epoch's scale: the prediction's error does not grow
    // with this epoch's multipath.
    const double m = std::sqrt(prior_residual_m_.dot(prior_info_ * prior_residual_m_));
    const double f =
        std::max(1e-6, robust_factor(options_.robust_loss, m, options_.robust_threshold));
    max_change = std::max(max_change, std::fabs(f - prior_robust_));
    prior_robust_ = f;
  }
  return max_change < 1e-3;
}

double WlsStage::robust_cost(double scale) const {
  double cost = 0.0;
  for (const Candidate& c : cand_) {
    if (c.excluded) continue;
    // A masked satellite costs as much as a gross outlier, so a start cannot win by pushing
    // satellites below the mask.
    const double z = c.masked ? 10.0 * options_.robust_threshold
                              : c.residual_m / std::sqrt(c.var_m2 / c.aiding_scale) / scale;
    const double k = threshold_for(z);
    const double a = std::fabs(z);
    cost += options_.robust_loss == RobustLoss::kHuber
                ? (a <= k ? 0.5 * z * z : k * a - 0.5 * k * k)
                : 0.5 * k * k * std::log1p((z / k) * (z / k));
  }
  // The height track is Gaussian by construction (gated updates): a plain quadratic term, so a
  // start whose satellite subset puts the vehicle tens of metres above the road pays for it.
  if (height_active_) cost += 0.5 * height_residual_m_ * height_residual_m_ / height_prior_var_m2_;
  if (prior_active_ && prior_lambda_ > 0.0) {
    // The same loss on the prior's Mahalanobis distance, weighted as in the normal equations
    // (lambda, and 1 / scale^2 relative to the data, whose costs are in units of the scale).
    const double m = std::sqrt(prior_residual_m_.dot(prior_info_ * prior_residual_m_));
    const double k = options_.robust_threshold;
    const double rho = options_.robust_loss == RobustLoss::kNone ? 0.5 * m * m
                       : options_.robust_loss == RobustLoss::kHuber
                           ? (m <= k ? 0.5 * m * m : k * m - 0.5 * k * k)
                           : 0.5 * k * k * std::log1p((m / k) * (m / k));
    cost += prior_lambda_ * rho / (scale * scale);
  }
  return cost;
}

int WlsStage::collect_rows() {
  int n = 0;
  for (int i = 0; i < static_cast<int>(cand_.size()); ++i) {
    const Candidate& c = cand_[i];
    if (!c.active()) continue;
    const double sw = std::sqrt(c.aiding_scale / c.var_m2);
    Row& row = rows_[n];
    row.a = {-c.los.x() * sw, -c.los.y() * sw, -c.los.z() * sw};
    row.sw = sw;
    row.y = c.residual_m * sw;
    row.clock = c.clock;
    rows_idx_[n] = i;
    ++n;
  }
  return n;
}

bool WlsStage::lmeds_start(Vector* x_start, double* scale) {
  // Least median of squares over minimal subsets (Rousseeuw & Leroy 1987), in the model
  // linearised at the least-squares fix: its 50 % breakdown point gives the IRLS a start and a
  // scale that a group of NLOS satellites pulling together cannot corrupt, as they do the LS fit.
  const int n = collect_rows();
  int p = 3;
  std::array<bool, kMaxClocks> present{};
  for (int r = 0; r < n; ++r) present[rows_[r].clock] = true;
  for (bool b : present) p += b ? 1 : 0;
  if (n < p + 2) return false;  // nothing to be robust with
  // Deterministic subsets: a fixed-seed splitmix64 stream restarted every epoch.
  std::uint64_t state = 0x9E3779B97F4A7C15ull;
  auto next = [&state]() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  };
  double best = std::numeric_limits<double>::infinity();
  Vector best_dx = Vector::Zero();
  std::array<int, kMaxUnknowns> pick{};
  std::array<double, kMaxSatIndex> r2;
  for (int trial = 0; trial < kLmedsTrials; ++trial) {
    int got = 0;
    while (got < p) {
      const int r = static_cast<int>(next() % static_cast<std::uint64_t>(n));
      if (std::find(pick.begin(), pick.begin() + got, r) == pick.begin() + got) pick[got++] = r;
    }
    // A present clock with no row in the subset is left undetermined: the subset says nothing.
    std::array<bool, kMaxClocks> covered{};
    for (int k = 0; k < p; ++k) covered[rows_[pick[k]].clock] = true;
    if (covered != present) continue;
    // Normal equations of the subset (block form; absent clocks are identity rows).
    BlockNormal nm;
    for (int k = 0; k < p; ++k) {
      const Row& row = rows_[pick[k]];
      const double ax = row.a[0], ay = row.a[1], az = row.a[2];
      nm.pp[0] += ax * ax;
      nm.pp[1] += ax * ay;
      nm.pp[2] += ax * az;
      nm.pp[4] += ay * ay;
      nm.pp[5] += ay * az;
      nm.pp[8] += az * az;
      std::array<double, 3>& pc = nm.pc[row.clock];
      pc[0] += ax * row.sw;
      pc[1] += ay * row.sw;
      pc[2] += az * row.sw;
      nm.cc[row.clock] += row.sw * row.sw;
      nm.bp[0] += ax * row.y;
      nm.bp[1] += ay * row.y;
      nm.bp[2] += az * row.y;
      nm.bc[row.clock] += row.sw * row.y;
      nm.used[row.clock] = true;
    }
    nm.pp[3] = nm.pp[1];
    nm.pp[6] = nm.pp[2];
    nm.pp[7] = nm.pp[5];
    // Subsets with near-degenerate geometry say nothing. Their condition number needs the whole
    // inverse, so it is checked only for a subset that would become the best: a losing subset
    // is discarded either way (same choices as checking every one).
    Vector dxv;
    BlockFactor factor;
    if (!factor_block(nm, &factor)) continue;
    block_dx(nm, factor, &dxv);
    const double* dx = dxv.data();
    // The median can only beat `best` when at least n/2 (n even: the lower middle value) or
    // n/2 + 1 (n odd) squared residuals are below it; once too many are not, the subset loses
    // and neither the remaining residuals nor the median are needed (same choice as without).
    const int need_below = n % 2 == 1 ? n / 2 + 1 : n / 2;
    int not_below = 0;
    bool can_win = true;
    for (int r = 0; r < n; ++r) {
      const Row& row = rows_[r];
      const double e = row.y - (row.a[0] * dx[0] + row.a[1] * dx[1] + row.a[2] * dx[2] +
                                row.sw * dx[3 + row.clock]);
      r2[r] = e * e;
      if (!(r2[r] < best) && ++not_below > n - need_below) {
        can_win = false;
        break;
      }
    }
    if (!can_win) continue;
    const double med = median_inplace(r2.data(), n);
    if (med < best) {
      if (!solve_block(nm, nullptr, nullptr, kLmedsMinRcond)) continue;
      best = med;
      best_dx = dxv;
    }
  }
  if (!std::isfinite(best)) return false;
  *x_start = x_ + best_dx;
  // Rousseeuw & Leroy's finite-sample correction of the LMedS scale.
  *scale = kMadToSigma * (1.0 + 5.0 / (n - p)) * std::sqrt(best);
  return true;
}

bool WlsStage::irls(const EpochContext& ctx, int* iterations, SolutionStatus* status) {
  // One Gauss-Newton step per re-weighting, not a converged solve per weight set: from 20,000 km
  // the model is so close to linear that a step of tens of metres leaves a linearisation error of
  // micrometres, so each step already lands on the weighted fix of its weights, and iterating
  // steps and weights together reaches the same fixed point at a third of the linearisations.
  // It ends when both have settled, in the state a converged solve followed by a re-weighting
  // leaves: residuals at x_, N^-1 of the last weights, the new robust factors.
  // Small steps (the tail of every run) move the residuals along the Jacobian instead of
  // re-evaluating the model; see kLinearDrift_m for what that leaves out. The fix the loop ends
  // on is always evaluated exactly.
  BlockNormal n;
  Vector dx;
  linearise(ctx);        // free when x_ has not moved since the last call
  double drift_m = 0.0;  // position moved since the last exact linearisation
  for (int r = 0; r < options_.robust_max_iterations; ++r) {
    block_normal(&n);
    ++*iterations;
    if (n.rows < n.unknowns) {
      *status = SolutionStatus::kTooFewSignals;
      return false;
    }
    if (!solve_block(n, &dx, &n_inv_, kMinRcond)) {
      *status = SolutionStatus::kSingular;
      return false;
    }
    clock_used_ = n.used;
    x_ += dx;
    if (!x_.allFinite()) {
      *status = SolutionStatus::kSingular;
      return false;
    }
    drift_m += dx.head<3>().norm();
    if (drift_m > kLinearDrift_m) {
      linearise(ctx);
      drift_m = 0.0;
    } else {
      advance_linear(dx);
    }
    bool settled = robust_reweight(scale_);
    if (settled && dx.norm() < options_.convergence_m) {
      if (drift_m > 0.0) {
        linearise(ctx);
        settled = robust_reweight(scale_);
      }
      *status = SolutionStatus::kOk;
      return true;
    }
  }
  // Out of re-weightings: converge on the last weights so residuals and N^-1 describe one fix.
  return gauss_newton(ctx, iterations, status);
}

void WlsStage::advance_linear(const Vector& dx) {
  // Observed minus modelled falls by h^T dx for h = (-los, e_clock); the height row by up^T dx;
  // the prior is linear in position.
  const Eigen::Vector3d dpos = dx.head<3>();
  for (Candidate& c : cand_) c.residual_m -= dx(3 + c.clock) - c.los.dot(dpos);
  if (height_active_) height_residual_m_ -= up_.dot(dpos);
  if (prior_active_) prior_residual_m_ -= prior_rows_ * dpos;
  lin_valid_ = false;  // the residuals no longer are linearise()'s at lin_x_
}

bool WlsStage::ls_fit_consistent() const {
  // After standardise() at the LS fix (model weights, robust factors 1).
  int rows = 0;
  double stat = 0.0;
  for (const Candidate& c : cand_) {
    if (!c.active()) continue;
    ++rows;
    const double u = c.std_residual;
    if (std::fabs(u) > threshold_for(u)) return false;
    stat += u * u;
  }
  int unknowns = 3;
  for (bool u : clock_used_) unknowns += u ? 1 : 0;
  if (height_active_) {
    ++rows;
    stat += height_residual_m_ * height_residual_m_ / height_prior_var_m2_;
  }
  const int dof = rows - unknowns;
  return dof >= 1 && stat <= chi2_quantile(dof);
}

bool WlsStage::robust_solve(const EpochContext& ctx, int* iterations, SolutionStatus* status) {
  // Starts: the LS fix, the LMedS fix and the previous fix propagated with its velocity; each is
  // refined by IRLS with one fixed scale and the lowest robust cost wins.
  for (Candidate& c : cand_) c.robust = 1.0;
  const Vector x_ls = x_;
  const double mad_scale = standardise();
  std::array<Vector, 3> starts;
  int n_starts = 0;
  starts[n_starts++] = x_ls;
  Vector x_lmeds;
  double lmeds_scale = 0.0;
  // LMedS looks for a fit that a group of outliers dragging the LS fit hides. When the LS fit
  // itself passes the residual test (global chi-square and every standardised residual inside
  // the robust threshold at the model scale), no satellite is an outlier at the model's own
  // accuracy and there is nothing for it to find; the LS and prediction starts remain.
  if (!ls_fit_consistent() && lmeds_start(&x_lmeds, &lmeds_scale)) {
    starts[n_starts++] = x_lmeds;
    scale_ = std::max(1.0, lmeds_scale);
  } else {
    scale_ = mad_scale;
  }
  activate_prior();
  if (have_prediction_) {
    // Position from the prediction; each clock from the median of the residuals it leaves.
    const Eigen::Vector3d dpos = predicted_pos_m_ - x_ls.head<3>();
    Vector x = x_ls;
    x.head<3>() = predicted_pos_m_;
    std::array<double, kMaxSatIndex> e;
    for (int j = 0; j < kMaxClocks; ++j) {
      int m = 0;
      for (const Candidate& c : cand_) {
        if (c.active() && c.clock == j) e[m++] = c.residual_m + c.los.dot(dpos);
      }
      if (m > 0) x(3 + j) += median_inplace(e.data(), m);
    }
    starts[n_starts++] = x;
  }
  double best_cost = std::numeric_limits<double>::infinity();
  Vector best_x = x_ls;
  double best_prior_robust = 1.0;
  bool found = false;
  std::array<Eigen::Vector3d, 3> minima_x;
  std::array<double, 3> minima_cost{};
  int n_minima = 0;
  for (int si = 0; si < n_starts; ++si) {
    x_ = starts[si];
    for (Candidate& c : cand_) c.robust = 1.0;
    prior_robust_ = 1.0;
    linearise(ctx);
    robust_reweight(scale_);
    if (!irls(ctx, iterations, status)) continue;
    double cost = robust_cost(scale_);
    if (have_prediction_ && !prior_active_ && !diag_.motion_prior_rejected) {
      // Sanity check against the previous fix moved by its Doppler velocity: among local minima
      // tens of metres apart (two satellite groups that each fit), prefer the one the vehicle can
      // have reached. Soft, so a wrong previous fix cannot lock the solution.
      // (Without a motion prior only; the prior's own term above replaces it.)
      const double d2 = (x_.head<3>() - predicted_pos_m_).squaredNorm();
      cost += 0.5 * d2 / (options_.prediction_sigma_m * options_.prediction_sigma_m);
    }
    minima_x[n_minima] = x_.head<3>();
    minima_cost[n_minima++] = cost;
    if (cost < best_cost) {
      best_cost = cost;
      best_x = x_;
      for (std::size_t i = 0; i < cand_.size(); ++i) best_robust_[i] = cand_[i].robust;
      best_prior_robust = prior_robust_;
      found = true;
    }
  }
  // Competing minima (other satellite subsets that also fit) are hypotheses the data cannot
  // rule out: the costs are negative log-likelihoods in units of the scale, so exp(-dcost)
  // weighs each, and the spread of the mixture about the chosen fix is added to its covariance.
  // Starts that converge to the same minimum add nothing.
  hypothesis_cov_m2_.setZero();
  if (found) {
    double wsum = 0.0;
    for (int i = 0; i < n_minima; ++i) wsum += std::exp(-(minima_cost[i] - best_cost));
    for (int i = 0; i < n_minima; ++i) {
      const Eigen::Vector3d d = minima_x[i] - best_x.head<3>();
      hypothesis_cov_m2_.noalias() +=
          std::exp(-(minima_cost[i] - best_cost)) / wsum * d * d.transpose();
    }
  }
  if (!found) {
    // Re-weighting broke the geometry from every start: fall back to the model weights, which
    // did converge, rather than lose the epoch.
    for (Candidate& c : cand_) c.robust = 1.0;
    prior_robust_ = 1.0;
    x_ = x_ls;
    return gauss_newton(ctx, iterations, status);
  }
  x_ = best_x;
  for (std::size_t i = 0; i < cand_.size(); ++i) cand_[i].robust = best_robust_[i];
  prior_robust_ = best_prior_robust;
  return gauss_newton(ctx, iterations, status);
}

bool WlsStage::robust_fde(const EpochContext& ctx, int* iterations, SolutionStatus* status) {
  // IRLS M-estimation, then FDE on what the robust fit still cannot explain. A negative residual
  // counts 1/ratio as much (one-sided outlier model, see negative_threshold_ratio).
  const auto severity = [this](double z) {
    return z < 0.0 ? -z / options_.negative_threshold_ratio : z;
  };
  int exclusions = 0;
  bool robust_ok =
      options_.robust_loss == RobustLoss::kNone || robust_solve(ctx, iterations, status);
  while (robust_ok) {
    if (!options_.fde || exclusions >= options_.fde_max_exclusions) break;
    const double mad_scale = standardise(options_.robust_loss == RobustLoss::kNone);
    const double s = options_.robust_loss != RobustLoss::kNone ? scale_ : mad_scale;
    int rows = 0, unknowns = 0;
    double stat = 0.0;
    Candidate* worst = nullptr;
    for (Candidate& c : cand_) {
      if (!c.active()) continue;
      ++rows;
      stat += (c.std_residual / s) * (c.std_residual / s);
      if (worst == nullptr || severity(c.std_residual) > severity(worst->std_residual)) {
        worst = &c;
      }
    }
    if (height_active_) {
      // The height pseudo-observation adds a redundancy (and its own misfit) to the global test.
      ++rows;
      stat += height_residual_m_ * height_residual_m_ / height_prior_var_m2_;
    }
    unknowns = 3;
    for (bool u : clock_used_) unknowns += u ? 1 : 0;
    const int dof = rows - unknowns;
    // Excluding one more must leave a redundancy of at least 1, so the fix stays checkable.
    if (dof < 2 || worst == nullptr) break;
    if (stat <= chi2_quantile(dof)) break;
    if (severity(worst->std_residual) / s < options_.fde_local_threshold) break;
    const Vector x_before = x_;
    std::array<double, kMaxSatIndex>& robust_before = best_robust_;
    for (std::size_t i = 0; i < cand_.size(); ++i) robust_before[i] = cand_[i].robust;
    const double prior_robust_before = prior_robust_;
    worst->excluded = true;
    ++exclusions;
    // Refine locally from the robust fix: the excluded satellite already carried little weight,
    // and a fresh multi-start here would let a chain of exclusions walk into another minimum.
    const bool refined = options_.robust_loss != RobustLoss::kNone
                             ? irls(ctx, iterations, status)
                             : gauss_newton(ctx, iterations, status);
    if (!refined) {
      // The exclusion broke the geometry: undo it and keep the robust solution.
      worst->excluded = false;
      --exclusions;
      x_ = x_before;
      for (std::size_t i = 0; i < cand_.size(); ++i) cand_[i].robust = robust_before[i];
      prior_robust_ = prior_robust_before;
      gauss_newton(ctx, iterations, status);
      break;
    }
  }
  return robust_ok && *status == SolutionStatus::kOk;
}

void WlsStage::solve(const EpochContext& ctx, PositionSolution* out) {
  out->sats.clear();
  out->status = SolutionStatus::kNoObservations;
  out->has_velocity = false;
  out->n_used = 0;
  out->n_aiding_rows = 0;
  out->iterations = 0;
  out->iono_source = IonoSource::kOff;
  out->chi2 = 0.0;
  out->clock_bias_m.fill(kNan);
  out->quality = NavQuality::kNone;
  out->reason.clear();
  out->rtk = RtkDetails{};
  cand_.clear();
  diag_ = WlsDiagnostics{};
  height_active_ = false;
  prior_available_ = false;
  prior_active_ = false;
  prior_lambda_ = 0.0;
  prior_robust_ = 1.0;
  hypothesis_cov_m2_.setZero();
  iono_valid_ = false;
  iono_source_ = IonoSource::kOff;
  lin_valid_ = false;
  if (ctx.rover == nullptr || ctx.ephemerides == nullptr) return;
  const ObsEpoch& epoch = *ctx.rover;
  ctx_t_ = epoch.t;
  predict_height(epoch.t);
  height_prior_var_m2_ = height_track_var_m2_;
  out->t = epoch.t;
  if (epoch.sats.empty()) return;
  if (out->sats.capacity() < kMaxSatIndex) out->sats.reserve(kMaxSatIndex);
  const EphemerisStore& eph = *ctx.ephemerides;
  const SppAiding* aiding = ctx.aiding;
  ctx_aided_ = aiding != nullptr;

  for (const SatObs& so : epoch.sats) {
    if (out->sats.size() >= static_cast<std::size_t>(kMaxSatIndex)) break;
    SatReport rep;
    rep.sat = so.sat;
    label_from_aiding(aiding, &rep);
    rep.residual_m = kNan;
    rep.el_rad = kNan;
    rep.az_rad = kNan;
    const SignalObs* sig = primary_signal(so);
    if (sig != nullptr) rep.cn0_dbhz = sig->cn0_dbhz;
    const int report_index = static_cast<int>(out->sats.size());
    if (receiver_clock_index(so.sat.sys) < 0 || !system_enabled(options_, so.sat.sys)) {
      rep.reason = SatReason::kSystemDisabled;
      out->sats.push_back(rep);
      continue;
    }
    if (sig == nullptr) {
      // Also when the primary band is absent altogether: there is nothing to range with.
      rep.reason = SatReason::kNoPseudorange;
      out->sats.push_back(rep);
      continue;
    }
    SatAtTransmit at;
    rep.reason = satellite_at_transmit(eph, so.sat, *sig, epoch.t, &at);
    if (rep.reason != SatReason::kUsed) {
      out->sats.push_back(rep);
      continue;
    }
    if (options_.cn0_mask_dbhz > 0.0 && sig->cn0_dbhz > 0.0 &&
        sig->cn0_dbhz < options_.cn0_mask_dbhz) {
      rep.reason = SatReason::kLowCn0;
      out->sats.push_back(rep);
      continue;
    }
    Candidate c;
    c.report_index = report_index;
    c.sat = so.sat;
    c.clock = receiver_clock_index(so.sat.sys);
    c.pr_m = sig->pseudorange_m;
    c.doppler_hz = sig->doppler_hz;
    c.cn0_dbhz = sig->cn0_dbhz;
    c.var_terms = pseudorange_variance_terms(options_.weighting, c.cn0_dbhz);
    c.st = at.st;
    c.freq_hz = at.freq_hz;
    c.tgd_m = at.tgd_m;
    if (aiding != nullptr) {
      const int idx = so.sat.index();
      if (aiding->weight_scale.size() > static_cast<std::size_t>(idx)) {
        const double s = aiding->weight_scale[idx];
        if (!(s > 0.0)) {
          rep.reason = SatReason::kNlosExcluded;
          out->sats.push_back(rep);
          continue;
        }
        c.aiding_scale = std::min(s, 1.0);
      }
      if (aiding->pseudorange_correction_m.size() > static_cast<std::size_t>(idx)) {
        const double corr = aiding->pseudorange_correction_m[idx];
        if (std::isfinite(corr)) c.pr_m -= corr;
      }
    }
    out->sats.push_back(rep);
    cand_.push_back(c);
  }

  // Linearisation point: the previous fix propagated with its velocity, else the previous fix,
  // else the configured initial position, else the Earth's centre (Gauss-Newton converges from
  // there for GNSS geometry, it only costs a few iterations).
  x_.setZero();
  have_prediction_ = false;
  if (have_prev_ && std::fabs(epoch.t - prev_t_) <= options_.max_prediction_age_s) {
    const double dt = epoch.t - prev_t_;
    x_.head<3>() = prev_pos_m_ +
                   (prev_has_vel_ ? Eigen::Vector3d(prev_vel_m_s_ * dt) : Eigen::Vector3d::Zero());
    have_prediction_ = prev_has_vel_;
    predicted_pos_m_ = x_.head<3>();
    for (int j = 0; j < kMaxClocks; ++j) x_(3 + j) = prev_clock_m_[j];
  } else {
    x_.head<3>() = initial_pos_m_;
  }

  int iterations = 0;
  SolutionStatus status = SolutionStatus::kTooFewSignals;
  if (cand_.empty() || !gauss_newton(ctx, &iterations, &status)) {
    // From a poor prediction, a retry from the Earth's centre can still converge.
    if (!cand_.empty() && status == SolutionStatus::kNotConverged) {
      x_.setZero();
      for (Candidate& c : cand_) c.robust = 1.0;
      gauss_newton(ctx, &iterations, &status);
    }
    if (status != SolutionStatus::kOk) {
      out->status = status;
      out->iterations = iterations;
      for (const Candidate& c : cand_) {
        SatReport& rep = out->sats[c.report_index];
        rep.reason = c.masked ? SatReason::kLowElevation : SatReason::kUsed;
        rep.used = false;
      }
      // A failed epoch has no fix to report as used: reasons stay, nothing is marked used.
      return;
    }
  }

  // Robust fit with the motion prior; when the data-only fix contradicts the prior, the prior
  // (not the data) is taken as wrong: drop it and solve again from the least-squares fix.
  const Vector x_ls = x_;
  predict_motion(epoch.t);
  robust_fde(ctx, &iterations, &status);
  if (status == SolutionStatus::kOk && prior_active_ && !prior_consistent()) {
    diag_.motion_prior_rejected = true;
    prior_active_ = false;
    prior_robust_ = 1.0;
    for (Candidate& c : cand_) {
      c.robust = 1.0;
      c.excluded = false;
    }
    x_ = x_ls;
    if (gauss_newton(ctx, &iterations, &status)) robust_fde(ctx, &iterations, &status);
  }
  if (status != SolutionStatus::kOk) {
    out->status = status;
    out->iterations = iterations;
    return;
  }
  fill_solution(ctx, iterations, out);
}

Eigen::Matrix3d WlsStage::undetected_bias_cov() {
  // Accepted satellites may still carry an NLOS delay the robust loss could not see: one whose
  // standardised residual stays below the threshold, i.e. up to k s sigma_i / sqrt(1 - h_i)
  // (large where the redundancy is low). The epoch's own flagged fraction (down-weighted or
  // excluded among the tested satellites) estimates how likely each accepted one is to be
  // such a case; each moves the fix by its gain column times that bias. A clean epoch adds
  // nothing; a low-redundancy epoch in a reflective street adds the most.
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  int tested = 0, flagged = 0;
  for (const Candidate& c : cand_) {
    if (c.masked) continue;
    ++tested;
    if (c.excluded || c.robust < kDownweightedFactor) ++flagged;
  }
  diag_.flagged_fraction = tested > 0 ? static_cast<double>(flagged) / tested : 0.0;
  if (flagged == 0) return cov;
  const double q = diag_.flagged_fraction;
  for (const Candidate& c : cand_) {
    if (!c.active() || c.robust < kDownweightedFactor) continue;
    const double redundancy = 1.0 - c.leverage;
    if (redundancy < kMinRedundancy) continue;
    const double bias_m =
        options_.robust_threshold * scale_ * std::sqrt(c.var_m2 / c.aiding_scale / redundancy);
    Vector h = Vector::Zero();
    h.head<3>() = -c.los;
    h(3 + c.clock) = 1.0;
    const Eigen::Vector3d gain = (n_inv_ * h).head<3>() * c.weight();
    cov.noalias() += q * bias_m * bias_m * gain * gain.transpose();
  }
  return cov;
}

void WlsStage::fill_solution(const EpochContext& ctx, int iterations, PositionSolution* out) {
  standardise(/*with_scale=*/false);
  compute_az_el();
  const Eigen::Vector3d pos = x_.head<3>();
  double chi2 = 0.0;
  int rows = 0;
  int aiding_rows = 0;
  BlockNormal g;  // unweighted normal matrix for DOPs
  for (const Candidate& c : cand_) {
    SatReport& rep = out->sats[c.report_index];
    rep.el_rad = c.el_rad;
    rep.az_rad = c.az_rad;
    rep.residual_m = c.residual_m;
    if (c.masked) {
      rep.reason = SatReason::kLowElevation;
      continue;
    }
    if (c.excluded) {
      rep.reason = SatReason::kExcludedFde;
      continue;
    }
    rep.used = true;
    rep.weight = c.weight();
    rep.reason = c.robust < kDownweightedFactor ? SatReason::kDownweighted : SatReason::kUsed;
    chi2 += c.weight() * c.residual_m * c.residual_m;
    const double lx = c.los.x(), ly = c.los.y(), lz = c.los.z();
    g.pp[0] += lx * lx;
    g.pp[1] += lx * ly;
    g.pp[2] += lx * lz;
    g.pp[4] += ly * ly;
    g.pp[5] += ly * lz;
    g.pp[8] += lz * lz;
    g.pc[c.clock][0] -= lx;
    g.pc[c.clock][1] -= ly;
    g.pc[c.clock][2] -= lz;
    g.cc[c.clock] += 1.0;
    g.used[c.clock] = true;
    ++rows;
  }
  if (height_active_) {
    // The pseudo-observation is a row of the fit: it counts in chi2 and in the redundancy.
    chi2 += height_residual_m_ * height_residual_m_ / height_prior_var_m2_;
    ++rows;
    ++aiding_rows;
    diag_.height_aided = true;
    diag_.height_prior_m = height_track_m_;
    diag_.height_prior_sigma_m = std::sqrt(height_prior_var_m2_);
  }
  g.pp[3] = g.pp[1];
  g.pp[6] = g.pp[2];
  g.pp[7] = g.pp[5];
  int unknowns = 3;
  for (int j = 0; j < kMaxClocks; ++j) unknowns += clock_used_[j] ? 1 : 0;
  const int dof = rows - unknowns;
  // A-posteriori variance factor: an epoch noisier than the model widens its covariance; a
  // quieter one does not shrink it (with 1-3 redundancies the factor itself is very uncertain).
  const double vf = dof > 0 ? std::max(1.0, chi2 / dof) : 1.0;
  diag_.variance_factor = vf;
  diag_.robust_scale = scale_;
  diag_.hypothesis_sigma_m = std::sqrt(hypothesis_cov_m2_.trace());
  out->status = SolutionStatus::kOk;
  out->quality = ctx_aided_ ? NavQuality::kSingleAided : NavQuality::kSingle;
  out->ecef_m = pos;
  out->cov_ecef_m2 = n_inv_.topLeftCorner<3, 3>() * vf;
  if (prior_active_) {
    // The fix is x = J^-1 (N x_data + W x_pred) with J = N + W. Its errors and the prediction's
    // share NLOS biases of unknown correlation, so the covariance is the bound that holds for
    // any correlation: (1 + g) X + (1 + 1/g) Y, X = J^-1 N (vf N^-1) N J^-1 the data's share
    // (inflated by the variance factor), Y = J^-1 W P_pred W J^-1 the prediction's, and g
    // minimising the trace (g = 1 gives the covariance-intersection value 2 J^-1 for vf = 1).
    // J^-1 is n_inv_: the final Gauss-Newton solve had the data, the height row and the prior.
    const Eigen::Matrix2d w = prior_lambda_ * prior_robust_ * prior_info_;
    {
      const Matrix& j_inv = n_inv_;
      const Eigen::Matrix<double, 3, 2> jp = j_inv.topLeftCorner<3, 3>() * prior_rows_.transpose();
      const Eigen::Matrix3d y = jp * (w * prior_cov_m2_ * w) * jp.transpose();
      // j_inv n_d j_inv = j_inv - j_inv W j_inv (W embedded in the position block).
      const Eigen::Matrix3d x = (j_inv.topLeftCorner<3, 3>() - jp * w * jp.transpose()) * vf;
      const double tx = x.trace(), ty = y.trace();
      const double g = tx > 0.0 && ty > 0.0 ? std::sqrt(ty / tx) : 1.0;
      out->cov_ecef_m2 = (1.0 + g) * x + (1.0 + 1.0 / g) * y;
    }
    diag_.motion_prior_used = true;
  }
  if (options_.honest_covariance) {
    out->cov_ecef_m2 += hypothesis_cov_m2_;
  }
  // What the next epoch's prediction inherits. Undetected NLOS biases persist across epochs
  // (same satellites, same street), so they are common to the prediction and the next data:
  // they cancel in the innovation and enter the next fix's error once, through its own term.
  // The chain therefore carries the covariance without them.
  chain_cov_ecef_m2_ = out->cov_ecef_m2;
  if (options_.honest_covariance) {
    out->cov_ecef_m2 += undetected_bias_cov();
  }
  const Eigen::Vector3d llh = geo::ecef_to_llh(pos);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  out->cov_enu_m2 = r * out->cov_ecef_m2 * r.transpose();
  // Satellites, not rows: the height row is no satellite (one pseudorange per candidate).
  out->n_used = rows - aiding_rows;
  out->n_aiding_rows = aiding_rows;
  out->iterations = iterations;
  out->iono_source = iono_source_;
  out->chi2 = chi2;
  // Clock of the GPS group dates the fix; otherwise the first constellation present.
  static constexpr std::array<Constellation, kMaxClocks> kClockSys = {
      Constellation::kGps, Constellation::kGlonass, Constellation::kGalileo,
      Constellation::kBeidou};
  double ref_clock_m = kNan;
  for (int j = 0; j < kMaxClocks; ++j) {
    if (!clock_used_[j]) continue;
    out->clock_bias_m[static_cast<int>(kClockSys[j])] = x_(3 + j);
    if (j == 0) out->clock_bias_m[static_cast<int>(Constellation::kQzss)] = x_(3);
    if (std::isnan(ref_clock_m)) ref_clock_m = x_(3 + j);
  }
  out->t = ctx.rover->t.plus_s(-ref_clock_m / kSpeedOfLight_m_s);

  Matrix q;
  // Geometry the weighted fix could invert is invertible unweighted too; NaN DOPs otherwise.
  if (!solve_block(g, nullptr, &q, 0.0)) q.setConstant(kNan);
  const Eigen::Matrix3d q_enu = r * q.topLeftCorner<3, 3>() * r.transpose();
  double clock_trace = 0.0;
  for (int j = 0; j < kMaxClocks; ++j) {
    if (clock_used_[j]) clock_trace += q(3 + j, 3 + j);
  }
  out->pdop = std::sqrt(q_enu.trace());
  out->hdop = std::sqrt(q_enu(0, 0) + q_enu(1, 1));
  out->vdop = std::sqrt(q_enu(2, 2));
  out->gdop = std::sqrt(q_enu.trace() + clock_trace);

  update_height(llh, vf);
  if (options_.doppler_velocity) solve_velocity(out);

  have_prev_ = true;
  prev_t_ = ctx.rover->t;
  prev_pos_m_ = pos;
  prev_has_vel_ = out->has_velocity;
  prev_vel_m_s_ = out->has_velocity ? out->vel_ecef_m_s : Eigen::Vector3d::Zero();
  prev_vel_up_var_m2_s2_ =
      out->has_velocity ? (r * out->vel_cov_ecef_m2_s2 * r.transpose())(2, 2) : 0.0;
  prev_has_cov_ = chain_cov_ecef_m2_.allFinite();
  prev_cov_ecef_m2_ = chain_cov_ecef_m2_;
  prev_vel_cov_ecef_m2_s2_ = out->has_velocity ? out->vel_cov_ecef_m2_s2 : Eigen::Matrix3d::Zero();
  for (int j = 0; j < kMaxClocks; ++j) prev_clock_m_[j] = clock_used_[j] ? x_(3 + j) : 0.0;
}

bool WlsStage::doppler_row(const Candidate& c, Eigen::Vector4d* h, double* y) const {
  if (!c.active() || !std::isfinite(c.doppler_hz) || c.doppler_hz == 0.0) return false;
  const Eigen::Vector3d pos = x_.head<3>();
  const Eigen::Vector3d& vs = c.st.vel_m_s;
  const Eigen::Vector3d& rs = c.st.pos_m;
  // Range rate with the Earth-rotation term (RTKLIB resdop), linear in receiver velocity:
  // rate = e.(vs - vr) + omega/c (vs_y x_r + y_s vr_x - vs_x y_r - x_s vr_y).
  const double rate0 =
      c.los.dot(vs) + kOmegaEarth_rad_s / kSpeedOfLight_m_s * (vs.y() * pos.x() - vs.x() * pos.y());
  h->head<3>() =
      -c.los + kOmegaEarth_rad_s / kSpeedOfLight_m_s * Eigen::Vector3d(rs.y(), -rs.x(), 0.0);
  (*h)(3) = 1.0;
  const double obs_m_s = -kSpeedOfLight_m_s / c.freq_hz * c.doppler_hz;
  *y = obs_m_s - (rate0 - kSpeedOfLight_m_s * c.st.clock_drift_s_s);
  return true;
}

void WlsStage::solve_velocity(PositionSolution* out) {
  // Range-rate WLS (velocity + one clock drift: all constellations share the oscillator), with
  // the satellites the position kept and the same robust loss on standardised residuals. The
  // model is linear in (v, drift): one solve per re-weighting.
  const double sigma_scale =
      options_.doppler_zenith_sigma_m_s / options_.weighting.cn0_zenith_sigma_m;
  const double var_scale = sigma_scale * sigma_scale;
  // The rows do not change between re-weightings: built once (doppler_row per candidate).
  std::array<Eigen::Vector4d, kMaxSatIndex> hs;
  std::array<double, kMaxSatIndex> ys;
  std::array<double, kMaxSatIndex> vars;
  std::array<double, kMaxSatIndex> robust;
  std::array<double, kMaxSatIndex> abs_u;
  int n_dop = 0;
  for (const Candidate& c : cand_) {
    if (!doppler_row(c, &hs[n_dop], &ys[n_dop])) continue;
    vars[n_dop] = c.var_m2 * var_scale;
    robust[n_dop] = 1.0;
    ++n_dop;
  }
  if (n_dop < 5) return;  // 4 unknowns plus one redundancy to check them
  Eigen::Vector4d v = Eigen::Vector4d::Zero();
  Eigen::Matrix4d n_inv = Eigen::Matrix4d::Zero();
  double vf = 1.0;
  for (int outer = 0; outer < options_.robust_max_iterations; ++outer) {
    Eigen::Matrix4d n = Eigen::Matrix4d::Zero();
    Eigen::Vector4d b = Eigen::Vector4d::Zero();
    for (int i = 0; i < n_dop; ++i) {
      const Eigen::Vector4d& h = hs[i];
      const double w = robust[i] / vars[i];
      n.noalias() += w * h * h.transpose();
      b += w * h * ys[i];
    }
    if (!invert_spd4(n, &n_inv, kMinRcond)) return;
    v = n_inv * b;
    double chi2 = 0.0;
    for (int i = 0; i < n_dop; ++i) {
      const Eigen::Vector4d& h = hs[i];
      const double var = vars[i];
      const double r = ys[i] - h.dot(v);
      chi2 += robust[i] / var * r * r;
      const double redundancy = 1.0 - robust[i] / var * h.dot(n_inv * h);
      abs_u[i] = redundancy > kMinRedundancy ? std::fabs(r) / std::sqrt(var * redundancy) : 0.0;
    }
    const int m = n_dop;
    vf = std::max(1.0, chi2 / std::max(1, m - 4));
    if (options_.robust_loss == RobustLoss::kNone) break;
    std::array<double, kMaxSatIndex> sorted;
    std::copy(abs_u.begin(), abs_u.begin() + n_dop, sorted.begin());
    const double s = std::max(1.0, kMadToSigma * median_inplace(sorted.data(), n_dop));
    double max_change = 0.0;
    for (int i = 0; i < n_dop; ++i) {
      const double f = std::max(
          1e-6, robust_factor(options_.robust_loss, abs_u[i] / s, options_.robust_threshold));
      max_change = std::max(max_change, std::fabs(f - robust[i]));
      robust[i] = f;
    }
    if (max_change < 1e-3) break;
  }
  if (!v.allFinite()) return;
  out->has_velocity = true;
  out->vel_ecef_m_s = v.head<3>();
  out->clock_drift_m_s = v(3);
  out->vel_cov_ecef_m2_s2 = n_inv.topLeftCorner<3, 3>() * vf;
}

}  // namespace canyon
