// Latency statistics: the histogram's percentiles against the nearest-rank percentile of the
// sorted samples; and canyond in a real-time replay of a short simulated drive at L = 200 ms and
// L = 0, whose Health p50/p99 (per report period) and end-of-run summary (the whole run) are
// compared with the percentiles computed here from each output's own receive and publication
// stamps (JSON lines `rx_ns`, `publish_ns`).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include "daemon/runtime/estimator.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using runtime::LatencyHistogram;
using testing::lines_of;
using testing::number_after;
using testing::slurp;
using testing::text_after;

// An integer field of a JSON line, exactly (stamps in ns exceed a double's 53 bits).
std::int64_t int_after(const std::string& line, const std::string& key) {
  const auto p = line.find("\"" + key + "\":");
  EXPECT_NE(p, std::string::npos) << key << " in " << line;
  if (p == std::string::npos) return 0;
  return std::strtoll(line.c_str() + p + key.size() + 3, nullptr, 10);
}

// The ceil(p/100 n)-th smallest (nearest rank), by sorting.
double nearest_rank(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return v[std::max<std::size_t>(rank, 1) - 1];
}

TEST(LatencyHistogram, PercentilesWithinOneBinOfTheSortedSamples) {
  std::mt19937_64 rng(21);
  // The case: L = 200 ms, 1-15 ms of processing and delivery on top.
  LatencyHistogram h(runtime::latency_range_ns(200'000'000, 50'000'000));
  std::uniform_int_distribution<std::int64_t> ns(200'500'000, 215'000'000);
  std::vector<double> ms;
  for (int i = 0; i < 997; ++i) {
    const std::int64_t x = ns(rng);
    h.add(x);
    ms.push_back(static_cast<double>(x) * 1e-6);
  }
  EXPECT_EQ(h.count(), 997u);
  EXPECT_EQ(h.overflow(), 0u);
  for (double p : {1.0, 10.0, 50.0, 90.0, 99.0, 100.0}) {
    const double exact = nearest_rank(ms, p);
    // Never better than it was, and within the 10 us bin.
    EXPECT_GE(h.percentile_ms(p), exact - 1e-9) << p;
    EXPECT_LE(h.percentile_ms(p), exact + 0.01) << p;
  }
  EXPECT_DOUBLE_EQ(h.max_ms(), *std::max_element(ms.begin(), ms.end()));
}

