// The runtime on recorded data: same fixes as the offline solver, byte-identical --fast replays,
// no allocation on the estimator thread, UBX logs with in-stream ephemerides.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/spp.h"
#include "daemon/runtime/runtime.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "test_data.h"

// Allocation counting: every operator new of this executable goes through here; only those on a
// thread that set the flag (the estimator thread, between start-up and exit) are counted.
namespace {
thread_local bool g_count_here = false;
std::atomic<std::uint64_t> g_estimator_allocations{0};
void estimator_hook(bool entering) { g_count_here = entering; }
}  // namespace

void count_allocation() {
  if (g_count_here) g_estimator_allocations.fetch_add(1, std::memory_order_relaxed);
}

#include "allocation_hook.h"

namespace canyon::runtime {
namespace {

namespace fs = std::filesystem;

const char* kObs = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
const char* kNavG = "urbannav_hk_20190428_tst/hksc1180.19n";
const char* kNavC = "urbannav_hk_20190428_tst/hksc1180.19b";
const char* kPcap = "velodyne_pcap/sample_velodyne_hdl32.pcap";

// A replay directory of symlinks to shared data, removed at the end.
class ReplayDir {
 public:
  explicit ReplayDir(const std::string& tag) {
    dir_ = fs::temp_directory_path() / ("canyon_rt_" + tag + "_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  ~ReplayDir() { fs::remove_all(dir_); }
  void link(const std::string& rel, const std::string& name) {
    fs::create_symlink(testing::shared_data(rel), dir_ / name);
  }
  std::string path() const { return dir_.string(); }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }

 private:
  fs::path dir_;
};

struct Captured {
  OutputKind kind;
  std::int64_t t_ns;
  Eigen::Vector3d ecef;
  bool finite;
};

class CaptureSink final : public OutputSink {
 public:
  void on_solution(const PublishedSolution& s) override {
    bool finite = s.solution.ecef_m.allFinite() && s.solution.cov_enu_m2.allFinite() &&
                  s.solution.vel_ecef_m_s.allFinite();
    for (double c : s.solution.clock_bias_m) finite = finite && std::isfinite(c);
    for (const SatReport& r : s.solution.sats) finite = finite && std::isfinite(r.residual_m);
    out.push_back({s.kind, s.solution.t.ns, s.solution.ecef_m, finite});
  }
  void on_health(const HealthSnapshot& h) override {
    last_health = h;
    ++health;
  }
  std::vector<Captured> out;
  HealthSnapshot last_health;
  int health = 0;
};

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(RuntimeReplay, SameFixesAsOfflineSolver) {
  CANYON_REQUIRE_SHARED(kObs);
  ReplayDir dir("offline");
  dir.link(kObs, "rover.obs.gz");
  dir.link(kNavG, "hksc1180.19n");
  dir.link(kNavC, "hksc1180.19b");

  // The offline path exactly as `canyon solve` runs it (tools/canyon/solve_cmd.cc).
  auto nav = load_nav_files({testing::shared_data(kNavG), testing::shared_data(kNavC)});
  ASSERT_TRUE(nav.ok());
  const EphemerisStore store(std::move(nav).value());
  auto text = read_file(testing::shared_data(kObs));
  ASSERT_TRUE(text.ok());
  auto file = parse_rinex_obs(*text, kObs);
  ASSERT_TRUE(file.ok());
  WlsStage offline{SppOptions{}};
  offline.set_initial_position(file->header.approx_pos_m);
  std::vector<PositionSolution> expected;
  std::size_t offline_fail = 0;
  for (const ObsEpoch& e : file->epochs) {
    EpochContext ctx;
    ctx.rover = &e;
    ctx.ephemerides = &store;
    PositionSolution sol;
    offline.process(ctx, &sol);
    if (sol.status == SolutionStatus::kOk) {
      expected.push_back(sol);
    } else {
      ++offline_fail;
    }
  }
  ASSERT_GT(expected.size(), 1000u);

  CaptureSink sink;
  OutputSink* sinks[] = {&sink};
  ReplayOptions options;
  options.runtime.mode = RunMode::kFast;
  options.runtime.estimator.hold_max_s = 0.0;  // no holds: compare the stage's own outputs
  auto result = run_replay_dir(dir.path(), options, sinks);
  ASSERT_TRUE(result.ok()) << result.error().message;
  const RuntimeSummary& s = result->runtime;
  EXPECT_EQ(s.epochs, file->epochs.size());
  EXPECT_EQ(s.fixes, expected.size());
  EXPECT_EQ(s.channels.at(0).drops, 0u);  // --fast applies back-pressure
  std::vector<Captured> fixes;
  std::size_t no_solution = 0;
  for (const Captured& c : sink.out) {
    EXPECT_TRUE(c.finite);
    if (c.kind == OutputKind::kFix) fixes.push_back(c);
    if (c.kind == OutputKind::kNoSolution) ++no_solution;
  }
  EXPECT_EQ(no_solution, offline_fail);
  ASSERT_EQ(fixes.size(), expected.size());
  // Same code, same inputs, same order: the same bits.
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    ASSERT_EQ(fixes[i].t_ns, expected[i].t.ns) << i;
    ASSERT_EQ(fixes[i].ecef, expected[i].ecef_m) << i;
  }
  EXPECT_GE(sink.health, 1);
}

TEST(RuntimeReplay, FastReplayIsByteIdentical) {
  CANYON_REQUIRE_SHARED(kObs);
  CANYON_REQUIRE_SHARED(kPcap);
  ReplayDir dir("determinism");
  dir.link(kObs, "rover.obs.gz");
  dir.link(kNavG, "hksc1180.19n");
  dir.link(kNavC, "hksc1180.19b");
  dir.link(kPcap, "lidar.pcap");
  std::string outputs[2][2];
  RuntimeSummary summaries[2];
  for (int run = 0; run < 2; ++run) {
    const std::string json_path = dir.file("out" + std::to_string(run) + ".jsonl.out");
    const std::string nmea_path = dir.file("out" + std::to_string(run) + ".nmea.out");
    std::FILE* json = std::fopen(json_path.c_str(), "wb");
    std::FILE* nmea = std::fopen(nmea_path.c_str(), "wb");
    ASSERT_NE(json, nullptr);
    ASSERT_NE(nmea, nullptr);
    JsonLinesSink json_sink(json, /*wall_times=*/false, /*health=*/false);
    NmeaSink nmea_sink(nmea);
    OutputSink* sinks[] = {&json_sink, &nmea_sink};
    ReplayOptions options;
    options.runtime.mode = RunMode::kFast;
    options.runtime.estimator.output_rate_hz = 10.0;  // predictions between epochs too
    options.queue_capacity = 4;  // small queues: the threads interleave differently every run
    auto result = run_replay_dir(dir.path(), options, sinks);
    std::fclose(json);
    std::fclose(nmea);
    ASSERT_TRUE(result.ok()) << result.error().message;
    summaries[run] = result->runtime;
    outputs[run][0] = slurp(json_path);
    outputs[run][1] = slurp(nmea_path);
  }
  ASSERT_GT(summaries[0].fixes, 1000u);
  EXPECT_GT(summaries[0].predictions, 5000u);
  ASSERT_EQ(summaries[0].channels.size(), 2u);
  EXPECT_GT(summaries[0].channels[1].messages, 0u);  // the scans went through the merge too
  EXPECT_GT(outputs[0][0].size(), 1'000'000u);
  EXPECT_TRUE(outputs[0][0] == outputs[1][0]) << "JSON output differs between two --fast runs";
  EXPECT_TRUE(outputs[0][1] == outputs[1][1]) << "NMEA output differs between two --fast runs";
  EXPECT_EQ(outputs[0][0].find("nan"), std::string::npos);
  EXPECT_EQ(outputs[0][1].find("nan"), std::string::npos);
}

TEST(RuntimeReplay, NoAllocationOnTheEstimatorThread) {
  CANYON_REQUIRE_SHARED(kObs);
  CANYON_REQUIRE_SHARED(kPcap);
  ReplayDir dir("alloc");
  dir.link(kObs, "rover.obs.gz");
  dir.link(kNavG, "hksc1180.19n");
  dir.link(kNavC, "hksc1180.19b");
  dir.link(kPcap, "lidar.pcap");
  std::FILE* devnull = std::fopen("/dev/null", "wb");
  ASSERT_NE(devnull, nullptr);
  NmeaSink nmea(devnull);
  JsonLinesSink json(devnull, true, true);
  OutputSink* sinks[] = {&nmea, &json};
  ReplayOptions options;
  options.runtime.mode = RunMode::kFast;
  options.runtime.estimator.output_rate_hz = 50.0;
  options.runtime.estimator_thread_hook = &estimator_hook;
  g_estimator_allocations = 0;
  auto result = run_replay_dir(dir.path(), options, sinks);
  std::fclose(devnull);
  ASSERT_TRUE(result.ok()) << result.error().message;
  // The hook really ran on a thread that allocates nothing: prove the counter works at all.
  ASSERT_GT(result->runtime.fixes, 1000u);
  EXPECT_GT(result->runtime.predictions, 50000u);
  EXPECT_EQ(g_estimator_allocations.load(), 0u);
  // An explicit operator new call (a new-expression may be elided by the compiler).
  g_count_here = true;
  void* probe = ::operator new(16);
  g_count_here = false;
  ::operator delete(probe);
  EXPECT_EQ(g_estimator_allocations.load(), 1u) << "the allocation hook is not counting";
}

TEST(RuntimeReplay, UbxLogWithInStreamEphemerides) {
  const std::string rel = "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.ubx.gz";
  CANYON_REQUIRE_SHARED(rel);
  ReplayDir dir("ubx");
  dir.link(rel, "receiver.ubx.gz");
  CaptureSink sink;
  OutputSink* sinks[] = {&sink};
  ReplayOptions options;
  options.runtime.mode = RunMode::kFast;
  auto result = run_replay_dir(dir.path(), options, sinks);
  ASSERT_TRUE(result.ok()) << result.error().message;
  const RuntimeSummary& s = result->runtime;
  // Without any nav file the first fixes wait for SFRBX ephemerides decoded from the stream.
  auto data = read_ubx_file(testing::shared_data(rel));
  ASSERT_TRUE(data.ok());
  EXPECT_EQ(s.epochs, data->epochs.size());
  EXPECT_GT(s.ephemerides, 10u);
  EXPECT_GT(s.fixes, s.epochs / 2);
  for (const Captured& c : sink.out) EXPECT_TRUE(c.finite);
}

}  // namespace
}  // namespace canyon::runtime
