// The GNSS half of `canyon sim --scene` on the real UrbanNav 2019 TST drive through the PolyU
// model, and `canyon sim-vs-real` against the real u-blox file: the simulated file read back by
// core's RINEX reader at the real epochs' tags; its LOS pseudoranges against core's own
// single-point model at the true position and clock; reflected NLOS ones against the labels'
// excess path; the comparison's counts and Jaccard indices recomputed here from the two files.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/gnss/constants.h"
#include "core/gnss/pseudorange_model.h"
#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tests/unit/test_data.h"
#include "tools/lib/csv_rows.h"
#include "tools/lib/pr_errors.h"
#include "tools/lib/sim_vs_real.h"
#include "tools/lib/truth.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/sensor_only.h"

namespace canyon::sim {
namespace {

constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
constexpr char kTruth[] = "urbannav_hk_20190428_tst/groundTruth_TST.csv";
constexpr char kObs[] = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
constexpr char kNavG[] = "urbannav_hk_20190428_tst/hksc1180.19n";
constexpr char kNavC[] = "urbannav_hk_20190428_tst/hksc1180.19b";
// Two short slices, one of each covered segment, with the gap between them.
constexpr char kRanges[] = "46701-46725,47041-47055";

bool have_data() {
  for (const char* f : {kKml, kTruth, kObs, kNavG, kNavC}) {
    if (!std::filesystem::exists(testing::shared_data(f))) return false;
  }
  return true;
}

struct ClassRow {
  SatId sat;
  std::string cls;
  bool tracked = false;
};
using EpochKey = std::pair<int, long long>;  // week, tow x 10
EpochKey key_of(GnssTime t) { return {t.week(), std::llround(t.tow_s() * 10.0)}; }

struct SliceRun {
  std::string dir;
  SensorOnlyOptions options;
  std::vector<ObsEpoch> real;  // the real file's epochs
  std::vector<ObsEpoch> sim;   // rover.obs read back
  std::string classes_text;
  std::map<std::string, std::string> files;  // rover.obs, sat_classes.csv, labels.csv as written
  std::map<EpochKey, std::vector<ClassRow>> classes;
  std::map<std::pair<EpochKey, SatId>, double> excess;  // labels.csv
  std::vector<std::pair<GnssTime, double>> clock;       // rover_clock.csv
  Truth sim_truth;                                      // truth.csv
};

SensorOnlyOptions slice_options() {
  SensorOnlyOptions o;
  o.scene_path = testing::shared_data(kKml);
  auto epochs = read_obs_epoch_times(testing::shared_data(kObs));
  EXPECT_TRUE(epochs.ok()) << epochs.error().message;
  if (epochs.ok()) o.epochs = *epochs;
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  EXPECT_TRUE(truth.ok()) << truth.error().message;
  if (truth.ok()) {
    for (const TruthEpoch& e : truth->epochs) o.truth.push_back(TruthFix{e.t, e.ecef_m});
  }
  o.tow_ranges = *parse_tow_ranges(kRanges);
  o.write_lidar = o.write_imu = false;
  o.gnss.enabled = true;
  o.gnss.nav_paths = {testing::shared_data(kNavG), testing::shared_data(kNavC)};
  // No model error in the atmosphere: what is left of a LOS signal is the receiver's noise.
  o.gnss.atmosphere.iono_model_error = 0.0;
  o.gnss.atmosphere.tropo_model_error = 0.0;
  return o;
}

std::string text_or_empty(const std::string& path) {
  Result<std::string> t = read_file(path);
  return t.ok() ? *t : std::string();
}

std::vector<ObsEpoch> read_obs(const std::string& path) {
  Result<std::string> text = read_file(path);
  EXPECT_TRUE(text.ok()) << path;
  if (!text) return {};
  Result<RinexObsFile> f = parse_rinex_obs(*text, path);
  EXPECT_TRUE(f.ok()) << (f.ok() ? "" : f.error().message);
  return f.ok() ? f->epochs : std::vector<ObsEpoch>{};
}

const SliceRun& the_run() {
  static const SliceRun r = [] {
    SliceRun x;
    x.dir = (std::filesystem::temp_directory_path() /
             ("canyon_scene_gnss_" + std::to_string(::getpid())))
                .string();
    x.options = slice_options();
    auto rep = run_sensor_only(x.options, x.dir);
    EXPECT_TRUE(rep.ok()) << rep.error().message;
    x.real = read_obs(testing::shared_data(kObs));
    x.sim = read_obs(x.dir + "/rover.obs");
    for (const char* f : {"rover.obs", "sat_classes.csv", "labels.csv"}) {
      x.files[f] = text_or_empty(x.dir + "/" + f);
    }
    x.classes_text = text_or_empty(x.dir + "/sat_classes.csv");
    auto ok = for_each_row(x.classes_text, "classes", {"week", "tow", "sat", "class", "tracked"},
                           [&](const std::vector<std::string_view>& v) {
                             const GnssTime t = GnssTime::from_week_tow(
                                 static_cast<int>(csv_to_double(v[0])), csv_to_double(v[1]));
                             x.classes[key_of(t)].push_back(
                                 ClassRow{*SatId::parse(v[2]), std::string(v[3]), v[4] == "1"});
                           });
    EXPECT_TRUE(ok.ok());
    const std::string labels = text_or_empty(x.dir + "/labels.csv");
    ok = for_each_row(labels, "labels", {"week", "tow", "sat", "excess_m"},
                      [&](const std::vector<std::string_view>& v) {
                        const GnssTime t = GnssTime::from_week_tow(
                            static_cast<int>(csv_to_double(v[0])), csv_to_double(v[1]));
                        x.excess[{key_of(t), *SatId::parse(v[2])}] = csv_to_double(v[3]);
                      });
    EXPECT_TRUE(ok.ok());
    auto clock = read_receiver_clock_file(x.dir + "/rover_clock.csv");
    EXPECT_TRUE(clock.ok());
    if (clock.ok()) x.clock = *clock;
    auto truth = read_truth_file(x.dir + "/truth.csv", TruthOptions{});
    EXPECT_TRUE(truth.ok()) << (truth.ok() ? "" : truth.error().message);
    if (truth.ok()) x.sim_truth = *truth;
    std::filesystem::remove_all(x.dir);
    return x;
  }();
  return r;
}

bool in_slice(GnssTime t) {
  const double tow = t.tow_s();
  return (tow >= 46700.5 && tow < 46725.5) || (tow >= 47040.5 && tow < 47055.5);
}

TEST(SceneGnss, RoverObsReadsBackAtTheRealEpochsWithTheModelsTrackedSatellites) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  const SliceRun& r = the_run();
  // The real file's epochs in the slice, taken here from the real file itself.
  std::vector<GnssTime> want;
  for (const ObsEpoch& e : r.real) {
    if (e.flag <= 1 && in_slice(e.t)) want.push_back(e.t);
  }
  ASSERT_GT(want.size(), 30U);
  ASSERT_EQ(r.sim.size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ(r.sim[i].t.ns, want[i].ns) << i;
    // Its satellites: exactly the model's tracked ones of that epoch.
    std::set<SatId> in_file, tracked;
    for (const SatObs& so : r.sim[i].sats) in_file.insert(so.sat);
    const auto it = r.classes.find(key_of(want[i]));
    ASSERT_NE(it, r.classes.end());
    for (const ClassRow& c : it->second) {
      if (c.tracked) tracked.insert(c.sat);
      if (c.cls == "BLOCKED") {
        EXPECT_FALSE(c.tracked) << c.sat.to_string();
      }
    }
    EXPECT_EQ(in_file, tracked) << want[i].tow_s();
    EXPECT_GE(in_file.size(), 4U);
  }
  // Across the gap every lock is new: the first epoch of segment 2 flags every signal's LLI.
  const auto first2 = std::find_if(r.sim.begin(), r.sim.end(),
                                   [](const ObsEpoch& e) { return e.t.tow_s() > 47000.0; });
  ASSERT_NE(first2, r.sim.end());
  ASSERT_NE(first2, r.sim.begin());
  for (const SatObs& so : first2->sats) EXPECT_EQ(so.signals[0].lli & 1, 1) << so.sat.to_string();
  // ... and the next epoch keeps most of them.
  int kept = 0;
  for (const SatObs& so : (first2 + 1)->sats) kept += (so.signals[0].lli & 1) == 0 ? 1 : 0;
  EXPECT_GE(kept, 4);
  // The same seed gives the same bytes.
  const std::string again = r.dir + "_again";
  auto rep = run_sensor_only(r.options, again);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  for (const auto& [name, text] : r.files) {
    EXPECT_FALSE(text.empty()) << name;
    EXPECT_EQ(text, text_or_empty(again + "/" + name)) << name;
  }
  std::filesystem::remove_all(again);
}

// Core's single-point model (its own satellite positions, clocks, group delays, Klobuchar and
// Saastamoinen) at the simulator's true position and clock: a LOS signal's error is then the
// DLL's thermal noise alone, and a reflected NLOS one's its excess path plus that noise.
TEST(SceneGnss, LosPseudorangesAreGeometryClocksAndAtmosphereWithinTheNoise) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  const SliceRun& r = the_run();
  Result<NavData> nav = load_nav_files(r.options.gnss.nav_paths);
  ASSERT_TRUE(nav.ok());
  const EphemerisStore eph(std::move(*nav));
  const ReceiverModel& m = r.options.gnss.receiver;
  int n_los = 0, n_nlos = 0;
  double sum_z = 0.0;
  std::vector<PseudorangeError> errs;
  for (const ObsEpoch& ep : r.sim) {
    const auto c = std::find_if(r.clock.begin(), r.clock.end(),
                                [&](const auto& x) { return std::fabs(x.first - ep.t) < 1e-3; });
    ASSERT_NE(c, r.clock.end());
    const auto tr = std::find_if(r.sim_truth.epochs.begin(), r.sim_truth.epochs.end(),
                                 [&](const TruthEpoch& e) { return std::fabs(e.t - ep.t) < 1e-3; });
    ASSERT_NE(tr, r.sim_truth.epochs.end());
    PseudorangeErrorOptions po;
    po.known_clock_m = c->second * kSpeedOfLight_m_s;
    pseudorange_errors_at(ep, eph, tr->ecef_m, po, {}, &errs);
    const std::vector<ClassRow>& rows = r.classes.at(key_of(ep.t));
    for (const PseudorangeError& e : errs) {
      const auto row =
          std::find_if(rows.begin(), rows.end(), [&](const ClassRow& x) { return x.sat == e.sat; });
      ASSERT_NE(row, rows.end());
      ASSERT_TRUE(std::isfinite(e.error_m)) << e.sat.to_string();
      // The measured C/N0 carries 1 dB of noise: take the noise 3 dB weaker to be safe.
      const double chip = chip_length_m(e.sat.sys);
      const double sigma = code_sigma_m(m, e.cn0_dbhz - 3.0, chip);
      if (row->cls == "LOS") {
        ++n_los;
        EXPECT_LT(std::fabs(e.error_m), 5.0 * sigma + 0.02)
            << e.sat.to_string() << " at " << ep.t.tow_s();
        sum_z += e.error_m / code_sigma_m(m, e.cn0_dbhz, chip);
      } else if (row->cls == "NLOS_REFLECTED" || row->cls == "NLOS_TWO_BOUNCE") {
        ++n_nlos;
        const double excess = r.excess.at({key_of(ep.t), e.sat});
        EXPECT_GT(excess, 0.0);
        EXPECT_LT(std::fabs(e.error_m - excess), 5.0 * sigma + 0.02)
            << e.sat.to_string() << " at " << ep.t.tow_s();
      }
    }
  }
  EXPECT_GT(n_los, 100);
  EXPECT_GT(n_nlos, 30);
  // Unbiased: the mean normalised error of n LOS signals is within 4 / sqrt(n) of zero.
  EXPECT_LT(std::fabs(sum_z / n_los), 4.0 / std::sqrt(static_cast<double>(n_los)));
}

