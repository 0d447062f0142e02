// libFuzzer target: arbitrary text through the candump -L line reader (every line), and what
// it accepts must format and read back to the same record; the same bytes through the DBC reader.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "daemon/can_candump.h"
#include "daemon/can_dbc.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::size_t pos = 0;
  while (pos <= text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    const auto rec = canyon::parse_candump_line(text.substr(pos, eol - pos));
    if (rec.ok()) {
      const canyon::CanFrame& f = rec.value().frame;
      if (f.len > (f.fd ? 64 : 8)) __builtin_trap();
      const std::string line = canyon::format_candump_line(rec.value());
      const auto again = canyon::parse_candump_line(line);
      if (!again.ok() || !(again.value() == rec.value())) __builtin_trap();
      if (canyon::format_candump_line(again.value()) != line) __builtin_trap();
    }
    pos = eol + 1;
  }
  const auto db = canyon::parse_dbc(text, "fuzz.dbc");
  if (!db.ok()) {
    if (db.error().message.rfind("fuzz.dbc:", 0) != 0) __builtin_trap();
    return 0;
  }
  // Decode every message with the input's own first bytes as payload (any length up to 64).
  const std::size_t n = size < 64 ? size : 64;
  for (const auto& m : db.value().messages) {
    (void)canyon::decode_message(m, {data, n});
  }
  return 0;
}
