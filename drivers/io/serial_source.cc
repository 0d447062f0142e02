// Serial-port ByteSource: libserialport for opening and line settings, poll()/read() for data;
// a pseudo-terminal (which libserialport cannot open) through termios directly.
#include "drivers/io/serial_source.h"

#include <fcntl.h>
#include <libserialport.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <thread>

#include "drivers/io/termios_speed.h"

namespace canyon {
namespace {

std::string sp_error_text() {
  char* msg = sp_last_error_message();
  std::string s = msg != nullptr ? msg : "unknown error";
  sp_free_error_message(msg);
  return s;
}

}  // namespace

SerialSource::SerialSource(SerialOptions options) : options_(std::move(options)) {
  if (options_.reconnect_initial_ms < 1) options_.reconnect_initial_ms = 1;
  if (options_.reconnect_max_ms < options_.reconnect_initial_ms) {
    options_.reconnect_max_ms = options_.reconnect_initial_ms;
  }
}

SerialSource::~SerialSource() { close(); }

std::int64_t SerialSource::now_ns_() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec;
}

std::string SerialSource::describe() const {
  return "serial:" + options_.port + "@" + std::to_string(options_.baud);
}

Result<bool> SerialSource::open_port_() {
  const std::string where = describe();
  // libserialport looks the device up under /sys/class/tty/<name>, which only works for the
  // real /dev node, not for a by-id symlink.
  char resolved[PATH_MAX];
  if (realpath(options_.port.c_str(), resolved) == nullptr) {
    return Error{where + ": cannot resolve device path: " + std::strerror(errno)};
  }
  resolved_ = resolved;
  // A pty slave has no sysfs entry and no modem lines: libserialport refuses it, termios opens it.
  if (resolved_.rfind("/dev/pts/", 0) == 0) return open_termios_();
  sp_port* port = nullptr;
  if (sp_get_port_by_name(resolved_.c_str(), &port) != SP_OK) {
    const std::string why = sp_error_text();
    // Any other terminal libserialport does not know (a pty under another name, a tty driver
    // without sysfs details) still opens through termios.
    if (open_termios_().ok()) return true;
    return Error{where + ": " + resolved_ + " is not a serial port: " + why};
  }
  if (sp_open(port, SP_MODE_READ_WRITE) != SP_OK) {
    std::string why = sp_error_text();
    sp_free_port(port);
    return Error{where + ": open failed: " + why};
  }
  const char* step = nullptr;
  if (sp_set_baudrate(port, options_.baud) != SP_OK) {
    step = "baud rate";
  } else if (sp_set_bits(port, 8) != SP_OK) {
    step = "8 data bits";
  } else if (sp_set_parity(port, SP_PARITY_NONE) != SP_OK) {
    step = "no parity";
  } else if (sp_set_stopbits(port, 1) != SP_OK) {
    step = "1 stop bit";
  } else if (sp_set_flowcontrol(port, SP_FLOWCONTROL_NONE) != SP_OK) {
    step = "no flow control";
  }
  int fd = -1;
  if (step == nullptr && sp_get_port_handle(port, &fd) != SP_OK) step = "port handle";
  if (step != nullptr) {
    std::string why = sp_error_text();
    sp_close(port);
    sp_free_port(port);
    return Error{where + ": cannot set " + step + ": " + why};
  }
  port_ = port;
  fd_ = fd;
  backoff_ms_ = 0;
  return true;
}

Result<bool> SerialSource::open_termios_() {
  const std::string where = describe() + " (" + resolved_ + ", termios)";
  const speed_t speed = termios_speed(options_.baud);
  if (speed == B0) {
    return Error{where + ": baud " + std::to_string(options_.baud) +
                 " has no termios rate (1200 ... 921600)"};
  }
  const int fd = ::open(resolved_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return Error{where + ": open failed: " + std::strerror(errno)};
  const char* step = nullptr;
  termios tio{};
  if (isatty(fd) == 0) {
    step = "a terminal (isatty)";
  } else if (tcgetattr(fd, &tio) != 0) {
    step = "the line settings (tcgetattr)";
  } else {
    // Raw 8N1 without flow control: bytes pass unchanged (no CR/LF mapping, no XON/XOFF, no echo).
    cfmakeraw(&tio);
    tio.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | CRTSCTS | PARENB);
    tio.c_cflag |= CLOCAL | CREAD | CS8;
    tio.c_cc[VMIN] = 0;
    tio.c_cc[VTIME] = 0;
    if (cfsetispeed(&tio, speed) != 0 || cfsetospeed(&tio, speed) != 0) {
      step = "the baud rate (cfsetspeed)";
    } else if (tcsetattr(fd, TCSANOW, &tio) != 0) {
      step = "raw 8N1 (tcsetattr)";
    }
  }
  if (step != nullptr) {
    const int err = errno;
    ::close(fd);
    return Error{where + ": cannot set " + step + ": " + std::strerror(err)};
  }
  fd_ = fd;
  backoff_ms_ = 0;
  return true;
}

void SerialSource::release_() {
  if (port_ != nullptr) {
    sp_close(port_);
    sp_free_port(port_);
    port_ = nullptr;
  } else if (fd_ >= 0) {
    ::close(fd_);
  }
  fd_ = -1;
}

