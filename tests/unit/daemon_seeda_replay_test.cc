// Seed A in the daemon: `canyond --replay DIR --fast` with the CR-WLS rung (LiDAR NLOS aiding,
// every 10 Hz scan through the odometry) gives the same positions as the offline
// `canyon solve --mode cr-wls --lidar --imu` on a 40 s slice of the simulated canyon 1.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "daemon/runtime/time_base.h"
#include "drivers/io/pcap_source.h"
#include "live_daemon.h"
#include "test_data.h"
#include "text_util.h"
#include "tools/sim/pcap_writer.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::read_pos;
using testing::slurp;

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

  // canyond --replay SIM --fast with estimator.mode auto (+ `estimator_keys`), DDS on loopback in
  // `domain` with satellite status (waiting for readers) and JSON lines to `json`, while the
  // independent subscriber (C, its own idlc types) writes its samples to `sub_out`; canyond's
  // stderr goes to `err`.
  static void replay_with_subscriber(const fs::path& sim, const std::string& estimator_keys,
                                     int domain, const fs::path& config, const fs::path& json,
                                     const fs::path& sub_out, const fs::path& err) {
    const std::string src = CANYON_TEST_DATA;
    setenv("CYCLONEDDS_URI",
           ("file://" + (fs::path(src) / ".." / ".." / "config" / "cyclonedds-loopback.xml")
                            .lexically_normal()
                            .string())
               .c_str(),
           1);
    std::ofstream(config) << "estimator:\n  mode: auto\n"
                          << estimator_keys
                          << "  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: true\n"
                             "    domain_id: "
                          << domain
                          << "\n    satellite_status: true\n    wait_for_readers_s: 20\n"
                             "  json:\n    enabled: true\n    path: "
                          << json.string() << "\n    health: false\n";
    testing::Daemon subscriber;
    ASSERT_TRUE(subscriber.start({bin_ + "/dds_sat_subscriber", std::to_string(domain), "0", "3"},
                                 sub_out));
    ASSERT_EQ(std::system((bin_ + "/canyond --config " + config.string() + " --replay " +
                           sim.string() + " --fast 2>" + err.string())
                              .c_str()),
              0)
        << slurp(err);
    EXPECT_TRUE(subscriber.wait_exit(30.0)) << "the subscriber did not finish";
    subscriber.stop(2.0);
  }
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
  std::ofstream(config) << "estimator:\n  mode: cr_wls\n  output_rate_hz: 0\noutputs:\n  dds:\n"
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

