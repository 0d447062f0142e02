// Pseudorange errors at a known position (core/gnss/pseudorange_model) and their Gaussian
// overbounds (core/integrity/overbound): against the WLS stage's own model on real Nagoya bytes,
// against the simulator's true NLOS delays, and the overbound against direct counting.
#include "tools/lib/pr_errors.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "core/gnss/pseudorange_model.h"
#include "core/gnss/spp.h"
#include "core/integrity/overbound.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tests/unit/test_data.h"
#include "tests/unit/text_util.h"
#include "tools/lib/obs_input.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

// The overbound of Gaussian samples is their sigma (a little above: the deepest sample's tail is
// the empirical 1/n), it holds at every sample by direct counting, and no smaller sigma does.
TEST(Overbound, GaussianSamplesAreBoundedNearTheirSigmaAndNoTighter) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g(0.0, 2.0);
  std::vector<double> v(20000);
  for (double& x : v) x = g(rng);
  const std::vector<double> copy = v;
  const OverboundResult r = gaussian_overbound(v);
  EXPECT_EQ(r.n, 20000);
  EXPECT_GT(r.sigma_m, 2.0 * 0.98);
  EXPECT_LT(r.sigma_m, 2.0 * 1.15);
  EXPECT_NEAR(r.std_m, 2.0, 0.05);
  EXPECT_TRUE(overbounds(copy, r.sigma_m));
  EXPECT_FALSE(overbounds(copy, r.sigma_m * 0.999));
}

// A core with NLOS-like one-sided outliers: the overbound is far above the core's sigma and the
// sample standard deviation understates the tail (what makes an integrity model from std unsafe).
TEST(Overbound, OneSidedOutliersDominateTheBound) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> core(0.0, 1.0), nlos(30.0, 10.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> v(5000);
  for (double& x : v) x = u(rng) < 0.05 ? nlos(rng) : core(rng);
  const std::vector<double> copy = v;
  const OverboundResult r = gaussian_overbound(v);
  EXPECT_TRUE(overbounds(copy, r.sigma_m));
  EXPECT_FALSE(overbounds(copy, r.sigma_m * 0.999));
  EXPECT_FALSE(overbounds(copy, r.std_m));
  EXPECT_GT(r.sigma_m, 5.0);
  std::vector<double> none;
  EXPECT_TRUE(std::isnan(gaussian_overbound(none).sigma_m));
}

TEST(Overbound, ElevationBinsTakeTheirOwnSamples) {
  const std::vector<double> edges = {0, 30, 90};
  const std::vector<double> el = {10, 20, 40, 50, 60, 90};
  const std::vector<double> err = {5, -5, 1, -1, 0.5, NAN};
  const std::vector<OverboundBin> bins = overbound_by_elevation(edges, el, err);
  ASSERT_EQ(bins.size(), 2u);
  EXPECT_EQ(bins[0].r.n, 2);
  EXPECT_EQ(bins[1].r.n, 3);  // 90 deg belongs to the last bin; the NaN error is dropped
  EXPECT_DOUBLE_EQ(bins[0].r.p95_abs_m, 5.0);
}

