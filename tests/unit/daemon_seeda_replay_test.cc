// Seed A in the daemon: `canyond --replay DIR --fast` with the CR-WLS rung (LiDAR NLOS aiding,
// every 10 Hz scan through the odometry) gives the same positions as the offline
// `canyon solve --mode cr-wls --lidar --imu` on a 40 s slice of the simulated canyon 1.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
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

struct PosRow {
  double tow_s, lat_deg, lon_deg, h_m;
};

std::vector<PosRow> read_pos(const fs::path& p) {
  std::vector<PosRow> rows;
  for (const std::string& l : lines_of(slurp(p))) {
    if (l.empty() || l[0] == '%') continue;
    std::istringstream in(l);
    double week;
    PosRow r{};
    in >> week >> r.tow_s >> r.lat_deg >> r.lon_deg >> r.h_m;
    rows.push_back(r);
  }
  return rows;
}

struct Fix {
  double tow_s, lat_deg, lon_deg, h_m;
  std::string step;
  bool lidar;
};

std::vector<Fix> read_fixes(const fs::path& p) {
  std::vector<Fix> fixes;
  for (const std::string& l : lines_of(slurp(p))) {
    if (l.find("\"type\":\"solution\"") == std::string::npos) continue;
    if (l.find("\"kind\":\"fix\"") == std::string::npos) continue;
    const auto s = l.find("\"step\":\"") + 8;
    fixes.push_back({number_after(l, "tow_s"), number_after(l, "lat_deg"),
                     number_after(l, "lon_deg"), number_after(l, "h_m"),
                     l.substr(s, l.find('"', s) - s),
                     l.find("\"lidar\":true") != std::string::npos});
  }
  return fixes;
}

class SeedaReplay : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("canyon_seeda_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    bin_ = CANYON_BIN_DIR;
    // From a fresh clone: the bundled MIT multi-GNSS nav file and its day (canyon1.yaml).
    const std::string nav = testing::test_data("nagoya_static/base.nav");
    const std::string cmd = bin_ + "/canyon sim --preset canyon1 --nav " + nav +
                            " --start 2024-06-24T08:10:00 --duration 40 --out " +
                            (dir_ / "sim").string() + " >/dev/null 2>&1";
    sim_ok_ = std::system(cmd.c_str()) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  static inline fs::path dir_;
  static inline std::string bin_;
  static inline bool sim_ok_ = false;
};

TEST_F(SeedaReplay, CanyondCrWlsEqualsCanyonSolve) {
  ASSERT_TRUE(sim_ok_) << "canyon sim failed";
  const fs::path sim = dir_ / "sim";
  ASSERT_TRUE(fs::exists(sim / "lidar.pcap") && fs::exists(sim / "imu.xbus"));
  const fs::path pos = dir_ / "solve.pos";
  ASSERT_EQ(std::system((bin_ + "/canyon solve --quiet --mode cr-wls --obs " +
                         (sim / "rover.obs").string() + " --nav " + (sim / "nav.rnx").string() +
                         " --lidar " + (sim / "lidar.pcap").string() + " --imu " +
                         (sim / "imu.xbus").string() + " --out " + pos.string() + " 2>/dev/null")
                            .c_str()),
            0);
  const auto offline = read_pos(pos);
  ASSERT_GE(offline.size(), 40u);

  const fs::path json = dir_ / "canyond.jsonl";
  const fs::path config = dir_ / "canyond.yaml";
  std::ofstream(config) << "estimator:\n  mode: auto\n  output_rate_hz: 0\noutputs:\n  dds:\n"
                           "    enabled: false\n  json:\n    enabled: true\n    path: "
                        << json.string() << "\n    health: false\n";
  const fs::path err = dir_ / "canyond.err";
  ASSERT_EQ(std::system((bin_ + "/canyond --config " + config.string() + " --replay " +
                         sim.string() + " --fast 2>" + err.string())
                            .c_str()),
            0)
      << slurp(err);
  const std::string log = slurp(err);
  EXPECT_NE(log.find("ladder cr-wls -> wls -> hold"), std::string::npos) << log;
  // Every 10 Hz scan went through the odometry, not one per 1 Hz epoch.
  EXPECT_NE(log.find("LiDAR: 398 scans"), std::string::npos) << log;

  const auto fixes = read_fixes(json);
  ASSERT_EQ(fixes.size(), offline.size());
  int with_lidar = 0;
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    const Fix& f = fixes[i];
    EXPECT_EQ(f.step, "cr-wls") << i;
    with_lidar += f.lidar ? 1 : 0;
    // The GNSS epoch time (RINEX, receiver clock included) and the .pos time agree to 1 ms.
    EXPECT_NEAR(f.tow_s, offline[i].tow_s, 1e-3) << i;
    // Same scans, same attitude, same order: the .pos file's precision (1e-9 deg, 0.1 mm).
    EXPECT_NEAR(f.lat_deg, offline[i].lat_deg, 1e-9 + 1e-12) << i;
    EXPECT_NEAR(f.lon_deg, offline[i].lon_deg, 1e-9 + 1e-12) << i;
    EXPECT_NEAR(f.h_m, offline[i].h_m, 1e-4 + 1e-9) << i;
  }
  // The first epoch comes before the first complete scan; every later one has a map.
  EXPECT_EQ(with_lidar, static_cast<int>(fixes.size()) - 1);

  // The aiding changes the answer: plain WLS on the same folder differs somewhere by > 5 cm, so
  // the comparison above is not WLS against WLS.
  const fs::path wls_json = dir_ / "wls.jsonl";
  const fs::path wls_config = dir_ / "wls.yaml";
  std::ofstream(wls_config) << "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n"
                               "    enabled: false\n  json:\n    enabled: true\n    path: "
                            << wls_json.string() << "\n    health: false\n";
  ASSERT_EQ(std::system((bin_ + "/canyond --config " + wls_config.string() + " --replay " +
                         sim.string() + " --fast 2>/dev/null")
                            .c_str()),
            0);
  const auto wls = read_fixes(wls_json);
  ASSERT_EQ(wls.size(), fixes.size());
  double max_diff_m = 0.0;
  for (std::size_t i = 0; i < wls.size(); ++i) {
    EXPECT_EQ(wls[i].step, "wls");
    max_diff_m = std::max(max_diff_m, std::abs(wls[i].h_m - fixes[i].h_m));
    max_diff_m = std::max(max_diff_m, std::abs(wls[i].lat_deg - fixes[i].lat_deg) * 111e3);
  }
  EXPECT_GT(max_diff_m, 0.05);
}

}  // namespace
}  // namespace canyon
