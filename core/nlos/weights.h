// NLOS classes, the four solution modes of the seed's Table 1 and the remodeling weights
// (seed Eq. 11, claim 12).
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

#include "core/gnss/solution.h"
#include "core/gnss/types.h"
#include "core/gnss/weighting.h"
#include "core/nlos/camera_nlos.h"
#include "core/vision/sky_classify.h"

namespace canyon {

enum class NlosClass : std::uint8_t {
  kUnknown,  // not classified (no map, no ephemeris, below the horizon)
  kLos,      // the map does not block the direct path
  kNlos,     // blocked; reflector not searched (modes wls-ne and r-wls)
  kCnlos,    // blocked, reflector found: corrected NLOS
  kFnlos,    // blocked, no reflector found: failed-correction NLOS
};
// "UNKNOWN", "LOS", "NLOS", "CNLOS", "FNLOS" (sat-log column values).
std::string_view to_string(NlosClass c);
// The class as the estimator interface reports it (SatReport::los_class).
LosClass to_los_class(NlosClass c);
inline bool is_nlos(NlosClass c) {
  return c == NlosClass::kNlos || c == NlosClass::kCnlos || c == NlosClass::kFnlos;
}

enum class NlosMode : std::uint8_t {
  kWls,    // "wls": no aiding
  kWlsNe,  // "wls-ne": every detected NLOS excluded (weight 0)
  kRWls,   // "r-wls": every detected NLOS re-weighted with K_w
  kCrWls,  // "cr-wls": NLOS with a reflector corrected by its excess delay, the rest re-weighted
};
std::string_view to_string(NlosMode m);  // "wls", "wls-ne", "r-wls", "cr-wls"
std::optional<NlosMode> nlos_mode_from_string(std::string_view s);

// Eq. 11 as a factor on the Eq. 12 weight 1 / (sigma^2 f(el, C/N0)) that the WLS stage applies
// itself: 1 for LOS and CNLOS, K_w for FNLOS (and for any NLOS in r-wls), 0 for NLOS in wls-ne,
// 1 for everything in wls.
// k_c scales CNLOS in cr-wls (the seed: 1, corrected signals weigh as LOS).
double nlos_weight_scale(NlosMode mode, NlosClass c, double k_w, double k_c = 1.0);
// Metres to subtract from the pseudorange: the excess delay of a CNLOS satellite in cr-wls,
// NaN otherwise (the WLS stage's "no correction").
double nlos_correction_m(NlosMode mode, NlosClass c, double delay_m);
// The complete Eq. 11 weight in 1/m^2 (for logs and the sky plot): the scale over the Eq. 12
// variance.
double nlos_weight_per_m2(const WeightingOptions& w, NlosMode mode, NlosClass c, double k_w,
                          double el_rad, double cn0_dbhz);

// Per-satellite outcome of one epoch.
struct NlosSatResult {
  SatId sat;
  NlosClass cls = NlosClass::kUnknown;
  double az_rad = NAN;
  double el_rad = NAN;
  double blocked_m = NAN;         // distance along the direct ray to the first blocked search point
  double delay_m = NAN;           // excess path of the reflection (CNLOS), NaN otherwise
  double reflector_path_m = NAN;  // antenna -> reflection point
  double cn0_dbhz = 0.0;          // of the ranging signal (0 unknown)
  // Learned LOS level at this elevation minus cn0_dbhz (blocked signals in cr-wls; NaN while
  // the level is unknown): above NlosOptions::max_reflection_loss_db the signal is FNLOS.
  double cn0_deficit_db = NAN;
  // Which sensor's evidence made cls (kNone while unclassified), the camera's class (kUnknown
  // when no mask was looked at) and the margin it used (NaN then).
  NlosSensor decided_by = NlosSensor::kNone;
  vision::SkyClass sky = vision::SkyClass::kUnknown;
  double sky_margin_px = NAN;
  // Reflector candidates of the map that the camera's skyline rejected (SkylineModel; cr-wls
  // with a mask): the search went on to the next, FNLOS when none was left.
  int reflectors_rejected = 0;
  double weight_scale = 1.0;  // what went into SppAiding
  double correction_m = NAN;  // what went into SppAiding
};

// Fills the SppAiding spans (kMaxSatIndex long, indexed by SatId::index()) for `mode` from the
// classified satellites; entries of satellites not in `sats` are left alone. Also writes the
// weight_scale / correction_m fields of `sats`.
void fill_nlos_aiding(NlosMode mode, double k_w, std::span<NlosSatResult> sats,
                      std::span<double> weight_scale, std::span<double> correction_m,
                      double k_c = 1.0);

}  // namespace canyon
