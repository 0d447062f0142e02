// canyond against a loopback NTRIP caster that refuses it (tests/support/ntrip_caster.py): a
// wrong password (401) and a wrong mountpoint (the source table) are each one warning with the
// reason, the reconnects follow the client's doubling back-off (1, 2, 4, 8 s, not one per
// 0.5 s), and the JSON Health's rtcm3 source carries the last error. Both daemons run side by
// side for kRun_s, so the test takes about that long.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "live_daemon.h"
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

constexpr double kRun_s = 16.0;

struct Case {
  const char* name;
  const char* mountpoint;
  const char* password;
  const char* reason;  // in the log line and in Health's last_error
  const char* answer;  // the caster's answer recorded for every connection
};

class Refused {
 public:
  Refused(const fs::path& dir, const fs::path& bin, const Case& c) : dir_(dir / c.name) {
    fs::create_directories(dir_);
    const std::string script =
        (fs::path(CANYON_TEST_DATA) / ".." / "support" / "ntrip_caster.py").string();
    ok_ = caster_.start({"/usr/bin/python3", script, "--port-file", (dir_ / "port").string(),
                         "--events", (dir_ / "events.jsonl").string(), "--mountpoint", "CANYON",
                         "--user", "canyon", "--password", "s3cret"},
                        dir_ / "caster.log");
    const std::int64_t until = mono_ns() + s_to_ns(10.0);
    while (!fs::exists(dir_ / "port") && mono_ns() < until) sleep_until_ns(mono_ns() + 20'000'000);
    port_ = std::atoi(slurp(dir_ / "port").c_str());
    ok_ = ok_ && port_ > 0;
    if (!ok_) return;
    std::string err;
    ok_ = pty_.open(&err);
    if (!ok_) return;
    fs::create_symlink(pty_.slave, dir_ / "ubx0");
    std::ofstream(dir_ / "ntrip.password") << c.password << "\n";
    std::ostringstream y;
    y << "sources:\n  ubx:\n    enabled: true\n    kind: serial\n    device: "
      << (dir_ / "ubx0").string() << "\n    baud: 460800\n"
      << "  rtcm3:\n    enabled: true\n    kind: ntrip\n    host: 127.0.0.1\n    port: " << port_
      << "\n    mountpoint: " << c.mountpoint
      << "\n    user: canyon\n    password_file: " << (dir_ / "ntrip.password").string()
      << "\n  velodyne:\n    enabled: false\n  xsens:\n    enabled: false\n"
      << "estimator:\n  mode: wls\n  latency_ms: 200\n  output_rate_hz: 0\n"
      << "outputs:\n  dds:\n    enabled: false\n    health_rate_hz: 2\n  can:\n    enabled: false\n"
      << "  nmea:\n    enabled: false\n  json:\n    enabled: true\n    path: "
      << (dir_ / "out.jsonl").string() << "\n    health: true\n"
      << "threads:\n  lock_memory: false\n  estimator:\n    policy: other\n  ubx:\n"
      << "    policy: other\n  rtcm3:\n    policy: other\n";
    std::ofstream(dir_ / "canyond.yaml") << y.str();
    ok_ = daemon_.start({(bin / "canyond").string(), "--config", (dir_ / "canyond.yaml").string()},
                        dir_ / "canyond.log");
    start_ns_ = mono_ns();
  }
  ~Refused() { caster_.stop(2.0); }
  bool ok() const { return ok_; }
  Daemon& daemon() { return daemon_; }
  std::int64_t start_ns() const { return start_ns_; }
  const fs::path& dir() const { return dir_; }

 private:
  fs::path dir_;
  bool ok_ = false;
  int port_ = 0;
  std::int64_t start_ns_ = 0;
  Pty pty_;
  Daemon caster_, daemon_;
};

// Connection times (CLOCK_MONOTONIC s) the caster recorded, with the answer it gave each.
std::vector<double> connections(const fs::path& events, const std::string& answer) {
  std::vector<double> t;
  for (const std::string& l : testing::lines_of(slurp(events))) {
    if (l.find("\"answer\":\"" + answer + "\"") == std::string::npos) continue;
    t.push_back(testing::number_after(l, "t"));
  }
  return t;
}

