// canyond's RTK-IG rung (estimator.rtk_ig: the window on a worker thread) on a 35 s slice of the
// simulated canyon 1 (GNSS + IMU, no LiDAR): `canyond --replay --fast` equals
// `canyon solve --mode rtk-ig` epoch by epoch (to the .pos precision), and a real-time replay
// with the worker made slow on purpose publishes every epoch without a deadline miss, the
// rung publishing IMU-propagated solutions with their age and stepping down (counted) when the
// newest is too old; no allocation on the estimator thread with the rung (the window allocates on
// its worker, as Ceres does).
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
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
using testing::read_pos;
using testing::rinex_epochs;
using testing::slurp;
using testing::text_after;
namespace rt = runtime;

struct Line {
  double tow_s, lat_deg, lon_deg, h_m;
  std::string kind, step, reason;
};
std::vector<Line> solution_lines(const std::string& json) {
  std::vector<Line> out;
  for (const std::string& l : lines_of(json)) {
    if (l.find("\"type\":\"solution\"") == std::string::npos) continue;
    out.push_back({number_after(l, "tow_s"), number_after(l, "lat_deg"), number_after(l, "lon_deg"),
                   number_after(l, "h_m"), text_after(l, "kind"), text_after(l, "step"),
                   text_after(l, "why")});
  }
  return out;
}

struct ReplayResult {
  std::string json, report;
  rt::RuntimeSummary summary;
  double wall_s = 0.0;
};

class RtkIgRung : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("canyon_rtkig_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // From a fresh clone: the bundled MIT multi-GNSS nav file and its day (canyon1.yaml).
    const std::string nav = testing::test_data("nagoya_static/base.nav");
    const std::string cmd = std::string(CANYON_BIN_DIR) + "/canyon sim --preset canyon1 --nav " +
                            nav + " --start 2024-06-24T08:10:00 --duration 35 --no-lidar " +
                            "--no-fisheye --out " + (dir_ / "sim").string() + " >/dev/null 2>&1";
    sim_ok_ = std::system(cmd.c_str()) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override {
    ASSERT_TRUE(sim_ok_) << "canyon sim failed";
    ASSERT_TRUE(fs::exists(dir_ / "sim" / "base.obs") && fs::exists(dir_ / "sim" / "imu.xbus"));
  }

  static ReplayResult replay(const std::string& tag, rt::RunMode mode, double speed,
                             std::int64_t delay_ns, bool count_allocations = false) {
    ReplayResult r;
    const fs::path json = dir_ / (tag + ".jsonl");
    DaemonConfig c;
    c.estimator.mode = EstimatorMode::kAuto;
    c.estimator.rtk_ig = true;
    c.estimator.output_rate_hz = 0;
    c.outputs.dds.enabled = false;
    c.outputs.json.enabled = true;
    c.outputs.json.path = json.string();
    c.outputs.json.wall_times = false;
    c.outputs.json.health = false;
    CanyondArgs args;
    args.replay_dir = (dir_ / "sim").string();
    args.replay_mode = mode;
    args.speed = speed;
    args.debug_rtk_ig_delay_ns = delay_ns;
    if (count_allocations) {
      args.estimator_thread_hook = &estimator_hook;
      args.lidar_thread_hook = &worker_hook;
      c.estimator.output_rate_hz = 50;  // predictions between epochs on the estimator thread too
      g_estimator_allocations = 0;
      g_worker_allocations = 0;
    }
    auto created = Canyond::create(c, args);
    EXPECT_TRUE(created.ok()) << created.error().message;
    if (!created.ok()) return r;
    Canyond& d = **created;
    const std::int64_t t0 = rt::mono_now_ns();
    EXPECT_TRUE(d.start().ok());
    d.wait();
    r.wall_s = static_cast<double>(rt::mono_now_ns() - t0) * 1e-9;
    r.summary = d.runtime().summary();
    r.report = d.report();
    EXPECT_NE(d.description().find("ladder rtk-ig -> rtk -> wls -> hold"), std::string::npos)
        << d.description();
    created->reset();  // closes (flushes) the JSON file
    r.json = slurp(json);
    return r;
  }

  static inline fs::path dir_;
  static inline bool sim_ok_ = false;
};

