// sd_notify() wrapper: one datagram per state change, failures counted (never fatal).
#include "daemon/sd_notify.h"

#include <systemd/sd-daemon.h>

#include <cstdlib>

namespace canyon {

ServiceNotifier::ServiceNotifier() {
  const char* socket = std::getenv("NOTIFY_SOCKET");
  enabled_ = socket != nullptr && socket[0] != '\0';
  std::uint64_t usec = 0;
  // > 0 only when WATCHDOG_USEC is set and WATCHDOG_PID (if set) names this process.
  if (enabled_ && sd_watchdog_enabled(0, &usec) > 0) {
    watchdog_ns_ = static_cast<std::int64_t>(usec) * 1000;
  }
}

void ServiceNotifier::send(const std::string& message) {
  if (!enabled_) return;
  if (sd_notify(0, message.c_str()) > 0) {
    ++sent_;
  } else {
    ++failures_;
  }
}

void ServiceNotifier::ready(std::string_view status) {
  send("READY=1\nSTATUS=" + std::string(status));
}

void ServiceNotifier::status(std::string_view status) { send("STATUS=" + std::string(status)); }

void ServiceNotifier::watchdog() { send("WATCHDOG=1"); }

void ServiceNotifier::stopping() { send("STOPPING=1"); }

void ServiceNotifier::reloading() { send("RELOADING=1"); }

}  // namespace canyon
