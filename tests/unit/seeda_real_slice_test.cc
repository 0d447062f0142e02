// Seed A on a short slice of the real UrbanNav-HK TST drive: canyon sim --scene (LiDAR and AHRS
// from the PolyU building model along the real ground truth) -> canyon solve wls / cr-wls on the
// real u-blox observations -> canyon eval's library against the real ground truth.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "tests/unit/test_data.h"
#include "tests/unit/text_util.h"
#include "tools/lib/eval.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
constexpr char kDir[] = "urbannav_hk_20190428_tst";
// 30 epochs of the eastern leg the model covers (TOW 46701-46848), the car moving at 5.5-8.3
// m/s between buildings on both sides; the simulator adds its 3 s lead-in of scans before them.
constexpr char kRange[] = "46801-46830";

using testing::run_quiet;

EvalResult eval_slice(const fs::path& pos, const std::string& truth_csv) {
  auto recs = read_pos_file(pos.string());
  EXPECT_TRUE(recs) << pos;
  TruthOptions topt;
  if (recs && !recs->empty()) topt.reference_time = recs->front().t;
  auto truth = read_truth_file(truth_csv, topt);
  EXPECT_TRUE(truth) << truth_csv;
  if (!recs || !truth) return {};
  EvalOptions eo;
  eo.tow_ranges = {{46801.0, 46830.0}};
  return evaluate(solution_epochs(*recs), *truth, eo);
}

TEST(SeedaRealSlice, CrWlsBeatsWlsOnRealObservations) {
  CANYON_REQUIRE_SHARED(kKml);
  CANYON_REQUIRE_SHARED(std::string(kDir) + "/COM3_190428_124409.obs.gz");
  const std::string u = testing::shared_data(kDir);
  const std::string bin = std::string(CANYON_BIN_DIR) + "/canyon";
  const fs::path dir =
      fs::temp_directory_path() / ("canyon_seeda_real_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(run_quiet(bin + " sim --scene " + testing::shared_data(kKml) + " --trajectory " + u +
                      "/groundTruth_TST.csv --obs " + u + "/COM3_190428_124409.obs.gz --out " +
                      dir.string() + " --tow-ranges " + kRange),
            0);
  const std::string common = " --obs " + u + "/COM3_190428_124409.obs.gz --nav " + u +
                             "/hksc1180.19n --nav " + u + "/hksc1180.19b --systems GC";
  // Plain wls gives the same fixes with or without the LiDAR (it classifies without aiding).
  ASSERT_EQ(run_quiet(bin + " solve --mode wls --out " + (dir / "wls.pos").string() + common), 0);
  ASSERT_EQ(run_quiet(bin + " solve --mode cr-wls --out " + (dir / "crwls.pos").string() + common +
                      " --lidar " + (dir / "lidar.pcap").string() + " --imu " +
                      (dir / "imu.xbus").string()),
            0);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string truth = u + "/groundTruth_TST.csv";
  const EvalResult wls = eval_slice(dir / "wls.pos", truth);
  const EvalResult cr = eval_slice(dir / "crwls.pos", truth);
  std::printf(
      "real slice TOW %s: wls 2D mean %.2f m, cr-wls %.2f m (%.2f x), avail %.1f / %.1f %%, "
      "%.1f s\n",
      kRange, wls.err_2d.mean_m, cr.err_2d.mean_m, cr.err_2d.mean_m / wls.err_2d.mean_m,
      wls.availability_pct, cr.availability_pct, secs);
  ASSERT_EQ(wls.n_evaluated, 30);
  ASSERT_EQ(cr.n_evaluated, 30);
  EXPECT_DOUBLE_EQ(wls.availability_pct, 100.0);
  EXPECT_DOUBLE_EQ(cr.availability_pct, 100.0);
  EXPECT_LT(cr.err_2d.mean_m, wls.err_2d.mean_m);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
