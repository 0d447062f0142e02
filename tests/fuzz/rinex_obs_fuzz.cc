// libFuzzer target: arbitrary bytes through the RINEX observation reader.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/gnss/rinex.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto file = canyon::parse_rinex_obs(text, "fuzz.obs");
  if (!file.ok()) {
    // Every refusal names the file and a line.
    if (file.error().message.rfind("fuzz.obs:", 0) != 0) __builtin_trap();
    return 0;
  }
  for (const canyon::ObsEpoch& epoch : file.value().epochs) {
    for (const canyon::SatObs& sat : epoch.sats) {
      if (sat.n_signals == 0 || sat.n_signals > canyon::kMaxSignalsPerSat) __builtin_trap();
    }
  }
  return 0;
}
