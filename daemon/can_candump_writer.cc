// candump -L log lines written as frames are sent (CandumpFileWriter).
#include "daemon/can_candump_writer.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>

#include "daemon/can_candump.h"

namespace canyon {
namespace {

int open_log(const std::string& path) {
  return ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC | O_NOCTTY, 0644);
}

}  // namespace

Result<std::unique_ptr<CandumpFileWriter>> CandumpFileWriter::open(const std::string& path,
                                                                   std::string bus) {
  const int fd = open_log(path);
  if (fd < 0) return Error{"candump log " + path + ": " + std::strerror(errno)};
  return std::unique_ptr<CandumpFileWriter>(new CandumpFileWriter(fd, path, std::move(bus)));
}

CandumpFileWriter::~CandumpFileWriter() {
  if (fd_ >= 0) ::close(fd_);
}

CanSendResult CandumpFileWriter::write(const CanFrame& frame, std::int64_t t_unix_ns) {
  if (reopen_.exchange(false, std::memory_order_relaxed)) {
    const int fd = open_log(path_);
    if (fd >= 0) {
      ::close(fd_);
      fd_ = fd;
    } else {
      spdlog::warn("candump log {}: reopen failed ({}); still writing to the old file", path_,
                   std::strerror(errno));
    }
  }
  std::array<char, kMaxCandumpLine + 1> line{};
  std::size_t n =
      format_candump_line(t_unix_ns / 1000, bus_, frame,
                          std::span<char, kMaxCandumpLine>(line.data(), kMaxCandumpLine));
  line[n++] = '\n';
  const ssize_t w = ::write(fd_, line.data(), n);
  if (w < 0) return {CanSendStatus::kError, errno};
  if (static_cast<std::size_t>(w) != n) return {CanSendStatus::kError, EIO};
  ++lines_;
  return {};
}

}  // namespace canyon
