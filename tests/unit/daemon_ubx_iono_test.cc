// The broadcast ionosphere on every path (issue 21): the fallback order GPS -> QZSS -> RTKLIB's
// default Klobuchar set, QZSS health as RTKLIB reads it, and canyond's live UBX path carrying the
// SFRBX ionosphere to its estimator, so that `canyond --replay` of a real F9P log and
// `canyon solve --ubx` on it give the same positions, replayed from the file and fed live through
// a pty as the receiver's serial port.
#include <gtest/gtest.h>
#include <sys/wait.h>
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

#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "core/gnss/ephemeris.h"
#include "drivers/io/file_reader.h"
#include "live_daemon.h"
#include "test_data.h"
#include "text_util.h"
#include "tools/lib/pos_format.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::slurp;
using testing::text_after;

constexpr const char* kBlockzUbx =
    "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.ubx.gz";
constexpr const char* kBlockzObs =
    "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.obs.gz";
constexpr const char* kBlockzNav =
    "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.nav";

KlobucharParams params(double a0) {
  KlobucharParams p;
  p.alpha = {a0, 0.0, 0.0, 0.0};
  p.beta = {72000.0, 0.0, 0.0, 0.0};
  p.valid = true;
  return p;
}

TEST(IonoFallback, GpsThenQzssThenRtklibsDefault) {
  NavData nav;
  BroadcastIono b = choose_broadcast_iono(nav);
  EXPECT_EQ(b.source, IonoSource::kDefault);
  EXPECT_EQ(b.gps_model, &kDefaultKlobuchar);
  EXPECT_EQ(b.bds, nullptr);
  nav.qzss_iono = params(2e-8);
  b = choose_broadcast_iono(nav);
  EXPECT_EQ(b.source, IonoSource::kQzss);
  EXPECT_EQ(b.gps_model, &nav.qzss_iono);
  nav.gps_iono = params(1e-8);
  nav.bds_iono = params(3e-8);
  b = choose_broadcast_iono(nav);
  EXPECT_EQ(b.source, IonoSource::kGps);
  EXPECT_EQ(b.gps_model, &nav.gps_iono);
  EXPECT_EQ(b.bds, &nav.bds_iono);
  EXPECT_STREQ(to_string(IonoSource::kDefault), "default");

  // The default set is a real ionosphere: at 14 h local time over Hong Kong a 30 deg satellite
  // sees metres of delay (RTKLIB's ion_default at this geometry, computed with the same model).
  const GnssTime t = GnssTime::from_week_tow(2384, 6.0 * 3600.0);  // 14:00 local at 114 E
  const double d_m = kSpeedOfLight_m_s * klobuchar_gps_delay_s(kDefaultKlobuchar, t, 0.389, 1.993,
                                                               0.0, 30.0 * M_PI / 180.0);
  EXPECT_GT(d_m, 2.0);
  EXPECT_LT(d_m, 30.0);
}

TEST(IonoFallback, LiveUpdatesReplaceButFilesMerge) {
  NavData a, b;
  a.gps_iono = params(1e-8);
  b.gps_iono = params(2e-8);
  b.qzss_iono = params(4e-8);
  EphemerisStore store(a);
  store.add(b);  // a second file: the first one's GPS set stays, its missing QZSS set is taken
  EXPECT_EQ(store.gps_iono().alpha[0], 1e-8);
  EXPECT_EQ(store.qzss_iono().alpha[0], 4e-8);
  store.update_iono(params(5e-8), KlobucharParams{}, KlobucharParams{});  // a stream's newer set
  EXPECT_EQ(store.gps_iono().alpha[0], 5e-8);
  EXPECT_FALSE(store.bds_iono().valid);  // an invalid set replaces nothing
  EXPECT_EQ(store.qzss_iono().alpha[0], 4e-8);
}

TEST(IonoFallback, QzssHealthLsbIsMaskedAsRtklibDoes) {
  KeplerEphemeris e;
  e.sat = SatId{Constellation::kQzss, 2};
  e.health = 1.0;
  EXPECT_TRUE(kepler_healthy(e));
  e.health = 3.0;
  EXPECT_FALSE(kepler_healthy(e));
  e.sat = SatId{Constellation::kGps, 2};
  e.health = 1.0;
  EXPECT_FALSE(kepler_healthy(e));
  e.health = 0.0;
  EXPECT_TRUE(kepler_healthy(e));
}

struct Fix {
  Eigen::Vector3d ecef;
  int sats = 0;
};

// tow (ms) -> fix of the JSON lines' GNSS-epoch fixes.
std::map<long long, Fix> fixes_of(const fs::path& json) {
  std::map<long long, Fix> out;
  for (const std::string& l : lines_of(slurp(json))) {
    if (text_after(l, "type") != "solution" || text_after(l, "kind") != "fix") continue;
    out[std::llround(number_after(l, "tow_s") * 1e3)] = {
        Eigen::Vector3d(number_after(l, "x_m"), number_after(l, "y_m"), number_after(l, "z_m")),
        static_cast<int>(number_after(l, "n_used"))};
  }
  return out;
}

