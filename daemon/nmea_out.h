// The NMEA output (GGA/RMC/GST text from drivers/nmea) to a serial port, TCP clients, a pty or a
// file, for gpsd and legacy consumers. Writes never block the publishing thread.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "config/canyond_config.h"
#include "core/common/result.h"

namespace canyon {

class NmeaOutput {
 public:
  // target: serial:/dev/ttyS1 | tcp:<address>:<port> | pty:<symlink> | file:<path>
  static Result<std::unique_ptr<NmeaOutput>> open(const NmeaOutputOptions& options);
  ~NmeaOutput();
  NmeaOutput(const NmeaOutput&) = delete;
  NmeaOutput& operator=(const NmeaOutput&) = delete;

  // Writes whole sentences. A consumer that cannot take them now (full pty, slow TCP client)
  // loses them and they are counted; a TCP client that fell behind is disconnected.
  void write(std::string_view sentences);

  std::string describe() const { return description_; }
  // For pty: the slave device the symlink points to (/dev/pts/N).
  const std::string& pty_path() const { return pty_path_; }
  std::uint64_t bytes_dropped() const { return dropped_; }
  std::size_t clients() const { return clients_.size(); }
  // TCP: the bound port (for tcp:...:0 in tests).
  int tcp_port() const { return tcp_port_; }

 private:
  NmeaOutput() = default;
  void accept_clients();
  bool write_all_or_drop(int fd, std::string_view data);

  enum class Kind { kFd, kTcp } kind_ = Kind::kFd;
  int fd_ = -1;         // serial, pty master or file
  int listen_fd_ = -1;  // tcp
  std::vector<int> clients_;
  std::string description_;
  std::string pty_path_;
  std::string symlink_path_;
  int tcp_port_ = 0;
  std::uint64_t dropped_ = 0;
};

}  // namespace canyon
