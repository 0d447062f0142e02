// Seed-A tooling without the simulator: NLOS scoring against labels (hand-counted cases) and the
// parameter-file loader's errors.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "config/seeda_config.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/nlos_eval.h"

namespace canyon {
namespace {

// Labels: 2 epochs x 3 satellites. Truth NLOS: G01@0 (excess 20), G01@1 (excess 22), C05@1
// (excess 30). MULTIPATH has a direct path, so it is a negative.
constexpr char kLabels[] =
    "week,tow,sat,class,excess_m\n"
    "2050,100.000,G01,NLOS,20.000\n"
    "2050,100.000,G02,LOS,0.000\n"
    "2050,100.000,C05,MULTIPATH,4.000\n"
    "2050,101.000,G01,NLOS,22.000\n"
    "2050,101.000,G02,LOS,0.000\n"
    "2050,101.000,C05,NLOS,30.000\n";

// Sat log, columns shuffled and extra: G01@0 CNLOS 21.5 (TP, err 1.5), G02@0 LOS (TN), C05@0
// FNLOS (FP), G01@1 CNLOS 25 (TP, err 3), G02@1 UNKNOWN (not scored), C05@1 LOS (FN),
// G03@1 LOS (no label: unlabelled).
constexpr char kSatLog[] =
    "week,tow,sat,el_deg,class,delay_m\n"
    "2050,100.001,G01,40,CNLOS,21.500\n"
    "2050,100.001,G02,60,LOS,\n"
    "2050,100.001,C05,30,FNLOS,\n"
    "2050,101.001,G01,40,CNLOS,25.000\n"
    "2050,101.001,G02,60,UNKNOWN,\n"
    "2050,101.001,C05,30,LOS,\n"
    "2050,101.001,G03,50,LOS,\n";

TEST(SeedaEval, CountsMatchHandTally) {
  auto r = evaluate_nlos(kLabels, kSatLog);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->matched, 5u);
  EXPECT_EQ(r->unclassified, 1u);
  EXPECT_EQ(r->unlabelled, 1u);
  EXPECT_EQ(r->tp, 2u);
  EXPECT_EQ(r->fp, 1u);
  EXPECT_EQ(r->fn, 1u);
  EXPECT_EQ(r->tn, 1u);
  EXPECT_DOUBLE_EQ(r->precision, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(r->recall, 2.0 / 3.0);
  EXPECT_EQ(r->cnlos_true_nlos, 2u);
  EXPECT_DOUBLE_EQ(r->cnlos_delay_err_median_m, (1.5 + 3.0) / 2.0);
}

TEST(SeedaEval, MergePoolsCountsAndErrors) {
  std::vector<double> e1, e2;
  auto a = evaluate_nlos(kLabels, kSatLog, NlosEvalOptions{}, &e1);
  auto b = evaluate_nlos(kLabels, kSatLog, NlosEvalOptions{}, &e2);
  ASSERT_TRUE(a && b);
  const NlosEvalResult m = merge_nlos_results({*a, *b}, {e1, e2});
  EXPECT_EQ(m.tp, 4u);
  EXPECT_EQ(m.cnlos_true_nlos, 4u);
  EXPECT_DOUBLE_EQ(m.cnlos_delay_err_median_m, 2.25);
}

TEST(SeedaEval, MissingColumnIsAnError) {
  auto r = evaluate_nlos(kLabels, "week,tow,sat,el_deg\n2050,100,G01,40\n");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("class"), std::string::npos);
}

TEST(SeedaConfig, DefaultsAreUrbanNavExtrinsic) {
  auto c = parse_seeda_config("", "t.yaml");
  ASSERT_TRUE(c) << c.error().message;
  // extrinsic.yaml body_T_LiDAR: LiDAR x axis = body y, 0.28 m below.
  EXPECT_NEAR(c->body_T_lidar.translation().z(), -0.28, 1e-12);
  EXPECT_NEAR((c->body_T_lidar.rotation() * Eigen::Vector3d::UnitX()).y(), 1.0, 1e-6);
}

TEST(SeedaConfig, ReadsSectionsAndRejectsBadInput) {
  auto ok = parse_seeda_config(
      "nlos:\n  step_m: 0.5\nlidar:\n  map: {}\nextrinsic:\n  body_T_lidar: [1,0,0,0, 0,1,0,0, "
      "0,0,1,0.5, 0,0,0,1]\n",
      "t.yaml");
  ASSERT_TRUE(ok) << ok.error().message;
  EXPECT_DOUBLE_EQ(ok->nlos.step_m, 0.5);
  EXPECT_DOUBLE_EQ(ok->body_T_lidar.translation().z(), 0.5);

  auto unknown = parse_seeda_config("nlos:\n  stepp_m: 0.5\n", "t.yaml");
  ASSERT_FALSE(unknown);
  EXPECT_NE(unknown.error().message.find("nlos.stepp_m: unknown key"), std::string::npos)
      << unknown.error().message;
  EXPECT_NE(unknown.error().message.find("t.yaml:2:"), std::string::npos);

  auto range = parse_seeda_config("nlos:\n  step_m: -1\n", "t.yaml");
  ASSERT_FALSE(range);
  EXPECT_NE(range.error().message.find("nlos.step_m: -1 outside"), std::string::npos)
      << range.error().message;

  auto section = parse_seeda_config("nloss: {}\n", "t.yaml");
  ASSERT_FALSE(section);
  auto matrix = parse_seeda_config("extrinsic:\n  body_T_lidar: [1, 2, 3]\n", "t.yaml");
  ASSERT_FALSE(matrix);
  EXPECT_NE(matrix.error().message.find("16 numbers"), std::string::npos);
}

// RTK-IG's robust options are configuration (canyond and `canyon solve` build RTK-IG through
// seeda_rtk_ig_options from the same file): the rtk_ig section reaches the window's options, and a
// value outside its range or an unknown loss names the key, the value and what is allowed.
TEST(SeedaConfig, RtkIgSectionReachesTheWindowAndRejectsBadValues) {
  auto ok = parse_seeda_config(
      "rtk_ig:\n  robust_loss: huber\n  robust_threshold: 1.5\n  gate_false_alarm: 0\n"
      "  exclude_wls_fde: 0\n  code_variance_weighted: 0\n",
      "t.yaml");
  ASSERT_TRUE(ok) << ok.error().message;
  const fusion::RtkIgOptions o =
      seeda_rtk_ig_options(*ok, rtk::RtkOptions{}, Eigen::Vector3d::Zero(), 0.03);
  EXPECT_EQ(o.window.gnss_robust_loss, RobustLoss::kHuber);
  EXPECT_DOUBLE_EQ(o.window.gnss_robust_threshold, 1.5);
  EXPECT_DOUBLE_EQ(o.window.gnss_gate_false_alarm, 0.0);
  EXPECT_FALSE(o.exclude_wls_fde);
  EXPECT_FALSE(o.window.ar_code_variance_weighted);
  // Without the section: the window's own defaults.
  const fusion::RtkIgOptions d = seeda_rtk_ig_options(
      *parse_seeda_config("", "t.yaml"), rtk::RtkOptions{}, Eigen::Vector3d::Zero(), 0.03);
  EXPECT_EQ(d.window.gnss_robust_loss, fusion::WindowOptions{}.gnss_robust_loss);
  EXPECT_DOUBLE_EQ(d.window.gnss_gate_false_alarm, fusion::WindowOptions{}.gnss_gate_false_alarm);
  EXPECT_TRUE(d.exclude_wls_fde);
  EXPECT_TRUE(d.window.ar_code_variance_weighted);

  auto range = parse_seeda_config("rtk_ig:\n  gate_false_alarm: 0.7\n", "t.yaml");
  ASSERT_FALSE(range);
  EXPECT_NE(range.error().message.find("t.yaml:2:"), std::string::npos) << range.error().message;
  EXPECT_NE(range.error().message.find("rtk_ig.gate_false_alarm: 0.7 outside [0, 0.5]"),
            std::string::npos)
      << range.error().message;
  auto whole = parse_seeda_config("rtk_ig:\n  exclude_wls_fde: 0.5\n", "t.yaml");
  ASSERT_FALSE(whole);
  EXPECT_NE(whole.error().message.find("rtk_ig.exclude_wls_fde: 0.5 is not a whole number"),
            std::string::npos)
      << whole.error().message;
  auto loss = parse_seeda_config("rtk_ig:\n  robust_loss: tukey\n", "t.yaml");
  ASSERT_FALSE(loss);
  EXPECT_NE(loss.error().message.find("rtk_ig.robust_loss: 'tukey' is not none, huber or cauchy"),
            std::string::npos)
      << loss.error().message;
  auto unknown = parse_seeda_config("rtk_ig:\n  gate: 0.01\n", "t.yaml");
  ASSERT_FALSE(unknown);
  EXPECT_NE(unknown.error().message.find("rtk_ig.gate: unknown key"), std::string::npos)
      << unknown.error().message;
}

}  // namespace
}  // namespace canyon
