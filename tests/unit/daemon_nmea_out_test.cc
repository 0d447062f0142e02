// NMEA output targets: TCP clients, a pty (what gpsd would open) and a file get the sentences.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "daemon/nmea_out.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

const std::string kSentences =
    "$GPGGA,082000.00,3508.0000,N,13654.0000,E,1,14,1.1,50.0,M,0.0,M,,*4B\r\n";

std::string read_some(int fd, std::size_t want) {
  std::string out;
  while (out.size() < want) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 2000) <= 0) break;
    char buf[512];
    const ssize_t n = read(fd, buf, sizeof(buf));
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

TEST(NmeaOut, TcpClientsReceiveSentences) {
  NmeaOutputOptions o;
  o.target = "tcp:127.0.0.1:0";  // any free port
  auto out = NmeaOutput::open(o);
  ASSERT_TRUE(out.ok()) << out.error().message;
  ASSERT_GT((*out)->tcp_port(), 0);
  const int c = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>((*out)->tcp_port()));
  inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  ASSERT_EQ(connect(c, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  (*out)->write(kSentences);  // accepts the client, then sends
  EXPECT_EQ((*out)->clients(), 1u);
  EXPECT_EQ(read_some(c, kSentences.size()), kSentences);
  close(c);
  // A client that went away is dropped on a later write, not an error for the daemon.
  for (int i = 0; i < 3; ++i) (*out)->write(kSentences);
  EXPECT_EQ((*out)->clients(), 0u);
}

TEST(NmeaOut, PtyCarriesSentencesUnchanged) {
  const fs::path link = fs::temp_directory_path() / ("canyon_nmea_" + std::to_string(getpid()));
  NmeaOutputOptions o;
  o.target = "pty:" + link.string();
  auto out = NmeaOutput::open(o);
  ASSERT_TRUE(out.ok()) << out.error().message;
  ASSERT_TRUE(fs::is_symlink(link));
  EXPECT_EQ(fs::read_symlink(link).string(), (*out)->pty_path());
  // The consumer opens the symlink, as gpsd would with the configured device.
  const int fd = ::open(link.c_str(), O_RDONLY | O_NOCTTY);
  ASSERT_GE(fd, 0);
  termios t{};
  tcgetattr(fd, &t);
  cfmakeraw(&t);
  tcsetattr(fd, TCSANOW, &t);
  (*out)->write(kSentences);
  EXPECT_EQ(read_some(fd, kSentences.size()), kSentences);  // raw: \r\n kept
  close(fd);
  out->reset();
  EXPECT_FALSE(fs::exists(fs::symlink_status(link)));  // removed on close
}

TEST(NmeaOut, FileAppendsAndBadTargetsFail) {
  const fs::path file = fs::temp_directory_path() / ("canyon_nmea_" + std::to_string(getpid()));
  fs::remove(file);
  NmeaOutputOptions o;
  o.target = "file:" + file.string();
  {
    auto out = NmeaOutput::open(o);
    ASSERT_TRUE(out.ok()) << out.error().message;
    (*out)->write(kSentences);
    (*out)->write(kSentences);
  }
  std::ifstream in(file, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  EXPECT_EQ(s.str(), kSentences + kSentences);
  fs::remove(file);
  o.target = "serial:/dev/canyon_no_such_tty";
  EXPECT_FALSE(NmeaOutput::open(o).ok());
  o.target = "tcp:not-an-address:10110";
  EXPECT_FALSE(NmeaOutput::open(o).ok());
}

}  // namespace
}  // namespace canyon
