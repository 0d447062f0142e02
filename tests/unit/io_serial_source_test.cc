// SerialSource through a pty pair: data, write, unplug (master closed) and replug with backoff.
//
// libserialport cannot open a pty (no sysfs entry, no modem lines): the source opens it through
// termios, raw 8N1 at the configured baud. The port name is a symlink, so "replugging"
// re-points it at a new pty, like udev's /dev/serial/by-id links.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <stdlib.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "drivers/io/serial_source.h"

namespace canyon {
namespace {

std::int64_t mono_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec;
}

// A pty master and its slave's name.
struct Pty {
  int master = -1;
  std::string slave;
  static Pty make(bool unlock = true) {
    Pty p;
    p.master = posix_openpt(O_RDWR | O_NOCTTY);
    EXPECT_GE(p.master, 0) << std::strerror(errno);
    EXPECT_EQ(grantpt(p.master), 0);
    if (unlock) {
      EXPECT_EQ(unlockpt(p.master), 0);
    }
    p.slave = ptsname(p.master);
    return p;
  }
  void close_master() {
    if (master >= 0) ::close(master);
    master = -1;
  }
};

class SerialPty : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/canyon_serial_XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    link_ = dir_ + "/imu0";
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  // Atomically points the link at `target` (rename over the old link).
  void point_link(const std::string& target) {
    const std::string tmp = link_ + ".new";
    std::filesystem::remove(tmp);
    ASSERT_EQ(symlink(target.c_str(), tmp.c_str()), 0) << std::strerror(errno);
    ASSERT_EQ(rename(tmp.c_str(), link_.c_str()), 0) << std::strerror(errno);
  }
  // Reads until `want` bytes arrived or 3 s passed.
  std::vector<std::byte> read_n(SerialSource& src, std::size_t want, std::int64_t* first_rx_ns) {
    std::vector<std::byte> got;
    std::byte buf[256];
    const std::int64_t deadline = mono_ns() + 3'000'000'000LL;
    while (got.size() < want && mono_ns() < deadline) {
      RxChunk chunk;
      const ReadStatus st = src.read(buf, 50, &chunk);
      if (st == ReadStatus::kData) {
        if (got.empty() && first_rx_ns != nullptr) *first_rx_ns = chunk.rx_mono_ns;
        got.insert(got.end(), buf, buf + chunk.size);
      } else {
        EXPECT_EQ(st, ReadStatus::kTimeout) << src.last_error();
      }
    }
    return got;
  }
  std::string dir_;
  std::string link_;
};

// Xbus GoToConfigAck + an MTData2 with bytes a cooked tty would mangle (CR, LF, XON, XOFF,
// ^C, DEL, 0xFF), so the test also proves the port is raw and 8-bit clean.
const std::vector<std::byte> kXbus = [] {
  const int raw[] = {0xFA, 0xFF, 0x31, 0x00, 0xD0, 0xFA, 0xFF, 0x36, 0x0B, 0x10, 0x20,
                     0x02, 0x0D, 0x0A, 0x10, 0x60, 0x04, 0x11, 0x13, 0x03, 0x7F, 0x00};
  std::vector<std::byte> v;
  for (int b : raw) v.push_back(static_cast<std::byte>(b));
  unsigned sum = 0;
  for (std::size_t i = 6; i < v.size(); ++i) sum += static_cast<unsigned>(v[i]);
  v.push_back(static_cast<std::byte>((0x100 - (sum & 0xFF)) & 0xFF));
  v.push_back(std::byte{0xFF});
  return v;
}();

TEST_F(SerialPty, OpenFailureNamesThePort) {
  SerialSource src(SerialOptions{dir_ + "/nothing", 115200, 10, 40});
  const auto r = src.open();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find(dir_ + "/nothing"), std::string::npos) << r.error().message;
  EXPECT_EQ(src.describe(), "serial:" + dir_ + "/nothing@115200");
  EXPECT_FALSE(src.connected());
}

// A pty the source cannot open (its master never unlocked it: open() fails with EIO) or cannot
// set (a baud termios has no rate for): the error names the link, the pty and the reason.
TEST_F(SerialPty, PtyFailuresNameThePathAndTheReason) {
  Pty locked = Pty::make(false);
  point_link(locked.slave);
  SerialSource src(SerialOptions{link_, 115200, 10, 40});
  auto r = src.open();
  ASSERT_FALSE(r.ok());
  const std::string& m = r.error().message;
  std::printf("[ serial ] %s\n", m.c_str());
  EXPECT_NE(m.find(link_), std::string::npos) << m;
  EXPECT_NE(m.find(locked.slave), std::string::npos) << m;
  EXPECT_NE(m.find(std::strerror(EIO)), std::string::npos) << m;
  EXPECT_EQ(src.last_error(), m);
  locked.close_master();

  Pty pty = Pty::make();
  point_link(pty.slave);
  SerialSource odd(SerialOptions{link_, 123456, 10, 40});
  r = odd.open();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("baud 123456"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find(pty.slave), std::string::npos) << r.error().message;
  pty.close_master();
}

