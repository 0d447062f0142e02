#include "core/estimator/motion_hold.h"

#include <cmath>

#include "core/geo/geodesy.h"

namespace canyon {
namespace {

double wrap_pi(double a) {
  while (a > M_PI) a -= 2.0 * M_PI;
  while (a < -M_PI) a += 2.0 * M_PI;
  return a;
}

}  // namespace

double yaw_enu_rad(const Eigen::Quaterniond& body_to_enu) {
  const Eigen::Vector3d x = body_to_enu * Eigen::Vector3d::UnitX();
  return std::atan2(x.y(), x.x());
}

void MotionHold::on_fix(const PositionSolution& fix, std::int64_t meas_ns, const ImuSample* imu) {
  last_fix_ = fix;
  have_fix_ = true;
  fix_meas_ns_ = meas_ns;
  const Eigen::Vector3d llh = geo::ecef_to_llh(fix.ecef_m);
  enu_from_ecef_ = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  has_yaw_ = imu != nullptr && imu->has_attitude;
  if (has_yaw_) yaw_rad_ = yaw_enu_rad(imu->attitude);
}

bool MotionHold::predict(std::int64_t t_ns, const ImuSample* imu, PositionSolution* out,
                         double* dt_s, bool* used_imu) const {
  if (!have_fix_) return false;
  const double dt = static_cast<double>(t_ns - fix_meas_ns_) * 1e-9;
  if (dt < 0.0 || dt > options_.max_age_s) return false;
  *out = last_fix_;
  out->sats.clear();
  Eigen::Vector3d v_enu = enu_from_ecef_ * last_fix_.vel_ecef_m_s;
  if (!last_fix_.has_velocity) v_enu.setZero();
  double dyaw = 0.0;
  *used_imu = false;
  if (imu != nullptr && imu->has_attitude && has_yaw_) {
    dyaw = wrap_pi(yaw_enu_rad(imu->attitude) - yaw_rad_);
    *used_imu = true;
  }
  // Constant turn rate over the interval: the chord points along the mean heading.
  const double half = 0.5 * dyaw;
  const Eigen::Vector3d chord(std::cos(half) * v_enu.x() - std::sin(half) * v_enu.y(),
                              std::sin(half) * v_enu.x() + std::cos(half) * v_enu.y(), v_enu.z());
  const Eigen::Vector3d v_now(std::cos(dyaw) * v_enu.x() - std::sin(dyaw) * v_enu.y(),
                              std::sin(dyaw) * v_enu.x() + std::cos(dyaw) * v_enu.y(), v_enu.z());
  const Eigen::Matrix3d ecef_from_enu = enu_from_ecef_.transpose();
  out->ecef_m = last_fix_.ecef_m + ecef_from_enu * (chord * dt);
  out->vel_ecef_m_s = ecef_from_enu * v_now;
  out->t = GnssTime{last_fix_.t.ns + (t_ns - fix_meas_ns_)};
  const double q = options_.accel_sigma_m_s2 * 0.5 * dt * dt;
  Eigen::Matrix3d grow = Eigen::Matrix3d::Identity() * (q * q);
  if (last_fix_.has_velocity) {
    grow += enu_from_ecef_ * last_fix_.vel_cov_ecef_m2_s2 * enu_from_ecef_.transpose() * (dt * dt);
  }
  out->cov_enu_m2 = last_fix_.cov_enu_m2 + grow;
  out->cov_ecef_m2 = ecef_from_enu * out->cov_enu_m2 * enu_from_ecef_;
  out->n_used = 0;
  out->n_aiding_rows = 0;
  out->quality = *used_imu ? NavQuality::kDeadReckoning : NavQuality::kHold;
  out->rtk = RtkDetails{};
  *dt_s = dt;
  return out->ecef_m.allFinite() && out->cov_enu_m2.allFinite();
}

}  // namespace canyon
