// CAN on a bench without CAN hardware, and CAN send failures in Health.
//
// Bench: `canyond --replay --fast` of a 10 s simulated canyon-1 drive (CR-WLS, outputs at 50 Hz)
// with outputs.can.sink candump writes a `candump -L` log. can-utils' log2asc reads every frame,
// and an independent DBC decoder (tests/support/candump_dbc_decode.py: its own DBC parser and bit
// extraction, nothing shared with daemon/can_dbc) decodes it: the frame count is the run's, each
// cycle's values are those of the JSON line it carries within the DBC's resolution, every fix
// reaches the bus between the predictions, and every cycle's Mode is the rung that produced the
// last fix (not "IMU hold" for the predictions).
//
// Full socket: a SOCK_SEQPACKET socketpair with the smallest send buffer that nobody reads, behind
// the runtime's publisher thread: the dropped frames are counted (queue full), in the JSON Health
// lines, and logged once at the first failure, then once per 60 s with the count since.
#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/geo/geodesy.h"
#include "daemon/can_publisher.h"
#include "daemon/can_socket.h"
#include "daemon/output_sinks.h"
#include "daemon/runtime/estimator.h"
#include "daemon/runtime/output.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::run_capture;
using testing::slurp;
using testing::text_after;

fs::path repo_root() { return fs::path(CANYON_TEST_DATA) / ".." / ".."; }

// One JSON solution line of canyond.
struct JsonSolution {
  std::string kind, step, quality, integrity;
  bool predicted = false, imu = false;
  double tow_s = 0, rx_ns = 0, lat_deg = 0, lon_deg = 0, h_m = 0, hpl_m = 0;
  int n_used = 0, n_tracked = 0;
};

// One CAN cycle as the independent decoder read it: its six frames' signals by name.
struct CanCycle {
  std::int64_t t_us = 0;
  std::map<std::string, double> v;
};

// canyon.dbc's Mode table (VAL_ 772 Mode) for a ladder step of canyond's JSON.
int dbc_mode(const std::string& step, bool imu) {
  if (step == "cr-wls") return 1;
  if (step == "wls") return 2;
  if (step == "hold") return imu ? 3 : 4;
  if (step == "rtk" || step == "rtk-ne") return 5;
  return 0;
}

int dbc_fix_type(const JsonSolution& s) {
  if (s.predicted) return 5;
  static const std::map<std::string, int> kByQuality{
      {"single", 1}, {"single_aided", 1}, {"dgnss", 2}, {"rtk_float", 3}, {"rtk_fixed", 4}};
  const auto it = kByQuality.find(s.quality);
  return it == kByQuality.end() ? 0 : it->second;
}

class CanBench : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("canyon_can_bench_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const std::string bin = CANYON_BIN_DIR;
    sim_ok_ = testing::run_quiet(bin + "/canyon sim --preset canyon1 --nav " +
                                 testing::test_data("nagoya_static/base.nav") +
                                 " --start 2024-06-24T08:10:00 --duration 10 --out " +
                                 (dir_ / "sim").string()) == 0;
    if (!sim_ok_) return;
    const fs::path config = dir_ / "canyond.yaml";
    std::ofstream(config) << "estimator:\n  mode: cr_wls\n  output_rate_hz: 50\n"
                             "outputs:\n  dds:\n    enabled: false\n"
                             "  can:\n    enabled: true\n    sink: candump\n    candump_path: "
                          << (dir_ / "can.log").string()
                          << "\n    bus: vcan7\n    rate_hz: 10\n"
                             "  json:\n    enabled: true\n    path: "
                          << (dir_ / "out.jsonl").string() << "\n";
    const fs::path err = dir_ / "canyond.err";
    run_rc_ = std::system((bin + "/canyond --config " + config.string() + " --replay " +
                           (dir_ / "sim").string() + " --fast 2>" + err.string())
                              .c_str());
    stderr_ = slurp(err);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  void SetUp() override {
    ASSERT_TRUE(sim_ok_) << "canyon sim failed";
    ASSERT_EQ(run_rc_, 0) << stderr_;
  }

  static std::vector<JsonSolution> json_solutions() {
    std::vector<JsonSolution> out;
    for (const std::string& l : lines_of(slurp(dir_ / "out.jsonl"))) {
      if (text_after(l, "type") != "solution") continue;
      JsonSolution s;
      s.kind = text_after(l, "kind");
      s.step = text_after(l, "step");
      s.quality = text_after(l, "quality");
      s.integrity = text_after(l, "integrity");
      s.predicted = l.find("\"predicted\":true") != std::string::npos;
      s.imu = l.find("\"imu\":true") != std::string::npos;
      s.tow_s = number_after(l, "tow_s");
      s.rx_ns = number_after(l, "rx_ns");
      s.lat_deg = number_after(l, "lat_deg");
      s.lon_deg = number_after(l, "lon_deg");
      s.h_m = number_after(l, "h_m");
      s.hpl_m = number_after(l, "hpl_m");
      s.n_used = static_cast<int>(number_after(l, "n_used"));
      s.n_tracked = static_cast<int>(number_after(l, "n_tracked"));
      out.push_back(s);
    }
    return out;
  }

  static inline fs::path dir_;
  static inline bool sim_ok_ = false;
  static inline int run_rc_ = -1;
  static inline std::string stderr_;
};