TEST_F(SerialPty, DataUnplugAndReplugWithBackoff) {
  Pty pty = Pty::make();
  point_link(pty.slave);
  SerialSource src(SerialOptions{link_, 460800, 20, 160});
  const auto opened = src.open();
  ASSERT_TRUE(opened.ok()) << opened.error().message;
  ASSERT_TRUE(src.connected());
  EXPECT_TRUE(src.via_termios());  // libserialport refuses a pty: the termios path opened it
  // Raw 8N1 at the configured rate on the slave (the kernel keeps a pty's speed settings).
  {
    const int fd = ::open(pty.slave.c_str(), O_RDWR | O_NOCTTY);
    ASSERT_GE(fd, 0);
    termios t{};
    ASSERT_EQ(tcgetattr(fd, &t), 0);
    ::close(fd);
    EXPECT_EQ(cfgetispeed(&t), static_cast<speed_t>(B460800));
    EXPECT_EQ(t.c_lflag & (ICANON | ECHO | ISIG), 0U);
    EXPECT_EQ(t.c_iflag & (IXON | ICRNL | INLCR), 0U);
    EXPECT_EQ(t.c_cflag & CSIZE, static_cast<tcflag_t>(CS8));
  }

  // Device -> host: the bytes arrive unchanged, stamped with the monotonic clock at read.
  const std::int64_t before = mono_ns();
  ASSERT_EQ(::write(pty.master, kXbus.data(), kXbus.size()), static_cast<ssize_t>(kXbus.size()));
  std::int64_t rx_ns = 0;
  EXPECT_EQ(read_n(src, kXbus.size(), &rx_ns), kXbus);
  EXPECT_GE(rx_ns, before);
  EXPECT_LE(rx_ns, mono_ns());

  // Host -> device (config commands): GoToConfig.
  const std::byte go_to_config[] = {std::byte{0xFA}, std::byte{0xFF}, std::byte{0x30},
                                    std::byte{0x00}, std::byte{0xD1}};
  ASSERT_TRUE(src.write(go_to_config, 500).ok());
  std::byte echo[8];
  pollfd pfd{pty.master, POLLIN, 0};
  ASSERT_EQ(poll(&pfd, 1, 2000), 1);
  ASSERT_EQ(::read(pty.master, echo, sizeof(echo)), 5);
  EXPECT_EQ(0, std::memcmp(echo, go_to_config, 5));

  // Unplug: the source reports the loss once, naming the port.
  pty.close_master();
  std::byte buf[64];
  RxChunk chunk;
  ReadStatus st = ReadStatus::kTimeout;
  const std::int64_t unplug_deadline = mono_ns() + 2'000'000'000LL;
  while (st != ReadStatus::kError && mono_ns() < unplug_deadline) st = src.read(buf, 50, &chunk);
  ASSERT_EQ(st, ReadStatus::kError);
  EXPECT_FALSE(src.connected());
  EXPECT_EQ(src.disconnects(), 1U);
  EXPECT_NE(src.last_error().find(link_), std::string::npos) << src.last_error();
  EXPECT_NE(src.last_error().find("device lost"), std::string::npos) << src.last_error();
  std::filesystem::remove(link_);  // the device node is gone, as on a USB unplug

  // While unplugged: attempts are spaced by a doubling backoff (20, 40, 80, 160, 160 ... ms),
  // never a busy loop; each failed attempt is one kError naming the port.
  int errors = 0, calls = 0;
  const std::int64_t window_end = mono_ns() + 400'000'000LL;
  while (mono_ns() < window_end) {
    ++calls;
    if (src.read(buf, 30, &chunk) == ReadStatus::kError) {
      ++errors;
      EXPECT_NE(src.last_error().find(link_), std::string::npos) << src.last_error();
    }
  }
  // 20+40+80+160 = 300 ms: 4 attempts fit in 400 ms, 5 at most with scheduling slack.
  EXPECT_GE(errors, 3);
  EXPECT_LE(errors, 5);
  EXPECT_LE(calls, 400 / 30 + 10);   // every call slept
  EXPECT_EQ(src.backoff_ms(), 160);  // capped
  EXPECT_EQ(src.reconnects(), 0U);

  // Replug under the same name: the source reconnects by itself and data flows again.
  Pty pty2 = Pty::make();
  point_link(pty2.slave);
  const std::int64_t replug_deadline = mono_ns() + 3'000'000'000LL;
  while (!src.connected() && mono_ns() < replug_deadline) {
    st = src.read(buf, 50, &chunk);
    EXPECT_NE(st, ReadStatus::kData);
  }
  ASSERT_TRUE(src.connected()) << src.last_error();
  EXPECT_EQ(src.reconnects(), 1U);
  ASSERT_EQ(::write(pty2.master, kXbus.data(), kXbus.size()), static_cast<ssize_t>(kXbus.size()));
  EXPECT_EQ(read_n(src, kXbus.size(), nullptr), kXbus);
  src.close();
  pty2.close_master();
}

}  // namespace
}  // namespace canyon
