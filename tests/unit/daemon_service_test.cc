// canyond under a fake service manager (own NOTIFY_SOCKET, WATCHDOG_USEC): READY=1, regular
// WATCHDOG=1 that stops while the estimator stalls, STOPPING=1; the unit passes
// `systemd-analyze verify` without a single line of output and `systemd-analyze security` gives
// it an exposure of at most 2.0 with a reason for each remaining item; the watchdog gate alone.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "daemon/watchdog.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

fs::path source_root() { return fs::path(CANYON_TEST_DATA) / ".." / ".."; }

using testing::run_capture;

TEST(WatchdogGate, PingsBeforeReadyThenOnlyOnProgress) {
  WatchdogGate g;
  EXPECT_TRUE(g.should_ping(0, false));  // start-up: always
  EXPECT_TRUE(g.should_ping(0, false));
  EXPECT_TRUE(g.should_ping(1, true));
  EXPECT_FALSE(g.should_ping(1, true));  // stalled
  EXPECT_FALSE(g.should_ping(1, true));
  EXPECT_EQ(g.withheld(), 2u);
  EXPECT_TRUE(g.should_ping(2, true));  // advancing again
  EXPECT_TRUE(g.should_ping(9, true));
}

// The unit with ExecStart= pointing at this build's canyond (verify checks the binary exists).
fs::path unit_for_build(const fs::path& dir) {
  std::ifstream in(source_root() / "systemd" / "canyond.service");
  std::stringstream text;
  text << in.rdbuf();
  std::string unit = text.str();
  const std::string from = "/usr/sbin/canyond";
  const auto p = unit.find(from);
  EXPECT_NE(p, std::string::npos);
  if (p != std::string::npos) {
    unit.replace(p, from.size(), fs::canonical(fs::path(CANYON_BIN_DIR) / "canyond").string());
  }
  fs::create_directories(dir);
  fs::path out = dir / "canyond.service";
  std::ofstream(out) << unit;
  return out;
}

TEST(SystemdUnit, VerifyPrintsNothing) {
  if (!fs::exists("/usr/bin/systemd-analyze")) GTEST_SKIP() << "systemd-analyze not installed";
  const fs::path dir = fs::temp_directory_path() / ("canyon_unit_" + std::to_string(getpid()));
  const fs::path unit = unit_for_build(dir);
  int rc = -1;
  // PID 1 is not systemd here: verify loads the unit file offline; --man=no skips the man-page
  // lookup of Documentation=. Any output at all (warning or error) fails the test.
  const std::string out = run_capture(
      "cd " + dir.string() + " && systemd-analyze verify --man=no ./canyond.service 2>&1", &rc);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_EQ(out, "");
  // The settings the issue asks for are really there (verify accepts a unit without them).
  std::ifstream in(unit);
  std::stringstream text;
  text << in.rdbuf();
  for (const char* key :
       {"Type=notify", "WatchdogSec=", "Restart=on-failure", "User=canyon", "ProtectSystem=strict",
        "ProtectHome=yes", "PrivateTmp=yes", "NoNewPrivileges=yes", "CapabilityBoundingSet=\n",
        "DeviceAllow=char-ttyACM rw", "SystemCallFilter=@system-service",
        "SystemCallFilter=~@privileged @resources", "PrivateMounts=yes", "PrivateUsers=yes",
        "ProcSubset=pid", "LimitRTPRIO=", "SupplementaryGroups=dialout",
        "RestrictAddressFamilies=AF_CAN AF_NETLINK AF_UNIX AF_INET AF_INET6"}) {
    EXPECT_NE(text.str().find(key), std::string::npos) << key;
  }
  // A broken unit is caught (the check can fail): an unknown directive.
  std::ofstream(unit, std::ios::app) << "\n[Service]\nNoSuchSetting=1\n";
  const std::string bad = run_capture(
      "cd " + dir.string() + " && systemd-analyze verify --man=no ./canyond.service 2>&1", &rc);
  EXPECT_NE(bad, "");
  fs::remove_all(dir);
}

// `systemd-analyze security --offline=yes` of the unit in dir: the overall exposure (-1 when the
// output has none) and the whole output.
double security_exposure(const fs::path& dir, std::string* out) {
  int rc = -1;
  *out = run_capture(
      "cd " + dir.string() + " && systemd-analyze security --offline=yes ./canyond.service 2>&1",
      &rc);
  const std::string label = "Overall exposure level for canyond.service: ";
  const auto p = out->find(label);
  if (rc != 0 || p == std::string::npos) return -1.0;
  const char* number = out->c_str() + p + label.size();
  char* end = nullptr;
  const double exposure = std::strtod(number, &end);
  return end == number ? -1.0 : exposure;
}