// The tracked sets, counted here from the two files and the model's rows.
TEST(SceneGnss, SimVsRealCountsAndJaccardMatchAnIndependentCount) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  const SliceRun& r = the_run();
  Result<NavData> nav = load_nav_files(r.options.gnss.nav_paths);
  ASSERT_TRUE(nav.ok());
  const EphemerisStore eph(std::move(*nav));
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  ASSERT_TRUE(truth.ok());
  SimVsRealOptions opt;
  opt.tow_ranges = {{46701.0, 46725.0}, {47041.0, 47055.0}};
  Result<SimVsReal> cmp = compare_sim_real(r.real, r.sim, eph, *truth, r.classes_text, opt);
  ASSERT_TRUE(cmp.ok()) << cmp.error().message;

  // Sets of G/C satellites with a code measurement (C1C for GPS, C2I for BeiDou), restricted to
  // the model's rows of the epoch.
  auto set_of = [](const ObsEpoch& e, const std::vector<ClassRow>& rows) {
    std::set<SatId> out;
    for (const SatObs& so : e.sats) {
      if (so.sat.sys != Constellation::kGps && so.sat.sys != Constellation::kBeidou) continue;
      const int band = so.sat.sys == Constellation::kGps ? 1 : 2;
      bool has = false;
      for (int i = 0; i < so.n_signals; ++i) {
        has = has || (so.signals[i].band == band && so.signals[i].pseudorange_m > 0.0);
      }
      const bool modelled =
          std::any_of(rows.begin(), rows.end(), [&](const ClassRow& c) { return c.sat == so.sat; });
      if (has && modelled) out.insert(so.sat);
    }
    return out;
  };
  std::size_t k = 0;
  double jsum = 0.0, rsum = 0.0, ssum = 0.0;
  int los_real = 0, los_rows = 0;
  for (const ObsEpoch& re : r.real) {
    if (re.flag > 1 || !in_slice(re.t)) continue;
    const auto se = std::find_if(r.sim.begin(), r.sim.end(),
                                 [&](const ObsEpoch& e) { return e.t.ns == re.t.ns; });
    ASSERT_NE(se, r.sim.end());
    const std::vector<ClassRow>& rows = r.classes.at(key_of(re.t));
    const std::set<SatId> a = set_of(re, rows), b = set_of(*se, rows);
    std::set<SatId> both, either = a;
    for (SatId s : b) {
      if (a.count(s) > 0) both.insert(s);
      either.insert(s);
    }
    const double j = either.empty() ? 1.0 : static_cast<double>(both.size()) / either.size();
    ASSERT_LT(k, cmp->epochs.size());
    EXPECT_EQ(cmp->epochs[k].real_tracked, static_cast<int>(a.size())) << re.t.tow_s();
    EXPECT_EQ(cmp->epochs[k].sim_tracked, static_cast<int>(b.size())) << re.t.tow_s();
    EXPECT_NEAR(cmp->epochs[k].jaccard, j, 1e-12) << re.t.tow_s();
    jsum += j;
    rsum += static_cast<double>(a.size());
    ssum += static_cast<double>(b.size());
    for (const ClassRow& c : rows) {
      if (c.cls != "LOS") continue;
      ++los_rows;
      los_real += a.count(c.sat) > 0 ? 1 : 0;
    }
    ++k;
  }
  ASSERT_EQ(cmp->epochs.size(), k);
  EXPECT_NEAR(cmp->mean_jaccard, jsum / static_cast<double>(k), 1e-12);
  EXPECT_NEAR(cmp->real_mean_tracked, rsum / static_cast<double>(k), 1e-12);
  EXPECT_NEAR(cmp->sim_mean_tracked, ssum / static_cast<double>(k), 1e-12);
  const auto los = std::find_if(cmp->classes.begin(), cmp->classes.end(),
                                [](const ClassComparison& c) { return c.cls == "LOS"; });
  ASSERT_NE(los, cmp->classes.end());
  EXPECT_EQ(los->model_n, los_rows);
  EXPECT_EQ(los->real_tracked, los_real);
  // With the true atmosphere equal to the broadcast models, the simulated LOS errors against
  // the LOS-median clock are the noise: their median magnitude is well under a metre.
  std::vector<double> abs_err;
  for (double e : los->sim_error_m) abs_err.push_back(std::fabs(e));
  ASSERT_GT(abs_err.size(), 100U);
  std::nth_element(abs_err.begin(),
                   abs_err.begin() + static_cast<std::ptrdiff_t>(abs_err.size() / 2),
                   abs_err.end());
  EXPECT_LT(abs_err[abs_err.size() / 2], 1.0);
}

