#include "core/fusion/imu_preintegration.h"

#include <cmath>

namespace canyon::fusion {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return s;
}

Eigen::Matrix3d so3_exp(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  if (a < 1e-12) return Eigen::Matrix3d::Identity() + skew(phi);
  return Eigen::AngleAxisd(a, phi / a).toRotationMatrix();
}

Eigen::Vector3d so3_log(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

Eigen::Matrix3d so3_right_jacobian(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  const Eigen::Matrix3d k = skew(phi);
  if (a < 1e-6) return Eigen::Matrix3d::Identity() - 0.5 * k + k * k / 6.0;
  const double a2 = a * a;
  return Eigen::Matrix3d::Identity() - (1.0 - std::cos(a)) / a2 * k +
         (a - std::sin(a)) / (a2 * a) * k * k;
}

ImuPreintegration::ImuPreintegration(const Eigen::Vector3d& accel_bias_m_s2,
                                     const Eigen::Vector3d& gyro_bias_rad_s, const ImuNoise& noise)
    : noise_(noise), ba_(accel_bias_m_s2), bg_(gyro_bias_rad_s) {}

void ImuPreintegration::reset(const Eigen::Vector3d& accel_bias_m_s2,
                              const Eigen::Vector3d& gyro_bias_rad_s) {
  std::vector<Step> steps = std::move(steps_);  // keeps its capacity
  *this = ImuPreintegration(accel_bias_m_s2, gyro_bias_rad_s, noise_);
  steps_ = std::move(steps);
  steps_.clear();
}

void ImuPreintegration::reintegrate(const Eigen::Vector3d& accel_bias_m_s2,
                                    const Eigen::Vector3d& gyro_bias_rad_s) {
  std::vector<Step> steps = std::move(steps_);
  reset(accel_bias_m_s2, gyro_bias_rad_s);
  steps_.reserve(steps.size());
  for (const Step& k : steps) integrate(k.a0, k.g0, k.a1, k.g1, k.dt_s);
}

bool ImuPreintegration::integrate(const Eigen::Vector3d& accel0_m_s2,
                                  const Eigen::Vector3d& gyro0_rad_s,
                                  const Eigen::Vector3d& accel1_m_s2,
                                  const Eigen::Vector3d& gyro1_rad_s, double dt_s) {
  if (!(dt_s > 0.0) || !std::isfinite(dt_s) || !accel0_m_s2.allFinite() ||
      !accel1_m_s2.allFinite() || !gyro0_rad_s.allFinite() || !gyro1_rad_s.allFinite()) {
    return false;
  }
  steps_.push_back(Step{accel0_m_s2, gyro0_rad_s, accel1_m_s2, gyro1_rad_s, dt_s});
  const double dt = dt_s;
  const Eigen::Vector3d a = 0.5 * (accel0_m_s2 + accel1_m_s2) - ba_;
  const Eigen::Vector3d phi = (0.5 * (gyro0_rad_s + gyro1_rad_s) - bg_) * dt;
  const Eigen::Matrix3d e_half = so3_exp(0.5 * phi);
  const Eigen::Matrix3d e_full = so3_exp(phi);
  const Eigen::Matrix3d jr_half = so3_right_jacobian(0.5 * phi);
  const Eigen::Matrix3d jr_full = so3_right_jacobian(phi);
  const Eigen::Matrix3d rm = dr_ * e_half;  // rotation at the middle of the step
  const Eigen::Matrix3d rm_ax = rm * skew(a);

  // Covariance of (dtheta, dv, dp): A eps + B (eta_g, eta_a), the averaged sample's white noise
  // with variance density / dt.
  Matrix9 A = Matrix9::Identity();
  A.block<3, 3>(kRot, kRot) = e_full.transpose();
  A.block<3, 3>(kVel, kRot) = -rm_ax * e_half.transpose() * dt;
  A.block<3, 3>(kPos, kRot) = -0.5 * rm_ax * e_half.transpose() * dt * dt;
  A.block<3, 3>(kPos, kVel) = Eigen::Matrix3d::Identity() * dt;
  Eigen::Matrix<double, 9, 6> B = Eigen::Matrix<double, 9, 6>::Zero();
  B.block<3, 3>(kRot, 0) = jr_full * dt;
  B.block<3, 3>(kVel, 0) = -rm_ax * jr_half * (0.5 * dt) * dt;
  B.block<3, 3>(kPos, 0) = -0.5 * rm_ax * jr_half * (0.5 * dt) * dt * dt;
  B.block<3, 3>(kVel, 3) = rm * dt;
  B.block<3, 3>(kPos, 3) = 0.5 * rm * dt * dt;
  Eigen::Matrix<double, 6, 1> q;
  const double qg = noise_.gyro_rad_s_sqrt_hz * noise_.gyro_rad_s_sqrt_hz / dt;
  const double qa = noise_.accel_m_s2_sqrt_hz * noise_.accel_m_s2_sqrt_hz / dt;
  q << qg, qg, qg, qa, qa, qa;
  cov_ = A * cov_ * A.transpose() + B * q.asDiagonal() * B.transpose();

  // Bias Jacobians: exact derivatives of this step (right perturbations of the rotations).
  const Eigen::Matrix3d j_rm = e_half.transpose() * j_r_bg_ - jr_half * (0.5 * dt);
  j_p_ba_ += j_v_ba_ * dt - 0.5 * rm * dt * dt;
  j_p_bg_ += j_v_bg_ * dt - 0.5 * rm_ax * j_rm * dt * dt;
  j_v_ba_ -= rm * dt;
  j_v_bg_ -= rm_ax * j_rm * dt;
  j_r_bg_ = e_full.transpose() * j_r_bg_ - jr_full * dt;

  // The increments.
  const Eigen::Vector3d u = rm * a;
  dp_ += dv_ * dt + 0.5 * u * dt * dt;
  dv_ += u * dt;
  dr_ = dr_ * e_full;
  dt_s_ += dt;
  return true;
}

Eigen::Matrix3d ImuPreintegration::corrected_delta_r(const Eigen::Vector3d& gyro_bias_rad_s) const {
  return dr_ * so3_exp(j_r_bg_ * (gyro_bias_rad_s - bg_));
}

Eigen::Vector3d ImuPreintegration::corrected_delta_v(const Eigen::Vector3d& accel_bias_m_s2,
                                                     const Eigen::Vector3d& gyro_bias_rad_s) const {
  return dv_ + j_v_ba_ * (accel_bias_m_s2 - ba_) + j_v_bg_ * (gyro_bias_rad_s - bg_);
}

Eigen::Vector3d ImuPreintegration::corrected_delta_p(const Eigen::Vector3d& accel_bias_m_s2,
                                                     const Eigen::Vector3d& gyro_bias_rad_s) const {
  return dp_ + j_p_ba_ * (accel_bias_m_s2 - ba_) + j_p_bg_ * (gyro_bias_rad_s - bg_);
}

}  // namespace canyon::fusion
