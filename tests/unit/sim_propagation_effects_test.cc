// The propagation effects the building model lacks (issue 19: ReceiverModel's Gauss-Markov C/N0
// fade, LOS blocker, diffuse scattering, extra diffraction loss), each checked on the real
// UrbanNav 2019 TST drive through the PolyU model against what its definition predicts; their
// keys' range checks; `--receiver NAME`; and the determinism pin: the same seed gives the same
// bytes, and the sim-vs-real statistics of the calibrated m8t receiver on a short slice of the
// scored segment stay where the calibration left them, within their sampling spread over seeds.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tests/unit/test_data.h"
#include "tools/lib/csv_rows.h"
#include "tools/lib/sim_vs_real.h"
#include "tools/lib/truth.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/sensor_only.h"
#include "tools/sim/sim.h"

namespace canyon::sim {
namespace {

constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
constexpr char kTruth[] = "urbannav_hk_20190428_tst/groundTruth_TST.csv";
constexpr char kObs[] = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
constexpr char kNavG[] = "urbannav_hk_20190428_tst/hksc1180.19n";
constexpr char kNavC[] = "urbannav_hk_20190428_tst/hksc1180.19b";
// 60 epochs at the start of the scored segment (TOW 47041-47185).
constexpr char kSlice[] = "47041-47100";
constexpr double kSliceFirst = 47041.0, kSliceLast = 47100.0;

bool have_data() {
  for (const char* f : {kKml, kTruth, kObs, kNavG, kNavC}) {
    if (!std::filesystem::exists(testing::shared_data(f))) return false;
  }
  return true;
}

struct Row {  // one sat_classes.csv row
  double tow = 0.0;
  std::string sat, cls;
  double el_deg = 0.0, excess_m = 0.0, cn0_dbhz = 0.0;
  bool tracked = false;
};

struct SliceRun {
  std::map<std::string, std::string> files;  // rover.obs, labels.csv, sat_classes.csv
  std::vector<Row> rows;
  std::vector<ObsEpoch> sim;
};

std::string text_or_empty(const std::string& path) {
  Result<std::string> t = read_file(path);
  return t.ok() ? *t : std::string();
}

std::vector<ObsEpoch> parse_obs(const std::string& text, const std::string& name) {
  Result<RinexObsFile> f = parse_rinex_obs(text, name);
  EXPECT_TRUE(f.ok()) << (f.ok() ? "" : f.error().message);
  return f.ok() ? f->epochs : std::vector<ObsEpoch>{};
}

const std::vector<ObsEpoch>& real_epochs() {
  static const std::vector<ObsEpoch> r = parse_obs(text_or_empty(testing::shared_data(kObs)), kObs);
  return r;
}

SliceRun run_slice(const ReceiverModel& m, std::uint64_t seed, const std::string& tag) {
  SensorOnlyOptions o;
  o.scene_path = testing::shared_data(kKml);
  auto epochs = read_obs_epoch_times(testing::shared_data(kObs));
  EXPECT_TRUE(epochs.ok());
  if (epochs.ok()) o.epochs = *epochs;
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  EXPECT_TRUE(truth.ok());
  if (truth.ok()) {
    for (const TruthEpoch& e : truth->epochs) o.truth.push_back(TruthFix{e.t, e.ecef_m});
  }
  o.tow_ranges = *parse_tow_ranges(kSlice);
  o.write_lidar = o.write_imu = false;
  o.gnss.enabled = true;
  o.gnss.nav_paths = {testing::shared_data(kNavG), testing::shared_data(kNavC)};
  o.gnss.receiver = m;
  o.gnss.seed = seed;
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("canyon_fx_" + tag + "_" + std::to_string(::getpid())))
                              .string();
  SliceRun r;
  auto rep = run_sensor_only(o, dir);
  EXPECT_TRUE(rep.ok()) << rep.error().message;
  for (const char* f : {"rover.obs", "labels.csv", "sat_classes.csv"}) {
    r.files[f] = text_or_empty(dir + "/" + f);
  }
  std::filesystem::remove_all(dir);
  r.sim = parse_obs(r.files["rover.obs"], "rover.obs");
  auto ok =
      for_each_row(r.files["sat_classes.csv"], "classes",
                   {"tow", "sat", "el_deg", "class", "excess_m", "cn0_dbhz", "tracked"},
                   [&](const std::vector<std::string_view>& v) {
                     r.rows.push_back(Row{csv_to_double(v[0]), std::string(v[1]), std::string(v[3]),
                                          csv_to_double(v[2]), csv_to_double(v[4]),
                                          csv_to_double(v[5]), v[6] == "1"});
                   });
  EXPECT_TRUE(ok.ok());
  return r;
}

ReceiverModel base_receiver() {
  ReceiverModel m;  // low thresholds: the effects, not the lock, decide what is seen
  m.tracking_threshold_dbhz = 10.0;
  m.acquisition_threshold_dbhz = 12.0;
  return m;
}

// sat_classes.csv rounds the elevation to 0.01 deg; below 1 deg the curve's sqrt(sin el) turns
// that into more than the file's 0.01 dB of C/N0, so those rows are left out where C/N0 is
// compared with the curve.
constexpr double kMinElevationDeg = 1.0;

// The model's LOS rows by satellite in time order: C/N0 minus the elevation curve.
std::map<std::string, std::vector<std::pair<double, double>>> los_residuals(
    const SliceRun& r, const ReceiverModel& m) {
  std::map<std::string, std::vector<std::pair<double, double>>> out;
  for (const Row& row : r.rows) {
    if (row.cls != "LOS" || row.el_deg < kMinElevationDeg) continue;
    const double el = row.el_deg * std::numbers::pi / 180.0;
    out[row.sat].push_back({row.tow, row.cn0_dbhz - cn0_direct_dbhz(m, el)});
  }
  return out;
}

TEST(PropagationEffects, KeysAreRangeCheckedByName) {
  struct Bad {
    const char* yaml;
    const char* key;
  };
  for (const Bad& b :
       {Bad{"cn0_fade_sigma_db: 11", "cn0_fade_sigma_db"},
        Bad{"cn0_fade_tau_s: 0", "cn0_fade_tau_s"}, Bad{"scatter_loss_db: -1", "scatter_loss_db"},
        Bad{"scatter_excess_mean_m: 0", "scatter_excess_mean_m"},
        Bad{"scatter_excess_min_m: 501", "scatter_excess_min_m"},
        Bad{"blocker_rate_hz: 2", "blocker_rate_hz"},
        Bad{"blocker_max_elevation_deg: 0", "blocker_max_elevation_deg"},
        Bad{"blocker_duration_s: 0", "blocker_duration_s"},
        Bad{"blocker_loss_db: 61", "blocker_loss_db"},
        Bad{"diffraction_loss_db: 31", "diffraction_loss_db"},
        Bad{"diffuse_scattering: maybe", "diffuse_scattering"}}) {
    Result<ReceiverModel> m = parse_receiver_options(b.yaml, "rx");
    ASSERT_FALSE(m.ok()) << b.yaml;
    EXPECT_NE(m.error().message.find(b.key), std::string::npos) << m.error().message;
    if (std::string(b.key) != "diffuse_scattering") {
      EXPECT_NE(m.error().message.find("outside ["), std::string::npos) << m.error().message;
    }
  }
  // Off by default: the presets' receiver draws nothing new.
  const ReceiverModel d;
  EXPECT_EQ(d.cn0_fade_sigma_db, 0.0);
  EXPECT_EQ(d.blocker_rate_hz, 0.0);
  EXPECT_FALSE(d.diffuse_scattering);
  EXPECT_EQ(d.diffraction_loss_db, 0.0);
}

TEST(PropagationEffects, ReceiverByName) {
  const std::string dir = default_receiver_dir();
  Result<std::string> m8t = resolve_receiver("m8t", dir);
  ASSERT_TRUE(m8t.ok()) << m8t.error().message;
  EXPECT_EQ(*m8t, (std::filesystem::path(dir) / "m8t.yaml").string());
  EXPECT_TRUE(parse_receiver_options(text_or_empty(*m8t), *m8t).ok());
  Result<std::string> unknown = resolve_receiver("m9x", dir);
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("m9x"), std::string::npos) << unknown.error().message;
  EXPECT_NE(unknown.error().message.find("known: m8t"), std::string::npos)
      << unknown.error().message;
  // A path is a path, found or not (read_file reports a missing one).
  EXPECT_EQ(*resolve_receiver("rx/m9x", dir), "rx/m9x");
  EXPECT_EQ(*resolve_receiver("m9x.yaml", dir), "m9x.yaml");
}

