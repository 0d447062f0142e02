// canyond live in a test: the test's clock, a pty the test writes as the receiver would, canyond
// as a child process (it opens the pty slave through termios), and UBX framing of recorded logs.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

namespace canyon::testing {

inline constexpr std::int64_t kLiveNsPerS = 1'000'000'000;

inline std::int64_t mono_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * kLiveNsPerS + ts.tv_nsec;
}

inline void sleep_until_ns(std::int64_t t_ns) {
  timespec ts{};
  ts.tv_sec = t_ns / kLiveNsPerS;
  ts.tv_nsec = t_ns % kLiveNsPerS;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

inline std::int64_t s_to_ns(double s) { return static_cast<std::int64_t>(s * 1e9); }
template <typename T>
T read_le(const std::uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));  // x86-64 and the UBX wire order are both little-endian
  return v;
}

inline bool valid_ubx(const std::vector<std::uint8_t>& b, std::size_t i, std::size_t* size) {
  if (i + 8 > b.size() || b[i] != 0xB5 || b[i + 1] != 0x62) return false;
  const std::size_t len = b[i + 4] | (static_cast<std::size_t>(b[i + 5]) << 8);
  if (i + 8 + len > b.size()) return false;
  std::uint8_t a = 0, c = 0;
  for (std::size_t j = i + 2; j < i + 6 + len; ++j) {
    a = static_cast<std::uint8_t>(a + b[j]);
    c = static_cast<std::uint8_t>(c + a);
  }
  if (a != b[i + 6 + len] || c != b[i + 7 + len]) return false;
  *size = len + 8;
  return true;
}

// Byte ranges of a log, one per epoch.
using Chunks = std::vector<std::pair<std::size_t, std::size_t>>;

// A UBX log cut after every RXM-RAWX frame: each chunk is one receiver epoch (the SFRBX and NAV
// frames before its RAWX with it), as the receiver sends it once per measurement epoch.
inline Chunks ubx_epochs(const std::vector<std::uint8_t>& b) {
  Chunks out;
  std::size_t begin = 0;
  for (std::size_t i = 0; i < b.size();) {
    std::size_t size = 0;
    if (!valid_ubx(b, i, &size)) {
      ++i;
      continue;
    }
    if (b[i + 2] == 0x02 && b[i + 3] == 0x15) {
      out.emplace_back(begin, i + size);
      begin = i + size;
    }
    i += size;
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// The pty the test owns: master written by the test, slave opened by canyond through the link.

struct Pty {
  int master = -1;
  std::string slave;

  bool open(std::string* err) {
    master = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (master < 0 || grantpt(master) != 0 || unlockpt(master) != 0) {
      *err = std::string("posix_openpt: ") + std::strerror(errno);
      return false;
    }
    // Not inherited by canyond: a copy of the master in the child would keep the pty from
    // hanging up when the test "unplugs" it.
    fcntl(master, F_SETFD, FD_CLOEXEC);
    slave = ptsname(master);
    // Raw from the start: bytes written before canyond configures the port must not be echoed
    // or line-edited by a canonical line discipline.
    const int s = ::open(slave.c_str(), O_RDWR | O_NOCTTY);
    if (s < 0) {
      *err = slave + ": " + std::strerror(errno);
      return false;
    }
    termios t{};
    tcgetattr(s, &t);
    cfmakeraw(&t);
    tcsetattr(s, TCSANOW, &t);
    ::close(s);
    return true;
  }
  void close() {
    if (master >= 0) ::close(master);
    master = -1;
  }
  // All bytes or false after timeout_ms (a reader that stopped reading fails the test, not
  // hangs it).
  bool write_all(const std::uint8_t* p, std::size_t n, int timeout_ms) {
    const std::int64_t deadline = mono_ns() + static_cast<std::int64_t>(timeout_ms) * 1'000'000;
    while (n > 0) {
      const ssize_t w = ::write(master, p, n);
      if (w > 0) {
        p += w;
        n -= static_cast<std::size_t>(w);
        continue;
      }
      if (w < 0 && errno != EAGAIN && errno != EINTR) return false;
      if (mono_ns() > deadline) return false;
      pollfd pfd{master, POLLOUT, 0};
      poll(&pfd, 1, 20);
    }
    // canyond writes nothing to the receiver; drain anyway so that nothing could ever block.
    std::uint8_t sink[512];
    while (::read(master, sink, sizeof(sink)) > 0) {
    }
    return true;
  }
  ~Pty() { close(); }
};

// ---------------------------------------------------------------------------------------------
// canyond as a child process.

class Daemon {
 public:
  bool start(const std::vector<std::string>& args, const std::filesystem::path& log) {
    pid_ = fork();
    if (pid_ == 0) {
      const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd >= 0) {
        dup2(fd, STDOUT_FILENO);
        dup2(fd, STDERR_FILENO);
      }
      for (int i = STDERR_FILENO + 1; i < 1024; ++i) ::close(i);  // nothing of the test's
      std::vector<char*> argv;
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    return pid_ > 0;
  }
  bool alive() {
    if (pid_ <= 0) return false;
    int st = 0;
    const pid_t r = waitpid(pid_, &st, WNOHANG);
    if (r == 0) return true;
    status_ = st;
    pid_ = -1;
    return false;
  }
  // Waits up to timeout_s for the process to exit by itself; true when it did.
  bool wait_exit(double timeout_s) {
    const std::int64_t until = mono_ns() + s_to_ns(timeout_s);
    while (alive() && mono_ns() < until) sleep_until_ns(mono_ns() + 50'000'000);
    return !alive();
  }
  // SIGTERM, then SIGKILL after timeout_s; the wait status (-1 when it had to be killed).
  int stop(double timeout_s) {
    if (pid_ <= 0) return status_;
    kill(pid_, SIGTERM);
    const std::int64_t deadline = mono_ns() + s_to_ns(timeout_s);
    for (;;) {
      int st = 0;
      if (waitpid(pid_, &st, WNOHANG) == pid_) {
        pid_ = -1;
        status_ = st;
        return st;
      }
      if (mono_ns() > deadline) {
        kill(pid_, SIGKILL);
        waitpid(pid_, &st, 0);
        pid_ = -1;
        status_ = -1;
        return -1;
      }
      sleep_until_ns(mono_ns() + 20'000'000);
    }
  }
  ~Daemon() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }

 private:
  pid_t pid_ = -1;
  int status_ = -1;
};

}  // namespace canyon::testing