TEST(SimVsReal, KolmogorovSmirnovAgainstBruteForce) {
  const std::vector<double> a = {1.0, 2.0, 2.0, 5.0, 7.5}, b = {0.5, 2.0, 3.0, 3.5};
  // sup over every sample point of |F_a(x) - F_b(x)| with F(x) = #{v <= x} / n.
  double want = 0.0;
  for (const std::vector<double>* v : {&a, &b}) {
    for (double x : *v) {
      const double fa =
          static_cast<double>(std::count_if(a.begin(), a.end(), [&](double y) { return y <= x; })) /
          static_cast<double>(a.size());
      const double fb =
          static_cast<double>(std::count_if(b.begin(), b.end(), [&](double y) { return y <= x; })) /
          static_cast<double>(b.size());
      want = std::max(want, std::fabs(fa - fb));
    }
  }
  EXPECT_NEAR(ks_statistic(a, b), want, 1e-12);
  EXPECT_DOUBLE_EQ(ks_statistic(a, a), 0.0);
  EXPECT_TRUE(std::isnan(ks_statistic(a, {})));
}

// `--receiver FILE`: the scenario's receiver keys on the defaults, checked as in a scenario.
TEST(SceneGnss, ReceiverFileKeysOnTheDefaults) {
  Result<ReceiverModel> m =
      parse_receiver_options("tracking_threshold_dbhz: 11\nacquisition_threshold_dbhz: 16\n", "rx");
  ASSERT_TRUE(m.ok()) << m.error().message;
  EXPECT_DOUBLE_EQ(m->tracking_threshold_dbhz, 11.0);
  EXPECT_DOUBLE_EQ(m->acquisition_threshold_dbhz, 16.0);
  EXPECT_DOUBLE_EQ(m->cn0_zenith_dbhz, ReceiverModel{}.cn0_zenith_dbhz);
  Result<ReceiverModel> bad = parse_receiver_options("cn0_zenit_dbhz: 40\n", "rx");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("cn0_zenit_dbhz"), std::string::npos) << bad.error().message;
  Result<ReceiverModel> order = parse_receiver_options("tracking_threshold_dbhz: 30\n", "rx");
  ASSERT_FALSE(order.ok());
  EXPECT_NE(order.error().message.find("acquisition_threshold_dbhz"), std::string::npos)
      << order.error().message;
}

