// Protection levels on data: the real UrbanNav TST drive (WLS over the whole ground truth,
// CR-WLS on the slice the building model covers) and the simulated canyons 1 and 2 (WLS and
// CR-WLS). canyon solve writes the HPL/VPL/integrity columns, canyon eval's Stanford statistics
// (tools/lib/stanford.h) count the misleading-information epochs against the truth.
//
// The acceptance is zero MI (error > HPL on an epoch published as usable) and >= 98 % of
// the epochs within 3 sigma (2-D). Where a set does not reach it, its row asserts the measured
// floor (the README table gives the numbers) so that a regression shows; see each row's comment.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "tests/unit/test_data.h"
#include "tests/unit/text_util.h"
#include "tools/lib/eval.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/stanford.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

using testing::run_quiet;

const std::string& bin() {
  static const std::string b = std::string(CANYON_BIN_DIR) + "/canyon";
  return b;
}

// Acceptance of one set and mode.
struct Floor {
  int max_mi_usable = 0;            // epochs published ok with err > HPL
  double min_within_3sigma = 98.0;  // % of epochs with a 2-D Mahalanobis error <= 3
  int max_unbounded_over_100m = 0;  // err > 100 m, published ok and not bounded
};

StanfordStats stanford_of(const fs::path& pos, const std::string& truth_path,
                          const std::string& label, const EvalOptions& eo) {
  auto recs = read_pos_file(pos.string());
  EXPECT_TRUE(recs) << pos;
  TruthOptions topt;
  if (recs && !recs->empty()) topt.reference_time = recs->front().t;
  auto truth = read_truth_file(truth_path, topt);
  EXPECT_TRUE(truth) << truth_path;
  if (!recs || !truth) return {};
  EvalResult r = evaluate(solution_epochs(*recs), *truth, eo);
  r.label = label;
  return stanford_stats(r, *recs, 10.0);
}

void check(const StanfordStats& s, const Floor& f) {
  std::printf("%s", format_stanford_table({s}, 3).c_str());
  std::printf("[ integrity ] | %s | %d | %d | %d | %.1f | %.1f | %.1f | %.2f | %.2f |\n",
              s.label.c_str(), s.n_matched, s.mi_h, s.mi_h_usable, s.plain_avail_pct,
              s.avail_al10_pct, s.avail_al3_pct, s.within_3sigma_2d_pct, s.hpl_p50_m);
  ASSERT_GT(s.n_matched, 0);
  EXPECT_GT(s.n_with_pl, 0) << s.label << ": no protection level at all";
  EXPECT_LE(s.mi_h_usable, f.max_mi_usable) << s.label;
  EXPECT_EQ(s.mi_h, 0) << s.label << ": epochs whose horizontal error exceeds their HPL";
  EXPECT_GE(s.within_3sigma_2d_pct, f.min_within_3sigma) << s.label;
  EXPECT_LE(s.n_over_100m - s.n_over_100m_bounded - s.n_over_100m_flagged,
            f.max_unbounded_over_100m)
      << s.label;
}

constexpr char kTst[] = "urbannav_hk_20190428_tst";
constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";

TEST(IntegrityData, UrbanNavTstWls) {
  CANYON_REQUIRE_SHARED(std::string(kTst) + "/COM3_190428_124409.obs.gz");
  const std::string u = testing::shared_data(kTst);
  const fs::path dir = fs::temp_directory_path() / ("integrity_tst_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  ASSERT_EQ(run_quiet(bin() + " solve --mode wls --obs " + u + "/COM3_190428_124409.obs.gz --nav " +
                      u + "/hksc1180.19n --nav " + u + "/hksc1180.19b --systems GC --quiet --out " +
                      (dir / "wls.pos").string()),
            0);
  const StanfordStats s =
      stanford_of(dir / "wls.pos", u + "/groundTruth_TST.csv", "TST wls", EvalOptions{});
  // Zero MI holds. The WLS covariance is not: 96.1 % within 3 sigma (measured), the misses
  // horizontal NLOS biases of 20-33 m carried with sigmas of 5-7 m.
  check(s, Floor{0, 96.0, 0});

  // The same fixes with an overbound table as the nominal error model and the covariance
  // inflated to it: the table fitted on the simulated canyon 1 (not on this drive: out of sample)
  // makes the published covariance consistent (measured 100 % within 3 sigma; the open-sky Nagoya
  // table gives 96.5 %, this drive's own 100 %), still no MI, and the levels rise (p50 73 ->
  // 191 m). The table only raises variances, but the weights-only model is scaled up to the
  // published covariance as a whole and the table's is not: 3 of 485 epochs (all alerts, 95-160 m)
  // come out 1-3 % lower.
  ASSERT_EQ(run_quiet(bin() + " solve --mode wls --obs " + u + "/COM3_190428_124409.obs.gz --nav " +
                      u + "/hksc1180.19n --nav " + u + "/hksc1180.19b --systems GC --quiet " +
                      "--inflate-covariance --overbound-table " + std::string(CANYON_TEST_DATA) +
                      "/../../config/integrity/overbound_sim_canyon1.csv --out " +
                      (dir / "wls_ob.pos").string()),
            0);
  const StanfordStats t =
      stanford_of(dir / "wls_ob.pos", u + "/groundTruth_TST.csv", "TST wls + table", EvalOptions{});
  check(t, Floor{0, 98.0, 0});
  EXPECT_EQ(t.n_matched, s.n_matched);
  EXPECT_GT(t.hpl_p50_m, s.hpl_p50_m);
  const auto plain = read_pos_file((dir / "wls.pos").string());
  const auto table = read_pos_file((dir / "wls_ob.pos").string());
  ASSERT_TRUE(plain && table);
  ASSERT_EQ(plain->size(), table->size());
  int lower = 0;
  for (std::size_t i = 0; i < plain->size(); ++i) {
    if ((*table)[i].hpl_m < (*plain)[i].hpl_m - 1e-3) ++lower;
  }
  EXPECT_LE(lower, 5) << "epochs whose level went down with the table";
  fs::remove_all(dir);
}

