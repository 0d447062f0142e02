// canyond's full ladder (RTK-NE -> CR-WLS -> WLS -> hold) on 150 s of the simulated canyon 1 with
// its base.obs, as the main job runs it: against the simulator's truth, the RTK-NE rung's output
// is at least as good in 2D as the CR-WLS ladder alone on the same replay, every epoch is
// published with a quality, and no published RTK fix is wrong (> 10 cm 3-D, the eval library's
// definition). Both ladders run here; no number from an earlier run is compared.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "test_data.h"
#include "text_util.h"
#include "tools/lib/eval.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::slurp;
using testing::text_after;

struct Published {
  std::vector<SolutionEpoch> fixes;  // the GNSS-epoch outputs with a position
  int epochs = 0;                    // solution lines of kind fix / hold / none
  int without_quality = 0;           // of those, lines with no quality or "none"
  int rtk_rung = 0;                  // fixes from the RTK-NE rung
};

Published read_published(const fs::path& json) {
  Published p;
  for (const std::string& l : lines_of(slurp(json))) {
    if (text_after(l, "type") != "solution" || text_after(l, "kind") == "predicted") continue;
    ++p.epochs;
    const std::string quality = text_after(l, "quality");
    if (quality.empty() || quality == "none") ++p.without_quality;
    if (text_after(l, "kind") != "fix") continue;
    if (text_after(l, "step") == "rtk-ne") ++p.rtk_rung;
    SolutionEpoch e;
    e.t = GnssTime::from_week_tow(static_cast<int>(number_after(l, "week")),
                                  number_after(l, "tow_s"));
    e.ecef_m = geo::llh_to_ecef(Eigen::Vector3d(number_after(l, "lat_deg") * M_PI / 180.0,
                                                number_after(l, "lon_deg") * M_PI / 180.0,
                                                number_after(l, "h_m")));
    e.q = quality == "rtk_fixed" ? 1 : quality == "rtk_float" ? 2 : 5;
    p.fixes.push_back(e);
  }
  return p;
}

TEST(RtkCanyon, RtkNeRungAtLeastAsGoodAsCrWlsAndNoWrongFix) {
  const fs::path dir =
      fs::temp_directory_path() / ("canyon_rtk_canyon_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string bin = CANYON_BIN_DIR;
  const fs::path sim = dir / "sim";
  // From a fresh clone: the bundled MIT multi-GNSS nav file and its day, as the main job.
  ASSERT_EQ(std::system((bin + "/canyon sim --preset canyon1 --nav " +
                         testing::test_data("nagoya_static/base.nav") +
                         " --start 2024-06-24T08:10:00 --duration 150 --out " + sim.string() +
                         " >/dev/null 2>&1")
                            .c_str()),
            0);
  ASSERT_TRUE(fs::exists(sim / "base.obs") && fs::exists(sim / "lidar.pcap"));
  // canyond's defaults but for the outputs: no DDS, one output per GNSS epoch, JSON lines.
  auto run_canyond = [&](const std::string& mode) {
    const fs::path config = dir / (mode + ".yaml");
    const fs::path json = dir / (mode + ".jsonl");
    std::ofstream(config) << "estimator:\n  mode: " << mode
                          << "\n  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: false\n"
                             "  json:\n    enabled: true\n    path: "
                          << json.string() << "\n    health: false\n";
    const fs::path err = dir / (mode + ".err");
    EXPECT_EQ(std::system((bin + "/canyond --config " + config.string() + " --replay " +
                           sim.string() + " --fast 2>" + err.string())
                              .c_str()),
              0)
        << slurp(err);
    return read_published(json);
  };
  const Published ladder = run_canyond("auto");
  const Published crwls = run_canyond("cr_wls");

  auto truth = read_truth_file((sim / "truth.csv").string(), TruthOptions{});
  ASSERT_TRUE(truth.ok()) << truth.error().message;
  const EvalResult l = evaluate(ladder.fixes, *truth, EvalOptions{});
  const EvalResult c = evaluate(crwls.fixes, *truth, EvalOptions{});
  std::printf(
      "[ canyon 1 ] ladder: %d epochs, %d from rtk-ne, 2D mean %.3f m, %d fixed, %d wrong | "
      "cr-wls: 2D mean %.3f m\n",
      ladder.epochs, ladder.rtk_rung, l.err_2d.mean_m, l.n_fixed, l.n_wrong_fix, c.err_2d.mean_m);
  ASSERT_GT(ladder.epochs, 140);
  EXPECT_EQ(ladder.without_quality, 0);
  EXPECT_EQ(static_cast<int>(ladder.fixes.size()), ladder.epochs);
  EXPECT_GT(ladder.rtk_rung, ladder.epochs / 2) << "the RTK-NE rung was not the top rung";
  EXPECT_EQ(l.n_wrong_fix, 0);
  EXPECT_LE(l.err_2d.mean_m, c.err_2d.mean_m);
  EXPECT_GE(l.availability_pct, c.availability_pct);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
