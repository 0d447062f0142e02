// Live zero-baseline RTK with real bytes and RTKLIB as the base station: a u-blox F9P log
// (../shared/data, ubx_f9p_hk_polyu_2024) is the rover on a pty, and the same log turned into
// RTCM3 (MSM4 + ephemerides) by RTKLIB's str2str is served by a second str2str acting as an NTRIP
// caster on 127.0.0.1. canyond logs in with the user's password and the RTK rung takes the
// epochs; the caster killed for 20 s makes the ladder step down with "base: no data" within the
// age limit and climb back once corrections return; a wrong password is a clear error in the
// log, retried with back-off, never a crash; every fixed solution of the zero baseline is on the
// configured base position to the millimetre.
//
// Both streams are played epoch by epoch from the test, at kSpeed x real time, so rover and base
// epochs of the same second reach canyond together (as a caster next to the rover would).
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "live_daemon.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::Daemon;
using testing::mono_ns;
using testing::Pty;
using testing::s_to_ns;
using testing::sleep_until_ns;
using testing::slurp;

constexpr const char* kLog = "ubx_f9p_hk_polyu_2024/COM18___9600_240925_072456.ubx";
constexpr double kSpeed = 2.0;
// The caster is down for 20 s of wall time (40 epochs of data at kSpeed = 2).
constexpr int kKillAt = 60, kBackAt = 100;
// The base position given to canyond (a zero baseline: the rover's own antenna, to a few metres;
// the DDs of identical observations put the rover exactly there).
constexpr double kBaseLat = 22.30434, kBaseLon = 114.17955, kBaseH = 60.0;

using Chunks = testing::Chunks;

std::vector<std::uint8_t> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// UBX: a chunk ends with each RXM-RAWX frame.
// RTCM3 (0xD3, 10-bit length, payload, CRC-24Q): a chunk ends with each MSM frame whose multiple
// message bit (DF393, bit 54 of every MSM header: DF002 12 + DF003 12 + epoch 30) is 0, the last
// MSM of an epoch. The test's own framing, independent of canyon's RTCM3 parser.
Chunks rtcm3_epochs(const std::vector<std::uint8_t>& b) {
  Chunks out;
  std::size_t begin = 0;
  for (std::size_t i = 0; i + 6 <= b.size();) {
    if (b[i] != 0xD3) {
      ++i;
      continue;
    }
    const std::size_t len = (static_cast<std::size_t>(b[i + 1] & 0x03) << 8) | b[i + 2];
    if (i + 6 + len > b.size()) break;
    const std::uint8_t* p = b.data() + i + 3;
    const int type = (p[0] << 4) | (p[1] >> 4);
    const bool msm = type >= 1071 && type <= 1137;
    const bool more = len >= 7 && ((p[6] >> 1) & 1) != 0;  // bit 54 = byte 6, bit 1 (MSB first)
    i += 6 + len;
    if (msm && !more) {
      out.emplace_back(begin, i);
      begin = i;
    }
  }
  return out;
}

int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  socklen_t n = sizeof(a);
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &n);
  ::close(s);
  return ntohs(a.sin_port);
}

int connect_to(int port) {
  const int s = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(s, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(s);
    return -1;
  }
  return s;
}

std::string str_field(const std::string& l, const std::string& key) {
  const std::string k = "\"" + key + "\":\"";
  const auto p = l.find(k);
  if (p == std::string::npos) return {};
  return l.substr(p + k.size(), l.find('"', p + k.size()) - p - k.size());
}

struct Out {
  double tow_s = 0, lat = 0, lon = 0, h = 0;
  std::string quality, step, why;
};

std::vector<Out> read_outputs(const fs::path& p) {
  std::vector<Out> out;
  for (const std::string& l : testing::lines_of(slurp(p))) {
    if (l.find("\"type\":\"solution\"") == std::string::npos) continue;
    if (l.find("\"kind\":\"fix\"") == std::string::npos) continue;
    out.push_back({testing::number_after(l, "tow_s"), testing::number_after(l, "lat_deg"),
                   testing::number_after(l, "lon_deg"), testing::number_after(l, "h_m"),
                   str_field(l, "quality"), str_field(l, "step"), str_field(l, "why")});
  }
  return out;
}

