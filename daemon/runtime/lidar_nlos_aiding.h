// canyond's seed-A aiding provider: every LiDAR scan (with the AHRS attitude covering it) through
// the core LidarNlosPipeline, and the NLOS-aided WLS stage pointed at the map before each epoch.
#pragma once

#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/gnss/spp.h"
#include "core/lidar/deskew.h"
#include "core/lidar/lidar_odometry.h"
#include "core/nlos/aided_wls.h"
#include "core/nlos/lidar_nlos_pipeline.h"
#include "daemon/runtime/estimator.h"

namespace canyon::runtime {

struct LidarNlosAidingOptions {
  LidarOdometryOptions lidar;
  Eigen::Isometry3d body_T_lidar = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d body_T_imu = Eigen::Isometry3d::Identity();  // the IMU's attitude -> body's
  std::int64_t max_map_age_ns = LidarNlosPipeline::kDefaultMaxMapAgeNs;
  // No scan for this long (GNSS time; counted from the first epoch until a scan arrives): the
  // LiDAR is lost and this rung steps aside, so the ladder degrades to WLS. Shorter gaps run the
  // stage without a map, as `canyon solve` does.
  std::int64_t lidar_timeout_ns = 2'000'000'000;
  std::size_t attitude_history = 4096;     // samples kept (40 s at 100 Hz)
  std::size_t max_cloud_points = 140'000;  // scratch reserved at start-up
};

class LidarNlosAiding final : public AidingProvider {
 public:
  // `stage` (owned by the caller) is the ladder step this provider prepares.
  LidarNlosAiding(const LidarNlosAidingOptions& options, NlosAidedWls* stage);

  void on_imu(const ImuSample& sample) override;
  void on_scan(const PointCloud& cloud) override;
  const void* prepare(const ObsEpoch& epoch, const PointCloud* cloud,
                      const ImuSample* imu) override;
  bool used_lidar(const PointCloud* /*cloud*/) const override { return map_used_; }

  const LidarNlosPipeline& pipeline() const { return pipeline_; }
  std::uint64_t scans_without_time() const { return scans_without_time_; }
  std::uint64_t samples_without_time() const { return samples_without_time_; }
  std::uint64_t epochs_lidar_lost() const { return epochs_lidar_lost_; }

 private:
  LidarNlosAidingOptions options_;
  NlosAidedWls* stage_;
  LidarNlosPipeline pipeline_;
  Eigen::Quaterniond q_imu_body_;
  // Attitude samples in time order, contiguous (attitude_covering() wants a sorted span): a
  // buffer of twice the history that drops its older half when full, so nothing is allocated.
  std::vector<AttitudeSample> attitude_;
  PointCloud scratch_;  // the scan on the GNSS clock (t_start_mono_ns = GPST of its start)
  // What prepare() returns: EpochContext::aiding reaches WlsStage when NlosAidedWls has no map,
  // so it must be a valid SppAiding; empty spans mean "no aiding" there (core/gnss/spp.h).
  SppAiding no_aiding_{};
  bool map_used_ = false;
  bool have_first_epoch_ = false;
  std::int64_t first_epoch_ns_ = 0;
  std::uint64_t scans_without_time_ = 0;
  std::uint64_t samples_without_time_ = 0;
  std::uint64_t epochs_lidar_lost_ = 0;
};

}  // namespace canyon::runtime
