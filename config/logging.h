// Logging set-up for canyond (spdlog to stderr, journald-friendly) and a rate limiter for loops.
#pragma once

#include <cstdint>

#include "config/canyond_config.h"
#include "core/common/result.h"
#include "spdlog/spdlog.h"

namespace canyon {

// Installs the default spdlog logger on stderr at the configured level. Colours only when
// stderr is a terminal; under journald (JOURNAL_STREAM set) each line starts with the syslog
// priority "<N>" that journald turns into the entry's PRIORITY, and carries no timestamp
// (journald adds its own).
Result<bool> setup_logging(const LoggingOptions& options);

// A token bucket per call site: `burst` messages at once, then `per_s` a second. Holds no
// allocation and takes the time from the caller, so the estimator loop can keep one per message
// and decide on its own clock. Not thread-safe: one limiter per thread and site.
class RateLimiter {
 public:
  RateLimiter(double per_s, double burst);
  // True when a message may be logged now; otherwise the message is counted as suppressed.
  bool allow(std::int64_t now_ns);
  // Messages suppressed since the last allowed one (report them with the next message).
  std::uint64_t take_suppressed();

 private:
  // Integer nanoseconds of credit (one message costs cost_ns_), so the decisions are exact and
  // a replay gives the same log as the live run.
  std::int64_t cost_ns_;
  std::int64_t capacity_ns_;
  std::int64_t credit_ns_;
  std::int64_t last_ns_ = 0;
  bool started_ = false;
  std::uint64_t suppressed_ = 0;
};

}  // namespace canyon

// Logs through spdlog at most as often as `limiter` allows, appending how many were skipped:
//   CANYON_LOG_LIMITED(late_limiter, now_ns, warn, "epoch {} late by {} ms", tow, late_ms);
#define CANYON_LOG_LIMITED(limiter, now_ns, lvl, ...)                        \
  do {                                                                       \
    if (spdlog::should_log(spdlog::level::lvl) && (limiter).allow(now_ns)) { \
      const std::uint64_t canyon_suppressed_ = (limiter).take_suppressed();  \
      if (canyon_suppressed_ > 0) {                                          \
        spdlog::lvl("({} similar messages suppressed)", canyon_suppressed_); \
      }                                                                      \
      spdlog::lvl(__VA_ARGS__);                                              \
    }                                                                        \
  } while (0)