// The errors use the WLS stage's satellite model: at the WLS fix of a real Nagoya epoch, error
// minus post-fit residual is one constant per clock group (the clock's median vs its LS value).
TEST(PseudorangeErrors, AtTheWlsFixTheyAreTheResidualsUpToTheClock) {
  auto obs = load_obs_input(testing::test_data("nagoya_static/rover.obs.gz"));
  ASSERT_TRUE(obs) << obs.error().message;
  auto nav = load_nav_files({testing::test_data("nagoya_static/base.nav")});
  ASSERT_TRUE(nav) << nav.error().message;
  const EphemerisStore eph(std::move(*nav));
  SppOptions o;
  o.robust_loss = RobustLoss::kNone;
  o.fde = false;
  WlsStage stage(o);
  PositionSolution sol;
  std::vector<PseudorangeError> errs;
  int checked = 0;
  for (std::size_t k = 0; k < obs->epochs.size() && k < 30; ++k) {
    EpochContext ctx;
    ctx.rover = &obs->epochs[k];
    ctx.ephemerides = &eph;
    stage.process(ctx, &sol);
    ASSERT_EQ(sol.status, SolutionStatus::kOk) << "epoch " << k;
    pseudorange_errors_at(obs->epochs[k], eph, sol.ecef_m, PseudorangeErrorOptions{}, {}, &errs);
    std::map<int, std::vector<double>> diff_by_clock;
    for (const SatReport& r : sol.sats) {
      if (!r.used) continue;
      const auto it = std::find_if(errs.begin(), errs.end(),
                                   [&](const PseudorangeError& e) { return e.sat == r.sat; });
      ASSERT_NE(it, errs.end()) << r.sat.to_string();
      ASSERT_TRUE(std::isfinite(it->error_m)) << r.sat.to_string();
      EXPECT_NEAR(it->el_rad, r.el_rad, 1e-6);
      diff_by_clock[receiver_clock_index(r.sat.sys)].push_back(it->error_m - r.residual_m);
    }
    for (const auto& [clock, d] : diff_by_clock) {
      const auto [lo, hi] = std::minmax_element(d.begin(), d.end());
      // The WLS refreshes its ionosphere only when the iterate moves 100 m or more: millimetres.
      EXPECT_LT(*hi - *lo, 0.01) << "epoch " << k << " clock " << clock;
      ++checked;
    }
  }
  EXPECT_GE(checked, 60);
}

// The shipped open-sky table (config/integrity) is what the fit gives on the bundled Nagoya
// bytes today (tools/integrity/fit-overbound.sh refits it): a change to the pseudorange model or
// the overbound shows up here.
TEST(PseudorangeErrors, ShippedNagoyaOverboundTableIsReproduced) {
  auto obs = load_obs_input(testing::test_data("nagoya_static/rover.obs.gz"));
  ASSERT_TRUE(obs) << obs.error().message;
  auto nav = load_nav_files({testing::test_data("nagoya_static/base.nav")});
  ASSERT_TRUE(nav) << nav.error().message;
  auto truth =
      read_truth_file(testing::test_data("nagoya_static/rover_position.txt"), TruthOptions{});
  ASSERT_TRUE(truth) << truth.error().message;
  const EphemerisStore eph(std::move(*nav));
  auto errors = compute_pr_errors(obs->epochs, eph, *truth, "", PrErrorsOptions{});
  ASSERT_TRUE(errors) << errors.error().message;
  const std::vector<double> edges = {15, 30, 45, 60, 90};
  const std::string fitted = format_overbound_csv(overbound_table(*errors, edges));
  std::string shipped;
  for (const std::string& line :
       testing::lines_of(testing::slurp(fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" /
                                        "integrity" / "overbound_nagoya_static_open_sky.csv"))) {
    if (!line.empty() && line[0] != '#') shipped += line + "\n";
  }
  EXPECT_EQ(fitted, shipped);
  // Open sky: a few metres at most, shrinking with elevation.
  const std::vector<ClassOverbound> table = overbound_table(*errors, edges);
  EXPECT_LT(table[0].bins.back().r.sigma_m, table[0].bins.front().r.sigma_m);
  EXPECT_LT(table[0].bins.front().r.sigma_m, 5.0);
}

