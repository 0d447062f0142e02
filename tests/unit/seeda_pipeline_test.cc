// Seed A end to end on a short simulated drive: canyon sim (canyon1 geometry, 30 s) -> canyon
// solve --mode wls / cr-wls with the LiDAR pcap and Xsens stream -> truth and labels scoring.
// The truth is the simulator's (analytic geometry, independent of core/lidar and core/nlos).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "tests/unit/pos_eval_util.h"
#include "tests/unit/test_data.h"
#include "tests/unit/text_util.h"
#include "tools/lib/eval.h"
#include "tools/lib/nlos_eval.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

using testing::run_quiet;

TEST(SeedaPipeline, ShortCanyonDriveCrWlsBeatsWls) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  const std::string bin = std::string(CANYON_BIN_DIR) + "/canyon";
  const fs::path dir = fs::temp_directory_path() / ("seeda_pipeline_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_EQ(run_quiet(bin + " sim --preset canyon1 --duration 60 --out " + dir.string()), 0);
  const std::string common = " --obs " + (dir / "rover.obs").string() + " --nav " +
                             (dir / "nav.rnx").string() + " --lidar " +
                             (dir / "lidar.pcap").string() + " --imu " +
                             (dir / "imu.xbus").string() + " --quiet";
  ASSERT_EQ(run_quiet(bin + " solve --mode wls --out " + (dir / "wls.pos").string() + common), 0);
  ASSERT_EQ(run_quiet(bin + " solve --mode cr-wls --out " + (dir / "crwls.pos").string() +
                      " --sat-log " + (dir / "crwls_sats.csv").string() + common),
            0);

  const EvalResult wls = testing::eval_pos(dir / "wls.pos", dir / "truth.csv");
  const EvalResult cr = testing::eval_pos(dir / "crwls.pos", dir / "truth.csv");
  ASSERT_GT(wls.n_evaluated, 55);
  EXPECT_DOUBLE_EQ(cr.availability_pct, 100.0);
  // Seed A's claim: correcting and re-weighting NLOS beats plain WLS in the canyon.
  EXPECT_LT(cr.err_2d.mean_m, 0.85 * wls.err_2d.mean_m)
      << "wls " << wls.err_2d.mean_m << " m, cr-wls " << cr.err_2d.mean_m << " m";

  auto nl = evaluate_nlos_files((dir / "labels.csv").string(), (dir / "crwls_sats.csv").string());
  ASSERT_TRUE(nl) << nl.error().message;
  EXPECT_GT(nl->matched, 100u);
  // The HDL-32E sees facades above ~4 m only from tens of metres away, so the 50-70 deg NLOS of
  // this 22 m x 35 m canyon stay undetected (measured: recall 0 above 50 deg, ~0.6 at 30-50 deg
  // with the default 40 x 2 m keyframe window); what is detected must be right.
  EXPECT_GE(nl->precision, 0.9) << format_nlos_eval(*nl, "cr-wls");
  EXPECT_GE(nl->recall, 0.35) << format_nlos_eval(*nl, "cr-wls");
  fs::remove_all(dir);
}

// Seed A's claims 1 and 4 end to end: `canyon solve --mode cr-wls --lio` runs the LiDAR-inertial
// odometry on the same pcap and Xsens stream, each CR-WLS fix updating the map's offset, and
// outputs the LIO's position: on 90 s of canyon 1 it must beat the CR-WLS fixes it is fed.
TEST(SeedaPipeline, LioFedBackByCrWlsBeatsCrWls) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  const std::string bin = std::string(CANYON_BIN_DIR) + "/canyon";
  const fs::path dir = fs::temp_directory_path() / ("seeda_lio_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_EQ(run_quiet(bin + " sim --preset canyon1 --duration 90 --out " + dir.string()), 0);
  const std::string common = " --mode cr-wls --obs " + (dir / "rover.obs").string() + " --nav " +
                             (dir / "nav.rnx").string() + " --lidar " +
                             (dir / "lidar.pcap").string() + " --imu " +
                             (dir / "imu.xbus").string() + " --quiet";
  ASSERT_EQ(run_quiet(bin + " solve --out " + (dir / "crwls.pos").string() + common), 0);
  ASSERT_EQ(run_quiet(bin + " solve --lio --out " + (dir / "lio.pos").string() + common), 0);
  const EvalResult cr = testing::eval_pos(dir / "crwls.pos", dir / "truth.csv");
  const EvalResult lio = testing::eval_pos(dir / "lio.pos", dir / "truth.csv");
  std::printf(
      "[ seed a lio ] canyon 1, 90 s: CR-WLS %.2f m 2-D mean (max %.2f), LIO fed by it %.2f m "
      "(max %.2f)\n",
      cr.err_2d.mean_m, cr.err_2d.max_m, lio.err_2d.mean_m, lio.err_2d.max_m);
  ASSERT_GT(lio.n_evaluated, 85);
  EXPECT_DOUBLE_EQ(lio.availability_pct, 100.0);
  EXPECT_LT(lio.err_2d.mean_m, 0.95 * cr.err_2d.mean_m);
  EXPECT_LE(lio.err_2d.max_m, cr.err_2d.max_m);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