// Fade alone: on model-LOS satellites C/N0 - cn0(el) is the Gauss-Markov state. Its spread is
// sigma and its one-second correlation exp(-1 / tau). With tau = 2 s, n LOS residuals carry
// about n (1 - phi) / (1 + phi) independent ones, so the sample sigma is within ~1 / sqrt(2
// n_eff) of sigma and the lag-1 correlation within ~sqrt((1 - phi^2) / n_eff) of phi: 4 of those.
TEST(PropagationEffects, FadeIsGaussMarkovWithItsSigmaAndTau) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  ReceiverModel m = base_receiver();
  m.cn0_fade_sigma_db = 4.0;
  m.cn0_fade_tau_s = 2.0;
  const SliceRun r = run_slice(m, 7, "fade");
  double ss = 0.0, lag = 0.0, lag_norm = 0.0;
  int n = 0, n_pairs = 0;
  for (const auto& [sat, v] : los_residuals(r, m)) {
    for (std::size_t i = 0; i < v.size(); ++i) {
      ss += v[i].second * v[i].second;
      ++n;
      if (i > 0 && std::fabs(v[i].first - v[i - 1].first - 1.0) < 0.01) {
        lag += v[i].second * v[i - 1].second;
        lag_norm += 0.5 * (v[i].second * v[i].second + v[i - 1].second * v[i - 1].second);
        ++n_pairs;
      }
    }
  }
  ASSERT_GT(n, 300);
  const double phi = std::exp(-1.0 / m.cn0_fade_tau_s);
  const double n_eff = n * (1.0 - phi) / (1.0 + phi);
  const double sigma = std::sqrt(ss / n);
  EXPECT_NEAR(sigma, m.cn0_fade_sigma_db, 4.0 * m.cn0_fade_sigma_db / std::sqrt(2.0 * n_eff));
  ASSERT_GT(n_pairs, 200);
  EXPECT_NEAR(lag / lag_norm, phi, 4.0 * std::sqrt((1.0 - phi * phi) / n_eff));
  // Off: the residual is the noiseless elevation curve (to the file's 0.01 dB and 0.01 deg).
  const SliceRun off = run_slice(base_receiver(), 7, "nofade");
  for (const auto& [sat, v] : los_residuals(off, base_receiver())) {
    for (const auto& [tow, res] : v) EXPECT_LT(std::fabs(res), 0.02) << sat << " " << tow;
  }
}

