// Counters every byte-stream parser keeps: what it framed, what it rejected and why.
#pragma once

#include <cstdint>

namespace canyon {

struct ParserStats {
  std::uint64_t bytes = 0;          // bytes fed
  std::uint64_t frames = 0;         // frames with a valid checksum
  std::uint64_t decoded = 0;        // frames decoded into a typed message
  std::uint64_t bad_checksum = 0;   // framed but checksum/CRC/parity failed
  std::uint64_t short_payload = 0;  // payload shorter than the message definition needs
  std::uint64_t unknown = 0;        // valid frame of a message type we do not decode
  std::uint64_t resyncs = 0;        // times the framer skipped garbage to find a header
  std::uint64_t skipped_bytes = 0;  // bytes discarded while resynchronising
  std::uint64_t oversize = 0;       // declared length beyond the protocol maximum
};

}  // namespace canyon
