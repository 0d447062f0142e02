// canyond as a process on the bundled static drive: a DDS subscriber in another process (canyon
// listen) receives every NavSolution of a --fast replay and its positions equal the offline
// `canyon solve` .pos; two --fast runs write the same bytes; SIGTERM/SIGHUP; an absent CAN bus.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::slurp;

using testing::Child;
using testing::finish;
using testing::spawn;

// The bundled static drive (tests/data/nagoya_static, MIT) as a replay folder.
class CanyondProcess : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("canyond_proc_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "replay");
    fs::create_symlink(testing::test_data("nagoya_static/rover.obs.gz"),
                       dir_ / "replay" / "rover.obs.gz");
    fs::create_symlink(testing::test_data("nagoya_static/base.nav"), dir_ / "replay" / "base.nav");
    bin_ = std::string(CANYON_BIN_DIR);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path write_config(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p;
  }
  int run(const std::string& cmd) { return std::system(cmd.c_str()); }

  fs::path dir_;
  std::string bin_;
};

TEST_F(CanyondProcess, ListenInAnotherProcessGetsEveryEpochAsCanyonSolve) {
  const fs::path xml = fs::canonical(fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" /
                                     "cyclonedds-loopback.xml");
  setenv("CYCLONEDDS_URI", ("file://" + xml.string()).c_str(), 1);
  std::random_device rd;
  const int domain = 1 + static_cast<int>(rd() % 200);
  const fs::path config =
      write_config("dds.yaml",
                   "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n"
                   "    enabled: true\n    domain_id: " +
                       std::to_string(domain) + "\n    config_path: " + xml.string() +
                       "\n    wait_for_readers_s: 30\n");
  // The offline solution of the same file (canyon solve, default options).
  const fs::path pos = dir_ / "offline.pos";
  ASSERT_EQ(
      run(bin_ + "/canyon solve --quiet --obs " + testing::test_data("nagoya_static/rover.obs.gz") +
          " --nav " + testing::test_data("nagoya_static/base.nav") + " --out " + pos.string() +
          " 2>/dev/null"),
      0);
  std::vector<std::vector<double>> offline;  // tow, lat, lon, h
  for (const std::string& l : lines_of(slurp(pos))) {
    if (l.empty() || l[0] == '%') continue;
    std::istringstream in(l);
    double week, tow, lat, lon, h;
    in >> week >> tow >> lat >> lon >> h;
    offline.push_back({tow, lat, lon, h});
  }
  ASSERT_EQ(offline.size(), 301u);  // every epoch of the bundled file solves

  // The listener's stdout goes to a file: through a pipe nobody drains yet it would block after
  // 64 KiB, stop reading DDS, and the reliable writer would wait for it.
  const fs::path listen_out = dir_ / "listen.jsonl";
  const pid_t listen = fork();
  if (listen == 0) {
    const int fd = ::open(listen_out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, STDOUT_FILENO);
    const std::string canyon = bin_ + "/canyon";
    const std::string d = std::to_string(domain);
    execl(canyon.c_str(), canyon.c_str(), "listen", "--count", "301", "--domain", d.c_str(),
          "--timeout", "120", static_cast<char*>(nullptr));
    _exit(127);
  }
  ASSERT_GT(listen, 0);
  const fs::path err = dir_ / "canyond.err";
  Child daemon = spawn({bin_ + "/canyond", "--config", config.string(), "--replay",
                        (dir_ / "replay").string(), "--fast"},
                       err.string());
  int st = 0;
  finish(daemon, &st, std::chrono::seconds(120));
  ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << slurp(err);
  EXPECT_NE(slurp(err).find("(1 NavSolution reader(s)"), std::string::npos) << slurp(err);
  ASSERT_EQ(waitpid(listen, &st, 0), listen);
  const std::string out = slurp(listen_out);
  ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << out;
  const auto samples = lines_of(out);
  ASSERT_EQ(samples.size(), offline.size()) << out.substr(0, 2000);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const std::string& l = samples[i];
    ASSERT_EQ(number_after(l, "seq_no"), static_cast<double>(i)) << l;  // reliable, in order
    EXPECT_NE(l.find("\"position_valid\":true"), std::string::npos) << l;
    EXPECT_NE(l.find("\"mode\":\"wls\""), std::string::npos) << l;
    EXPECT_EQ(l.find("null"), std::string::npos) << l;
    // Compared in ECEF (LLH -> ECEF is closed-form; the two sides' ECEF -> LLH iterations may
    // differ by 0.1 mm in height): the .pos file prints 9 decimals of a degree (<= 0.06 mm of
    // rounding) and 4 of a metre (0.05 mm), so 0.2 mm holds only for the same solution.
    const double lat = offline[i][1] * M_PI / 180.0, lon = offline[i][2] * M_PI / 180.0;
    const double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
    const double n = a / std::sqrt(1.0 - e2 * std::sin(lat) * std::sin(lat));
    const double expect[3] = {(n + offline[i][3]) * std::cos(lat) * std::cos(lon),
                              (n + offline[i][3]) * std::cos(lat) * std::sin(lon),
                              (n * (1.0 - e2) + offline[i][3]) * std::sin(lat)};
    const auto e = l.find("\"ecef_m\":[");
    ASSERT_NE(e, std::string::npos) << l;
    const char* c = l.c_str() + e + 10;
    for (int k = 0; k < 3; ++k) {
      char* end = nullptr;
      const double v = std::strtod(c, &end);
      EXPECT_NEAR(v, expect[k], 2e-4) << "axis " << k << ": " << l;
      c = end + 1;
    }
  }
}