class RtkLive : public ::testing::Test {
 protected:
  void SetUp() override {
    CANYON_REQUIRE_SHARED(kLog);
    if (std::system("command -v str2str >/dev/null 2>&1") != 0) {
      GTEST_SKIP() << "RTKLIB str2str not installed (tools/install-deps.sh installs rtklib)";
    }
    bin_ = CANYON_BIN_DIR;
    char tmpl[] = "/tmp/canyon_rtk_live_XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    const std::string log = testing::shared_data(kLog);
    rover_ = read_bytes(log);
    rover_epochs_ = testing::ubx_epochs(rover_);
    // The base stream: RTKLIB turns the same log into MSM4 + GPS/GLONASS/BDS/Galileo ephemerides.
    const fs::path rtcm = dir_ / "base.rtcm3";
    const std::string conv = "timeout 8 str2str -in file://" + log + "#ubx -out file://" +
                             rtcm.string() +
                             "#rtcm3 -msg 1074,1084,1094,1124,1019,1020,1042,1046 >" +
                             (dir_ / "str2str-convert.log").string() + " 2>&1";
    // str2str does not end at the end of a file: the timeout (exit 124) ends it, long after
    // the 0.8 MB are converted (well under a second).
    const int rc = std::system(conv.c_str());
    ASSERT_TRUE(WIFEXITED(rc) && (WEXITSTATUS(rc) == 0 || WEXITSTATUS(rc) == 124))
        << rc << "\n"
        << slurp(dir_ / "str2str-convert.log");
    base_ = read_bytes(rtcm);
    base_epochs_ = rtcm3_epochs(base_);
    ASSERT_EQ(rover_epochs_.size(), 196u);
    ASSERT_EQ(base_epochs_.size(), rover_epochs_.size());
    in_port_ = free_port();
    caster_port_ = free_port();
    std::ofstream(dir_ / "ntrip.password") << "s3cret\n";
    ASSERT_TRUE(pty_.open(&err_)) << err_;
    fs::create_symlink(pty_.slave, dir_ / "ubx0");
  }
  void TearDown() override {
    if (base_fd_ >= 0) ::close(base_fd_);
    caster_.stop(5.0);
    if (!dir_.empty() && !HasFailure()) fs::remove_all(dir_);
  }

  // str2str as the NTRIP caster: RTCM3 in on a TCP server port, out to NTRIP clients.
  void start_caster() {
    // No format on either side: str2str relays the bytes (with formats it would re-encode only
    // the messages given with -msg).
    ASSERT_TRUE(
        caster_.start({"/usr/bin/str2str", "-in", "tcpsvr://:" + std::to_string(in_port_), "-out",
                       "ntripc://canyon:s3cret@:" + std::to_string(caster_port_) + "/CANYON"},
                      dir_ / "caster.log"));
    const std::int64_t until = mono_ns() + s_to_ns(10.0);
    while ((base_fd_ = connect_to(in_port_)) < 0 && mono_ns() < until) {
      sleep_until_ns(mono_ns() + 50'000'000);
    }
    ASSERT_GE(base_fd_, 0) << "str2str's input port did not open\n" << slurp(dir_ / "caster.log");
    // The caster must be listening for clients too before canyond tries (it retries anyway).
    sleep_until_ns(mono_ns() + 300'000'000);
  }
  void kill_caster() {
    if (base_fd_ >= 0) ::close(base_fd_);
    base_fd_ = -1;
    caster_.stop(5.0);
  }

