// Live UDP source on 127.0.0.1: the HDL-32E capture's payloads sent by a thread arrive intact.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <ctime>
#include <thread>
#include <vector>

#include "drivers/io/pcap_source.h"
#include "drivers/io/udp_source.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

std::vector<std::vector<std::byte>> payloads(const std::string& rel) {
  PcapSource src(PcapSourceOptions{testing::shared_data(rel)});
  EXPECT_TRUE(src.open().ok());
  std::vector<std::vector<std::byte>> out;
  std::vector<std::byte> buf(2048);
  RxChunk c;
  while (src.read(buf, 0, &c) == ReadStatus::kData) {
    out.emplace_back(buf.begin(), buf.begin() + static_cast<long>(c.size));
  }
  return out;
}

// Sends each payload to 127.0.0.1:port, `gap` apart (the sensor's ~553 us would be real time).
void send_all(const std::vector<std::vector<std::byte>>& p, std::uint16_t port,
              std::chrono::microseconds gap) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(port);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  for (const auto& d : p) {
    ::sendto(fd, d.data(), d.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof(to));
    std::this_thread::sleep_for(gap);
  }
  ::close(fd);
}

std::int64_t mono_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1'000'000'000LL + ts.tv_nsec;
}

class UdpStamps : public ::testing::TestWithParam<bool> {};

TEST_P(UdpStamps, PcapPayloadsArriveInOrderWithIncreasingTimes) {
  CANYON_REQUIRE_SHARED("velodyne_pcap/sample_velodyne_hdl32.pcap");
  const auto sent = payloads("velodyne_pcap/sample_velodyne_hdl32.pcap");
  ASSERT_EQ(sent.size(), 500U);
  UdpSourceOptions opt;
  opt.bind_address = "127.0.0.1";
  opt.port = 0;
  opt.rcvbuf_bytes = 2 * 1024 * 1024;
  opt.kernel_timestamps = GetParam();
  UdpSource src(opt);
  ASSERT_TRUE(src.open().ok()) << src.last_error();
  ASSERT_NE(src.bound_port(), 0);
  // Linux doubles the request for bookkeeping; at least what we asked for must be granted
  // (SO_RCVBUFFORCE as root; otherwise capped by net.core.rmem_max).
  if (geteuid() == 0) {
    EXPECT_GE(src.rcvbuf_bytes(), opt.rcvbuf_bytes);
  }
  const std::int64_t t_before = mono_ns();
  std::thread sender(send_all, std::cref(sent), src.bound_port(), std::chrono::microseconds(50));
  std::vector<std::byte> buf(2048);
  std::size_t got = 0;
  std::int64_t prev = 0;
  RxChunk c;
  while (got < sent.size()) {
    const ReadStatus st = src.read(buf, 2000, &c);
    ASSERT_EQ(st, ReadStatus::kData) << "after " << got << " datagrams: " << src.last_error();
    ASSERT_EQ(c.size, sent[got].size());
    EXPECT_EQ(std::memcmp(buf.data(), sent[got].data(), c.size), 0) << "datagram " << got;
    EXPECT_GT(c.rx_mono_ns, prev) << "datagram " << got;
    EXPECT_EQ(c.port, src.bound_port());
    prev = c.rx_mono_ns;
    ++got;
  }
  sender.join();
  EXPECT_GE(prev, t_before);
  EXPECT_LE(prev, mono_ns());
  EXPECT_EQ(src.kernel_drops(), 0U);
  EXPECT_EQ(src.truncated(), 0U);
}

INSTANTIATE_TEST_SUITE_P(KernelAndReadStamps, UdpStamps, ::testing::Values(true, false));

TEST(UdpSource, TimeoutWhenNothingArrives) {
  UdpSourceOptions opt;
  opt.bind_address = "127.0.0.1";
  opt.port = 0;
  UdpSource src(opt);
  ASSERT_TRUE(src.open().ok());
  std::vector<std::byte> buf(2048);
  RxChunk c;
  const std::int64_t t0 = mono_ns();
  EXPECT_EQ(src.read(buf, 50, &c), ReadStatus::kTimeout);
  EXPECT_GE(mono_ns() - t0, 45'000'000);
}

TEST(UdpSource, KernelDropsAreCountedWhenTheBufferOverflows) {
  UdpSourceOptions opt;
  opt.bind_address = "127.0.0.1";
  opt.port = 0;
  opt.rcvbuf_bytes = 4096;  // the kernel's minimum is a couple of datagrams
  UdpSource src(opt);
  ASSERT_TRUE(src.open().ok());
  std::vector<std::vector<std::byte>> burst(200, std::vector<std::byte>(1206, std::byte(1)));
  send_all(burst, src.bound_port(), std::chrono::microseconds(0));
  std::vector<std::byte> buf(2048);
  RxChunk c;
  std::uint64_t got = 0;
  while (src.read(buf, 100, &c) == ReadStatus::kData) ++got;
  EXPECT_LT(got, 200U);
  // The kernel reports its running drop total with the next datagram it queues.
  send_all({std::vector<std::byte>(10)}, src.bound_port(), std::chrono::microseconds(0));
  ASSERT_EQ(src.read(buf, 1000, &c), ReadStatus::kData);
  EXPECT_EQ(c.size, 10U);
  EXPECT_EQ(got + src.kernel_drops(), 200U);
}

TEST(UdpSource, BadAddressIsAnError) {
  UdpSourceOptions opt;
  opt.bind_address = "999.1.1.1";
  UdpSource src(opt);
  const auto r = src.open();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("999.1.1.1"), std::string::npos);
}

}  // namespace
}  // namespace canyon
