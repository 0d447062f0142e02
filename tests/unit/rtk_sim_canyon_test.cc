// RTK in the simulated canyons 1 and 2 against RTKLIB rnx2rtkp -p 2 run on the same files.
//
// Issue 6's acceptance: canyon's 2D mean <= RTKLIB's and its wrong-fix rate <= RTKLIB's. The
// truth is the simulator's own trajectory (truth.csv), the reference is rnx2rtkp 2.4.3 run here;
// nothing is compared with a value canyon produced before. The two programs output on different
// epochs (RTKLIB reports nothing when its rover code solution fails validation, canyon when fewer
// than 5 satellites are in the DDs), so the means are compared both over each program's own
// epochs and over the epochs both report, and canyon must not buy its mean with availability.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <tuple>

#include "tests/unit/test_data.h"
#include "tools/lib/eval.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

bool run(const std::string& cmd) {
  const int rc = std::system((cmd + " > /dev/null 2>&1").c_str());
  return rc != -1 && WIFEXITED(rc) && WEXITSTATUS(rc) == 0;
}

// The base file's APPROX POSITION XYZ, which canyon also uses (rnx2rtkp would otherwise average
// the base's single-point fixes).
std::string base_xyz(const fs::path& base_obs) {
  std::ifstream f(base_obs);
  std::string line;
  while (std::getline(f, line)) {
    if (line.find("APPROX POSITION XYZ") != std::string::npos) {
      double x = 0, y = 0, z = 0;
      if (std::sscanf(line.c_str(), "%lf %lf %lf", &x, &y, &z) == 3) {
        char buf[96];
        std::snprintf(buf, sizeof(buf), "%.4f %.4f %.4f", x, y, z);
        return buf;
      }
    }
  }
  return "";
}

EvalResult evaluate_file(const fs::path& pos, const Truth& truth, const ObsSpan& span,
                         const std::vector<GnssTime>* common) {
  auto records = read_pos_file(pos.string());
  EXPECT_TRUE(records.ok()) << pos;
  EvalOptions o;
  o.window_start = span.first;
  o.window_end = span.last;
  if (common != nullptr) o.common_with = *common;
  return evaluate(records ? solution_epochs(*records) : std::vector<SolutionEpoch>{}, truth, o);
}

std::vector<GnssTime> epoch_times(const fs::path& pos) {
  std::vector<GnssTime> t;
  auto records = read_pos_file(pos.string());
  if (records)
    for (const PosRecord& r : *records) t.push_back(r.t);
  return t;
}

// Fixed epochs that are wrong: the rate when the program fixed at all, else 0 of 0.
bool wrong_fix_not_worse(const EvalResult& canyon, const EvalResult& rtklib) {
  if (canyon.n_fixed == 0) return true;  // no fix, no wrong fix
  if (rtklib.n_fixed == 0) return canyon.n_wrong_fix == 0;
  return canyon.wrong_fix_rate_pct <= rtklib.wrong_fix_rate_pct;
}

class RtkSimCanyon : public ::testing::TestWithParam<const char*> {};

