// The IMU factor of the fusion window: keyframes i and j tied by their preintegrated IMU
// (imu_preintegration.h), with the bias random walk between them.
//
// Parameter blocks (the window's keyframe layout): pose [p (3), q (4, Eigen x y z w; body to
// world)] on ceres::ProductManifold<EuclideanManifold<3>, EigenQuaternionManifold>, and motion
// [v (3), b_a (3), b_g (3)]. The 15 residuals, whitened by the preintegration's covariance and the
// random walks over the interval:
//   r_theta = Log((dR Exp(J_r_bg db_g))^T R_i^T R_j)
//   r_v     = R_i^T (v_j - v_i - g T) - (dv + J_v_ba db_a + J_v_bg db_g)
//   r_p     = R_i^T (p_j - p_i - v_i T - g T^2 / 2) - (dp + J_p_ba db_a + J_p_bg db_g)
//   r_ba    = b_a,j - b_a,i,   r_bg = b_g,j - b_g,i
// with db = b_i - (the preintegration's linearisation point). Automatic differentiation gives
// the Jacobians; the caller re-integrates when |db| grows past its threshold.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/rotation.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/fusion/imu_preintegration.h"

namespace canyon::fusion {

class ImuFactor {
 public:
  static constexpr int kResiduals = 15;
  static constexpr int kPoseSize = 7, kMotionSize = 9;

  ImuFactor(const ImuPreintegration& pre, const Eigen::Vector3d& gravity_m_s2)
      : pre_(pre), g_(gravity_m_s2) {
    Eigen::Matrix<double, 15, 15> cov = Eigen::Matrix<double, 15, 15>::Zero();
    cov.topLeftCorner<9, 9>() = pre.covariance();
    const double t = pre.dt_s();
    const ImuNoise& n = pre.noise();
    cov.block<3, 3>(9, 9) =
        Eigen::Matrix3d::Identity() * n.accel_bias_m_s3_sqrt_hz * n.accel_bias_m_s3_sqrt_hz * t;
    cov.block<3, 3>(12, 12) =
        Eigen::Matrix3d::Identity() * n.gyro_bias_rad_s2_sqrt_hz * n.gyro_bias_rad_s2_sqrt_hz * t;
    // sqrt_info^T sqrt_info = cov^-1.
    const Eigen::Matrix<double, 15, 15> info = cov.inverse();
    sqrt_info_ = Eigen::LLT<Eigen::Matrix<double, 15, 15>>(0.5 * (info + info.transpose()))
                     .matrixL()
                     .transpose();
  }

  // The unwhitened residual's covariance inverse square root (tests, diagnostics).
  const Eigen::Matrix<double, 15, 15>& sqrt_information() const { return sqrt_info_; }

  template <typename T>
  bool operator()(const T* pose_i, const T* motion_i, const T* pose_j, const T* motion_j,
                  T* residual) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Vec3> p_i(pose_i), p_j(pose_j);
    const Eigen::Map<const Eigen::Quaternion<T>> q_i(pose_i + 3), q_j(pose_j + 3);
    const Eigen::Map<const Vec3> v_i(motion_i), ba_i(motion_i + 3), bg_i(motion_i + 6);
    const Eigen::Map<const Vec3> v_j(motion_j), ba_j(motion_j + 3), bg_j(motion_j + 6);
    const Vec3 dba = ba_i - pre_.accel_bias_m_s2().cast<T>();
    const Vec3 dbg = bg_i - pre_.gyro_bias_rad_s().cast<T>();
    const T dt(pre_.dt_s());
    const Vec3 g = g_.cast<T>();

    // dR corrected for the gyro bias, as a quaternion.
    const Vec3 phi = pre_.j_r_bg().cast<T>() * dbg;
    T corr_wxyz[4];
    ceres::AngleAxisToQuaternion(phi.data(), corr_wxyz);
    const Eigen::Quaternion<T> q_corr =
        Eigen::Quaternion<T>(Eigen::Quaterniond(pre_.delta_r()).cast<T>()) *
        Eigen::Quaternion<T>(corr_wxyz[0], corr_wxyz[1], corr_wxyz[2], corr_wxyz[3]);
    const Eigen::Quaternion<T> q_err = q_corr.conjugate() * q_i.conjugate() * q_j;
    const T err_wxyz[4] = {q_err.w(), q_err.x(), q_err.y(), q_err.z()};
    Eigen::Matrix<T, 15, 1> r;
    ceres::QuaternionToAngleAxis(err_wxyz, r.data());

    const Eigen::Quaternion<T> q_i_inv = q_i.conjugate();
    const Vec3 dv = pre_.delta_v_m_s().cast<T>() + pre_.j_v_ba().cast<T>() * dba +
                    pre_.j_v_bg().cast<T>() * dbg;
    const Vec3 dp =
        pre_.delta_p_m().cast<T>() + pre_.j_p_ba().cast<T>() * dba + pre_.j_p_bg().cast<T>() * dbg;
    r.template segment<3>(3) = q_i_inv * (v_j - v_i - g * dt) - dv;
    r.template segment<3>(6) = q_i_inv * (p_j - p_i - v_i * dt - T(0.5) * g * dt * dt) - dp;
    r.template segment<3>(9) = ba_j - ba_i;
    r.template segment<3>(12) = bg_j - bg_i;
    Eigen::Map<Eigen::Matrix<T, 15, 1>> out(residual);
    out = sqrt_info_.cast<T>() * r;
    return true;
  }

  static ceres::CostFunction* create(const ImuPreintegration& pre,
                                     const Eigen::Vector3d& gravity_m_s2) {
    return new ceres::AutoDiffCostFunction<ImuFactor, kResiduals, kPoseSize, kMotionSize, kPoseSize,
                                           kMotionSize>(new ImuFactor(pre, gravity_m_s2));
  }

 private:
  ImuPreintegration pre_;
  Eigen::Vector3d g_;
  Eigen::Matrix<double, 15, 15> sqrt_info_;
};

}  // namespace canyon::fusion
