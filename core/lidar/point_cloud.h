// LiDAR points and scans, shared by the Velodyne driver, the PCD reader and the NLOS pipeline.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "core/time/gnss_time.h"

namespace canyon {

// One return in the sensor frame (x forward, y left, z up for Velodyne), metres.
struct LidarPoint {
  float x_m = 0.0F;
  float y_m = 0.0F;
  float z_m = 0.0F;
  float intensity = 0.0F;
  std::int32_t dt_ns = 0;         // time of the point relative to the scan's t_start
  std::uint16_t ring = 0;         // laser index sorted by vertical angle, 0 = lowest
  std::uint8_t return_index = 0;  // 0 strongest/last single return; 1 second of dual return
};

struct PointCloud {
  std::int64_t t_start_mono_ns = 0;  // receive-clock time of the first point
  GnssTime t_start;                  // sensor/GNSS time of the first point when known
  bool has_gnss_time = false;
  std::uint16_t rings = 0;  // number of lasers
  std::vector<LidarPoint> points;
};

// The scan's end time (the LiDAR odometries' reference time) on the cloud's t_start_mono_ns
// clock: t_start_mono_ns + the largest point offset.
inline std::int64_t scan_end_ns(const PointCloud& cloud) {
  std::int32_t dt_max = 0;
  for (const LidarPoint& p : cloud.points) dt_max = std::max(dt_max, p.dt_ns);
  return cloud.t_start_mono_ns + dt_max;
}

}  // namespace canyon