int count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (auto p = text.find(needle); p != std::string::npos; p = text.find(needle, p + 1)) ++n;
  return n;
}

TEST(NtripErrors, RefusalsAreLoggedOnceWithTheReasonAndRetriedWithDoublingBackoff) {
  const fs::path bin = CANYON_BIN_DIR;
  char tmpl[] = "/tmp/canyon_ntrip_errors_XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const fs::path dir = tmpl;
  const Case cases[] = {
      {"password", "CANYON", "wrong", "401 Unauthorized", "401"},
      {"mountpoint", "NOSUCH", "s3cret", "mountpoint not found", "sourcetable"},
  };
  std::vector<std::unique_ptr<Refused>> runs;
  for (const Case& c : cases) {
    runs.push_back(std::make_unique<Refused>(dir, bin, c));
    ASSERT_TRUE(runs.back()->ok()) << c.name;
  }
  sleep_until_ns(runs.front()->start_ns() + s_to_ns(kRun_s));
  for (std::size_t i = 0; i < runs.size(); ++i) {
    Refused& r = *runs[i];
    const Case& c = cases[i];
    ASSERT_TRUE(r.daemon().alive()) << slurp(r.dir() / "canyond.log");
    const int st = r.daemon().stop(10.0);
    EXPECT_TRUE(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0) << c.name;
    const std::string log = slurp(r.dir() / "canyond.log");
    // One warning for the failure kind, with the reason (the 60 s reminder is not due yet).
    int lines = 0;
    std::string line;
    for (const std::string& l : testing::lines_of(log)) {
      if (l.find("ntrip://") != std::string::npos && l.find(c.reason) != std::string::npos &&
          l.find("warn") != std::string::npos) {
        ++lines;
        line = l;
      }
    }
    std::printf("[ %s ] log: %s\n", c.name, line.c_str());
    EXPECT_EQ(lines, 1) << c.name << "\n" << log;
    EXPECT_EQ(count(log, "s3cret"), 0) << log;
    // The back-off: connections 1, 2, 4, 8 s apart (first attempt at start-up).
    const std::vector<double> t = connections(r.dir() / "events.jsonl", c.answer);
    std::string gaps;
    for (std::size_t k = 1; k < t.size(); ++k) {
      char b[32];
      std::snprintf(b, sizeof(b), " %.2f", t[k] - t[k - 1]);
      gaps += b;
    }
    std::printf("[ %s ] %zu connections in %.0f s, gaps (s):%s; %d log line(s)\n", c.name, t.size(),
                kRun_s, gaps.c_str(), lines);
    EXPECT_GE(t.size(), 4u) << gaps;
    EXPECT_LE(t.size(), 5u) << gaps;
    for (std::size_t k = 1; k < t.size() && k <= 4; ++k) {
      const double want = static_cast<double>(1 << (k - 1));
      EXPECT_NEAR(t[k] - t[k - 1], want, 0.3 + 0.05 * want) << "gap " << k << ":" << gaps;
    }
    // Health: the rtcm3 source's last error is the reason.
    std::string health;
    for (const std::string& l : testing::lines_of(slurp(r.dir() / "out.jsonl"))) {
      if (l.find("\"type\":\"health\"") != std::string::npos) health = l;
    }
    ASSERT_FALSE(health.empty()) << c.name;
    const auto p = health.find("\"name\":\"rtcm3\"");
    ASSERT_NE(p, std::string::npos) << health;
    const std::string rtcm3 = health.substr(p, health.find('}', p) - p);
    const auto e = rtcm3.find("\"last_error\":\"");
    ASSERT_NE(e, std::string::npos) << rtcm3;
    EXPECT_NE(rtcm3.find(c.reason, e), std::string::npos) << rtcm3;
    EXPECT_NE(rtcm3.find("ntrip://127.0.0.1:", e), std::string::npos) << rtcm3;
  }
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
