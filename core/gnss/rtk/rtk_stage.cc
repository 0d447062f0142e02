// RTK stage: single/double differences, float EKF, LAMBDA with partial AR and fix validation.
#include "core/gnss/rtk/rtk_stage.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/rtk/kernels.h"

namespace canyon::rtk {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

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

}  // namespace

SdFrontEndOptions sd_front_end_options(const RtkOptions& o) {
  SdFrontEndOptions f;
  f.use_gps = o.use_gps;
  f.use_galileo = o.use_galileo;
  f.use_beidou = o.use_beidou;
  f.use_qzss = o.use_qzss;
  f.frequencies = o.frequencies;
  f.elevation_mask_rad = o.elevation_mask_rad;
  f.code_weighting = o.code_weighting;
  f.phase_sigma_a_m = o.phase_sigma_a_m;
  f.phase_sigma_b_m = o.phase_sigma_b_m;
  f.ar_elevation_mask_rad = o.ar_elevation_mask_rad;
  f.reference_min_lock_epochs = o.reference_min_lock_epochs;
  f.slip = o.slip;
  f.excluded_sats = o.excluded_sats;
  return f;
}

bool RtkOptions::is_valid(std::string* error) const {
  if (!use_gps && !use_galileo && !use_beidou && !use_qzss) {
    if (error != nullptr) *error = "use_*: no constellation enabled";
    return false;
  }
  if (!code_weighting.is_valid(error)) {
    if (error != nullptr) *error = "code_weighting." + *error;
    return false;
  }
  if (!spp.is_valid(error)) {
    if (error != nullptr) *error = "spp." + *error;
    return false;
  }
  return check_range("frequencies", frequencies, 1, kMaxFrequencies, "", error) &&
         check_range("elevation_mask_rad", elevation_mask_rad, 0.0, 1.4, "rad", error) &&
         check_range("phase_sigma_a_m", phase_sigma_a_m, 1e-5, 0.1, "m", error) &&
         check_range("phase_sigma_b_m", phase_sigma_b_m, 0.0, 0.1, "m", error) &&
         check_range("accel_sigma_m_s2", accel_sigma_m_s2, 1e-4, 100.0, "m/s^2", error) &&
         check_range("init_position_sigma_m", init_position_sigma_m, 0.1, 1e4, "m", error) &&
         check_range("init_velocity_sigma_m_s", init_velocity_sigma_m_s, 0.01, 1e3, "m/s", error) &&
         check_range("ambiguity_init_sigma_cycles", ambiguity_init_sigma_cycles, 1.0, 1e4, "cycles",
                     error) &&
         check_range("ambiguity_walk_cycles_sqrt_s", ambiguity_walk_cycles_sqrt_s, 0.0, 1.0,
                     "cycles/sqrt(s)", error) &&
         check_range("innovation_gate_sigma", innovation_gate_sigma, 2.0, 100.0, "sigma", error) &&
         check_range("max_single_gdop", max_single_gdop, 1.0, 1e6, "", error) &&
         check_range("velocity_gate_sigma", velocity_gate_sigma, 2.0, 1000.0, "sigma", error) &&
         check_range("ratio_threshold", ratio_threshold, 1.0, 100.0, "", error) &&
         check_range("min_success_rate", min_success_rate, 0.0, 1.0, "", error) &&
         check_range("min_fix_ambiguities", min_fix_ambiguities, 1, kMaxAmbiguities, "", error) &&
         check_range("max_partial_drops", max_partial_drops, 0, 64, "", error) &&
         check_range("ar_elevation_mask_rad", ar_elevation_mask_rad, 0.0, 1.4, "rad", error) &&
         check_range("min_sats", min_sats, 1, 64, "", error) &&
         check_range("hold_sigma_cycles", hold_sigma_cycles, 1e-4, 1.0, "cycles", error) &&
         check_range("wrong_fix_false_alarm", wrong_fix_false_alarm, 1e-12, 0.5, "", error) &&
         check_range("code_variance_time_constant_s", code_variance_time_constant_s, 0.0, 3600.0,
                     "s", error) &&
         check_range("max_base_age_s", max_base_age_s, 0.0, 3600.0, "s", error) &&
         check_range("max_gap_s", max_gap_s, 0.0, 86400.0, "s", error) &&
         check_range("reference_min_lock_epochs", reference_min_lock_epochs, 0, 1000, "epochs",
                     error);
}

RtkStage::RtkStage(const RtkOptions& options, const MotionHoldOptions& prediction)
    : SnapshotStage(prediction),
      options_(options),
      wls_(options.spp),
      front_(sd_front_end_options(options)),
      code_variance_(options.code_variance_time_constant_s),
      x_(Eigen::VectorXd::Zero(kMaxStates)),
      x0_(Eigen::VectorXd::Zero(kMaxStates)),
      p_(Eigen::MatrixXd::Zero(kMaxStates, kMaxStates)),
      hp_(kMaxRows, kMaxStates),
      s_(kMaxRows, kMaxRows),
      prow_(kMaxStates, 5),
      v_(kMaxRows),
      y_(kMaxRows),
      a_sel_(kMaxAmbiguities),
      b_(kMaxAmbiguities),
      qa_(kMaxAmbiguities, kMaxAmbiguities),
      qxa_(3, kMaxAmbiguities),
      cand_(kMaxAmbiguities, 2),
      g_(kMaxAmbiguities, 4),
      x_saved_(Eigen::VectorXd::Zero(kMaxStates)),
      p_saved_(Eigen::MatrixXd::Zero(kMaxStates, kMaxStates)),
      hdop_h_(Eigen::MatrixXd::Zero(kMaxSatIndex + kMaxLandmarks, kHdopColumns)) {
  dd_.resize(kMaxRows);
  spp_.sats.reserve(kMaxSatIndex);
  reset();
}

void RtkStage::reset_solver() {
  wls_.reset();
  front_.reset();
  sd_ = front_.single_differences();
  geo_ = front_.geometry();
  initialised_ = false;
  n_states_ = 6;
  for (auto& a : amb_state_) a.fill(-1);
  code_variance_.reset();
  info_ = {};
}

double RtkStage::chi2_quantile(int dof) const {
  if (dof <= 0) return 0.0;
  if (dof < static_cast<int>(chi2_cache_.size()) && chi2_cache_[dof] > 0.0) return chi2_cache_[dof];
  // Wilson-Hilferty (chi2_upper_quantile): within 1 % of the exact quantile for dof >= 3 at these
  // tails, which is far inside the uncertainty of the phase noise model the test is built on.
  const double q = chi2_upper_quantile(dof, options_.wrong_fix_false_alarm);
  if (dof < static_cast<int>(chi2_cache_.size())) chi2_cache_[dof] = q;
  return q;
}

void RtkStage::initialise(const PositionSolution& spp) {
  n_states_ = 6;
  code_variance_.reset();
  // Every ambiguity state starts again: so does every signal's lock.
  front_.forget_locks();
  for (auto& a : amb_state_) a.fill(-1);
  x_.setZero();
  p_.setZero();
  x_.head<3>() = spp.ecef_m;
  if (spp.has_velocity) x_.segment<3>(3) = spp.vel_ecef_m_s;
  const double sp = options_.init_position_sigma_m, sv = options_.init_velocity_sigma_m_s;
  for (int i = 0; i < 3; ++i) {
    p_(i, i) = sp * sp;
    p_(3 + i, 3 + i) = sv * sv;
  }
  initialised_ = true;
}

