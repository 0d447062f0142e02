// Where CAN frames go: the CanFrameWriter interface (a SocketCAN socket, or a candump log file:
// daemon/can_candump_writer.h), and CanSocket, SocketCAN (PF_CAN raw, optional CAN FD) and its
// socketpair twin.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <utility>

#include "core/common/result.h"
#include "daemon/can_frames.h"
#include "drivers/io/source.h"

namespace canyon {

// The outcome of one frame write, without allocation (the publisher counts it per kind).
enum class CanSendStatus : std::uint8_t {
  kSent,
  kQueueFull,  // ENOBUFS / EAGAIN: the transmit queue (or the socket buffer) is full
  kError,      // any other failure: error_number says which (0: a frame the writer refuses)
};
struct CanSendResult {
  CanSendStatus status = CanSendStatus::kSent;
  int error_number = 0;  // errno of the failure
};

// One frame at a time to a bus or a log. Calls come from one thread (the publisher's).
class CanFrameWriter {
 public:
  virtual ~CanFrameWriter() = default;
  // Never blocks. `t_unix_ns`: the frame's time stamp where the writer records one (a candump
  // log); a socket ignores it (the kernel stamps frames on the bus).
  virtual CanSendResult write(const CanFrame& frame, std::int64_t t_unix_ns) = 0;
  virtual std::string describe() const = 0;
};

// A CAN bus both ways: write() for the publisher, send() with the reason as text, receive().
class CanSocket : public CanFrameWriter {
 public:
  // Never blocks: a full transmit queue (ENOBUFS/EAGAIN) is an error the caller counts.
  virtual Result<bool> send(const CanFrame& frame) = 0;
  // Waits up to timeout_ms for one frame.
  virtual ReadStatus receive(CanFrame* frame, int timeout_ms) = 0;
};

// The kernel's struct can_frame (16 bytes) / canfd_frame (72 bytes) images of a frame; the same
// bytes go to a PF_CAN socket and to the test socketpair. Returns the bytes written to `out`.
std::size_t to_wire(const CanFrame& frame, std::span<std::uint8_t, 72> out);
// Parses a 16- or 72-byte image; false for any other size or an impossible length.
bool from_wire(std::span<const std::uint8_t> in, CanFrame* frame);

// A raw CAN socket on one interface, or any datagram-preserving fd carrying the kernel's frame
// images (the test path: an AF_UNIX SOCK_SEQPACKET socketpair, since this machine has no CAN).
class SocketCan final : public CanSocket {
 public:
  // socket(PF_CAN, SOCK_RAW, CAN_RAW) bound to `bus`; `fd_frames` enables CAN_RAW_FD_FRAMES.
  static Result<std::unique_ptr<SocketCan>> open(const std::string& bus, bool fd_frames);
  // Takes ownership of `fd`.
  static std::unique_ptr<SocketCan> adopt(int fd, bool fd_frames, std::string description);
  ~SocketCan() override;

  Result<bool> send(const CanFrame& frame) override;
  CanSendResult write(const CanFrame& frame, std::int64_t t_unix_ns) override;
  ReadStatus receive(CanFrame* frame, int timeout_ms) override;
  std::string describe() const override { return description_; }

 private:
  SocketCan(int fd, bool fd_frames, std::string description)
      : fd_(fd), fd_frames_(fd_frames), description_(std::move(description)) {}
  int fd_ = -1;
  bool fd_frames_ = false;
  std::string description_;
};

// Two connected SocketCan ends over socketpair(AF_UNIX, SOCK_SEQPACKET): what one sends the
// other receives, frame by frame, exactly as the kernel would hand it to a CAN_RAW reader.
Result<std::pair<std::unique_ptr<SocketCan>, std::unique_ptr<SocketCan>>> make_can_socketpair(
    bool fd_frames);

}  // namespace canyon
