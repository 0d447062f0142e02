// Xsens AHRS simulator: true specific force and rate with noise and bias, attitude with AHRS error.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

#include "core/common/result.h"
#include "core/time/gnss_time.h"
#include "tools/sim/sim_interfaces.h"
#include "tools/sim/xbus_writer.h"

namespace canyon::sim {

// One sample, as sent and as it truly was (the truth is for tests and labels, never written).
struct ImuMeasurement {
  std::int64_t t_ns = 0;  // scenario time
  GnssTime time;          // GPST
  MtData2Sample wire;     // what goes into the Xbus frame
  Eigen::Quaterniond enu_from_sensor = Eigen::Quaterniond::Identity();       // AHRS output
  Eigen::Quaterniond true_enu_from_sensor = Eigen::Quaterniond::Identity();  // truth
  Eigen::Vector3d accel_m_s2 = Eigen::Vector3d::Zero();  // measured specific force, sensor
  Eigen::Vector3d gyro_rad_s = Eigen::Vector3d::Zero();  // measured rate, sensor
  Eigen::Vector3d true_accel_m_s2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d true_gyro_rad_s = Eigen::Vector3d::Zero();
  // AHRS attitude error as a small rotation about the ENU axes (east, north: tilt; up: heading):
  // enu_from_sensor = Rz(up) Ry(north) Rx(east) true_enu_from_sensor.
  Eigen::Vector3d attitude_error_rad = Eigen::Vector3d::Zero();
};

// The sensor's true state at scenario time t_s: attitude (sensor to ENU), position and velocity
// (scene ENU) of the IMU, the vehicle's state moved through the mount's lever arm and rotation.
struct ImuTruth {
  Eigen::Matrix3d enu_from_sensor = Eigen::Matrix3d::Identity();
  Eigen::Vector3d pos_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d vel_m_s = Eigen::Vector3d::Zero();
};
ImuTruth imu_truth(const Trajectory& trajectory, const Mount& mount, double t_s);

// The sensor model, per ImuSimOptions:
// - accelerometer: f = R_sensor^T (a_kin(imu) + g up) + b_a + n_a, where a_kin(imu) carries the
//   lever-arm terms alpha x r + omega x (omega x r) of the mount; gyro: R^T omega + b_g + n_g;
//   b_* are turn-on biases of the configured size with a random sign per axis, n_* white;
// - attitude (the AHRS filter's output): roll/pitch error a first-order Gauss-Markov process of
//   stationary sigma roll_pitch_sigma_rad and time constant roll_pitch_correlation_s; heading
//   error a constant drift of heading_drift_rad_per_s (random sign) plus a random walk.
// Samples are drawn in order (the errors are processes in time) from one seeded stream.
class ImuSimulator {
 public:
  static Result<ImuSimulator> create(const Trajectory& trajectory, const Mount& mount,
                                     const ImuSimOptions& options);

  // Samples at k / rate_hz for every k with the time inside [0, trajectory.duration_s()].
  std::int64_t sample_count() const { return sample_count_; }
  // The next sample; false after the last.
  bool next(ImuMeasurement* out);

  const Eigen::Vector3d& gyro_bias_rad_s() const { return gyro_bias_; }
  const Eigen::Vector3d& accel_bias_m_s2() const { return accel_bias_; }
  double heading_drift_rad_per_s() const { return drift_rad_s_; }  // signed

 private:
  ImuSimulator() = default;
  double normal();

  const Trajectory* trajectory_ = nullptr;
  Mount mount_;
  ImuSimOptions options_;
  std::int64_t sample_count_ = 0;
  std::int64_t k_ = 0;
  std::uint64_t rng_ = 0;
  double spare_ = 0.0;
  bool has_spare_ = false;
  Eigen::Vector3d gyro_bias_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_bias_ = Eigen::Vector3d::Zero();
  double drift_rad_s_ = 0.0;
  double tilt_east_rad_ = 0.0;
  double tilt_north_rad_ = 0.0;
  double heading_walk_rad_ = 0.0;
};

}  // namespace canyon::sim
