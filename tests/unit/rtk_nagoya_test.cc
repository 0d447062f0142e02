// RTK on MatRTKLIB's Nagoya static pair (1 m baseline, open sky), processed kinematic.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>

#include "tests/unit/rtk_test_support.h"
#include "tests/unit/test_data.h"

namespace canyon::rtk {
namespace {

using testing::llh_deg_to_ecef;

TEST(RtkNagoya, AllEpochsFixedMillimetres) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  const std::string dir = canyon::testing::shared_data("matrtklib_static_nagoya_rtk/");
  const RinexObsFile rover = testing::load_obs(dir + "rover.obs.gz");
  const RinexObsFile base = testing::load_obs(dir + "base.obs.gz");
  const EphemerisStore eph(testing::load_nav(dir + "base.nav"));
  const Eigen::Vector3d base_pos = testing::read_position_file(dir + "base_position.txt");
  const Eigen::Vector3d truth = testing::read_position_file(dir + "rover_position.txt");
  ASSERT_EQ(rover.epochs.size(), 301u);

  const std::vector<testing::RtkEpoch> sol =
      testing::run_rtk(rover, base, eph, base_pos, RtkOptions{});
  ASSERT_EQ(sol.size(), 301u);
  int fixed = 0;
  double sum_2d = 0.0, max_2d = 0.0;
  for (const auto& e : sol) {
    if (e.q == RtkQuality::kFixed) ++fixed;
    const Eigen::Vector3d enu = geo::ecef_to_enu(e.ecef_m, truth);
    const double e2 = std::hypot(enu.x(), enu.y());
    sum_2d += e2;
    max_2d = std::max(max_2d, e2);
  }
  const double mean_2d = sum_2d / sol.size();
  std::printf("nagoya: %d/%zu fixed, 2D mean %.4f m, max %.4f m\n", fixed, sol.size(), mean_2d,
              max_2d);
  // Issue 6 acceptance: 100 % fixed, 2D mean <= 5 mm against rover_position.txt.
  EXPECT_EQ(fixed, 301);
  EXPECT_LE(mean_2d, 0.005);
  // Instantaneous AR works on this set (RTKLIB's rover_rtk.pos is fixed from its first epoch).
  EXPECT_EQ(sol.front().q, RtkQuality::kFixed);
}

// L1 only (GPS/GAL/BDS/QZS single-frequency) still fixes on a 1 m baseline, if not at once.
TEST(RtkNagoya, SingleFrequencyFixes) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  const std::string dir = canyon::testing::shared_data("matrtklib_static_nagoya_rtk/");
  const RinexObsFile rover = testing::load_obs(dir + "rover.obs.gz");
  const RinexObsFile base = testing::load_obs(dir + "base.obs.gz");
  const EphemerisStore eph(testing::load_nav(dir + "base.nav"));
  const Eigen::Vector3d truth = testing::read_position_file(dir + "rover_position.txt");
  RtkOptions o;
  o.frequencies = 1;
  const auto sol =
      testing::run_rtk(rover, base, eph, testing::read_position_file(dir + "base_position.txt"), o);
  int fixed = 0;
  double worst_fixed_3d = 0.0;
  for (const auto& e : sol) {
    if (e.q != RtkQuality::kFixed) continue;
    ++fixed;
    worst_fixed_3d = std::max(worst_fixed_3d, (e.ecef_m - truth).norm());
  }
  std::printf("nagoya L1: %d/%zu fixed, worst fixed 3D %.4f m\n", fixed, sol.size(),
              worst_fixed_3d);
  EXPECT_GE(fixed, 290);
  EXPECT_LT(worst_fixed_3d, 0.03);
}

// Without a base the stage reports the code-only fix (quality single), but only with GDOP up to
// max_single_gdop: with the limit at the median GDOP of the drive, exactly the epochs above it
// become no solution (singular_geometry), the others stay single with the same position.
TEST(RtkNagoya, SingleFallbackHonoursTheGdopLimit) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  const std::string dir = canyon::testing::shared_data("matrtklib_static_nagoya_rtk/");
  const RinexObsFile rover = testing::load_obs(dir + "rover.obs.gz");
  const EphemerisStore eph(testing::load_nav(dir + "base.nav"));
  auto run = [&](const RtkOptions& o, std::vector<PositionSolution>* sols,
                 std::vector<RtkQuality>* q) {
    RtkStage stage(o);
    PositionSolution sol;
    for (const ObsEpoch& e : rover.epochs) {
      EpochContext ctx;
      ctx.rover = &e;
      ctx.ephemerides = &eph;
      stage.process(ctx, &sol);
      sols->push_back(sol);
      q->push_back(stage.info().quality);
    }
  };
  std::vector<PositionSolution> open_sky, limited;
  std::vector<RtkQuality> q_open, q_limited;
  run(RtkOptions{}, &open_sky, &q_open);
  std::vector<double> gdop;
  for (std::size_t i = 0; i < open_sky.size(); ++i) {
    ASSERT_EQ(open_sky[i].status, SolutionStatus::kOk) << i;
    ASSERT_EQ(q_open[i], RtkQuality::kSingle) << i;
    ASSERT_LE(open_sky[i].gdop, 30.0) << i;
    gdop.push_back(open_sky[i].gdop);
  }
  std::vector<double> sorted = gdop;
  std::sort(sorted.begin(), sorted.end());
  RtkOptions o;
  o.max_single_gdop = sorted[sorted.size() / 2];
  ASSERT_GT(o.max_single_gdop, 1.0);
  ASSERT_LT(sorted.front(), o.max_single_gdop);
  ASSERT_GT(sorted.back(), o.max_single_gdop);
  run(o, &limited, &q_limited);
  int rejected = 0;
  for (std::size_t i = 0; i < limited.size(); ++i) {
    if (gdop[i] > o.max_single_gdop) {
      ++rejected;
      EXPECT_EQ(limited[i].status, SolutionStatus::kSingular) << i;
      EXPECT_EQ(q_limited[i], RtkQuality::kNone) << i;
    } else {
      EXPECT_EQ(limited[i].status, SolutionStatus::kOk) << i;
      EXPECT_EQ(q_limited[i], RtkQuality::kSingle) << i;
      EXPECT_EQ(limited[i].ecef_m, open_sky[i].ecef_m) << i;
    }
  }
  EXPECT_GT(rejected, 0);
}

}  // namespace
}  // namespace canyon::rtk
