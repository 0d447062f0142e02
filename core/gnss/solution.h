// Per-epoch position solution and per-satellite report, as every estimator stage produces them.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <cstdio>
#include <limits>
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
  kNotDifferenced,  // RTK: not in the double differences (no base signal, mask, system)
};
std::string_view to_string(SatReason r);

// What a solution is worth, worst first (so that "at least float" is a comparison). The strings
// are stable: JSON, logs and the DDS/CAN/NMEA mappings use them.
enum class NavQuality : std::uint8_t {
  kNone,           // no position
  kHold,           // the last fix propagated by the motion model (no new measurement)
  kDeadReckoning,  // propagated with inertial data
  kSingle,         // code-only single point (WLS)
  kSingleAided,    // code-only single point with NLOS aiding (CR-WLS, R-WLS, WLS-NE)
  kDgnss,          // code differential against a base
  kRtkFloat,       // carrier phase, float ambiguities
  kRtkFixed,       // carrier phase, validated integer ambiguities
};
std::string_view to_string(NavQuality q);

// A satellite's line-of-sight class as an aiding source (LiDAR map, sky camera) saw it.
enum class LosClass : std::uint8_t {
  kUnknown,    // not classified (no aiding, no position, below the horizon)
  kLos,        // line of sight
  kMultipath,  // line of sight with a reflection beside it
  kNlos,       // blocked; no reflector searched (modes that only exclude or de-weight)
  kCnlos,      // blocked, reflection found: corrected by its delay (seed A's CNLOS)
  kFnlos,      // blocked, no usable reflection: de-weighted or excluded (seed A's FNLOS)
};
std::string_view to_string(LosClass c);

// Why a solution has the quality it has (or none): a short text without allocation, e.g.
// "base: no data 12.0 s". Empty when nothing needs saying.
class ReasonText {
 public:
  void clear() { n_ = 0; }
  void set(std::string_view text) {
    n_ = static_cast<std::uint8_t>(text.size() < kCapacity ? text.size() : kCapacity);
    for (std::size_t i = 0; i < n_; ++i) buf_[i] = text[i];
  }
  template <typename... Args>
  void format(const char* fmt, Args... args) {
    const int n = std::snprintf(buf_.data(), buf_.size(), fmt, args...);
    n_ = static_cast<std::uint8_t>(n < 0 ? 0 : (n < static_cast<int>(kCapacity) ? n : kCapacity));
  }
  std::string_view view() const { return {buf_.data(), n_}; }
  bool empty() const { return n_ == 0; }
  static constexpr std::size_t kCapacity = 63;

 private:
  std::array<char, kCapacity + 1> buf_{};
  std::uint8_t n_ = 0;
};

// Carrier-phase details of an RTK solution (valid = the solution came from an RTK stage).
struct RtkDetails {
  bool valid = false;
  double ratio = 0.0;         // LAMBDA ratio test of the accepted (or last tried) attempt
  double success_rate = 0.0;  // bootstrapped success rate of the same
  double age_s = 0.0;         // rover time - base time
  int n_ambiguities = 0;      // DD ambiguities offered to AR
  int n_fixed = 0;            // of which fixed
  int base_station_id = -1;   // RTCM DF003; -1 when unknown (RINEX base)
  // The filter's averaging span, for the float's time-correlated errors (IntegrityMonitor::
  // float_variance_factor): rover time since its previous epoch and since it (re)started.
  double epoch_interval_s = 0.0;
  double filter_span_s = 0.0;
};

// Which sensor's evidence made a satellite's NLOS class (the sat log's nlos_sensor column, DDS
// SatelliteEntry.class_sensor): none (unclassified, or no camera in the classification), the
// LiDAR map, the sky camera, or both agreeing.
enum class NlosSensor : std::uint8_t { kNone, kLidar, kCamera, kBoth };

// What a report is: a satellite's signal, or one of RTK-LIO's auxiliary landmark satellites
// (seed A claim 1: a plane of the LIO's point cloud map as a ranging source; sat.prn is its row
// number 1..16 in the epoch, sat.sys means nothing, the sat log names it "L01", DDS system 'L').
// A landmark's el/az are the direction from the antenna to the plane (along its normal),
// residual_m its range residual after the epoch's solution, weight 1/(its variance plus the map's
// georeferencing variance along it), used whether it passed the float's gate (else reason
// excluded_fde); cn0 0, no class.
enum class SatKind : std::uint8_t { kSatellite, kLandmark };

struct SatReport {
  SatId sat;
  SatKind kind = SatKind::kSatellite;
  double el_rad = 0.0;
  double az_rad = 0.0;
  double cn0_dbhz = 0.0;
  double residual_m = 0.0;  // post-fit pseudorange residual (NaN when not computed)
  double weight = 0.0;      // final weight in 1/m^2 (0 when excluded)
  bool used = false;
  SatReason reason = SatReason::kUsed;
  LosClass los_class = LosClass::kUnknown;
  // Modelled NLOS excess path removed from the pseudorange (CNLOS); NaN when none.
  double nlos_delay_m = std::numeric_limits<double>::quiet_NaN();
  NlosSensor class_sensor = NlosSensor::kNone;  // who decided los_class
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
  int n_used = 0;         // satellites whose measurements are in the fix (RTKLIB's "ns")
  int n_aiding_rows = 0;  // pseudo-observations in the fit besides them (height aiding)
  int iterations = 0;
  // The broadcast ionosphere the fit applied (kOff: none, by option or in a stage without one).
  IonoSource iono_source = IonoSource::kOff;
  double chi2 = 0.0;  // weighted sum of squared post-fit residuals
  // What the solution is worth and why (set by every stage; kNone with the reason on failure).
  NavQuality quality = NavQuality::kNone;
  ReasonText reason;
  RtkDetails rtk;
  std::vector<SatReport> sats;
};

// The satellites among a solution's reports (not RTK-LIO's landmark entries).
inline int satellites_tracked(const PositionSolution& s) {
  int n = 0;
  for (const SatReport& r : s.sats) n += r.kind == SatKind::kSatellite ? 1 : 0;
  return n;
}

// The quality the outputs publish: a solution with a position whose stage set no quality (a stage
// or test written before the field) is a single-point fix; without a position it is none.
inline NavQuality published_quality(const PositionSolution& s) {
  if (s.status != SolutionStatus::kOk) return NavQuality::kNone;
  return s.quality == NavQuality::kNone ? NavQuality::kSingle : s.quality;
}

}  // namespace canyon