  void start_canyond(const std::string& password_file) {
    std::ostringstream y;
    y.precision(12);  // the base position to the millimetre, not the stream's 6 digits
    y << "sources:\n  ubx:\n    enabled: true\n    kind: serial\n    device: "
      << (dir_ / "ubx0").string() << "\n    baud: 460800\n"
      << "  rtcm3:\n    enabled: true\n    kind: ntrip\n    host: 127.0.0.1\n    port: "
      << caster_port_
      << "\n    mountpoint: CANYON\n    user: canyon\n    password_file: " << password_file
      << "\n  velodyne:\n    enabled: false\n  xsens:\n    enabled: false\n"
      << "estimator:\n  mode: rtk\n  latency_ms: 200\n  rtcm3_delay_ms: 200\n"
      << "  output_rate_hz: 0\n  rtk_max_base_age_s: 5\n  base_lat_deg: " << kBaseLat
      << "\n  base_lon_deg: " << kBaseLon << "\n  base_height_m: " << kBaseH << "\n"
      << "outputs:\n  dds:\n    enabled: false\n  can:\n    enabled: false\n  nmea:\n"
      << "    enabled: false\n  json:\n    enabled: true\n    path: "
      << (dir_ / "out.jsonl").string() << "\n    health: false\n"
      << "threads:\n  estimator:\n    policy: other\n  ubx:\n    policy: other\n  rtcm3:\n"
      << "    policy: other\n";
    std::ofstream(dir_ / "canyond.yaml") << y.str();
    ASSERT_TRUE(
        daemon_.start({(bin_ / "canyond").string(), "--config", (dir_ / "canyond.yaml").string()},
                      dir_ / "canyond.log"));
    sleep_until_ns(mono_ns() + 1'000'000'000);
    ASSERT_TRUE(daemon_.alive()) << slurp(dir_ / "canyond.log");
  }

  // Epochs [from, to) at kSpeed x real time from t0 + from / kSpeed; the base only while
  // `with_base`.
  void play(int from, int to, std::int64_t t0, bool with_base) {
    for (int k = from; k < to; ++k) {
      sleep_until_ns(t0 + s_to_ns(k / kSpeed));
      const auto [rb, re] = rover_epochs_[k];
      ASSERT_TRUE(pty_.write_all(rover_.data() + rb, re - rb, 3000)) << "pty stalled at " << k;
      if (with_base && base_fd_ >= 0) {
        const auto [bb, be] = base_epochs_[k];
        ASSERT_EQ(::send(base_fd_, base_.data() + bb, be - bb, MSG_NOSIGNAL),
                  static_cast<ssize_t>(be - bb));
      }
    }
  }

  // The whole live run: caster up, canyond logged in, the log played with the caster killed
  // from epoch kKillAt to kBackAt; canyond stopped cleanly; its fixes.
  std::vector<Out> play_zero_baseline() {
    start_caster();
    start_canyond((dir_ / "ntrip.password").string());
    const std::int64_t t0 = mono_ns() + 200'000'000;
    play(0, kKillAt, t0, true);
    kill_caster();
    play(kKillAt, kBackAt, t0, false);
    start_caster();
    const std::int64_t t1 = mono_ns() - s_to_ns(kBackAt / kSpeed);
    play(kBackAt, static_cast<int>(rover_epochs_.size()), t1, true);
    sleep_until_ns(mono_ns() + 1'000'000'000);
    EXPECT_TRUE(daemon_.alive()) << slurp(dir_ / "canyond.log");
    const int st = daemon_.stop(10.0);
    EXPECT_TRUE(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0) << slurp(dir_ / "canyond.log");
    return read_outputs(dir_ / "out.jsonl");
  }

  fs::path bin_, dir_;
  std::vector<std::uint8_t> rover_, base_;
  Chunks rover_epochs_, base_epochs_;
  int in_port_ = 0, caster_port_ = 0, base_fd_ = -1;
  Pty pty_;
  Daemon daemon_, caster_;
  std::string err_;
};

// One live run for both: the zero baseline's fixes sit on the configured base position to the
// millimetre (the same observations at both ends), and the caster's loss steps the ladder down
// and back.
TEST_F(RtkLive, ZeroBaselineFixesStepsDownWithoutCasterAndClimbsBack) {
  const std::vector<Out> out = play_zero_baseline();
  ASSERT_GT(out.size(), 150u) << slurp(dir_ / "canyond.log");
  const Eigen::Vector3d base =
      geo::llh_to_ecef(Eigen::Vector3d(kBaseLat * M_PI / 180.0, kBaseLon * M_PI / 180.0, kBaseH));
  const double tow0 = out.front().tow_s;
  int fixed = 0, rtk_before = 0, down = 0, rtk_after = 0, fixed_after = 0;
  double max_baseline = 0.0;
  std::string reason;
  for (const Out& o : out) {
    const double t = o.tow_s - tow0;
    if (o.quality == "rtk_fixed") {
      ++fixed;
      const Eigen::Vector3d p =
          geo::llh_to_ecef(Eigen::Vector3d(o.lat * M_PI / 180.0, o.lon * M_PI / 180.0, o.h));
      max_baseline = std::max(max_baseline, (p - base).norm());
    }
    if (t < kKillAt - 2) rtk_before += o.step == "rtk" ? 1 : 0;
    // The age limit is 5 s of data: from then until the caster is back the rung is down.
    if (t > kKillAt + 6 && t < kBackAt - 1) {
      EXPECT_EQ(o.step, "wls") << t;
      EXPECT_NE(o.why.find("base: no data"), std::string::npos) << t << " " << o.why;
      if (reason.empty()) reason = o.why;
      ++down;
    }
    if (t > kBackAt + 15) {
      rtk_after += o.step == "rtk" ? 1 : 0;
      fixed_after += o.quality == "rtk_fixed" ? 1 : 0;
    }
  }
  std::printf(
      "[ zero baseline ] %d fixed, max fixed baseline %.4f m; %d epochs on the RTK rung "
      "before the caster died, %d stepped down (\"%s\"), %d on the RTK rung after it came "
      "back (%d rtk_fixed)\n",
      fixed, max_baseline, rtk_before, down, reason.c_str(), rtk_after, fixed_after);
  EXPECT_GE(fixed, 40);
  EXPECT_LE(max_baseline, 0.01);
  EXPECT_GE(rtk_before, 20);
  EXPECT_GE(down, 25);
  EXPECT_GE(rtk_after, 20);
  EXPECT_GE(fixed_after, 1);
}

TEST_F(RtkLive, WrongPasswordIsAClearErrorAndRetried) {
  start_caster();
  std::ofstream(dir_ / "wrong.password") << "not-it\n";
  start_canyond((dir_ / "wrong.password").string());
  const std::int64_t t0 = mono_ns() + 200'000'000;
  play(0, 30, t0, true);  // 15 s
  ASSERT_TRUE(daemon_.alive()) << slurp(dir_ / "canyond.log");
  daemon_.stop(10.0);
  const std::string log = slurp(dir_ / "canyond.log");
  // A clear error, logged once (not once per attempt) ...
  EXPECT_NE(log.find("401 Unauthorized"), std::string::npos) << log;
  EXPECT_NE(log.find("ntrip://127.0.0.1:" + std::to_string(caster_port_) + "/CANYON"),
            std::string::npos)
      << log;
  // ... and retried with back-off (1, 2, 4, 8 s: 4 or 5 attempts in 15 s, not one per 0.5 s).
  const auto p = log.find("source rtcm3:");
  ASSERT_NE(p, std::string::npos) << log;
  const std::string line = log.substr(p, log.find('\n', p) - p);
  const auto q = line.find(" read errors");
  ASSERT_NE(q, std::string::npos) << line;
  const auto b = line.rfind(' ', q - 1);
  const int attempts = std::atoi(line.substr(b + 1, q - b - 1).c_str());
  std::printf("[ wrong password ] %d attempts in 15 s: %s\n", attempts, line.c_str());
  EXPECT_GE(attempts, 3) << line;
  EXPECT_LE(attempts, 6) << line;
  // The rover still gives its code-only fixes (the ladder below RTK).
  const std::vector<Out> out = read_outputs(dir_ / "out.jsonl");
  ASSERT_GT(out.size(), 10u);
  EXPECT_EQ(out.back().step, "wls");
}

}  // namespace
}  // namespace canyon
