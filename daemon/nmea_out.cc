// NMEA output targets: non-blocking fds (serial, pty master, file) and a TCP server.
#include "daemon/nmea_out.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>

#include "drivers/io/termios_speed.h"

namespace canyon {
namespace {

std::string errno_text() { return std::strerror(errno); }

// Raw 8N1 at `baud`, so the line carries the sentences unchanged.
Result<bool> make_raw(int fd, int baud, const std::string& what) {
  termios t{};
  if (tcgetattr(fd, &t) < 0) return Error{what + ": tcgetattr: " + errno_text()};
  cfmakeraw(&t);
  if (baud > 0) {
    const speed_t s = termios_speed(baud);
    if (s == B0) return Error{what + ": unsupported baud " + std::to_string(baud)};
    cfsetispeed(&t, s);
    cfsetospeed(&t, s);
  }
  t.c_cflag |= CLOCAL | CREAD;
  if (tcsetattr(fd, TCSANOW, &t) < 0) return Error{what + ": tcsetattr: " + errno_text()};
  return true;
}

}  // namespace

Result<std::unique_ptr<NmeaOutput>> NmeaOutput::open(const NmeaOutputOptions& options) {
  const std::string& target = options.target;
  const auto colon = target.find(':');
  if (colon == std::string::npos)
    return Error{"outputs.nmea.target: '" + target + "' has no kind:"};
  const std::string kind = target.substr(0, colon);
  const std::string rest = target.substr(colon + 1);
  std::unique_ptr<NmeaOutput> out(new NmeaOutput());
  out->description_ = target;
  if (kind == "file") {
    out->fd_ = ::open(rest.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC | O_NONBLOCK, 0644);
    if (out->fd_ < 0) return Error{target + ": " + errno_text()};
  } else if (kind == "serial") {
    out->fd_ = ::open(rest.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
    if (out->fd_ < 0) return Error{target + ": " + errno_text()};
    auto raw = make_raw(out->fd_, static_cast<int>(options.baud), target);
    if (!raw) return raw.error();
  } else if (kind == "pty") {
    out->fd_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
    if (out->fd_ < 0 || ::grantpt(out->fd_) < 0 || ::unlockpt(out->fd_) < 0) {
      return Error{target + ": posix_openpt: " + errno_text()};
    }
    char name[128];
    if (::ptsname_r(out->fd_, name, sizeof(name)) != 0) {
      return Error{target + ": ptsname: " + errno_text()};
    }
    out->pty_path_ = name;
    auto raw = make_raw(out->fd_, 0, target);
    if (!raw) return raw.error();
    // A stable name for gpsd's configuration; replaced if left over from a previous run.
    ::unlink(rest.c_str());
    if (::symlink(name, rest.c_str()) < 0) {
      return Error{target + ": symlink to " + out->pty_path_ + ": " + errno_text()};
    }
    out->symlink_path_ = rest;
  } else if (kind == "tcp") {
    const auto port_colon = rest.rfind(':');
    if (port_colon == std::string::npos) return Error{target + ": expected tcp:<address>:<port>"};
    const std::string address = rest.substr(0, port_colon);
    const int port = std::atoi(rest.c_str() + port_colon + 1);
    out->kind_ = Kind::kTcp;
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<std::uint16_t>(port));
    if (::inet_pton(AF_INET, address.c_str(), &addr.sin_addr) != 1) {
      return Error{target + ": '" + address + "' is not an IPv4 address"};
    }
    out->listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    const int on = 1;
    ::setsockopt(out->listen_fd_, SOL_SOCKET, SO_REUSEADDR, &on, sizeof(on));
    if (out->listen_fd_ < 0 ||
        ::bind(out->listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) < 0 ||
        ::listen(out->listen_fd_, 8) < 0) {
      return Error{target + ": " + errno_text()};
    }
    socklen_t len = sizeof(addr);
    ::getsockname(out->listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
    out->tcp_port_ = ntohs(addr.sin_port);
  } else {
    return Error{"outputs.nmea.target: unknown kind '" + kind + "' (serial, tcp, pty, file)"};
  }
  return out;
}

NmeaOutput::~NmeaOutput() {
  for (int c : clients_) ::close(c);
  if (listen_fd_ >= 0) ::close(listen_fd_);
  if (fd_ >= 0) ::close(fd_);
  if (!symlink_path_.empty()) ::unlink(symlink_path_.c_str());
}

void NmeaOutput::accept_clients() {
  for (;;) {
    const int c = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (c < 0) return;
    clients_.push_back(c);
  }
}

bool NmeaOutput::write_all_or_drop(int fd, std::string_view data) {
  const ssize_t n = ::send(fd, data.data(), data.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
  if (n < 0 && errno == ENOTSOCK) {
    const ssize_t w = ::write(fd, data.data(), data.size());
    if (w == static_cast<ssize_t>(data.size())) return true;
    dropped_ += data.size() - static_cast<std::size_t>(std::max<ssize_t>(w, 0));
    return w >= 0 || errno == EAGAIN || errno == EIO;  // EIO: pty without a reader yet
  }
  if (n == static_cast<ssize_t>(data.size())) return true;
  dropped_ += data.size() - static_cast<std::size_t>(std::max<ssize_t>(n, 0));
  return false;
}

void NmeaOutput::write(std::string_view sentences) {
  if (kind_ == Kind::kFd) {
    write_all_or_drop(fd_, sentences);
    return;
  }
  accept_clients();
  // A client that cannot take a whole burst is behind (or gone): drop it rather than queue.
  auto keep = std::remove_if(clients_.begin(), clients_.end(), [&](int c) {
    if (write_all_or_drop(c, sentences)) return false;
    ::close(c);
    return true;
  });
  clients_.erase(keep, clients_.end());
}

}  // namespace canyon
