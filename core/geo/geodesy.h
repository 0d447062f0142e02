// WGS84 geodesy: ECEF <-> geodetic, local ENU frames, azimuth/elevation and the Sagnac effect.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "core/gnss/constants.h"

namespace canyon::geo {

// Geodetic coordinates are (lat_rad, lon_rad, h_m), WGS84 ellipsoidal height.
Eigen::Vector3d ecef_to_llh(const Eigen::Vector3d& ecef_m);
Eigen::Vector3d llh_to_ecef(const Eigen::Vector3d& llh);

// R such that enu = R * (ecef - ecef_ref), for the ENU frame at (lat_rad, lon_rad).
Eigen::Matrix3d ecef_to_enu_rotation(double lat_rad, double lon_rad);
Eigen::Vector3d ecef_to_enu(const Eigen::Vector3d& ecef_m, const Eigen::Vector3d& ref_ecef_m);

struct AzEl {
  double az_rad = 0.0;  // from north, clockwise, [0, 2pi)
  double el_rad = 0.0;  // above the local horizon (ellipsoid normal)
};
AzEl azimuth_elevation(const Eigen::Vector3d& rcv_ecef_m, const Eigen::Vector3d& sat_ecef_m);

// Range correction for the Earth's rotation during signal transit (IS-GPS-200 20.3.3.4.3.4):
// omega_e * (x_s * y_r - y_s * x_r) / c, in metres, to add to the geometric range.
double sagnac_correction_m(const Eigen::Vector3d& sat_ecef_m, const Eigen::Vector3d& rcv_ecef_m);

// Normal gravity (WGS84 Somigliana on the ellipsoid, minus the free-air gradient 3.086e-6 s^-2
// times h), m/s^2: 9.7803 at the equator, 9.8322 at the poles, 9.7877 at Hong Kong.
double normal_gravity_m_s2(double lat_rad, double h_m);

// Geometric range plus the Sagnac correction.
double geometric_range_m(const Eigen::Vector3d& sat_ecef_m, const Eigen::Vector3d& rcv_ecef_m);

// The same range as a template on the receiver position, for the fusion window's cost functors
// (Ceres Jets): geometric_range_m is this at T = double.
template <typename T>
T geometric_range(const Eigen::Vector3d& sat_ecef_m, const Eigen::Matrix<T, 3, 1>& rcv_ecef_m) {
  using std::sqrt;
  const Eigen::Matrix<T, 3, 1> d = sat_ecef_m.cast<T>() - rcv_ecef_m;
  return sqrt(d.squaredNorm()) +
         kOmegaEarth_rad_s * (sat_ecef_m.x() * rcv_ecef_m.y() - sat_ecef_m.y() * rcv_ecef_m.x()) /
             kSpeedOfLight_m_s;
}
// Its rate for a receiver moving at rcv_vel and a satellite at sat_vel (ECEF, m/s): the line of
// sight component of the relative velocity plus the Sagnac term's derivative.
template <typename T>
T geometric_range_rate(const Eigen::Vector3d& sat_ecef_m, const Eigen::Vector3d& sat_vel_m_s,
                       const Eigen::Matrix<T, 3, 1>& rcv_ecef_m,
                       const Eigen::Matrix<T, 3, 1>& rcv_vel_m_s) {
  using std::sqrt;
  const Eigen::Matrix<T, 3, 1> d = sat_ecef_m.cast<T>() - rcv_ecef_m;
  const Eigen::Matrix<T, 3, 1> dv = sat_vel_m_s.cast<T>() - rcv_vel_m_s;
  return d.dot(dv) / sqrt(d.squaredNorm()) +
         kOmegaEarth_rad_s *
             (sat_vel_m_s.x() * rcv_ecef_m.y() + sat_ecef_m.x() * rcv_vel_m_s.y() -
              sat_vel_m_s.y() * rcv_ecef_m.x() - sat_ecef_m.y() * rcv_vel_m_s.x()) /
             kSpeedOfLight_m_s;
}

}  // namespace canyon::geo
