// Runtime time base: monotonic clock access, Unix->GPST mapping and real-time replay pacing.
#include "daemon/runtime/time_base.h"

#include <cerrno>
#include <ctime>

namespace canyon::runtime {

std::int64_t mono_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * kNsPerSecond + ts.tv_nsec;
}

bool sleep_until_mono_ns(std::int64_t t_ns, const std::atomic<bool>* stop) {
  constexpr std::int64_t kSlice_ns = 50'000'000;
  for (;;) {
    if (stop != nullptr && stop->load(std::memory_order_relaxed)) return false;
    const std::int64_t now = mono_now_ns();
    if (now >= t_ns) return true;
    const std::int64_t until = t_ns - now > kSlice_ns ? now + kSlice_ns : t_ns;
    timespec ts{};
    ts.tv_sec = until / kNsPerSecond;
    ts.tv_nsec = until % kNsPerSecond;
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
  }
}

const char* to_string(RunMode mode) {
  switch (mode) {
    case RunMode::kLive:
      return "live";
    case RunMode::kFast:
      return "fast";
    case RunMode::kRealtime:
      return "realtime";
  }
  return "?";
}

std::int64_t unix_ns_to_gpst_ns(std::int64_t unix_ns) {
  // 1970-01-01 -> 1980-01-06 is 3657 days; both counts exclude leap seconds, GPST includes them.
  constexpr std::int64_t kUnixToGpsEpoch_ns = 315'964'800LL * kNsPerSecond;
  return utc_ns_to_gpst(unix_ns - kUnixToGpsEpoch_ns).ns;
}

std::int64_t ReplayClock::deliver(std::int64_t timeline_ns, std::int64_t* due_mono_ns) {
  if (mode_ != RunMode::kRealtime) {
    if (due_mono_ns != nullptr) *due_mono_ns = timeline_ns;
    return timeline_ns;
  }
  if (!anchored_.load(std::memory_order_acquire)) {
    int expected = 0;
    if (anchoring_.compare_exchange_strong(expected, 1)) {
      anchor_timeline_ns_.store(timeline_ns, std::memory_order_relaxed);
      anchor_mono_ns_.store(mono_now_ns(), std::memory_order_relaxed);
      anchored_.store(true, std::memory_order_release);
    } else {
      while (!anchored_.load(std::memory_order_acquire)) {
      }
    }
  }
  const double offset_ns =
      static_cast<double>(timeline_ns - anchor_timeline_ns_.load(std::memory_order_relaxed)) /
      speed_;
  const std::int64_t due =
      anchor_mono_ns_.load(std::memory_order_relaxed) + static_cast<std::int64_t>(offset_ns);
  if (due_mono_ns != nullptr) *due_mono_ns = due;
  sleep_until_mono_ns(due, stop_);
  return mono_now_ns();
}

}  // namespace canyon::runtime