// estimator.lio: seed A's LIO on the LiDAR worker, fed back by the CR-WLS fixes (claims 1 and 4).
// canyond --replay --fast publishes the LIO's positions, and they are the offline
// `canyon solve --mode cr-wls --lio`'s (the same LioAidedStage; the worker gives the LIO the IMU
// and the fixes in the order the offline solve does). The LIO changes the answer: CR-WLS alone
// differs from it by more than 5 cm somewhere.
TEST_F(SeedaReplay, CanyondLioEqualsCanyonSolveLio) {
  ASSERT_TRUE(sim_ok_) << "canyon sim failed";
  const fs::path sim = dir_ / "sim";
  const std::string files = " --obs " + (sim / "rover.obs").string() + " --nav " +
                            (sim / "nav.rnx").string() + " --lidar " +
                            (sim / "lidar.pcap").string() + " --imu " + (sim / "imu.xbus").string();
  const fs::path pos = dir_ / "lio.pos";
  const fs::path solve_err = dir_ / "lio-solve.err";
  ASSERT_EQ(std::system((bin_ + "/canyon solve --mode cr-wls --lio" + files + " --out " +
                         pos.string() + " 2>" + solve_err.string())
                            .c_str()),
            0)
      << slurp(solve_err);
  const auto offline = read_pos(pos);
  ASSERT_GE(offline.size(), 40u);
  const fs::path crwls_pos = dir_ / "lio-crwls.pos";
  ASSERT_EQ(std::system((bin_ + "/canyon solve --quiet --mode cr-wls" + files + " --out " +
                         crwls_pos.string() + " 2>/dev/null")
                            .c_str()),
            0);
  const auto crwls = read_pos(crwls_pos);
  ASSERT_EQ(crwls.size(), offline.size());

  const fs::path json = dir_ / "lio.jsonl";
  const fs::path config = dir_ / "lio.yaml";
  std::ofstream(config) << "estimator:\n  mode: cr_wls\n  lio: true\n  output_rate_hz: 0\n"
                           "outputs:\n  dds:\n    enabled: false\n  json:\n    enabled: true\n"
                           "    path: "
                        << json.string() << "\n    health: false\n";
  const fs::path err = dir_ / "lio.err";
  ASSERT_EQ(std::system((bin_ + "/canyond --config " + config.string() + " --replay " +
                         sim.string() + " --fast 2>" + err.string())
                            .c_str()),
            0)
      << slurp(err);
  const std::string log = slurp(err);
  EXPECT_NE(log.find("ladder lio -> wls -> hold"), std::string::npos) << log;
  EXPECT_NE(log.find("LIO: 398 scans"), std::string::npos) << log;
  EXPECT_NE(log.find("0 IMU samples and 0 fixes dropped"), std::string::npos) << log;
  // "N epochs on fixes, M dead reckoning": the same in the offline solve's summary.
  auto counts = [](const std::string& text, const std::string& after) {
    const auto b = text.find(after);
    if (b == std::string::npos) return std::string();
    const auto e = text.find("dead reckoning", b);
    return text.substr(b + after.size(), e - b - after.size());
  };
  const std::string solve_log = slurp(solve_err);
  const std::string lio_counts = counts(solve_log, "canyon solve: lio: ");
  EXPECT_FALSE(lio_counts.empty()) << solve_log;
  EXPECT_EQ(counts(log, "LIO: 398 scans, "), lio_counts) << log << solve_log;
  EXPECT_GT(std::atoi(lio_counts.c_str()), 30) << solve_log;

  const auto fixes = read_fixes(json);
  ASSERT_EQ(fixes.size(), offline.size());
  double max_diff_m = 0.0;
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    const Fix& f = fixes[i];
    EXPECT_EQ(f.step, "lio") << i;
    EXPECT_NEAR(f.tow_s, offline[i].tow_s, 1e-3) << i;
    EXPECT_NEAR(f.lat_deg, offline[i].lat_deg, 1e-9 + 1e-12) << i;
    EXPECT_NEAR(f.lon_deg, offline[i].lon_deg, 1e-9 + 1e-12) << i;
    EXPECT_NEAR(f.h_m, offline[i].h_m, 1e-4 + 1e-9) << i;
    max_diff_m = std::max(max_diff_m, std::abs(crwls[i].h_m - f.h_m));
    max_diff_m = std::max(max_diff_m, std::abs(crwls[i].lat_deg - f.lat_deg) * 111e3);
  }
  std::printf("[ lio ] %zu epochs equal to canyon solve --lio; CR-WLS differs by up to %.2f m\n",
              fixes.size(), max_diff_m);
  EXPECT_GT(max_diff_m, 0.05);
}

