// Broadcast ephemeris store: selection by time/health/IODE and satellite position, velocity, clock.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "core/gnss/types.h"

namespace canyon {

// Satellite state at a transmission time, in the ECEF frame of that time (WGS84; PZ-90 and
// CGCS2000 are taken as WGS84 at the metre-free level of broadcast orbits).
struct SatState {
  Eigen::Vector3d pos_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d vel_m_s = Eigen::Vector3d::Zero();
  double clock_bias_s = 0.0;  // includes the relativistic eccentricity term, excludes TGD
  double clock_drift_s_s = 0.0;
  double variance_m2 = 0.0;  // signal-in-space variance from URA/SISA (or a default)
  double iode = -1.0;        // issue of data of the ephemeris used
  bool healthy = true;
};

class EphemerisStore {
 public:
  EphemerisStore() = default;
  explicit EphemerisStore(NavData nav);

  // Adds ephemerides (e.g. from another nav file or a live stream); duplicates are ignored. The
  // first file's ionosphere coefficients of each kind are kept (files merge, nothing replaces).
  void add(const NavData& nav);
  // A live stream's newest broadcast ionosphere: each valid set replaces the held one.
  void update_iono(const KlobucharParams& gps, const KlobucharParams& bds,
                   const KlobucharParams& qzss);

  // The ephemeris valid for `t` (GPST) whose toe is nearest, healthy ones first; null if none
  // is within the system's validity window (GPS/QZS 2 h + fit, GAL 4 h, BDS 1 h, GLO 30 min).
  // With iode >= 0, only that issue of data is accepted.
  const KeplerEphemeris* select_kepler(SatId sat, GnssTime t, double iode = -1.0) const;
  const GlonassEphemeris* select_glonass(SatId sat, GnssTime t) const;

  // Satellite state at transmission time t_tx (GPST). nullopt when no usable ephemeris.
  std::optional<SatState> compute(SatId sat, GnssTime t_tx, double iode = -1.0) const;

  // Group delay to add to the clock-corrected pseudorange model, in seconds, for the signal
  // band digit (RINEX code) used: GPS/QZS TGD scaled by (f1/f)^2, GAL BGD, BDS TGD1/TGD2.
  double group_delay_s(SatId sat, GnssTime t, int band) const;

  const KlobucharParams& gps_iono() const { return nav_.gps_iono; }
  const KlobucharParams& bds_iono() const { return nav_.bds_iono; }
  const KlobucharParams& qzss_iono() const { return nav_.qzss_iono; }
  int leap_seconds() const { return nav_.leap_seconds; }
  const NavData& nav() const { return nav_; }

 private:
  void index();
  NavData nav_;
  // Per SatId::index(): indices into nav_.kepler / nav_.glonass sorted by toe.
  std::vector<std::vector<int>> kepler_by_sat_;
  std::vector<std::vector<int>> glonass_by_sat_;
};

// The broadcast health says "use it": zero, or for QZSS zero but for the L1C/A-only LSB.
bool kepler_healthy(const KeplerEphemeris& eph);

// Pure orbit functions, exposed for tests.
SatState kepler_state(const KeplerEphemeris& eph, GnssTime t_tx);
SatState glonass_state(const GlonassEphemeris& eph, GnssTime t_tx);

}  // namespace canyon