TEST_P(RtkSimCanyon, NotWorseThanRnx2rtkp) {
  // The presets simulate on the UrbanNav-HK broadcast orbits (GPL, shared data only).
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  if (!run("command -v rnx2rtkp"))
    GTEST_SKIP() << "rnx2rtkp (Debian rtklib) not installed: the comparison runs it";
  const std::string preset = GetParam();
  const fs::path dir =
      fs::temp_directory_path() / ("rtk_sim_" + preset + "_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string canyon = std::string(CANYON_BIN_DIR) + "/canyon";
  // The whole 330 s drive: without LiDAR and IMU the simulation takes well under a second.
  ASSERT_TRUE(run(canyon + " sim --preset " + preset + " --out " + dir.string() +
                  " --no-lidar --no-imu --shared-data " + canyon::testing::shared_data("")))
      << "canyon sim failed";
  const fs::path rover = dir / "rover.obs", base = dir / "base.obs", nav = dir / "nav.rnx";
  // Matched configurations: L1 (the simulator's only carrier), GPS + BDS, 15 deg mask,
  // kinematic, continuous AR with ratio 3, and the same code weight (the simulated receiver is
  // mass-market: 1 m zenith code sigma, RTKLIB's 0.003 m x eratio 333).
  const fs::path canyon_pos = dir / "canyon.pos";
  ASSERT_TRUE(run(canyon + " solve --mode rtk --quiet --obs " + rover.string() + " --base " +
                  base.string() + " --nav " + nav.string() + " --code-sigma 1 --out " +
                  canyon_pos.string()));
  const fs::path conf = dir / "rtkpos.conf";
  std::ofstream(conf) << "pos1-posmode =kinematic\npos1-frequency =l1\npos1-elmask =15\n"
                         "pos1-navsys =33\npos2-armode =continuous\npos2-arthres =3\n"
                         "stats-eratio1 =333\n";
  const std::string xyz = base_xyz(base);
  ASSERT_FALSE(xyz.empty());
  const fs::path rtklib_pos = dir / "rtklib.pos";
  ASSERT_TRUE(run("rnx2rtkp -k " + conf.string() + " -p 2 -f 1 -m 15 -sys G,C -r " + xyz + " -o " +
                  rtklib_pos.string() + " " + rover.string() + " " + base.string() + " " +
                  nav.string()));

  auto truth = read_truth_file((dir / "truth.csv").string(), TruthOptions{});
  ASSERT_TRUE(truth.ok()) << truth.error().message;
  auto span = read_rinex_obs_span(rover.string());
  ASSERT_TRUE(span.ok());
  const EvalResult c = evaluate_file(canyon_pos, *truth, *span, nullptr);
  const EvalResult r = evaluate_file(rtklib_pos, *truth, *span, nullptr);
  const std::vector<GnssTime> rtklib_t = epoch_times(rtklib_pos);
  const EvalResult c_common = evaluate_file(canyon_pos, *truth, *span, &rtklib_t);
  const EvalResult r_common = evaluate_file(rtklib_pos, *truth, *span, &rtklib_t);
  std::printf(
      "%s: canyon 2D mean %.2f m avail %.1f %% fixed %d wrong %d | rnx2rtkp 2D mean %.2f m "
      "avail %.1f %% fixed %d wrong %d | on rnx2rtkp's %d epochs: canyon %.2f m, "
      "rnx2rtkp %.2f m\n",
      preset.c_str(), c.err_2d.mean_m, c.availability_pct, c.n_fixed, c.n_wrong_fix,
      r.err_2d.mean_m, r.availability_pct, r.n_fixed, r.n_wrong_fix, r_common.n_matched,
      c_common.err_2d.mean_m, r_common.err_2d.mean_m);
  ASSERT_GT(c.n_matched, 0);
  ASSERT_GT(r.n_matched, 0);
  EXPECT_LE(c.err_2d.mean_m, r.err_2d.mean_m);
  EXPECT_LE(c_common.err_2d.mean_m, r_common.err_2d.mean_m);
  EXPECT_GE(c.availability_pct, r.availability_pct);
  EXPECT_TRUE(wrong_fix_not_worse(c, r))
      << "canyon " << c.n_wrong_fix << "/" << c.n_fixed << " wrong fixes, rnx2rtkp "
      << r.n_wrong_fix << "/" << r.n_fixed;
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Presets, RtkSimCanyon, ::testing::Values("canyon1", "canyon2"));

// RTK-NE with the NLOS a classifier misses: the simulator's own labels (labels.csv, the truth of
// the simulation) with only the NLOS of excess path > 15 m excluded, as a LiDAR classifier that
// sees the far reflectors and misses the near ones (seed A's LiDAR misses some on canyon 1 as
// well). The kept NLOS bias code and phase by their constant excess paths; at the stops the float
// absorbs them into the ambiguities. Without the code-variance factor in the success rate (the
// stage before it), every canyon-1 fix is wrong at both code sigmas (0.3 m: 2 of 2, 1 m: 7 of 7;
// canyon 2 does not fix either way).
// Whatever the code weight, no fixed epoch may be wrong (> 10 cm 3-D, issue 6's threshold).
class RtkSimCanyonMissedNlos
    : public ::testing::TestWithParam<std::tuple<const char*, const char*>> {};

TEST_P(RtkSimCanyonMissedNlos, NoWrongFixAtAnyCodeSigma) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  const std::string preset = std::get<0>(GetParam());
  const std::string code_sigma = std::get<1>(GetParam());
  const fs::path dir = fs::temp_directory_path() / ("rtk_sim_missed_" + preset + "_" + code_sigma +
                                                    "_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string canyon = std::string(CANYON_BIN_DIR) + "/canyon";
  ASSERT_TRUE(run(canyon + " sim --preset " + preset + " --out " + dir.string() +
                  " --no-lidar --no-imu --shared-data " + canyon::testing::shared_data("")))
      << "canyon sim failed";
  // The labels of the "classifier": NLOS rows with excess_m > 15 (header kept).
  std::ifstream labels_in(dir / "labels.csv");
  std::ofstream labels_out(dir / "missed.csv");
  std::string line;
  int n_kept = 0, n_nlos = 0;
  while (std::getline(labels_in, line)) {
    if (line.rfind("week", 0) == 0) {
      labels_out << line << "\n";
      continue;
    }
    const std::size_t c = line.rfind(',');
    if (line.find(",NLOS,") == std::string::npos || c == std::string::npos) continue;
    ++n_nlos;
    if (std::atof(line.c_str() + c + 1) > 15.0) {
      labels_out << line << "\n";
      ++n_kept;
    }
  }
  labels_out.close();
  ASSERT_GT(n_kept, 0);
  ASSERT_LT(n_kept, n_nlos);  // some NLOS stay in the DDs: the point of the test
  const fs::path rover = dir / "rover.obs";
  const fs::path pos = dir / "canyon.pos";
  ASSERT_TRUE(run(canyon + " solve --mode rtk --quiet --obs " + rover.string() + " --base " +
                  (dir / "base.obs").string() + " --nav " + (dir / "nav.rnx").string() +
                  " --code-sigma " + code_sigma +
                  " --nlos labels:" + (dir / "missed.csv").string() + " --out " + pos.string()));
  auto truth = read_truth_file((dir / "truth.csv").string(), TruthOptions{});
  ASSERT_TRUE(truth.ok()) << truth.error().message;
  auto span = read_rinex_obs_span(rover.string());
  ASSERT_TRUE(span.ok());
  const EvalResult r = evaluate_file(pos, *truth, *span, nullptr);
  std::printf(
      "%s missed NLOS (%d of %d excluded), code sigma %s m: %d epochs, %d fixed, %d wrong\n",
      preset.c_str(), n_kept, n_nlos, code_sigma.c_str(), r.n_matched, r.n_fixed, r.n_wrong_fix);
  ASSERT_GT(r.n_matched, 0);
  EXPECT_EQ(r.n_wrong_fix, 0) << r.n_wrong_fix << " of " << r.n_fixed << " fixes wrong";
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(PresetsAndCodeSigmas, RtkSimCanyonMissedNlos,
                         ::testing::Combine(::testing::Values("canyon1", "canyon2"),
                                            ::testing::Values("0.3", "1")));

}  // namespace
}  // namespace canyon
