// canyond's LiDAR worker thread on a simulated canyon 1 slice: a real-time replay with a worker
// made slow on purpose publishes every epoch (late maps counted, never a NaN), --fast with the
// same slow worker writes the same bytes as the normal --fast run, SIGTERM-style stop while the
// worker is mid-scan (in this process, and SIGHUP + SIGTERM to a canyond process), no allocation on
// the estimator thread with the CR-WLS rung, and the threads.lidar configuration keys.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <new>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "config/canyond_config.h"
#include "daemon/canyond_app.h"
#include "daemon/runtime/time_base.h"
#include "test_data.h"
#include "text_util.h"
#include "thread_allocation_counter.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::rinex_epochs;
using testing::slurp;
namespace rt = runtime;

// Epoch outputs (output_rate_hz 0: one solution line per GNSS epoch, none predicted between).
struct EpochLine {
  double tow_s;
  std::string kind, step;
  bool lidar;
};
std::vector<EpochLine> epoch_lines(const std::string& json) {
  std::vector<EpochLine> out;
  for (const std::string& l : lines_of(json)) {
    if (l.find("\"type\":\"solution\"") == std::string::npos) continue;
    const auto k = l.find("\"kind\":\"") + 8;
    const auto s = l.find("\"step\":\"") + 8;
    out.push_back({number_after(l, "tow_s"), l.substr(k, l.find('"', k) - k),
                   l.substr(s, l.find('"', s) - s), l.find("\"lidar\":true") != std::string::npos});
  }
  return out;
}

struct ReplayRun {
  std::string json;
  rt::RuntimeSummary summary;
  std::string report;
  double wall_s = 0.0;
};

class LidarWorker : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("canyon_lworker_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // From a fresh clone: the bundled MIT multi-GNSS nav file and its day (canyon1.yaml).
    const std::string nav = testing::test_data("nagoya_static/base.nav");
    const std::string cmd = std::string(CANYON_BIN_DIR) + "/canyon sim --preset canyon1 --nav " +
                            nav + " --start 2024-06-24T08:10:00 --duration 12 --out " +
                            (dir_ / "sim").string() + " >/dev/null 2>&1";
    sim_ok_ = std::system(cmd.c_str()) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  void SetUp() override {
    ASSERT_TRUE(sim_ok_) << "canyon sim failed";
    ASSERT_TRUE(fs::exists(dir_ / "sim" / "lidar.pcap") && fs::exists(dir_ / "sim" / "imu.xbus"));
  }

  static DaemonConfig config(const fs::path& json, bool health) {
    DaemonConfig c;
    c.estimator.mode = EstimatorMode::kCrWls;
    c.estimator.output_rate_hz = 0;
    c.estimator.latency_ms = 100;
    c.outputs.dds.enabled = false;
    c.outputs.json.enabled = true;
    c.outputs.json.path = json.string();
    c.outputs.json.wall_times = false;
    c.outputs.json.health = health;
    return c;
  }

  // One replay in this process; `stop_after_s` > 0 stops it that long after the start.
  static ReplayRun replay(const std::string& tag, rt::RunMode mode, std::int64_t scan_delay_ns,
                          bool health, double stop_after_s = 0.0) {
    ReplayRun r;
    const fs::path json = dir_ / (tag + ".jsonl");
    CanyondArgs args;
    args.replay_dir = (dir_ / "sim").string();
    args.replay_mode = mode;
    args.debug_lidar_scan_delay_ns = scan_delay_ns;
    auto created = Canyond::create(config(json, health), args);
    EXPECT_TRUE(created.ok()) << created.error().message;
    if (!created.ok()) return r;
    Canyond& d = **created;
    const std::int64_t t0 = rt::mono_now_ns();
    auto started = d.start();
    EXPECT_TRUE(started.ok()) << started.error().message;
    if (stop_after_s > 0.0) {
      rt::sleep_until_mono_ns(t0 + static_cast<std::int64_t>(stop_after_s * 1e9), nullptr);
      d.request_stop();  // what the SIGTERM handler does
    }
    d.wait();
    r.wall_s = static_cast<double>(rt::mono_now_ns() - t0) * 1e-9;
    r.summary = d.runtime().summary();
    r.report = d.report();
    created->reset();  // closes (flushes) the JSON file
    r.json = slurp(json);
    return r;
  }

  // A --fast replay in this process with the allocation hooks on the estimator and LiDAR
  // worker threads, predictions between epochs on the estimator thread too.
  static rt::RuntimeSummary counted_replay(const std::string& tag, EstimatorMode mode,
                                           std::string* description) {
    CanyondArgs args;
    args.replay_dir = (dir_ / "sim").string();
    args.replay_mode = rt::RunMode::kFast;
    args.estimator_thread_hook = &estimator_hook;
    args.lidar_thread_hook = &worker_hook;
    DaemonConfig c = config(dir_ / (tag + ".jsonl"), true);
    c.estimator.mode = mode;
    c.estimator.output_rate_hz = 50;
    auto created = Canyond::create(c, args);
    EXPECT_TRUE(created.ok()) << created.error().message;
    if (!created.ok()) return {};
    *description = (*created)->description();
    g_estimator_allocations = 0;
    g_worker_allocations = 0;
    EXPECT_TRUE((*created)->start().ok());
    (*created)->wait();
    rt::RuntimeSummary s = (*created)->runtime().summary();
    created->reset();
    return s;
  }

  static inline fs::path dir_;
  static inline bool sim_ok_ = false;
};

