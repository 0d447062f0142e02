// A tunnel in the simulator (scenario key gnss_outages: no signal at all for 12 s of the canyon-1
// drive) through `canyond --replay --fast`: fixes up to the outage, then hold / dead reckoning
// with the reason for hold_max_s (errors inside 3 published sigma), then no solution with
// "hold expired", and fixes again when the signals return; the simulator's truth_pose.csv holds
// the vehicle's pose at every IMU sample and agrees with truth.csv.
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::slurp;
using testing::text_after;

std::vector<double> csv_numbers(const std::string& line) {
  std::vector<double> v;
  std::stringstream ss(line);
  for (std::string x; std::getline(ss, x, ',');) v.push_back(std::stod(x));
  return v;
}

// The tunnel drive (40 s of canyon 1, no GNSS from 15 s for 12 s, no LiDAR) in `dir`/sim.
// `fast`: canyon 1's streets at 10 m/s without the first stop, with the LiDAR, for `duration_s`.
bool simulate_tunnel(const fs::path& dir, double outage_start_s, double outage_s, bool fast = false,
                     double duration_s = 40.0) {
  const std::string src = std::string(CANYON_TEST_DATA) + "/../..";
  {
    std::string yaml = slurp(src + "/config/scenarios/canyon1.yaml");
    if (fast) {
      yaml = std::regex_replace(yaml, std::regex("speed_m_s: 3\\.5"), "speed_m_s: 10");
      yaml = std::regex_replace(yaml, std::regex(", stop_s: 40"), "");
    }
    std::ofstream sc(dir / "tunnel.yaml");
    sc << yaml << "\ngnss_outages:\n  - {start_s: " << outage_start_s
       << ", duration_s: " << outage_s << "}\n";
  }
  const std::string bin = CANYON_BIN_DIR;
  return std::system((bin + "/canyon sim --scenario " + (dir / "tunnel.yaml").string() + " --nav " +
                      testing::test_data("nagoya_static/base.nav") +
                      " --start 2024-06-24T08:10:00 --duration " + std::to_string(duration_s) +
                      (fast ? "" : " --no-lidar") + " --out " + (dir / "sim").string() +
                      " >/dev/null 2>&1")
                         .c_str()) == 0;
}

// `canyond --replay dir/sim --fast` with the estimator keys given (indented YAML lines) and the
// JSON lines written to dir/out.jsonl; *log gets its standard error. False if it failed.
bool replay_fast(const fs::path& dir, const std::string& estimator_keys, std::string* log) {
  std::ofstream(dir / "canyond.yaml")
      << "estimator:\n"
      << estimator_keys
      << "outputs:\n  dds:\n    enabled: false\n  json:\n    enabled: true\n    path: "
      << (dir / "out.jsonl").string() << "\n    health: false\n";
  const fs::path err = dir / "canyond.err";
  const int rc = std::system((std::string(CANYON_BIN_DIR) + "/canyond --config " +
                              (dir / "canyond.yaml").string() + " --replay " +
                              (dir / "sim").string() + " --fast 2>" + err.string())
                                 .c_str());
  *log = slurp(err);
  return rc == 0;
}

std::map<long, std::vector<double>> read_truth(const fs::path& csv) {
  std::map<long, std::vector<double>> truth;  // tow (s) -> lat, lon
  for (const std::string& l : lines_of(slurp(csv))) {
    const auto v = csv_numbers(l);
    truth[std::lround(v[1])] = {v[2], v[3]};
  }
  return truth;
}

double error_2d_m(const std::string& l, const std::vector<double>& tr) {
  const double dn = (number_after(l, "lat_deg") - tr[0]) * 111320.0;
  const double de =
      (number_after(l, "lon_deg") - tr[1]) * 111320.0 * std::cos(tr[0] * M_PI / 180.0);
  return std::hypot(dn, de);
}

