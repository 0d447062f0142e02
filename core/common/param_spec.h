// Parameter descriptors: one table per options struct gives each tunable its config key, unit,
// allowed range, default and meaning, so the YAML loader, --check-config and the docs agree.
#pragma once

#include <cstdio>
#include <span>
#include <string>
#include <string_view>

namespace canyon {

template <typename Options>
struct ParamSpec {
  std::string_view key;   // YAML key inside the section, snake_case with the unit suffix
  std::string_view unit;  // "m", "deg", "dB-Hz", "1" ...
  double min = 0.0;       // inclusive range
  double max = 0.0;
  double Options::*member = nullptr;  // integer parameters are stored as double and checked
  bool integer = false;               // to be whole numbers
  std::string_view doc;
};

// Finds a descriptor by key; null when the key is unknown.
template <typename Options>
const ParamSpec<Options>* find_param(std::span<const ParamSpec<Options>> specs,
                                     std::string_view key) {
  for (const auto& s : specs) {
    if (s.key == key) return &s;
  }
  return nullptr;
}

// Validates any options struct against its table (ranges, whole numbers): false with
// "key: value outside [min, max] unit" (or "key: value is not a whole number").
template <typename Options>
bool check_params(const Options& o, std::span<const ParamSpec<Options>> specs, std::string* error) {
  for (const auto& s : specs) {
    const double v = o.*(s.member);
    const bool whole = !s.integer || v == static_cast<double>(static_cast<long long>(v));
    if (v >= s.min && v <= s.max && whole) continue;  // NaN fails the range test
    if (error != nullptr) {
      char buf[200];
      if (!whole && v >= s.min && v <= s.max) {
        std::snprintf(buf, sizeof(buf), "%.*s: %g is not a whole number",
                      static_cast<int>(s.key.size()), s.key.data(), v);
      } else {
        std::snprintf(buf, sizeof(buf), "%.*s: %g outside [%g, %g] %.*s",
                      static_cast<int>(s.key.size()), s.key.data(), v, s.min, s.max,
                      static_cast<int>(s.unit.size()), s.unit.data());
      }
      *error = buf;
    }
    return false;
  }
  return true;
}

}  // namespace canyon
