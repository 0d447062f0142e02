// SD front end: single differences, slip detection and lock bookkeeping; the code's variance
// factor.
#include "core/gnss/rtk/sd_front_end.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "core/gnss/ephemeris.h"

namespace canyon::rtk {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
// Largest base - rover transmit-time difference over which the rover's satellite state is
// carried to the base (form).
constexpr double kMaxStateCarry_s = 1e-3;

// Normal upper-tail quantile by bisection on erfc.
double normal_upper_quantile(double alpha) {
  double lo = 0.0, hi = 40.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(mid / std::sqrt(2.0)) > alpha ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

bool group_enabled(const SdFrontEndOptions& o, int g) {
  switch (static_cast<RtkGroup>(g)) {
    case RtkGroup::kGps:
      return o.use_gps;
    case RtkGroup::kGalileo:
      return o.use_galileo;
    case RtkGroup::kBeidou:
      return o.use_beidou;
    case RtkGroup::kQzss:
      return o.use_qzss;
  }
  return false;
}

// Satellite state at the transmit time of a pseudorange received at tag t_rx: t_rx - P/c, then
// the satellite clock removed to first order (position moved back by its velocity).
bool sat_state_at(const EphemerisStore& eph, SatId sat, GnssTime t_rx, double pr_m, double iode,
                  SatState* st) {
  const GnssTime t_tx = t_rx.plus_s(-pr_m / kSpeedOfLight_m_s);
  auto s = eph.compute(sat, t_tx, iode);
  if (!s) return false;
  s->pos_m -= s->vel_m_s * s->clock_bias_s;
  *st = *s;
  return true;
}

// Pseudorange to date the transmission: slot 0's signal, else any code of the satellite.
double dating_pseudorange(const SatObs& s, int idx0) {
  if (idx0 >= 0) return s.signals[idx0].pseudorange_m;
  for (int i = 0; i < s.n_signals && i < kMaxSignalsPerSat; ++i) {
    const double p = s.signals[i].pseudorange_m;
    if (std::isfinite(p) && p > 0.0) return p;
  }
  return kNan;
}

}  // namespace

SdFrontEnd::SdFrontEnd(const SdFrontEndOptions& options)
    : options_(options), rover_slips_(options.slip), base_slips_(options.slip) {
  sd_.reserve(kMaxAmbiguities);
  geo_.reserve(kMaxSatIndex);
  sd_geo_.reserve(kMaxAmbiguities);
  dropped_.reserve(kMaxSatIndex);
  rover_slip_in_.reserve(kMaxSatIndex);
  base_slip_in_.reserve(kMaxSatIndex);
  rover_flags_.resize(kMaxSatIndex * kMaxFrequencies);
  base_flags_.resize(kMaxSatIndex * kMaxFrequencies);
  for (SatId sat : options_.excluded_sats) {
    const int i = sat.index();
    if (i >= 0 && i < kMaxSatIndex) excluded_[i] = true;
  }
}

void SdFrontEnd::reset() {
  rover_slips_.reset();
  base_slips_.reset();
  forget_locks();
  sd_.clear();
  geo_.clear();
  sd_geo_.clear();
  dropped_.clear();
}

void SdFrontEnd::forget_locks() {
  for (auto& l : locks_) l.fill(Lock{});
}

void SdFrontEnd::restart(SatId sat, int slot) {
  const int si = sat.index();
  if (si < 0 || si >= kMaxSatIndex || slot < 0 || slot >= kMaxFrequencies) return;
  locks_[si][slot].epochs = 0;
}

void SdFrontEnd::forget(SatId sat, int slot) {
  const int si = sat.index();
  if (si < 0 || si >= kMaxSatIndex || slot < 0 || slot >= kMaxFrequencies) return;
  locks_[si][slot] = Lock{};
}

bool SdFrontEnd::form(const EpochContext& ctx, const Eigen::Vector3d& base_ecef_m,
                      const Eigen::Vector3d& rover_pos) {
  const ObsEpoch& rover = *ctx.rover;
  const ObsEpoch& base = *ctx.base;
  const EphemerisStore& eph = *ctx.ephemerides;
  const SppAiding* aiding = ctx.aiding;
  sd_.clear();
  geo_.clear();
  sd_geo_.clear();
  dropped_.clear();
  rover_slip_in_.clear();
  base_slip_in_.clear();
  base_index_.fill(-1);
  for (int i = 0; i < static_cast<int>(base.sats.size()); ++i) {
    const int si = base.sats[i].sat.index();
    if (si >= 0 && si < kMaxSatIndex) base_index_[si] = i;
  }
  const Eigen::Vector3d llh_r = geo::ecef_to_llh(rover_pos);
  const Eigen::Vector3d llh_b = geo::ecef_to_llh(base_ecef_m);
  const Eigen::Matrix3d enu_r = geo::ecef_to_enu_rotation(llh_r.x(), llh_r.y());
  const Eigen::Matrix3d enu_b_rot = geo::ecef_to_enu_rotation(llh_b.x(), llh_b.y());
  const double sin_mask = std::sin(options_.elevation_mask_rad);
  const double pa2 = options_.phase_sigma_a_m * options_.phase_sigma_a_m;
  const double pb2 = options_.phase_sigma_b_m * options_.phase_sigma_b_m;
  for (const SatObs& ro : rover.sats) {
    const int g = group_of(ro.sat.sys);
    if (g < 0 || !group_enabled(options_, g)) continue;
    const int si = ro.sat.index();
    if (si < 0 || si >= kMaxSatIndex || base_index_[si] < 0) continue;
    double scale = 1.0;
    if (aiding != nullptr && static_cast<int>(aiding->weight_scale.size()) > si)
      scale = aiding->weight_scale[si];
    // RTK-NE: an NLOS-classified (or masked) satellite leaves the float and the AR sets, and its
    // ambiguities are dropped: while it is out, its phase goes unchecked (a re-lock's LLI flag
    // comes once and would be missed), so it restarts when it returns.
    if (excluded_[si] || !(scale >= 1.0)) {
      dropped_.push_back(si);
      for (int f = 0; f < kMaxFrequencies; ++f) locks_[si][f] = Lock{};
      continue;
    }
    const SatObs& bo = base.sats[base_index_[si]];
    std::array<int, kMaxFrequencies> ri{}, bi{};
    int n_sig = 0;
    for (int f = 0; f < kMaxFrequencies; ++f) {
      ri[f] = bi[f] = -1;
      if (f < options_.frequencies && select_signal(ro, bo, f, &ri[f], &bi[f])) ++n_sig;
    }
    if (n_sig == 0) continue;
    const double pr_r = dating_pseudorange(ro, ri[0] >= 0 ? ri[0] : ri[1]);
    const double pr_b = dating_pseudorange(bo, bi[0] >= 0 ? bi[0] : bi[1]);
    if (!std::isfinite(pr_r) || !std::isfinite(pr_b)) continue;
    SatState st_r, st_b;
    if (!sat_state_at(eph, ro.sat, rover.t, pr_r, -1.0, &st_r) || !st_r.healthy) continue;
    // The base's transmit time is the rover's to within the two receiver clocks' offsets and
    // the baseline (a millisecond at most when both tag the same epoch): over that the orbit
    // is a straight line and the clock a linear drift to far below a micrometre (a 1 ms step
    // leaves 0.5 a dt^2 = 3e-7 m of orbital acceleration), so the rover's state is carried
    // over instead of a second Kepler solution. A base epoch of another time tag (base data
    // at a lower rate) is evaluated on its own.
    const GnssTime t_tx_r = rover.t.plus_s(-pr_r / kSpeedOfLight_m_s);
    const GnssTime t_tx_b = base.t.plus_s(-pr_b / kSpeedOfLight_m_s);
    const double dt_tx_s = t_tx_b - t_tx_r;
    if (std::fabs(dt_tx_s) <= kMaxStateCarry_s) {
      st_b = st_r;
      st_b.pos_m += st_r.vel_m_s * dt_tx_s;
      st_b.clock_bias_s += st_r.clock_drift_s_s * dt_tx_s;
    } else if (!sat_state_at(eph, ro.sat, base.t, pr_b, st_r.iode, &st_b)) {
      continue;
    }
    const Eigen::Vector3d d = st_r.pos_m - rover_pos;
    const double range_r = geo::geometric_range_m(st_r.pos_m, rover_pos);
    const double range_b = geo::geometric_range_m(st_b.pos_m, base_ecef_m);
    const Eigen::Vector3d enu = enu_r * d;
    const double sin_el = enu.z() / d.norm();
    if (sin_el < sin_mask) continue;
    SatGeometry sg;
    sg.sat = ro.sat;
    sg.el_rad = std::asin(sin_el);
    sg.az_rad = std::atan2(enu.x(), enu.y());
    if (sg.az_rad < 0.0) sg.az_rad += 2.0 * M_PI;
    sg.los = d / d.norm();
    sg.aiding_scale = scale;
    // The base's elevation as geo::azimuth_elevation computes it, with the base's rotation
    // taken once per epoch instead of once per satellite.
    const Eigen::Vector3d enu_b = enu_b_rot * (st_b.pos_m - base_ecef_m);
    const double el_b = std::atan2(enu_b.z(), std::hypot(enu_b.x(), enu_b.y()));
    const double tropo_r = saastamoinen_delay_m(llh_r.x(), llh_r.z(), sg.el_rad);
    const double tropo_b = saastamoinen_delay_m(llh_b.x(), llh_b.z(), el_b);
    const double model_m = (range_r - kSpeedOfLight_m_s * st_r.clock_bias_s + tropo_r) -
                           (range_b - kSpeedOfLight_m_s * st_b.clock_bias_s + tropo_b);
    const int gi = static_cast<int>(geo_.size());
    geo_.push_back(sg);
    SlipInput rin{ro.sat, {}}, bin{ro.sat, {}};
    for (int f = 0; f < kMaxFrequencies; ++f) {
      if (ri[f] < 0) continue;
      const SignalObs& rs = ro.signals[ri[f]];
      const SignalObs& bs = bo.signals[bi[f]];
      const double freq = carrier_frequency_hz(ro.sat.sys, rs.band);
      if (!(freq > 0.0)) continue;
      rin.signal[f] = &rs;
      bin.signal[f] = &bs;
      if (static_cast<int>(sd_.size()) >= kMaxAmbiguities) break;
      SingleDifference s;
      s.sat = ro.sat;
      s.group = g;
      s.slot = f;
      s.band = rs.band;
      s.el_rad = sg.el_rad;
      s.wavelength_m = kSpeedOfLight_m_s / freq;
      s.phase_m = s.wavelength_m * (rs.carrier_cycles - bs.carrier_cycles);
      s.code_m = rs.pseudorange_m - bs.pseudorange_m;
      s.model_m = model_m;
      s.var_phase_m2 = 2.0 * (pa2 + pb2 / (sin_el * sin_el));
      s.var_code_m2 = pseudorange_variance_m2(options_.code_weighting, sg.el_rad, rs.cn0_dbhz) +
                      pseudorange_variance_m2(options_.code_weighting, el_b, bs.cn0_dbhz);
      s.phase_ok = true;
      s.code_ok = true;
      s.fixable = sg.el_rad >= options_.ar_elevation_mask_rad;
      s.los = {sg.los.x(), sg.los.y(), sg.los.z()};
      s.sat_pos_m = {st_r.pos_m.x(), st_r.pos_m.y(), st_r.pos_m.z()};
      s.sat_vel_m_s = {st_r.vel_m_s.x(), st_r.vel_m_s.y(), st_r.vel_m_s.z()};
      s.sat_clock_drift_s_s = st_r.clock_drift_s_s;
      s.rover_range_m = range_r;
      s.rover_doppler_hz = rs.doppler_hz;
      sd_.push_back(s);
      sd_geo_.push_back(gi);
    }
    rover_slip_in_.push_back(rin);
    base_slip_in_.push_back(bin);
  }
  return !sd_.empty();
}

int SdFrontEnd::track(GnssTime t_rover, GnssTime t_base) {
  // Slips on both receivers; a flagged signal restarts its SD ambiguity.
  rover_slips_.update(t_rover, rover_slip_in_, rover_flags_);
  base_slips_.update(t_base, base_slip_in_, base_flags_);
  for (auto& sat : locks_) {
    for (Lock& l : sat) {
      if (l.active && t_rover - l.last_seen > options_.slip.max_gap_s) l = Lock{};
    }
  }
  int slips = 0;
  for (int k = 0; k < static_cast<int>(sd_.size()); ++k) {
    SingleDifference& s = sd_[k];
    const int gi = sd_geo_[k];
    const std::uint8_t fl =
        rover_flags_[gi * kMaxFrequencies + s.slot] | base_flags_[gi * kMaxFrequencies + s.slot];
    if (fl & kHalfCycle) s.fixable = false;
    Lock& l = locks_[s.sat.index()][s.slot];
    if (!l.active) {
      l = Lock{};
      l.active = true;
      s.restarted = true;
    } else if (fl & kSlipResetMask) {
      l.epochs = 0;
      s.restarted = true;
      ++slips;
    }
    // Until it has been tracked for a while, an ambiguity does not anchor a DD block.
    s.fresh = l.epochs < options_.reference_min_lock_epochs;
    ++l.epochs;
    l.last_seen = t_rover;
  }
  return slips;
}

void DdCodeChi2::begin_block(double var_ref_m2) {
  var_ref_ = var_ref_m2;
  saa_.setZero();
  sav_.setZero();
  sa_.setZero();
  svv_ = sv_ = sw_ = 0.0;
}

void DdCodeChi2::add_row(const Eigen::Vector3d& a, double v_m, double weight) {
  saa_.noalias() += (weight * a) * a.transpose();
  sav_ += (weight * v_m) * a;
  sa_ += weight * a;
  svv_ += weight * v_m * v_m;
  sv_ += weight * v_m;
  sw_ += weight;
}

void DdCodeChi2::end_block(int dof_rows) {
  if (!(var_ref_ > 0.0) || !std::isfinite(var_ref_) || !(sw_ > 0.0)) return;
  const double gamma = 1.0 / var_ref_ + sw_;
  info_.noalias() += saa_ - sa_ * sa_.transpose() / gamma;
  u_ += sav_ - sa_ * (sv_ / gamma);
  chi2_ += svv_ - sv_ * sv_ / gamma;
  n_dd_ += dof_rows;
}

void DdCodeChi2::result(double* chi2_min, double* dof) const {
  *chi2_min = 0.0;
  *dof = 0.0;
  if (n_dd_ <= 3) return;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(info_);
  const Eigen::Vector3d dd = ldlt.vectorD();
  if (ldlt.info() == Eigen::Success && dd.minCoeff() > 1e-9 * dd.maxCoeff()) {
    *chi2_min = std::max(0.0, chi2_ - u_.dot(ldlt.solve(u_)));
    *dof = n_dd_ - 3;
  }
}

void CodeVarianceFactor::update(std::span<const SingleDifference> sd, double dt_s) {
  // The SDs' model is evaluated at the linearisation point, so v below is the code DD's
  // residual there. Every SD's code, also the ones the innovation gate will drop: those are the
  // evidence that the model is optimistic (the gate judges them against the float, which may itself
  // be off). The code-only DD least squares (DdCodeChi2) per (group, slot, band) block, against
  // each block's highest satellite.
  const References refs = select_references(sd);
  DdCodeChi2 ls;
  const int n_sd = static_cast<int>(sd.size());
  for (int ref = 0; ref < n_sd; ++ref) {
    const SingleDifference& sr = sd[ref];
    if (sr.band < 0 || sr.band >= kMaxBands || refs.code[sr.group][sr.slot][sr.band] != ref)
      continue;
    if (!(sr.var_code_m2 > 0.0) || !std::isfinite(sr.var_code_m2)) continue;
    ls.begin_block(sr.var_code_m2);
    int rows = 0;
    for (int i = 0; i < n_sd; ++i) {
      const SingleDifference& si = sd[i];
      if (i == ref || si.group != sr.group || si.slot != sr.slot || si.band != sr.band) continue;
      if (!(si.var_code_m2 > 0.0) || !std::isfinite(si.var_code_m2)) continue;
      const double v = (si.code_m - sr.code_m) - (si.model_m - sr.model_m);
      if (!std::isfinite(v)) continue;
      const Eigen::Vector3d a(sr.los[0] - si.los[0], sr.los[1] - si.los[1], sr.los[2] - si.los[2]);
      ls.add_row(a, v, 1.0 / si.var_code_m2);
      ++rows;
    }
    ls.end_block(rows);
  }
  double chi2_min = 0.0, dof = 0.0;
  ls.result(&chi2_min, &dof);
  add(chi2_min, dof, dt_s);
}

void CodeVarianceFactor::add(double chi2, double dof, double dt_s) {
  // Exponential forgetting: the sums are a window of about code_variance_time_constant_s.
  // Long enough that a handful of redundant DDs per epoch add up to tens of degrees of freedom
  // (one epoch's chi^2 / 4 exceeds 2 one time in eleven with a correct model), short enough
  // that entering a canyon shows within the window.
  const double keep = tau_s_ > 0.0 ? std::exp(-std::max(dt_s, 0.0) / tau_s_) : 0.0;
  chi2_sum_ *= keep;
  dof_sum_ *= keep;
  if (dof <= 0.0 || !std::isfinite(chi2)) return;
  chi2_sum_ += chi2;
  dof_sum_ += dof;
}

double scaled_success_rate(std::span<const double> conditional_variances, double f) {
  double success = 1.0;
  for (const double d : conditional_variances)
    success *= std::erf(1.0 / (2.0 * std::sqrt(2.0 * f * d)));
  return success;
}

double chi2_upper_quantile(int dof, double alpha) {
  if (dof <= 0) return 0.0;
  const double z = normal_upper_quantile(alpha);
  const double k = static_cast<double>(dof);
  const double t = 1.0 - 2.0 / (9.0 * k) + z * std::sqrt(2.0 / (9.0 * k));
  return k * t * t * t;
}

}  // namespace canyon::rtk