TEST_F(CanBench, CandumpLogIsReadByLog2ascAndAnIndependentDbcDecoder) {
  const fs::path log = dir_ / "can.log";
  const std::vector<std::string> log_lines = lines_of(slurp(log));
  // The run's own count ("canyond: CAN candump:...: N cycles, M frames sent, ...").
  const auto at = stderr_.find("canyond: CAN candump:");
  ASSERT_NE(at, std::string::npos) << stderr_;
  const std::string report = stderr_.substr(at, stderr_.find('\n', at) - at);
  const long cycles = std::strtol(report.c_str() + report.find(": ", 22) + 2, nullptr, 10);
  EXPECT_NE(report.find(std::to_string(6 * cycles) + " frames sent, 0 not sent"), std::string::npos)
      << report;
  // 10 s of data at 10 Hz.
  EXPECT_GE(cycles, 95);
  EXPECT_LE(cycles, 105);
  EXPECT_EQ(log_lines.size(), static_cast<std::size_t>(6 * cycles));

  if (fs::exists("/usr/bin/log2asc")) {
    int rc = 0;
    const std::string asc = run_capture("/usr/bin/log2asc -I " + log.string() + " vcan7", &rc);
    ASSERT_EQ(rc, 0) << asc;
    int rx = 0;
    for (const std::string& l : lines_of(asc)) rx += l.find(" Rx ") != std::string::npos ? 1 : 0;
    EXPECT_EQ(rx, 6 * cycles);
  }

  int rc = 0;
  const std::string decoded = run_capture(
      "/usr/bin/python3 " + (repo_root() / "tests/support/candump_dbc_decode.py").string() + " " +
          (repo_root() / "config/canyon.dbc").string() + " " + log.string(),
      &rc);
  ASSERT_EQ(rc, 0) << decoded;
  const std::vector<std::string> frames = lines_of(decoded);
  ASSERT_EQ(frames.size(), static_cast<std::size_t>(6 * cycles));
  std::vector<CanCycle> can;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::string& f = frames[i];
    EXPECT_EQ(text_after(f, "bus"), "vcan7") << f;
    EXPECT_EQ(number_after(f, "id"), 0x300 + static_cast<double>(i % 6)) << f;
    const auto t_us = static_cast<std::int64_t>(number_after(f, "t_us"));
    if (i % 6 == 0) can.push_back({t_us, {}});
    EXPECT_EQ(t_us, can.back().t_us) << "the six frames of a cycle share its time: " << f;
    const std::string sig = f.substr(f.find("\"signals\":"));
    for (std::size_t p = sig.find('"', 11); p != std::string::npos; p = sig.find('"', p)) {
      const std::size_t e = sig.find('"', p + 1);
      const std::string name = sig.substr(p + 1, e - p - 1);
      can.back().v[name] = number_after(sig, name);
      p = sig.find_first_of(",}", e);
    }
  }
  // Cycles on the replay timeline: 100 ms apart, at the data's time of day (GPST - 18 s as UTC).
  const std::vector<JsonSolution> json = json_solutions();
  ASSERT_FALSE(json.empty());
  for (std::size_t c = 1; c < can.size(); ++c) {
    EXPECT_GE(can[c].t_us - can[c - 1].t_us, 100'000) << c;
  }
  // The first cycle goes out with the first output, at its receive time on the timeline (GPST
  // ns since 1980-01-06, Unix 315964800 s); UTC was GPST - 18 s in 2024.
  EXPECT_NEAR(static_cast<double>(can.front().t_us),
              json.front().rx_ns * 1e-3 + (315964800.0 - 18.0) * 1e6, 1.0);

  // Each cycle carries one JSON output: its time, predicted flag and values; its Mode is the rung
  // of the last fix (or hold) before it in publication order.
  int fix_cycles = 0, compared = 0;
  double previous_tow_s = 0.0;
  std::string epoch_step = "none";
  std::vector<std::string> epoch_step_at(json.size());
  for (std::size_t k = 0; k < json.size(); ++k) {
    if (json[k].kind == "fix" || json[k].kind == "hold") epoch_step = json[k].step;
    epoch_step_at[k] = epoch_step;
  }
  for (const CanCycle& c : can) {
    const auto& v = c.v;
    const bool predicted = v.at("Predicted") == 1;
    int match = -1, matches = 0;
    for (std::size_t k = 0; k < json.size(); ++k) {
      if (json[k].predicted == predicted &&
          std::abs(json[k].tow_s - v.at("TimeOfWeek")) <= 0.0005 + 1e-9) {
        match = static_cast<int>(k);
        ++matches;
      }
    }
    ASSERT_EQ(matches, 1) << "TimeOfWeek " << v.at("TimeOfWeek");
    const JsonSolution& s = json[static_cast<std::size_t>(match)];
    // A fix kept for the next cycle is at most L (200 ms) older than the prediction before it.
    EXPECT_GE(s.tow_s, previous_tow_s - 0.2 - 1e-6) << "cycles follow the outputs";
    previous_tow_s = s.tow_s;
    fix_cycles += predicted ? 0 : 1;
    EXPECT_NEAR(v.at("Latitude"), s.lat_deg, 0.5e-7 + 1e-9);
    EXPECT_NEAR(v.at("Longitude"), s.lon_deg, 0.5e-7 + 1e-9);
    EXPECT_NEAR(v.at("HeightEllipsoid"), s.h_m, 0.0005 + 1e-6);
    EXPECT_EQ(v.at("FixType"), dbc_fix_type(s)) << s.tow_s;
    EXPECT_EQ(v.at("SatsUsed"), s.n_used) << s.tow_s;
    EXPECT_EQ(v.at("SatsTracked"), s.n_tracked) << s.tow_s;
    const bool pl = s.integrity != "unavailable";
    EXPECT_EQ(v.at("ProtectionValid"), pl ? 1 : 0) << s.tow_s;
    EXPECT_NEAR(v.at("Hpl"), pl ? std::min(s.hpl_m, 655.35) : 0.0, 0.005 + 1e-9) << s.tow_s;
    const std::string& rung = predicted ? epoch_step_at[static_cast<std::size_t>(match)] : s.step;
    EXPECT_EQ(v.at("Mode"), dbc_mode(rung, s.imu)) << s.tow_s << " " << rung;
    ++compared;
  }
  int fixes = 0;
  for (const JsonSolution& s : json) fixes += s.kind == "fix" ? 1 : 0;
  std::printf(
      "[ can bench ] %ld cycles (%zu frames) compared with %zu JSON outputs: %d fixes "
      "on the bus of %d\n",
      cycles, frames.size(), json.size(), fix_cycles, fixes);
  EXPECT_EQ(compared, cycles);
  // Fixes are not starved by the 50 Hz predictions: every one is on the bus.
  EXPECT_EQ(fix_cycles, fixes);
  EXPECT_GE(fixes, 10);
}