// Blocker alone, with a loss that puts a blocked signal under every threshold: at elevation el
// a blocker starts at rate q(el) = rate (1 - el / max_el) and lasts d on average, so a
// satellite is blocked a share q d / (1 + q d) of the time (an alternating renewal process).
// Episodes of ~d epochs make the count's spread about sqrt(p (1 - p) n (1 + 2 d)).
TEST(PropagationEffects, BlockerTakesTheShareOfLosTimeItsRateAndDurationGive) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  ReceiverModel m = base_receiver();
  m.blocker_rate_hz = 0.1;
  m.blocker_max_elevation_deg = 90.0;
  m.blocker_duration_s = 3.0;
  m.blocker_loss_db = 60.0;
  const SliceRun r = run_slice(m, 11, "blocker");
  double expected = 0.0, var = 0.0;
  int n = 0, blocked = 0;
  for (const Row& row : r.rows) {
    if (row.cls != "LOS" || row.el_deg < kMinElevationDeg) continue;
    const double q = m.blocker_rate_hz * (1.0 - row.el_deg / m.blocker_max_elevation_deg);
    const double p = q * m.blocker_duration_s / (1.0 + q * m.blocker_duration_s);
    expected += p;
    var += p * (1.0 - p) * (1.0 + 2.0 * m.blocker_duration_s);
    ++n;
    const double res = row.cn0_dbhz - cn0_direct_dbhz(m, row.el_deg * std::numbers::pi / 180.0);
    if (std::fabs(res + m.blocker_loss_db) < 0.02) {
      ++blocked;
      EXPECT_FALSE(row.tracked) << row.sat << " " << row.tow;
    } else {
      EXPECT_LT(std::fabs(res), 0.02) << row.sat << " " << row.tow;  // blocked or untouched
    }
  }
  ASSERT_GT(n, 300);
  EXPECT_GT(blocked, 0);
  EXPECT_NEAR(blocked, expected, 4.0 * std::sqrt(var)) << "of " << n;
}