// On a simulated canyon-1 drive (no LiDAR/IMU needed) the NLOS signals' errors, with the clock
// from the labelled LOS satellites, are the simulator's true excess paths plus the receiver noise.
TEST(PseudorangeErrors, SimulatedNlosErrorsAreTheTrueExcessPaths) {
  const fs::path dir = fs::temp_directory_path() / ("pr_errors_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const std::string canyon = std::string(CANYON_BIN_DIR) + "/canyon";
  ASSERT_EQ(testing::run_quiet(canyon + " sim --preset canyon1 --duration 30 --no-lidar --no-imu " +
                               "--no-fisheye --out " + dir.string()),
            0);
  auto obs = load_obs_input((dir / "rover.obs").string());
  ASSERT_TRUE(obs) << obs.error().message;
  auto nav = load_nav_files({(dir / "nav.rnx").string()});
  ASSERT_TRUE(nav) << nav.error().message;
  auto truth = read_truth_file((dir / "truth.csv").string(), TruthOptions{});
  ASSERT_TRUE(truth) << truth.error().message;
  auto labels = read_file((dir / "labels.csv").string());
  ASSERT_TRUE(labels) << labels.error().message;
  const EphemerisStore eph(std::move(*nav));
  auto errors = compute_pr_errors(obs->epochs, eph, *truth, *labels, PrErrorsOptions{});
  ASSERT_TRUE(errors) << errors.error().message;
  EXPECT_EQ(errors->epochs, static_cast<int>(obs->epochs.size()));
  std::vector<double> nlos_minus_excess, los;
  for (const PrErrorRow& r : errors->rows) {
    if (!std::isfinite(r.e.error_m)) continue;
    if (r.cls == "NLOS" && std::isfinite(r.excess_m)) {
      nlos_minus_excess.push_back(r.e.error_m - r.excess_m);
    } else if (r.cls == "LOS" && !r.e.clock_reference) {
      los.push_back(r.e.error_m);
    }
  }
  ASSERT_GE(nlos_minus_excess.size(), 200u);
  std::sort(nlos_minus_excess.begin(), nlos_minus_excess.end());
  const double median = nlos_minus_excess[nlos_minus_excess.size() / 2];
  EXPECT_LT(std::fabs(median), 0.5);
  std::vector<double> abs_d = nlos_minus_excess;
  for (double& d : abs_d) d = std::fabs(d);
  std::sort(abs_d.begin(), abs_d.end());
  EXPECT_LT(abs_d[abs_d.size() * 9 / 10], 5.0);  // noise of weak reflected signals
  // The overbound table is written for every class present, plus "all".
  const std::vector<double> edges = {0, 30, 60, 90};
  const std::vector<ClassOverbound> table = overbound_table(*errors, edges);
  ASSERT_FALSE(table.empty());
  EXPECT_EQ(table.back().cls, "all");
  const std::string csv = format_overbound_csv(table);
  EXPECT_NE(csv.find("\nNLOS,30,60,"), std::string::npos) << csv;
  fs::remove_all(dir);
}

// The real TST drive: LOS-free satellites at high elevation err less than low ones, and each
// bin's published sigma overbounds its own samples.
TEST(PseudorangeErrors, UrbanNavTstOverboundGrowsTowardsTheHorizon) {
  const std::string u = "urbannav_hk_20190428_tst";
  CANYON_REQUIRE_SHARED(u + "/COM3_190428_124409.obs.gz");
  auto obs = load_obs_input(testing::shared_data(u + "/COM3_190428_124409.obs.gz"));
  ASSERT_TRUE(obs) << obs.error().message;
  auto nav = load_nav_files(
      {testing::shared_data(u + "/hksc1180.19n"), testing::shared_data(u + "/hksc1180.19b")});
  ASSERT_TRUE(nav) << nav.error().message;
  TruthOptions topt;
  topt.reference_time = obs->epochs.front().t;
  auto truth = read_truth_file(testing::shared_data(u + "/groundTruth_TST.csv"), topt);
  ASSERT_TRUE(truth) << truth.error().message;
  const EphemerisStore eph(std::move(*nav));
  auto errors = compute_pr_errors(obs->epochs, eph, *truth, "", PrErrorsOptions{});
  ASSERT_TRUE(errors) << errors.error().message;
  EXPECT_EQ(errors->epochs, 485);
  const std::vector<double> edges = {15, 45, 90};
  const std::vector<ClassOverbound> table = overbound_table(*errors, edges);
  ASSERT_EQ(table.size(), 1u);  // no classes: "all" only
  const OverboundBin& low = table[0].bins[0];
  const OverboundBin& high = table[0].bins[1];
  EXPECT_GT(low.r.n, 1000);
  EXPECT_GT(high.r.n, 1000);
  EXPECT_GT(low.r.p95_abs_m, high.r.p95_abs_m);
  for (const OverboundBin& b : table[0].bins) {
    std::vector<double> samples;
    for (const PrErrorRow& r : errors->rows) {
      const double el = r.e.el_rad * 180.0 / M_PI;
      if (std::isfinite(r.e.error_m) && el >= b.el_min_deg && el <= b.el_max_deg &&
          (el < b.el_max_deg || b.el_max_deg == edges.back())) {
        samples.push_back(r.e.error_m);
      }
    }
    EXPECT_EQ(static_cast<int>(samples.size()), b.r.n);
    EXPECT_TRUE(overbounds(samples, b.r.sigma_m)) << b.el_min_deg;
  }
}

}  // namespace
}  // namespace canyon
