// The runtime's time base: CLOCK_MONOTONIC, the replay timeline (GPST ns) and real-time pacing.
#pragma once

#include <atomic>
#include <cstdint>
#include <limits>

#include "core/time/gnss_time.h"

namespace canyon::runtime {

inline constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

std::int64_t mono_now_ns();
// Sleeps until CLOCK_MONOTONIC reaches t_ns, in slices of at most 50 ms so that `stop` is seen.
// False when stopped before.
bool sleep_until_mono_ns(std::int64_t t_ns, const std::atomic<bool>* stop);

// How message receive times relate to the wall clock.
enum class RunMode : std::uint8_t {
  kLive,      // sources stamp CLOCK_MONOTONIC; the estimator paces by it
  kFast,      // replay as fast as possible: receive times are timeline values (GPST ns), the
              // estimator's clock is driven by them and by per-source watermarks (deterministic)
  kRealtime,  // replay paced by the timeline against CLOCK_MONOTONIC; stamps are real arrivals
};
const char* to_string(RunMode mode);

// Unix (UTC) ns -> GPST ns since the GPS epoch: every replay source is mapped onto GPST so that
// a pcap (Unix stamps), a recording (its own CLOCK_MONOTONIC + the header's realtime anchor) and
// a RINEX file (GPST) share one timeline.
std::int64_t unix_ns_to_gpst_ns(std::int64_t unix_ns);

// Maps a replay timeline value to the receive time the runtime stamps on a message. Shared by
// every source of one run (thread-safe): in kRealtime the first message anchors the timeline to
// CLOCK_MONOTONIC and every source sleeps until its message is due.
class ReplayClock {
 public:
  ReplayClock(RunMode mode, double speed, const std::atomic<bool>* stop)
      : mode_(mode), speed_(speed > 0.0 ? speed : 1.0), stop_(stop) {}

  RunMode mode() const { return mode_; }
  // kFast and kLive: returns timeline_ns. kRealtime: waits until the message is due and returns
  // the CLOCK_MONOTONIC time it was delivered (what a live driver stamps); *due_mono_ns (when
  // given) gets the time it was due (kRealtime; otherwise the returned value).
  std::int64_t deliver(std::int64_t timeline_ns, std::int64_t* due_mono_ns = nullptr);

 private:
  RunMode mode_;
  double speed_;
  const std::atomic<bool>* stop_;
  std::atomic<bool> anchored_{false};
  std::atomic<std::int64_t> anchor_timeline_ns_{0};
  std::atomic<std::int64_t> anchor_mono_ns_{0};
  std::atomic<int> anchoring_{0};
};

}  // namespace canyon::runtime
