// Protection levels on data: the real UrbanNav TST drive (WLS over the whole ground truth,
// CR-WLS on the slice the building model covers), the other real sets with a reference (Nagoya
// static pair: WLS, RTK fixed and float; GSI 2005 baseline: WLS, RTK; TST2 static F9P: WLS; the
// X20P walk from its UBX: WLS; smartLoc Berlin: WLS) and the simulated canyons 1 and 2 (WLS and
// CR-WLS). canyon solve writes the HPL/VPL/integrity columns, canyon eval's Stanford statistics
// (tools/lib/stanford.h) count the misleading-information epochs against the truth.
//
// The acceptance is zero MI (error > HPL on an epoch published as usable) and >= 98 % of
// the epochs within 3 sigma (2-D), with the default configuration: the street overbound table
// compiled in (config/integrity/overbound_sim_canyon1_lidar_classes.csv, fitted on simulated
// canyon 1: out of sample on every real set) as the nominal error model and the covariance
// inflated to it. Each set's first row runs canyon solve with its defaults and asserts that;
// rows with the weights alone (kWeightsAlone) keep the measured floors of the stages' own
// covariances (the README table gives the numbers) so that a regression shows.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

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
  bool need_pl = true;              // some epoch has a protection level
};

StanfordStats stanford_of(const fs::path& pos, const std::string& truth_path,
                          const std::string& label, const EvalOptions& eo, TruthOptions topt = {}) {
  auto recs = read_pos_file(pos.string());
  EXPECT_TRUE(recs) << pos;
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
  if (f.need_pl) {
    EXPECT_GT(s.n_with_pl, 0) << s.label << ": no protection level at all";
  }
  EXPECT_LE(s.mi_h_usable, f.max_mi_usable) << s.label;
  EXPECT_EQ(s.mi_h, 0) << s.label << ": epochs whose horizontal error exceeds their HPL";
  EXPECT_GE(s.within_3sigma_2d_pct, f.min_within_3sigma) << s.label;
  EXPECT_LE(s.n_over_100m - s.n_over_100m_bounded - s.n_over_100m_flagged,
            f.max_unbounded_over_100m)
      << s.label;
}

// The stages' own covariances and levels: no overbound table, no inflation.
constexpr char kWeightsAlone[] = " --overbound-table none --no-inflate-covariance";

constexpr char kTst[] = "urbannav_hk_20190428_tst";
constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";

