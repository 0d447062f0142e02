// One byte-source interface for live devices and replays (serial, UDP, TCP, file, pcap).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "core/common/result.h"

namespace canyon {

// A chunk of bytes as it arrived: the CLOCK_MONOTONIC receive time in ns (for a replay, the time
// recorded at capture) and where it came from (UDP port, serial device ...).
struct RxChunk {
  std::int64_t rx_mono_ns = 0;
  std::size_t size = 0;    // bytes written into the caller's buffer
  std::uint16_t port = 0;  // UDP destination port when meaningful (Velodyne 2368/8308), else 0
};

enum class ReadStatus : std::uint8_t {
  kData,        // `chunk` describes bytes in the buffer
  kTimeout,     // nothing within the timeout
  kEndOfInput,  // replay finished / peer closed for good
  kError,       // I/O error; the source may reconnect on the next read (see last_error())
};

class ByteSource {
 public:
  virtual ~ByteSource() = default;
  virtual Result<bool> open() = 0;
  // Reads at most buffer.size() bytes (a datagram source delivers one datagram per call).
  virtual ReadStatus read(std::span<std::byte> buffer, int timeout_ms, RxChunk* chunk) = 0;
  virtual void close() = 0;
  virtual std::string describe() const = 0;  // "serial:/dev/ttyACM0@460800", "udp:0.0.0.0:2368"
  virtual std::string last_error() const = 0;
  // After a failure, how long the source waits before its next attempt (reconnect back-off):
  // open() before then makes none. 0 = now.
  virtual std::int64_t ms_until_retry() const { return 0; }
};

}  // namespace canyon
