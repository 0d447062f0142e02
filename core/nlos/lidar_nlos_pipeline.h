// Seed A's LiDAR side as one pure object: every scan through the LiDAR odometry, then, per GNSS
// epoch, the sliding-window map (age-limited, query origin shifted by the motion) for NLOS-aided
// WLS.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <span>

#include "core/lidar/deskew.h"
#include "core/lidar/lidar_odometry.h"
#include "core/lidar/point_cloud.h"
#include "core/nlos/aided_wls.h"
#include "core/nlos/occupancy.h"

namespace canyon {

// scan_end_ns(): core/lidar/point_cloud.h.

// The attitude samples covering [t0_ns, t1_ns] of a time-sorted track, with one sample of margin
// on each side for the slerp at the ends; empty when the track has nothing there.
std::span<const AttitudeSample> attitude_covering(std::span<const AttitudeSample> sorted,
                                                  std::int64_t t0_ns, std::int64_t t1_ns);

// The map queried at the antenna's position at the GNSS epoch: the sliding-window map's origin is
// the LiDAR centre at the newest scan's end, up to one revolution (100 ms, ~1 m at 36 km/h)
// before the epoch, so query points are shifted by the motion since then.
class ShiftedOccupancy final : public OccupancyQuery {
 public:
  void set(const OccupancyQuery* map, const Eigen::Vector3d& shift_m) {
    map_ = map;
    shift_m_ = shift_m;
  }
  int count_within(const Eigen::Vector3d& p_m, double radius_m, int stop_after) const override {
    return map_->count_within(p_m + shift_m_, radius_m, stop_after);
  }
  std::size_t size() const override { return map_->size(); }
  bool maybe_occupied(const Eigen::Vector3d& p_m, double radius_m) const override {
    return map_->maybe_occupied(p_m + shift_m_, radius_m);
  }
  // The map's ray index answers for the shifted ray (its 1e-6 m margin covers the rounding of
  // the shift).
  bool ray_candidates(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir, double step_m,
                      int k_first, int count, double radius_m,
                      std::uint64_t* candidates) const override {
    return map_->ray_candidates(origin_m + shift_m_, dir, step_m, k_first, count, radius_m,
                                candidates);
  }
  bool bounds(Eigen::Vector3d* lo_m, Eigen::Vector3d* hi_m) const override {
    if (!map_->bounds(lo_m, hi_m)) return false;
    *lo_m -= shift_m_;
    *hi_m -= shift_m_;
    return true;
  }

 private:
  const OccupancyQuery* map_ = nullptr;
  Eigen::Vector3d shift_m_ = Eigen::Vector3d::Zero();
};

struct LidarNlosPipelineStats {
  std::size_t scans = 0;
  std::size_t scans_icp = 0;     // kIcp or kIcpDegenerate
  std::size_t scans_motion = 0;  // kMotionModel
  std::size_t scans_no_attitude = 0;
  std::size_t epochs_with_map = 0;
  std::size_t epochs_without_map = 0;  // before the first scan or with a stale map
  std::size_t last_map_points = 0;
  // Odometry restarts after a gap in the scans (LidarOdometryOptions::max_scan_gap_s).
  std::size_t odometry_restarts = 0;
};

// Used by `canyon solve` (tools/lib/lidar_aiding.cc, scans read from a pcap) and by canyond's
// LiDAR aiding provider (scans from the Velodyne source thread), so both give the same map for
// the same scans. No clock, file or thread: times are whatever one clock the caller puts scans,
// attitude samples and epochs on (GPST ns in canyon).
class LidarNlosPipeline {
 public:
  // A map older than this is not used: the motion shift would be extrapolated too far.
  static constexpr std::int64_t kDefaultMaxMapAgeNs = 500'000'000;

  LidarNlosPipeline(const LidarOdometryOptions& options, const Eigen::Isometry3d& body_T_lidar,
                    std::int64_t max_map_age_ns = kDefaultMaxMapAgeNs);

  // The next scan in time order, with the attitude samples covering it (attitude_covering()).
  // Its t_start_mono_ns and the samples' t_ns must be on the epochs' clock.
  const ScanResult& add_scan(const PointCloud& cloud, std::span<const AttitudeSample> attitude);
  // add_scan() in two steps for a thread that shares the map with an epoch thread: register
  // (reads the map: ICP) and commit (writes the map; then last_scan(), the velocity and the map
  // that apply_map() uses move to this scan). Nothing apply_map() reads changes before commit.
  void register_scan(const PointCloud& cloud, std::span<const AttitudeSample> attitude);
  const ScanResult& commit_scan();

  // The map for the epoch at t_ns into *out (scans ending after t_ns must not have been added
  // yet; valid until the next add/commit); with no scan or a map older than the age limit, no
  // map (out->map null). True with a map.
  bool apply_map(std::int64_t t_ns, LidarMapInput* out);

  bool has_scan() const { return have_scan_; }
  const ScanResult& last_scan() const { return last_; }
  const LidarOdometry& odometry() const { return odometry_; }
  const LidarNlosPipelineStats& stats() const { return stats_; }

 private:
  LidarOdometry odometry_;
  std::int64_t max_map_age_ns_;
  bool have_scan_ = false;
  ScanResult last_;
  ScanResult registered_;  // between register_scan() and commit_scan()
  Eigen::Vector3d prev_lidar_pos_m_ = Eigen::Vector3d::Zero();
  std::int64_t prev_t_ns_ = 0;
  bool have_prev_ = false;
  Eigen::Vector3d velocity_m_s_ = Eigen::Vector3d::Zero();
  ShiftedOccupancy shifted_;
  LidarNlosPipelineStats stats_;
};

}  // namespace canyon