TEST_F(RtkIgRung, FastReplayEqualsCanyonSolveRtkIg) {
  const fs::path sim = dir_ / "sim";
  const fs::path pos = dir_ / "rtkig.pos";
  const fs::path err = dir_ / "rtkig.err";
  ASSERT_EQ(
      std::system((std::string(CANYON_BIN_DIR) + "/canyon solve --mode rtk-ig --obs " +
                   (sim / "rover.obs").string() + " --base " + (sim / "base.obs").string() +
                   " --nav " + (sim / "nav.rnx").string() + " --imu " +
                   (sim / "imu.xbus").string() + " --out " + pos.string() + " 2>" + err.string())
                      .c_str()),
      0)
      << slurp(err);
  const auto offline = read_pos(pos);
  std::size_t window_offline = 0;  // float or fixed: the window's
  for (const auto& p : offline) window_offline += p.q == 1 || p.q == 2 ? 1 : 0;
  ASSERT_GE(window_offline, 30u) << slurp(err);

  const ReplayResult r = replay("fast", rt::RunMode::kFast, 1.0, 0);
  const auto lines = solution_lines(r.json);
  std::size_t on_rung = 0, k = 0;
  double max_dlat = 0.0, max_dlon = 0.0, max_dh = 0.0;
  for (const Line& l : lines) {
    if (l.kind != "fix" || l.step != "rtk-ig") continue;
    ++on_rung;
    while (k < offline.size() && offline[k].tow_s < l.tow_s - 0.5e-3) ++k;
    ASSERT_LT(k, offline.size()) << l.tow_s;
    ASSERT_NEAR(offline[k].tow_s, l.tow_s, 1e-3);
    EXPECT_TRUE(offline[k].q == 1 || offline[k].q == 2) << l.tow_s;
    max_dlat = std::max(max_dlat, std::fabs(l.lat_deg - offline[k].lat_deg));
    max_dlon = std::max(max_dlon, std::fabs(l.lon_deg - offline[k].lon_deg));
    max_dh = std::max(max_dh, std::fabs(l.h_m - offline[k].h_m));
  }
  std::printf(
      "[ rtk-ig fast ] %zu epochs from the rtk-ig rung, %zu window epochs offline; largest "
      "difference %.2e deg lat, %.2e deg lon, %.2e m height; %.1f s wall\n%s",
      on_rung, window_offline, max_dlat, max_dlon, max_dh, r.wall_s, r.report.c_str());
  // Every window epoch of canyon solve is the rung's, at the same position (the .pos has 9
  // decimals of a degree and 4 of a metre: rounding only).
  EXPECT_EQ(on_rung, window_offline);
  EXPECT_LE(max_dlat, 1e-9);
  EXPECT_LE(max_dlon, 1e-9);
  EXPECT_LE(max_dh, 1e-4);
  const rt::RtkIgWorkerHealth& g = r.summary.rtk_ig;
  EXPECT_TRUE(g.active);
  EXPECT_EQ(g.worker_epochs, g.keyframes_handed);
  EXPECT_EQ(g.epochs_own, on_rung);
  EXPECT_EQ(g.epochs_propagated, 0u);
  EXPECT_EQ(g.no_slot_epochs, 0u);
}

TEST_F(RtkIgRung, SlowWorkerInRealTimeNeverMissesADeadlineAndStepsDown) {
  // 5x real time (an epoch every 200 ms of wall time), the worker 200 ms slower per keyframe:
  // every result comes back after the next epoch, and its solutions fall further behind until
  // they are older than rtk_ig_max_age_s (2.5 s of GNSS time).
  const ReplayResult r = replay("slow", rt::RunMode::kRealtime, 5.0, 200'000'000);
  const auto lines = solution_lines(r.json);
  const int epochs = rinex_epochs(dir_ / "sim" / "rover.obs");
  std::size_t ig = 0, below = 0, nan = 0;
  for (const Line& l : lines) {
    if (!std::isfinite(l.lat_deg) || !std::isfinite(l.lon_deg) || !std::isfinite(l.h_m)) ++nan;
    if (l.kind != "fix") continue;
    if (l.step == "rtk-ig") {
      ++ig;
      EXPECT_NE(l.reason.find("s old, moved by the IMU"), std::string::npos) << l.reason;
    } else {
      ++below;
      EXPECT_EQ(l.reason.rfind("rtk-ig: ", 0), 0u) << l.step << ": " << l.reason;
    }
  }
  const rt::RtkIgWorkerHealth& g = r.summary.rtk_ig;
  std::printf(
      "[ rtk-ig slow ] %zu of %d epochs published, %zu from rtk-ig (propagated), %zu "
      "below; %llu deadline misses; %.1f s wall\n%s",
      lines.size(), epochs, ig, below, static_cast<unsigned long long>(r.summary.deadline_misses),
      r.wall_s, r.report.c_str());
  EXPECT_EQ(lines.size(), static_cast<std::size_t>(epochs));
  EXPECT_EQ(nan, 0u);
  EXPECT_EQ(r.summary.deadline_misses, 0u);
  EXPECT_GT(ig, 0u);
  EXPECT_GT(below, 0u);
  EXPECT_EQ(g.epochs_own, 0u);  // real time never waits for the epoch's own solution
  EXPECT_EQ(g.epochs_propagated, ig);
  EXPECT_GT(g.epochs_stepped_down, 0u);
  EXPECT_GT(g.late_results, 0u);
  EXPECT_GE(g.solve_p50_ms, 200.0);
  EXPECT_GT(g.lag_p50_ms, 0.0);
  EXPECT_LE(g.lag_max_ms, 2500.0);
}

TEST_F(RtkIgRung, NoAllocationOnTheEstimatorThread) {
  const ReplayResult r = replay("alloc", rt::RunMode::kFast, 1.0, 0, true);
  const rt::RtkIgWorkerHealth& g = r.summary.rtk_ig;
  ASSERT_GE(g.epochs_own, 30u);
  EXPECT_EQ(g_estimator_allocations.load(), 0u);
  // The window (Ceres, the marginalization) is not allocation-free: measured, not asserted.
  std::printf("RTK-IG worker thread: %llu allocations for %llu keyframes\n",
              static_cast<unsigned long long>(g_worker_allocations.load()),
              static_cast<unsigned long long>(g.worker_epochs));
  EXPECT_GT(g_worker_allocations.load(), 0u) << "the worker hook is not counting";
}

}  // namespace
}  // namespace canyon