TEST(IntegrityData, UrbanNavTstWls) {
  CANYON_REQUIRE_SHARED(std::string(kTst) + "/COM3_190428_124409.obs.gz");
  const std::string u = testing::shared_data(kTst);
  const fs::path dir = fs::temp_directory_path() / ("integrity_tst_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string wls = bin() + " solve --mode wls --obs " + u +
                          "/COM3_190428_124409.obs.gz --nav " + u + "/hksc1180.19n --nav " + u +
                          "/hksc1180.19b --systems GC --quiet";
  // The default: the street table (out of sample here) makes the published covariance consistent
  // (measured 100 % within 3 sigma; the open-sky Nagoya table gives 96.5 %, this drive's own
  // 100 %), no MI.
  ASSERT_EQ(run_quiet(wls + " --out " + (dir / "wls.pos").string()), 0);
  const StanfordStats t =
      stanford_of(dir / "wls.pos", u + "/groundTruth_TST.csv", "TST wls", EvalOptions{});
  check(t, Floor{0, 98.0, 0});

  // The weights alone: zero MI holds, the covariance does not (96.1 % within 3 sigma, measured:
  // the misses are horizontal NLOS biases of 20-33 m carried with sigmas of 5-7 m). The table
  // raises the levels (p50 73 -> 191 m); it only raises variances, but the weights-only model is
  // scaled up to the published covariance as a whole and the table's is not: 3 of 485 epochs
  // (all alerts, 95-160 m) come out 1-3 % lower. The positions are the same: only covariances
  // and levels change.
  ASSERT_EQ(run_quiet(wls + kWeightsAlone + " --out " + (dir / "wls_w.pos").string()), 0);
  const StanfordStats s = stanford_of(dir / "wls_w.pos", u + "/groundTruth_TST.csv",
                                      "TST wls, weights alone", EvalOptions{});
  check(s, Floor{0, 96.0, 0});
  EXPECT_EQ(t.n_matched, s.n_matched);
  EXPECT_GT(t.hpl_p50_m, s.hpl_p50_m);
  const auto plain = read_pos_file((dir / "wls_w.pos").string());
  const auto table = read_pos_file((dir / "wls.pos").string());
  ASSERT_TRUE(plain && table);
  ASSERT_EQ(plain->size(), table->size());
  int lower = 0, moved = 0;
  for (std::size_t i = 0; i < plain->size(); ++i) {
    if ((*table)[i].hpl_m < (*plain)[i].hpl_m - 1e-3) ++lower;
    if (((*table)[i].ecef_m - (*plain)[i].ecef_m).norm() > 1e-3) ++moved;
  }
  EXPECT_LE(lower, 5) << "epochs whose level went down with the table";
  EXPECT_EQ(moved, 0) << "epochs whose position changed with the table";
  fs::remove_all(dir);
}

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
  const std::string crwls = bin() + " solve --mode cr-wls --obs " + u +
                            "/COM3_190428_124409.obs.gz --nav " + u + "/hksc1180.19n --nav " + u +
                            "/hksc1180.19b --systems GC --quiet --lidar " +
                            (dir / "lidar.pcap").string() + " --imu " + (dir / "imu.xbus").string();
  EvalOptions eo;
  eo.tow_ranges = {{46701.0, 46848.0}};
  // The default: the street table's rows by the classes canyon's CR-WLS gave on simulated canyon 1
  // (not the true ones: the LiDAR's LOS include the NLOS it cannot see), out of sample here, and
  // the covariance inflated to it: measured 100 % within 3 sigma, no MI.
  ASSERT_EQ(run_quiet(crwls + " --out " + (dir / "crwls.pos").string()), 0);
  const StanfordStats t =
      stanford_of(dir / "crwls.pos", u + "/groundTruth_TST.csv", "TST cr-wls", eo);
  check(t, Floor{0, 98.0, 0});
  // The weights alone: zero MI holds; 94.6 % within 3 sigma (measured) on this leg.
  ASSERT_EQ(run_quiet(crwls + kWeightsAlone + " --out " + (dir / "crwls_w.pos").string()), 0);
  const StanfordStats s =
      stanford_of(dir / "crwls_w.pos", u + "/groundTruth_TST.csv", "TST cr-wls, weights alone", eo);
  check(s, Floor{0, 94.5, 0});
  EXPECT_GT(t.hpl_p50_m, s.hpl_p50_m);
  fs::remove_all(dir);
}

// One 60 s drive per preset, the modes on it (the simulation is the expensive half): WLS, CR-WLS
// and RTK (its float bounded through its own WLS: anchored separation) with the defaults (the
// street table, fitted on simulated canyon 1: in sample for canyon 1, out of sample for canyon 2,
// and the covariance inflated to it), and WLS and RTK with the weights alone. Measured on the
// 60 s drives, within 3 sigma (2-D): with the defaults 100 % for every mode on both presets;
// with the weights alone canyon 1 wls 22.95 %, rtk 0 % (0.2 m sigma, 7 m errors), canyon 2 wls
// 86.21 %, rtk 100 % (47.6 % before the float's correlation factor).
struct SimRun {
  const char* mode;
  bool weights_alone;
  double floor_canyon1, floor_canyon2;
};
constexpr SimRun kSimRuns[] = {
    {"wls", false, 98.0, 98.0}, {"cr-wls", false, 98.0, 98.0}, {"rtk", false, 98.0, 98.0},
    {"wls", true, 22.0, 85.0},  {"rtk", true, 0.0, 45.0},
};

