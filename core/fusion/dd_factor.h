// Double-differenced pseudorange and carrier-phase factors of the fusion window (seed B
// Eq. 14-19): one factor per DD block (reference satellite w and the satellites s_1..s_n of one
// constellation group, frequency slot and band, as canyon's RTK forms them), whitened by the
// block's full DD covariance (the reference's single-difference variance correlates every row).
//
// Row k, with rho the geometric range plus Sagnac from the satellite (at the rover's transmit
// time) to the antenna (gnss_link.h) and SD = rover - base:
//   code:    r_k = (rho_k + c_k - P_k) - (rho_w + c_w - P_w)
//   carrier: r_k = (rho_k + c_k + lambda_k N_k - Phi_k) - (rho_w + c_w + lambda_w N_w - Phi_w)
// where c = the SD model less the rover's range (base range, satellite clocks, troposphere at
// each end: they do not depend on the rover position to below a millimetre over a window), P the
// SD code and Phi the SD phase in metres, N the SD ambiguity in cycles (a window state per
// satellite and slot: a reference change needs no state transformation and a slip resets one
// state, RTKLIB's and canyon's RTK EKF's layout). Eq. 19 prints the DD ambiguity as a single
// term; with SD states it is lambda_k N_k - lambda_w N_w (equal wavelengths within a block).
//
// Parameter blocks: code [pose (7), motion (9), link (4)]; carrier the same, then N_w, N_1..N_n
// (1 each). Ceres' DynamicAutoDiffCostFunction: a block's size is the epoch's satellite count.
#pragma once

#include <ceres/dynamic_autodiff_cost_function.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <span>
#include <vector>

#include "core/fusion/gnss_link.h"
#include "core/gnss/rtk/double_difference.h"

namespace canyon::fusion {

// One satellite's single difference in a DD block.
struct DdSignal {
  SatId sat;
  int slot = 0;
  Eigen::Vector3d sat_pos_ecef_m = Eigen::Vector3d::Zero();  // at the rover's transmit time
  double rest_m = 0.0;      // SD model less the rover's geometric range
  double observed_m = 0.0;  // SD code, or SD phase times the wavelength
  double wavelength_m = 0.0;
  double sigma_m = 0.0;    // of the SD observation (rover and base)
  bool restarted = false;  // its ambiguity (re)started this epoch (slip, new signal)
  bool fixable = false;    // may enter ambiguity resolution (RTK's AR mask, no half cycle)
  double el_rad = 0.0;
};

struct DdBlock {
  bool phase = false;
  DdSignal ref;
  std::vector<DdSignal> sats;
};

// The epoch's DD blocks from canyon's single differences (rtk::SingleDifference, with the
// satellite position and the rover range the RTK stage fills) by canyon's reference selection
// and DD formation. phase_sigma_ratio: SD phase sigma = SD code sigma / ratio (seed B's k_psi,
// a weight ratio); <= 0 keeps the SDs' own phase variance.
std::vector<DdBlock> dd_blocks(std::span<const rtk::SingleDifference> sd, double phase_sigma_ratio);

// The block's whitening: L^-1 of the Cholesky factor of its DD covariance diag(sigma_k^2) +
// sigma_w^2 1 1^T, so that sqrt_info^T sqrt_info is the covariance's inverse.
Eigen::MatrixXd dd_block_sqrt_information(const DdBlock& block);

// Shared by both factors: the whitened residuals of one block given the ambiguity terms (zero for
// code).
class DdBlockCost {
 public:
  explicit DdBlockCost(const EpochLink& link, const DdBlock& block);

  int rows() const { return static_cast<int>(block_.sats.size()); }
  const DdBlock& block() const { return block_; }
  // sqrt_info^T sqrt_info = the DD covariance's inverse.
  const Eigen::MatrixXd& sqrt_information() const { return sqrt_info_; }

  template <typename T>
  void residuals(const T* pose, const T* motion, const T* link, const T* amb_ref,
                 const T* const* amb, T* out) const {
    Eigen::Matrix<T, 3, 1> ant;
    antenna_ecef<T>(link_, pose, motion, link, &ant, nullptr);
    auto sd_residual = [&](const DdSignal& s, const T* n) {
      T r = geo::geometric_range<T>(s.sat_pos_ecef_m, ant) + T(s.rest_m - s.observed_m);
      if (n != nullptr) r += T(s.wavelength_m) * n[0];
      return r;
    };
    const T r_ref = sd_residual(block_.ref, amb_ref);
    const int n = rows();
    Eigen::Matrix<T, Eigen::Dynamic, 1> r(n);
    for (int k = 0; k < n; ++k) {
      r(k) =
          sd_residual(block_.sats[static_cast<std::size_t>(k)], amb == nullptr ? nullptr : amb[k]) -
          r_ref;
    }
    Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, 1>>(out, n) = sqrt_info_.cast<T>() * r;
  }

 private:
  EpochLink link_;
  DdBlock block_;
  Eigen::MatrixXd sqrt_info_;
};

class DdPseudorangeFactor {
 public:
  DdPseudorangeFactor(const EpochLink& link, const DdBlock& block) : cost_(link, block) {}
  template <typename T>
  bool operator()(const T* const* p, T* residual) const {
    cost_.residuals<T>(p[0], p[1], p[2], nullptr, nullptr, residual);
    return true;
  }
  static ceres::CostFunction* create(const EpochLink& link, const DdBlock& block);

 private:
  DdBlockCost cost_;
};

class DdCarrierFactor {
 public:
  DdCarrierFactor(const EpochLink& link, const DdBlock& block) : cost_(link, block) {}
  template <typename T>
  bool operator()(const T* const* p, T* residual) const {
    cost_.residuals<T>(p[0], p[1], p[2], p[3], p + 4, residual);
    return true;
  }
  static ceres::CostFunction* create(const EpochLink& link, const DdBlock& block);

 private:
  DdBlockCost cost_;
};

}  // namespace canyon::fusion
