// The `candump -L` log line format (can-utils lib.c): read and write, pure.
#pragma once

#include <cstdint>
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

}  // namespace canyon
