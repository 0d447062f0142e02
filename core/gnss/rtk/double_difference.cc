// Signal selection per frequency slot, reference selection and double-difference formation.
#include "core/gnss/rtk/double_difference.h"

#include <cmath>
#include <string_view>

#include "core/gnss/constants.h"

namespace canyon::rtk {
namespace {

// Preference lists per group and slot (see the header).
constexpr std::string_view kCodes[kGroupCount][kMaxFrequencies][6] = {
    {{"1C", "1X", "1W", "1P", "", ""}, {"2W", "2P", "2L", "2X", "2S", "2C"}},  // GPS
    {{"1C", "1X", "1B", "", "", ""}, {"7Q", "7X", "7I", "5Q", "5X", "5I"}},    // Galileo
    {{"2I", "2X", "", "", "", ""}, {"7I", "7X", "7D", "6I", "6X", ""}},        // BeiDou
    {{"1C", "1X", "", "", "", ""}, {"2L", "2X", "5Q", "5X", "", ""}},          // QZSS
};

int find_code(const SatObs& s, std::string_view code) {
  for (int i = 0; i < s.n_signals && i < kMaxSignalsPerSat; ++i) {
    const SignalObs& g = s.signals[i];
    if (g.code_view() != code) continue;
    if (std::isfinite(g.carrier_cycles) && g.carrier_cycles != 0.0 &&
        std::isfinite(g.pseudorange_m) && g.pseudorange_m > 0.0)
      return i;
    return -1;
  }
  return -1;
}

}  // namespace

int group_of(Constellation c) {
  switch (c) {
    case Constellation::kGps:
      return static_cast<int>(RtkGroup::kGps);
    case Constellation::kGalileo:
      return static_cast<int>(RtkGroup::kGalileo);
    case Constellation::kBeidou:
      return static_cast<int>(RtkGroup::kBeidou);
    case Constellation::kQzss:
      return static_cast<int>(RtkGroup::kQzss);
    default:
      return -1;
  }
}

bool select_signal(const SatObs& rover, const SatObs& base, int slot, int* rover_index,
                   int* base_index) {
  const int g = group_of(rover.sat.sys);
  if (g < 0 || slot < 0 || slot >= kMaxFrequencies) return false;
  for (std::string_view code : kCodes[g][slot]) {
    if (code.empty()) break;
    const int r = find_code(rover, code);
    if (r < 0) continue;
    const int b = find_code(base, code);
    if (b < 0) continue;
    *rover_index = r;
    *base_index = b;
    return true;
  }
  return false;
}

References select_references(std::span<const SingleDifference> sd) {
  References refs;
  for (auto& g : refs.phase)
    for (auto& f : g) f.fill(-1);
  for (auto& g : refs.code)
    for (auto& f : g) f.fill(-1);
  for (int i = 0; i < static_cast<int>(sd.size()); ++i) {
    const SingleDifference& s = sd[i];
    if (s.band < 0 || s.band >= kMaxBands) continue;
    int& p = refs.phase[s.group][s.slot][s.band];
    // Settled before fresh, then higher before lower.
    if (s.phase_ok &&
        (p < 0 || (sd[p].fresh && !s.fresh) || (sd[p].fresh == s.fresh && s.el_rad > sd[p].el_rad)))
      p = i;
    int& c = refs.code[s.group][s.slot][s.band];
    if (s.code_ok && (c < 0 || s.el_rad > sd[c].el_rad)) c = i;
  }
  return refs;
}

int form_double_differences(std::span<const SingleDifference> sd, const References& refs,
                            std::span<DoubleDifference> out) {
  int n = 0;
  for (int kind = 0; kind < 2; ++kind) {
    const bool phase = kind == 0;
    for (int g = 0; g < kGroupCount; ++g) {
      for (int f = 0; f < kMaxFrequencies; ++f) {
        for (int band = 0; band < kMaxBands; ++band) {
          const int ref = phase ? refs.phase[g][f][band] : refs.code[g][f][band];
          if (ref < 0) continue;
          for (int i = 0; i < static_cast<int>(sd.size()); ++i) {
            const SingleDifference& s = sd[i];
            if (i == ref || s.group != g || s.slot != f || s.band != band) continue;
            if (phase ? !s.phase_ok : !s.code_ok) continue;
            if (n >= static_cast<int>(out.size())) return n;
            DoubleDifference& d = out[n++];
            d.ref = ref;
            d.sat = i;
            d.phase = phase;
            d.observed_m = phase ? s.phase_m - sd[ref].phase_m : s.code_m - sd[ref].code_m;
            d.model_m = s.model_m - sd[ref].model_m;
          }
        }
      }
    }
  }
  return n;
}

}  // namespace canyon::rtk