class IntegritySim : public ::testing::TestWithParam<const char*> {};

TEST_P(IntegritySim, StanfordOnSimulatedCanyon) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  const std::string preset = GetParam();
  const fs::path dir =
      fs::temp_directory_path() / ("integrity_" + preset + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_EQ(run_quiet(bin() + " sim --preset " + preset + " --duration 60 --out " + dir.string()),
            0);
  for (const SimRun& run : kSimRuns) {
    const std::string mode = run.mode;
    const fs::path pos = dir / (mode + (run.weights_alone ? "_weights" : "") + ".pos");
    std::string cmd = bin() + " solve --mode " + mode + " --obs " + (dir / "rover.obs").string() +
                      " --nav " + (dir / "nav.rnx").string() + " --quiet --out " + pos.string();
    if (mode == "cr-wls") {
      cmd += " --lidar " + (dir / "lidar.pcap").string() + " --imu " + (dir / "imu.xbus").string();
    } else if (mode == "rtk") {
      cmd += " --base " + (dir / "base.obs").string();
    }
    if (run.weights_alone) cmd += kWeightsAlone;
    ASSERT_EQ(run_quiet(cmd), 0) << cmd;
    std::string label = preset;
    label += " " + mode + (run.weights_alone ? ", weights alone" : "");
    const StanfordStats s = stanford_of(pos, (dir / "truth.csv").string(), label, {});
    // Zero MI holds in every run; the floors are the measured consistency (above).
    check(s, Floor{0, preset == "canyon1" ? run.floor_canyon1 : run.floor_canyon2, 0});
  }
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Presets, IntegritySim, ::testing::Values("canyon1", "canyon2"));

// The other real sets with a reference. Each solves with canyon solve and scores with canyon
// eval's Stanford statistics, as above; the acceptance (0 MI, >= 98 % within 3 sigma) is asserted
// where it holds, and where it does not only what holds is, the row printed (see the comments).

