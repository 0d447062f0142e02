// rtk::SdFrontEnd on the Nagoya static pair (real bytes): the lock bookkeeping RtkStage and the
// fusion window share. New signals restart, settled ones do not; an LLI slip flag on one rover
// signal restarts that signal alone; restart() (a consumer's innovation gate) makes a signal fresh
// again for reference_min_lock_epochs epochs; an NLOS-classified satellite leaves the SDs, is
// listed as dropped, and restarts when it returns.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <vector>

#include "core/gnss/rtk/sd_front_end.h"
#include "tests/unit/rtk_test_support.h"
#include "tests/unit/test_data.h"

namespace canyon::rtk {
namespace {

struct Pair {
  RinexObsFile rover, base;
  NavData nav;
  Eigen::Vector3d base_pos, rover_pos;
};

Eigen::Vector3d position_file(const std::string& path) {
  std::ifstream in(path);
  std::array<double, 3> llh{};
  for (double& v : llh) in >> v;
  EXPECT_FALSE(in.fail()) << path;
  return testing::llh_deg_to_ecef(llh[0], llh[1], llh[2]);
}

const SingleDifference* find_sd(std::span<const SingleDifference> sd, SatId sat, int slot) {
  for (const SingleDifference& s : sd)
    if (s.sat == sat && s.slot == slot) return &s;
  return nullptr;
}

TEST(SdFrontEnd, NagoyaLocksSlipsRestartsAndExclusion) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  const std::string dir = canyon::testing::shared_data("matrtklib_static_nagoya_rtk/");
  RinexObsFile rover = testing::load_obs(dir + "rover.obs.gz");
  const RinexObsFile base = testing::load_obs(dir + "base.obs.gz");
  const EphemerisStore eph(testing::load_nav(dir + "base.nav"));
  const Eigen::Vector3d base_pos = position_file(dir + "base_position.txt");
  const Eigen::Vector3d rover_pos = position_file(dir + "rover_position.txt");
  ASSERT_GT(rover.epochs.size(), 60u);
  const RtkOptions ro;
  SdFrontEnd front(sd_front_end_options(ro));
  BaseStation station;
  station.ecef_m = base_pos;
  std::size_t bi = 0;
  const int lock = ro.reference_min_lock_epochs;
  SatId victim, nlos;
  int victim_slot = -1;
  std::vector<double> scale(kMaxSatIndex, 1.0);
  SppAiding aiding;
  for (int k = 0; k < 60; ++k) {
    ObsEpoch& e = rover.epochs[static_cast<std::size_t>(k)];
    EpochContext ctx;
    ctx.rover = &e;
    ctx.base = testing::nearest_base_epoch(base, e.t, &bi);
    ctx.base_station = &station;
    ctx.ephemerides = &eph;
    // Epoch 30: an LLI slip on the victim's rover signal (the first SD of epoch 0).
    if (k == 30) {
      for (SatObs& so : e.sats) {
        if (so.sat != victim) continue;
        for (int i = 0; i < so.n_signals; ++i) so.signals[i].lli |= 1;
      }
    }
    // Epochs 40-44: the NLOS satellite classified out.
    std::fill(scale.begin(), scale.end(), 1.0);
    if (k >= 40 && k < 45) scale[static_cast<std::size_t>(nlos.index())] = 0.0;
    aiding.weight_scale = scale;
    ctx.aiding = k >= 40 ? &aiding : nullptr;
    ASSERT_TRUE(front.form(ctx, base_pos, rover_pos)) << k;
    front.track(e.t, ctx.base->t);
    const auto sd = front.single_differences();
    int restarted = 0, fresh = 0;
    for (const SingleDifference& s : sd) {
      restarted += s.restarted ? 1 : 0;
      fresh += s.fresh ? 1 : 0;
    }
    if (k == 0) {
      ASSERT_GE(sd.size(), 8u);
      EXPECT_EQ(restarted, static_cast<int>(sd.size()));
      EXPECT_EQ(fresh, static_cast<int>(sd.size()));
      victim = sd[0].sat;
      victim_slot = sd[0].slot;
      nlos = sd[sd.size() - 1].sat;
      ASSERT_NE(victim, nlos);
    } else if (k == 20) {
      // Settled: the static pair's signals run without slips.
      EXPECT_EQ(fresh, 0);
      front.restart(victim, victim_slot);  // a consumer's innovation gate
    } else if (k >= 21 && k < 30) {
      const SingleDifference* v = find_sd(sd, victim, victim_slot);
      ASSERT_NE(v, nullptr);
      EXPECT_TRUE(v->fresh) << k;
      EXPECT_FALSE(v->restarted) << k;  // restart() leaves the state to its caller
      EXPECT_EQ(fresh, 1) << k;
    } else if (k == 30) {
      const SingleDifference* v = find_sd(sd, victim, victim_slot);
      ASSERT_NE(v, nullptr);
      EXPECT_TRUE(v->restarted);
      // The slip restarts the victim's signals only.
      for (const SingleDifference& s : sd) {
        if (s.sat != victim) {
          EXPECT_FALSE(s.restarted) << s.sat.to_string();
        }
      }
    } else if (k >= 40 && k < 45) {
      EXPECT_EQ(find_sd(sd, nlos, 0), nullptr) << k;
      ASSERT_EQ(front.dropped_sats().size(), 1u);
      EXPECT_EQ(front.dropped_sats()[0], nlos.index());
    } else if (k == 45) {
      const SingleDifference* n = find_sd(sd, nlos, 0);
      ASSERT_NE(n, nullptr);
      EXPECT_TRUE(n->restarted);
      EXPECT_TRUE(front.dropped_sats().empty());
    } else if (k > 30 && k < 40) {
      // After the slip: nothing restarts, and only the victim's signals are fresh (until
      // epoch 30 + reference_min_lock_epochs).
      EXPECT_EQ(restarted, 0) << k;
      for (const SingleDifference& s : sd) {
        EXPECT_EQ(s.fresh, s.sat == victim && k < 30 + lock) << k << " " << s.sat.to_string();
      }
    }
  }
}

// The code's variance factor on the same pair: the geodetic code model (0.3 m zenith) fits this
// clean static data, so the factor is of order one; the same SDs with their code variance
// understated 100 times give a factor ~100 times larger (it measures the model's optimism).
TEST(SdFrontEnd, CodeVarianceFactorMeasuresTheModel) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover.obs.gz");
  const std::string dir = canyon::testing::shared_data("matrtklib_static_nagoya_rtk/");
  const RinexObsFile rover = testing::load_obs(dir + "rover.obs.gz");
  const RinexObsFile base = testing::load_obs(dir + "base.obs.gz");
  const EphemerisStore eph(testing::load_nav(dir + "base.nav"));
  const Eigen::Vector3d base_pos = position_file(dir + "base_position.txt");
  const Eigen::Vector3d rover_pos = position_file(dir + "rover_position.txt");
  SdFrontEnd front(sd_front_end_options(RtkOptions{}));
  CodeVarianceFactor model(30.0), optimistic(30.0);
  BaseStation station;
  station.ecef_m = base_pos;
  std::size_t bi = 0;
  std::vector<SingleDifference> scaled;
  for (std::size_t k = 0; k < 60; ++k) {
    const ObsEpoch& e = rover.epochs[k];
    EpochContext ctx;
    ctx.rover = &e;
    ctx.base = testing::nearest_base_epoch(base, e.t, &bi);
    ctx.base_station = &station;
    ctx.ephemerides = &eph;
    ASSERT_TRUE(front.form(ctx, base_pos, rover_pos));
    const double dt = k == 0 ? 0.0 : rover.epochs[k].t - rover.epochs[k - 1].t;
    model.update(front.single_differences(), dt);
    scaled.assign(front.single_differences().begin(), front.single_differences().end());
    for (SingleDifference& s : scaled) s.var_code_m2 *= 0.01;
    optimistic.update(scaled, dt);
  }
  std::printf("[ code variance factor ] %.3f (%.0f dof), understated model %.1f\n", model.factor(),
              model.dof(), optimistic.factor());
  EXPECT_GT(model.dof(), 100.0);
  EXPECT_LT(model.factor(), 5.0);
  EXPECT_NEAR(optimistic.factor() / model.factor(), 100.0, 1e-6 * 100.0);
}

}  // namespace
}  // namespace canyon::rtk