// tow (ms) -> fix of a `canyon solve` .pos.
std::map<long long, Fix> fixes_of_pos(const fs::path& pos) {
  std::map<long long, Fix> out;
  auto records = read_pos_file(pos.string());
  if (!records.ok()) return out;
  for (const PosRecord& r : *records) {
    out[std::llround(r.t.tow_s() * 1e3)] = {r.ecef_m, r.ns};
  }
  return out;
}

// canyond's fixes against `canyon solve`'s, epoch by epoch: every epoch both solve from the same
// satellites is the same position to 1 cm, and that is most of canyond's epochs.
void expect_same_fixes(const std::map<long long, Fix>& live,
                       const std::map<long long, Fix>& offline, const char* what) {
  int compared = 0, same_sats = 0, within_1cm = 0;
  double worst_m = 0.0;
  for (const auto& [tow_ms, f] : live) {
    const auto it = offline.find(tow_ms);
    if (it == offline.end()) continue;
    ++compared;
    // Until the daemon has decoded a satellite's ephemeris it solves without it.
    if (it->second.sats != f.sats) continue;
    ++same_sats;
    const double d_m = (it->second.ecef - f.ecef).norm();
    worst_m = std::max(worst_m, d_m);
    if (d_m <= 0.01) ++within_1cm;
  }
  std::printf(
      "[ blockz ] %s: canyond %zu fixes, canyon solve --ubx %zu; %d epochs in both, %d from the "
      "same satellites: %d within 1 cm (worst %.4f m)\n",
      what, live.size(), offline.size(), compared, same_sats, within_1cm, worst_m);
  EXPECT_GT(same_sats, static_cast<int>(live.size()) / 2) << what;
  EXPECT_EQ(within_1cm, same_sats) << what;
}

class UbxIono : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("canyon_ubx_iono_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  int solve(const std::string& inputs, const fs::path& pos, std::string* err_text) {
    const fs::path err = pos.string() + ".err";
    const int rc = std::system(
        (bin_ + "/canyon solve --quiet " + inputs + " --out " + pos.string() + " 2>" + err.string())
            .c_str());
    *err_text = slurp(err);
    return rc;
  }
  fs::path dir_;
  std::string bin_ = CANYON_BIN_DIR;
};

// canyond replays the F9P log with no navigation file: ephemerides and the ionosphere come from
// the log's own SFRBX as they arrive. `canyon solve --ubx` decodes the same log as a whole. Every
// epoch both solve from the same satellites is the same position to 1 cm; before, the daemon
// never had an ionosphere (5.9 m median height offset).
TEST_F(UbxIono, CanyondReplayOfAnF9pLogEqualsCanyonSolveUbx) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  const fs::path replay = dir_ / "replay";
  fs::create_directories(replay);
  fs::create_symlink(testing::shared_data(kBlockzUbx), replay / "receiver.ubx.gz");
  const fs::path live_json = dir_ / "canyond.jsonl";
  std::ofstream(dir_ / "canyond.yaml")
      << "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: false\n"
         "  json:\n    enabled: true\n    path: "
      << live_json.string() << "\n    health: true\n";
  const fs::path err = dir_ / "canyond.err";
  ASSERT_EQ(std::system((bin_ + "/canyond --config " + (dir_ / "canyond.yaml").string() +
                         " --replay " + replay.string() + " --fast 2>" + err.string())
                            .c_str()),
            0)
      << slurp(err);
  std::string solve_err;
  const fs::path offline_pos = dir_ / "solve.pos";
  ASSERT_EQ(solve(std::string("--nav-as-received --ubx ") + testing::shared_data(kBlockzUbx),
                  offline_pos, &solve_err),
            0)
      << solve_err;
  // The log holds an ionosphere set: neither path falls back to the default one.
  EXPECT_EQ(solve_err.find("default Klobuchar"), std::string::npos) << solve_err;
  const std::string log = slurp(err);
  EXPECT_EQ(log.find("without broadcast ionosphere"), std::string::npos) << log;
  std::string last_health;
  for (const std::string& l : lines_of(slurp(live_json))) {
    if (text_after(l, "type") == "health") last_health = l;
  }
  // The 3-minute log holds a QZSS page 18 but no GPS one: the QZSS set is the fallback.
  EXPECT_EQ(text_after(last_health, "iono"), "qzss") << last_health;

  expect_same_fixes(fixes_of(live_json), fixes_of_pos(offline_pos), "--replay");
}

