// Rate-limited sending of the CANYON_* frames.
#include "daemon/can_publisher.h"

#include <cmath>

namespace canyon {

CanPublisher::CanPublisher(const CanOutputOptions& o, CanSocket* socket)
    : socket_(socket),
      fd_(o.fd),
      period_ns_(static_cast<std::int64_t>(std::llround(1e9 / o.rate_hz))) {
  ids_.position = static_cast<std::uint32_t>(o.position_id);
  ids_.altitude = static_cast<std::uint32_t>(o.altitude_id);
  ids_.velocity = static_cast<std::uint32_t>(o.velocity_id);
  ids_.accuracy = static_cast<std::uint32_t>(o.accuracy_id);
  ids_.status = static_cast<std::uint32_t>(o.status_id);
  ids_.integrity = static_cast<std::uint32_t>(o.integrity_id);
  ids_.extended = o.extended_ids;
}

int CanPublisher::publish(const PositionSolution& sol, const OutputMeta& meta,
                          std::int64_t now_mono_ns) {
  if (sent_any_ && now_mono_ns - last_ns_ < period_ns_) return 0;
  // Keep the cycle on its grid when called a little late, without bursting after a gap.
  last_ns_ =
      (sent_any_ && now_mono_ns - last_ns_ < 2 * period_ns_) ? last_ns_ + period_ns_ : now_mono_ns;
  sent_any_ = true;
  const auto frames =
      encode_can_frames(to_can_solution(sol, meta, static_cast<int>(cycles_ & 0xF)), ids_, fd_);
  ++cycles_;
  int sent = 0;
  for (const CanFrame& f : frames) {
    if (socket_->send(f)) {
      ++sent;
    } else {
      ++send_errors_;
    }
  }
  return sent;
}

}  // namespace canyon
