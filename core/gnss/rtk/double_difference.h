// Signal selection, single differences (rover - base) and double differences per constellation.
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "core/gnss/types.h"

namespace canyon::rtk {

// Frequency slots of the RTK filter (RINEX 3 codes, most preferred first; the same code must be
// tracked at rover and base, since codes of one band may differ by a quarter cycle):
//   slot 0: GPS/QZS L1 C/A (1C 1X 1W 1P), GAL E1 (1C 1X 1B), BDS B1I (2I 2X)
//   slot 1: GPS L2 P(Y)/semicodeless, then L2C (2W 2P 2L 2X 2S 2C), QZS L2C then L5 (2L 2X 5Q 5X),
//           GAL E5b then E5a (7Q 7X 7I 5Q 5X 5I), BDS B2I then B3I (7I 7X 7D 6I 6X)
inline constexpr int kMaxFrequencies = 2;

// Constellation groups that get their own reference satellite. QZSS is kept apart from GPS: the
// inter-system bias between them is zero only for matching receiver pairs. GLONASS is not
// processed: its FDMA carriers make DD ambiguities non-integer unless the inter-frequency
// phase biases of both receivers are calibrated (different firmware/brands differ by up to
// ~0.1 cycle per frequency channel), and the reference data here fix without it.
enum class RtkGroup : std::uint8_t { kGps, kGalileo, kBeidou, kQzss };
inline constexpr int kGroupCount = 4;
// -1 for a constellation the filter does not process (GLONASS, SBAS, NavIC).
int group_of(Constellation c);

// The signal of `sat` used for frequency slot f: the first preferred code present in both
// rover and base with a finite phase and pseudorange; -1 when none. Sets *rover_index and
// *base_index to the SignalObs indices.
bool select_signal(const SatObs& rover, const SatObs& base, int slot, int* rover_index,
                   int* base_index);

// One satellite, one frequency slot: rover minus base. Observed SDs in metres (phase times
// wavelength); the model is the SD of geometric range minus satellite clock plus troposphere
// evaluated at each receiver's own transmit time.
struct SingleDifference {
  SatId sat;
  int group = 0;
  int slot = 0;
  int band = 0;  // RINEX band digit of the signal: DDs pair only equal bands (one wavelength)
  double el_rad = 0.0;
  double wavelength_m = 0.0;
  double phase_m = 0.0;       // lambda (phi_rover - phi_base)
  double code_m = 0.0;        // P_rover - P_base
  double model_m = 0.0;       // modelled SD of range - c dts + tropo at the linearisation point
  double var_phase_m2 = 0.0;  // variance of the SD phase (both receivers)
  double var_code_m2 = 0.0;   // variance of the SD code
  bool phase_ok = false;      // phase usable in the float filter
  bool code_ok = false;
  bool fixable = false;         // phase may enter ambiguity resolution
  bool fresh = false;           // ambiguity (re)started recently (reference_min_lock_epochs)
  bool restarted = false;       // ambiguity (re)started this epoch (slip, new signal)
  int amb_state = -1;           // filter state of this SD ambiguity (cycles)
  std::array<double, 3> los{};  // rover -> satellite unit vector (for the DD Jacobian)
  // For the fusion window's factors (core/fusion/dd_factor.h, doppler_factor.h), which
  // evaluate the rover's range at their own states: the satellite at the rover's transmit time
  // (ECEF), the rover's range to it at the linearisation point (model_m less this does not
  // depend on the rover position), the satellite's clock drift and the rover's Doppler.
  std::array<double, 3> sat_pos_m{};
  std::array<double, 3> sat_vel_m_s{};
  double sat_clock_drift_s_s = 0.0;
  double rover_range_m = 0.0;
  double rover_doppler_hz = 0.0;  // NaN when the rover gave none
};

// A double difference sd[sat] - sd[ref] of one kind.
struct DoubleDifference {
  int ref = -1;  // index into the SD array
  int sat = -1;
  bool phase = false;
  double observed_m = 0.0;  // DD of the observations
  double model_m = 0.0;     // DD of the model (no ambiguity term)
};

// Reference per (group, slot, band): the highest-elevation satellite with a usable observation
// of that kind (phase for phase, code for code) — seed B Eq. 3-6. -1 where there is none. For
// phase, satellites whose ambiguity did not just restart come first: a reference with a fresh
// ambiguity would make every DD ambiguity of its block uncertain, so one slip would cost the
// fix. The
// band is part of the key because one slot may hold two bands in one constellation (BDS-2
// satellites give B2I in slot 1, BDS-3 ones only B3I), and a DD across wavelengths has no
// integer ambiguity.
inline constexpr int kMaxBands = 10;
struct References {
  using Table = std::array<std::array<std::array<int, kMaxBands>, kMaxFrequencies>, kGroupCount>;
  Table phase{};
  Table code{};
};
References select_references(std::span<const SingleDifference> sd);

// Every DD against the references: phase rows first (group, slot order), then code rows.
// Returns the number written (at most out.size()).
int form_double_differences(std::span<const SingleDifference> sd, const References& refs,
                            std::span<DoubleDifference> out);

}  // namespace canyon::rtk
