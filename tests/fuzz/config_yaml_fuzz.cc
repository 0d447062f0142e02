// libFuzzer target: arbitrary text through the canyond.yaml loader and the effective-config
// printer (what loads must print and load back to the same options).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "config/canyond_config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto config = canyon::parse_daemon_config(text, "fuzz.yaml");
  if (!config.ok()) {
    // Every refusal names the file first.
    if (config.error().message.rfind("fuzz.yaml", 0) != 0) __builtin_trap();
    return 0;
  }
  const std::string printed = canyon::format_daemon_config(config.value());
  const auto again = canyon::parse_daemon_config(printed, "printed.yaml");
  if (!again.ok() || !(again.value() == config.value())) __builtin_trap();
  return 0;
}
