// IMU preintegration between two keyframes i and j (Forster, Carlone, Dellaert & Scaramuzza,
// "On-Manifold Preintegration for Real-Time Visual-Inertial Odometry", T-RO 2017), the one
// preintegration of the fusion window (seed A's LIO and seed B's GNSS/visual/inertial graph).
//
// Model: gyro w = w_true + b_g + n_g, accelerometer f = R^T (a - g) + b_a + n_a (specific force
// in the body frame; g the world gravity vector, e.g. (0, 0, -9.80665) in ENU). With the biases
// held at their linearisation point (b_a0, b_g0) the increments
//   dR = prod Exp((w_k - b_g) dt_k),  dv = sum dR_m (f_k - b_a) dt_k,  dp = sum (dv dt + dR_m ...
//   dt^2 / 2)
// depend only on the samples, and the keyframe states satisfy
//   R_j = R_i dR,  v_j = v_i + g T + R_i dv,  p_j = p_i + v_i T + g T^2 / 2 + R_i dp.
// Integration is mid-point: each step uses the mean of its two samples, and the rotation at the
// middle of the step for the accelerometer. The bias Jacobians are the exact derivatives of this
// discrete scheme (right Jacobians of SO(3), not their first-order approximations), so the
// first-order bias correction of the residual matches re-integration to second order, and the
// covariance of (dtheta, dv, dp) is propagated with the same linearisation.
//
// Pure: no allocation after construction (the samples are not stored; re-integrating for a new
// bias linearisation point is the caller's, who keeps the samples of its window).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

namespace canyon::fusion {

struct ImuNoise {
  // Continuous-time white-noise densities (Xsens MTi-class defaults: 0.01 deg/s/sqrt(Hz) gyro,
  // 100 ug/sqrt(Hz) accelerometer) and the bias random walks.
  double gyro_rad_s_sqrt_hz = 1.7e-4;
  double accel_m_s2_sqrt_hz = 1.0e-3;
  double gyro_bias_rad_s2_sqrt_hz = 2.0e-5;
  double accel_bias_m_s3_sqrt_hz = 1.0e-4;
};

// SO(3) helpers (rotation vectors in rad).
Eigen::Matrix3d skew(const Eigen::Vector3d& v);
Eigen::Matrix3d so3_exp(const Eigen::Vector3d& phi);
Eigen::Vector3d so3_log(const Eigen::Matrix3d& r);
// Right Jacobian: Exp(phi + d) ~= Exp(phi) Exp(Jr(phi) d).
Eigen::Matrix3d so3_right_jacobian(const Eigen::Vector3d& phi);

class ImuPreintegration {
 public:
  // Error-state order of the covariance and the residual: rotation, velocity, position.
  static constexpr int kRot = 0, kVel = 3, kPos = 6;
  using Matrix9 = Eigen::Matrix<double, 9, 9>;

  ImuPreintegration(const Eigen::Vector3d& accel_bias_m_s2, const Eigen::Vector3d& gyro_bias_rad_s,
                    const ImuNoise& noise = ImuNoise{});

  // Back to the empty interval at a new bias linearisation point.
  void reset(const Eigen::Vector3d& accel_bias_m_s2, const Eigen::Vector3d& gyro_bias_rad_s);
  // The same samples integrated again at new biases (exact, where the bias Jacobians are first
  // order): the window does it when a keyframe's bias estimate moves past its threshold.
  void reintegrate(const Eigen::Vector3d& accel_bias_m_s2, const Eigen::Vector3d& gyro_bias_rad_s);

  // One step of dt_s between two consecutive samples (their measured specific force and rate).
  // dt_s <= 0 or non-finite samples are ignored (returns false).
  bool integrate(const Eigen::Vector3d& accel0_m_s2, const Eigen::Vector3d& gyro0_rad_s,
                 const Eigen::Vector3d& accel1_m_s2, const Eigen::Vector3d& gyro1_rad_s,
                 double dt_s);

  // Room for this many integrate() steps: a copy or integrate() within it allocates nothing.
  void reserve(std::size_t steps) { steps_.reserve(steps); }

  double dt_s() const { return dt_s_; }
  const Eigen::Matrix3d& delta_r() const { return dr_; }
  const Eigen::Vector3d& delta_v_m_s() const { return dv_; }
  const Eigen::Vector3d& delta_p_m() const { return dp_; }
  const Eigen::Vector3d& accel_bias_m_s2() const { return ba_; }
  const Eigen::Vector3d& gyro_bias_rad_s() const { return bg_; }
  // Covariance of (dtheta, dv, dp), dtheta the right perturbation of dR.
  const Matrix9& covariance() const { return cov_; }
  const ImuNoise& noise() const { return noise_; }

  // Bias Jacobians: dR(b_g + d) ~= dR Exp(J_r_bg d), dv(b + d) ~= dv + J_v_ba d_a + J_v_bg d_g, ...
  const Eigen::Matrix3d& j_r_bg() const { return j_r_bg_; }
  const Eigen::Matrix3d& j_v_ba() const { return j_v_ba_; }
  const Eigen::Matrix3d& j_v_bg() const { return j_v_bg_; }
  const Eigen::Matrix3d& j_p_ba() const { return j_p_ba_; }
  const Eigen::Matrix3d& j_p_bg() const { return j_p_bg_; }

  // The increments at other biases, to first order (what the factor's residual uses).
  Eigen::Matrix3d corrected_delta_r(const Eigen::Vector3d& gyro_bias_rad_s) const;
  Eigen::Vector3d corrected_delta_v(const Eigen::Vector3d& accel_bias_m_s2,
                                    const Eigen::Vector3d& gyro_bias_rad_s) const;
  Eigen::Vector3d corrected_delta_p(const Eigen::Vector3d& accel_bias_m_s2,
                                    const Eigen::Vector3d& gyro_bias_rad_s) const;

 private:
  ImuNoise noise_;
  Eigen::Vector3d ba_, bg_;
  double dt_s_ = 0.0;
  Eigen::Matrix3d dr_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d dv_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d dp_ = Eigen::Vector3d::Zero();
  Matrix9 cov_ = Matrix9::Zero();
  Eigen::Matrix3d j_r_bg_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d j_v_ba_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d j_v_bg_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d j_p_ba_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d j_p_bg_ = Eigen::Matrix3d::Zero();
  // The steps integrated since the last reset (for reintegrate()).
  struct Step {
    Eigen::Vector3d a0, g0, a1, g1;
    double dt_s;
  };
  std::vector<Step> steps_;
};

}  // namespace canyon::fusion