// estimator.rtk_lio: seed A's first embodiment as the RTK rung. The LIO runs on the LiDAR
// worker, which also measures the landmarks of its map after each scan; the rung (RTK-NE, the
// landmarks in the float, the feedback to the LIO over the fix queue, the LIO's dead reckoning)
// runs on the estimator thread. canyond --replay --fast publishes the offline
// `canyon solve --mode rtk-lio --rtk-lio-classes window` positions on every rtk-lio epoch within
// 3 cm (see below why not to the bit), with the same landmark epochs and feedback counts;
// landmark rows were used and the LIO was fed back.
TEST_F(SeedaReplay, CanyondRtkLioEqualsCanyonSolveRtkLio) {
  ASSERT_TRUE(sim_ok_) << "canyon sim failed";
  const fs::path sim = dir_ / "sim";
  ASSERT_TRUE(fs::exists(sim / "base.obs"));
  const std::string files = " --obs " + (sim / "rover.obs").string() + " --base " +
                            (sim / "base.obs").string() + " --nav " + (sim / "nav.rnx").string() +
                            " --lidar " + (sim / "lidar.pcap").string() + " --imu " +
                            (sim / "imu.xbus").string();
  const fs::path pos = dir_ / "rtklio.pos";
  const fs::path solve_err = dir_ / "rtklio-solve.err";
  ASSERT_EQ(std::system((bin_ + "/canyon solve --mode rtk-lio --rtk-lio-classes window" + files +
                         " --out " + pos.string() + " 2>" + solve_err.string())
                            .c_str()),
            0)
      << slurp(solve_err);
  const auto offline = read_pos(pos);
  ASSERT_GE(offline.size(), 40u);

  const fs::path json = dir_ / "rtklio.jsonl";
  const fs::path config = dir_ / "rtklio.yaml";
  // DDS on loopback with the independent subscriber (C, its own idlc types), as for RTK-NE.
  const fs::path sub_out = dir_ / "rtklio-subscriber.txt";
  const fs::path err = dir_ / "rtklio.err";
  ASSERT_NO_FATAL_FAILURE(replay_with_subscriber(
      sim, "  rtk_lio: true\n", 200 + static_cast<int>(getpid() % 30), config, json, sub_out, err));
  const std::string log = slurp(err);
  const std::string solve_log = slurp(solve_err);
  EXPECT_NE(log.find("ladder rtk-lio -> cr-wls -> wls -> hold"), std::string::npos) << log;
  EXPECT_NE(log.find("0 IMU samples and 0 fixes dropped"), std::string::npos) << log;
  // The same counts as the offline loop's: landmark epochs and rows, what was fed back.
  auto between = [](const std::string& text, const std::string& from, const std::string& to) {
    const auto b = text.find(from);
    if (b == std::string::npos) return std::string();
    const auto e = text.find(to, b);
    return e == std::string::npos ? std::string() : text.substr(b, e - b);
  };
  const std::string landmarks = between(solve_log, "rtk-lio: ", " rows used");
  ASSERT_FALSE(landmarks.empty()) << solve_log;
  const std::string rows = landmarks.substr(landmarks.find('(') + 1);
  const std::string epochs_with = landmarks.substr(9, landmarks.find('(') - 9);
  EXPECT_NE(log.find(epochs_with), std::string::npos) << log << solve_log;
  const std::string live = between(log, epochs_with + "(", " rows used");
  ASSERT_FALSE(live.empty()) << log;
  const int rows_offline = std::atoi(rows.c_str());
  const int rows_live = std::atoi(live.substr(live.find('(') + 1).c_str());
  EXPECT_GT(rows_offline, 0) << solve_log;
  // The first epoch has no LiDAR map yet: its snapshot fix (the one feedback that places the
  // LIO, and the covariance of each float fed back) is RTK-NE's WLS in canyond and the seed-A
  // solver's in `canyon solve`, so the loops differ by millimetres and a few gated rows.
  EXPECT_NEAR(rows_live, rows_offline, 0.02 * rows_offline) << log << solve_log;
  const std::string fed = between(solve_log, "fed back ", "dead reckoning");
  ASSERT_FALSE(fed.empty()) << solve_log;
  EXPECT_NE(log.find(fed), std::string::npos) << log << solve_log;
  EXPECT_EQ(fed.find("fed back 0 fixed, 0 float"), std::string::npos) << solve_log;

  const auto fixes = read_fixes(json);
  std::size_t k = 0, on_rung = 0;
  double max_h_m = 0.0, max_v_m = 0.0;
  for (const Fix& f : fixes) {
    if (f.step != "rtk-lio") continue;
    ++on_rung;
    while (k < offline.size() && offline[k].tow_s < f.tow_s - 0.5e-3) ++k;
    ASSERT_LT(k, offline.size()) << f.tow_s;
    EXPECT_NEAR(f.tow_s, offline[k].tow_s, 1e-3);
    const double dn = (f.lat_deg - offline[k].lat_deg) * 111.32e3;
    const double de =
        (f.lon_deg - offline[k].lon_deg) * 111.32e3 * std::cos(f.lat_deg * M_PI / 180.0);
    max_h_m = std::max(max_h_m, std::hypot(dn, de));
    max_v_m = std::max(max_v_m, std::fabs(f.h_m - offline[k].h_m));
  }
  std::printf(
      "[ rtk-lio ] %zu of %zu published fixes from the rtk-lio rung; against canyon solve "
      "--mode rtk-lio --rtk-lio-classes window: up to %.4f m horizontal, %.4f m vertical; "
      "%d rows used (%d offline)\n",
      on_rung, fixes.size(), max_h_m, max_v_m, rows_live, rows_offline);
  // Measured: 7.6 mm horizontal, 12.8 mm vertical.
  EXPECT_LT(max_h_m, 0.03);
  EXPECT_LT(max_v_m, 0.03);
  EXPECT_GE(on_rung, fixes.size() * 9 / 10);

  // The landmark satellites as their own kind of entry: in the sat log of
  // `canyon solve --mode auto` (the same Canyond) as L01.., and on the wire (system 'L', kind 1)
  // with the same names, used flags and residuals, epoch by epoch.
  const fs::path sats = dir_ / "rtklio.sats.csv";
  ASSERT_EQ(std::system((bin_ + "/canyon solve --quiet --mode auto --canyond-config " +
                         config.string() + files + " --out " + (dir_ / "rtklio-auto.pos").string() +
                         " --sat-log " + sats.string() + " 2>/dev/null")
                            .c_str()),
            0);
  struct Landmark {
    std::string name;
    int used;
    double residual_m;
  };
  std::map<long long, std::vector<Landmark>> logged, wire;
  for (const std::string& l : lines_of(slurp(sats))) {
    if (l.empty() || l.rfind("week", 0) == 0) continue;
    std::vector<std::string> f;
    std::stringstream ss(l);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (f.size() < 10 || f[2].empty() || f[2][0] != 'L') continue;
    // week,tow,sat,el_deg,az_deg,cn0_dbhz,residual_m,weight,used,reason
    EXPECT_LT(std::fabs(std::stod(f[3])), 20.0) << l;  // a facade: near the horizon
    EXPECT_EQ(f[8] == "1", f[9] == "used") << l;
    logged[std::llround(std::stod(f[1]) * 1e3)].push_back({f[2], std::stoi(f[8]), std::stod(f[6])});
  }
  for (const std::string& l : lines_of(slurp(sub_out))) {
    std::istringstream in(l);
    std::string tag, sat;
    in >> tag;
    if (tag != "S") continue;
    long long gpst_ns;
    int cls, delay_valid, used;
    unsigned reason, sensor, kind;
    int residual_valid;
    double delay, residual, weight;
    in >> gpst_ns >> sat >> cls >> delay_valid >> delay >> used >> reason >> sensor >> kind >>
        residual_valid >> residual >> weight;
    ASSERT_FALSE(in.fail()) << l;
    EXPECT_EQ(kind == 1, sat[0] == 'L') << l;
    if (kind != 1) continue;
    EXPECT_EQ(residual_valid, 1) << l;
    EXPECT_EQ(used == 1, weight > 0.0) << l;
    const double tow = static_cast<double>(gpst_ns % 604'800'000'000'000LL) * 1e-9;
    wire[std::llround(tow * 1e3)].push_back({sat, used, residual});
  }
  std::size_t n_logged = 0, n_used = 0;
  for (const auto& [tow_ms, v] : logged) {
    n_logged += v.size();
    for (const Landmark& m : v) n_used += static_cast<std::size_t>(m.used);
  }
  std::printf(
      "[ rtk-lio ] %zu landmark entries in the sat log (%zu used) over %zu epochs, %zu "
      "epochs of them on the wire\n",
      n_logged, n_used, logged.size(), wire.size());
  EXPECT_GT(n_used, 0u);
  // Best effort: an epoch the loopback dropped is gone; most arrive.
  EXPECT_GE(wire.size(), logged.size() * 9 / 10);
  for (const auto& [tow_ms, v] : wire) {
    const auto it = logged.find(tow_ms);
    ASSERT_NE(it, logged.end()) << "landmarks on the wire at tow " << tow_ms << " ms, not logged";
    ASSERT_EQ(v.size(), it->second.size()) << tow_ms;
    for (std::size_t i = 0; i < v.size(); ++i) {
      EXPECT_EQ(v[i].name, it->second[i].name) << tow_ms;
      EXPECT_EQ(v[i].used, it->second[i].used) << tow_ms << " " << v[i].name;
      EXPECT_NEAR(v[i].residual_m, it->second[i].residual_m, 1.5e-3) << tow_ms << " " << v[i].name;
    }
  }
}