TEST_F(LidarWorker, RealtimeWithASlowWorkerPublishesEveryEpochAndCountsLateMaps) {
  const int epochs = rinex_epochs(dir_ / "sim" / "rover.obs");
  ASSERT_GE(epochs, 11);
  // 250 ms per scan at 10 Hz: the worker falls behind by design (scans dropped, maps late).
  const ReplayRun r = replay("realtime_slow", rt::RunMode::kRealtime, 250'000'000, true);
  const auto lines = epoch_lines(r.json);
  ASSERT_EQ(static_cast<int>(r.summary.epochs), epochs) << r.report;
  ASSERT_EQ(static_cast<int>(lines.size()), epochs) << r.report;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    // Every epoch is a fix: CR-WLS with whatever map was ready, else the WLS rung.
    EXPECT_EQ(lines[i].kind, "fix") << i;
    EXPECT_TRUE(lines[i].step == "cr-wls" || lines[i].step == "wls") << lines[i].step;
  }
  EXPECT_EQ(r.json.find("nan"), std::string::npos);
  EXPECT_EQ(r.json.find(":inf"), std::string::npos);
  EXPECT_EQ(r.json.find(":-inf"), std::string::npos);
  const rt::LidarWorkerHealth& w = r.summary.lidar_worker;
  EXPECT_TRUE(w.active);
  EXPECT_GT(w.late_map_epochs, 0u) << r.report;
  EXPECT_EQ(w.late_map_epochs, w.late_map_old + w.late_map_fallback);
  EXPECT_GT(w.scans_dropped, 0u) << "a worker 2.5x slower than the LiDAR must shed scans";
  // The hook really slowed the worker: no scan took less than the added delay.
  EXPECT_GE(w.scan_p50_ms, 250.0);
  // The same counters reach the Health output (JSON health line, the "lidar_worker" source).
  std::string last_health;
  for (const std::string& l : lines_of(r.json)) {
    if (l.find("\"type\":\"health\"") != std::string::npos) last_health = l;
  }
  ASSERT_FALSE(last_health.empty());
  EXPECT_EQ(number_after(last_health, "late_map_epochs"), static_cast<double>(w.late_map_epochs));
  EXPECT_NE(last_health.find("\"name\":\"lidar_worker\""), std::string::npos) << last_health;
  EXPECT_NE(r.report.find("late-map epochs"), std::string::npos) << r.report;
}

