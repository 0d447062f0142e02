// How the fusion window's GNSS factors see a receiver: the keyframe state moved to the GNSS epoch
// by the IMU, the antenna by the lever arm, and the local world frame tied to ECEF by seed B's
// 4-DOF link T_WL^WE = T_WG^WE T_WL^WG (Eq. 15: a yaw and a translation from the window's world
// frame into the ENU frame at a fixed anchor; roll and pitch are observable from gravity).
//
// Link parameter block (4): [yaw_rad, t_e_m, t_n_m, t_u_m]:
//   p_enu = Rz(yaw) p_world + t,   p_ecef = anchor + R_enu_to_ecef p_enu.
// An epoch between keyframes k and k+1 is reached from k by the preintegration of the IMU
// samples from t_k to the epoch, not Eq. 18's linear interpolation (under an acceleration a it errs
// by a t1 t2 / 2, t1 and t2 the epoch's distances to the keyframes: 3 cm at 1 m/s^2 a quarter
// second from both, a sixth of an L1 cycle), bias-corrected to first order like ImuFactor:
//   R = R_k dR Exp(J_r_bg db_g),  v = v_k + g T + R_k dv(b),  p = p_k + v_k T + g T^2/2 + R_k dp(b)
// and the antenna at p + R l moves at v + R (w x l), w the epoch's gyro rate less the bias.
#pragma once

#include <ceres/rotation.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/fusion/imu_preintegration.h"
#include "core/geo/geodesy.h"

namespace canyon::fusion {

inline constexpr int kLinkSize = 4;

// The ENU frame the link maps into: its origin (ECEF) and rotation.
struct EnuAnchor {
  Eigen::Vector3d origin_ecef_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d enu_to_ecef = Eigen::Matrix3d::Identity();

  static EnuAnchor at(const Eigen::Vector3d& origin_ecef_m) {
    const Eigen::Vector3d llh = geo::ecef_to_llh(origin_ecef_m);
    return {origin_ecef_m, geo::ecef_to_enu_rotation(llh.x(), llh.y()).transpose()};
  }
};

// Where a GNSS epoch sits relative to its keyframe: the IMU preintegrated from the keyframe to
// the epoch (an empty one at the keyframe itself), the gyro rate at the epoch, the window's
// gravity and lever arm, and the anchor.
struct EpochLink {
  ImuPreintegration pre{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  Eigen::Vector3d gyro_rad_s = Eigen::Vector3d::Zero();
  Eigen::Vector3d gravity_m_s2 = Eigen::Vector3d(0.0, 0.0, -9.80665);
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();
  EnuAnchor anchor;
};

// The antenna's ECEF position and velocity at the epoch from the keyframe's pose [p, q (x y z
// w)], motion [v, b_a, b_g] and the link.
template <typename T>
void antenna_ecef(const EpochLink& e, const T* pose, const T* motion, const T* link,
                  Eigen::Matrix<T, 3, 1>* pos_ecef_m, Eigen::Matrix<T, 3, 1>* vel_ecef_m_s) {
  using Vec3 = Eigen::Matrix<T, 3, 1>;
  const Eigen::Map<const Vec3> p_k(pose), v_k(motion), ba(motion + 3), bg(motion + 6);
  const Eigen::Map<const Eigen::Quaternion<T>> q_k(pose + 3);
  const ImuPreintegration& pre = e.pre;
  const Vec3 dba = ba - pre.accel_bias_m_s2().cast<T>();
  const Vec3 dbg = bg - pre.gyro_bias_rad_s().cast<T>();
  const T dt(pre.dt_s());
  const Vec3 g = e.gravity_m_s2.cast<T>();
  const Vec3 phi = pre.j_r_bg().cast<T>() * dbg;
  T corr_wxyz[4];
  ceres::AngleAxisToQuaternion(phi.data(), corr_wxyz);
  const Eigen::Quaternion<T> q =
      q_k * Eigen::Quaternion<T>(Eigen::Quaterniond(pre.delta_r()).cast<T>()) *
      Eigen::Quaternion<T>(corr_wxyz[0], corr_wxyz[1], corr_wxyz[2], corr_wxyz[3]);
  const Vec3 dv =
      pre.delta_v_m_s().cast<T>() + pre.j_v_ba().cast<T>() * dba + pre.j_v_bg().cast<T>() * dbg;
  const Vec3 dp =
      pre.delta_p_m().cast<T>() + pre.j_p_ba().cast<T>() * dba + pre.j_p_bg().cast<T>() * dbg;
  const Vec3 p = p_k + v_k * dt + static_cast<T>(0.5) * g * dt * dt + q_k * dp;
  const Vec3 v = v_k + g * dt + q_k * dv;
  const Vec3 lever = e.lever_arm_m.cast<T>();
  const Vec3 omega = e.gyro_rad_s.cast<T>() - bg;
  const Vec3 p_ant = p + q * lever;
  const Vec3 v_ant = v + q * omega.cross(lever);
  // Rz(yaw) into ENU, then the anchor's rotation into ECEF.
  const T c = cos(link[0]), s = sin(link[0]);
  const Vec3 p_enu(c * p_ant.x() - s * p_ant.y() + link[1], s * p_ant.x() + c * p_ant.y() + link[2],
                   p_ant.z() + link[3]);
  const Vec3 v_enu(c * v_ant.x() - s * v_ant.y(), s * v_ant.x() + c * v_ant.y(), v_ant.z());
  const Eigen::Matrix<T, 3, 3> r = e.anchor.enu_to_ecef.cast<T>();
  if (pos_ecef_m != nullptr) *pos_ecef_m = e.anchor.origin_ecef_m.cast<T>() + r * p_enu;
  if (vel_ecef_m_s != nullptr) *vel_ecef_m_s = r * v_enu;
}

}  // namespace canyon::fusion
