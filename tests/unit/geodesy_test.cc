// Tests for WGS84 geodesy: geodetic conversions, ENU frames, azimuth/elevation and Sagnac.
#include "core/geo/geodesy.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <GeographicLib/LocalCartesian.hpp>
#include <cmath>
#include <numbers>

#include "core/gnss/constants.h"

namespace canyon::geo {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
constexpr double kA_m = 6378137.0;          // WGS84 semi-major axis
constexpr double kF = 1.0 / 298.257223563;  // WGS84 flattening
constexpr double kE2 = kF * (2.0 - kF);     // first eccentricity squared
constexpr double kB_m = kA_m * (1.0 - kF);  // 6356752.314245 m

// Textbook closed form (e.g. Hofmann-Wellenhof, GNSS, eq. 8.32), independent of GeographicLib.
Eigen::Vector3d reference_llh_to_ecef(double lat, double lon, double h) {
  const double n = kA_m / std::sqrt(1.0 - kE2 * std::sin(lat) * std::sin(lat));
  return {(n + h) * std::cos(lat) * std::cos(lon), (n + h) * std::cos(lat) * std::sin(lon),
          (n * (1.0 - kE2) + h) * std::sin(lat)};
}

TEST(Geodesy, KnownPoints) {
  EXPECT_NEAR((llh_to_ecef({0, 0, 0}) - Eigen::Vector3d(kA_m, 0, 0)).norm(), 0.0, 1e-6);
  EXPECT_NEAR((llh_to_ecef({0, kPi / 2, 100}) - Eigen::Vector3d(0, kA_m + 100, 0)).norm(), 0.0,
              1e-6);
  EXPECT_NEAR((llh_to_ecef({kPi / 2, 0, 0}) - Eigen::Vector3d(0, 0, kB_m)).norm(), 0.0, 1e-6);
  EXPECT_NEAR((llh_to_ecef({-kPi / 2, 0, 0}) - Eigen::Vector3d(0, 0, -kB_m)).norm(), 0.0, 1e-6);

  const Eigen::Vector3d eq = ecef_to_llh({kA_m, 0, 0});
  EXPECT_NEAR(eq.x(), 0.0, 1e-12);
  EXPECT_NEAR(eq.y(), 0.0, 1e-12);
  EXPECT_NEAR(eq.z(), 0.0, 1e-6);
  const Eigen::Vector3d pole = ecef_to_llh({0, 0, kB_m + 1000.0});
  EXPECT_NEAR(pole.x(), kPi / 2, 1e-12);
  EXPECT_NEAR(pole.z(), 1000.0, 1e-6);
  const Eigen::Vector3d west = ecef_to_llh({0, -kA_m - 5.0, 0});
  EXPECT_NEAR(west.y(), -kPi / 2, 1e-12);
  EXPECT_NEAR(west.z(), 5.0, 1e-6);
}

TEST(Geodesy, MatchesClosedFormAndRoundTrips) {
  for (double lat_deg : {-89.9, -60.0, -33.87, 0.0, 22.3, 35.68, 51.5, 89.99}) {
    for (double lon_deg : {-179.0, -74.0, 0.0, 13.4, 139.77, 180.0}) {
      for (double h : {-100.0, 0.0, 45.3, 8848.0, 2.0e7}) {
        const double lat = lat_deg * kDeg, lon = lon_deg * kDeg;
        const Eigen::Vector3d ecef = llh_to_ecef({lat, lon, h});
        EXPECT_NEAR((ecef - reference_llh_to_ecef(lat, lon, h)).norm(), 0.0, 1e-6);
        const Eigen::Vector3d back = ecef_to_llh(ecef);
        EXPECT_NEAR(back.x(), lat, 1e-11);
        if (std::abs(lon_deg) < 180.0) {
          EXPECT_NEAR(back.y(), lon, 1e-11);
        }
        EXPECT_NEAR(back.z(), h, 1e-5);
      }
    }
  }
}

TEST(Geodesy, EnuRotationIsOrthonormalAndAxesAreRight) {
  const Eigen::Matrix3d r = ecef_to_enu_rotation(35.0 * kDeg, 139.0 * kDeg);
  EXPECT_NEAR((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-15);
  EXPECT_NEAR(r.determinant(), 1.0, 1e-15);
  // At (0, 0): east = +Y, north = +Z, up = +X.
  const Eigen::Matrix3d r0 = ecef_to_enu_rotation(0.0, 0.0);
  EXPECT_NEAR((r0 * Eigen::Vector3d(0, 1, 0) - Eigen::Vector3d(1, 0, 0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((r0 * Eigen::Vector3d(0, 0, 1) - Eigen::Vector3d(0, 1, 0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((r0 * Eigen::Vector3d(1, 0, 0) - Eigen::Vector3d(0, 0, 1)).norm(), 0.0, 1e-15);
}

TEST(Geodesy, EnuMatchesGeographicLibLocalCartesian) {
  const double lat0 = 22.3 * kDeg, lon0 = 114.17 * kDeg, h0 = 30.0;
  const Eigen::Vector3d ref = reference_llh_to_ecef(lat0, lon0, h0);
  GeographicLib::LocalCartesian local(22.3, 114.17, 30.0);
  for (const Eigen::Vector3d& d : {Eigen::Vector3d(100, -50, 20), Eigen::Vector3d(-2e4, 3e4, 1e3),
                                   Eigen::Vector3d(1.5e7, -1e7, 2e7)}) {
    const Eigen::Vector3d p = ref + d;
    double e = 0, n = 0, u = 0;
    local.Forward(ecef_to_llh(p).x() / kDeg, ecef_to_llh(p).y() / kDeg, ecef_to_llh(p).z(), e, n,
                  u);
    const Eigen::Vector3d enu = ecef_to_enu(p, ref);
    EXPECT_NEAR((enu - Eigen::Vector3d(e, n, u)).norm(), 0.0, 1e-5 * (1.0 + d.norm() * 1e-6));
  }
}

TEST(Geodesy, AzimuthElevation) {
  const double lat = 35.0 * kDeg, lon = 139.0 * kDeg;
  const Eigen::Vector3d rcv = llh_to_ecef({lat, lon, 50.0});
  // Straight up along the ellipsoid normal.
  const Eigen::Vector3d up(std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon),
                           std::sin(lat));
  EXPECT_NEAR(azimuth_elevation(rcv, rcv + 2e7 * up).el_rad, kPi / 2, 1e-12);

  // On the equator at lon 0: north is +Z, east is +Y, up is +X.
  const Eigen::Vector3d eq(kA_m, 0, 0);
  AzEl n = azimuth_elevation(eq, eq + Eigen::Vector3d(0, 0, 1e7));
  EXPECT_NEAR(n.az_rad, 0.0, 1e-12);
  EXPECT_NEAR(n.el_rad, 0.0, 1e-12);
  AzEl e = azimuth_elevation(eq, eq + Eigen::Vector3d(0, 1e7, 0));
  EXPECT_NEAR(e.az_rad, kPi / 2, 1e-12);
  AzEl w45 = azimuth_elevation(eq, eq + Eigen::Vector3d(1e7, -1e7, 0));
  EXPECT_NEAR(w45.az_rad, 1.5 * kPi, 1e-12);
  EXPECT_NEAR(w45.el_rad, kPi / 4, 1e-12);
  AzEl s30 = azimuth_elevation(eq, eq + Eigen::Vector3d(1e7 * std::tan(30 * kDeg), 0, -1e7));
  EXPECT_NEAR(s30.az_rad, kPi, 1e-12);
  EXPECT_NEAR(s30.el_rad, 30 * kDeg, 1e-12);
  EXPECT_LT(azimuth_elevation(eq, eq + Eigen::Vector3d(-1e3, 1e7, 0)).el_rad, 0.0);

  // Azimuth stays in [0, 2pi) for a target a hair west of due north.
  const AzEl hair = azimuth_elevation(eq, eq + Eigen::Vector3d(0, -1e-9, 1e7));
  EXPECT_GE(hair.az_rad, 0.0);
  EXPECT_LT(hair.az_rad, 2 * kPi);

  // Unknown receiver (origin): satellites count as overhead.
  EXPECT_DOUBLE_EQ(azimuth_elevation(Eigen::Vector3d::Zero(), eq * 4).el_rad, kPi / 2);
}

// The Sagnac term is the first-order expansion of the exact light-time solution in the frame
// frozen at reception: rotate the satellite by -omega*tau about Z (the Earth turns by omega*tau
// during the transit tau) and iterate tau = |R_z(omega tau) r_s - r_r| / c. Second-order terms
// are ~0.5 (omega tau)^2 |r_s| < 1 mm, well inside the 5 mm tolerance.
TEST(Geodesy, SagnacMatchesRotatedLightTime) {
  const Eigen::Vector3d rcv = llh_to_ecef({35.0 * kDeg, 139.0 * kDeg, 50.0});
  for (const Eigen::Vector3d& sat :
       {Eigen::Vector3d(-1.2e7, 2.1e7, 1.0e7), Eigen::Vector3d(2.0e7, -1.0e7, 1.5e7),
        Eigen::Vector3d(-2.5e7, -5.0e6, 6.0e6)}) {
    double tau = 0.07;
    double range = 0.0;
    for (int i = 0; i < 10; ++i) {
      const double a = kOmegaEarth_rad_s * tau;
      const Eigen::Vector3d rotated(std::cos(a) * sat.x() + std::sin(a) * sat.y(),
                                    -std::sin(a) * sat.x() + std::cos(a) * sat.y(), sat.z());
      range = (rotated - rcv).norm();
      tau = range / kSpeedOfLight_m_s;
    }
    EXPECT_NEAR(geometric_range_m(sat, rcv), range, 5e-3);
    EXPECT_GT(std::abs(sagnac_correction_m(sat, rcv)), 1.0);  // the test would notice its absence
  }
  // Sign and size by hand: sat (0, 2e7, 0), rcv (a, 0, 0): -omega * 2e7 * a / c = -31.0282 m.
  EXPECT_NEAR(sagnac_correction_m({0, 2e7, 0}, {kA_m, 0, 0}), -31.0282, 1e-4);
}

}  // namespace
}  // namespace canyon::geo

namespace canyon::geo {
namespace {

// Somigliana's closed form against the WGS84 defining values (NIMA TR8350.2, 4.2): normal
// gravity 9.7803253359 m/s^2 at the equator and 9.8321849378 m/s^2 at the poles; the free-air
// gradient at 100 m.
TEST(Geodesy, NormalGravityMatchesWgs84) {
  EXPECT_NEAR(normal_gravity_m_s2(0.0, 0.0), 9.7803253359, 1e-9);
  EXPECT_NEAR(normal_gravity_m_s2(std::numbers::pi / 2.0, 0.0), 9.8321849378, 1e-8);
  EXPECT_NEAR(normal_gravity_m_s2(22.3 * std::numbers::pi / 180.0, 0.0), 9.7877,
              1e-4);  // Hong Kong
  EXPECT_NEAR(normal_gravity_m_s2(0.0, 0.0) - normal_gravity_m_s2(0.0, 100.0), 3.086e-4, 1e-12);
}

}  // namespace
}  // namespace canyon::geo