TEST_F(LidarWorker, FastWithASlowWorkerWritesTheSameBytes) {
  const ReplayRun normal = replay("fast_normal", rt::RunMode::kFast, 0, false);
  const ReplayRun slow = replay("fast_slow", rt::RunMode::kFast, 40'000'000, false);
  const int epochs = rinex_epochs(dir_ / "sim" / "rover.obs");
  const auto lines = epoch_lines(normal.json);
  ASSERT_EQ(static_cast<int>(lines.size()), epochs);
  int with_lidar = 0;
  for (const EpochLine& l : lines) {
    EXPECT_EQ(l.step, "cr-wls");
    with_lidar += l.lidar ? 1 : 0;
  }
  // Not WLS against WLS: the map aided every epoch after the first complete scan.
  EXPECT_EQ(with_lidar, epochs - 1);
  EXPECT_TRUE(normal.json == slow.json) << "a slow worker changed the --fast output";
  // --fast waits for the worker: nothing late, nothing dropped, every scan processed.
  for (const ReplayRun* r : {&normal, &slow}) {
    EXPECT_EQ(r->summary.lidar_worker.late_map_epochs, 0u);
    EXPECT_EQ(r->summary.lidar_worker.scans_dropped + r->summary.scans_dropped, 0u);
  }
  EXPECT_EQ(slow.summary.lidar_worker.scans_processed, normal.summary.lidar_worker.scans_processed);
  // Every scan the Velodyne source delivered went through the worker.
  std::uint64_t delivered = 0;
  for (const auto& c : normal.summary.channels) delivered += c.name == "velodyne" ? c.messages : 0;
  EXPECT_GT(delivered, 100u);
  EXPECT_EQ(normal.summary.lidar_worker.scans_processed, delivered);
  // The delay was in effect: 40 ms per scan on the worker.
  EXPECT_GE(slow.summary.lidar_worker.scan_p50_ms, 40.0);
  EXPECT_GE(slow.wall_s, 0.04 * static_cast<double>(slow.summary.lidar_worker.scans_processed));
}