void RtkStage::predict(double dt, const OdometryInput* odometry) {
  const int n = n_states_;
  const double q = options_.accel_sigma_m_s2 * options_.accel_sigma_m_s2;
  const double w = options_.ambiguity_walk_cycles_sqrt_s;
  if (odometry != nullptr) {
    // x_pos' = x_pos + d (F = I: the velocity does not move the position), P_pos += cov(d); the
    // velocity goes on as a random walk of the same white acceleration.
    x_.head<3>() += odometry->displacement_ecef_m;
    p_.topLeftCorner<3, 3>() += odometry->cov_ecef_m2;
    for (int i = 0; i < 3; ++i) p_(3 + i, 3 + i) += q * dt;
    for (int k = 6; k < n; ++k) p_(k, k) += w * w * dt;
    return;
  }
  // x' = F x with F = [I dt I; 0 I] on (pos, vel): P' = F P F^T, written out so that only the
  // position/velocity rows and columns are touched.
  x_.head<3>() += dt * x_.segment<3>(3);
  p_.block(0, 0, 3, n) += dt * p_.block(3, 0, 3, n);
  p_.block(0, 0, n, 3) += dt * p_.block(0, 3, n, 3);
  for (int i = 0; i < 3; ++i) {
    p_(i, i) += q * dt * dt * dt / 3.0;
    p_(i, 3 + i) += q * dt * dt / 2.0;
    p_(3 + i, i) += q * dt * dt / 2.0;
    p_(3 + i, 3 + i) += q * dt;
  }
  for (int k = 6; k < n; ++k) p_(k, k) += w * w * dt;
}

int RtkStage::add_ambiguity(int sat_index, int slot) {
  if (n_states_ >= kMaxStates) return -1;
  const int k = n_states_++;
  amb_state_[sat_index][slot] = k;
  amb_info_[k - 6] = {sat_index, slot, GnssTime{}};
  return k;
}

void RtkStage::reset_ambiguity(int k, double value_cycles) {
  const int n = n_states_;
  x_(k) = value_cycles;
  p_.row(k).head(n).setZero();
  p_.col(k).head(n).setZero();
  const double s = options_.ambiguity_init_sigma_cycles;
  p_(k, k) = s * s;
}

void RtkStage::remove_ambiguity(int k) {
  // Move the last state into slot k (rows, columns and bookkeeping).
  const int last = n_states_ - 1;
  const AmbInfo gone = amb_info_[k - 6];
  amb_state_[gone.sat_index][gone.slot] = -1;
  if (k != last) {
    const int n = n_states_;
    x_(k) = x_(last);
    p_.row(k).head(n) = p_.row(last).head(n);
    p_.col(k).head(n) = p_.col(last).head(n);
    p_(k, k) = p_(last, last);
    amb_info_[k - 6] = amb_info_[last - 6];
    amb_state_[amb_info_[k - 6].sat_index][amb_info_[k - 6].slot] = k;
  }
  --n_states_;
}

void RtkStage::drop_stale_ambiguities(GnssTime t) {
  for (int k = n_states_ - 1; k >= 6; --k) {
    if (t - amb_info_[k - 6].last_seen > options_.slip.max_gap_s) remove_ambiguity(k);
  }
}

bool RtkStage::update(const PositionSolution& spp, const Eigen::Vector3d& lin_pos) {
  const int n = n_states_;
  refs_ = select_references(sd_);
  n_dd_ =
      form_double_differences(sd_, refs_, std::span<DoubleDifference>(dd_.data(), kMaxRows - 3));
  // Rows: the DDs (phase rows first, then code, as form_double_differences orders them).
  const Eigen::Vector3d dx = x_.head<3>() - lin_pos;
  int rows = 0;
  for (int pass = 0; pass < 2; ++pass) {
    rows = 0;
    info_.n_phase_dd = info_.n_code_dd = 0;
    for (int j = 0; j < n_dd_; ++j) {
      const DoubleDifference& d = dd_[j];
      const SingleDifference& si = sd_[d.sat];
      const SingleDifference& sr = sd_[d.ref];
      if (d.phase && (si.amb_state < 0 || sr.amb_state < 0)) continue;
      DdRow& row = rows_[rows];
      row.dd = j;
      for (int c = 0; c < 3; ++c) row.a[c] = sr.los[c] - si.los[c];
      double pred = d.model_m + (row.a[0] * dx(0) + row.a[1] * dx(1) + row.a[2] * dx(2));
      row.ci = row.cr = -1;
      row.li = row.lr = 0.0;
      if (d.phase) {
        row.ci = si.amb_state;
        row.cr = sr.amb_state;
        row.li = si.wavelength_m;
        row.lr = -sr.wavelength_m;
        pred += si.wavelength_m * x_(si.amb_state) - sr.wavelength_m * x_(sr.amb_state);
      }
      // R: within a block of one (kind, group, slot) every pair shares the reference's variance.
      row.var_ref = d.phase ? sr.var_phase_m2 : sr.var_code_m2;
      row.var = d.phase ? si.var_phase_m2 : si.var_code_m2;
      v_(rows) = d.observed_m - pred;
      ++rows;
    }
    if (pass == 1) break;
    // Innovation gate on the diagonal of S: phase outliers reset their ambiguity (a slip the
    // detectors missed) and the rows are rebuilt; code outliers are dropped.
    bool changed = false;
    // Phase rows failing per reference SD: when most of a block fails, the reference's own
    // ambiguity is the stale one (a re-lock the detectors could not see), and resetting only
    // the others would leave its error in every row of the block.
    std::array<int, kMaxAmbiguities> ref_fail{}, ref_rows{};
    for (int a = 0; a < rows; ++a) {
      const DdRow& row = rows_[a];
      // S(a, a) = h_a P h_a^T + R(a, a) from the row's (at most 5) non-zeros.
      const std::array<int, 5> col{0, 1, 2, row.ci, row.cr};
      const std::array<double, 5> h{row.a[0], row.a[1], row.a[2], row.li, row.lr};
      const int count = row.ci >= 0 ? 5 : 3;
      double s = row.var_ref + row.var;
      for (int k = 0; k < count; ++k) {
        for (int l = 0; l < count; ++l) s += h[k] * h[l] * p_(col[k], col[l]);
      }
      const double z = std::fabs(v_(a)) / std::sqrt(s);
      const DoubleDifference& d = dd_[row.dd];
      if (d.phase) ++ref_rows[d.ref];
      if (z <= options_.innovation_gate_sigma) continue;
      if (d.phase) ++ref_fail[d.ref];
      ++info_.n_outliers;
      if (d.phase) {
        SingleDifference& si = sd_[d.sat];
        reset_ambiguity(si.amb_state, (si.phase_m - si.code_m) / si.wavelength_m);
        front_.restart(si.sat, si.slot);
        si.fixable = false;
        ++info_.n_slips;
      } else {
        sd_[d.sat].code_ok = false;
      }
      changed = true;
    }
    for (int k = 0; k < static_cast<int>(sd_.size()); ++k) {
      SingleDifference& sr = sd_[k];
      if (ref_rows[k] >= 2 && 2 * ref_fail[k] > ref_rows[k] && sr.amb_state >= 0) {
        reset_ambiguity(sr.amb_state, (sr.phase_m - sr.code_m) / sr.wavelength_m);
        front_.restart(sr.sat, sr.slot);
        sr.fixable = false;
        ++info_.n_slips;
      }
    }
    if (!changed) break;
    n_dd_ =
        form_double_differences(sd_, refs_, std::span<DoubleDifference>(dd_.data(), kMaxRows - 3));
  }
  for (int a = 0; a < rows; ++a) {
    if (dd_[rows_[a].dd].phase) {
      ++info_.n_phase_dd;
    } else {
      ++info_.n_code_dd;
    }
  }
  if (rows == 0) return false;
  // The Doppler velocity is gated as a whole (Mahalanobis distance of its innovation <=
  // velocity_gate_sigma): NLOS Doppler (the reflected path's rate, up to twice the vehicle
  // speed) can leave the WLS velocity far off with a small covariance, and through the
  // position-velocity correlation an accepted outlier would move the position as well.
  bool velocity_ok = spp.has_velocity && spp.vel_cov_ecef_m2_s2.allFinite() &&
                     spp.vel_cov_ecef_m2_s2.trace() > 0.0;
  if (velocity_ok) {
    const Eigen::Vector3d dv = spp.vel_ecef_m_s - x_.segment<3>(3);
    const Eigen::Matrix3d sv = p_.block<3, 3>(3, 3) + spp.vel_cov_ecef_m2_s2;
    const Eigen::LLT<Eigen::Matrix3d> sv_llt(sv);
    const double gate = options_.velocity_gate_sigma;
    if (sv_llt.info() != Eigen::Success || sv_llt.matrixL().solve(dv).squaredNorm() > gate * gate) {
      velocity_ok = false;
      ++info_.n_outliers;
    }
  }
  // R is block diagonal: the DDs of one kind against one reference correlate only among
  // themselves, and the Doppler velocity with nothing. Updating block after block is then the
  // batch update exactly (the model is linear in x; each block's innovations are re-evaluated at
  // the state the previous blocks left). The phase blocks go one by one (a handful of rows each,
  // a Cholesky factor of that size); the code rows, which see the position only, go together as
  // one rank-3 update (code_update), and the velocity as one of rank 3.
  x0_.head(n) = x_.head(n);
  bool ok = true;
  int a0 = 0;
  while (ok && a0 < rows && dd_[rows_[a0].dd].phase) {
    const int ref = dd_[rows_[a0].dd].ref;
    int a1 = a0 + 1;
    while (a1 < rows && dd_[rows_[a1].dd].phase && dd_[rows_[a1].dd].ref == ref) ++a1;
    ok = phase_block(a0, a1 - a0, n);
    a0 = a1;
  }
  if (ok && a0 < rows) ok = code_update(a0, rows, n);
  if (ok && velocity_ok) ok = velocity_update(spp, n);
  // The updates kept only P's lower triangle current.
  double* p = p_.data();
  for (int j = 0; j < n; ++j)
    for (int i = j + 1; i < n; ++i) p[j + i * kMaxStates] = p[i + j * kMaxStates];
  return ok;
}

