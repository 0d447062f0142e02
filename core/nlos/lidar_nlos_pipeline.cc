// LiDAR NLOS pipeline: odometry per scan, velocity of the LiDAR, age-limited shifted map per epoch.
#include "core/nlos/lidar_nlos_pipeline.h"

#include <algorithm>

namespace canyon {

std::span<const AttitudeSample> attitude_covering(std::span<const AttitudeSample> s,
                                                  std::int64_t t0_ns, std::int64_t t1_ns) {
  auto lo = std::lower_bound(s.begin(), s.end(), t0_ns,
                             [](const AttitudeSample& a, std::int64_t v) { return a.t_ns < v; });
  auto hi = std::upper_bound(s.begin(), s.end(), t1_ns,
                             [](std::int64_t v, const AttitudeSample& a) { return v < a.t_ns; });
  if (lo != s.begin()) --lo;
  if (hi != s.end()) ++hi;
  if (lo == hi) return {};
  return s.subspan(static_cast<std::size_t>(lo - s.begin()), static_cast<std::size_t>(hi - lo));
}

LidarNlosPipeline::LidarNlosPipeline(const LidarOdometryOptions& options,
                                     const Eigen::Isometry3d& body_T_lidar,
                                     std::int64_t max_map_age_ns)
    : odometry_(options, body_T_lidar), max_map_age_ns_(max_map_age_ns) {}

const ScanResult& LidarNlosPipeline::add_scan(const PointCloud& cloud,
                                              std::span<const AttitudeSample> attitude) {
  register_scan(cloud, attitude);
  return commit_scan();
}

void LidarNlosPipeline::register_scan(const PointCloud& cloud,
                                      std::span<const AttitudeSample> attitude) {
  ScanInput in;
  in.cloud = &cloud;
  in.attitude = attitude;
  registered_ = odometry_.register_scan(in);
}

const ScanResult& LidarNlosPipeline::commit_scan() {
  last_ = registered_;
  last_.map = odometry_.commit_scan();
  ++stats_.scans;
  if (last_.source == PoseSource::kIcp || last_.source == PoseSource::kIcpDegenerate) {
    ++stats_.scans_icp;
  }
  if (last_.source == PoseSource::kMotionModel) ++stats_.scans_motion;
  if (!last_.attitude_ok) ++stats_.scans_no_attitude;
  // After a restart the pose is in a new frame: the velocity from the old frame's last pose
  // would be meaningless (and the gap before it not a motion).
  if (last_.restarted) {
    have_prev_ = false;
    velocity_m_s_.setZero();
    if (stats_.scans > 1) ++stats_.odometry_restarts;
  }
  // The LiDAR's own velocity from the last two poses moves the query origin to the epoch.
  const Eigen::Vector3d p = last_.world_T_lidar.translation();
  if (have_prev_ && last_.t_ref_ns > prev_t_ns_) {
    velocity_m_s_ =
        (p - prev_lidar_pos_m_) / (static_cast<double>(last_.t_ref_ns - prev_t_ns_) * 1e-9);
  }
  prev_lidar_pos_m_ = p;
  prev_t_ns_ = last_.t_ref_ns;
  have_prev_ = true;
  have_scan_ = true;
  return last_;
}

bool LidarNlosPipeline::apply_map(std::int64_t t_ns, LidarMapInput* out) {
  if (!have_scan_ || t_ns - last_.t_ref_ns > max_map_age_ns_) {
    ++stats_.epochs_without_map;
    *out = LidarMapInput{};
    return false;
  }
  ++stats_.epochs_with_map;
  stats_.last_map_points = odometry_.map().size();
  shifted_.set(&odometry_.map(),
               velocity_m_s_ * (static_cast<double>(t_ns - last_.t_ref_ns) * 1e-9));
  out->map = &shifted_;
  out->enu_from_lidar = last_.world_T_lidar.rotation();
  return true;
}

}  // namespace canyon