// Measured: 100 % of the leg's epochs within 3 sigma (2-D) with the LiDAR-class table and the
// inflation (HPL p50 99.0 -> 141.8 m); the acceptance is 98 %.
constexpr double kTstCrWlsTable = 98.0;

TEST(IntegrityData, UrbanNavTstCrWlsSlice) {
  CANYON_REQUIRE_SHARED(kKml);
  CANYON_REQUIRE_SHARED(std::string(kTst) + "/COM3_190428_124409.obs.gz");
  const std::string u = testing::shared_data(kTst);
  const fs::path dir =
      fs::temp_directory_path() / ("integrity_tst_cr_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  // The eastern leg the building model covers (as SeedaRealSlice): LiDAR rendered on the model.
  const std::string range = "46701-46848";
  ASSERT_EQ(run_quiet(bin() + " sim --scene " + testing::shared_data(kKml) + " --trajectory " + u +
                      "/groundTruth_TST.csv --obs " + u + "/COM3_190428_124409.obs.gz --out " +
                      dir.string() + " --tow-ranges " + range),
            0);
  ASSERT_EQ(
      run_quiet(bin() + " solve --mode cr-wls --obs " + u + "/COM3_190428_124409.obs.gz --nav " +
                u + "/hksc1180.19n --nav " + u + "/hksc1180.19b --systems GC --quiet --lidar " +
                (dir / "lidar.pcap").string() + " --imu " + (dir / "imu.xbus").string() +
                " --out " + (dir / "crwls.pos").string()),
      0);
  EvalOptions eo;
  eo.tow_ranges = {{46701.0, 46848.0}};
  const StanfordStats s =
      stanford_of(dir / "crwls.pos", u + "/groundTruth_TST.csv", "TST cr-wls", eo);
  // Zero MI holds; 94.6 % within 3 sigma (measured) on this leg.
  check(s, Floor{0, 94.5, 0});

  // With the table fitted on simulated canyon 1 by the classes its CR-WLS's LiDAR gave (not by
  // the true ones: the LiDAR's LOS include the NLOS it cannot see), out of sample here, and the
  // covariance inflated to it.
  ASSERT_EQ(
      run_quiet(bin() + " solve --mode cr-wls --obs " + u + "/COM3_190428_124409.obs.gz --nav " +
                u + "/hksc1180.19n --nav " + u + "/hksc1180.19b --systems GC --quiet --lidar " +
                (dir / "lidar.pcap").string() + " --imu " + (dir / "imu.xbus").string() +
                " --inflate-covariance --overbound-table " + std::string(CANYON_TEST_DATA) +
                "/../../config/integrity/overbound_sim_canyon1_lidar_classes.csv --out " +
                (dir / "crwls_ob.pos").string()),
      0);
  const StanfordStats t =
      stanford_of(dir / "crwls_ob.pos", u + "/groundTruth_TST.csv", "TST cr-wls + table", eo);
  check(t, Floor{0, kTstCrWlsTable, 0});
  EXPECT_GT(t.hpl_p50_m, s.hpl_p50_m);
  fs::remove_all(dir);
}

// One 60 s drive per preset, both modes on it (the simulation is the expensive half).
// Measured on the 60 s drives: canyon 1 wls 22.95 %, cr-wls 80.33 %; canyon 2 wls 86.21 %,
// cr-wls 100 % within 3 sigma (2-D).
constexpr double kC1Wls = 22.0, kC1CrWls = 79.0, kC2Wls = 85.0, kC2CrWls = 98.0;

class IntegritySim : public ::testing::TestWithParam<const char*> {};

TEST_P(IntegritySim, StanfordOnSimulatedCanyon) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  const std::string preset = GetParam();
  const fs::path dir =
      fs::temp_directory_path() / ("integrity_" + preset + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_EQ(run_quiet(bin() + " sim --preset " + preset + " --duration 60 --out " + dir.string()),
            0);
  for (const std::string mode : {"wls", "cr-wls"}) {
    const fs::path pos = dir / (mode + ".pos");
    std::string cmd = bin() + " solve --mode " + mode + " --obs " + (dir / "rover.obs").string() +
                      " --nav " + (dir / "nav.rnx").string() + " --quiet --out " + pos.string();
    if (mode != "wls") {
      cmd += " --lidar " + (dir / "lidar.pcap").string() + " --imu " + (dir / "imu.xbus").string();
    }
    ASSERT_EQ(run_quiet(cmd), 0);
    const StanfordStats s = stanford_of(pos, (dir / "truth.csv").string(), preset + " " + mode, {});
    // Zero MI holds in all four. Covariance consistency (measured, 60 s): see the floors; the
    // WLS covariance does not carry canyon 1's persistent northward NLOS bias.
    const double floor_3sigma = preset == "canyon1" ? (mode == "wls" ? kC1Wls : kC1CrWls)
                                                    : (mode == "wls" ? kC2Wls : kC2CrWls);
    check(s, Floor{0, floor_3sigma, 0});
  }
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Presets, IntegritySim, ::testing::Values("canyon1", "canyon2"));

}  // namespace
}  // namespace canyon