// The LiDAR stops for 10 s (packets cut out of the capture, as when the sensor's UDP stream goes
// silent) and comes back. The ladder's rule (estimator.lidar_timeout_s, 2 s by default): an
// epoch more than that after the last scan is not LiDAR-aided; CR-WLS steps aside for WLS,
// whose fixes are then exactly plain WLS's (it was kept warm), and takes over again once scans
// are back. Health
// shows the source going silent and recovering.
TEST_F(SeedaReplay, LidarSilenceStepsAsideForWlsAndBack) {
  ASSERT_TRUE(sim_ok_) << "canyon sim failed";
  const fs::path sim = dir_ / "sim";
  const fs::path gap = dir_ / "sim_gap";
  fs::create_directories(gap);
  for (const char* f : {"rover.obs", "nav.rnx", "imu.xbus"}) {
    fs::copy_file(sim / f, gap / f, fs::copy_options::overwrite_existing);
  }
  // The capture through the driver's own pcap reader, written back by the simulator's writer
  // without the packets of the cut.
  // The cut, from the first packet's capture time.
  constexpr std::int64_t kCutFrom_ns = 12'000'000'000, kCutTo_ns = 22'000'000'000;
  PcapSource in(PcapSourceOptions{.path = (sim / "lidar.pcap").string()});
  ASSERT_TRUE(in.open().ok()) << in.last_error();
  sim::PcapWriter out;
  ASSERT_TRUE(out.open((gap / "lidar.pcap").string()).ok());
  std::vector<std::byte> buf(2048);
  std::int64_t first_unix_ns = -1;
  int kept = 0, dropped = 0;
  RxChunk chunk;
  while (in.read(buf, 0, &chunk) == ReadStatus::kData) {
    if (first_unix_ns < 0) first_unix_ns = chunk.rx_mono_ns;
    const std::int64_t rel_ns = chunk.rx_mono_ns - first_unix_ns;
    if (rel_ns >= kCutFrom_ns && rel_ns < kCutTo_ns) {
      ++dropped;
      continue;
    }
    ASSERT_TRUE(out.write_udp(chunk.rx_mono_ns, std::span(buf.data(), chunk.size)).ok());
    ++kept;
  }
  ASSERT_TRUE(out.close().ok());
  ASSERT_GT(dropped, 1000);  // 10 s of HDL-32E packets (about 1800/s)
  ASSERT_GT(kept, dropped);
  // Capture time (Unix) -> GPS time of week, as canyond maps it.
  const double cut_from_tow =
      GnssTime{runtime::unix_ns_to_gpst_ns(first_unix_ns + kCutFrom_ns)}.tow_s();
  const double cut_to_tow = cut_from_tow + static_cast<double>(kCutTo_ns - kCutFrom_ns) * 1e-9;
  std::printf("[ gap ] scans cut from tow %.3f to %.3f (%d packets)\n", cut_from_tow, cut_to_tow,
              dropped);

  // `pace`: "--fast" (deterministic) or "--realtime --speed 2" (Health on the receive clock).
  auto run = [&](const std::string& mode, const fs::path& json, const std::string& pace) {
    const fs::path config = dir_ / (mode + "_gap.yaml");
    std::ofstream(config) << "estimator:\n  mode: " << mode
                          << "\n  output_rate_hz: 0\n  lidar_timeout_s: 2\noutputs:\n  dds:\n"
                             "    enabled: false\n    health_rate_hz: 2\n  json:\n    enabled: "
                             "true\n    path: "
                          << json.string() << "\n    health: true\n";
    const fs::path err = dir_ / (mode + "_gap.err");
    EXPECT_EQ(std::system((bin_ + "/canyond --config " + config.string() + " --replay " +
                           gap.string() + " " + pace + " 2>" + err.string())
                              .c_str()),
              0)
        << slurp(err);
    return slurp(err);
  };
  const fs::path json = dir_ / "gap.jsonl";
  const std::string log = run("cr_wls", json, "--fast");
  const fs::path wls_json = dir_ / "gap_wls.jsonl";
  run("wls", wls_json, "--fast");
  const auto fixes = read_fixes(json);
  const auto wls = read_fixes(wls_json);
  ASSERT_EQ(fixes.size(), wls.size());
  ASSERT_GE(fixes.size(), 38u);
  int aided_before = 0, wls_in_gap = 0, aided_after = 0;
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    const Fix& f = fixes[i];
    ASSERT_NEAR(f.tow_s, wls[i].tow_s, 1e-6);
    const double since_cut_s = f.tow_s - cut_from_tow;
    if (i > 0 && since_cut_s < 0.0) {
      // Scans up to the cut: aided. (In the next 2 s the map is soon too old for the motion
      // shift: the cr-wls rung runs without it.)
      EXPECT_EQ(f.step, "cr-wls") << "tow " << f.tow_s;
      EXPECT_TRUE(f.lidar) << "tow " << f.tow_s;
      ++aided_before;
    } else if (since_cut_s > 2.5 && f.tow_s < cut_to_tow) {
      // More than lidar_timeout_s after the last scan: the WLS rung, which kept its history
      // (LadderStep::keep_warm) while CR-WLS gave the fixes: plain WLS's fix, to the bit.
      EXPECT_EQ(f.step, "wls") << "tow " << f.tow_s;
      EXPECT_FALSE(f.lidar) << "tow " << f.tow_s;
      EXPECT_EQ(f.lat_deg, wls[i].lat_deg) << "tow " << f.tow_s;
      EXPECT_EQ(f.lon_deg, wls[i].lon_deg) << "tow " << f.tow_s;
      EXPECT_EQ(f.h_m, wls[i].h_m) << "tow " << f.tow_s;
      ++wls_in_gap;
    } else if (f.tow_s > cut_to_tow + 1.5) {
      // Scans again (the odometry restarted on the gap): aided again.
      EXPECT_EQ(f.step, "cr-wls") << "tow " << f.tow_s;
      EXPECT_TRUE(f.lidar) << "tow " << f.tow_s;
      ++aided_after;
    }
  }
  EXPECT_GE(aided_before, 10);
  EXPECT_GE(wls_in_gap, 6);
  EXPECT_GE(aided_after, 10);
  // The run's summary counts the epochs without LiDAR: every epoch from 2 s after the last scan
  // (the cut, within a revolution) to the first scan after it.
  int over_timeout = 0;
  for (const Fix& f : fixes) {
    if (f.tow_s - cut_from_tow > 2.0 + 0.1 && f.tow_s < cut_to_tow + 0.1) ++over_timeout;
  }
  EXPECT_NE(log.find(", " + std::to_string(over_timeout) + " with the LiDAR lost"),
            std::string::npos)
      << over_timeout << "\n"
      << log;
  // Health, on the receive clock (real time at 2x): the velodyne source falls silent for the
  // gap and recovers.
  const fs::path rt_json = dir_ / "gap_rt.jsonl";
  run("cr_wls", rt_json, "--realtime --speed 2");
  double max_silent_s = 0.0;
  int reports = 0;
  bool recovered = false;  // a report after the silence with the source delivering again
  for (const std::string& l : lines_of(slurp(rt_json))) {
    if (l.find("\"type\":\"health\"") == std::string::npos) continue;
    const auto v = l.find("{\"name\":\"velodyne\"");
    ASSERT_NE(v, std::string::npos) << l;
    const double silent = number_after(l.substr(v), "silent_s");
    if (max_silent_s > 4.0 && silent < 0.5) recovered = true;
    max_silent_s = std::max(max_silent_s, silent);
    ++reports;
  }
  // 10 s of recording at 2x: about 5 s silent (health every 0.5 s; slack for a loaded machine).
  EXPECT_GE(reports, 30);
  EXPECT_GT(max_silent_s, 4.0);
  EXPECT_LT(max_silent_s, 6.5);
  EXPECT_TRUE(recovered);
}

