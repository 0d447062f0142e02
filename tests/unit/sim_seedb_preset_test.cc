// The seed-B-like street (config/scenarios/seedb1.yaml, issue 19 item 4): its per-epoch signal
// counts against seed B's Table 3 (12.64 GPS/BeiDou signals per epoch, 10.59 left after the sky
// camera's NLOS exclusion), and its receiver: section equal to the calibrated m8t model.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tests/unit/test_data.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim.h"
#include "tools/sim/trajectory.h"

namespace canyon::sim {
namespace {

std::string presets_dir() {
  return (std::filesystem::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "scenarios").string();
}

Scenario load_seedb1() {
  Result<Scenario> sc =
      load_scenario(presets_dir() + "/seedb1.yaml", std::string(CANYON_SHARED_DATA));
  EXPECT_TRUE(sc.ok()) << sc.error().message;
  return sc.ok() ? *sc : Scenario{};
}

struct Counts {
  double tracked = 0.0;   // rover signals per epoch
  double not_nlos = 0.0;  // of them labelled LOS or MULTIPATH (what an exact sky mask keeps)
};

Result<GnssSimOutput> simulate(const Scenario& sc) {
  Result<EphemerisStore> eph = load_nav(sc);
  if (!eph) return eph.error();
  const Scene scene(sc);
  Result<WaypointTrajectory> tr = WaypointTrajectory::build(sc.trajectory, sc.duration_s);
  if (!tr) return tr.error();
  return simulate_gnss(sc, *eph, scene, *tr);
}

Counts count(const GnssSimOutput& out) {
  Counts c;
  const double n = static_cast<double>(out.rover.size());
  for (const ObsEpoch& e : out.rover) c.tracked += static_cast<double>(e.sats.size()) / n;
  for (const SignalLabel& l : out.labels) {
    if (l.cls != LinkClass::kNlos) c.not_nlos += 1.0 / n;
  }
  return c;
}

// Seed B (US vision-aided GNSS-RTK patent, urban canyon 1, Table 3) and the band.
constexpr double kSeedBTracked = 12.64;
constexpr double kSeedBAfterExclusion = 10.59;
constexpr double kBand = 0.20;

// The whole drive (331 epochs, GNSS only: 0.3 s a seed), seeds 1-3 as the README's tables.
// Seed-to-seed spread of the whole-drive means over seeds 1-20 (measured with `canyon sim
// --preset seedb1 --no-lidar --no-imu --no-fisheye --seed S`, S = 1..20): tracked 14.38, sd 0.77
// (the m8t's slow fade, tau 600 s, moves the diffracted signals near the tracking threshold from
// seed to seed); LOS + MULTIPATH 9.607, sd 0.004 (geometry: a satellite in view is always tracked).
TEST(SimSeedB1Preset, WholeDriveCountsWithinTwentyPercentOfSeedB) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  const Scenario base = load_seedb1();
  ASSERT_FALSE(base.buildings.empty());
  EXPECT_TRUE(base.fisheye.enabled);  // seed B's sky camera is part of the preset
  Counts mean;
  for (const std::uint64_t seed : {1U, 2U, 3U}) {
    Scenario sc = base;
    sc.seed = seed;
    Result<GnssSimOutput> out = simulate(sc);
    ASSERT_TRUE(out.ok()) << out.error().message;
    ASSERT_EQ(out->rover.size(), 331U);
    const Counts c = count(*out);
    std::printf("seedb1 seed %d: %.2f tracked, %.2f LOS + MULTIPATH per epoch\n",
                static_cast<int>(seed), c.tracked, c.not_nlos);
    // Each seed against the 20-seed distribution (4 sd): a change to the street or to the
    // propagation model that moves the counts shows up here before it leaves the band.
    EXPECT_NEAR(c.tracked, 14.38, 4 * 0.77) << "seed " << seed;
    EXPECT_NEAR(c.not_nlos, 9.607, 4 * 0.004 + 0.02) << "seed " << seed;
    mean.tracked += c.tracked / 3;
    mean.not_nlos += c.not_nlos / 3;
  }
  EXPECT_GE(mean.tracked, (1 - kBand) * kSeedBTracked);
  EXPECT_LE(mean.tracked, (1 + kBand) * kSeedBTracked);
  EXPECT_GE(mean.not_nlos, (1 - kBand) * kSeedBAfterExclusion);
  EXPECT_LE(mean.not_nlos, (1 + kBand) * kSeedBAfterExclusion);
}

// The preset copies the m8t keys (a scenario cannot name a receiver model): applying
// config/receivers/m8t.yaml on top of its receiver: section changes no observation, while the
// presets' default receiver on the same street does.
TEST(SimSeedB1Preset, ReceiverIsTheCalibratedM8t) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  Scenario sc = load_seedb1();
  ASSERT_FALSE(sc.buildings.empty());
  sc.duration_s = 40;
  Result<std::string> path = resolve_receiver("m8t", default_receiver_dir());
  ASSERT_TRUE(path.ok()) << path.error().message;
  std::ifstream in(*path);
  std::stringstream text;
  text << in.rdbuf();
  Result<ReceiverModel> m8t = parse_receiver_options(text.str(), *path, sc.receiver);
  ASSERT_TRUE(m8t.ok()) << m8t.error().message;
  Scenario with_m8t = sc;
  with_m8t.receiver = *m8t;
  Scenario with_default = sc;
  with_default.receiver = ReceiverModel{};
  Result<GnssSimOutput> a = simulate(sc);
  Result<GnssSimOutput> b = simulate(with_m8t);
  Result<GnssSimOutput> d = simulate(with_default);
  ASSERT_TRUE(a.ok() && b.ok() && d.ok());
  auto eq = [](double p, double q) { return p == q || (std::isnan(p) && std::isnan(q)); };
  auto same = [&eq](const GnssSimOutput& x, const GnssSimOutput& y) {
    if (x.rover.size() != y.rover.size() || x.labels.size() != y.labels.size()) return false;
    for (std::size_t k = 0; k < x.rover.size(); ++k) {
      const ObsEpoch& ex = x.rover[k];
      const ObsEpoch& ey = y.rover[k];
      if (ex.sats.size() != ey.sats.size()) return false;
      for (std::size_t i = 0; i < ex.sats.size(); ++i) {
        if (!(ex.sats[i].sat == ey.sats[i].sat)) return false;
        const SignalObs& sx = ex.sats[i].signals[0];
        const SignalObs& sy = ey.sats[i].signals[0];
        if (!eq(sx.pseudorange_m, sy.pseudorange_m) || !eq(sx.cn0_dbhz, sy.cn0_dbhz) ||
            !eq(sx.carrier_cycles, sy.carrier_cycles)) {
          return false;
        }
      }
    }
    for (std::size_t i = 0; i < x.labels.size(); ++i) {
      if (x.labels[i].cls != y.labels[i].cls || !eq(x.labels[i].excess_m, y.labels[i].excess_m)) {
        return false;
      }
    }
    return true;
  };
  EXPECT_TRUE(same(*a, *b));
  EXPECT_FALSE(same(*a, *d));
}

}  // namespace
}  // namespace canyon::sim