TEST(SystemdUnit, SecurityExposureIsLow) {
  if (!fs::exists("/usr/bin/systemd-analyze")) GTEST_SKIP() << "systemd-analyze not installed";
  const fs::path dir = fs::temp_directory_path() / ("canyon_sec_" + std::to_string(getpid()));
  const fs::path unit = unit_for_build(dir);
  std::string out;
  const double exposure = security_exposure(dir, &out);
  ASSERT_GE(exposure, 0.0) << "no exposure in the output: " << out;
  std::printf("systemd-analyze security: exposure %.1f\n", exposure);
  // systemd's scale runs 0 (locked down) to 10 (unprotected). Issue 21 asks for <= 2.0; what
  // remains (host network, devices, SCHED_FIFO) is listed with its reason in the unit.
  EXPECT_LE(exposure, 2.0) << out;
  // Every remaining exposure named by the analyzer is explained in the unit's comments.
  std::ifstream in(source_root() / "systemd" / "canyond.service");
  std::stringstream unit_text;
  unit_text << in.rdbuf();
  const auto reasons_at = unit_text.str().find("still counts against the unit");
  ASSERT_NE(reasons_at, std::string::npos) << "the unit lists no reasons";
  const std::string comments = unit_text.str().substr(reasons_at);
  std::istringstream lines(out);
  int flagged = 0;
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("\xE2\x9C\x97 ", 0) != 0) continue;  // "✗ Setting=..."
    const std::string setting = line.substr(4, line.find_first_of("=~", 4) - 4);
    ++flagged;
    EXPECT_NE(comments.find(setting + "="), std::string::npos)
        << setting << " is flagged but has no reason in the unit's comments";
  }
  EXPECT_GT(flagged, 0) << out;
  // The score really follows the unit: without the user namespace and the syscall filter it
  // rises above the limit (later assignments override, an empty SystemCallFilter= resets it).
  std::ofstream(unit, std::ios::app) << "\n[Service]\nPrivateUsers=no\nSystemCallFilter=\n";
  std::string weak_out;
  const double weak = security_exposure(dir, &weak_out);
  std::printf("without PrivateUsers and SystemCallFilter: exposure %.1f\n", weak);
  EXPECT_GT(weak, 2.0) << weak_out;
  fs::remove_all(dir);
}

// The fake service manager: a datagram socket like systemd's NOTIFY_SOCKET; every message is
// stamped when it arrives.
class FakeServiceManager {
 public:
  struct Message {
    double t_s;
    std::string text;
  };

  FakeServiceManager() {
    path_ = (fs::temp_directory_path() / ("canyon_sm_" + std::to_string(getpid()))).string();
    fs::remove(path_);
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path_.c_str());
    ok_ = fd_ >= 0 && bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  }
  ~FakeServiceManager() {
    if (fd_ >= 0) close(fd_);
    fs::remove(path_);
  }
  bool ok() const { return ok_; }

  // Runs canyond with NOTIFY_SOCKET and WATCHDOG_USEC set, collecting messages until it exits.
  int run(const std::vector<std::string>& args, long watchdog_usec, std::vector<Message>* out) {
    const auto t0 = Clock::now();
    const pid_t pid = fork();
    if (pid == 0) {
      setenv("NOTIFY_SOCKET", path_.c_str(), 1);
      if (watchdog_usec > 0) {
        setenv("WATCHDOG_USEC", std::to_string(watchdog_usec).c_str(), 1);
      } else {
        unsetenv("WATCHDOG_USEC");
      }
      unsetenv("WATCHDOG_PID");
      const int devnull = ::open("/dev/null", O_WRONLY);
      dup2(devnull, STDOUT_FILENO);
      std::vector<char*> argv;
      argv.reserve(args.size() + 1);
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    int status = 0;
    for (;;) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 50) > 0) {
        char buf[4096];
        const ssize_t n = recv(fd_, buf, sizeof(buf), 0);
        if (n > 0) {
          const double t = std::chrono::duration<double>(Clock::now() - t0).count();
          out->push_back({t, std::string(buf, static_cast<std::size_t>(n))});
        }
        continue;
      }
      if (waitpid(pid, &status, WNOHANG) == pid) break;
    }
    // Whatever was sent just before exit.
    char buf[4096];
    ssize_t n;
    while ((n = recv(fd_, buf, sizeof(buf), MSG_DONTWAIT)) > 0) {
      out->push_back({std::chrono::duration<double>(Clock::now() - t0).count(),
                      std::string(buf, static_cast<std::size_t>(n))});
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

 private:
  std::string path_;
  int fd_ = -1;
  bool ok_ = false;
};

