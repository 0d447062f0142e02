// NTRIP client against an in-test loopback caster: v2 chunked, v1, GGA upload, refusals,
// reconnect — and credentials that never show up in errors.
#include <gtest/gtest.h>
#include <sys/socket.h>

#include <atomic>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "drivers/rtcm3/ntrip_client.h"
#include "drivers/rtcm3/rtcm3_parser.h"
#include "tests/unit/rtcm3_test_support.h"

namespace canyon::rtcm3 {
namespace {

using canyon::testing::Listener;

// The 1005 example of RTCM 10403.3 (see rtcm3_parser_test.cc).
const std::string kFrame1005(
    "\xD3\x00\x13\x3E\xD7\xD3\x02\x02\x98\x0E\xDE\xEF\x34\xB4\xBD\x62"
    "\xAC\x09\x41\x98\x6F\x33\x36\x0B\x98",
    25);
constexpr char kUser[] = "rover7";
constexpr char kPassword[] = "Pa55-w0rd!";

// A caster thread serving `connections` connections in turn, each handled by `handler`.
class Caster {
 public:
  using Handler = std::function<void(int fd, const std::string& request, int index)>;
  Caster(int connections, Handler handler) {
    thread_ = std::thread([this, connections, handler] {
      for (int k = 0; k < connections && !stop_; ++k) {
        int fd = -1;
        while (fd < 0 && !stop_) fd = listener_.accept(100);
        if (fd < 0) return;
        const std::string req = canyon::testing::read_request_head(fd, 3000);
        {
          std::lock_guard<std::mutex> lock(mu_);
          requests_.push_back(req);
        }
        handler(fd, req, k);
        ::close(fd);
      }
    });
  }
  ~Caster() {
    stop_ = true;
    thread_.join();
  }
  std::uint16_t port() const { return listener_.port(); }
  std::vector<std::string> requests() {
    std::lock_guard<std::mutex> lock(mu_);
    return requests_;
  }
  std::atomic<bool> stop_{false};

