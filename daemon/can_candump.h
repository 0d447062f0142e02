// The `candump -L` log line format (can-utils lib.c): read and write, pure.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "core/common/result.h"
#include "daemon/can_frames.h"

namespace canyon {

// "(1436509052.249713) can0 300#0011223344556677" — classic data, "123#R" / "123#R4" remote,
// "12345678#..." extended (8 hex digits; bit 29 set = error frame), "123##1DEADBEEF" CAN FD
// (the digit after ## holds the BRS/ESI flags).
struct CandumpRecord {
  std::int64_t time_us = 0;  // seconds.microseconds of the log, as microseconds
  std::string interface;
  CanFrame frame;
  friend bool operator==(const CandumpRecord&, const CandumpRecord&) = default;
};

// One line, without the newline. Errors say what was expected at which column.
Result<CandumpRecord> parse_candump_line(std::string_view line);
// The line candump -L would print (no newline).
std::string format_candump_line(const CandumpRecord& record);

// The longest line format_candump_line writes, with its NUL: a 64-byte FD frame on a 15-character
// interface at a 20-digit second.
inline constexpr std::size_t kMaxCandumpLine = 200;
// The same line into `out`, NUL-terminated, without allocating; returns its length. A negative
// time is written as 0.
std::size_t format_candump_line(std::int64_t time_us, std::string_view interface,
                                const CanFrame& frame, std::span<char, kMaxCandumpLine> out);

}  // namespace canyon
