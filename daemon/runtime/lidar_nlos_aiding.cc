// Seed-A aiding in the estimator thread: attitude history, scans on the GNSS clock, map per epoch.
#include "daemon/runtime/lidar_nlos_aiding.h"

#include <algorithm>

namespace canyon::runtime {

LidarNlosAiding::LidarNlosAiding(const LidarNlosAidingOptions& options, NlosAidedWls* stage)
    : options_(options),
      stage_(stage),
      pipeline_(options.lidar, options.body_T_lidar, options.max_map_age_ns),
      // q_enu_body = q_enu_imu * q_imu_body, q_imu_body = (body_R_imu)^T.
      q_imu_body_(options.body_T_imu.rotation().transpose()) {
  options_.attitude_history = std::max<std::size_t>(options_.attitude_history, 16);
  attitude_.reserve(2 * options_.attitude_history);
  scratch_.points.reserve(options_.max_cloud_points);
}

void LidarNlosAiding::on_imu(const ImuSample& s) {
  if (!s.has_attitude) return;
  if (s.gnss_time_ns == 0) {
    ++samples_without_time_;
    return;
  }
  if (attitude_.size() == attitude_.capacity()) {
    attitude_.erase(attitude_.begin(),
                    attitude_.begin() + static_cast<std::ptrdiff_t>(options_.attitude_history));
  }
  AttitudeSample a;
  a.t_ns = s.gnss_time_ns;
  a.q_enu_body = (s.attitude * q_imu_body_).normalized();
  // Samples come in time order from one device; a step back (device reset) restarts the track.
  if (!attitude_.empty() && a.t_ns < attitude_.back().t_ns) attitude_.clear();
  attitude_.push_back(a);
}

void LidarNlosAiding::on_scan(const PointCloud& cloud) {
  if (!cloud.has_gnss_time) {
    ++scans_without_time_;  // cannot be put next to the attitude and the epochs
    return;
  }
  scratch_.t_start_mono_ns = cloud.t_start.ns;
  scratch_.t_start = cloud.t_start;
  scratch_.has_gnss_time = true;
  scratch_.rings = cloud.rings;
  scratch_.points.assign(cloud.points.begin(), cloud.points.end());
  const auto att = attitude_covering(attitude_, scratch_.t_start_mono_ns, scan_end_ns(scratch_));
  pipeline_.add_scan(scratch_, att);
}

const void* LidarNlosAiding::prepare(const ObsEpoch& epoch, const PointCloud* /*cloud*/,
                                     const ImuSample* /*imu*/) {
  map_used_ = false;
  if (!have_first_epoch_) {
    have_first_epoch_ = true;
    first_epoch_ns_ = epoch.t.ns;
  }
  const std::int64_t since =
      pipeline_.has_scan() ? pipeline_.last_scan().t_ref_ns : first_epoch_ns_;
  if (epoch.t.ns - since > options_.lidar_timeout_ns) {
    ++epochs_lidar_lost_;
    stage_->set_map(nullptr, Eigen::Matrix3d::Identity());
    return nullptr;
  }
  map_used_ = pipeline_.apply_map(epoch.t.ns, stage_);
  // The stage reads its map from set_map(); the context pointer only says "aided".
  return &no_aiding_;
}

}  // namespace canyon::runtime