// --- a full socket ---

// The smallest send buffer: a few frames fill it.
int set_tiny_sndbuf(int fd) {
  const int bytes = 1;  // the kernel raises it to its minimum (about 4.6 kB)
  return ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &bytes, sizeof(bytes));
}

TEST(CanSendFailures, FullSocketIsCountedInHealthAndLoggedOncePerMinute) {
  int fds[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_NONBLOCK | SOCK_CLOEXEC, 0, fds), 0);
  ASSERT_EQ(set_tiny_sndbuf(fds[0]), 0);
  auto tx = SocketCan::adopt(fds[0], false, "socketpair:full");
  auto rx = SocketCan::adopt(fds[1], false, "socketpair:reader");

  std::ostringstream captured;
  auto previous = spdlog::default_logger();
  auto logger = std::make_shared<spdlog::logger>(
      "capture", std::make_shared<spdlog::sinks::ostream_sink_mt>(captured));
  logger->set_pattern("%l %v");
  spdlog::set_default_logger(logger);

  // The runtime's publisher thread with the CAN sink and a JSON-lines sink (Health included),
  // fed 3 minutes of 10 Hz outputs on a replay timeline and a Health snapshot every 30 s.
  CanOutputOptions o;
  o.rate_hz = 10;
  CanPublisher can(o, tx.get(), CanStampClock::kReplayTimeline);
  CanSink can_sink(&can);
  const fs::path json_path =
      fs::temp_directory_path() / ("canyon_can_full_" + std::to_string(getpid()) + ".jsonl");
  std::FILE* json = std::fopen(json_path.c_str(), "w");
  ASSERT_NE(json, nullptr);
  runtime::JsonLinesSink json_sink(json, false, true);
  std::atomic<bool> stop{false};
  runtime::Publisher publisher(8, /*backpressure=*/true, &stop);
  publisher.add_sink(&can_sink);
  publisher.add_sink(&json_sink);
  std::thread thread([&publisher] { publisher.run(); });
  constexpr int kOutputs = 1800;
  constexpr std::int64_t kT0_ns = 1'403'251'800'000'000'000;  // GPST ns, 2024-06-24
  const Eigen::Vector3d ecef = geo::llh_to_ecef(Eigen::Vector3d(0.6126, 2.3893, 50.0));
  for (int i = 0; i < kOutputs; ++i) {
    const std::int64_t t_ns = kT0_ns + i * 100'000'000LL;
    std::uint32_t slot = 0;
    runtime::PublishedSolution* p = publisher.acquire_solution(&slot);
    ASSERT_NE(p, nullptr);
    p->seq = static_cast<std::uint64_t>(i);
    p->kind = runtime::OutputKind::kFix;
    p->predicted = false;
    p->step = 0;
    p->step_name = p->mode_step = "wls";
    p->solution.t = GnssTime{t_ns};
    p->solution.status = SolutionStatus::kOk;
    p->solution.ecef_m = ecef;
    p->solution.n_used = 9;
    p->rx_mono_ns = p->due_mono_ns = p->publish_mono_ns = t_ns;
    publisher.commit_solution(slot);
    if ((i + 1) % 300 == 0) {
      runtime::HealthSnapshot* h = publisher.acquire_health(&slot);
      ASSERT_NE(h, nullptr);
      h->t_mono_ns = t_ns;
      publisher.commit_health(slot);
    }
  }
  publisher.close();
  thread.join();
  std::fclose(json);
  spdlog::set_default_logger(previous);

  // What reached the reader: the frames counted as sent, no more.
  std::uint64_t received = 0;
  CanFrame f;
  while (rx->receive(&f, 0) == ReadStatus::kData) ++received;
  EXPECT_EQ(can.cycles(), static_cast<std::uint64_t>(kOutputs));
  EXPECT_EQ(can.frames_sent(), received);
  EXPECT_GT(received, 0u);
  EXPECT_LT(received, 100u);
  EXPECT_EQ(can.queue_full() + can.frames_sent(), 6u * kOutputs);
  EXPECT_EQ(can.other_errors(), 0u);

  // Health: the CAN output's counters at each snapshot (every output before it is counted).
  std::vector<std::string> health;
  for (const std::string& l : lines_of(slurp(json_path))) {
    if (text_after(l, "type") == "health") health.push_back(l);
  }
  fs::remove(json_path);
  ASSERT_EQ(health.size(), static_cast<std::size_t>(kOutputs / 300));
  for (std::size_t k = 0; k < health.size(); ++k) {
    const std::string out = health[k].substr(health[k].find("\"outputs\":["));
    EXPECT_EQ(text_after(out, "name"), "can") << out;
    EXPECT_EQ(text_after(out, "target"), "socketpair:full") << out;
    const double cycles = 300.0 * static_cast<double>(k + 1);
    EXPECT_EQ(number_after(out, "cycles"), cycles) << out;
    EXPECT_EQ(number_after(out, "sent"), static_cast<double>(received)) << out;
    EXPECT_EQ(number_after(out, "queue_full"), 6 * cycles - static_cast<double>(received)) << out;
    EXPECT_EQ(number_after(out, "other_errors"), 0) << out;
    EXPECT_NE(text_after(out, "last_error").find("(queue full)"), std::string::npos) << out;
  }

  // The log: the first failure at once, then one line a minute with the count since (600
  // cycles of 6 frames, none sent), 3 lines in 3 minutes.
  std::vector<std::string> log;
  for (const std::string& l : lines_of(captured.str())) {
    if (l.find("CAN socketpair:full") != std::string::npos) log.push_back(l);
  }
  std::printf("[ full socket ] %llu frames sent, %llu queue full in %d cycles; %zu log lines\n",
              static_cast<unsigned long long>(can.frames_sent()),
              static_cast<unsigned long long>(can.queue_full()), kOutputs, log.size());
  for (const std::string& l : log) std::printf("[ full socket ] %s\n", l.c_str());
  ASSERT_EQ(log.size(), 3u) << captured.str();
  EXPECT_EQ(log[0].rfind("warning CAN socketpair:full: ", 0), 0u) << log[0];
  EXPECT_NE(log[0].find("(queue full)"), std::string::npos) << log[0];
  EXPECT_NE(log[1].find("3600 frame(s) not sent in the last 60 s (3600 queue full, 0 other"),
            std::string::npos)
      << log[1];
  EXPECT_NE(log[2].find("3600 frame(s) not sent in the last 60 s"), std::string::npos) << log[2];
}

}  // namespace
}  // namespace canyon
