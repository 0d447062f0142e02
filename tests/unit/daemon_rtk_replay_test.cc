// RTK in the daemon: the Nagoya rover/base pair as a replay folder through
// `canyond --replay DIR --fast` (ladder rtk -> wls -> hold): every epoch rtk_fixed at millimetres
// against the surveyed rover position, and the same positions as the offline
// `canyon solve --mode rtk` on the same files, and byte-identical JSON lines from
// `canyon solve --mode auto` (the same ladder offline). And the ladder's step-down with its reason
// when the base stops: the same folder with the base file cut after 60 s.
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

#include "core/geo/geodesy.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::slurp;
using testing::text_after;

struct Row {
  double tow_s = 0, lat_deg = 0, lon_deg = 0, h_m = 0;
  std::string quality, step, why;
};

std::vector<Row> read_solutions(const fs::path& p) {
  std::vector<Row> rows;
  for (const std::string& l : lines_of(slurp(p))) {
    if (l.find("\"type\":\"solution\"") == std::string::npos) continue;
    Row r;
    r.tow_s = number_after(l, "tow_s");
    r.lat_deg = number_after(l, "lat_deg");
    r.lon_deg = number_after(l, "lon_deg");
    r.h_m = number_after(l, "h_m");
    r.quality = text_after(l, "quality");
    r.step = text_after(l, "step");
    r.why = text_after(l, "why");
    rows.push_back(r);
  }
  return rows;
}

Eigen::Vector3d read_llh(const std::string& path, double* lat, double* lon, double* h) {
  std::ifstream f(path);
  f >> *lat >> *lon >> *h;
  EXPECT_TRUE(static_cast<bool>(f)) << path;
  return geo::llh_to_ecef(Eigen::Vector3d(*lat * M_PI / 180.0, *lon * M_PI / 180.0, *h));
}

class RtkReplay : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("canyon_rtk_replay_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "replay");
    bin_ = CANYON_BIN_DIR;
  }
  void TearDown() override { fs::remove_all(dir_); }

  // canyond over `replay` with the base position of the data set; returns its stderr.
  std::string run_canyond(const fs::path& replay, const fs::path& json, const std::string& extra) {
    const fs::path config = dir_ / "canyond.yaml";
    char base[160];
    std::snprintf(base, sizeof(base),
                  "  base_lat_deg: %.9f\n  base_lon_deg: %.9f\n  base_height_m: %.4f\n", base_lat_,
                  base_lon_, base_h_);
    std::ofstream(config) << "estimator:\n  mode: rtk\n  output_rate_hz: 0\n"
                          << base << extra
                          << "outputs:\n  dds:\n    enabled: false\n  json:\n    enabled: true\n"
                             "    path: "
                          << json.string()
                          << "\n    health: false\n  nmea:\n    enabled: true\n    target: file:"
                          << (dir_ / "canyond.nmea").string() << "\n";
    const fs::path err = dir_ / "canyond.err";
    const int rc = std::system((bin_ + "/canyond --config " + config.string() + " --replay " +
                                replay.string() + " --fast 2>" + err.string())
                                   .c_str());
    EXPECT_EQ(rc, 0) << slurp(err);
    return slurp(err);
  }

  static inline fs::path dir_;
  std::string bin_;
  double base_lat_ = 0, base_lon_ = 0, base_h_ = 0;
};

