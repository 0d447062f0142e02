// WGS84 geodesy on GeographicLib: ECEF <-> geodetic, ENU rotation, azimuth/elevation, Sagnac.
#include "core/geo/geodesy.h"

#include <GeographicLib/Geocentric.hpp>
#include <cmath>
#include <numbers>

#include "core/gnss/constants.h"

namespace canyon::geo {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

}  // namespace

Eigen::Vector3d ecef_to_llh(const Eigen::Vector3d& ecef_m) {
  // GeographicLib's inverse is closed-form and accurate to nanometres everywhere, including near
  // the poles and the centre, where the usual iterative Bowring loop degrades.
  double lat_deg = 0.0, lon_deg = 0.0, h_m = 0.0;
  GeographicLib::Geocentric::WGS84().Reverse(ecef_m.x(), ecef_m.y(), ecef_m.z(), lat_deg, lon_deg,
                                             h_m);
  return {lat_deg * kDegToRad, lon_deg * kDegToRad, h_m};
}

Eigen::Vector3d llh_to_ecef(const Eigen::Vector3d& llh) {
  double x = 0.0, y = 0.0, z = 0.0;
  GeographicLib::Geocentric::WGS84().Forward(llh.x() * kRadToDeg, llh.y() * kRadToDeg, llh.z(), x,
                                             y, z);
  return {x, y, z};
}

double normal_gravity_m_s2(double lat_rad, double h_m) {
  constexpr double kGammaEquator = 9.7803253359;  // m/s^2
  constexpr double kSomiglianaK = 0.00193185265241;
  constexpr double kE2 = 0.00669437999013;
  const double s2 = std::sin(lat_rad) * std::sin(lat_rad);
  return kGammaEquator * (1.0 + kSomiglianaK * s2) / std::sqrt(1.0 - kE2 * s2) - 3.086e-6 * h_m;
}

Eigen::Matrix3d ecef_to_enu_rotation(double lat_rad, double lon_rad) {
  const double sl = std::sin(lat_rad), cl = std::cos(lat_rad);
  const double so = std::sin(lon_rad), co = std::cos(lon_rad);
  Eigen::Matrix3d r;
  r << -so, co, 0.0,           //
      -sl * co, -sl * so, cl,  //
      cl * co, cl * so, sl;
  return r;
}

Eigen::Vector3d ecef_to_enu(const Eigen::Vector3d& ecef_m, const Eigen::Vector3d& ref_ecef_m) {
  const Eigen::Vector3d ref_llh = ecef_to_llh(ref_ecef_m);
  return ecef_to_enu_rotation(ref_llh.x(), ref_llh.y()) * (ecef_m - ref_ecef_m);
}

AzEl azimuth_elevation(const Eigen::Vector3d& rcv_ecef_m, const Eigen::Vector3d& sat_ecef_m) {
  // An unknown receiver (the solver's first iterate at the Earth's centre) has no horizon: treat
  // every satellite as overhead so that masks and elevation weights do not reject it.
  if (rcv_ecef_m.norm() < 1.0) return {0.0, std::numbers::pi / 2.0};
  const Eigen::Vector3d enu = ecef_to_enu(sat_ecef_m, rcv_ecef_m);
  const double horizontal_m = std::hypot(enu.x(), enu.y());
  AzEl out;
  out.el_rad = std::atan2(enu.z(), horizontal_m);
  double az = horizontal_m > 0.0 ? std::atan2(enu.x(), enu.y()) : 0.0;
  if (az < 0.0) az += 2.0 * std::numbers::pi;
  // atan2 of a tiny negative east component rounds az + 2pi up to exactly 2pi.
  if (az >= 2.0 * std::numbers::pi) az = 0.0;
  out.az_rad = az;
  return out;
}

double sagnac_correction_m(const Eigen::Vector3d& sat_ecef_m, const Eigen::Vector3d& rcv_ecef_m) {
  return kOmegaEarth_rad_s * (sat_ecef_m.x() * rcv_ecef_m.y() - sat_ecef_m.y() * rcv_ecef_m.x()) /
         kSpeedOfLight_m_s;
}

double geometric_range_m(const Eigen::Vector3d& sat_ecef_m, const Eigen::Vector3d& rcv_ecef_m) {
  return geometric_range<double>(sat_ecef_m, rcv_ecef_m);
}

}  // namespace canyon::geo