// Scattering alone: every model-BLOCKED satellite is received at cn0(el) - scatter_loss_db,
// tracked (above the thresholds here) as NLOS with an excess drawn once per lock, at least
// scatter_excess_min_m and constant while the lock lasts; with the key off none is tracked.
// The extra diffraction loss lowers a diffracted path's C/N0 by exactly its value.
TEST(PropagationEffects, ScatteringTracksBlockedSignalsAndDiffractionLossIsAdded) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  ReceiverModel m = base_receiver();
  m.diffuse_scattering = true;
  m.scatter_loss_db = 10.0;
  m.scatter_excess_min_m = 5.0;
  m.scatter_excess_mean_m = 20.0;
  m.edge_diffraction = false;  // so that the blocked satellites' only other path is specular
  const SliceRun r = run_slice(m, 5, "scatter");
  std::map<std::string, std::vector<double>> excess_by_sat;
  std::map<std::string, std::pair<double, double>> last;  // sat -> (tow, excess) of its last row
  int n_blocked = 0, n_kept = 0;
  for (const Row& row : r.rows) {
    if (row.cls != "BLOCKED" || row.el_deg < kMinElevationDeg) continue;
    ++n_blocked;
    const double want = cn0_direct_dbhz(m, row.el_deg * std::numbers::pi / 180.0) - 10.0;
    EXPECT_NEAR(row.cn0_dbhz, want, 0.02) << row.sat << " " << row.tow;
    // Acquired above the acquisition threshold, never kept below the tracking one.
    if (want >= m.acquisition_threshold_dbhz) {
      EXPECT_TRUE(row.tracked) << row.sat << " " << row.tow;
    }
    if (want < m.tracking_threshold_dbhz) {
      EXPECT_FALSE(row.tracked) << row.sat << " " << row.tow;
    }
    EXPECT_GE(row.excess_m, 5.0 - 1e-3);
    if (row.tracked) excess_by_sat[row.sat].push_back(row.excess_m);
    // The same scattered path from one second to the next: the same draw.
    const auto prev = last.find(row.sat);
    if (prev != last.end() && std::fabs(row.tow - prev->second.first - 1.0) < 0.01) {
      EXPECT_NEAR(row.excess_m, prev->second.second, 1e-3) << row.sat << " " << row.tow;
      ++n_kept;
    }
    last[row.sat] = {row.tow, row.excess_m};
  }
  ASSERT_GT(n_blocked, 20);
  ASSERT_FALSE(excess_by_sat.empty());
  EXPECT_GT(n_kept, 10);
  ReceiverModel off = m;
  off.diffuse_scattering = false;
  for (const Row& row : run_slice(off, 5, "noscatter").rows) {
    if (row.cls == "BLOCKED") {
      EXPECT_FALSE(row.tracked) << row.sat << " " << row.tow;
    }
  }
  // Diffraction with and without 4 dB more loss.
  ReceiverModel d0 = base_receiver(), d4 = base_receiver();
  d4.diffraction_loss_db = 4.0;
  const SliceRun a = run_slice(d0, 5, "d0"), b = run_slice(d4, 5, "d4");
  std::map<std::pair<double, std::string>, double> cn0_a;
  for (const Row& row : a.rows) {
    if (row.cls == "DIFFRACTED") cn0_a[{row.tow, row.sat}] = row.cn0_dbhz;
  }
  int matched = 0;
  for (const Row& row : b.rows) {
    const auto it = cn0_a.find({row.tow, row.sat});
    if (row.cls != "DIFFRACTED" || it == cn0_a.end()) continue;
    EXPECT_NEAR(it->second - row.cn0_dbhz, 4.0, 0.011) << row.sat << " " << row.tow;
    ++matched;
  }
  EXPECT_GT(matched, 50);
}

// The calibrated m8t receiver (every effect on) on the slice.
ReceiverModel m8t() {
  const std::string path = default_receiver_dir() + "/m8t.yaml";
  Result<ReceiverModel> m = parse_receiver_options(text_or_empty(path), path);
  EXPECT_TRUE(m.ok()) << (m.ok() ? "" : m.error().message);
  return m.ok() ? *m : ReceiverModel{};
}

// The sim-vs-real statistics of one run on the slice.
struct Stats {
  double sim_per_epoch = 0.0, jaccard = 0.0, ks_cn0_los = 0.0, ks_cn0_nlos = 0.0;
  double nlos_median_m = 0.0;
  double diffracted_tracked = 0.0;  // share of the model's DIFFRACTED satellite-epochs tracked
};