// The bundled static drive as a replay folder, and a configuration with every network output
// off (the service tests only look at the notify protocol).
struct NagoyaReplay {
  fs::path dir;
  fs::path config;
  explicit NagoyaReplay(const std::string& tag, const std::string& extra_outputs = "") {
    dir = fs::temp_directory_path() / ("canyon_svc_" + tag + "_" + std::to_string(getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    fs::create_symlink(testing::test_data("nagoya_static/rover.obs.gz"), dir / "rover.obs.gz");
    fs::create_symlink(testing::test_data("nagoya_static/base.nav"), dir / "base.nav");
    config = dir / "canyond.yaml";
    std::ofstream(config) << "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n"
                          << "  dds:\n    enabled: false\n"
                          << extra_outputs;
  }
  ~NagoyaReplay() { fs::remove_all(dir); }
  std::vector<std::string> args(std::vector<std::string> more) const {
    std::vector<std::string> a{std::string(CANYON_BIN_DIR) + "/canyond", "--config",
                               config.string(), "--replay", dir.string()};
    a.insert(a.end(), more.begin(), more.end());
    return a;
  }
};

bool has_line(const std::string& message, const std::string& line) {
  std::istringstream in(message);
  std::string l;
  while (std::getline(in, l)) {
    if (l == line) return true;
  }
  return false;
}

TEST(CanyondService, ReadyWatchdogStallAndStopping) {
  NagoyaReplay replay("stall");
  FakeServiceManager sm;
  ASSERT_TRUE(sm.ok());
  // 301 epochs at 1 Hz replayed 50x: ~6 s, the estimator beats every 20 ms. WatchdogSec=0.4 s,
  // so canyond checks every 0.2 s. Before epoch 100 the estimator hangs for 2 s.
  constexpr long kWatchdogUsec = 400000;
  constexpr double kStallS = 2.0;
  std::vector<FakeServiceManager::Message> msgs;
  const int rc =
      sm.run(replay.args({"--realtime", "--speed", "50", "--debug-stall-after", "100",
                          "--debug-stall-ms", std::to_string(static_cast<int>(kStallS * 1000))}),
             kWatchdogUsec, &msgs);
  ASSERT_EQ(rc, 0);
  ASSERT_FALSE(msgs.empty());

  int ready = -1, stopping = -1;
  std::vector<double> pings_after_ready;
  for (std::size_t i = 0; i < msgs.size(); ++i) {
    if (has_line(msgs[i].text, "READY=1") && ready < 0) ready = static_cast<int>(i);
    if (has_line(msgs[i].text, "STOPPING=1")) stopping = static_cast<int>(i);
    if (ready >= 0 && static_cast<int>(i) > ready && has_line(msgs[i].text, "WATCHDOG=1")) {
      pings_after_ready.push_back(msgs[i].t_s);
    }
  }
  ASSERT_GE(ready, 0) << "no READY=1";
  EXPECT_NE(msgs[ready].text.find("STATUS=estimating (wls)"), std::string::npos);
  ASSERT_EQ(stopping, static_cast<int>(msgs.size()) - 1) << "STOPPING=1 must be the last message";
  // STATUS= follows the estimator.
  bool status_update = false;
  for (std::size_t i = ready + 1; i < msgs.size(); ++i) {
    status_update |= msgs[i].text.find("STATUS=estimating (wls): ") != std::string::npos;
  }
  EXPECT_TRUE(status_update);

  // Regular pings while the estimator runs, one long silence while it stalls.
  ASSERT_GE(pings_after_ready.size(), 10u);
  std::vector<double> gaps;
  for (std::size_t i = 1; i < pings_after_ready.size(); ++i) {
    gaps.push_back(pings_after_ready[i] - pings_after_ready[i - 1]);
  }
  int long_gaps = 0;
  double longest = 0;
  for (double g : gaps) {
    longest = std::max(longest, g);
    if (g > 2.0 * kWatchdogUsec * 1e-6) ++long_gaps;  // more than one WatchdogSec: systemd kills
  }
  std::printf("%zu WATCHDOG=1 after READY=1, longest gap %.2f s, %d gap(s) > WatchdogSec\n",
              pings_after_ready.size(), longest, long_gaps);
  EXPECT_EQ(long_gaps, 1) << "exactly the stall should exceed WatchdogSec";
  EXPECT_GT(longest, kStallS - 0.5);
  EXPECT_LT(longest, kStallS + 0.6);
  // The stall is really one: pings resumed after it, before STOPPING=1.
  EXPECT_LT(std::max_element(gaps.begin(), gaps.end()) - gaps.begin() + 1,
            static_cast<long>(pings_after_ready.size()) - 1);
}

TEST(CanyondService, NoWatchdogWithoutWatchdogUsec) {
  NagoyaReplay replay("nowd");
  FakeServiceManager sm;
  ASSERT_TRUE(sm.ok());
  std::vector<FakeServiceManager::Message> msgs;
  ASSERT_EQ(sm.run(replay.args({"--fast"}), 0, &msgs), 0);
  ASSERT_GE(msgs.size(), 2u);
  EXPECT_TRUE(has_line(msgs.front().text, "READY=1"));
  EXPECT_TRUE(has_line(msgs.back().text, "STOPPING=1"));
  for (const auto& m : msgs) EXPECT_FALSE(has_line(m.text, "WATCHDOG=1")) << m.text;
}

}  // namespace
}  // namespace canyon