void RtkStage::gather_row(int c, int n, double* out) const {
  // Row c of P from its lower triangle: P(c, 0..c) lies along row c, P(c+1..n-1, c) down
  // column c.
  const double* p = p_.data();
  for (int i = 0; i <= c; ++i) out[i] = p[c + i * kMaxStates];
  const double* col = p + c * kMaxStates;
  for (int i = c + 1; i < n; ++i) out[i] = col[i];
}

bool RtkStage::phase_block(int a0, int len, int n) {
  // Innovations at the current state: v -= H (x - x0).
  for (int a = a0; a < a0 + len; ++a) {
    const DdRow& row = rows_[a];
    for (int c = 0; c < 3; ++c) v_(a) -= row.a[c] * (x_(c) - x0_(c));
    v_(a) -= row.li * (x_(row.ci) - x0_(row.ci));
    v_(a) -= row.lr * (x_(row.cr) - x0_(row.cr));
  }
  // H P from H's non-zeros: 3 position columns and the reference's ambiguity shared by the
  // block, one ambiguity of each row's own.
  double* rp = prow_.data();  // rows 0, 1, 2 of P, the reference's row, one scratch row
  for (int c = 0; c < 3; ++c) gather_row(c, n, rp + c * kMaxStates);
  gather_row(rows_[a0].cr, n, rp + 3 * kMaxStates);
  double* own = rp + 4 * kMaxStates;
  for (int b = 0; b < len; ++b) {
    const DdRow& row = rows_[a0 + b];
    gather_row(row.ci, n, own);
    double* out = hp_.data() + b * kMaxStates;
    const double h0 = row.a[0], h1 = row.a[1], h2 = row.a[2], hi = row.li, hr = row.lr;
    const double *p0 = rp, *p1 = rp + kMaxStates, *p2 = rp + 2 * kMaxStates,
                 *pr = rp + 3 * kMaxStates;
    for (int i = 0; i < n; ++i)
      out[i] = h0 * p0[i] + h1 * p1[i] + h2 * p2[i] + hi * own[i] + hr * pr[i];
  }
  // S = H P H^T + R (lower triangle), R = var_ref 1 1^T + diag(var).
  double* s = s_.data();
  for (int a = 0; a < len; ++a) {
    const double* hpa = hp_.data() + a * kMaxStates;
    for (int b = 0; b <= a; ++b) {
      const DdRow& rb = rows_[a0 + b];
      double sab = rb.var_ref + (a == b ? rb.var : 0.0);
      sab += rb.a[0] * hpa[0];
      sab += rb.a[1] * hpa[1];
      sab += rb.a[2] * hpa[2];
      sab += rb.li * hpa[rb.ci];
      sab += rb.lr * hpa[rb.cr];
      s[a * len + b] = sab;
    }
    y_(a) = v_(a0 + a);
  }
  return kalman_rows(len, n);
}

