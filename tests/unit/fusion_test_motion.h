// A smooth vehicle-like motion with its exact angular rate and specific force, sampled as an IMU
// (the fusion tests' truth).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "core/fusion/imu_preintegration.h"

namespace canyon::fusion {

inline const Eigen::Vector3d kGravity(0.0, 0.0, -9.80665);
inline constexpr double kRate_hz = 200.0;

// A vehicle-like motion: position, and attitude as a rotation vector phi(t).
struct Trajectory {
  Eigen::Vector3d p(double t) const {
    return {8.0 * t + 2.0 * std::sin(0.7 * t), 3.0 * std::sin(0.4 * t), 0.3 * std::cos(0.9 * t)};
  }
  Eigen::Vector3d v(double t) const {
    return {8.0 + 1.4 * std::cos(0.7 * t), 1.2 * std::cos(0.4 * t), -0.27 * std::sin(0.9 * t)};
  }
  Eigen::Vector3d a(double t) const {
    return {-0.98 * std::sin(0.7 * t), -0.48 * std::sin(0.4 * t), -0.243 * std::cos(0.9 * t)};
  }
  Eigen::Vector3d phi(double t) const {
    return {0.05 * std::sin(1.1 * t), 0.04 * std::cos(0.8 * t), 0.3 * t + 0.2 * std::sin(0.5 * t)};
  }
  Eigen::Vector3d phi_dot(double t) const {
    return {0.055 * std::cos(1.1 * t), -0.032 * std::sin(0.8 * t), 0.3 + 0.1 * std::cos(0.5 * t)};
  }
  Eigen::Matrix3d r(double t) const { return so3_exp(phi(t)); }
  // d/dt Exp(phi) = Exp(phi) [Jr(phi) phi_dot]x: the body rate.
  Eigen::Vector3d gyro(double t) const { return so3_right_jacobian(phi(t)) * phi_dot(t); }
  Eigen::Vector3d accel(double t) const { return r(t).transpose() * (a(t) - kGravity); }
};

struct Samples {
  std::vector<Eigen::Vector3d> accel, gyro;
  double dt = 1.0 / kRate_hz;
};

// Any motion with accel(t) and gyro(t) (Trajectory's members).
template <class Motion>
inline Samples sample(const Motion& tr, double t0, double t1, const Eigen::Vector3d& ba,
                      const Eigen::Vector3d& bg, std::mt19937* rng = nullptr,
                      const ImuNoise& noise = ImuNoise{}) {
  Samples s;
  const int n = static_cast<int>(std::lround((t1 - t0) * kRate_hz));
  std::normal_distribution<double> unit(0.0, 1.0);
  const double sa = noise.accel_m_s2_sqrt_hz * std::sqrt(kRate_hz);
  const double sg = noise.gyro_rad_s_sqrt_hz * std::sqrt(kRate_hz);
  for (int k = 0; k <= n; ++k) {
    const double t = t0 + k * s.dt;
    Eigen::Vector3d a = tr.accel(t) + ba, g = tr.gyro(t) + bg;
    if (rng != nullptr) {
      for (int c = 0; c < 3; ++c) {
        a(c) += sa * unit(*rng);
        g(c) += sg * unit(*rng);
      }
    }
    s.accel.push_back(a);
    s.gyro.push_back(g);
  }
  return s;
}

}  // namespace canyon::fusion