// The bench: the receiver's serial port is a pty whose master the test writes the F9P log into,
// one RXM-RAWX epoch at a time at kBenchEpochs_hz (10x real time); canyond runs live with
// sources.ubx on the slave (its serial source opens a pty through termios). What it publishes
// equals `canyon solve --ubx --nav-as-received` on the same bytes. A slice of the log keeps the
// test short: the first kBenchEpochs epochs (ephemerides arrive in the first ~40).
TEST_F(UbxIono, CanyondLiveOnAPtyFedAnF9pLogEqualsCanyonSolveUbx) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  constexpr std::size_t kBenchEpochs = 75;
  constexpr double kBenchEpochs_hz = 10.0;
  // An epoch is solved L after it arrived, with the navigation data received until then: L is
  // kept under the 100 ms between epochs, as 200 ms is under a real receiver's 1 s, so that no
  // later epoch's SFRBX reaches the estimator before it.
  constexpr int kBenchLatency_ms = 60;
  auto file = read_file(testing::shared_data(kBlockzUbx));
  ASSERT_TRUE(file.ok()) << file.error().message;
  const std::vector<std::uint8_t> log(file->begin(), file->end());
  const testing::Chunks epochs = testing::ubx_epochs(log);
  ASSERT_GT(epochs.size(), kBenchEpochs);
  // Where epoch k's RXM-RAWX frame starts (it ends the chunk).
  const auto rawx_at = [&](std::size_t k) {
    std::size_t i = epochs[k].first, size = 0;
    while (i < epochs[k].second &&
           !(testing::valid_ubx(log, i, &size) && i + size == epochs[k].second)) {
      ++i;
    }
    return i;
  };
  // The F9P sends an epoch's SFRBX right after its RAWX, in the same output burst (canyon solve
  // --nav-as-received applies them to that epoch): write k is RAWX k and what follows it up to
  // RAWX k + 1 (write 0 also the frames before the first RAWX).
  std::vector<std::size_t> cut(kBenchEpochs + 1, 0);
  for (std::size_t k = 1; k <= kBenchEpochs; ++k) cut[k] = rawx_at(k);
  const fs::path slice = dir_ / "slice.ubx";
  std::ofstream(slice, std::ios::binary)
      .write(reinterpret_cast<const char*>(log.data()),
             static_cast<std::streamsize>(cut[kBenchEpochs]));

  testing::Pty pty;
  std::string pty_err;
  ASSERT_TRUE(pty.open(&pty_err)) << pty_err;
  fs::create_symlink(pty.slave, dir_ / "ubx0");
  const fs::path live_json = dir_ / "live.jsonl";
  std::ofstream(dir_ / "live.yaml")
      << "sources:\n  ubx:\n    enabled: true\n    kind: serial\n    device: "
      << (dir_ / "ubx0").string() << "\n    baud: 921600\n"
      << "estimator:\n  mode: wls\n  latency_ms: " << kBenchLatency_ms
      << "\n  ubx_delay_ms: 20\n  output_rate_hz: 0\n"
      << "outputs:\n  dds:\n    enabled: false\n  can:\n    enabled: false\n"
      << "  nmea:\n    enabled: false\n  json:\n    enabled: true\n    path: " << live_json.string()
      << "\n"
      << "threads:\n  lock_memory: false\n  estimator:\n    policy: other\n  ubx:\n"
      << "    policy: other\n";
  testing::Daemon daemon;
  const fs::path daemon_log = dir_ / "live.log";
  ASSERT_TRUE(
      daemon.start({bin_ + "/canyond", "--config", (dir_ / "live.yaml").string()}, daemon_log));
  // Started (its description logged), then its sources opening: a port that fails to open is a
  // log line with the path and the reason, and the test fails on what follows.
  const std::int64_t open_deadline = testing::mono_ns() + testing::s_to_ns(10.0);
  while (slurp(daemon_log).find("canyond: ") == std::string::npos && daemon.alive() &&
         testing::mono_ns() < open_deadline) {
    testing::sleep_until_ns(testing::mono_ns() + 20'000'000);
  }
  testing::sleep_until_ns(testing::mono_ns() + 300'000'000);
  ASSERT_TRUE(daemon.alive()) << slurp(daemon_log);
  const std::int64_t t0 = testing::mono_ns();
  for (std::size_t k = 0; k < kBenchEpochs; ++k) {
    testing::sleep_until_ns(t0 + testing::s_to_ns(static_cast<double>(k) / kBenchEpochs_hz));
    ASSERT_TRUE(pty.write_all(log.data() + cut[k], cut[k + 1] - cut[k], 3000)) << "epoch " << k;
  }
  // The last epoch is released L after it arrived; then a clean stop. Its fix is stamped at the
  // receiver time less the clock bias: the whole second of the 1 Hz log.
  const long long last_tow_ms =
      std::llround(testing::read_le<double>(log.data() + rawx_at(kBenchEpochs - 1) + 6)) * 1000;
  const std::int64_t end_deadline = testing::mono_ns() + testing::s_to_ns(5.0);
  while (fixes_of(live_json).count(last_tow_ms) == 0 && testing::mono_ns() < end_deadline) {
    testing::sleep_until_ns(testing::mono_ns() + 50'000'000);
  }
  const int st = daemon.stop(10.0);
  EXPECT_TRUE(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0) << st << "\n" << slurp(daemon_log);
  const std::string log_text = slurp(daemon_log);
  EXPECT_EQ(log_text.find("not a serial port"), std::string::npos) << log_text;

  std::string solve_err;
  const fs::path offline_pos = dir_ / "slice.pos";
  ASSERT_EQ(solve("--nav-as-received --ubx " + slice.string(), offline_pos, &solve_err), 0)
      << solve_err;
  const auto live = fixes_of(live_json);
  EXPECT_EQ(live.count(last_tow_ms), 1U) << "the last epoch sent was not solved";
  expect_same_fixes(live, fixes_of_pos(offline_pos), "live on a pty");
}