// The full ladder with the simulated base: RTK-NE (the LiDAR NLOS classes out of the DDs) on top.
// canyond --replay --fast and `canyon solve --mode auto` give the same JSON lines byte for byte;
// the RTK-NE rung's positions are the offline `canyon solve --mode rtk --nlos lidar`'s; every
// epoch is published with a quality; the satellites carry the classes of the map.
TEST_F(SeedaReplay, CanyondRtkNeEqualsCanyonSolve) {
  ASSERT_TRUE(sim_ok_) << "canyon sim failed";
  const fs::path sim = dir_ / "sim";
  ASSERT_TRUE(fs::exists(sim / "base.obs"));
  const fs::path json = dir_ / "rtkne.jsonl";
  const fs::path config = dir_ / "rtkne.yaml";
  // DDS on loopback, a domain of this test's own; the independent subscriber (C, its own idlc
  // types) is up first and canyond waits for it.
  const fs::path sub_out = dir_ / "subscriber.txt";
  const fs::path err = dir_ / "rtkne.err";
  ASSERT_NO_FATAL_FAILURE(replay_with_subscriber(sim, "", 100 + static_cast<int>(getpid() % 100),
                                                 config, json, sub_out, err));
  const std::string log = slurp(err);
  EXPECT_NE(log.find("ladder rtk-ne -> cr-wls -> wls -> hold"), std::string::npos) << log;

  const std::string files = " --obs " + (sim / "rover.obs").string() + " --base " +
                            (sim / "base.obs").string() + " --nav " + (sim / "nav.rnx").string() +
                            " --lidar " + (sim / "lidar.pcap").string() + " --imu " +
                            (sim / "imu.xbus").string();
  const fs::path auto_json = dir_ / "auto.jsonl";
  const fs::path sats = dir_ / "auto.sats.csv";
  ASSERT_EQ(
      std::system((bin_ + "/canyon solve --quiet --mode auto --canyond-config " + config.string() +
                   files + " --out " + (dir_ / "auto.pos").string() + " --json " +
                   auto_json.string() + " --sat-log " + sats.string() + " 2>/dev/null")
                      .c_str()),
      0);
  const std::string live_text = slurp(json);
  ASSERT_FALSE(live_text.empty());
  EXPECT_TRUE(live_text == slurp(auto_json)) << "canyond and canyon solve --mode auto differ";

  const fs::path rtk_pos = dir_ / "rtkne.pos";
  ASSERT_EQ(std::system((bin_ + "/canyon solve --quiet --mode rtk --nlos lidar" + files +
                         " --out " + rtk_pos.string() + " 2>/dev/null")
                            .c_str()),
            0);
  const auto offline = read_pos(rtk_pos);
  std::size_t k = 0, rtk_epochs = 0, epochs = 0;
  for (const std::string& l : lines_of(live_text)) {
    if (l.find("\"type\":\"solution\"") == std::string::npos) continue;
    ++epochs;
    // Every epoch has a quality (a fix's or none with the reason).
    EXPECT_NE(l.find("\"quality\":\""), std::string::npos) << l;
    if (l.find("\"step\":\"rtk-ne\"") == std::string::npos) continue;
    ++rtk_epochs;
    const double tow = number_after(l, "tow_s");
    while (k < offline.size() && offline[k].tow_s < tow - 0.5) ++k;
    ASSERT_LT(k, offline.size()) << l;
    EXPECT_NEAR(number_after(l, "lat_deg"), offline[k].lat_deg, 1e-9 + 1e-12) << l;
    EXPECT_NEAR(number_after(l, "lon_deg"), offline[k].lon_deg, 1e-9 + 1e-12) << l;
    EXPECT_NEAR(number_after(l, "h_m"), offline[k].h_m, 1e-4 + 1e-9) << l;
  }
  std::printf("[ rtk-ne ] %zu of %zu epochs from the RTK-NE rung\n", rtk_epochs, epochs);
  EXPECT_GE(rtk_epochs, epochs * 9 / 10);
  // The map's classes reach the satellite reports (the sat-log of the same run) ...
  const std::string rows = slurp(sats);
  EXPECT_NE(rows.find(",los,"), std::string::npos);
  EXPECT_NE(rows.find(",nlos,"), std::string::npos);
  // ... and the wire: every epoch at the independent subscriber, every satellite's class and
  // delay as in the sat-log of `canyon solve --mode auto`.
  struct Entry {
    double tow_s;
    std::string sat, cls, delay;
  };
  std::vector<Entry> logged, wire;
  int navs = 0;
  for (const std::string& l : lines_of(rows)) {
    if (l.empty() || l.rfind("week", 0) == 0) continue;
    std::vector<std::string> f;
    std::stringstream ss(l);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (l.back() == ',') f.emplace_back();
    ASSERT_EQ(f.size(), 12u) << l;
    logged.push_back({std::stod(f[1]), f[2], f[10], f[11]});
  }
  static const char* const kDdsClass[] = {"unknown", "los", "cnlos", "fnlos", "multipath", "nlos"};
  for (const std::string& l : lines_of(slurp(sub_out))) {
    std::istringstream in(l);
    std::string tag;
    in >> tag;
    if (tag == "N") ++navs;
    if (tag != "S") continue;
    long long gpst_ns;
    std::string sat;
    int cls, delay_valid, used;
    double delay;
    in >> gpst_ns >> sat >> cls >> delay_valid >> delay >> used;
    const double tow = static_cast<double>(gpst_ns % 604'800'000'000'000LL) * 1e-9;
    char d[32] = "";
    if (delay_valid) std::snprintf(d, sizeof(d), "%.3f", delay);
    ASSERT_TRUE(cls >= 0 && cls < 6) << l;
    wire.push_back({tow, sat, kDdsClass[cls], d});
  }
  EXPECT_EQ(navs, static_cast<int>(epochs));
  // SatelliteStatus is best effort (a diagnostic must never hold the writer): a sample the
  // loopback socket drops is gone, so the comparison is per epoch. Every epoch that arrived
  // equals the sat-log's; a loss is rare and counted, and the first epoch is not lost to
  // discovery (canyond waited for the SatelliteStatus reader too).
  EXPECT_NE(log.find(", 1 SatelliteStatus)"), std::string::npos) << log;
  const auto by_epoch = [](const std::vector<Entry>& v) {
    std::map<long long, std::vector<Entry>> m;
    for (const Entry& e : v) m[std::llround(e.tow_s * 1e3)].push_back(e);
    return m;
  };
  const auto logged_epochs = by_epoch(logged), wire_epochs = by_epoch(wire);
  ASSERT_FALSE(logged_epochs.empty());
  EXPECT_TRUE(wire_epochs.count(logged_epochs.begin()->first)) << "the first epoch is missing";
  int nlos_with_delay = 0;
  std::size_t wire_entries = 0;
  for (const auto& [tow_ms, sats] : wire_epochs) {
    const auto it = logged_epochs.find(tow_ms);
    ASSERT_NE(it, logged_epochs.end()) << "an epoch at tow " << tow_ms << " ms not in the sat-log";
    const std::vector<Entry>& ref = it->second;
    ASSERT_EQ(sats.size(), ref.size()) << tow_ms;
    wire_entries += sats.size();
    for (std::size_t i = 0; i < sats.size(); ++i) {
      EXPECT_EQ(sats[i].sat, ref[i].sat) << tow_ms << " " << i;
      EXPECT_EQ(sats[i].cls, ref[i].cls) << tow_ms << " " << sats[i].sat;
      // float on the wire: the sat-log's millimetres within float precision.
      if (ref[i].delay.empty() || sats[i].delay.empty()) {
        EXPECT_EQ(sats[i].delay.empty(), ref[i].delay.empty()) << tow_ms << " " << sats[i].sat;
      } else {
        EXPECT_NEAR(std::stod(sats[i].delay), std::stod(ref[i].delay), 2e-3) << tow_ms;
        ++nlos_with_delay;
      }
    }
  }
  const std::size_t lost = logged_epochs.size() - wire_epochs.size();
  EXPECT_LE(lost * 20, logged_epochs.size()) << lost << " SatelliteStatus samples lost";
  std::printf(
      "[ rtk-ne dds ] %d NavSolutions, %zu satellite entries equal to the sat-log (%d "
      "with an NLOS delay; %zu of %zu epochs lost)\n",
      navs, wire_entries, nlos_with_delay, lost, logged_epochs.size());
}

}  // namespace
}  // namespace canyon