TEST(LatencyHistogram, ResetStartsAPeriodAndOverflowReadsAsTheMaximum) {
  LatencyHistogram h(100'000'000);  // 100 ms
  for (int i = 0; i < 50; ++i) h.add(90'000'000 + i * 10'000);
  h.reset();
  EXPECT_EQ(h.count(), 0u);
  EXPECT_EQ(h.percentile_ms(50), 0.0);
  // After the reset only the new samples count: 3.001, 3.002, 3.003 ms.
  for (std::int64_t x : {3'001'000, 3'002'000, 3'003'000}) h.add(x);
  EXPECT_EQ(h.count(), 3u);
  // One bin holds them all: the percentile is clamped to the samples' span.
  EXPECT_NEAR(h.percentile_ms(50), 3.003, 1e-9);
  EXPECT_NEAR(h.percentile_ms(1), 3.003, 1e-9);
  // Past the range: counted as overflow, a percentile there is the largest sample.
  h.add(150'000'000);
  h.add(170'000'000);
  EXPECT_EQ(h.overflow(), 2u);
  EXPECT_NEAR(h.percentile_ms(99), 170.0, 1e-9);
  // Rank 3 of 5 is 3.003 ms; with samples past its bin now, it reads as the bin's upper edge.
  EXPECT_GE(h.percentile_ms(50), 3.003 - 1e-9);
  EXPECT_LE(h.percentile_ms(50), 3.003 + 0.01);
}

TEST(LatencyHistogram, RangeCoversTheConfiguredLatencyAndBudget) {
  for (std::int64_t l_ms : {0, 100, 200, 1000, 5000}) {
    const std::int64_t l = l_ms * 1'000'000, budget = 50'000'000;
    LatencyHistogram h(runtime::latency_range_ns(l, budget));
    EXPECT_GE(h.range_ns(), 2 * (l + budget)) << l_ms;
    h.add(l + 2 * budget);  // a deadline missed by a whole budget
    EXPECT_EQ(h.overflow(), 0u) << l_ms;
  }
}

// The drive: 20 s of canyon 1 without the LiDAR (WLS), once for both runs.
class LatencyStats : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("canyon_latency_stats_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const std::string bin = CANYON_BIN_DIR;
    sim_ok_ = std::system((bin + "/canyon sim --preset canyon1 --no-lidar --nav " +
                           testing::test_data("nagoya_static/base.nav") +
                           " --start 2024-06-24T08:10:00 --duration 20 --out " +
                           (dir_ / "sim").string() + " >/dev/null 2>&1")
                              .c_str()) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  void check(int latency_ms) {
    ASSERT_TRUE(sim_ok_) << "canyon sim failed";
    const std::string bin = CANYON_BIN_DIR;
    const std::string name = "L" + std::to_string(latency_ms);
    const fs::path json = dir_ / (name + ".jsonl");
    const fs::path config = dir_ / (name + ".yaml");
    // Health every 4 s: periods of about four epochs; no predictions (only epochs are samples).
    std::ofstream(config) << "estimator:\n  mode: wls\n  latency_ms: " << latency_ms
                          << "\n  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: false\n"
                             "    health_rate_hz: 0.25\n  json:\n    enabled: true\n    path: "
                          << json.string() << "\n    wall_times: true\n    health: true\n";
    const fs::path err = dir_ / (name + ".err");
    // Real time (--realtime, at the recorded pace): the latency is wall time.
    ASSERT_EQ(std::system((bin + "/canyond --config " + config.string() + " --replay " +
                           (dir_ / "sim").string() + " --realtime 2>" + err.string())
                              .c_str()),
              0)
        << slurp(err);

    // The samples: every epoch's output (fix, hold, no solution; not an outage report) in the
    // order the estimator published it; Health closes each period.
    std::vector<double> period, run;
    int periods = 0, samples_compared = 0;
    for (const std::string& l : lines_of(slurp(json))) {
      const std::string type = text_after(l, "type");
      if (type == "solution") {
        if (text_after(l, "kind") == "predicted" || text_after(l, "reason") == "gnss_outage") {
          continue;
        }
        const std::int64_t rx = int_after(l, "rx_ns");
        const std::int64_t due = int_after(l, "due_ns");
        const std::int64_t pub = int_after(l, "publish_ns");
        // The configured L is the one in effect (the schedule, not a measurement).
        EXPECT_EQ(due - rx, static_cast<std::int64_t>(latency_ms) * 1'000'000) << l;
        const double ms = static_cast<double>(pub - rx) * 1e-6;
        period.push_back(ms);
        run.push_back(ms);
      } else if (type == "health") {
        EXPECT_EQ(static_cast<std::size_t>(int_after(l, "latency_samples")), period.size()) << l;
        if (!period.empty()) {
          EXPECT_NEAR(number_after(l, "latency_p50_ms"), nearest_rank(period, 50), 0.1) << l;
          EXPECT_NEAR(number_after(l, "latency_p99_ms"), nearest_rank(period, 99), 0.1) << l;
          ++periods;
          samples_compared += static_cast<int>(period.size());
        } else {
          EXPECT_EQ(number_after(l, "latency_p50_ms"), 0.0) << l;
        }
        period.clear();
      }
    }
    EXPECT_TRUE(period.empty()) << "outputs after the last Health";
    EXPECT_GE(periods, 3) << name;
    EXPECT_GE(samples_compared, 15) << name;
    ASSERT_EQ(static_cast<std::size_t>(samples_compared), run.size());

    // The end summary: the whole run.
    const std::string log = slurp(err);
    std::smatch m;
    ASSERT_TRUE(std::regex_search(log, m,
                                  std::regex("over the run: estimator processing .*; epoch receive "
                                             "-> publication p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, "
                                             "max ([0-9.]+) ms \\(([0-9]+) epochs\\)")))
        << log;
    EXPECT_EQ(std::stoul(m[4].str()), run.size());
    EXPECT_NEAR(std::stod(m[1].str()), nearest_rank(run, 50), 0.1) << log;
    EXPECT_NEAR(std::stod(m[2].str()), nearest_rank(run, 99), 0.1) << log;
    EXPECT_NEAR(std::stod(m[3].str()), *std::max_element(run.begin(), run.end()), 0.001) << log;
  }

  static inline fs::path dir_;
  static inline bool sim_ok_ = false;
};

TEST_F(LatencyStats, HealthAndSummaryAtTheShippedLatency) { check(200); }
TEST_F(LatencyStats, HealthAndSummaryAtZeroLatency) { check(0); }

}  // namespace
}  // namespace canyon
