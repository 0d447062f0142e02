// The single-point pseudorange model's satellite side, shared by the WLS stage and by the error
// analysis at a known receiver position (pseudorange_errors_at): satellite state at transmission,
// carrier frequency, group delay, broadcast ionosphere; and the pseudorange errors themselves.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <span>
#include <vector>

#include "core/gnss/atmosphere.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/solution.h"
#include "core/gnss/types.h"
#include "core/time/gnss_time.h"

namespace canyon {

// Receiver clock unknown of a constellation in single-point positioning: GPS and QZSS share one
// (QZSST = GPST, the same L1 C/A design), GLONASS, Galileo and BeiDou have their own; -1 for the
// constellations single-point positioning does not use.
int receiver_clock_index(Constellation c);
inline constexpr int kReceiverClocks = 4;

// The bands (RINEX digits) the WLS stage ranges with, in order of preference: GPS/QZSS L1, L5,
// L2; Galileo E1, E5a, E5b, E6; BeiDou B1I (stored as band 2), B3I (the D1/D2 clock's own
// signal: no group delay), B2I, then B1C and B2a (a triple-band receiver without B1I; their
// group delay against the D1/D2 clock is not broadcast there and stays uncorrected, a few ns, as
// RTKLIB leaves it); GLONASS G1.
std::span<const int> single_point_bands(Constellation c);
// The signal of the first preferred band with a pseudorange. Null when none.
const SignalObs* primary_signal(const SatObs& s);

struct SatAtTransmit {
  SatState st;    // at the transmission time on the satellite clock
  GnssTime t_tx;  // transmission time (GPST)
  double freq_hz = 0.0;
  double tgd_m = 0.0;  // broadcast group delay of the signal's band (0 when none is broadcast)
};

// The satellite as a pseudorange of `sig` received at t_rx sees it. kUsed when usable, else
// kNoEphemeris, kUnhealthy or kBadClock.
SatReason satellite_at_transmit(const EphemerisStore& eph, SatId sat, const SignalObs& sig,
                                GnssTime t_rx, SatAtTransmit* out);

// Broadcast ionospheric group delay in metres on freq_hz for a satellite of `sys` at (az, el):
// BeiDou on the BDS coefficients when broadcast, every other satellite (and BeiDou without them)
// on the GPS-model set of `iono`.
double broadcast_iono_delay_m(const BroadcastIono& iono, Constellation sys, GnssTime t,
                              double lat_rad, double lon_rad, double az_rad, double el_rad,
                              double freq_hz);

// ---- Pseudorange errors at a known position ----
//
// error = pseudorange - (geometric range + Sagnac - c dt_sat + TGD + iono + tropo) - clock, with
// the satellite side as the WLS stage models it and the receiver clock of each clock group the
// median of (pseudorange - model) over the group's reference satellites: those flagged in
// `clock_reference` (e.g. model-LOS) when given, else those at or above clock_min_elevation_rad.
// With fewer than clock_min_satellites references the group's errors are NaN, or, with
// clock_fallback_to_all, its clock is the median over all of its satellites. What remains is each
// signal's own error (noise, multipath, NLOS delay) minus the references' median one: an NLOS
// reference moves the clock by part of its delay (in a street with mostly NLOS signals the
// fallback shifts every error by metres), so the references should be the clean ones.
struct PseudorangeErrorOptions {
  double clock_min_elevation_rad = 0.5236;  // 30 deg
  int clock_min_satellites = 3;
  bool clock_fallback_to_all = true;
  // When finite: the receiver clock (c x bias, metres, every group), e.g. the simulator's own
  // rover_clock.csv; nothing is estimated and no satellite is a reference.
  double known_clock_m = std::numeric_limits<double>::quiet_NaN();
  bool iono_correction = true;
  bool tropo_correction = true;
};

struct PseudorangeError {
  SatId sat;
  int band = 0;  // RINEX band digit of the signal ranged with
  double el_rad = 0.0;
  double az_rad = 0.0;
  double cn0_dbhz = 0.0;
  double error_m = 0.0;  // NaN when the satellite or its group's clock is unusable
  SatReason reason = SatReason::kUsed;
  bool clock_reference = false;  // among the satellites that set its group's clock
};

// One entry per satellite of `epoch` with a primary signal (single_point_bands); returns the
// number with a finite error. `clock_reference`, when not empty, is indexed by SatId::index().
int pseudorange_errors_at(const ObsEpoch& epoch, const EphemerisStore& eph,
                          const Eigen::Vector3d& receiver_ecef_m,
                          const PseudorangeErrorOptions& options,
                          std::span<const bool> clock_reference,
                          std::vector<PseudorangeError>* out);

}  // namespace canyon