Result<bool> SerialSource::open() {
  close();
  wanted_ = true;
  auto r = open_port_();
  if (r.ok()) {
    last_error_.clear();
    return r;
  }
  last_error_ = r.error().message;
  backoff_ms_ = options_.reconnect_initial_ms;
  next_attempt_ns_ = now_ns_() + static_cast<std::int64_t>(backoff_ms_) * 1'000'000;
  return r;
}

void SerialSource::close() {
  wanted_ = false;
  release_();
}

void SerialSource::lose_port_(const std::string& why) {
  ++disconnects_;
  last_error_ = describe() + ": device lost (" + why + "); reconnecting";
  release_();
  backoff_ms_ = options_.reconnect_initial_ms;
  next_attempt_ns_ = now_ns_() + static_cast<std::int64_t>(backoff_ms_) * 1'000'000;
}

ReadStatus SerialSource::read(std::span<std::byte> buffer, int timeout_ms, RxChunk* chunk) {
  const std::int64_t deadline_ns = now_ns_() + static_cast<std::int64_t>(timeout_ms) * 1'000'000;
  if (!connected()) {
    if (!wanted_) {
      last_error_ = describe() + ": read on a closed source";
      return ReadStatus::kError;
    }
    const std::int64_t now = now_ns_();
    if (now < next_attempt_ns_) {
      const std::int64_t wake = next_attempt_ns_ < deadline_ns ? next_attempt_ns_ : deadline_ns;
      if (wake > now) std::this_thread::sleep_for(std::chrono::nanoseconds(wake - now));
      if (now_ns_() < next_attempt_ns_) return ReadStatus::kTimeout;
    }
    auto r = open_port_();
    if (!r.ok()) {
      last_error_ =
          r.error().message + " (retry in " +
          std::to_string(backoff_ms_ * 2 > options_.reconnect_max_ms ? options_.reconnect_max_ms
                                                                     : backoff_ms_ * 2) +
          " ms)";
      backoff_ms_ =
          backoff_ms_ * 2 > options_.reconnect_max_ms ? options_.reconnect_max_ms : backoff_ms_ * 2;
      next_attempt_ns_ = now_ns_() + static_cast<std::int64_t>(backoff_ms_) * 1'000'000;
      return ReadStatus::kError;
    }
    ++reconnects_;
    last_error_.clear();
  }
  const std::int64_t left_ns = deadline_ns - now_ns_();
  const int wait_ms = left_ns > 0 ? static_cast<int>((left_ns + 999'999) / 1'000'000) : 0;
  pollfd pfd{fd_, POLLIN, 0};
  const int ready = ::poll(&pfd, 1, wait_ms);
  if (ready < 0) {
    if (errno == EINTR) return ReadStatus::kTimeout;
    lose_port_(std::string("poll: ") + std::strerror(errno));
    return ReadStatus::kError;
  }
  if (ready == 0) return ReadStatus::kTimeout;
  if ((pfd.revents & POLLIN) == 0) {
    lose_port_((pfd.revents & POLLHUP) != 0 ? "hang-up" : "poll error");
    return ReadStatus::kError;
  }
  const ssize_t n = ::read(fd_, buffer.data(), buffer.size());
  const std::int64_t rx_ns = now_ns_();
  if (n > 0) {
    chunk->rx_mono_ns = rx_ns;
    chunk->size = static_cast<std::size_t>(n);
    chunk->port = 0;
    return ReadStatus::kData;
  }
  if (n < 0 && (errno == EAGAIN || errno == EINTR)) return ReadStatus::kTimeout;
  // A tty reads 0 after a hang-up; a vanished USB adapter or a closed pty master gives EIO.
  lose_port_(n == 0 ? "end of file" : std::string("read: ") + std::strerror(errno));
  return ReadStatus::kError;
}

Result<bool> SerialSource::write(std::span<const std::byte> bytes, int timeout_ms) {
  if (!connected()) return Error{describe() + ": write while not connected"};
  if (port_ == nullptr) return write_termios_(bytes, timeout_ms < 1 ? 1 : timeout_ms);
  const int n = sp_blocking_write(port_, bytes.data(), bytes.size(),
                                  static_cast<unsigned>(timeout_ms < 1 ? 1 : timeout_ms));
  if (n < 0) return Error{describe() + ": write failed: " + sp_error_text()};
  if (static_cast<std::size_t>(n) != bytes.size()) {
    return Error{describe() + ": write timed out after " + std::to_string(n) + " of " +
                 std::to_string(bytes.size()) + " bytes"};
  }
  return true;
}

Result<bool> SerialSource::write_termios_(std::span<const std::byte> bytes, int timeout_ms) {
  const std::int64_t deadline_ns = now_ns_() + static_cast<std::int64_t>(timeout_ms) * 1'000'000;
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EINTR) {
      return Error{describe() + ": write failed: " + std::strerror(errno)};
    }
    const std::int64_t left_ns = deadline_ns - now_ns_();
    if (left_ns <= 0) break;
    pollfd pfd{fd_, POLLOUT, 0};
    ::poll(&pfd, 1, static_cast<int>((left_ns + 999'999) / 1'000'000));
  }
  if (done != bytes.size()) {
    return Error{describe() + ": write timed out after " + std::to_string(done) + " of " +
                 std::to_string(bytes.size()) + " bytes"};
  }
  return true;
}

}  // namespace canyon
