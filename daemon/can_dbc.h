// A DBC (CAN database) reader and a generic signal decoder, for canyon.dbc and candump-decode.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"

namespace canyon {

struct DbcSignal {
  std::string name;
  int start_bit = 0;  // as written in the DBC: LSB for Intel (@1), MSB for Motorola (@0)
  int length = 0;     // 1..64
  bool little_endian = true;
  bool is_signed = false;
  enum class ValueType : std::uint8_t {
    kInteger,
    kFloat32,
    kFloat64
  } value_type = ValueType::kInteger;  // SIG_VALTYPE_
  double factor = 1.0, offset = 0.0;
  double min = 0.0, max = 0.0;
  std::string unit;
  bool multiplexer = false;        // "M": selects which multiplexed signals are present
  std::optional<int> multiplexed;  // "mN": present when the multiplexer's raw value is N
  std::vector<std::pair<std::int64_t, std::string>> values;  // VAL_ table
};

struct DbcMessage {
  std::uint32_t id = 0;  // without the extended flag
  bool extended = false;
  std::string name;
  int length = 0;  // bytes
  std::string transmitter;
  std::vector<DbcSignal> signals;
  const DbcSignal* find(std::string_view signal) const;
};

struct DbcDatabase {
  std::vector<DbcMessage> messages;
  const DbcMessage* find(std::uint32_t id, bool extended) const;
  const DbcMessage* find(std::string_view name) const;
};

// Reads BO_, SG_ (including multiplexing), VAL_ and SIG_VALTYPE_; other sections (CM_, BA_*,
// NS_, BU_ ...) are skipped. Errors name `origin`, the line and what was expected.
Result<DbcDatabase> parse_dbc(std::string_view text, std::string_view origin);
Result<DbcDatabase> load_dbc(const std::string& path);

// The raw bits of a signal (sign-extended when signed); nullopt when the payload is too short.
std::optional<std::int64_t> extract_raw(const DbcSignal& s, std::span<const std::uint8_t> data);
// raw * factor + offset (or the IEEE value for float signals); nullopt when too short.
std::optional<double> decode_signal(const DbcSignal& s, std::span<const std::uint8_t> data);
// The VAL_ text for a raw value, empty when none.
std::string_view value_name(const DbcSignal& s, std::int64_t raw);

struct DecodedSignal {
  const DbcSignal* signal = nullptr;
  std::int64_t raw = 0;
  double value = 0.0;
};
// Every signal of `msg` present in `data` (multiplexed ones only for the active selector).
std::vector<DecodedSignal> decode_message(const DbcMessage& msg,
                                          std::span<const std::uint8_t> data);

}  // namespace canyon
