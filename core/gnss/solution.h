// Per-epoch position solution and per-satellite report, as every estimator stage produces them.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string_view>
#include <vector>

#include "core/gnss/types.h"

namespace canyon {

enum class SolutionStatus : std::uint8_t {
  kOk,              // converged solution with covariance
  kNoObservations,  // empty epoch
  kTooFewSignals,   // fewer usable signals than unknowns
  kNotConverged,    // iterations exhausted
  kSingular,        // geometry matrix rank-deficient
};
std::string_view to_string(SolutionStatus s);

// Why a satellite was or was not used in an epoch. Stable strings: they go into logs and CSV.
enum class SatReason : std::uint8_t {
  kUsed,            // used with its model weight
  kDownweighted,    // used, weight reduced by the robust estimator
  kExcludedFde,     // excluded by fault detection and exclusion (residual test)
  kNoEphemeris,     // no valid broadcast ephemeris for this time
  kUnhealthy,       // ephemeris says unhealthy
  kLowElevation,    // below the elevation mask
  kLowCn0,          // below the C/N0 mask
  kNoPseudorange,   // signal has no pseudorange
  kSystemDisabled,  // constellation not selected
  kBadClock,        // satellite clock/position could not be computed
  kNlosExcluded,    // excluded as NLOS by an aiding source (LiDAR, camera)
};
std::string_view to_string(SatReason r);

struct SatReport {
  SatId sat;
  double el_rad = 0.0;
  double az_rad = 0.0;
  double cn0_dbhz = 0.0;
  double residual_m = 0.0;  // post-fit pseudorange residual (NaN when not computed)
  double weight = 0.0;      // final weight in 1/m^2 (0 when excluded)
  bool used = false;
  SatReason reason = SatReason::kUsed;
};

struct PositionSolution {
  GnssTime t;  // receiver time tag corrected by the estimated clock (GPST)
  SolutionStatus status = SolutionStatus::kNoObservations;
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d vel_ecef_m_s = Eigen::Vector3d::Zero();
  bool has_velocity = false;
  Eigen::Matrix3d cov_ecef_m2 = Eigen::Matrix3d::Zero();  // position covariance, ECEF
  Eigen::Matrix3d cov_enu_m2 = Eigen::Matrix3d::Zero();   // same, rotated to local ENU
  Eigen::Matrix3d vel_cov_ecef_m2_s2 = Eigen::Matrix3d::Zero();
  // Receiver clock bias per constellation in metres (index = Constellation); NaN when unused.
  std::array<double, 7> clock_bias_m{};
  double clock_drift_m_s = 0.0;
  double gdop = 0.0, pdop = 0.0, hdop = 0.0, vdop = 0.0;
  int n_used = 0;
  int iterations = 0;
  double chi2 = 0.0;  // weighted sum of squared post-fit residuals
  std::vector<SatReport> sats;
};

}  // namespace canyon
