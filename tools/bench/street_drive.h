// A simulated HDL-32E drive through the seed's canyon 1 street, shared by the LiDAR benchmarks.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <numbers>
#include <vector>

#include "core/lidar/deskew.h"
#include "tools/sim/lidar_street_scene.h"

namespace canyon::bench {

inline constexpr std::int64_t kScanPeriodNs = 100'000'000;

struct StreetDrive {
  std::vector<testing::SyntheticScan> scans;
  std::vector<AttitudeSample> attitude;
  testing::MountedTrajectory traj;
};

// A 22 m street with 35 m facades (the seed's canyon 1), parked cars, a bus and shop-front
// columns, driven at 8 m/s with a gentle turn; 2170 firings x 32 beams per scan (HDL-32E at
// 10 Hz: ~69k rays), 1 cm range noise.
inline StreetDrive make_street_drive(int scans) {
  StreetDrive out;
  testing::StreetScene s;
  for (int k = -3; k < 30; ++k) {
    const double x = 15.0 * k;
    const double y = (k % 2 == 0) ? -8.0 : 5.5;
    s.boxes.emplace_back(Eigen::Vector3d(x, y, 0.0), Eigen::Vector3d(x + 4.5, y + 2.0, 1.6));
  }
  s.boxes.emplace_back(Eigen::Vector3d(40, -8, 0), Eigen::Vector3d(51, -5.5, 4.4));
  for (int k = -4; k < 40; ++k) {  // columns 0.8 m square every 12 m on both facades
    const double x = 12.0 * k + 3.0;
    s.boxes.emplace_back(Eigen::Vector3d(x, -11.0, 0.0), Eigen::Vector3d(x + 0.8, -10.2, 35.0));
    s.boxes.emplace_back(Eigen::Vector3d(x + 6.0, 10.2, 0.0), Eigen::Vector3d(x + 6.8, 11.0, 35.0));
  }
  out.traj.body.p0_m = Eigen::Vector3d(0, 0, 1.6);
  out.traj.body.v_m_s = Eigen::Vector3d(8.0, 0.0, 0.0);
  out.traj.body.yaw_rate_rad_s = 1.0 * std::numbers::pi / 180.0;
  for (int k = 0; k < scans; ++k) {
    out.scans.push_back(testing::cast_scan(s, out.traj, kScanPeriodNs * k, 2170, kScanPeriodNs,
                                           0.01, 100.0, 100 + static_cast<std::uint32_t>(k)));
  }
  out.attitude = testing::attitude_samples(out.traj.body, 0, kScanPeriodNs * (scans + 1));
  return out;
}

}  // namespace canyon::bench
