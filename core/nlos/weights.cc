// NLOS classes, solution modes and the remodeling weights (seed Eq. 11).
#include "core/nlos/weights.h"

namespace canyon {

std::string_view to_string(NlosClass c) {
  switch (c) {
    case NlosClass::kLos:
      return "LOS";
    case NlosClass::kNlos:
      return "NLOS";
    case NlosClass::kCnlos:
      return "CNLOS";
    case NlosClass::kFnlos:
      return "FNLOS";
    case NlosClass::kUnknown:
      break;
  }
  return "UNKNOWN";
}

std::string_view to_string(NlosMode m) {
  switch (m) {
    case NlosMode::kWls:
      return "wls";
    case NlosMode::kWlsNe:
      return "wls-ne";
    case NlosMode::kRWls:
      return "r-wls";
    case NlosMode::kCrWls:
      return "cr-wls";
  }
  return "wls";
}

std::optional<NlosMode> nlos_mode_from_string(std::string_view s) {
  for (NlosMode m : {NlosMode::kWls, NlosMode::kWlsNe, NlosMode::kRWls, NlosMode::kCrWls}) {
    if (to_string(m) == s) return m;
  }
  return std::nullopt;
}

double nlos_weight_scale(NlosMode mode, NlosClass c, double k_w, double k_c) {
  if (mode == NlosMode::kWls || !is_nlos(c)) return 1.0;
  switch (mode) {
    case NlosMode::kWlsNe:
      return 0.0;
    case NlosMode::kRWls:
      return k_w;
    case NlosMode::kCrWls:
      return c == NlosClass::kCnlos ? k_c : k_w;
    case NlosMode::kWls:
      break;
  }
  return 1.0;
}

double nlos_correction_m(NlosMode mode, NlosClass c, double delay_m) {
  if (mode == NlosMode::kCrWls && c == NlosClass::kCnlos && std::isfinite(delay_m)) {
    return delay_m;
  }
  return NAN;
}

double nlos_weight_per_m2(const WeightingOptions& w, NlosMode mode, NlosClass c, double k_w,
                          double el_rad, double cn0_dbhz) {
  return nlos_weight_scale(mode, c, k_w) / pseudorange_variance_m2(w, el_rad, cn0_dbhz);
}

LosClass to_los_class(NlosClass c) {
  switch (c) {
    case NlosClass::kUnknown:
      return LosClass::kUnknown;
    case NlosClass::kLos:
      return LosClass::kLos;
    case NlosClass::kNlos:
      return LosClass::kNlos;
    case NlosClass::kCnlos:
      return LosClass::kCnlos;
    case NlosClass::kFnlos:
      return LosClass::kFnlos;
  }
  return LosClass::kUnknown;
}

void fill_nlos_aiding(NlosMode mode, double k_w, std::span<NlosSatResult> sats,
                      std::span<double> weight_scale, std::span<double> correction_m, double k_c) {
  for (NlosSatResult& r : sats) {
    r.weight_scale = nlos_weight_scale(mode, r.cls, k_w, k_c);
    r.correction_m = nlos_correction_m(mode, r.cls, r.delay_m);
    const auto idx = static_cast<std::size_t>(r.sat.index());
    if (idx < weight_scale.size()) weight_scale[idx] = r.weight_scale;
    if (idx < correction_m.size()) correction_m[idx] = r.correction_m;
  }
}

}  // namespace canyon
