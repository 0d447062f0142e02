// SocketCAN raw sockets (and their socketpair stand-in) behind CanSocket.
#include "daemon/can_socket.h"

#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace canyon {

std::size_t to_wire(const CanFrame& f, std::span<std::uint8_t, 72> out) {
  canid_t id = f.id & (f.extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  if (f.extended) id |= CAN_EFF_FLAG;
  if (f.rtr) id |= CAN_RTR_FLAG;
  if (f.error_frame) id |= CAN_ERR_FLAG;
  if (f.fd) {
    canfd_frame cf{};
    cf.can_id = id;
    cf.len = f.len;
    cf.flags = f.fd_flags;
    std::memcpy(cf.data, f.data.data(), f.len);
    std::memcpy(out.data(), &cf, sizeof(cf));
    return sizeof(cf);
  }
  can_frame cf{};
  cf.can_id = id;
  cf.can_dlc = f.len > 8 ? 8 : f.len;
  std::memcpy(cf.data, f.data.data(), cf.can_dlc);
  std::memcpy(out.data(), &cf, sizeof(cf));
  return sizeof(cf);
}

bool from_wire(std::span<const std::uint8_t> in, CanFrame* f) {
  *f = CanFrame{};
  canid_t id = 0;
  if (in.size() == CANFD_MTU) {
    canfd_frame cf;
    std::memcpy(&cf, in.data(), sizeof(cf));
    if (!valid_can_fd_length(cf.len)) return false;
    id = cf.can_id;
    f->fd = true;
    f->fd_flags = cf.flags;
    f->len = cf.len;
    std::memcpy(f->data.data(), cf.data, cf.len);
  } else if (in.size() == CAN_MTU) {
    can_frame cf;
    std::memcpy(&cf, in.data(), sizeof(cf));
    if (cf.can_dlc > 8) return false;
    id = cf.can_id;
    f->len = cf.can_dlc;
    std::memcpy(f->data.data(), cf.data, cf.can_dlc);
  } else {
    return false;
  }
  f->extended = (id & CAN_EFF_FLAG) != 0;
  f->rtr = (id & CAN_RTR_FLAG) != 0;
  f->error_frame = (id & CAN_ERR_FLAG) != 0;
  f->id = id & (f->extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  return true;
}

Result<std::unique_ptr<SocketCan>> SocketCan::open(const std::string& bus, bool fd_frames) {
  if (bus.empty() || bus.size() >= IFNAMSIZ) return Error{"CAN bus name '" + bus + "' invalid"};
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC | SOCK_NONBLOCK, CAN_RAW);
  if (fd < 0) {
    return Error{"CAN " + bus + ": socket(PF_CAN): " + std::strerror(errno) +
                 " (kernel without CAN, or RestrictAddressFamilies lacks AF_CAN)"};
  }
  ifreq ifr{};
  std::memcpy(ifr.ifr_name, bus.c_str(), bus.size());
  if (::ioctl(fd, SIOCGIFINDEX, &ifr) < 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    return Error{"CAN " + bus + ": no such interface (" + why + ")"};
  }
  if (fd_frames) {
    const int on = 1;
    if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof(on)) < 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      return Error{"CAN " + bus + ": CAN FD not supported (" + why + ")"};
    }
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) < 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    return Error{"CAN " + bus + ": bind: " + why};
  }
  return std::unique_ptr<SocketCan>(
      new SocketCan(fd, fd_frames, "can:" + bus + (fd_frames ? " (fd)" : "")));
}

std::unique_ptr<SocketCan> SocketCan::adopt(int fd, bool fd_frames, std::string description) {
  return std::unique_ptr<SocketCan>(new SocketCan(fd, fd_frames, std::move(description)));
}

SocketCan::~SocketCan() {
  if (fd_ >= 0) ::close(fd_);
}

Result<bool> SocketCan::send(const CanFrame& frame) {
  if (frame.fd && !fd_frames_) return Error{describe() + ": CAN FD frame on a classic socket"};
  if (!frame.fd && frame.len > 8) return Error{describe() + ": classic frame longer than 8"};
  if (frame.fd && !valid_can_fd_length(frame.len)) return Error{describe() + ": bad FD length"};
  const CanSendResult r = write(frame, 0);
  if (r.status == CanSendStatus::kSent) return true;
  if (r.error_number == 0) return Error{describe() + ": short write"};
  return Error{describe() + ": send: " + std::strerror(r.error_number)};
}

CanSendResult SocketCan::write(const CanFrame& frame, std::int64_t /*t_unix_ns*/) {
  const bool valid = frame.fd ? fd_frames_ && valid_can_fd_length(frame.len) : frame.len <= 8;
  if (!valid) return {CanSendStatus::kError, 0};
  std::uint8_t buf[72];
  const std::size_t n = to_wire(frame, std::span<std::uint8_t, 72>(buf));
  const ssize_t w = ::send(fd_, buf, n, MSG_DONTWAIT | MSG_NOSIGNAL);
  if (w < 0) {
    const int e = errno;
    const bool full = e == ENOBUFS || e == EAGAIN || e == EWOULDBLOCK;
    return {full ? CanSendStatus::kQueueFull : CanSendStatus::kError, e};
  }
  if (static_cast<std::size_t>(w) != n) return {CanSendStatus::kError, 0};
  return {};
}

ReadStatus SocketCan::receive(CanFrame* frame, int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  const int r = ::poll(&p, 1, timeout_ms);
  if (r == 0) return ReadStatus::kTimeout;
  if (r < 0) return errno == EINTR ? ReadStatus::kTimeout : ReadStatus::kError;
  std::uint8_t buf[CANFD_MTU];
  const ssize_t n = ::recv(fd_, buf, sizeof(buf), MSG_DONTWAIT);
  if (n == 0) return ReadStatus::kEndOfInput;
  if (n < 0) return (errno == EAGAIN || errno == EINTR) ? ReadStatus::kTimeout : ReadStatus::kError;
  return from_wire({buf, static_cast<std::size_t>(n)}, frame) ? ReadStatus::kData
                                                              : ReadStatus::kError;
}

Result<std::pair<std::unique_ptr<SocketCan>, std::unique_ptr<SocketCan>>> make_can_socketpair(
    bool fd_frames) {
  int fds[2];
  if (::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, fds) < 0) {
    return Error{std::string("socketpair(AF_UNIX, SOCK_SEQPACKET): ") + std::strerror(errno)};
  }
  return std::make_pair(SocketCan::adopt(fds[0], fd_frames, "socketpair:0"),
                        SocketCan::adopt(fds[1], fd_frames, "socketpair:1"));
}

}  // namespace canyon
