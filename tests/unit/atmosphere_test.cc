// Tests for the Klobuchar (GPS, BDS) ionosphere and Saastamoinen troposphere models.
#include "core/gnss/atmosphere.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/gnss/constants.h"

namespace canyon {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

KlobucharParams params(std::array<double, 4> alpha, std::array<double, 4> beta) {
  KlobucharParams p;
  p.alpha = alpha;
  p.beta = beta;
  p.valid = true;
  return p;
}

struct GpsCase {
  int hour;
  double lat_deg, lon_deg, az_deg, el_deg;
  double delay_m;
};

// Reference values: RTKLIB's own unit test of its independent ionmodel() (test/utest/t_atmos.c,
// utest1), which returns metres of L1 delay for 2007-01-16 hh:00:00 GPST.
TEST(KlobucharGps, MatchesRtklibUnitTest) {
  const KlobucharParams p =
      params({0.2e-7, -0.8e-8, -0.5e-7, 0.1e-6}, {0.2e6, 0.2e6, -0.1e6, -0.1e7});
  const GpsCase cases[] = {
      {1, 35, 140, 60, 75, 6.73590532099438},  {1, -80, -170, 60, 75, 3.56895382197387},
      {1, 10, 30, 60, 75, 3.80716435655161},   {13, 35, 140, 60, 75, 5.21796954585452},
      {22, 35, 140, 60, 75, 5.90190539264777}, {1, 35, 140, 190, 3, 21.6345415123632},
      {1, 35, 140, 350, 60, 7.33844278822561}, {1, 35, 140, 0, 90, 6.58339711400694},
  };
  for (const GpsCase& c : cases) {
    const GnssTime t = from_calendar({2007, 1, 16, c.hour, 0, 0.0}, TimeSystem::kGpst);
    const double delay_s = klobuchar_gps_delay_s(p, t, c.lat_deg * kDeg, c.lon_deg * kDeg,
                                                 c.az_deg * kDeg, c.el_deg * kDeg);
    EXPECT_NEAR(delay_s * kSpeedOfLight_m_s, c.delay_m, 1e-8)
        << c.hour << " " << c.lat_deg << " " << c.az_deg << " " << c.el_deg;
  }
}

// Hand derivation at night: with every alpha 0 the model is F * 5 ns with the obliquity
// F = 1 + 16 (0.53 - E)^3; at E = 0.5 sc (zenith) F = 1 + 16 * 0.03^3 = 1.000432.
TEST(KlobucharGps, NightTimeZenithByHand) {
  const KlobucharParams p = params({0, 0, 0, 0}, {72000, 0, 0, 0});
  const GnssTime t = GnssTime::from_week_tow(2051, 45874.0);
  EXPECT_NEAR(klobuchar_gps_delay_s(p, t, 0.3, 2.0, 1.0, kPi / 2), 5e-9 * 1.000432, 1e-20);
}

TEST(KlobucharGps, InvalidOrBelowHorizonIsZero) {
  KlobucharParams p = params({0.2e-7, -0.8e-8, -0.5e-7, 0.1e-6}, {0.2e6, 0.2e6, -0.1e6, -0.1e7});
  const GnssTime t = GnssTime::from_week_tow(2051, 45874.0);
  EXPECT_GT(klobuchar_gps_delay_s(p, t, 0.6, 2.4, 1.0, 0.5), 0.0);
  EXPECT_EQ(klobuchar_gps_delay_s(p, t, 0.6, 2.4, 1.0, -0.01), 0.0);
  p.valid = false;
  EXPECT_EQ(klobuchar_gps_delay_s(p, t, 0.6, 2.4, 1.0, 0.5), 0.0);
}

TEST(Iono, FrequencyScaling) {
  // (1575.42 / 1227.60)^2 = (77 / 60)^2 = 5929 / 3600.
  EXPECT_NEAR(iono_frequency_scale(kFreqL1_hz, kFreqL2_hz), 5929.0 / 3600.0, 1e-15);
  EXPECT_DOUBLE_EQ(iono_frequency_scale(kFreqL1_hz, kFreqL1_hz), 1.0);
}

// Hand derivation for BDS at zenith: psi = pi/2 - E - asin(R/(R+h) cos E) = 0, so the pierce
// point is the receiver, the obliquity 1/sqrt(1 - 0) = 1, and at local time 14:00 (lon 0, BDT
// SOW 50400) the cosine term is 1: delay = 5 ns + alpha0 (latitude 0 kills alpha1..3). Twelve
// hours later it is night: exactly 5 ns.
TEST(KlobucharBds, ZenithByHand) {
  const KlobucharParams p = params({1e-8, 5e-8, 5e-8, 5e-8}, {100000, 0, 0, 0});
  EXPECT_NEAR(klobuchar_bds_delay_s(p, from_bdt_week_sow(700, 50400.0), 0, 0, 0, kPi / 2), 1.5e-8,
              1e-20);
  EXPECT_NEAR(klobuchar_bds_delay_s(p, from_bdt_week_sow(700, 50400.0 + 43200.0), 0, 0, 0, kPi / 2),
              5e-9, 1e-20);
  // A4 = 100000 s: at 14:00 + A4/6 local time, cos(2 pi / 6) = 0.5 -> 5 ns + 0.5 alpha0.
  EXPECT_NEAR(
      klobuchar_bds_delay_s(p, from_bdt_week_sow(700, 50400.0 + 100000.0 / 6.0), 0, 0, 0, kPi / 2),
      1e-8, 1e-17);
}

// Reference: an independent Python transcription of BDS-SIS-ICD-B1I-3.0 5.2.4.7 (math module):
//   def bds_klob(alpha, beta, sow, lat, lon, az, el):
//       R, h = 6378.0, 375.0
//       k = R / (R + h) * cos(el)
//       psi = pi / 2 - el - asin(k)
//       phim = asin(sin(lat) * cos(psi) + cos(lat) * sin(psi) * cos(az))
//       lamm = lon + asin(sin(psi) * sin(az) / cos(phim))
//       t = (sow + lamm * 43200 / pi) % 86400
//       p = abs(phim / pi)
//       a2 = max(0.0, sum(alpha[n] * p**n for n in range(4)))
//       a4 = min(172800.0, max(72000.0, sum(beta[n] * p**n for n in range(4))))
//       iz = 5e-9 + a2 * cos(2 * pi * (t - 50400) / a4) if abs(t - 50400) < a4 / 4 else 5e-9
//       return iz / sqrt(1 - k * k)
// with typical broadcast coefficients; the last case has a negative A2 (clamped to 0).
TEST(KlobucharBds, MatchesIndependentTranscription) {
  const KlobucharParams p = params({1.1176e-08, 2.9802e-08, -4.1723e-07, 6.5565e-07},
                                   {1.4131e+05, -5.2429e+05, 1.6384e+06, -4.5875e+05});
  struct Case {
    double sow_s, lat_deg, lon_deg, az_deg, el_deg, delay_s;
  };
  const Case cases[] = {
      {26640.0, 30.5, 114.0, 120, 45, 1.693881079268179e-08},
      {26640.0, 30.5, 114.0, 300, 10, 2.936859328139338e-08},
      {200000.0, -33.9, 151.2, 10, 60, 1.0862294641865715e-08},
      {604790.0, 60.0, -170.0, 200, 25, 1.008617837685701e-08},
  };
  for (const Case& c : cases) {
    const double delay_s =
        klobuchar_bds_delay_s(p, from_bdt_week_sow(700, c.sow_s), c.lat_deg * kDeg,
                              c.lon_deg * kDeg, c.az_deg * kDeg, c.el_deg * kDeg);
    EXPECT_NEAR(delay_s, c.delay_s, 1e-17) << c.sow_s << " " << c.el_deg;
  }
  KlobucharParams invalid = p;
  invalid.valid = false;
  EXPECT_EQ(klobuchar_bds_delay_s(invalid, from_bdt_week_sow(700, 1.0), 0.5, 2.0, 0.0, 0.5), 0.0);
  EXPECT_EQ(klobuchar_bds_delay_s(p, from_bdt_week_sow(700, 1.0), 0.5, 2.0, 0.0, -0.1), 0.0);
}

// Reference values: RTKLIB's unit test of tropmodel() (test/utest/t_atmos.c, utest3).
TEST(Saastamoinen, MatchesRtklibUnitTest) {
  EXPECT_NEAR(saastamoinen_delay_m(35 * kDeg, 100.0, 75 * kDeg, 0.5), 2.44799870144088, 1e-8);
  EXPECT_NEAR(saastamoinen_delay_m(35 * kDeg, 100.0, 3 * kDeg, 0.5), 45.1808916506163, 1e-8);
  EXPECT_NEAR(saastamoinen_delay_m(-80 * kDeg, 1000.0, 75 * kDeg, 0.5), 2.17295817298152, 1e-8);
  EXPECT_EQ(saastamoinen_delay_m(35 * kDeg, 100.0, -10 * kDeg, 0.0), 0.0);
  EXPECT_EQ(saastamoinen_delay_m(-80 * kDeg, 100000.0, 75 * kDeg, 0.0), 0.0);
  EXPECT_EQ(saastamoinen_delay_m(-80 * kDeg, -200.0, 75 * kDeg, 0.0), 0.0);
}

// Hand derivation: dry zenith delay at sea level, latitude 45 deg (cos 2 phi = 0):
// 0.0022768 * 1013.25 hPa = 2.3069676 m. The wet part with 70 % humidity adds about 0.12 m.
TEST(Saastamoinen, ZenithSeaLevel) {
  EXPECT_NEAR(saastamoinen_delay_m(45 * kDeg, 0.0, kPi / 2, 0.0), 0.0022768 * 1013.25, 1e-9);
  const double wet_and_dry = saastamoinen_delay_m(45 * kDeg, 0.0, kPi / 2);
  EXPECT_GT(wet_and_dry, 2.38);
  EXPECT_LT(wet_and_dry, 2.46);
  // Negative heights down to -100 m use the sea-level atmosphere.
  EXPECT_DOUBLE_EQ(saastamoinen_delay_m(0.4, -50.0, 0.8), saastamoinen_delay_m(0.4, 0.0, 0.8));
}

TEST(Saastamoinen, MonotonicInElevationAndHeight) {
  double previous = saastamoinen_delay_m(0.6, 200.0, 1.0 * kDeg);
  for (double el_deg = 2.0; el_deg <= 90.0; el_deg += 1.0) {
    const double d = saastamoinen_delay_m(0.6, 200.0, el_deg * kDeg);
    EXPECT_LT(d, previous) << el_deg;
    previous = d;
  }
  EXPECT_LT(saastamoinen_delay_m(0.6, 3000.0, 0.7), saastamoinen_delay_m(0.6, 100.0, 0.7));
}

TEST(ErrorBudget, Variances) {
  // Zenith: (0.3 / 1.1)^2; horizon: (0.3 / 0.1)^2 = 9 m^2.
  EXPECT_NEAR(tropo_variance_m2(kPi / 2), (0.3 / 1.1) * (0.3 / 1.1), 1e-15);
  EXPECT_NEAR(tropo_variance_m2(0.0), 9.0, 1e-12);
  EXPECT_NEAR(tropo_variance_m2(-0.2), 9.0, 1e-12);
  EXPECT_GT(tropo_variance_m2(10 * kDeg), tropo_variance_m2(30 * kDeg));
  EXPECT_NEAR(iono_variance_m2(4.0), 4.0, 1e-15);  // (0.5 * 4 m)^2
  EXPECT_EQ(iono_variance_m2(0.0), 0.0);
}

}  // namespace
}  // namespace canyon
