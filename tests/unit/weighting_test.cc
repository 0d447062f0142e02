// Tests of the C/N0 + elevation (Eq. 12) and elevation pseudorange error models.
#include "core/gnss/weighting.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Hand-worked Eq. 12 with T = 50, a = 30, A = 30, F = 10:
//   anchor = A / 10^(-(F-T)/a) = 30 / 10^(4/3) = 30 / 21.5443469 = 1.3924767
//   S = 30: 10^(20/30) = 4.6415888; (anchor-1)*(-20)/(-40) + 1 = 1.1962384; product 5.5524465
//   S = 40: 10^(10/30) = 2.1544347; (anchor-1)*(-10)/(-40) + 1 = 1.0981192; product 2.3658260
TEST(WeightingTest, Eq12HandWorkedValues) {
  const WeightingOptions o;
  EXPECT_NEAR(cn0_elevation_factor(o, 90.0 * kDeg, 30.0), 5.5524465, 1e-6);
  EXPECT_NEAR(cn0_elevation_factor(o, 90.0 * kDeg, 40.0), 2.3658260, 1e-6);
  // 1/sin^2(30 deg) = 4.
  EXPECT_NEAR(cn0_elevation_factor(o, 30.0 * kDeg, 30.0), 4.0 * 5.5524465, 4e-6);
  // At S = F the factor is A by construction; at S >= T only the elevation term remains.
  EXPECT_NEAR(cn0_elevation_factor(o, 90.0 * kDeg, 10.0), 30.0, 1e-9);
  EXPECT_NEAR(cn0_elevation_factor(o, 60.0 * kDeg, 50.0), 4.0 / 3.0, 1e-12);
  EXPECT_NEAR(cn0_elevation_factor(o, 60.0 * kDeg, 55.0), 4.0 / 3.0, 1e-12);
}

TEST(WeightingTest, VarianceScaleIsZenithSigmaSquared) {
  WeightingOptions o;
  o.cn0_zenith_sigma_m = 2.0;
  EXPECT_NEAR(pseudorange_variance_m2(o, 90.0 * kDeg, 50.0), 4.0, 1e-12);
  EXPECT_NEAR(pseudorange_variance_m2(o, 90.0 * kDeg, 30.0), 4.0 * 5.5524465, 4e-6);
}

TEST(WeightingTest, ElevationModelMatchesRtklibForm) {
  WeightingOptions o;
  o.model = WeightingModel::kElevation;
  o.elev_a_m = 0.3;
  o.elev_b_m = 0.4;
  // 0.09 + 0.16 / sin^2(30 deg) = 0.09 + 0.64.
  EXPECT_NEAR(pseudorange_variance_m2(o, 30.0 * kDeg, 45.0), 0.73, 1e-12);
  EXPECT_NEAR(pseudorange_variance_m2(o, 90.0 * kDeg, 20.0), 0.25, 1e-12);
}

TEST(WeightingTest, UnknownCn0FallsBackToElevationModel) {
  const WeightingOptions o;
  // RTKLIB defaults a = b = 0.3 m: 0.09 + 0.09 / sin^2(30 deg) = 0.45.
  EXPECT_NEAR(pseudorange_variance_m2(o, 30.0 * kDeg, 0.0), 0.45, 1e-12);
}

TEST(WeightingTest, MonotonicInCn0AndElevation) {
  const WeightingOptions o;
  for (double el_deg = 5.0; el_deg <= 90.0; el_deg += 5.0) {
    double prev = std::numeric_limits<double>::infinity();
    for (double cn0 = 5.0; cn0 <= 60.0; cn0 += 0.5) {
      const double v = pseudorange_variance_m2(o, el_deg * kDeg, cn0);
      EXPECT_LE(v, prev) << "el " << el_deg << " cn0 " << cn0;
      if (cn0 < o.cn0_threshold_dbhz) {
        EXPECT_LT(v, prev) << "el " << el_deg << " cn0 " << cn0;
      }
      prev = v;
    }
  }
  for (double cn0 = 15.0; cn0 <= 55.0; cn0 += 5.0) {
    double prev = std::numeric_limits<double>::infinity();
    for (double el_deg = 5.0; el_deg <= 90.0; el_deg += 1.0) {
      const double v = pseudorange_variance_m2(o, el_deg * kDeg, cn0);
      EXPECT_LT(v, prev) << "el " << el_deg << " cn0 " << cn0;
      prev = v;
    }
  }
}

TEST(WeightingTest, ContinuousAtThreshold) {
  const WeightingOptions o;
  for (double el_deg : {10.0, 35.0, 90.0}) {
    const double below = cn0_elevation_factor(o, el_deg * kDeg, o.cn0_threshold_dbhz - 1e-7);
    const double at = cn0_elevation_factor(o, el_deg * kDeg, o.cn0_threshold_dbhz);
    EXPECT_NEAR(below / at, 1.0, 1e-7) << "el " << el_deg;
  }
}

TEST(WeightingTest, HorizonClampKeepsVarianceFinite) {
  const WeightingOptions o;
  const double at_mask = pseudorange_variance_m2(o, o.min_elevation_rad, 40.0);
  EXPECT_DOUBLE_EQ(pseudorange_variance_m2(o, 0.0, 40.0), at_mask);
  EXPECT_DOUBLE_EQ(pseudorange_variance_m2(o, -0.1, 40.0), at_mask);
  EXPECT_TRUE(std::isfinite(at_mask));
}

TEST(WeightingTest, ValidationNamesKeyAndRange) {
  WeightingOptions o;
  std::string error;
  EXPECT_TRUE(o.is_valid(&error));
  o.cn0_low_dbhz = 55.0;  // above T = 50
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "cn0_low_dbhz: 55 outside [0, 49] dB-Hz");
  o = WeightingOptions{};
  o.cn0_zenith_sigma_m = std::nan("");
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error.rfind("cn0_zenith_sigma_m: nan outside [0.01, 100] m", 0), 0u) << error;
  o = WeightingOptions{};
  o.cn0_slope_db = 0.0;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "cn0_slope_db: 0 outside [1, 100] dB");
}

}  // namespace
}  // namespace canyon
