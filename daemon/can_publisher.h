// Cyclic CAN output: the latest solution as canyon.dbc's five frames at outputs.can.rate_hz.
#pragma once

#include <cstdint>

#include "config/canyond_config.h"
#include "daemon/can_frames.h"
#include "daemon/can_socket.h"

namespace canyon {

class CanPublisher {
 public:
  CanPublisher(const CanOutputOptions& options, CanSocket* socket);

  // Sends the five frames when a cycle (1 / rate_hz) has passed since the last one, else nothing.
  // Returns the frames sent; failures are counted (a full CAN queue must not stall the estimator).
  int publish(const PositionSolution& sol, const OutputMeta& meta, std::int64_t now_mono_ns);

  std::uint64_t cycles() const { return cycles_; }
  std::uint64_t send_errors() const { return send_errors_; }

 private:
  CanSocket* socket_;
  CanFrameIds ids_;
  bool fd_;
  std::int64_t period_ns_;
  std::int64_t last_ns_ = 0;
  bool sent_any_ = false;
  std::uint64_t cycles_ = 0;
  std::uint64_t send_errors_ = 0;
};

}  // namespace canyon
