// The RTK front end without a filter: single differences rover - base per satellite and slot,
// the satellites' geometry, cycle-slip detection on both receivers and the lock bookkeeping of
// every (satellite, slot) signal, and the code's a-posteriori variance factor. RtkStage's DD EKF
// and the fusion window (core/fusion/sliding_window.h) both take their SDs from it, so that in the
// window modes the ambiguities are held in one place only (the window's states).
//
//  - form(): the SDs at a linearisation position (the model's SD, satellite positions at the
//    rover's transmit time, elevation and AR masks, code and phase variances; see rtk_stage.h
//    for the method). Satellites excluded by configuration or classified NLOS by the aiding
//    (weight_scale < 1) are left out and their signals forgotten (dropped_sats() lists them, in
//    order): while out their phase goes unchecked, so they restart when they return.
//  - track(): LLI bit 0, the Doppler-predicted phase, the geometry-free jump, gaps and code
//    changes (cycle_slip.h) on rover and base restart a signal (SingleDifference::restarted);
//    LLI bit 1 (half cycle) takes it out of AR (fixable = false); a signal unseen for longer than
//    slip.max_gap_s is forgotten; `fresh` marks signals restarted fewer than
//    reference_min_lock_epochs epochs ago (they anchor a DD block only when no settled one is
//    there, select_references).
//  - restart(): a consumer's innovation test (the EKF's gate, the window's prediction gate) found
//    a slip no detector saw: the signal's lock count starts again.
// Pure and allocation-free after construction.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "core/estimator/stage.h"
#include "core/gnss/rtk/cycle_slip.h"
#include "core/gnss/rtk/double_difference.h"
#include "core/gnss/rtk/lambda.h"
#include "core/gnss/weighting.h"

namespace canyon::rtk {

struct SdFrontEndOptions {
  bool use_gps = true;
  bool use_galileo = true;
  bool use_beidou = true;
  bool use_qzss = true;
  int frequencies = 2;
  double elevation_mask_rad = 0.2618;
  WeightingOptions code_weighting;
  double phase_sigma_a_m = 0.003;
  double phase_sigma_b_m = 0.003;
  double ar_elevation_mask_rad = 0.2618;
  int reference_min_lock_epochs = 10;
  SlipOptions slip;
  std::vector<SatId> excluded_sats;
};

// One satellite of the epoch's SDs: elevation, azimuth, line of sight, the aiding's scale.
struct SatGeometry {
  SatId sat;
  double el_rad = 0.0, az_rad = 0.0;
  Eigen::Vector3d los = Eigen::Vector3d::Zero();
  double aiding_scale = 1.0;
};

class SdFrontEnd {
 public:
  explicit SdFrontEnd(const SdFrontEndOptions& options);

  // Forgets every signal and the slip detectors' history.
  void reset();
  // Forgets every signal's lock (each restarts when next seen); the slip detectors keep theirs.
  void forget_locks();
  // The epoch's SDs at rover_ecef_m (ctx.rover, ctx.base, ctx.ephemerides non-null); false when
  // rover and base share no usable satellite.
  bool form(const EpochContext& ctx, const Eigen::Vector3d& base_ecef_m,
            const Eigen::Vector3d& rover_ecef_m);
  // Slip detection and lock bookkeeping of the SDs form() made (restarted, fresh, fixable).
  // Returns the number of signals restarted by a slip (not counting new signals).
  int track(GnssTime t_rover, GnssTime t_base);
  // An innovation test found a slip the detectors missed: the signal's lock starts again.
  void restart(SatId sat, int slot);
  // The signal is not held by the consumer after all (its state could not be added).
  void forget(SatId sat, int slot);

  std::span<SingleDifference> single_differences() { return sd_; }
  std::span<const SingleDifference> single_differences() const { return sd_; }
  std::span<const SatGeometry> geometry() const { return geo_; }
  // Satellites whose signals form() dropped this epoch (excluded or NLOS), in order.
  std::span<const int> dropped_sats() const { return dropped_; }
  bool excluded(int sat_index) const {
    return sat_index >= 0 && sat_index < kMaxSatIndex &&
           excluded_[static_cast<std::size_t>(sat_index)];
  }
  const SdFrontEndOptions& options() const { return options_; }

