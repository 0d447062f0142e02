// Rate-limited sending of the CANYON_* frames, with failures counted per kind and logged.
#include "daemon/can_publisher.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>

namespace canyon {

std::int64_t gnss_time_to_unix_ns(GnssTime t) {
  constexpr std::int64_t kGpsEpochUnix_s = 315'964'800;  // 1980-01-06 00:00:00 UTC
  return gpst_to_utc_ns(t) + kGpsEpochUnix_s * 1'000'000'000;
}

CanPublisher::CanPublisher(const CanOutputOptions& o, CanFrameWriter* writer, CanStampClock stamps)
    : writer_(writer),
      stamps_(stamps),
      fd_(o.fd),
      period_ns_(static_cast<std::int64_t>(std::llround(1e9 / o.rate_hz))) {
  ids_.position = static_cast<std::uint32_t>(o.position_id);
  ids_.altitude = static_cast<std::uint32_t>(o.altitude_id);
  ids_.velocity = static_cast<std::uint32_t>(o.velocity_id);
  ids_.accuracy = static_cast<std::uint32_t>(o.accuracy_id);
  ids_.status = static_cast<std::uint32_t>(o.status_id);
  ids_.integrity = static_cast<std::uint32_t>(o.integrity_id);
  ids_.extended = o.extended_ids;
  std::snprintf(target_.data(), target_.size(), "%s", writer_->describe().c_str());
}

int CanPublisher::publish(const PositionSolution& sol, const OutputMeta& meta,
                          std::int64_t now_mono_ns) {
  const std::int64_t now = sent_any_ ? std::max(now_mono_ns, latest_ns_) : now_mono_ns;
  latest_ns_ = now;
  if (sent_any_ && now - last_ns_ < period_ns_) {
    if (!meta.predicted) {
      pending_ = to_can_solution(sol, meta, 0);
      has_pending_ = true;
    }
    return 0;
  }
  // Keep the cycle on its grid when called a little late, without bursting after a gap.
  last_ns_ = (sent_any_ && now - last_ns_ < 2 * period_ns_) ? last_ns_ + period_ns_ : now;
  sent_any_ = true;
  const CanSolution values =
      (has_pending_ && meta.predicted) ? pending_ : to_can_solution(sol, meta, 0);
  has_pending_ = false;
  return send_cycle(values, now);
}

int CanPublisher::finish() {
  if (!has_pending_) return 0;
  has_pending_ = false;
  last_ns_ += period_ns_;
  latest_ns_ = std::max(latest_ns_, last_ns_);
  return send_cycle(pending_, latest_ns_);
}

int CanPublisher::send_cycle(CanSolution values, std::int64_t now) {
  values.alive_counter = static_cast<int>(cycles_ & 0xF);
  const auto frames = encode_can_frames(values, ids_, fd_);
  ++cycles_;
  std::int64_t t_unix_ns = 0;
  if (stamps_ == CanStampClock::kReplayTimeline) {
    t_unix_ns = gnss_time_to_unix_ns(GnssTime{last_ns_});
  } else {
    timespec ts{};
    clock_gettime(CLOCK_REALTIME, &ts);
    t_unix_ns = static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
  }
  int sent = 0;
  for (const CanFrame& f : frames) {
    const CanSendResult r = writer_->write(f, t_unix_ns);
    if (r.status == CanSendStatus::kSent) {
      ++sent;
    } else {
      count_failure(r);
    }
  }
  frames_sent_ += static_cast<std::uint64_t>(sent);
  const int failed = static_cast<int>(frames.size()) - sent;
  if (failed > 0 || failing_) log_failures(now, failed);
  return sent;
}

void CanPublisher::count_failure(const CanSendResult& r) {
  const bool full = r.status == CanSendStatus::kQueueFull;
  ++(full ? queue_full_ : other_errors_);
  ++(full ? since_queue_full_ : since_other_);
  const char* why = r.error_number != 0 ? std::strerror(r.error_number) : "frame refused";
  std::snprintf(last_error_.data(), last_error_.size(), "%s (%s)", why,
                full ? "queue full" : "send error");
}

void CanPublisher::log_failures(std::int64_t now_mono_ns, int failed_this_cycle) {
  if (failed_this_cycle > 0) failing_ = true;
  if (!log_limiter_.allow(now_mono_ns)) return;
  log_limiter_.take_suppressed();  // the counts below say it
  const std::uint64_t since = since_queue_full_ + since_other_;
  if (!logged_any_) {
    spdlog::warn(
        "CAN {}: {} of 6 frames not sent: {}; failed frames are dropped, counted in Health "
        "(outputs \"can\") and logged at most once per {:.0f} s",
        target_.data(), failed_this_cycle, last_error_.data(), kFailureLogInterval_s);
  } else if (failed_this_cycle > 0) {
    spdlog::warn(
        "CAN {}: {} frame(s) not sent in the last {:.0f} s ({} queue full, {} other; last: {}); "
        "{} in all",
        target_.data(), since, static_cast<double>(now_mono_ns - last_log_ns_) * 1e-9,
        since_queue_full_, since_other_, last_error_.data(), queue_full_ + other_errors_);
  } else {
    spdlog::info("CAN {}: sending again; {} frame(s) not sent since the last report, {} in all",
                 target_.data(), since, queue_full_ + other_errors_);
    failing_ = false;
  }
  logged_any_ = true;
  last_log_ns_ = now_mono_ns;
  since_queue_full_ = since_other_ = 0;
}

void CanPublisher::health(runtime::OutputHealth* out) const {
  std::snprintf(out->name.data(), out->name.size(), "can");
  std::memcpy(out->target.data(), target_.data(), std::min(out->target.size(), target_.size()));
  out->target.back() = '\0';
  out->cycles = cycles_;
  out->sent = frames_sent_;
  out->queue_full = queue_full_;
  out->other_errors = other_errors_;
  std::memcpy(out->last_error.data(), last_error_.data(),
              std::min(out->last_error.size(), last_error_.size()));
  out->last_error.back() = '\0';
}

}  // namespace canyon
