// Seed B's GNSS-VI initialization (section D.2, Eq. 23-29): the 4-DOF link (yaw and translation)
// between the visual-inertial window's gravity-aligned local frame and ENU, from the window's own
// GNSS epochs, before the window's first solve.
//
// Two steps:
//  1. The position set (Eq. 27): the antenna's positions at the K epochs, estimated together from
//     the epochs' DD pseudoranges and DD carrier phases. The carrier of one signal keeps one
//     ambiguity while its lock lasts (Eq. 24); Eq. 25 removes it with the left null space of the
//     ones vector. Here each lock's SD ambiguity is an unknown of the same least squares and is
//     eliminated from the normal equations (a Schur complement): that is the null-space
//     projection of Eq. 25-28 (the projected rows and their covariance G Sigma G^T of Eq. 28
//     give the same normal equations for the positions), and it also handles locks that start
//     or end inside the window and DD blocks whose reference changes. With rover and base
//     single differences the DD of SD ambiguities leaves one common ambiguity per DD block set
//     unobserved: a weak prior (ambiguity_prior_sigma_m) pins it without information on the
//     positions. Rows are whitened by the DD block's covariance (the reference's SD variance
//     correlates them) and re-weighted by a Cauchy IRLS on their whitened residuals: a reflected
//     signal's carrier follows its changing excess path and its code is long, and both leave.
//     The velocity set of Eq. 27 (Doppler) does not share a state with the positions: it is the
//     per-epoch Doppler velocity of the code WLS (spp.h), passed in with the epoch.
//  2. The alignment (Eq. 29): yaw psi and translation t minimizing
//        sum_k w_p |P_k - R(psi) p_k - t|^2 + w_v |V_k - R(psi) v_k|^2
//     over the GNSS positions P_k / velocities V_k (ENU) and the local frame's antenna positions
//     p_k / velocities v_k (the caller applies the lever arm: p_b + R p_r^b, v_b + R [w]x p_r^b);
//     closed form, then a Cauchy IRLS on the standardized residuals.
// The conventional initialization (the seed's baseline, Table 4) is the same alignment on the
// epochs' code WLS positions alone.
// Pure; allocates (it runs once per window start, not per epoch).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/common/param_spec.h"
#include "core/common/result.h"
#include "core/fusion/dd_factor.h"

namespace canyon::fusion {

struct GnssViInitOptions {
  double cauchy_c = 2.385;     // of the whitened rows and the alignment's residuals (unit sigma)
  double max_iterations = 10;  // whole
  double ambiguity_prior_sigma_m = 1.0e3;
  double min_epochs = 3;    // whole
  bool use_carrier = true;  // false: the position set from DD code alone
  bool is_valid(std::string* error) const;
};

// The options' keys, units and ranges (is_valid checks them).
std::span<const ParamSpec<GnssViInitOptions>> gnss_vi_init_params();

// One GNSS epoch of the window.
struct GnssInitEpoch {
  std::int64_t t_ns = 0;
  Eigen::Vector3d lin_ecef_m = Eigen::Vector3d::Zero();  // the code WLS: the first guess
  std::vector<DdBlock> blocks;                           // dd_blocks() of the epoch's SDs
};

struct PositionSet {
  std::vector<Eigen::Vector3d> ecef_m;       // per epoch
  std::vector<Eigen::Matrix3d> cov_ecef_m2;  // per epoch, marginal
  int code_rows = 0, carrier_rows = 0, ambiguities = 0;
  int rows_downweighted = 0;  // Cauchy weight below 0.5 at the end
  int iterations = 0;
};

// Eq. 27's position set. Fails when fewer than min_epochs epochs have a DD block, or the normal
// equations are singular (no code in some epoch).
Result<PositionSet> estimate_position_set(std::span<const GnssInitEpoch> epochs,
                                          const GnssViInitOptions& options);

struct AlignmentSample {
  Eigen::Vector3d gnss_enu_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d local_m = Eigen::Vector3d::Zero();
  double position_sigma_m = 0.0;  // of the difference (both sides); <= 0: positions not used
  Eigen::Vector3d gnss_vel_enu_m_s = Eigen::Vector3d::Zero();
  Eigen::Vector3d local_vel_m_s = Eigen::Vector3d::Zero();
  double velocity_sigma_m_s = 0.0;  // <= 0: velocities not used
};

struct LinkAlignment {
  double yaw_rad = 0.0;  // local -> ENU, about up
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
  double position_rms_m = 0.0, velocity_rms_m_s = 0.0;  // after the alignment, weighted rows
  int positions = 0, velocities = 0;
};

// Eq. 29. Fails without at least two positions or one velocity with horizontal extent.
Result<LinkAlignment> align_yaw_translation(std::span<const AlignmentSample> samples,
                                            const GnssViInitOptions& options);

}  // namespace canyon::fusion
