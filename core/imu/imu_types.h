// Inertial samples as the IMU/AHRS drivers deliver them (body frame, SI units).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

namespace canyon {

struct ImuSample {
  std::int64_t rx_mono_ns = 0;      // receive time
  std::int64_t sensor_time_ns = 0;  // device time (e.g. Xsens SampleTimeFine * 100 us), 0 unknown
  std::int64_t gnss_time_ns = 0;    // GPST ns from the device (Xsens UtcTime), 0 unknown
  Eigen::Vector3d accel_m_s2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_rad_s = Eigen::Vector3d::Zero();
  Eigen::Quaterniond attitude = Eigen::Quaterniond::Identity();  // body -> navigation (ENU)
  bool has_accel = false;
  bool has_gyro = false;
  bool has_attitude = false;
};

}  // namespace canyon
