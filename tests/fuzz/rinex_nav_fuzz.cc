// libFuzzer target: arbitrary bytes through the RINEX navigation reader.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/gnss/rinex.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto nav = canyon::parse_rinex_nav(text, "fuzz.nav");
  if (!nav.ok()) {
    if (nav.error().message.rfind("fuzz.nav:", 0) != 0) __builtin_trap();
    return 0;
  }
  canyon::NavData merged;
  canyon::merge_nav(&merged, nav.value());
  if (merged.kepler.size() != nav.value().kepler.size()) __builtin_trap();
  for (const canyon::GlonassEphemeris& g : nav.value().glonass) {
    if (g.freq_channel < -7 || g.freq_channel > 13) __builtin_trap();
  }
  return 0;
}