 private:
  Listener listener_;
  std::mutex mu_;
  std::vector<std::string> requests_;
  std::thread thread_;
};

NtripOptions options(std::uint16_t port, int version) {
  NtripOptions o;
  o.port = port;
  o.mountpoint = "CANYON0";
  o.user = kUser;
  o.password = kPassword;
  o.version = version;
  o.initial_backoff_ms = 100;
  o.max_backoff_ms = 800;
  o.response_timeout_ms = 2000;
  return o;
}

void expect_no_credentials(const std::string& text) {
  EXPECT_EQ(text.find(kPassword), std::string::npos) << text;
  EXPECT_EQ(text.find(kUser), std::string::npos) << text;
  EXPECT_EQ(text.find(base64_encode(std::string(kUser) + ":" + kPassword)), std::string::npos)
      << text;
}

struct Count1005 : Sink {
  int n = 0;
  void on_station(const StationArp& s) override { n += s.station_id == 2003 ? 1 : 0; }
};

// Reads until `want` frames decoded or `ms` passed; returns the parser's count.
int read_frames(NtripClient* client, int want, int ms) {
  Count1005 sink;
  Parser parser(&sink);
  std::vector<std::byte> buf(512);
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (sink.n < want && std::chrono::steady_clock::now() < until) {
    RxChunk chunk;
    if (client->read(buf, 100, &chunk) == ReadStatus::kData) {
      parser.feed(std::span<const std::byte>(buf.data(), chunk.size));
    }
  }
  EXPECT_EQ(parser.stats().bad_checksum, 0u);
  return sink.n;
}

TEST(NtripClient, V2ChunkedStreamWithGgaUpload) {
  constexpr int kFrames = 40;
  std::atomic<int> gga_lines{0};
  std::string gga_seen;
  std::mutex gga_mu;
  Caster caster(1, [&](int fd, const std::string&, int) {
    const std::string head =
        "HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\nContent-Type: gnss/data\r\n"
        "Transfer-Encoding: chunked\r\n\r\n";
    canyon::testing::send_all(fd, head.data(), head.size());
    // The frames cut into chunks of odd sizes that straddle frame boundaries.
    std::string body;
    for (int k = 0; k < kFrames; ++k) body += kFrame1005;
    std::size_t pos = 0, size = 1;
    std::string received;
    while (pos < body.size()) {
      const std::size_t n = std::min(size, body.size() - pos);
      char hex[16];
      std::snprintf(hex, sizeof(hex), "%zx\r\n", n);
      const std::string chunk = hex + body.substr(pos, n) + "\r\n";
      canyon::testing::send_all(fd, chunk.data(), chunk.size());
      pos += n;
      size = size * 3 % 61 + 1;
      std::this_thread::sleep_for(std::chrono::milliseconds(60));
      // Collect what the client uploads (GGA lines).
      char buf[512];
      const ssize_t r = ::recv(fd, buf, sizeof(buf), MSG_DONTWAIT);
      if (r > 0) received.append(buf, static_cast<std::size_t>(r));
    }
    std::size_t at = 0;
    while ((at = received.find("$GPGGA", at)) != std::string::npos) {
      ++gga_lines;
      ++at;
    }
    std::lock_guard<std::mutex> lock(gga_mu);
    gga_seen = received;
    canyon::testing::send_all(fd, "0\r\n\r\n", 5);
  });
  NtripOptions o = options(caster.port(), 2);
  o.gga_sentence = "$GPGGA,020054.00,2218.3459,N,11410.8292,E,1,12,0.8,28.3,M,-2.5,M,,*4B";
  o.gga_interval_s = 1;
  NtripClient client(o);
  const Result<bool> r = client.open();
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(client.chunked());
  EXPECT_EQ(client.protocol_version(), 2);
  EXPECT_EQ(read_frames(&client, kFrames, 15000), kFrames);
  // The caster thread ends after the last chunk: wait for it before reading its record.
  for (int k = 0; k < 100 && gga_lines == 0; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const auto reqs = caster.requests();
  ASSERT_EQ(reqs.size(), 1u);
  EXPECT_EQ(reqs[0].rfind("GET /CANYON0 HTTP/1.1\r\n", 0), 0u) << reqs[0];
  EXPECT_NE(reqs[0].find("Ntrip-Version: Ntrip/2.0\r\n"), std::string::npos);
  EXPECT_NE(reqs[0].find("Authorization: Basic " +
                         base64_encode(std::string(kUser) + ":" + kPassword) + "\r\n"),
            std::string::npos);
  // About 2.5 s of streaming at one GGA per second, the first right after the response.
  EXPECT_GE(gga_lines.load(), 2);
  EXPECT_LE(gga_lines.load(), 4);
  EXPECT_EQ(client.gga_sent(), static_cast<std::uint64_t>(gga_lines.load()));
  {
    std::lock_guard<std::mutex> lock(gga_mu);
    EXPECT_NE(gga_seen.find(o.gga_sentence + "\r\n"), std::string::npos);
  }
  expect_no_credentials(client.describe());
}

TEST(NtripClient, V1IcyStreamFromProvider) {
  int provider_calls = 0;
  Caster caster(1, [&](int fd, const std::string&, int) {
    const std::string data = "ICY 200 OK\r\n" + kFrame1005 + kFrame1005 + kFrame1005;
    canyon::testing::send_all(fd, data.data(), data.size());
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  });
  NtripOptions o = options(caster.port(), 1);
  o.gga_provider = [&] {
    ++provider_calls;
    return std::string("$GPGGA,000000.00,0000.0000,N,00000.0000,E,1,5,1.0,0.0,M,0.0,M,,*60");
  };
  NtripClient client(o);
  ASSERT_TRUE(client.open().ok()) << client.last_error();
  EXPECT_EQ(client.protocol_version(), 1);
  EXPECT_FALSE(client.chunked());
  EXPECT_EQ(read_frames(&client, 3, 5000), 3);
  EXPECT_EQ(provider_calls, 1);
  const auto reqs = caster.requests();
  ASSERT_EQ(reqs.size(), 1u);
  EXPECT_EQ(reqs[0].rfind("GET /CANYON0 HTTP/1.0\r\n", 0), 0u);
  EXPECT_EQ(reqs[0].find("Ntrip-Version"), std::string::npos);
}

struct Refusal {
  const char* response;
  const char* expect;
};

class NtripRefusal : public ::testing::TestWithParam<Refusal> {};

TEST_P(NtripRefusal, ClearErrorWithoutCredentials) {
  const Refusal ref = GetParam();
  Caster caster(1, [&](int fd, const std::string&, int) {
    canyon::testing::send_all(fd, ref.response, std::strlen(ref.response));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  });
  NtripClient client(options(caster.port(), 2));
  const Result<bool> r = client.open();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find(ref.expect), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("ntrip://127.0.0.1:"), std::string::npos);
  expect_no_credentials(r.error().message);
  expect_no_credentials(client.last_error());
  EXPECT_FALSE(client.connected());
  EXPECT_EQ(client.failed_attempts(), 1u);
}

INSTANTIATE_TEST_SUITE_P(
    Responses, NtripRefusal,
    ::testing::Values(
        Refusal{"HTTP/1.1 401 Unauthorized\r\nWWW-Authenticate: Basic realm=\"x\"\r\n\r\n",
                "401 Unauthorized"},
        Refusal{"HTTP/1.1 404 Not Found\r\n\r\n", "mountpoint not found: 'CANYON0'"},
        Refusal{"SOURCETABLE 200 OK\r\nSTR;OTHER;...\r\nENDSOURCETABLE\r\n",
                "mountpoint not found: 'CANYON0' is not offered, the caster answered with its "
                "source table"},
        Refusal{"HTTP/1.1 200 OK\r\nContent-Type: gnss/sourcetable\r\n\r\nSTR;X\r\n",
                "mountpoint not found: 'CANYON0' is not offered, the caster answered with its "
                "source table"},
        Refusal{"SSH-2.0-OpenSSH_9.2\r\n", "not an NTRIP caster response"}));

TEST(NtripClient, ReconnectsAfterTheCasterDropsTheStream) {
  Caster caster(2, [&](int fd, const std::string&, int) {
    const std::string data = "ICY 200 OK\r\n" + kFrame1005 + kFrame1005;
    canyon::testing::send_all(fd, data.data(), data.size());
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  });
  NtripClient client(options(caster.port(), 1));
  ASSERT_TRUE(client.open().ok());
  EXPECT_EQ(read_frames(&client, 2, 3000), 2);
  // The caster closes: an error, then a reconnect after the backoff, then data again.
  std::vector<std::byte> buf(512);
  bool saw_error = false;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!saw_error && std::chrono::steady_clock::now() < until) {
    RxChunk chunk;
    saw_error = client.read(buf, 100, &chunk) == ReadStatus::kError;
  }
  ASSERT_TRUE(saw_error);
  EXPECT_NE(client.last_error().find("closed"), std::string::npos) << client.last_error();
  EXPECT_EQ(read_frames(&client, 2, 5000), 2);
  EXPECT_EQ(client.connect_attempts(), 2u);
  EXPECT_EQ(caster.requests().size(), 2u);
}

// The reason of a dropped session names what happened: a reset (RST) or an idle caster.
TEST(NtripClient, DroppedAndIdleSessionsSayWhy) {
  Caster caster(2, [&](int fd, const std::string&, int k) {
    const std::string data = "ICY 200 OK\r\n" + kFrame1005;
    canyon::testing::send_all(fd, data.data(), data.size());
    std::this_thread::sleep_for(std::chrono::milliseconds(k == 0 ? 100 : 1500));
    if (k == 0) {
      const linger l{1, 0};  // close with RST
      ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof(l));
    }
  });
  NtripOptions o = options(caster.port(), 1);
  o.idle_timeout_ms = 1000;
  NtripClient client(o);
  ASSERT_TRUE(client.open().ok());
  const auto next_error = [&client] {
    std::vector<std::byte> buf(512);
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (std::chrono::steady_clock::now() < until) {
      RxChunk chunk;
      if (client.read(buf, 100, &chunk) == ReadStatus::kError) return client.last_error();
    }
    return std::string("no error");
  };
  EXPECT_NE(next_error().find("connection reset by the caster"), std::string::npos)
      << client.last_error();
  EXPECT_NE(next_error().find("idle 1 s: no data for 1000 ms"), std::string::npos)
      << client.last_error();
  EXPECT_EQ(client.connect_attempts(), 2u);
}

TEST(NtripClient, RejectsInvalidOptions) {
  NtripOptions o;
  o.mountpoint = "";
  o.version = 3;
  o.password = kPassword;
  NtripClient client(o);
  const Result<bool> r = client.open();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("mountpoint: empty"), std::string::npos);
  EXPECT_NE(r.error().message.find("version: 3 outside [1, 2]"), std::string::npos);
  expect_no_credentials(r.error().message);
}

}  // namespace
}  // namespace canyon::rtcm3