// The log's RINEX conversion (RTKLIB's) has a navigation file without ionosphere coefficients:
// the solve says so and applies RTKLIB's default set instead of none. The UBX log with the same
// navigation file (the same orbits, the same default ionosphere) gives the RINEX positions to
// 1 cm: the models agree once the coefficients do.
TEST_F(UbxIono, NavigationWithoutCoefficientsUsesTheDefaultSetAndSaysSo) {
  CANYON_REQUIRE_SHARED(kBlockzObs);
  std::string err_obs, err_ubx;
  const fs::path obs_json = dir_ / "obs.pos", ubx_json = dir_ / "ubx.pos";
  const std::string nav = " --nav " + testing::shared_data(kBlockzNav);
  ASSERT_EQ(solve("--obs " + testing::shared_data(kBlockzObs) + nav, obs_json, &err_obs), 0)
      << err_obs;
  ASSERT_EQ(solve("--ubx " + testing::shared_data(kBlockzUbx) + nav, ubx_json, &err_ubx), 0)
      << err_ubx;
  EXPECT_NE(err_obs.find("RTKLIB's default Klobuchar set is applied"), std::string::npos)
      << err_obs;
  EXPECT_NE(err_ubx.find("RTKLIB's default Klobuchar set is applied"), std::string::npos)
      << err_ubx;
  const auto a = fixes_of_pos(obs_json), b = fixes_of_pos(ubx_json);
  int both = 0, within_1cm = 0;
  for (const auto& [tow_ms, f] : a) {
    const auto it = b.find(tow_ms);
    if (it == b.end()) continue;
    ++both;
    if ((it->second.ecef - f.ecef).norm() <= 0.01) ++within_1cm;
  }
  std::printf("[ blockz ] --obs vs --ubx with the same nav: %d epochs in both, %d within 1 cm\n",
              both, within_1cm);
  EXPECT_GT(both, 150);
  EXPECT_EQ(within_1cm, both);
}

// A triple-band receiver (X20P class: BeiDou B1C, B2a, B3I, no B1I): the single-point signal
// choice falls back from B1I to B3I, the D1/D2 clock's own signal, so BeiDou is used.
TEST_F(UbxIono, TripleBandBeidouWithoutB1iIsUsed) {
  constexpr const char* kX20p = "ubx_x20p_rtklibexplorer_walk/gnss_1730.ubx.gz";
  CANYON_REQUIRE_SHARED(kX20p);
  std::string err;
  const fs::path json = dir_ / "x20p.pos", sats = dir_ / "x20p.sats.csv";
  ASSERT_EQ(
      solve(std::string("--ubx ") + testing::shared_data(kX20p) + " --sat-log " + sats.string(),
            json, &err),
      0)
      << err;
  std::map<std::string, int> used_epochs, no_pseudorange;
  for (const std::string& l : lines_of(slurp(sats))) {
    if (l.empty() || l.rfind("week", 0) == 0) continue;
    std::vector<std::string> f;
    std::stringstream ss(l);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    ASSERT_GE(f.size(), 10u) << l;
    if (f[2].empty() || f[2][0] != 'C') continue;
    if (f[8] == "1") ++used_epochs[f[2]];
    if (f[9] == "no_pseudorange") ++no_pseudorange[f[2]];
  }
  int bds_used = 0;
  for (const auto& [sat, n] : used_epochs) bds_used += n > 0 ? 1 : 0;
  std::printf("[ x20p ] %d BeiDou satellites used (%zu with an epoch without a pseudorange)\n",
              bds_used, no_pseudorange.size());
  EXPECT_GE(bds_used, 4);
}

}  // namespace
}  // namespace canyon
