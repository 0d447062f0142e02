// Vehicle motion constraints of the fusion window: a wheeled vehicle does not slide sideways nor
// leave the road, so the velocity of its reference point (the vehicle frame's origin: x forward,
// y left, z up) has no lateral and no vertical component (the non-holonomic constraint, NHC).
// On a LiDAR scan that sees only the road plane, horizontal translation and heading are not
// observable from the LiDAR; these pseudo-measurements keep the IMU's velocity on the vehicle's
// heading, so it cannot integrate an unobserved lateral velocity into position.
//
// The vehicle frame is given in the IMU frame (imu_T_vehicle: rotation R_iv, origin r_iv). With
// the keyframe's pose (p, q = R_wi) and velocity v (world), the vehicle origin moves at
//   v_veh = R_iv^T (R_wi^T v + w x r_iv)
// (w: the body rate, the gyro less its bias at the keyframe, held fixed in the factor); the
// residual is [v_veh,y / sigma_lateral, v_veh,z / sigma_vertical] (a sigma of 0 drops that row:
// weight zero).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace canyon::fusion {

// The vehicle frame and the constraint's sigmas; the default (both zero) is no constraint.
struct VehicleConstraint {
  Eigen::Matrix3d imu_R_vehicle = Eigen::Matrix3d::Identity();
  Eigen::Vector3d imu_p_vehicle_m = Eigen::Vector3d::Zero();  // vehicle origin, IMU frame
  Eigen::Vector3d body_rate_rad_s = Eigen::Vector3d::Zero();  // IMU frame, bias removed
  double lateral_sigma_m_s = 0.0;
  double vertical_sigma_m_s = 0.0;
};

class VehicleVelocityFactor {
 public:
  static constexpr int kResiduals = 2;
  explicit VehicleVelocityFactor(const VehicleConstraint& c)
      : vehicle_R_imu_(c.imu_R_vehicle.transpose()),
        rate_offset_m_s_(c.body_rate_rad_s.cross(c.imu_p_vehicle_m)),
        w_lateral_(c.lateral_sigma_m_s > 0.0 ? 1.0 / c.lateral_sigma_m_s : 0.0),
        w_vertical_(c.vertical_sigma_m_s > 0.0 ? 1.0 / c.vertical_sigma_m_s : 0.0) {}

  // The vehicle origin's velocity in the vehicle frame (tests, diagnostics).
  template <typename T>
  Eigen::Matrix<T, 3, 1> vehicle_velocity(const T* pose, const T* motion) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> v(motion);
    return vehicle_R_imu_.cast<T>() * (q.conjugate() * v + rate_offset_m_s_.cast<T>());
  }

  template <typename T>
  bool operator()(const T* pose, const T* motion, T* residual) const {
    const Eigen::Matrix<T, 3, 1> u = vehicle_velocity(pose, motion);
    residual[0] = u.y() * static_cast<T>(w_lateral_);
    residual[1] = u.z() * static_cast<T>(w_vertical_);
    return true;
  }

  static ceres::CostFunction* create(const VehicleConstraint& c) {
    return new ceres::AutoDiffCostFunction<VehicleVelocityFactor, kResiduals, 7, 9>(
        new VehicleVelocityFactor(c));
  }

 private:
  Eigen::Matrix3d vehicle_R_imu_;
  Eigen::Vector3d rate_offset_m_s_;  // w x r_iv, IMU frame
  double w_lateral_, w_vertical_;
};

}  // namespace canyon::fusion