Stats stats_of(const SliceRun& r) {
  Result<NavData> nav = load_nav_files({testing::shared_data(kNavG), testing::shared_data(kNavC)});
  EXPECT_TRUE(nav.ok());
  const EphemerisStore eph(std::move(*nav));
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  EXPECT_TRUE(truth.ok());
  SimVsRealOptions opt;
  opt.tow_ranges = {{kSliceFirst, kSliceLast}};
  Result<SimVsReal> cmp =
      compare_sim_real(real_epochs(), r.sim, eph, *truth, r.files.at("sat_classes.csv"), opt);
  EXPECT_TRUE(cmp.ok()) << (cmp.ok() ? "" : cmp.error().message);
  Stats s;
  if (!cmp) return s;
  s.sim_per_epoch = cmp->sim_mean_tracked;
  s.jaccard = cmp->mean_jaccard;
  for (const ClassComparison& c : cmp->classes) {
    if (c.cls == "LOS") s.ks_cn0_los = ks_statistic(c.real_cn0_dbhz, c.sim_cn0_dbhz);
    if (c.cls == "DIFFRACTED" && c.model_n > 0) {
      s.diffracted_tracked = static_cast<double>(c.sim_tracked) / c.model_n;
    }
    if (c.cls != "NLOS_ANY") continue;
    s.ks_cn0_nlos = ks_statistic(c.real_cn0_dbhz, c.sim_cn0_dbhz);
    std::vector<double> e = c.sim_error_m;
    std::sort(e.begin(), e.end());
    s.nlos_median_m = e.empty() ? NAN : e[e.size() / 2];
  }
  return s;
}

// The pin. Expected values: the mean and the per-seed standard deviation s of each statistic
// over seeds 1-20 of the m8t receiver on the slice, recorded when config/receivers/m8t.yaml was
// fitted (CANYON_PRINT_PIN=1 prints them for a new fit). Each mean is the receiver's long-run
// value on the slice, not one seed's output; a change of the propagation model that moves a
// statistic by more than its sampling spread fails. Tolerance: 4 standard errors of the
// difference between the mean of the 6 seeds run here and the 20-seed mean,
// 4 s sqrt(1/6 + 1/20).
struct Pin {
  const char* name;
  double mean, sd;
  double Stats::*field;
};

TEST(PropagationEffects, SameSeedSameBytesAndTheM8tStatisticsStayPinned) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  const ReceiverModel m = m8t();
  const bool print = std::getenv("CANYON_PRINT_PIN") != nullptr;
  const int n_seeds = print ? 20 : 6;
  std::vector<Stats> runs;
  for (int seed = 1; seed <= n_seeds; ++seed) {
    const SliceRun r = run_slice(m, static_cast<std::uint64_t>(seed), "pin" + std::to_string(seed));
    if (seed == 1) {
      const SliceRun again = run_slice(m, 1, "pin1again");
      for (const auto& [name, text] : r.files) {
        EXPECT_FALSE(text.empty()) << name;
        EXPECT_EQ(text, again.files.at(name)) << name;
      }
    }
    runs.push_back(stats_of(r));
  }
  // Different seeds draw different fades, blockers and scatter delays.
  EXPECT_NE(runs[0].sim_per_epoch + runs[0].nlos_median_m,
            runs[1].sim_per_epoch + runs[1].nlos_median_m);
  const Pin pins[] = {
      // CANYON_PRINT_PIN=1 with config/receivers/m8t.yaml of 2026-12-25 (fit 1.035, score 2.071).
      {"sim signals/epoch", 19.1475, 0.5134, &Stats::sim_per_epoch},
      {"Jaccard", 0.6699, 0.0144, &Stats::jaccard},
      {"KS C/N0 LOS", 0.2787, 0.0538, &Stats::ks_cn0_los},
      {"KS C/N0 NLOS", 0.3372, 0.0860, &Stats::ks_cn0_nlos},
      {"NLOS error median m", 62.9736, 21.1689, &Stats::nlos_median_m},
      {"DIFFRACTED tracked share", 0.2965, 0.0929, &Stats::diffracted_tracked},
  };
  for (const Pin& p : pins) {
    double sum = 0.0, ss = 0.0;
    for (const Stats& s : runs) sum += s.*p.field;
    const double mean = sum / n_seeds;
    for (const Stats& s : runs) ss += (s.*p.field - mean) * (s.*p.field - mean);
    const double sd = std::sqrt(ss / (n_seeds - 1));
    if (print) {
      std::printf("      {\"%s\", %.4f, %.4f, ...},\n", p.name, mean, sd);
      continue;
    }
    EXPECT_GT(sd, 0.0) << p.name << ": the seeds should differ";
    EXPECT_NEAR(mean, p.mean, 4.0 * p.sd * std::sqrt(1.0 / n_seeds + 1.0 / 20.0))
        << p.name << " (" << n_seeds << " seeds: sd " << sd << ")";
  }
}

}  // namespace
}  // namespace canyon::sim