 private:
  struct Lock {
    bool active = false;
    GnssTime last_seen;
    int epochs = 0;  // since the last (re)start
  };
  SdFrontEndOptions options_;
  CycleSlipDetector rover_slips_;
  CycleSlipDetector base_slips_;
  std::array<bool, kMaxSatIndex> excluded_{};
  std::array<std::array<Lock, kMaxFrequencies>, kMaxSatIndex> locks_{};
  std::vector<SingleDifference> sd_;
  std::vector<SatGeometry> geo_;
  std::vector<int> sd_geo_;  // SD -> geo_ index
  std::vector<int> dropped_;
  std::vector<SlipInput> rover_slip_in_, base_slip_in_;
  std::vector<std::uint8_t> rover_flags_, base_flags_;
  std::array<int, kMaxSatIndex> base_index_{};
};

// The code-only DD least squares behind CodeVarianceFactor, block by block (one reference per
// (group, slot, band)): with R = diag(s_i) + s_r 1 1^T, Sherman-Morrison gives each block's
// information N = A^T R^-1 A, u = A^T R^-1 v and v^T R^-1 v in O(rows), and chi^2_min = v^T R^-1 v
// - u^T N^-1 u is the chi^2 at the least-squares position. Rows: a = los_ref - los_i, v the DD
// residual, weight 1 / (SD variance).
class DdCodeChi2 {
 public:
  void begin_block(double var_ref_m2);
  void add_row(const Eigen::Vector3d& a, double v_m, double weight);
  // Closes the block; `dof_rows` of its rows count as degrees of freedom. A block without a
  // positive reference variance or any weight adds nothing.
  void end_block(int dof_rows);
  // chi^2 at the least-squares position and its degrees of freedom; (0, 0) without three
  // independent directions (a street's strip of sky can leave one unseen) or with <= 3 rows.
  void result(double* chi2_min, double* dof) const;

 private:
  Eigen::Matrix3d info_ = Eigen::Matrix3d::Zero();
  Eigen::Vector3d u_ = Eigen::Vector3d::Zero();
  double chi2_ = 0.0;
  int n_dd_ = 0;
  double var_ref_ = 0.0;
  Eigen::Matrix3d saa_ = Eigen::Matrix3d::Zero();
  Eigen::Vector3d sav_ = Eigen::Vector3d::Zero(), sa_ = Eigen::Vector3d::Zero();
  double svv_ = 0.0, sv_ = 0.0, sw_ = 0.0;
};

// The code's a-posteriori variance factor (RtkStage's wrong-fix protection, rtk_stage.h): the
// chi^2 per degree of freedom of each epoch's code-only DD least squares over every SD,
// accumulated with exponential forgetting (time constant tau_s; 0 = this epoch alone). A factor
// f > 1 says the code model behind the float ambiguities' covariance is optimistic by f; the
// success rate of an AR attempt is then that of Qa scaled by f (scaled_success_rate).
class CodeVarianceFactor {
 public:
  explicit CodeVarianceFactor(double tau_s) : tau_s_(tau_s) {}
  void reset() { chi2_sum_ = dof_sum_ = 0.0; }
  // One epoch's SDs (their model at the linearisation point), dt_s after the previous one.
  void update(std::span<const SingleDifference> sd, double dt_s);
  // One epoch's chi^2 and degrees of freedom computed elsewhere (the fusion window's, over the
  // code it weighted), dt_s after the previous one; dof <= 0 only forgets.
  void add(double chi2, double dof, double dt_s);
  double factor() const { return dof_sum_ > 0.0 ? chi2_sum_ / dof_sum_ : 0.0; }
  double dof() const { return dof_sum_; }

 private:
  double tau_s_;
  double chi2_sum_ = 0.0;
  double dof_sum_ = 0.0;
};

// Bootstrapped success rate of the decorrelated conditional variances d_i (LambdaSolver's) with
// Qa scaled by f: prod erf(1 / (2 sqrt(2 f d_i))).
double scaled_success_rate(std::span<const double> conditional_variances, double f);

// Upper alpha-quantile of chi^2 with dof degrees of freedom (Wilson-Hilferty: within 1 % of the
// exact quantile for dof >= 3 at the tails of the wrong-fix tests); 0 for dof <= 0.
double chi2_upper_quantile(int dof, double alpha);

}  // namespace canyon::rtk