TEST_F(CanyondProcess, FastTwiceWritesTheSameBytes) {
  std::string json[2], nmea[2];
  for (int run_no = 0; run_no < 2; ++run_no) {
    const fs::path j = dir_ / ("out" + std::to_string(run_no) + ".jsonl");
    const fs::path n = dir_ / ("out" + std::to_string(run_no) + ".nmea");
    const fs::path config = write_config(
        "fast" + std::to_string(run_no) + ".yaml",
        "estimator:\n  mode: wls\n  output_rate_hz: 10\noutputs:\n  dds:\n    enabled: false\n"
        "  nmea:\n    enabled: true\n    target: file:" +
            n.string() + "\n  json:\n    enabled: true\n    path: " + j.string() +
            "\n    health: false\n");
    ASSERT_EQ(run(bin_ + "/canyond --config " + config.string() + " --replay " +
                  (dir_ / "replay").string() + " --fast 2>/dev/null"),
              0);
    json[run_no] = slurp(j);
    nmea[run_no] = slurp(n);
  }
  // 301 epochs plus 10 Hz predictions in between. Health snapshots carry queue depths, which
  // depend on thread timing even in --fast: outputs.json.health is off for the comparison.
  EXPECT_GT(lines_of(json[0]).size(), 3000u);
  EXPECT_NE(json[0].find("\"kind\":\"predicted\""), std::string::npos);
  EXPECT_GT(nmea[0].size(), 301u * 150u);
  EXPECT_TRUE(json[0] == json[1]) << "JSON lines differ between two --fast runs";
  EXPECT_TRUE(nmea[0] == nmea[1]) << "NMEA differs between two --fast runs";
  EXPECT_EQ(json[0].find("nan"), std::string::npos);
}

TEST_F(CanyondProcess, SigtermStopsCleanlyAndSighupReopensTheJsonFile) {
  const fs::path j = dir_ / "live.jsonl";
  const fs::path config =
      write_config("rt.yaml",
                   "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n"
                   "    enabled: false\n  json:\n    enabled: true\n    path: " +
                       j.string() + "\n");
  const fs::path err = dir_ / "rt.err";
  // Real time: 301 s of data; stopped after a few epochs.
  Child daemon = spawn({bin_ + "/canyond", "--config", config.string(), "--replay",
                        (dir_ / "replay").string(), "--realtime"},
                       err.string());
  ASSERT_GT(daemon.pid, 0);
  auto wait_for = [](auto pred, double s) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(s);
    while (!pred()) {
      if (std::chrono::steady_clock::now() > until) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return true;
  };
  ASSERT_TRUE(wait_for([&] { return lines_of(slurp(j)).size() >= 2; }, 30)) << slurp(err);
  // Log rotation: move the file away, SIGHUP, the daemon writes a new one at the old path.
  const fs::path rotated = dir_ / "live.jsonl.1";
  fs::rename(j, rotated);
  ASSERT_EQ(kill(daemon.pid, SIGHUP), 0);
  EXPECT_TRUE(wait_for([&] { return fs::exists(j) && fs::file_size(j) > 0; }, 10)) << slurp(err);
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(kill(daemon.pid, SIGTERM), 0);
  int st = 0;
  finish(daemon, &st, std::chrono::seconds(20));
  const double stop_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(WIFEXITED(st)) << slurp(err);
  EXPECT_EQ(WEXITSTATUS(st), 0) << slurp(err);
  EXPECT_LT(stop_s, 3.0);  // the runtime sees the stop flag within its 50 ms slices
  const std::string log = slurp(err);
  EXPECT_NE(log.find("SIGHUP: reopening"), std::string::npos) << log;
  EXPECT_NE(log.find("signal 15: stopping"), std::string::npos) << log;
  // Both files hold whole solution lines; together they are the epochs published so far.
  const auto before = lines_of(slurp(rotated));
  const auto after = lines_of(slurp(j));
  ASSERT_GE(before.size(), 2u);
  ASSERT_GE(after.size(), 1u);
  for (const auto* part : {&before, &after}) {
    for (const std::string& l : *part) {
      EXPECT_EQ(l.front(), '{');
      EXPECT_EQ(l.back(), '}');
    }
  }
  EXPECT_LT(before.size() + after.size(), 60u);  // stopped long before the 301 s of data
}