bool RtkStage::code_update(int a0, int a1, int n) {
  // The code DDs depend on the position only: H = A E with A (rows x 3) and E selecting the
  // position, so all their information is N = A^T R^-1 A (3 x 3) and u = A^T R^-1 v. R^-1 of
  // a block (one reference) is diag(1/s_i) minus a rank-1 term (Sherman-Morrison), so N and u
  // come in O(rows). With N = V diag(lambda) V^T, the rows sqrt(lambda_k) v_k^T with unit noise
  // and innovations v_k^T u / sqrt(lambda_k) carry exactly N and u: an update of rank <= 3
  // instead of one of rank `rows` (the cost of the P update is n^2 per rank).
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::Zero();
  const Eigen::Vector3d dx = x_.head<3>() - x0_.head<3>();
  for (int b0 = a0; b0 < a1;) {
    const int ref = dd_[rows_[b0].dd].ref;
    int b1 = b0 + 1;
    while (b1 < a1 && dd_[rows_[b1].dd].ref == ref) ++b1;
    const double var_r = rows_[b0].var_ref;
    if (!(var_r > 0.0) || !std::isfinite(var_r)) return false;
    Eigen::Matrix3d saa = Eigen::Matrix3d::Zero();
    Eigen::Vector3d sav = Eigen::Vector3d::Zero(), sa = Eigen::Vector3d::Zero();
    double sv = 0.0, sw = 0.0;
    for (int a = b0; a < b1; ++a) {
      const DdRow& row = rows_[a];
      if (!(row.var > 0.0) || !std::isfinite(row.var)) return false;
      const double w = 1.0 / row.var;
      const Eigen::Vector3d ar(row.a[0], row.a[1], row.a[2]);
      double va = v_(a);
      for (int c = 0; c < 3; ++c) va -= row.a[c] * dx(c);
      saa.noalias() += (w * ar) * ar.transpose();
      sav += (w * va) * ar;
      sa += w * ar;
      sv += w * va;
      sw += w;
    }
    const double gamma = 1.0 / var_r + sw;
    info.noalias() += saa - sa * sa.transpose() / gamma;
    u += sav - sa * (sv / gamma);
    b0 = b1;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(info);
  if (eig.info() != Eigen::Success) return false;
  const Eigen::Vector3d& lambda = eig.eigenvalues();
  const Eigen::Matrix3d& vecs = eig.eigenvectors();
  if (!(lambda(2) > 0.0)) return true;  // no code information (cannot happen with rows)
  double* rp = prow_.data();
  for (int c = 0; c < 3; ++c) gather_row(c, n, rp + c * kMaxStates);
  std::array<Eigen::Vector3d, 3> h;
  int m = 0;
  for (int k = 2; k >= 0; --k) {
    // Directions the code does not see (fewer than 3 independent DDs) carry no information.
    if (!(lambda(k) > 1e-12 * lambda(2))) break;
    const double sq = std::sqrt(lambda(k));
    h[m] = sq * vecs.col(k);
    y_(m) = vecs.col(k).dot(u) / sq;
    double* out = hp_.data() + m * kMaxStates;
    for (int i = 0; i < n; ++i)
      out[i] = h[m](0) * rp[i] + h[m](1) * rp[kMaxStates + i] + h[m](2) * rp[2 * kMaxStates + i];
    ++m;
  }
  double* s = s_.data();
  for (int a = 0; a < m; ++a) {
    const double* hpa = hp_.data() + a * kMaxStates;
    for (int b = 0; b <= a; ++b)
      s[a * m + b] = (a == b ? 1.0 : 0.0) + h[b](0) * hpa[0] + h[b](1) * hpa[1] + h[b](2) * hpa[2];
  }
  return kalman_rows(m, n);
}

bool RtkStage::velocity_update(const PositionSolution& spp, int n) {
  // H = [0 I 0]: H P is P's velocity rows, S = P_vv + R.
  for (int c = 0; c < 3; ++c) gather_row(3 + c, n, hp_.data() + c * kMaxStates);
  double* s = s_.data();
  for (int a = 0; a < 3; ++a) {
    const double* hpa = hp_.data() + a * kMaxStates;
    for (int b = 0; b <= a; ++b) s[a * 3 + b] = spp.vel_cov_ecef_m2_s2(a, b) + hpa[3 + b];
    y_(a) = (spp.vel_ecef_m_s(a) - x0_(3 + a)) - (x_(3 + a) - x0_(3 + a));
  }
  return kalman_rows(3, n);
}

bool RtkStage::kalman_rows(int len, int n) {
  // K = P H^T S^-1, x += K v, P -= K H P. With S = L L^T and W = L^-1 H P:
  // x += W^T L^-1 v, P -= W^T W (one triangular solve and a symmetric rank update instead of
  // two solves and a full product). s_ holds S's lower triangle (len x len, row-major), hp_
  // the rows of H P, y_ the innovations; only P's lower triangle is updated.
  double* s = s_.data();
  for (int j = 0; j < len; ++j) {
    double d = s[j * len + j];
    for (int k = 0; k < j; ++k) d -= s[j * len + k] * s[j * len + k];
    if (!(d > 0.0)) return false;  // S not positive definite (or NaN)
    const double ljj = std::sqrt(d);
    s[j * len + j] = ljj;
    for (int i = j + 1; i < len; ++i) {
      double t = s[i * len + j];
      for (int k = 0; k < j; ++k) t -= s[i * len + k] * s[j * len + k];
      s[i * len + j] = t / ljj;
    }
  }
  double* hp = hp_.data();
  kernels::forward_rows(s, len, hp, kMaxStates, n, y_.data());
  double* dx = prow_.data() + 4 * kMaxStates;
  for (int i = 0; i < n; ++i) dx[i] = 0.0;
  for (int a = 0; a < len; ++a) {
    const double* wa = hp + a * kMaxStates;
    const double ya = y_(a);
    for (int i = 0; i < n; ++i) dx[i] += wa[i] * ya;
  }
  double* x = x_.data();
  for (int i = 0; i < n; ++i) x[i] += dx[i];
  kernels::rank_update_lower(p_.data(), kMaxStates, hp, kMaxStates, len, n);
  return true;
}

bool RtkStage::try_fix(int m, const Eigen::Vector3d& lin_pos) {
  (void)lin_pos;
  // Selected DD ambiguities: a = x_i - x_r, Qa = D P D^T, Qxa = P_pos D^T.
  const double* p = p_.data();
  constexpr int ld = kMaxStates;
  for (int k = 0; k < m; ++k) {
    const int c = sel_[k];
    const int i = amb_i_[c], r = amb_r_[c];
    a_sel_(k) = x_(i) - x_(r);
    const double* pi = p + i * ld;
    const double* pr = p + r * ld;
    for (int l = 0; l <= k; ++l) {
      const int c2 = sel_[l];
      const int i2 = amb_i_[c2], r2 = amb_r_[c2];
      qa_(k, l) = pi[i2] - pi[r2] - pr[i2] + pr[r2];
      qa_(l, k) = qa_(k, l);
    }
    for (int q = 0; q < 3; ++q) qxa_(q, k) = pi[q] - pr[q];
  }
  // The same DD pairs as the last LAMBDA call (the usual case from one epoch to the next):
  // its Z-transform preconditions this one.
  bool same_set = m == n_lambda_prev_;
  for (int k = 0; k < m; ++k) {
    const int c = sel_[k];
    const std::int64_t key = static_cast<std::int64_t>(amb_info_[amb_i_[c] - 6].sat_index) << 32 |
                             amb_info_[amb_i_[c] - 6].slot << 16 |
                             amb_info_[amb_r_[c] - 6].sat_index << 4 |
                             amb_info_[amb_r_[c] - 6].slot;
    if (same_set && lambda_prev_key_[k] != key) same_set = false;
    lambda_prev_key_[k] = key;
  }
  n_lambda_prev_ = m;
  std::array<double, 2> s{};
  const LambdaResult res =
      lambda_.solve(a_sel_.head(m), qa_.topLeftCorner(m, m), 2, cand_.topRows(m), s, same_set);
  if (!res.ok) return false;
  info_.ratio = std::min(res.ratio, 999.9);
  info_.model_success_rate = res.success_rate;
  // The success rate with Qa scaled by the code's a-posteriori variance factor f (the ratio and
  // the integers are invariant under a scaling of Qa; the conditional variances d_i scale by f).
  // Why: Qa is as good as the code model behind it. Without geometry change (a standstill, a
  // few seconds of L1-only data) the DD phases do not separate position from ambiguities, so
  // the float ambiguities are the accumulated pseudoranges; the filter treats their errors as
  // white noise of the configured sigma, while NLOS excess paths and multipath are metres and
  // nearly constant over tens of seconds. Qa then shrinks as if N epochs were N independent
  // looks (simulated canyon 1, RTK-NE, code sigma 1 m: float 8.5 m off in height with a 0.66 m
  // sigma, bootstrapped success rate 0.993, ratio 3.8 -> fixed 9 m off). The code's own
  // residuals measure how far its model is optimistic: the chi^2 per degree of freedom of the
  // code-only least squares (the variance of unit weight, which estimates the factor by which
  // the assumed variances are too small, Koch 1999 sec. 3.4; its use in the success rate: the
  // success rate is only as valid as Qa, Teunissen & Verhagen 2007, Verhagen 2005 ch. 5). A
  // code sigma chosen 3x too small raises f by 9 and Qa's code part shrinks by about as much,
  // so the decision holds whatever the code weight; with f <= 1 (the model is right or
  // pessimistic) Qa is used as it is. RTKLIB has no such test (its ratio test alone decides,
  // and its float is as overconfident), which is why it, too, fixes wrong in canyon 1.
  double success = res.success_rate;
  const double f = info_.code_variance_factor;
  if (options_.ar_code_variance_factor && f > 1.0)
    success = scaled_success_rate(lambda_.conditional_variances(), f);
  info_.success_rate = success;
  if (info_.adop_cycles == 0.0) info_.adop_cycles = res.adop_cycles;
  if (res.ratio < options_.ratio_threshold || success < options_.min_success_rate) return false;
  b_.head(m) = cand_.col(0).head(m);
  // Fixed position: x_p - Qxa Qa^-1 (a - b), covariance P_pp - Qxa Qa^-1 Qxa^T. With
  // Qa = C C^T and the rows of G = C^-1 [a - b, Qxa^T] this is x_p - G_q^T g_0 and
  // P_pp - G_q^T G_q: one factorisation (in place in qa_, lower triangle, right-looking so
  // that every loop runs down a contiguous column) and one forward substitution.
  double* qa = qa_.data();
  const Eigen::Index lq = qa_.outerStride();
  if (!kernels::cholesky_lower(qa, static_cast<int>(lq), m)) return false;
  // G (m x 4, column-major in g_): column 0 = a - b, columns 1..3 = Qxa^T.
  double* g = g_.data();
  for (int k = 0; k < m; ++k) {
    g[k] = a_sel_(k) - b_(k);
    for (int q = 0; q < 3; ++q) g[(q + 1) * kMaxAmbiguities + k] = qxa_(q, k);
  }
  for (int j = 0; j < m; ++j) {
    const double* cj = qa + j * lq;
    for (int col = 0; col < 4; ++col) {
      double* gc = g + col * kMaxAmbiguities;
      gc[j] /= cj[j];
      const double gj = gc[j];
      for (int i = j + 1; i < m; ++i) gc[i] -= cj[i] * gj;
    }
  }
  Eigen::Vector3d corr;
  Eigen::Matrix3d cov;
  for (int q = 0; q < 3; ++q) {
    const double* gq = g + (q + 1) * kMaxAmbiguities;
    double sum = 0.0;
    for (int k = 0; k < m; ++k) sum += gq[k] * g[k];
    corr(q) = sum;
    for (int q2 = 0; q2 <= q; ++q2) {
      const double* gq2 = g + (q2 + 1) * kMaxAmbiguities;
      double sum2 = 0.0;
      for (int k = 0; k < m; ++k) sum2 += gq[k] * gq2[k];
      cov(q, q2) = cov(q2, q) = sum2;
    }
  }
  fix_pos_ = x_.head<3>() - corr;
  fix_cov_ = p_.topLeftCorner<3, 3>() - cov;
  n_sel_ = m;
  return true;
}

bool RtkStage::validate_fix(int m, const Eigen::Vector3d& lin_pos) {
  // DD phase residuals with the fixed position and integers, against the phase covariance.
  // Within one reference's block R = diag(s_i) + s_r 1 1^T, so by Sherman-Morrison
  //   v^T R^-1 v = sum v_i^2 / s_i - (sum v_i / s_i)^2 / (1 / s_r + sum 1 / s_i),
  // exact and O(m) instead of a dense factorisation; blocks are independent.
  const Eigen::Vector3d dx = fix_pos_ - lin_pos;
  auto v = v_.head(m);
  for (int k = 0; k < m; ++k) {
    const DoubleDifference& d = dd_[amb_dd_[sel_[k]]];
    const SingleDifference& si = sd_[d.sat];
    const SingleDifference& sr = sd_[d.ref];
    double pred = d.model_m;
    for (int q = 0; q < 3; ++q) pred += (sr.los[q] - si.los[q]) * dx(q);
    // b is the DD integer of x_i - x_r (one wavelength per group and slot: CDMA carriers).
    pred += si.wavelength_m * b_(k);
    v(k) = d.observed_m - pred;
  }
  double stat = 0.0;
  std::array<bool, kMaxAmbiguities> done{};
  for (int k = 0; k < m; ++k) {
    if (done[k]) continue;
    const int ref = dd_[amb_dd_[sel_[k]]].ref;
    const double var_r = sd_[ref].var_phase_m2;
    if (!(var_r > 0.0)) return false;
    double sum_v2 = 0.0, sum_v = 0.0, sum_w = 0.0;
    for (int l = k; l < m; ++l) {
      const DoubleDifference& d = dd_[amb_dd_[sel_[l]]];
      if (done[l] || d.ref != ref) continue;
      done[l] = true;
      const double var_i = sd_[d.sat].var_phase_m2;
      if (!(var_i > 0.0)) return false;
      sum_v2 += v(l) * v(l) / var_i;
      sum_v += v(l) / var_i;
      sum_w += 1.0 / var_i;
    }
    stat += sum_v2 - sum_v * sum_v / (1.0 / var_r + sum_w);
  }
  const int dof = std::max(1, m - 3);
  info_.fix_test_statistic = stat;
  info_.fix_test_threshold = chi2_quantile(dof);
  if (stat > info_.fix_test_threshold) return false;
  // The code DDs at the fixed position, same test on the code covariance. The phase test alone
  // passes a fix on reflected carriers (in a canyon most of them are NLOS, and each ambiguity
  // absorbs its path's constant excess, so the phase fits metres away from the truth); the
  // pseudoranges carry those excess paths and an integer set that moved the position by
  // metres leaves them far outside their noise.
  double code_stat = 0.0;
  int n_code = 0;
  for (int j0 = 0; j0 < n_dd_;) {
    const DoubleDifference& d0 = dd_[j0];
    int j1 = j0 + 1;
    while (j1 < n_dd_ && dd_[j1].ref == d0.ref && dd_[j1].phase == d0.phase) ++j1;
    if (!d0.phase) {
      const SingleDifference& sr = sd_[d0.ref];
      double sum_v2 = 0.0, sum_v = 0.0, sum_w = 0.0;
      for (int j = j0; j < j1; ++j) {
        const DoubleDifference& d = dd_[j];
        const SingleDifference& si = sd_[d.sat];
        if (!si.code_ok || !(si.var_code_m2 > 0.0)) continue;
        double pred = d.model_m;
        for (int q = 0; q < 3; ++q) pred += (sr.los[q] - si.los[q]) * dx(q);
        const double res = d.observed_m - pred;
        sum_v2 += res * res / si.var_code_m2;
        sum_v += res / si.var_code_m2;
        sum_w += 1.0 / si.var_code_m2;
        ++n_code;
      }
      if (sum_w > 0.0 && sr.var_code_m2 > 0.0)
        code_stat += sum_v2 - sum_v * sum_v / (1.0 / sr.var_code_m2 + sum_w);
    }
    j0 = j1;
  }
  info_.fix_code_statistic = code_stat;
  info_.fix_code_threshold = n_code > 3 ? chi2_quantile(n_code - 3) : 0.0;
  return n_code <= 3 || code_stat <= info_.fix_code_threshold;
}

bool RtkStage::resolve(const Eigen::Vector3d& lin_pos) {
  // Candidate DD ambiguities: the phase DD rows whose both SDs are fixable.
  int na = 0;
  for (int j = 0; j < n_dd_ && na < kMaxAmbiguities; ++j) {
    const DoubleDifference& d = dd_[j];
    if (!d.phase) continue;
    const SingleDifference& si = sd_[d.sat];
    const SingleDifference& sr = sd_[d.ref];
    if (!si.fixable || !sr.fixable || si.amb_state < 0 || sr.amb_state < 0) continue;
    amb_i_[na] = si.amb_state;
    amb_r_[na] = sr.amb_state;
    amb_sd_[na] = d.sat;
    amb_dd_[na] = j;
    amb_use_[na] = true;
    ++na;
  }
  info_.n_ambiguities = na;
  if (na < options_.min_fix_ambiguities) return false;
  const int max_drops = options_.partial_ar ? options_.max_partial_drops : 0;
  for (int drop = 0; drop <= max_drops; ++drop) {
    int m = 0;
    for (int k = 0; k < na; ++k)
      if (amb_use_[k]) sel_[m++] = k;
    if (m < options_.min_fix_ambiguities) return false;
    info_.n_dropped = drop;
    if (try_fix(m, lin_pos)) {
      if (!options_.wrong_fix_check || validate_fix(m, lin_pos)) {
        info_.n_fixed = m;
        return true;
      }
      info_.fix_rejected = true;
    }
    // Partial AR, highest variance first: an ambiguity far less certain than the rest (just
    // reset by a slip, newly risen) spoils the whole set's ratio, so it goes alone.
    double max_var = 0.0, sum_var = 0.0;
    int worst_k = -1, n_used = 0;
    for (int k = 0; k < na; ++k) {
      if (!amb_use_[k]) continue;
      const int i = amb_i_[k], r = amb_r_[k];
      const double var = p_(i, i) - 2.0 * p_(i, r) + p_(r, r);
      sum_var += var;
      ++n_used;
      if (var > max_var) {
        max_var = var;
        worst_k = k;
      }
    }
    if (worst_k >= 0 && n_used > 1 && max_var > 10.0 * (sum_var - max_var) / (n_used - 1)) {
      amb_use_[worst_k] = false;
      continue;
    }
    // Otherwise the lowest-elevation satellite still in the set (all its slots).
    double lowest = 1e9;
    SatId worst;
    for (int k = 0; k < na; ++k) {
      if (!amb_use_[k]) continue;
      const double el = sd_[amb_sd_[k]].el_rad;
      if (el < lowest) {
        lowest = el;
        worst = sd_[amb_sd_[k]].sat;
      }
    }
    for (int k = 0; k < na; ++k)
      if (amb_use_[k] && sd_[amb_sd_[k]].sat == worst) amb_use_[k] = false;
  }
  return false;
}

void RtkStage::hold(int m) {
  // Integer DDs as pseudo-measurements x_i - x_r = b (sigma hold_sigma_cycles), one by one
  // (scalar updates keep it allocation-free and m is small).
  const int n = n_states_;
  const double var = options_.hold_sigma_cycles * options_.hold_sigma_cycles;
  for (int k = 0; k < m; ++k) {
    const int c = sel_[k];
    const int i = amb_i_[c], r = amb_r_[c];
    const double innov = b_(k) - (x_(i) - x_(r));
    auto ph = hp_.row(0).head(n);  // P h^T with h = e_i - e_r
    ph = p_.col(i).head(n).transpose() - p_.col(r).head(n).transpose();
    const double s = ph(i) - ph(r) + var;
    x_.head(n) += ph.transpose() * (innov / s);
    p_.topLeftCorner(n, n).noalias() -= ph.transpose() * ph / s;
  }
}

void RtkStage::fill(const EpochContext& ctx, const PositionSolution& spp, bool fixed,
                    PositionSolution* out) {
  out->status = SolutionStatus::kOk;
  out->t = spp.status == SolutionStatus::kOk ? spp.t : ctx.rover->t;
  out->ecef_m = fixed ? fix_pos_ : Eigen::Vector3d(x_.head<3>());
  out->cov_ecef_m2 = fixed ? fix_cov_ : Eigen::Matrix3d(p_.topLeftCorner<3, 3>());
  const Eigen::Vector3d llh = geo::ecef_to_llh(out->ecef_m);
  const Eigen::Matrix3d rot = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  out->cov_enu_m2 = rot * out->cov_ecef_m2 * rot.transpose();
  out->vel_ecef_m_s = x_.segment<3>(3);
  out->vel_cov_ecef_m2_s2 = p_.block<3, 3>(3, 3);
  out->has_velocity = true;
  out->clock_bias_m = spp.clock_bias_m;
  out->clock_drift_m_s = spp.clock_drift_m_s;
  out->gdop = spp.gdop;
  out->pdop = spp.pdop;
  out->hdop = spp.hdop;
  out->vdop = spp.vdop;
  out->iterations = 1;
  out->chi2 = info_.fix_test_statistic;
  // Every satellite of the epoch, as the seeding WLS reported it (elevation, C/N0, the aiding's
  // class and delay), marked by whether it is in the double differences.
  in_dd_.fill(false);
  for (const SatGeometry& g : geo_) in_dd_[static_cast<std::size_t>(g.sat.index())] = true;
  const SppAiding* a = ctx.aiding;
  out->sats.clear();
  for (const SatReport& w : spp.sats) {
    SatReport rep = w;
    const auto i = static_cast<std::size_t>(w.sat.index());
    rep.residual_m = kNan;
    if (i < in_dd_.size() && in_dd_[i]) {
      rep.used = true;
      rep.weight = 1.0;
      rep.reason = SatReason::kUsed;
    } else {
      rep.used = false;
      rep.weight = 0.0;
      const bool nlos =
          front_.excluded(static_cast<int>(i)) ||
          (a != nullptr && i < a->weight_scale.size() && !(a->weight_scale[i] >= 1.0));
      if (nlos) {
        rep.reason = SatReason::kNlosExcluded;
      } else if (w.reason == SatReason::kUsed || w.reason == SatReason::kDownweighted) {
        rep.reason = SatReason::kNotDifferenced;
      }
    }
    out->sats.push_back(rep);
  }
  out->n_used = static_cast<int>(geo_.size());
  out->n_aiding_rows = 0;  // the DD filter has no pseudo-observation rows
  info_.n_sats = out->n_used;
}

void RtkStage::single_fallback(std::string_view why, PositionSolution* out) {
  *out = spp_;
  out->reason.set(why);
  if (spp_.status != SolutionStatus::kOk) return;
  if (!(spp_.gdop <= options_.max_single_gdop)) {
    out->status = SolutionStatus::kSingular;
    out->quality = NavQuality::kNone;
    out->reason.format("%.*s; code-only GDOP %.1f > %.1f", static_cast<int>(why.size()), why.data(),
                       spp_.gdop, options_.max_single_gdop);
    return;
  }
  info_.quality = RtkQuality::kSingle;
}

void RtkStage::solve(const EpochContext& ctx, PositionSolution* out) {
  info_ = {};
  out->sats.clear();
  out->has_velocity = false;
  if (ctx.rover == nullptr || ctx.ephemerides == nullptr) {
    out->status = SolutionStatus::kNoObservations;
    return;
  }
  wls_.process(ctx, &spp_);
  const bool spp_ok = spp_.status == SolutionStatus::kOk;
  ReasonText why;
  if (ctx.base == nullptr) {
    why.set("base: no data");
  } else if (ctx.base_station == nullptr || !(ctx.base_station->ecef_m.norm() > 6.0e6)) {
    why.set("base: position unknown");
  } else if (!(std::fabs(ctx.rover->t - ctx.base->t) <= options_.max_base_age_s)) {
    why.format("base: no data %.1f s", ctx.rover->t - ctx.base->t);
  }
  if (!why.empty()) {
    single_fallback(why.view(), out);
    return;
  }
  base_pos_m_ = ctx.base_station->ecef_m;
  info_.age_s = ctx.rover->t - ctx.base->t;
  const GnssTime t = ctx.rover->t;
  const double dt = initialised_ ? t - t_prev_ : 0.0;
  if (!initialised_ || dt <= 0.0 || dt > options_.max_gap_s) {
    if (!spp_ok) {
      *out = spp_;
      out->reason.set("no code fix to start from");
      return;
    }
    initialise(spp_);
    t_start_ = t;
    dt_s_ = 0.0;
  } else {
    // The odometry only when it spans exactly this interval (1 ms: the epochs' own tags).
    const OdometryInput* odo = ctx.odometry;
    if (odo != nullptr &&
        !(std::llabs(odo->t_from.ns - t_prev_.ns) <= 1'000'000 &&
          std::llabs(odo->t_to.ns - t.ns) <= 1'000'000 && odo->displacement_ecef_m.allFinite() &&
          odo->cov_ecef_m2.allFinite() && odo->cov_ecef_m2.trace() >= 0.0)) {
      odo = nullptr;
    }
    predict(dt, odo);
    info_.odometry = odo != nullptr;
    dt_s_ = dt;
  }
  t_prev_ = t;
  const Eigen::Vector3d lin_pos = x_.head<3>();
  const bool formed = front_.form(ctx, base_pos_m_, lin_pos);
  sd_ = front_.single_differences();
  geo_ = front_.geometry();
  // RTK-NE: the ambiguities of satellites the front end left out (excluded, NLOS) are dropped.
  for (const int si : front_.dropped_sats()) {
    for (int f = 0; f < kMaxFrequencies; ++f) {
      if (amb_state_[si][f] >= 0) remove_ambiguity(amb_state_[si][f]);
    }
  }
  if (!formed) {
    single_fallback("no satellite common to rover and base", out);
    return;
  }
  code_variance_.update(sd_, dt);
  info_.code_variance_dof = code_variance_.dof();
  info_.code_variance_factor = code_variance_.factor();
  // Slips on both receivers and the locks (front end); a restarted signal restarts its SD
  // ambiguity state.
  info_.n_slips += front_.track(ctx.rover->t, ctx.base->t);
  drop_stale_ambiguities(t);
  for (SingleDifference& s : sd_) {
    const int si = s.sat.index();
    int st = amb_state_[si][s.slot];
    const double init = (s.phase_m - s.code_m) / s.wavelength_m;
    if (st < 0) {
      st = add_ambiguity(si, s.slot);
      if (st < 0) {
        s.phase_ok = false;
        front_.forget(s.sat, s.slot);
        continue;
      }
      reset_ambiguity(st, init);
      s.restarted = true;
    } else if (s.restarted) {
      reset_ambiguity(st, init);
    }
    amb_info_[st - 6].last_seen = t;
    s.amb_state = st;
  }
  if (!update(spp_, lin_pos)) {
    single_fallback("filter update failed", out);
    return;
  }
  gnss_float_m_ = x_.head<3>();
  gnss_float_cov_m2_ = p_.topLeftCorner<3, 3>();
  // Landmark rows sharpen this epoch's float, its AR and its output only: the filter goes on
  // from its GNSS-only state, so the map's (common, slowly varying) error enters each epoch
  // once instead of piling up as if every epoch's landmarks were new information.
  const bool landmarks = ctx.landmarks != nullptr && !ctx.landmarks->ranges.empty();
  if (landmarks) {
    const int n = n_states_;
    x_saved_.head(n) = x_.head(n);
    p_saved_.topLeftCorner(n, n) = p_.topLeftCorner(n, n);
    info_.n_landmarks_offered =
        std::min(static_cast<int>(ctx.landmarks->ranges.size()), kMaxLandmarks);
    info_.n_landmarks =
        landmark_update(*ctx.landmarks, options_.landmark_gate_sigma, n, &x_, &p_, &landmark_work_);
  }
  const bool fixed = info_.n_phase_dd > 0 && resolve(lin_pos);
  fill(ctx, spp_, fixed, out);
  landmark_hdop(ctx);
  if (landmarks) landmark_reports(ctx, out);
  if (landmarks) {
    const int n = n_states_;
    x_.head(n) = x_saved_.head(n);
    p_.topLeftCorner(n, n) = p_saved_.topLeftCorner(n, n);
  }
  if (fixed && options_.fix_and_hold) hold(n_sel_);
  info_.quality =
      fixed ? RtkQuality::kFixed : (info_.n_phase_dd > 0 ? RtkQuality::kFloat : RtkQuality::kDgps);
  out->quality = fixed                  ? NavQuality::kRtkFixed
                 : info_.n_phase_dd > 0 ? NavQuality::kRtkFloat
                                        : NavQuality::kDgnss;
  out->reason.clear();
  if (!fixed && info_.n_ambiguities > 0) {
    if (info_.fix_rejected) {
      out->reason.set("fix rejected by the residual test");
    } else {
      out->reason.format("float, ratio %.2f, success rate %.3f", info_.ratio, info_.success_rate);
    }
  }
  out->rtk.valid = true;
  out->rtk.ratio = info_.ratio;
  out->rtk.success_rate = info_.success_rate;
  out->rtk.age_s = info_.age_s;
  out->rtk.n_ambiguities = info_.n_ambiguities;
  out->rtk.n_fixed = info_.n_fixed;
  out->rtk.base_station_id = ctx.base_station->station_id;
  out->rtk.epoch_interval_s = dt_s_;
  out->rtk.filter_span_s = t - t_start_;
  if (info_.n_sats < options_.min_sats) {
    out->status = SolutionStatus::kTooFewSignals;
    out->quality = NavQuality::kNone;
    out->reason.format("%d satellites < %d", info_.n_sats, options_.min_sats);
    info_.quality = RtkQuality::kNone;
  }
}

LandmarkWork::LandmarkWork() : ph(Eigen::MatrixXd::Zero(RtkStage::kMaxStates, kMaxLandmarks)) {}

int landmark_update(const LandmarkInput& in, double gate_sigma, int n, Eigen::VectorXd* x,
                    Eigen::MatrixXd* p, LandmarkWork* work) {
  using Small =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxLandmarks, kMaxLandmarks>;
  using SmallVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxLandmarks, 1>;
  using SmallU = Eigen::Matrix<double, Eigen::Dynamic, 3, 0, kMaxLandmarks, 3>;
  const int offered = std::min(static_cast<int>(in.ranges.size()), kMaxLandmarks);
  const Eigen::Matrix3d ppp = p->topLeftCorner<3, 3>();
  const Eigen::Vector3d pos = x->head<3>();
  int m = 0;
  for (int k = 0; k < offered; ++k) {
    const LandmarkRange& r = in.ranges[static_cast<std::size_t>(k)];
    const Eigen::Vector3d& u = r.u_ecef;
    const double s = u.dot((ppp + in.map_cov_ecef_m2) * u) + r.var_m2;
    const double v = r.value_m - u.dot(pos);
    if (!(s > 0.0) || !std::isfinite(v) || std::fabs(v) > gate_sigma * std::sqrt(s)) continue;
    work->rows[static_cast<std::size_t>(m++)] = k;
  }
  if (m == 0) return 0;
  SmallU u(m, 3);
  SmallVec v(m);
  Small r_cov = Small::Zero(m, m);
  for (int j = 0; j < m; ++j) {
    const LandmarkRange& r =
        in.ranges[static_cast<std::size_t>(work->rows[static_cast<std::size_t>(j)])];
    u.row(j) = r.u_ecef.transpose();
    v(j) = r.value_m - r.u_ecef.dot(pos);
    r_cov(j, j) = r.var_m2;
  }
  r_cov.noalias() += u * in.map_cov_ecef_m2 * u.transpose();
  auto ph = work->ph.topLeftCorner(n, m);
  ph.noalias() = p->topLeftCorner(n, 3) * u.transpose();
  Small s = r_cov;
  s.noalias() += u * ph.topRows(3);
  const Eigen::LLT<Small> llt(s);
  if (llt.info() != Eigen::Success) return 0;
  // K = P H^T S^-1: x += K v, P -= K (P H^T)^T.
  const SmallVec w = llt.solve(v);
  x->head(n).noalias() += ph * w;
  const Small s_inv = llt.solve(Small::Identity(m, m));
  p->topLeftCorner(n, n).noalias() -= ph * s_inv * ph.transpose();
  auto pp = p->topLeftCorner(n, n);
  pp = 0.5 * (pp + pp.transpose()).eval();
  return m;
}

void RtkStage::landmark_reports(const EpochContext& ctx, PositionSolution* out) const {
  const LandmarkInput& in = *ctx.landmarks;
  const int offered = std::min(static_cast<int>(in.ranges.size()), kMaxLandmarks);
  const Eigen::Vector3d llh = geo::ecef_to_llh(out->ecef_m);
  const Eigen::Matrix3d rot = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  for (int k = 0; k < offered; ++k) {
    const LandmarkRange& r = in.ranges[static_cast<std::size_t>(k)];
    bool used = false;
    for (int j = 0; j < info_.n_landmarks; ++j) {
      used = used || landmark_work_.rows[static_cast<std::size_t>(j)] == k;
    }
    SatReport rep;
    rep.kind = SatKind::kLandmark;
    rep.sat.prn = static_cast<std::uint8_t>(k + 1);
    // The plane's normal points at the LiDAR: the landmark lies along -n.
    const Eigen::Vector3d toward = -(rot * r.u_ecef);
    rep.el_rad = std::asin(std::clamp(toward.z() / toward.norm(), -1.0, 1.0));
    rep.az_rad = std::atan2(toward.x(), toward.y());
    if (rep.az_rad < 0.0) rep.az_rad += 2.0 * M_PI;
    rep.residual_m = r.value_m - r.u_ecef.dot(out->ecef_m);
    const double var = r.var_m2 + r.u_ecef.dot(in.map_cov_ecef_m2 * r.u_ecef);
    rep.used = used;
    rep.weight = used && var > 0.0 ? 1.0 / var : 0.0;
    rep.reason = used ? SatReason::kUsed : SatReason::kExcludedFde;
    out->sats.push_back(rep);
  }
}

void RtkStage::landmark_hdop(const EpochContext& ctx) {
  // Columns: E, N, U, one clock per constellation present in the DDs.
  constexpr int kMaxCols = kHdopColumns;
  std::array<int, 8> clock_col{};
  clock_col.fill(-1);
  int cols = 3;
  for (const SatGeometry& g : geo_) {
    const auto c = static_cast<std::size_t>(g.sat.sys);
    if (clock_col[c] < 0) clock_col[c] = cols++;
  }
  const int n_lm = ctx.landmarks == nullptr ? 0 : info_.n_landmarks;
  const int rows_gnss = static_cast<int>(geo_.size());
  auto h = hdop_h_.topLeftCorner(rows_gnss + n_lm, cols);
  h.setZero();
  for (int i = 0; i < rows_gnss; ++i) {
    const SatGeometry& g = geo_[static_cast<std::size_t>(i)];
    const double ce = std::cos(g.el_rad);
    h(i, 0) = ce * std::sin(g.az_rad);
    h(i, 1) = ce * std::cos(g.az_rad);
    h(i, 2) = std::sin(g.el_rad);
    h(i, clock_col[static_cast<std::size_t>(g.sat.sys)]) = 1.0;
  }
  auto hdop_of = [&](int rows) {
    if (rows < cols) return kNan;
    using Normal = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxCols, kMaxCols>;
    const Normal normal = h.topRows(rows).transpose() * h.topRows(rows);
    const Eigen::LDLT<Normal> ldlt(normal);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-9)) return kNan;
    const Normal identity = Normal::Identity(cols, cols);
    const Normal q = ldlt.solve(identity);
    return std::sqrt(q(0, 0) + q(1, 1));
  };
  info_.hdop_gnss = hdop_of(rows_gnss);
  if (n_lm == 0) {
    info_.hdop_landmarks = info_.hdop_gnss;
    return;
  }
  const Eigen::Vector3d llh = geo::ecef_to_llh(x_.head<3>());
  const Eigen::Matrix3d rot = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  for (int j = 0; j < n_lm; ++j) {
    const LandmarkRange& r =
        ctx.landmarks
            ->ranges[static_cast<std::size_t>(landmark_work_.rows[static_cast<std::size_t>(j)])];
    h.block<1, 3>(rows_gnss + j, 0) = (rot * r.u_ecef).transpose();
  }
  info_.hdop_landmarks = hdop_of(rows_gnss + n_lm);
}

}  // namespace canyon::rtk