TEST_F(LidarWorker, StopWhileTheWorkerIsMidScanEndsPromptly) {
  // 2 s per scan: the stop comes while the worker holds the map for the scan it is on.
  const ReplayRun r = replay("stop", rt::RunMode::kRealtime, 2'000'000'000, false, 3.0);
  // The worker sees the stop inside its (test-aid) delay; the real odometry would finish its
  // scan first (< 100 ms). Either way no join waits for the queued scans.
  EXPECT_LT(r.wall_s, 3.0 + 1.5) << r.report;
  EXPECT_GE(r.summary.epochs, 1u);
  EXPECT_EQ(r.json.find("nan"), std::string::npos);
}

TEST_F(LidarWorker, CanyondProcessSighupThenSigtermWithTheWorkerBusy) {
  const fs::path json = dir_ / "signals.jsonl";
  const fs::path yaml = dir_ / "signals.yaml";
  std::ofstream(yaml) << "estimator:\n  mode: cr_wls\n  output_rate_hz: 0\noutputs:\n  dds:\n"
                         "    enabled: false\n  json:\n    enabled: true\n    path: "
                      << json.string() << "\n    health: false\n";
  const fs::path err = dir_ / "signals.err";
  const std::string canyond = std::string(CANYON_BIN_DIR) + "/canyond";
  const std::string sim = (dir_ / "sim").string();
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) dup2(fd, STDERR_FILENO);
    execl(canyond.c_str(), canyond.c_str(), "--config", yaml.c_str(), "--replay", sim.c_str(),
          "--realtime", static_cast<char*>(nullptr));
    _exit(127);
  }
  ASSERT_GT(pid, 0);
  // A real-time replay keeps the worker busy with a scan most of the time (30-80 ms of 100).
  std::this_thread::sleep_for(std::chrono::milliseconds(3500));
  ASSERT_EQ(kill(pid, SIGHUP), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  pid_t done = 0;
  while ((done = waitpid(pid, &status, WNOHANG)) == 0 &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (done == 0) {
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
  }
  const double stop_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string log = slurp(err);
  ASSERT_EQ(done, pid) << "canyond did not stop within 10 s of SIGTERM\n" << log;
  ASSERT_TRUE(WIFEXITED(status)) << log;
  EXPECT_EQ(WEXITSTATUS(status), 0) << log;
  EXPECT_LT(stop_s, 2.0) << log;
  EXPECT_NE(log.find("SIGHUP: reopening"), std::string::npos) << log;
  EXPECT_NE(log.find("canyond: LiDAR worker: "), std::string::npos) << log;
  const auto lines = epoch_lines(slurp(json));
  EXPECT_GE(lines.size(), 3u);
  for (const EpochLine& l : lines) EXPECT_EQ(l.kind, "fix");
}

TEST_F(LidarWorker, NoAllocationOnTheEstimatorThreadWithTheCrWlsRung) {
  std::string description;
  const rt::RuntimeSummary s = counted_replay("alloc", EstimatorMode::kCrWls, &description);
  ASSERT_GE(s.fixes, 11u);
  ASSERT_GE(s.step_used.size(), 1u);
  EXPECT_EQ(s.step_used[0], s.fixes) << "every fix from the CR-WLS rung";
  EXPECT_GT(s.lidar_worker.scans_processed, 100u);
  EXPECT_EQ(g_estimator_allocations.load(), 0u);
  // The worker runs the core odometry, which is not allocation-free: measured, not asserted.
  std::printf("LiDAR worker thread: %llu allocations for %llu scans\n",
              static_cast<unsigned long long>(g_worker_allocations.load()),
              static_cast<unsigned long long>(s.lidar_worker.scans_processed));
  EXPECT_GT(g_worker_allocations.load(), 0u) << "the worker hook is not counting";
}

// The same with the RTK-NE rung on top (the simulated base.obs): the RTK filter, LAMBDA and the
// RTK-NE classifier run on the estimator thread without allocating after start-up.
TEST_F(LidarWorker, NoAllocationOnTheEstimatorThreadWithTheRtkNeRung) {
  ASSERT_TRUE(fs::exists(dir_ / "sim" / "base.obs"));
  std::string description;
  const rt::RuntimeSummary s = counted_replay("alloc_rtk", EstimatorMode::kRtk, &description);
  EXPECT_NE(description.find("ladder rtk-ne -> cr-wls -> wls -> hold"), std::string::npos)
      << description;
  ASSERT_GE(s.fixes, 11u);
  ASSERT_GE(s.step_used.size(), 1u);
  EXPECT_GE(s.step_used[0] + 1, s.fixes) << "the fixes from the RTK-NE rung";
  EXPECT_EQ(g_estimator_allocations.load(), 0u);
  EXPECT_GT(g_worker_allocations.load(), 0u) << "the worker hook is not counting";
}

TEST(LidarWorkerConfig, ThreadsLidarKeysAndErrors) {
  auto ok = parse_daemon_config(
      "threads:\n  lidar:\n    policy: fifo\n    priority: 20\n"
      "    cpu: 0\n",
      "t.yaml");
  ASSERT_TRUE(ok.ok()) << ok.error().message;
  EXPECT_EQ(ok->threads.lidar.policy, SchedPolicy::kFifo);
  EXPECT_EQ(ok->threads.lidar.priority, 20);
  EXPECT_EQ(ok->threads.lidar.cpu, 0);
  // The effective configuration (--check-config) lists it and reads back equal.
  const std::string text = format_daemon_config(*ok);
  EXPECT_NE(text.find("lidar:"), std::string::npos) << text;
  auto back = parse_daemon_config(text, "effective");
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(*back == *ok);

  auto error_of = [](const std::string& yaml) {
    auto r = parse_daemon_config(yaml, "t.yaml");
    return r.ok() ? std::string() : r.error().message;
  };
  EXPECT_NE(error_of("threads:\n  lidar:\n    policy: fifo\n")
                .find("threads.lidar.priority: 0 outside [1, 99] with policy fifo"),
            std::string::npos)
      << error_of("threads:\n  lidar:\n    policy: fifo\n");
  EXPECT_NE(error_of("threads:\n  lidar:\n    cpu: 2000\n").find("threads.lidar.cpu: 2000"),
            std::string::npos)
      << error_of("threads:\n  lidar:\n    cpu: 2000\n");
  EXPECT_NE(error_of("threads:\n  lidar:\n    affinity: 1\n").find("threads.lidar.affinity"),
            std::string::npos)
      << error_of("threads:\n  lidar:\n    affinity: 1\n");
  EXPECT_NE(error_of("threads:\n  lidar:\n    policy: rr\n").find("threads.lidar.policy"),
            std::string::npos)
      << error_of("threads:\n  lidar:\n    policy: rr\n");
}

}  // namespace
}  // namespace canyon
