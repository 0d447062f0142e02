// Cyclic CAN output: the latest solution as canyon.dbc's six frames at outputs.can.rate_hz.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "config/canyond_config.h"
#include "config/logging.h"
#include "daemon/can_frames.h"
#include "daemon/can_socket.h"
#include "daemon/runtime/output.h"

namespace canyon {

// Unix ns (UTC) of a GNSS (GPST) time.
std::int64_t gnss_time_to_unix_ns(GnssTime t);

// What a frame writer that records time stamps (a candump log) is given per cycle.
enum class CanStampClock : std::uint8_t {
  kRealtime,        // CLOCK_REALTIME at the write (live, --realtime replays)
  kReplayTimeline,  // the cycle's time on a --fast replay's timeline (GPST) as UTC: deterministic
};

class CanPublisher {
 public:
  // `writer`: the bus (SocketCan) or a candump log (CandumpFileWriter); not owned.
  CanPublisher(const CanOutputOptions& options, CanFrameWriter* writer,
               CanStampClock stamps = CanStampClock::kRealtime);

  // Sends the six frames when a cycle (1 / rate_hz) has passed since the last one on
  // `now_mono_ns` (the output's receive clock), else nothing; returns the frames sent.
  //
  // Fixes are never starved by predictions: the outputs' clock is not monotone (a fix is
  // published L after its epoch, after the predictions of the ticks in between), so cycles run
  // on the newest time seen, and an output that is not predicted (a fix, a no-solution report)
  // arriving between cycles is kept and sent by the next cycle in place of the prediction that
  // triggers it (a newer unpredicted output replaces it). The bus load stays at rate_hz.
  //
  // A frame that cannot be written is counted by kind (queue full: ENOBUFS / EAGAIN; other
  // errors) and dropped, never retried or waited for (a full CAN queue must not stall the
  // publisher); the first failure is logged at once, later ones at most once per
  // kFailureLogInterval_s of `now_mono_ns`, with the counts since the previous line.
  int publish(const PositionSolution& sol, const OutputMeta& meta, std::int64_t now_mono_ns);
  // At the end of the outputs: a kept unpredicted output goes out as one last cycle (a period
  // after the previous one). Returns the frames sent.
  int finish();

  std::uint64_t cycles() const { return cycles_; }
  std::uint64_t frames_sent() const { return frames_sent_; }
  std::uint64_t send_errors() const { return queue_full_ + other_errors_; }
  std::uint64_t queue_full() const { return queue_full_; }
  std::uint64_t other_errors() const { return other_errors_; }
  std::string health_target() const { return target_.data(); }
  // The delivery counters as Health carries them (name "can", target = the writer).
  void health(runtime::OutputHealth* out) const;

  static constexpr double kFailureLogInterval_s = 60.0;

 private:
  int send_cycle(CanSolution values, std::int64_t now);
  void count_failure(const CanSendResult& r);
  void log_failures(std::int64_t now_mono_ns, int failed_this_cycle);

  CanFrameWriter* writer_;
  CanStampClock stamps_;
  CanFrameIds ids_;
  bool fd_;
  std::int64_t period_ns_;
  std::int64_t last_ns_ = 0;    // the last cycle, on the grid
  std::int64_t latest_ns_ = 0;  // the newest output time seen
  bool sent_any_ = false;
  CanSolution pending_;  // an unpredicted output that came between cycles
  bool has_pending_ = false;
  std::uint64_t cycles_ = 0;
  std::uint64_t frames_sent_ = 0;
  std::uint64_t queue_full_ = 0;
  std::uint64_t other_errors_ = 0;
  std::array<char, 96> last_error_{};  // "No buffer space available (queue full)"
  std::array<char, 64> target_{};      // writer_->describe(), cut to fit
  // Rate-limited failure log: one token per interval; counts since the last line.
  RateLimiter log_limiter_{1.0 / kFailureLogInterval_s, 1};
  bool failing_ = false;
  bool logged_any_ = false;
  std::int64_t last_log_ns_ = 0;
  std::uint64_t since_queue_full_ = 0, since_other_ = 0;
};

}  // namespace canyon