// A scratch folder per test and process.
fs::path scratch(const std::string& name) {
  fs::path dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// canyon solve ARGS into DIR/NAME.pos.
fs::path solve_into(const fs::path& dir, const std::string& name, const std::string& args) {
  fs::path pos = dir / (name + ".pos");
  EXPECT_EQ(run_quiet(bin() + " solve --quiet " + args + " --out " + pos.string()), 0) << args;
  return pos;
}

// The first line of a file, split into words (the MatRTKLIB "lat lon h" position files).
std::vector<std::string> words_of_first_line(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  std::istringstream ss(line);
  std::vector<std::string> w;
  for (std::string t; ss >> t;) w.push_back(t);
  return w;
}

// A RINEX observation header's APPROX POSITION XYZ as "X Y Z" (a static ECEF truth line).
std::string approx_position_xyz(const std::string& obs_path) {
  std::ifstream in(obs_path);
  for (std::string line; std::getline(in, line);) {
    if (line.find("APPROX POSITION XYZ") != std::string::npos) {
      std::istringstream ss(line.substr(0, 60));
      double x = 0, y = 0, z = 0;
      if (ss >> x >> y >> z)
        return std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(z);
    }
    if (line.find("END OF HEADER") != std::string::npos) break;
  }
  return {};
}

void write_text(const fs::path& p, const std::string& text) {
  std::ofstream out(p);
  out << text << "\n";
}

constexpr char kNagoya[] = "matrtklib_static_nagoya_rtk";

TEST(IntegrityData, NagoyaStaticPair) {
  CANYON_REQUIRE_SHARED(std::string(kNagoya) + "/rover.obs.gz");
  const std::string d = testing::shared_data(kNagoya);
  const fs::path dir = scratch("integrity_nagoya");
  const std::string truth = d + "/rover_position.txt";
  const std::string wls = "--mode wls --obs " + d + "/rover.obs.gz --nav " + d + "/base.nav";
  const std::string wls_w = wls + kWeightsAlone;

  // The default: the street table in open sky is conservative (measured 100 % within 3 sigma,
  // HPL p50 85 m on the 22 of 301 epochs with a level; the weights alone 19 m).
  const StanfordStats street = stanford_of(solve_into(dir, "wls", wls), truth, "Nagoya wls", {});
  check(street, Floor{0, 98.0, 0, false});

  // With the weights alone and the canyon priors (1e-3 per unclassified satellite, up to 100x at
  // low elevation and C/N0): with 45 satellites the mass of two or more faults beyond the
  // monitored pairs (2.3e-3) exceeds the unmonitored budget (5e-5), so with pairs alone
  // (fault_groups 0) no epoch gets a level; the fault groups (every pair of 8 azimuth groups)
  // leave only faults in three or more groups unmonitored: 22 of 301 epochs (measured), and every
  // epoch once the prior is 3e-4. The covariance is consistent (measured 100 %).
  const StanfordStats pairs =
      stanford_of(solve_into(dir, "wls_pairs", wls_w + " --integrity-param fault_groups=0"), truth,
                  "Nagoya wls, pairs only", {});
  check(pairs, Floor{0, 98.0, 0, false});
  EXPECT_EQ(pairs.n_with_pl, 0) << "the levels became available: update the README row";
  const StanfordStats plain =
      stanford_of(solve_into(dir, "wls_w", wls_w), truth, "Nagoya wls, weights alone", {});
  check(plain, Floor{0, 98.0, 0});
  EXPECT_GT(plain.n_with_pl, 0);
  const StanfordStats grouped =
      stanford_of(solve_into(dir, "wls_3e4", wls_w + " --integrity-param p_unknown=3e-4"), truth,
                  "Nagoya wls, p_unknown 3e-4", {});
  check(grouped, Floor{0, 98.0, 0});
  EXPECT_EQ(grouped.n_with_pl, grouped.n_matched);

  // ARAIM's open-sky satellite fault prior (P_sat 1e-5, the ISM of Blanch et al. 2015) for the
  // unclassified satellites of this open-sky site: every epoch gets a level (measured HPL p50
  // 13.2 m), no MI, still consistent.
  const StanfordStats araim =
      stanford_of(solve_into(dir, "wls_araim", wls_w + " --integrity-param p_unknown=1e-5"), truth,
                  "Nagoya wls, P_sat 1e-5", {});
  check(araim, Floor{0, 98.0, 0});
  EXPECT_EQ(araim.n_with_pl, araim.n_matched);

  // RTK against the base at its known position (base_position.txt): fixed in every epoch (measured
  // 301/301, error <= 1 cm), the K-sigma level with the wrong-fix probability taken first.
  const std::vector<std::string> b = words_of_first_line(d + "/base_position.txt");
  ASSERT_EQ(b.size(), 3u);
  const std::string rtk = "--mode rtk --obs " + d + "/rover.obs.gz --base " + d +
                          "/base.obs.gz --nav " + d + "/base.nav --base-pos " + b[0] + "," + b[1] +
                          "," + b[2];
  const StanfordStats fixed = stanford_of(solve_into(dir, "rtk", rtk), truth, "Nagoya rtk", {});
  check(fixed, Floor{0, 98.0, 0});

  // The float alone (ratio threshold 100: no epoch fixes). The filter's white-noise sigma shrinks
  // to 1.6 cm N / 2.8 cm U over the 5 minutes while its error stays at 2-8 cm: the 1 Hz code
  // multipath is correlated over tens of seconds and does not average away (89.7 % within 3
  // sigma without the correction, measured). Its published covariance carries the
  // variance-of-the-mean factor of that correlation (integrity.float_correlation_s, 30 s): with
  // the weights alone 100 % (measured; sigma 1-2 cm -> 8-16 cm at the end, 22 s gives 100 % too);
  // with the defaults (the float's covariance also at least its snapshot WLS's street model plus
  // the distance to it: sigma ~11 m, conservative) 100 %.
  const StanfordStats flt = stanford_of(solve_into(dir, "rtk_float", rtk + " --ratio 100"), truth,
                                        "Nagoya rtk float", {});
  check(flt, Floor{0, 98.0, 0});
  const StanfordStats flt_w =
      stanford_of(solve_into(dir, "rtk_float_w", rtk + " --ratio 100" + kWeightsAlone), truth,
                  "Nagoya rtk float, weights alone", {});
  check(flt_w, Floor{0, 98.0, 0});
  // The fixed solutions keep their covariance: the same levels with and without the correction.
  const StanfordStats fixed_off =
      stanford_of(solve_into(dir, "rtk_off", rtk + " --integrity-param float_correlation_s=0"),
                  truth, "Nagoya rtk, no float correction", {});
  EXPECT_EQ(fixed_off.hpl_p50_m, fixed.hpl_p50_m);
  fs::remove_all(dir);
}

// --integrity-param on the bundled Nagoya rover (tests/data): a key of the integrity: section
// changes the monitor (the ARAIM prior gives every epoch a level where the canyon priors with
// pairs alone give none), an unknown key, a non-number or a value outside the key's range is
// refused (rc 2).
TEST(IntegrityData, SolveIntegrityParam) {
  const std::string d = testing::test_data("nagoya_static");
  const fs::path dir = scratch("integrity_param");
  const std::string wls = "--mode wls --obs " + d + "/rover.obs.gz --nav " + d + "/base.nav";
  const std::string truth = d + "/rover_position.txt";
  const StanfordStats plain = stanford_of(
      solve_into(dir, "plain", wls + kWeightsAlone + " --integrity-param fault_groups=0"), truth,
      "plain", {});
  const StanfordStats araim = stanford_of(
      solve_into(dir, "araim", wls + kWeightsAlone + " --integrity-param p_unknown=1e-5"), truth,
      "araim", {});
  EXPECT_EQ(plain.n_with_pl, 0);
  EXPECT_EQ(araim.n_with_pl, araim.n_matched);
  for (const char* bad : {"p_nothing=1e-5", "p_unknown=", "p_unknown=1e-5x", "p_unknown=0.9"}) {
    EXPECT_EQ(run_quiet(bin() + " solve --quiet " + wls + " --integrity-param " + bad + " --out " +
                        (dir / "bad.pos").string()),
              2)
        << bad;
  }
  // --overbound-table: a missing file is refused (rc 2), default and none are the table compiled
  // in and the weights alone.
  EXPECT_EQ(run_quiet(bin() + " solve --quiet " + wls + " --overbound-table " +
                      (dir / "missing.csv").string() + " --out " + (dir / "bad.pos").string()),
            2);
  const StanfordStats by_name =
      stanford_of(solve_into(dir, "by_name", wls + " --overbound-table default"), truth, "d", {});
  const StanfordStats implicit = stanford_of(solve_into(dir, "implicit", wls), truth, "i", {});
  EXPECT_EQ(by_name.hpl_p50_m, implicit.hpl_p50_m);
  EXPECT_EQ(by_name.within_3sigma_2d_pct, implicit.within_3sigma_2d_pct);
  fs::remove_all(dir);
}

constexpr char kGsi[] = "rtklib_gsi_2005_static_baseline";

TEST(IntegrityData, GsiStaticBaseline) {
  CANYON_REQUIRE_SHARED(std::string(kGsi) + "/07590920.05o");
  const std::string d = testing::shared_data(kGsi);
  const fs::path dir = scratch("integrity_gsi");
  // WLS against the rover header's APPROX POSITION (GEONET's coordinates; 0.17 m from rnx2rtkp's
  // static fix below, nothing beside metre-level WLS errors).
  const std::string header_xyz = approx_position_xyz(d + "/07590920.05o");
  ASSERT_FALSE(header_xyz.empty());
  write_text(dir / "header_truth.txt", header_xyz);
  const std::string header_truth = (dir / "header_truth.txt").string();
  const StanfordStats wls = stanford_of(
      solve_into(dir, "wls",
                 "--mode wls --obs " + d + "/07590920.05o --nav " + d + "/07590920.05n"),
      header_truth, "GSI wls", {});
  check(wls, Floor{0, 98.0, 0});

  // RTK: the header point is not good enough a truth for centimetres (against it 112 of 120 fixed
  // epochs are "MI"); the reference is RTKLIB's static solution of the same hour against the same
  // base coordinates (rnx2rtkp -p 3, its last epoch), as rtk_gsi_test takes it.
  if (std::system("command -v rnx2rtkp > /dev/null 2>&1") != 0) {
    fs::remove_all(dir);
    GTEST_SKIP() << "rnx2rtkp (Debian rtklib) not installed: the RTK reference comes from it";
  }
  const std::string base_xyz = approx_position_xyz(d + "/30400920.05o");
  const fs::path rtklib_pos = dir / "rnx2rtkp_static.pos";
  ASSERT_EQ(run_quiet("rnx2rtkp -p 3 -f 2 -m 15 -r " + base_xyz + " -o " + rtklib_pos.string() +
                      " " + d + "/07590920.05o " + d + "/30400920.05o " + d + "/07590920.05n"),
            0);
  const auto ref = read_pos_file(rtklib_pos.string());
  ASSERT_TRUE(ref && !ref->empty());
  ASSERT_EQ(ref->back().q, 1);
  const Eigen::Vector3d x = ref->back().ecef_m;
  write_text(dir / "rtklib_truth.txt",
             std::to_string(x.x()) + " " + std::to_string(x.y()) + " " + std::to_string(x.z()));
  const std::string rtk_args = "--mode rtk --obs " + d + "/07590920.05o --base " + d +
                               "/30400920.05o --nav " + d + "/07590920.05n --freqs 2";
  const fs::path rtk_pos = solve_into(dir, "rtk", rtk_args);
  const StanfordStats rtk =
      stanford_of(rtk_pos, (dir / "rtklib_truth.txt").string(), "GSI rtk", {});
  check(rtk, Floor{0, 98.0, 0});
  const StanfordStats against_header = stanford_of(rtk_pos, header_truth, "GSI rtk vs header", {});
  std::printf("[ integrity ] GSI rtk against the header point: %d of %d epochs err > HPL\n",
              against_header.mi_h, against_header.n_matched);
  fs::remove_all(dir);
}

constexpr char kF9p[] = "hk_20200603_tst_static_f9p";

TEST(IntegrityData, Tst2StaticF9pWls) {
  CANYON_REQUIRE_SHARED(std::string(kF9p) + "/2020_06_03_TST_03.obs.gz");
  const std::string d = testing::shared_data(kF9p);
  const fs::path dir = scratch("integrity_f9p");
  std::string args = "--mode wls --obs " + d + "/2020_06_03_TST_03.obs.gz";
  for (const char* hour : {"c", "d"}) {
    for (const char* sys : {"n", "g", "l", "b"}) {
      args += " --nav " + d + "/hksc155" + hour + ".20" + sys;
    }
  }
  // Zero MI and 100 % within 3 sigma (measured). 97 of 157 epochs get no level (unmonitored
  // multi-fault mass with 30+ satellites at the canyon priors), the other 60 alert (HPL p50 32 m).
  const StanfordStats s =
      stanford_of(solve_into(dir, "wls", args), d + "/groundTruth_TST.csv", "TST2 F9P wls", {});
  check(s, Floor{0, 98.0, 0});
  fs::remove_all(dir);
}

constexpr char kX20p[] = "ubx_x20p_rtklibexplorer_walk";

TEST(IntegrityData, X20pWalkWls) {
  CANYON_REQUIRE_SHARED(std::string(kX20p) + "/gnss_1730.ubx.gz");
  const std::string d = testing::shared_data(kX20p);
  const fs::path dir = scratch("integrity_x20p");
  // Against the reference's fixed epochs. gnss_1730_sf.pos is the receiver's own RTK (its
  // NAV-PVT: 349 fixed / 187 float epochs, the same positions) with hMSL as height (the
  // ellipsoidal one is 21.387 m lower). Horizontally it is 8.3 m (E 6.2, N 5.5) from canyon's WLS,
  // and disjoint satellite sets give the same vector (GPS only 8.4 m, Galileo only 7.9 m, BeiDou
  // only 8.0 m; RTKLIB's single point 8.4 m): the receiver's corrections came with base
  // coordinates ~8 m off, and the set has no base data for an independent RTK. Zero MI holds (HPL
  // p50 136 m, weights alone 30 m); the 2-D consistency (100 % with the default table, whose
  // 13-18 m sigma covers the offset; 3.4 % with the weights alone) measures that offset, not the
  // covariance: not asserted.
  TruthOptions fixed_only;
  fixed_only.pos_max_quality = 1;
  const StanfordStats s =
      stanford_of(solve_into(dir, "wls", "--mode wls --ubx " + d + "/gnss_1730.ubx.gz"),
                  d + "/gnss_1730_sf.pos", "X20P wls", {}, fixed_only);
  std::printf("%s", format_stanford_table({s}, 3).c_str());
  ASSERT_GT(s.n_matched, 0);
  EXPECT_GT(s.n_with_pl, 0);
  EXPECT_EQ(s.mi_h, 0);
  EXPECT_EQ(s.mi_h_usable, 0);
  fs::remove_all(dir);
}

constexpr char kBerlin[] = "smartloc_berlin_potsdamer_platz";

TEST(IntegrityData, SmartLocBerlinWls) {
  CANYON_REQUIRE_SHARED(std::string(kBerlin) + "/Berlin_Potsdamer_Platz.obs.gz");
  const std::string d = testing::shared_data(kBerlin);
  const fs::path dir = scratch("integrity_berlin");
  const std::string obs = d + "/Berlin_Potsdamer_Platz.obs.gz";
  const std::string args = "--mode wls --obs " + obs + " --nav " + d + "/brdc1580.16n --nav " + d +
                           "/brdc1580.16g --systems GR";
  const std::string truth = d + "/Berlin_Potsdamer_Platz_GT.txt.gz";
  TruthOptions t0;  // libRSF time from the first RINEX epoch (truth_test checks the pairing)
  const auto span = read_rinex_obs_span(obs);
  ASSERT_TRUE(span);
  t0.t0 = span->first;
  // The default: the street table fitted on simulated canyon 1 (another street: out of sample)
  // as the nominal model and the covariance inflated to it: zero MI and 100 % within 3 sigma
  // (measured), HPL p50 72 -> 256 m.
  const StanfordStats t = stanford_of(solve_into(dir, "wls", args), truth, "Berlin wls", {}, t0);
  check(t, Floor{0, 98.0, 0});
  // The weights alone: the acceptance is not met. 15 epochs (two bursts, TOW 126766.9-126767.5
  // and 126797.5-126800.3) have errors of 48-60 m beyond their HPL of 45-55 m: five or more NLOS
  // satellites with 10-31 m residuals at once, beyond the single and pair hypotheses; all 15 are
  // published as alerts (none usable). 64.9 % within 3 sigma (measured).
  const StanfordStats s = stanford_of(solve_into(dir, "wls_w", args + kWeightsAlone), truth,
                                      "Berlin wls, weights alone", {}, t0);
  std::printf("%s", format_stanford_table({s}, 3).c_str());
  EXPECT_EQ(s.mi_h_usable, 0);
  EXPECT_GT(t.hpl_p50_m, s.hpl_p50_m);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