TEST(GnssOutage, HoldThenNoSolutionWithReasonThenFixesAgain) {
  const fs::path dir = fs::temp_directory_path() / ("canyon_outage_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const double outage_start_s = 15.0, outage_s = 12.0, hold_max_s = 5.0;
  ASSERT_TRUE(simulate_tunnel(dir, outage_start_s, outage_s));
  const fs::path sim = dir / "sim";

  // truth_pose.csv: 100 Hz, the same positions as truth.csv at its whole seconds.
  auto truth = read_truth(sim / "truth.csv");
  int pose_rows = 0, matched = 0;
  for (const std::string& l : lines_of(slurp(sim / "truth_pose.csv"))) {
    if (l.rfind("week", 0) == 0) continue;
    const auto v = csv_numbers(l);
    ASSERT_EQ(v.size(), 12u) << l;
    EXPECT_NEAR(v[8] * v[8] + v[9] * v[9] + v[10] * v[10] + v[11] * v[11], 1.0, 1e-6) << l;
    ++pose_rows;
    const long s = std::lround(v[1]);
    if (std::fabs(v[1] - static_cast<double>(s)) < 1e-6 && truth.count(s) != 0) {
      EXPECT_NEAR(v[2], truth[s][0], 1e-9) << l;
      EXPECT_NEAR(v[3], truth[s][1], 1e-9) << l;
      ++matched;
    }
  }
  EXPECT_EQ(pose_rows, 4001);
  EXPECT_EQ(matched, 41);

  const fs::path json = dir / "out.jsonl";
  std::string log;
  ASSERT_TRUE(replay_fast(
      dir, "  mode: wls\n  output_rate_hz: 0\n  hold_max_s: " + std::to_string(hold_max_s) + "\n",
      &log))
      << log;
  double t0 = -1.0;
  int fixes_before = 0, holds = 0, none = 0, fixes_after = 0, other = 0;
  for (const std::string& l : lines_of(slurp(json))) {
    if (text_after(l, "type") != "solution") continue;
    const double tow = number_after(l, "tow_s");
    if (t0 < 0.0) t0 = tow;
    const double t = tow - t0;  // scenario time of the epoch
    const std::string kind = text_after(l, "kind");
    // Epoch tags are receiver time, the scene sees them a clock bias earlier: the epoch at the
    // outage's end is still in it.
    const bool in_outage = t > outage_start_s + 0.5 && t < outage_start_s + outage_s + 0.5;
    if (!in_outage) {
      (t < outage_start_s ? fixes_before : fixes_after) += kind == "fix" ? 1 : 0;
      other += kind == "fix" ? 0 : 1;
      continue;
    }
    if (t <= outage_start_s + hold_max_s + 0.5) {
      ++holds;
      EXPECT_EQ(kind, "hold") << l;
      EXPECT_NE(text_after(l, "why").find("no_observations"), std::string::npos) << l;
      // Inside 3 sigma of what it publishes.
      const double sd = std::hypot(number_after(l, "sd_e_m"), number_after(l, "sd_n_m"));
      EXPECT_LE(error_2d_m(l, truth.at(std::lround(tow))), 3.0 * sd) << l;
    } else {
      ++none;
      EXPECT_EQ(kind, "no_solution") << l;
      EXPECT_EQ(text_after(l, "quality"), "none") << l;
      EXPECT_NE(text_after(l, "why").find("hold expired"), std::string::npos) << l;
    }
  }
  std::printf("[ tunnel ] %d fixes before, %d holds, %d without solution, %d fixes after\n",
              fixes_before, holds, none, fixes_after);
  EXPECT_GE(fixes_before, 14);
  EXPECT_EQ(holds, 5);
  EXPECT_GE(none, 5);
  EXPECT_GE(fixes_after, 12);
  EXPECT_EQ(other, 0);
  fs::remove_all(dir);
}

// estimator.fusion: the IMU fusion rung (core/fusion) dead-reckons through the whole tunnel,
// every epoch published as dead_reckoning with the window's covariance containing the error,
// where the hold rung gives up after hold_max_s.
TEST(GnssOutage, FusionRungDeadReckonsThroughTheTunnel) {
  const fs::path dir = fs::temp_directory_path() / ("canyon_fusion_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const double outage_start_s = 15.0, outage_s = 12.0;
  ASSERT_TRUE(simulate_tunnel(dir, outage_start_s, outage_s));
  const auto truth = read_truth(dir / "sim" / "truth.csv");
  const fs::path json = dir / "out.jsonl";
  std::string log;
  ASSERT_TRUE(
      replay_fast(dir, "  mode: wls\n  fusion: true\n  output_rate_hz: 0\n  hold_max_s: 5\n", &log))
      << log;
  EXPECT_NE(log.find("ladder fusion -> wls -> hold"), std::string::npos) << log;
  double t0 = -1.0, last_dr_err = 0.0, last_dr_sd = 0.0;
  int dr = 0, fused = 0, other = 0;
  for (const std::string& l : lines_of(slurp(json))) {
    if (text_after(l, "type") != "solution") continue;
    const double tow = number_after(l, "tow_s");
    if (t0 < 0.0) t0 = tow;
    const double t = tow - t0;
    const bool in_outage = t > outage_start_s + 0.5 && t < outage_start_s + outage_s + 0.5;
    if (text_after(l, "kind") != "fix" || text_after(l, "step") != "fusion") {
      ++other;
      continue;
    }
    if (!in_outage) {
      ++fused;
      continue;
    }
    ++dr;
    EXPECT_EQ(text_after(l, "quality"), "dead_reckoning") << l;
    EXPECT_NE(text_after(l, "why").find("fusion: dead reckoning"), std::string::npos) << l;
    const double e = error_2d_m(l, truth.at(std::lround(tow)));
    const double sd = std::hypot(number_after(l, "sd_e_m"), number_after(l, "sd_n_m"));
    EXPECT_LE(e, 3.0 * sd) << l;
    last_dr_err = e;
    last_dr_sd = sd;
  }
  std::printf(
      "[ tunnel, fusion ] %d fused fixes, %d dead-reckoning epochs; after %.0f s without "
      "GNSS: 2D error %.2f m, published sigma %.2f m\n",
      fused, dr, outage_s, last_dr_err, last_dr_sd);
  EXPECT_EQ(dr, 12);
  EXPECT_GE(fused, 27);
  EXPECT_EQ(other, 0);
  fs::remove_all(dir);
}

// estimator.lio: seed A's LiDAR-inertial odometry under the CR-WLS rung (the LiDAR worker) dead-
// reckons through a 30 s tunnel at 10 m/s (about 300 m without any GNSS signal): every outage
// epoch is published by the rung as dead_reckoning; the dead reckoning's own drift (the error's
// change since the tunnel's entry, where the LIO stands on the CR-WLS fixes of a street) is at
// most 1.5 m at the exit, and the growth of the published covariance since the entry contains it
// (<= 3 sigma) at >= 99 % of the epochs. The absolute error is the CR-WLS fixes' at the entry
// plus that drift; their covariance is optimistic in the street (issue "Integrity").
TEST(GnssOutage, LioRungDeadReckonsThirtySecondsAtTenMetresPerSecond) {
  const fs::path dir = fs::temp_directory_path() / ("canyon_lio_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const double outage_start_s = 12.0, outage_s = 30.0;
  ASSERT_TRUE(simulate_tunnel(dir, outage_start_s, outage_s, /*fast=*/true, 46.0));
  const auto truth = read_truth(dir / "sim" / "truth.csv");
  const fs::path json = dir / "out.jsonl";
  std::string log;
  ASSERT_TRUE(
      replay_fast(dir, "  mode: cr_wls\n  lio: true\n  output_rate_hz: 0\n  hold_max_s: 5\n", &log))
      << log;
  EXPECT_NE(log.find("ladder lio -> wls -> hold"), std::string::npos) << log;
  // East, north error (m) of a JSON solution line against the truth.
  auto error_en = [](const std::string& l, const std::vector<double>& tr) {
    return std::array<double, 2>{
        (number_after(l, "lon_deg") - tr[1]) * 111320.0 * std::cos(tr[0] * M_PI / 180.0),
        (number_after(l, "lat_deg") - tr[0]) * 111320.0};
  };
  double t0 = -1.0, drift_m = 0.0, last_err = 0.0, last_sd = 0.0, travelled_m = 0.0;
  double entry_err = 0.0, entry_sd = 0.0;
  int dr = 0, on_fixes = 0, other = 0, inside = 0;
  std::array<double, 2> e0{};
  double var0 = 0.0;
  std::vector<double> tr0;
  for (const std::string& l : lines_of(slurp(json))) {
    if (text_after(l, "type") != "solution") continue;
    const double tow = number_after(l, "tow_s");
    if (t0 < 0.0) t0 = tow;
    const double t = tow - t0;
    const bool in_outage = t > outage_start_s + 0.5 && t < outage_start_s + outage_s + 0.5;
    if (text_after(l, "kind") != "fix" || text_after(l, "step") != "lio") {
      ++other;
      continue;
    }
    if (!in_outage) {
      ++on_fixes;
      continue;
    }
    ++dr;
    EXPECT_EQ(text_after(l, "quality"), "dead_reckoning") << l;
    EXPECT_NE(text_after(l, "why").find("lio: dead reckoning"), std::string::npos) << l;
    const auto& tr = truth.at(std::lround(tow));
    const auto e = error_en(l, tr);
    const double var =
        std::pow(number_after(l, "sd_e_m"), 2) + std::pow(number_after(l, "sd_n_m"), 2);
    if (tr0.empty()) {
      tr0 = tr;
      e0 = e;
      var0 = var;
      entry_err = std::hypot(e[0], e[1]);
      entry_sd = std::sqrt(var);
    }
    travelled_m = std::hypot((tr[0] - tr0[0]) * 111320.0,
                             (tr[1] - tr0[1]) * 111320.0 * std::cos(tr[0] * M_PI / 180.0));
    drift_m = std::hypot(e[0] - e0[0], e[1] - e0[1]);
    inside += drift_m <= 3.0 * std::sqrt(std::max(0.0, var - var0)) + 1e-6 ? 1 : 0;
    last_err = std::hypot(e[0], e[1]);
    last_sd = std::sqrt(var);
  }
  std::printf(
      "[ tunnel, lio ] %d epochs on fixes, %d dead-reckoning epochs over %.0f m; dead-reckoning "
      "drift at the exit %.2f m (%d of %d epochs within 3 sigma of the covariance's growth); "
      "error at the entry %.2f m (sigma %.2f m), at the exit %.2f m (sigma %.2f m)\n",
      on_fixes, dr, travelled_m, drift_m, inside, dr, entry_err, entry_sd, last_err, last_sd);
  EXPECT_EQ(dr, 30);
  EXPECT_GT(travelled_m, 250.0) << "the tunnel was not driven at speed";
  EXPECT_LE(drift_m, 1.5);
  EXPECT_GE(inside, dr * 99 / 100);
  EXPECT_GE(on_fixes, 14);
  EXPECT_EQ(other, 0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
