// The systemd notify protocol for canyond: READY=1, STATUS=, WATCHDOG=1, STOPPING=1 (libsystemd).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace canyon {

// Reads NOTIFY_SOCKET and WATCHDOG_USEC/WATCHDOG_PID once, at construction. Every call is a
// no-op outside systemd (no NOTIFY_SOCKET), so the daemon runs the same from a shell.
// Thread-safe: each message is one sd_notify() datagram.
class ServiceNotifier {
 public:
  ServiceNotifier();

  bool enabled() const { return enabled_; }
  // The service's WatchdogSec= in ns, 0 when the watchdog is off (or not for this process).
  std::int64_t watchdog_interval_ns() const { return watchdog_ns_; }

  void ready(std::string_view status);
  void status(std::string_view status);
  void watchdog();
  void stopping();
  void reloading();

  std::uint64_t messages_sent() const { return sent_; }
  std::uint64_t send_failures() const { return failures_; }

 private:
  void send(const std::string& message);
  bool enabled_ = false;
  std::int64_t watchdog_ns_ = 0;
  std::uint64_t sent_ = 0;
  std::uint64_t failures_ = 0;
};

}  // namespace canyon