// The calibration objective of tools/sim/calibrate_receiver.py on one simulated run of segment 2
// (TOW 47041-47185, out of sample: config/receivers/m8t.yaml was fitted on segment 1): KS of C/N0
// for model-LOS and any model-NLOS signals, the relative error of the mean tracked count, and
// 1 - the mean Jaccard index; 0 for a perfect likeness.
double segment2_objective(const ReceiverModel& receiver, const std::string& tag) {
  SensorOnlyOptions o = slice_options();
  o.tow_ranges = *parse_tow_ranges("47041-47185");
  o.gnss.atmosphere = AtmosphereModel{};
  o.gnss.receiver = receiver;
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("canyon_scene_gnss_" + tag + std::to_string(::getpid())))
                              .string();
  auto rep = run_sensor_only(o, dir);
  EXPECT_TRUE(rep.ok()) << rep.error().message;
  const std::vector<ObsEpoch> real = read_obs(testing::shared_data(kObs));
  const std::vector<ObsEpoch> sim = read_obs(dir + "/rover.obs");
  const std::string classes = text_or_empty(dir + "/sat_classes.csv");
  std::filesystem::remove_all(dir);
  Result<NavData> nav = load_nav_files(o.gnss.nav_paths);
  EXPECT_TRUE(nav.ok());
  if (!nav) return NAN;
  const EphemerisStore eph(std::move(*nav));
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  EXPECT_TRUE(truth.ok());
  if (!truth) return NAN;
  SimVsRealOptions opt;
  opt.tow_ranges = {{47041.0, 47185.0}};
  Result<SimVsReal> cmp = compare_sim_real(real, sim, eph, *truth, classes, opt);
  EXPECT_TRUE(cmp.ok()) << (cmp.ok() ? "" : cmp.error().message);
  if (!cmp) return NAN;
  EXPECT_GT(cmp->epochs.size(), 140u);
  double ks_sum = 0.0;
  for (const ClassComparison& c : cmp->classes) {
    if (c.cls != "LOS" && c.cls != "NLOS_ANY") continue;
    const double ks = ks_statistic(c.real_cn0_dbhz, c.sim_cn0_dbhz);
    ks_sum += std::isnan(ks) ? 1.0 : ks;
  }
  // The tracked counts and Jaccard indices from the per-epoch rows, not the summary.
  double real_n = 0.0, sim_n = 0.0, jaccard = 0.0;
  for (const EpochComparison& e : cmp->epochs) {
    real_n += e.real_tracked;
    sim_n += e.sim_tracked;
    const int either = e.real_tracked + e.sim_tracked - e.both;
    jaccard += either == 0 ? 1.0 : static_cast<double>(e.both) / either;
  }
  const double n = static_cast<double>(cmp->epochs.size());
  const double obj = ks_sum + std::fabs(sim_n - real_n) / real_n + (1.0 - jaccard / n);
  std::printf(
      "segment 2, %s receiver: objective %.3f (KS LOS + NLOS %.3f, signals/epoch real "
      "%.2f sim %.2f, Jaccard %.3f)\n",
      tag.c_str(), obj, ks_sum, real_n / n, sim_n / n, jaccard / n);
  return obj;
}

TEST(SceneGnss, M8tReceiverScoresBetterThanTheDefaultOutOfSample) {
  if (!have_data()) GTEST_SKIP() << "shared data not found under " << CANYON_SHARED_DATA;
  const std::string path = std::string(CANYON_TEST_DATA) + "/../../config/receivers/m8t.yaml";
  Result<std::string> text = read_file(path);
  ASSERT_TRUE(text.ok()) << path;
  Result<ReceiverModel> m8t = parse_receiver_options(*text, path);
  ASSERT_TRUE(m8t.ok()) << m8t.error().message;
  const double base = segment2_objective(ReceiverModel{}, "default");
  const double fitted = segment2_objective(*m8t, "m8t");
  ASSERT_TRUE(std::isfinite(base) && std::isfinite(fitted));
  EXPECT_LT(fitted, base);
}

}  // namespace
}  // namespace canyon::sim