// threads.lock_memory (default on): canyond's pages are locked (VmLck in /proc) or the log says
// why not; off: nothing locked.
TEST_F(CanyondProcess, LocksItsMemoryUnlessConfiguredNot) {
  auto vm_locked_kb = [](pid_t pid) -> long {
    std::ifstream status("/proc/" + std::to_string(pid) + "/status");
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("VmLck:", 0) == 0) return std::strtol(line.c_str() + 6, nullptr, 10);
    }
    return -1;
  };
  for (const bool lock : {true, false}) {
    const fs::path j = dir_ / "lock.jsonl";
    fs::remove(j);
    const fs::path config = write_config(
        "lock.yaml", std::string("estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n"
                                 "    enabled: false\n  json:\n    enabled: true\n    path: ") +
                         j.string() + (lock ? "\n" : "\nthreads:\n  lock_memory: false\n"));
    const fs::path err = dir_ / "lock.err";
    Child daemon = spawn({bin_ + "/canyond", "--config", config.string(), "--replay",
                          (dir_ / "replay").string(), "--realtime"},
                         err.string());
    ASSERT_GT(daemon.pid, 0);
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (lines_of(slurp(j)).empty() && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    const long locked_kb = vm_locked_kb(daemon.pid);
    kill(daemon.pid, SIGTERM);
    int st = 0;
    finish(daemon, &st, std::chrono::seconds(20));
    const std::string log = slurp(err);
    ASSERT_FALSE(lines_of(slurp(j)).empty()) << log;
    const bool said_locked = log.find("memory locked: ") != std::string::npos;
    const bool said_failed = log.find("threads.lock_memory: mlockall failed") != std::string::npos;
    if (lock) {
      EXPECT_NE(said_locked, said_failed) << log;
      if (said_locked) {
        EXPECT_GT(locked_kb, 1024) << log;
      } else {
        EXPECT_EQ(locked_kb, 0) << log;
      }
    } else {
      EXPECT_FALSE(said_locked || said_failed) << log;
      // Nothing of canyond's: at most a library's own secure memory (libgcrypt's 16 kB, set up by
      // libssh's constructor, which OpenCV videoio's libavformat brings in with the V4L2 camera).
      EXPECT_LE(locked_kb, 64) << log;
    }
  }
}

TEST_F(CanyondProcess, UnavailableCanBusIsAStartupError) {
  const fs::path config =
      write_config("can.yaml",
                   "estimator:\n  mode: wls\noutputs:\n  dds:\n    enabled: false\n  can:\n"
                   "    enabled: true\n    bus: cnyn0\n");
  const fs::path err = dir_ / "can.err";
  const int rc = run(bin_ + "/canyond --config " + config.string() + " --replay " +
                     (dir_ / "replay").string() + " --fast 2>" + err.string());
  ASSERT_TRUE(WIFEXITED(rc));
  EXPECT_EQ(WEXITSTATUS(rc), 1);
  const std::string log = slurp(err);
  EXPECT_NE(log.find("outputs.can: bus cnyn0 unavailable"), std::string::npos) << log;
  EXPECT_NE(log.find("outputs.can.enabled: false"), std::string::npos) << log;
  // The same configuration without CAN runs.
  const fs::path ok =
      write_config("nocan.yaml",
                   "estimator:\n  mode: wls\noutputs:\n  dds:\n    enabled: false\n  can:\n"
                   "    enabled: false\n    bus: cnyn0\n");
  EXPECT_EQ(run(bin_ + "/canyond --config " + ok.string() + " --replay " +
                (dir_ / "replay").string() + " --fast 2>/dev/null"),
            0);
}

}  // namespace
}  // namespace canyon
