// The learned LOS C/N0 level (core/nlos/los_cn0.h): quantile, window, bins, fallback, and its
// robustness to the undetected NLOS a LiDAR's LOS class carries.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "core/nlos/los_cn0.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(LosCn0Level, UpperQuantileOfTheWindowPerConstellationAndBin) {
  LosCn0Level level;
  // Nothing learned yet.
  EXPECT_TRUE(std::isnan(level.level_dbhz(Constellation::kGps, 45 * kDeg)));
  // 1..15 dB-Hz in the 40-50 deg bin: one short of kMinSamples.
  for (int i = 1; i < LosCn0Level::kMinSamples; ++i)
    level.add(Constellation::kGps, 45 * kDeg, static_cast<double>(i));
  EXPECT_TRUE(std::isnan(level.level_dbhz(Constellation::kGps, 45 * kDeg)));
  // 1..64: the 0.75 quantile of 64 sorted values is element round(0.75 * 63) = 47, i.e. 48.
  for (int i = LosCn0Level::kMinSamples; i <= LosCn0Level::kWindow; ++i)
    level.add(Constellation::kGps, 41 * kDeg, static_cast<double>(i));
  EXPECT_EQ(level.level_dbhz(Constellation::kGps, 49.9 * kDeg), 48.0);
  // Other constellations and bins learned nothing; higher bins borrow nothing from lower ones'
  // absence, but a bin without samples borrows the nearest LOWER bin's level.
  EXPECT_TRUE(std::isnan(level.level_dbhz(Constellation::kBeidou, 45 * kDeg)));
  EXPECT_TRUE(std::isnan(level.level_dbhz(Constellation::kGps, 35 * kDeg)));
  EXPECT_EQ(level.level_dbhz(Constellation::kGps, 75 * kDeg), 48.0);
  // The window keeps the last 64: 64 samples of 30 replace them all.
  for (int i = 0; i < LosCn0Level::kWindow; ++i) level.add(Constellation::kGps, 45 * kDeg, 30.0);
  EXPECT_EQ(level.level_dbhz(Constellation::kGps, 45 * kDeg), 30.0);
  // Unknown C/N0 (0) and non-positive elevations are not samples.
  for (int i = 0; i < LosCn0Level::kWindow; ++i) {
    level.add(Constellation::kGps, 45 * kDeg, 0.0);
    level.add(Constellation::kGps, -5 * kDeg, 50.0);
  }
  EXPECT_EQ(level.level_dbhz(Constellation::kGps, 45 * kDeg), 30.0);
  level.reset();
  EXPECT_TRUE(std::isnan(level.level_dbhz(Constellation::kGps, 45 * kDeg)));
}

// Direct signals N(44, 1) dB-Hz, with up to a third of the "LOS" class being undetected
// one-bounce NLOS 7 dB weaker: the level stays within 0.8 dB of the direct signals' median (44;
// clean, the 0.75 quantile is +0.67 sigma above it), where the median of a contaminated class
// would sit dB low; with two thirds contaminated it sinks towards the NLOS, which makes the
// reflection test more lenient, never stricter.
TEST(LosCn0Level, StaysAtTheDirectSignalsWithAThirdUndetectedNlos) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (double contamination : {0.0, 1.0 / 3.0, 2.0 / 3.0}) {
    LosCn0Level level;
    double sum = 0.0;
    int n = 0;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int i = 0; i < 2000; ++i) {
      const bool nlos = u(rng) < contamination;
      level.add(Constellation::kGalileo, 55 * kDeg, 44.0 - (nlos ? 7.0 : 0.0) + noise(rng));
      if (i >= 100) {
        sum += level.level_dbhz(Constellation::kGalileo, 55 * kDeg);
        ++n;
      }
    }
    const double mean_level = sum / n;
    std::printf("contamination %.2f: level %.2f dB-Hz\n", contamination, mean_level);
    if (contamination < 0.5) {
      EXPECT_NEAR(mean_level, 44.0, 0.8) << contamination;
    } else {
      EXPECT_LT(mean_level, 44.0) << contamination;
      EXPECT_GT(mean_level, 37.0) << contamination;
    }
  }
}

}  // namespace
}  // namespace canyon
