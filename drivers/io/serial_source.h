// Serial-port ByteSource over libserialport: 8N1, no flow control, reconnect with backoff.
// A pseudo-terminal (/dev/pts/N, or a symlink to one), or any terminal libserialport refuses,
// is opened with termios instead (raw 8N1 at the configured baud), so a bench can feed the
// source from a recorded stream through a pty.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "core/common/result.h"
#include "drivers/io/source.h"

struct sp_port;  // libserialport

namespace canyon {

struct SerialOptions {
  // Device path. Symlinks (udev /dev/serial/by-id/...) are resolved at every (re)open, so a
  // device that comes back under another ttyACM number is found again.
  std::string port;
  int baud = 115200;
  // Reconnect backoff after the device disappears or an open fails: first wait, doubled per
  // failed attempt up to the cap.
  int reconnect_initial_ms = 100;
  int reconnect_max_ms = 5000;
};

class SerialSource final : public ByteSource {
 public:
  explicit SerialSource(SerialOptions options);
  ~SerialSource() override;
  SerialSource(const SerialSource&) = delete;
  SerialSource& operator=(const SerialSource&) = delete;

  // Opens and configures the port. On failure the error names the port, and read() keeps
  // retrying with backoff (a daemon may start before the device is plugged in).
  Result<bool> open() override;
  // kData with the CLOCK_MONOTONIC time taken right after the read returned. While the device
  // is gone: sleeps until the next reconnect attempt (bounded by timeout_ms) and returns
  // kTimeout, or makes the attempt and returns kError (last_error()) if it fails — so a
  // caller's read loop never spins. A lost device is reported once as kError.
  ReadStatus read(std::span<std::byte> buffer, int timeout_ms, RxChunk* chunk) override;
  void close() override;
  std::string describe() const override;
  std::string last_error() const override { return last_error_; }

  // Writes all bytes (config-mode commands) within timeout_ms (>= 1). Needs an open port.
  Result<bool> write(std::span<const std::byte> bytes, int timeout_ms);

  bool connected() const { return fd_ >= 0; }
  // The open port is a terminal opened through termios (a pty), not through libserialport.
  bool via_termios() const { return fd_ >= 0 && port_ == nullptr; }
  // Successful re-opens after a loss or a failed open (not counting the first open()).
  std::uint64_t reconnects() const { return reconnects_; }
  std::uint64_t disconnects() const { return disconnects_; }
  // Current backoff before the next attempt, ms (0 while connected).
  int backoff_ms() const { return connected() ? 0 : backoff_ms_; }

 private:
  Result<bool> open_port_();
  Result<bool> open_termios_();
  Result<bool> write_termios_(std::span<const std::byte> bytes, int timeout_ms);
  void release_();
  void lose_port_(const std::string& why);
  static std::int64_t now_ns_();

  SerialOptions options_;
  sp_port* port_ = nullptr;  // null with fd_ >= 0: opened through termios
  int fd_ = -1;
  bool wanted_ = false;  // open() was called and close() was not: keep reconnecting
  int backoff_ms_ = 0;
  std::int64_t next_attempt_ns_ = 0;
  std::uint64_t reconnects_ = 0;
  std::uint64_t disconnects_ = 0;
  std::string resolved_;
  std::string last_error_;
};

}  // namespace canyon
