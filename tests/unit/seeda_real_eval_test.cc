// canyon eval's --tow-ranges (EvalOptions::tow_ranges): only the epochs a building model covers
// are scored. Every expected number below is counted by hand.
#include <gtest/gtest.h>

#include <cmath>

#include "tools/lib/eval.h"

namespace canyon {
namespace {

// At lat = lon = h = 0 the ENU axes are ECEF +y (east), +z (north), +x (up).
const Eigen::Vector3d kOrigin(6378137.0, 0.0, 0.0);
GnssTime tow(double s) { return GnssTime::from_week_tow(2051, s); }

TEST(SeedaRealEval, TowRangesSelectTruthEpochs) {
  Truth truth;
  truth.format = TruthFormat::kGraphGnssCsv;
  for (int i = 0; i < 20; ++i) truth.epochs.push_back({tow(100.0 + i), kOrigin});  // 100..119
  std::vector<SolutionEpoch> sol;
  for (int i = 0; i < 20; ++i) {
    if (i == 3) continue;  // TOW 103 has no solution
    // u-blox tag 3 ms early; 2D error = i metres east (east is ECEF +y here).
    sol.push_back({tow(99.997 + i), kOrigin + Eigen::Vector3d(0.0, i, 0.0)});
  }
  EvalOptions eo;
  eo.tow_ranges = {{102.0, 104.0}, {110.0, 110.0}};  // TOW 102, 103, 104 and 110
  const EvalResult r = evaluate(sol, truth, eo);
  EXPECT_EQ(r.n_evaluated, 4);
  EXPECT_EQ(r.n_matched, 3);  // 103 missing
  EXPECT_DOUBLE_EQ(r.availability_pct, 75.0);
  // Errors 2, 4, 10 m: mean 16 / 3, max 10.
  EXPECT_NEAR(r.err_2d.mean_m, 16.0 / 3.0, 1e-6);
  EXPECT_NEAR(r.err_2d.max_m, 10.0, 1e-6);
  EXPECT_TRUE(in_tow_ranges(eo, tow(104.49)));
  EXPECT_FALSE(in_tow_ranges(eo, tow(104.5)));
  EXPECT_TRUE(in_tow_ranges(eo, tow(101.5)));
  EXPECT_FALSE(in_tow_ranges(eo, tow(101.49)));
  EXPECT_TRUE(in_tow_ranges(EvalOptions{}, tow(1.0)));
}

TEST(SeedaRealEval, TowRangesWithStaticTruthCountExpectedEpochs) {
  Truth truth;
  truth.is_static = true;
  truth.epochs.push_back({tow(0.0), kOrigin});
  std::vector<SolutionEpoch> sol;
  for (int i = 0; i < 60; ++i) sol.push_back({tow(200.0 + i), kOrigin});  // 1 Hz, 200..259
  EvalOptions eo;
  eo.tow_ranges = {{210.0, 219.0}, {250.0, 270.0}};  // 10 epochs + 250..259 (10) in the window
  const EvalResult r = evaluate(sol, truth, eo);
  EXPECT_EQ(r.n_matched, 20);
  // [209.5, 219.5) holds 10 whole seconds; [249.5, 259] (window end) 10: 20 expected.
  EXPECT_EQ(r.n_evaluated, 20);
}

}  // namespace
}  // namespace canyon