TEST_F(RtkReplay, NagoyaAllFixedAndEqualToCanyonSolve) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/base.obs.gz");
  const std::string data = testing::shared_data("matrtklib_static_nagoya_rtk/");
  read_llh(data + "base_position.txt", &base_lat_, &base_lon_, &base_h_);
  double lat, lon, h;
  const Eigen::Vector3d truth = read_llh(data + "rover_position.txt", &lat, &lon, &h);
  for (const char* f : {"rover.obs.gz", "base.obs.gz", "base.nav"})
    fs::create_symlink(data + f, dir_ / "replay" / f);

  const fs::path json = dir_ / "canyond.jsonl";
  const std::string log = run_canyond(dir_ / "replay", json, "");
  EXPECT_NE(log.find("ladder rtk -> wls -> hold"), std::string::npos) << log;
  const std::vector<Row> live = read_solutions(json);

  char base_pos[96];
  std::snprintf(base_pos, sizeof(base_pos), "%.9f,%.9f,%.4f", base_lat_, base_lon_, base_h_);
  const fs::path pos = dir_ / "solve.pos";
  ASSERT_EQ(
      std::system((bin_ + "/canyon solve --quiet --mode rtk --obs " + data +
                   "rover.obs.gz --base " + data + "base.obs.gz --nav " + data +
                   "base.nav --base-pos " + base_pos + " --out " + pos.string() + " 2>/dev/null")
                      .c_str()),
      0);
  const std::vector<testing::PosRow> offline = testing::read_pos(pos);
  ASSERT_EQ(offline.size(), 301u);
  // The same ladder offline (`canyon solve --mode auto`): the same JSON lines, byte for byte.
  const fs::path auto_json = dir_ / "auto.jsonl";
  ASSERT_EQ(
      std::system((bin_ + "/canyon solve --quiet --mode auto --canyond-config " +
                   (dir_ / "canyond.yaml").string() + " --obs " + data + "rover.obs.gz --base " +
                   data + "base.obs.gz --nav " + data + "base.nav --out " +
                   (dir_ / "auto.pos").string() + " --json " + auto_json.string() + " 2>/dev/null")
                      .c_str()),
      0);
  EXPECT_TRUE(slurp(json) == slurp(auto_json)) << "canyond and canyon solve --mode auto differ";
  ASSERT_EQ(live.size(), 301u);
  int fixed = 0;
  double sum_2d = 0.0;
  for (std::size_t i = 0; i < live.size(); ++i) {
    const Row& r = live[i];
    fixed += r.quality == "rtk_fixed" ? 1 : 0;
    EXPECT_EQ(r.step, "rtk") << i;
    EXPECT_EQ(offline[i].q, 1) << i;
    // The same epochs, the same stage: the .pos file's precision (1e-9 deg, 0.1 mm).
    EXPECT_NEAR(r.tow_s, offline[i].tow_s, 1e-3) << i;
    EXPECT_NEAR(r.lat_deg, offline[i].lat_deg, 1e-9 + 1e-12) << i;
    EXPECT_NEAR(r.lon_deg, offline[i].lon_deg, 1e-9 + 1e-12) << i;
    EXPECT_NEAR(r.h_m, offline[i].h_m, 1e-4 + 1e-9) << i;
    const Eigen::Vector3d ecef = geo::llh_to_ecef(
        Eigen::Vector3d(r.lat_deg * M_PI / 180.0, r.lon_deg * M_PI / 180.0, r.h_m));
    const Eigen::Vector3d enu = geo::ecef_to_enu(ecef, truth);
    sum_2d += std::hypot(enu.x(), enu.y());
  }
  const double mean_2d = sum_2d / static_cast<double>(live.size());
  std::printf("[ nagoya canyond ] %d/%zu rtk_fixed, 2D mean %.4f m\n", fixed, live.size(), mean_2d);
  EXPECT_EQ(fixed, 301);
  EXPECT_LE(mean_2d, 0.005);

  // The NMEA a gpsd reads: GGA quality 4 (RTK fixed) and GST with the fix's millimetre sigmas,
  // split here field by field (not canyon's own NMEA parser).
  int gga_fixed = 0, gst_mm = 0;
  for (const std::string& l : lines_of(slurp(dir_ / "canyond.nmea"))) {
    std::vector<std::string> f;
    std::stringstream ss(l.substr(0, l.find('*')));
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    if (f.size() >= 7 && f[0].ends_with("GGA")) gga_fixed += f[6] == "4" ? 1 : 0;
    if (f.size() >= 8 && f[0].ends_with("GST") && !f[6].empty() && !f[7].empty()) {
      gst_mm += std::stod(f[6]) < 0.02 && std::stod(f[7]) < 0.02 ? 1 : 0;
    }
  }
  EXPECT_EQ(gga_fixed, 301);
  EXPECT_EQ(gst_mm, 301);
}

TEST_F(RtkReplay, BaseLostStepsDownWithReasonAndClimbsBack) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/base.obs.gz");
  const std::string data = testing::shared_data("matrtklib_static_nagoya_rtk/");
  read_llh(data + "base_position.txt", &base_lat_, &base_lon_, &base_h_);
  for (const char* f : {"rover.obs.gz", "base.nav"})
    fs::create_symlink(data + f, dir_ / "replay" / f);
  // The base file without its epochs from 60 s to 120 s after the first (a 60 s outage).
  const std::string text = [&] {
    const std::string cmd = "gzip -dc " + data + "base.obs.gz > " + (dir_ / "base.full").string();
    EXPECT_EQ(std::system(cmd.c_str()), 0);
    return slurp(dir_ / "base.full");
  }();
  std::ofstream out(dir_ / "replay" / "base.obs");
  bool header = true;
  double first_s = -1.0;
  bool skip = false;
  for (const std::string& l : lines_of(text)) {
    if (header) {
      out << l << "\n";
      header = l.find("END OF HEADER") == std::string::npos;
      continue;
    }
    if (!l.empty() && l[0] == '>') {
      std::istringstream in(l.substr(1));
      int y, mo, d, hh, mm;
      double ss;
      in >> y >> mo >> d >> hh >> mm >> ss;
      const double s = hh * 3600.0 + mm * 60.0 + ss;
      if (first_s < 0.0) first_s = s;
      skip = s - first_s >= 60.0 && s - first_s < 120.0;
    }
    if (!skip) out << l << "\n";
  }
  out.close();
  ASSERT_GE(first_s, 0.0) << "no RINEX 3 epoch line in the base file";

  const fs::path json = dir_ / "lost.jsonl";
  run_canyond(dir_ / "replay", json, "  rtk_max_base_age_s: 5\n");
  const std::vector<Row> live = read_solutions(json);
  ASSERT_EQ(live.size(), 301u);
  int down = 0, fixed_after = 0;
  std::string reason;
  for (std::size_t i = 0; i < live.size(); ++i) {
    const Row& r = live[i];
    const double t = r.tow_s - live.front().tow_s;
    if (t < 58.0) {
      EXPECT_EQ(r.quality, "rtk_fixed") << i;
    } else if (t > 66.0 && t < 119.0) {
      // Within the age limit (5 s) after the last base epoch the rung steps down to WLS.
      EXPECT_EQ(r.step, "wls") << i;
      EXPECT_EQ(r.quality, "single") << i;
      EXPECT_NE(r.why.find("rtk: base: no data"), std::string::npos) << i << " " << r.why;
      if (reason.empty()) reason = r.why;
      ++down;
    } else if (t > 130.0) {
      fixed_after += r.quality == "rtk_fixed" ? 1 : 0;
    }
  }
  std::printf("[ base lost ] %d epochs stepped down (\"%s\"), %d fixed after the base returned\n",
              down, reason.c_str(), fixed_after);
  EXPECT_GE(down, 50);
  // Back on the top rung: fixed again (the float filter kept running on the rover's code).
  EXPECT_GE(fixed_after, 160);
}

}  // namespace
}  // namespace canyon
