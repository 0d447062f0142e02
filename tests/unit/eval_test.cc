// Tests of solution/truth matching, availability and error statistics.
#include "tools/lib/eval.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace canyon {
namespace {

// At lat = lon = h = 0 the ENU axes are ECEF +y (east), +z (north), +x (up), so an error of
// (e, n, u) metres is the ECEF offset (u, e, n): every expected error below is worked by hand.
constexpr double kA = 6378137.0;
const Eigen::Vector3d kOrigin(kA, 0.0, 0.0);

Eigen::Vector3d at_enu(double e, double n, double u) { return kOrigin + Eigen::Vector3d(u, e, n); }

GnssTime tow(double s) { return GnssTime::from_week_tow(2051, s); }

Truth truth_1hz(double first_tow, int n) {
  Truth t;
  t.format = TruthFormat::kGraphGnssCsv;
  for (int i = 0; i < n; ++i) t.epochs.push_back({tow(first_tow + i), kOrigin});
  return t;
}

TEST(Eval, StatsByHand) {
  // {1, 2, 3, 4}: mean 2.5; population variance (2.25 + 0.25 + 0.25 + 2.25) / 4 = 1.25;
  // RMS sqrt(30 / 4); p50 at rank 1.5 -> 2.5; p95 at rank 2.85 -> 3 + 0.85 = 3.85.
  const ErrorStats s = compute_stats({4.0, 1.0, 3.0, 2.0});
  EXPECT_DOUBLE_EQ(s.mean_m, 2.5);
  EXPECT_DOUBLE_EQ(s.std_m, std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(s.max_m, 4.0);
  EXPECT_DOUBLE_EQ(s.rms_m, std::sqrt(7.5));
  EXPECT_DOUBLE_EQ(s.p50_m, 2.5);
  EXPECT_NEAR(s.p95_m, 3.85, 1e-12);
  // 1..20: p95 rank 0.95 * 19 = 18.05 -> 19.05 (numpy.percentile(range(1, 21), 95) = 19.05).
  std::vector<double> v;
  for (int i = 1; i <= 20; ++i) v.push_back(i);
  EXPECT_NEAR(compute_stats(v).p95_m, 19.05, 1e-12);
  EXPECT_TRUE(std::isnan(compute_stats({}).mean_m));
}

TEST(Eval, MatchesReceiverTagsAndCountsAvailability) {
  const Truth truth = truth_1hz(100.0, 10);  // TOW 100..109
  std::vector<SolutionEpoch> sol;
  for (int k = 0; k < 10; ++k) {
    if (k == 4 || k == 7) continue;  // two epochs without a solution
    // u-blox-style tag 3 ms early; error (3, 4, 12): 2D 5 m, 3D 13 m.
    sol.push_back({tow(99.997 + k), at_enu(3.0, 4.0, 12.0)});
  }
  const EvalResult r = evaluate(sol, truth, {});
  EXPECT_EQ(r.n_truth, 10);
  EXPECT_EQ(r.n_solution, 8);
  EXPECT_EQ(r.n_evaluated, 10);
  EXPECT_EQ(r.n_matched, 8);
  EXPECT_DOUBLE_EQ(r.availability_pct, 80.0);
  EXPECT_NEAR(r.err_2d.mean_m, 5.0, 1e-6);
  EXPECT_NEAR(r.err_2d.std_m, 0.0, 1e-6);
  EXPECT_NEAR(r.err_3d.max_m, 13.0, 1e-6);
  ASSERT_EQ(r.epochs.size(), 8u);
  EXPECT_EQ(r.epochs.front().t_truth, tow(100.0));
  EXPECT_EQ(r.epochs.front().t_solution, tow(99.997));
  EXPECT_NEAR(r.epochs.front().enu_m.x(), 3.0, 1e-6);
  EXPECT_NEAR(r.epochs.front().enu_m.y(), 4.0, 1e-6);
  EXPECT_NEAR(r.epochs.front().enu_m.z(), 12.0, 1e-6);
}

TEST(Eval, ToleranceAndNearest) {
  const Truth truth = truth_1hz(100.0, 1);
  // 0.3 s away: not the same epoch at the default 0.05 s.
  const std::vector<SolutionEpoch> far = {{tow(100.3), at_enu(1, 0, 0)}};
  EXPECT_EQ(evaluate(far, truth, {}).n_matched, 0);
  EvalOptions wide;
  wide.match_tolerance_s = 0.5;
  EXPECT_EQ(evaluate(far, truth, wide).n_matched, 1);
  // Of 99.98 (error 1 m) and 100.01 (error 2 m) the nearer, 100.01, is used.
  const std::vector<SolutionEpoch> two = {{tow(99.98), at_enu(1, 0, 0)},
                                          {tow(100.01), at_enu(2, 0, 0)}};
  const EvalResult r = evaluate(two, truth, {});
  ASSERT_EQ(r.n_matched, 1);
  EXPECT_NEAR(r.epochs.front().err_2d_m, 2.0, 1e-6);
}

TEST(Eval, WindowDefaultsToSolutionSpan) {
  const Truth truth = truth_1hz(100.0, 10);
  std::vector<SolutionEpoch> late;
  for (int k = 5; k < 10; ++k) late.push_back({tow(100.0 + k), at_enu(1, 0, 0)});
  // Truth 100..104 precede the first solution: outside the default window.
  const EvalResult r = evaluate(late, truth, {});
  EXPECT_EQ(r.n_evaluated, 5);
  EXPECT_DOUBLE_EQ(r.availability_pct, 100.0);
  // With the observation span as the window, the missing start is charged.
  EvalOptions o;
  o.window_start = tow(100.0);
  o.window_end = tow(109.0);
  const EvalResult w = evaluate(late, truth, o);
  EXPECT_EQ(w.n_evaluated, 10);
  EXPECT_DOUBLE_EQ(w.availability_pct, 50.0);
}

TEST(Eval, CommonWithRestrictsEpochs) {
  const Truth truth = truth_1hz(100.0, 10);
  std::vector<SolutionEpoch> sol;
  for (int k = 0; k < 10; ++k) sol.push_back({tow(100.0 + k), at_enu(k, 0, 0)});
  EvalOptions o;
  o.common_with = std::vector<GnssTime>{tow(102.002), tow(105.0), tow(200.0)};
  const EvalResult r = evaluate(sol, truth, o);
  EXPECT_EQ(r.n_evaluated, 2);
  EXPECT_EQ(r.n_matched, 2);
  EXPECT_NEAR(r.err_2d.mean_m, (2.0 + 5.0) / 2.0, 1e-6);
}

TEST(Eval, StaticTruthExpectsEveryEpochAtTheNominalRate) {
  Truth truth;
  truth.is_static = true;
  truth.epochs.push_back({GnssTime{}, kOrigin});
  std::vector<SolutionEpoch> sol;
  for (int k = 0; k < 10; ++k) {
    if (k == 5) continue;
    sol.push_back({tow(1000.0 + k), at_enu(0, 2, 0)});
  }
  // 1000..1009 at 1 Hz: 10 expected, 9 present.
  const EvalResult r = evaluate(sol, truth, {});
  EXPECT_EQ(r.n_evaluated, 10);
  EXPECT_EQ(r.n_matched, 9);
  EXPECT_DOUBLE_EQ(r.availability_pct, 90.0);
  EXPECT_NEAR(r.err_2d.rms_m, 2.0, 1e-6);
}

TEST(Eval, EmptySolutionHasZeroAvailability) {
  const EvalResult r = evaluate({}, truth_1hz(100.0, 4), {});
  EXPECT_EQ(r.n_evaluated, 4);
  EXPECT_EQ(r.n_matched, 0);
  EXPECT_DOUBLE_EQ(r.availability_pct, 0.0);
  EXPECT_TRUE(std::isnan(r.err_2d.mean_m));
  const std::string json = format_eval_json({r});
  EXPECT_NE(json.find("\"mean_m\":null"), std::string::npos) << json;
}

TEST(Eval, TableAndJson) {
  const Truth truth = truth_1hz(100.0, 2);
  std::vector<SolutionEpoch> sol = {{tow(100.0), at_enu(3, 4, 0)}, {tow(101.0), at_enu(3, 4, 0)}};
  EvalResult a = evaluate(sol, truth, {});
  a.label = "canyon-wls";
  EvalResult b = evaluate({sol.front()}, truth, {});
  b.label = "rtklib \"spp\"";
  const std::string table = format_eval_table({a, b});
  // Header + two rows, each row starting with its label.
  EXPECT_EQ(std::count(table.begin(), table.end(), '\n'), 3);
  EXPECT_NE(table.find("\ncanyon-wls "), std::string::npos) << table;
  EXPECT_NE(table.find("100.00"), std::string::npos);
  EXPECT_NE(table.find("   5.000"), std::string::npos);
  const std::string json = format_eval_json({a, b});
  EXPECT_NE(json.find("\"label\":\"canyon-wls\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"label\":\"rtklib \\\"spp\\\"\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"availability_pct\":100.0000"), std::string::npos) << json;
  EXPECT_NE(json.find("\"p95_m\":5.0000"), std::string::npos) << json;
  const std::string csv = format_epoch_errors_csv(a);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "week,tow_truth,tow_solution,e_m,n_m,u_m,err_2d_m,err_3d_m");
  EXPECT_NE(csv.find("2051,100.000,100.000,3.0000,4.0000,0.0000,5.0000,5.0000"), std::string::npos)
      << csv;
}

TEST(Eval, SolutionEpochsFromPosRecords) {
  PosRecord r;
  r.t = tow(5.0);
  r.ecef_m = kOrigin;
  const std::vector<SolutionEpoch> s = solution_epochs({r, r});
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[1].t, tow(5.0));
  EXPECT_EQ(s[1].ecef_m, kOrigin);
}

}  // namespace
}  // namespace canyon
