// A candump -L log file as the CAN bus (outputs.can.sink: candump): a bench replay without a CAN
// interface writes the frames the bus would carry.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "core/common/result.h"
#include "daemon/can_socket.h"

namespace canyon {

// Every frame the publisher sends becomes one line in can-utils' `candump -L` format,
//   (1719216600.100000) can0 300#9A6E4F14C4B49551
// named with the configured bus (outputs.can.bus), so canplayer, log2asc and any DBC decoder read
// the file as a recording of that bus. The file is opened for appending (created 0644 when
// missing) and reopened on request (SIGHUP, log rotation); each line is one write(2), so a
// reader following the file never sees half a line.
//
// Time stamps are the caller's `t_unix_ns` (seconds.microseconds since 1970, UTC). canyond's
// CanPublisher passes, in a `--replay --fast` run, the cycle's time on the replay timeline (the
// recording's GPST, converted to UTC): the log is byte-identical from run to run and lines up
// with the recording's time of day, one cycle per 1 / rate_hz of data time. Live and in
// `--realtime` replays it passes CLOCK_REALTIME at the write, as candump stamps a real bus.
class CandumpFileWriter final : public CanFrameWriter {
 public:
  static Result<std::unique_ptr<CandumpFileWriter>> open(const std::string& path, std::string bus);
  ~CandumpFileWriter() override;
  CandumpFileWriter(const CandumpFileWriter&) = delete;
  CandumpFileWriter& operator=(const CandumpFileWriter&) = delete;

  // A failed or short write(2) is kError with its errno (ENOSPC, EIO, ...); nothing blocks.
  CanSendResult write(const CanFrame& frame, std::int64_t t_unix_ns) override;
  std::string describe() const override { return "candump:" + path_; }
  // Async-signal-safe: the file is reopened before the next write.
  void request_reopen() { reopen_.store(true, std::memory_order_relaxed); }
  std::uint64_t lines() const { return lines_; }

 private:
  CandumpFileWriter(int fd, std::string path, std::string bus)
      : fd_(fd), path_(std::move(path)), bus_(std::move(bus)) {}
  int fd_ = -1;
  std::string path_;
  std::string bus_;
  std::atomic<bool> reopen_{false};
  std::uint64_t lines_ = 0;
};

}  // namespace canyon
