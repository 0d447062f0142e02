// A GNSS position (RTK fixed/float, CR-WLS) as a factor on a keyframe's pose: the antenna at
// p + R l (l the body-frame lever arm) against the measured position, whitened by its
// covariance. Seed A's claim 4 (the fixed RTK position fed back to the LIO) enters the window
// this way.
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace canyon::fusion {

class PositionFactor {
 public:
  PositionFactor(const Eigen::Vector3d& position_m, const Eigen::Matrix3d& cov_m2,
                 const Eigen::Vector3d& lever_arm_m)
      : z_(position_m), lever_(lever_arm_m) {
    const Eigen::Matrix3d info = cov_m2.inverse();
    sqrt_info_ = Eigen::LLT<Eigen::Matrix3d>(0.5 * (info + info.transpose())).matrixL().transpose();
  }

  template <typename T>
  bool operator()(const T* pose, T* residual) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(pose);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Matrix<T, 3, 1> e = p + q * lever_.cast<T>() - z_.cast<T>();
    Eigen::Map<Eigen::Matrix<T, 3, 1>> out(residual);
    out = sqrt_info_.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* create(const Eigen::Vector3d& position_m,
                                     const Eigen::Matrix3d& cov_m2,
                                     const Eigen::Vector3d& lever_arm_m) {
    return new ceres::AutoDiffCostFunction<PositionFactor, 3, 7>(
        new PositionFactor(position_m, cov_m2, lever_arm_m));
  }

 private:
  Eigen::Vector3d z_, lever_;
  Eigen::Matrix3d sqrt_info_;
};

}  // namespace canyon::fusion

namespace canyon::fusion {

// An AHRS tilt (roll and pitch, not heading) as a factor on a keyframe's attitude: the world's up
// seen in the body, R^T e_up, against the AHRS's R_m^T e_up, sigma per axis in rad. The IMU
// vendor's filter levels its attitude with the accelerometers over minutes; in the window it
// keeps a GNSS error's apparent acceleration from being explained as a tilt.
class TiltFactor {
 public:
  TiltFactor(const Eigen::Quaterniond& measured_body_to_world, double sigma_rad)
      : up_body_(measured_body_to_world.conjugate() * Eigen::Vector3d::UnitZ()),
        inv_sigma_(1.0 / sigma_rad) {}

  template <typename T>
  bool operator()(const T* pose, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Matrix<T, 3, 1> up = q.conjugate() * Eigen::Matrix<T, 3, 1>(T(0), T(0), T(1));
    Eigen::Map<Eigen::Matrix<T, 3, 1>> out(residual);
    out = (up - up_body_.cast<T>()) * T(inv_sigma_);
    return true;
  }

  static ceres::CostFunction* create(const Eigen::Quaterniond& measured, double sigma_rad) {
    return new ceres::AutoDiffCostFunction<TiltFactor, 3, 7>(new TiltFactor(measured, sigma_rad));
  }

 private:
  Eigen::Vector3d up_body_;
  double inv_sigma_;
};

}  // namespace canyon::fusion
