// LiDAR front end of seed A: deskew, ground split, downsampling, scan-to-map ICP with AHRS prior,
// absolute ground constraint, and the sliding-window map update (seed Eq. 1-2).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/common/param_spec.h"
#include "core/common/result.h"
#include "core/lidar/deskew.h"
#include "core/lidar/ground_filter.h"
#include "core/lidar/icp.h"
#include "core/lidar/point_cloud.h"
#include "core/lidar/sliding_window_map.h"
#include "core/lidar/voxel_filter.h"

namespace canyon {

// A 4x4 homogeneous transform given row by row (OpenCV YAML `data:` order, as in UrbanNav's
// extrinsic.yaml body_T_LiDAR) as an isometry. Rejects a wrong size, a bottom row other than
// 0 0 0 1, and a rotation block more than tolerance away from orthonormal with det +1 (the
// accepted block is re-orthonormalised). Eq. 1's R_BL^BR, t_BL^BR are this transform's parts.
Result<Eigen::Isometry3d> isometry_from_row_major(std::span<const double> m,
                                                  double tolerance = 1e-6);

struct LidarOdometryOptions {
  DeskewOptions deskew;
  VoxelFilterOptions voxel{.voxel_m = 0.3, .min_range_m = 1.5, .max_range_m = 120.0};
  VoxelFilterOptions ground_voxel{.voxel_m = 1.0, .min_range_m = 1.5, .max_range_m = 120.0};
  GroundFilterOptions ground;
  IcpOptions icp;
  SlidingWindowMapOptions map;

  double use_icp = 1;                // 0: AHRS + motion model only (flagged as such)
  double use_ground_constraint = 1;  // 0: keep the registration's height
  // Ground planes tilted more than this in ENU (after the AHRS rotation) do not constrain z.
  double ground_max_tilt_deg = 15.0;
  double ground_min_inliers = 30;  // integer
  double redeskew_m = 0.05;
  // Keyframes of the sliding-window map: a scan opens a new window slot only once the LiDAR has
  // moved this far from where the newest slot was opened; closer scans replace the newest slot.
  // The window then spans N_sw x spacing of street whatever the speed: the HDL-32E's +10.7 deg
  // upper beam sees a facade 11 m away only up to ~4 m beside the car, so the facade above
  // (what blocks 30-70 deg satellites) must come from scans tens of metres back. The live slot
  // keeps dynamic objects (buses) current while the vehicle stands. 0: every scan is a slot.
  double keyframe_spacing_m = 2.0;
  // Scans further apart in time than this restart the odometry (map, motion model, ground):
  // across a longer gap the constant-velocity prediction can be off by more than the ICP's
  // capture range, and the window no longer holds the street the vehicle is in. Bound: a car
  // braking or accelerating at up to a = 8 m/s^2 (0.8 g) leaves the prediction
  // 0.5 a dt^2 = 1 m off after dt = 0.5 s, which is icp.max_correspondence_m; at 10 Hz that is
  // four lost revolutions in a row. A scan whose time goes backwards (a replay restarted)
  // restarts it too.
  double max_scan_gap_s = 0.5;

  bool is_valid(std::string* error) const;  // checks the nested options too
};
std::span<const ParamSpec<LidarOdometryOptions>> lidar_odometry_params();

struct ScanInput {
  const PointCloud* cloud = nullptr;
  std::span<const AttitudeSample> attitude;  // AHRS body -> ENU covering the scan
  // Velocity aid (fusion filter, wheel odometry); without it the last two poses give it.
  std::optional<Eigen::Vector3d> velocity_enu_m_s;
};

enum class PoseSource : std::uint8_t {
  kFirstScan,      // map origin: AHRS attitude at the world origin
  kIcp,            // registration accepted
  kIcpDegenerate,  // accepted; degenerate directions kept the motion model
  kMotionModel,    // registration off, rejected or impossible: AHRS + constant velocity
};

struct ScanResult {
  std::int64_t t_ref_ns = 0;  // scan end, the time the pose and the deskewed points refer to
  Eigen::Isometry3d world_T_body = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d world_T_lidar = Eigen::Isometry3d::Identity();
  PoseSource source = PoseSource::kFirstScan;
  bool attitude_ok = false;  // AHRS samples were available
  IcpResult icp;
  GroundPlane ground;
  bool ground_constrained = false;
  double ground_z_correction_m = 0.0;  // applied to the registration's height
  DeskewStats deskew;
  bool redeskewed = false;  // deskewed a second time with the registered velocity
  // The odometry restarted at this scan (source kFirstScan): the very first scan, or the first
  // after a gap longer than max_scan_gap_s. Poses before and after are in unrelated frames.
  bool restarted = false;
  SwmInsertStats map;
  std::size_t obstacle_points = 0;  // after downsampling
  std::size_t ground_points = 0;
};

// One scan per process() call, in time order. Known limitation: without a velocity aid the
// constant-velocity model and the deskew feed each other, and in a street whose only
// cross-street structure is sparse (columns, parked cars) the registration lags along the
// street by a few percent of the distance driven; with an aid it stays within ~0.5 %.
class LidarOdometry {
 public:
  LidarOdometry(const LidarOdometryOptions& options, const Eigen::Isometry3d& body_T_lidar);

  // register_scan() then commit_scan().
  ScanResult process(const ScanInput& input);
  // The scan's pose (deskew, ground split, ICP against the map, ground constraint) without
  // touching the map: the map only gets the scan in commit_scan(), so a thread that registers
  // the next scan can let another query the map meanwhile (canyond's LiDAR worker). A time gap
  // restarts the motion model here and empties the map in commit_scan(). Call commit_scan()
  // before the next register_scan().
  ScanResult register_scan(const ScanInput& input);
  // Puts the registered scan into the map (evicting per the keyframe policy); the insert stats.
  SwmInsertStats commit_scan();
  // Back to the state after construction: empty map, no motion model, no road height. The next
  // scan starts a new world frame (kFirstScan). process() calls it itself on a time gap.
  void reset();
  // Restarts after a time gap or a backward time step (not counting the first scan).
  std::size_t restarts() const { return restarts_; }

  const SlidingWindowMap& map() const { return map_; }
  const LidarOdometryOptions& options() const { return options_; }
  // Scratch of the last scan (tests and plots): deskewed cloud and downsampled split, LiDAR frame.
  const PointCloud& last_deskewed() const { return deskewed_; }
  const std::vector<Eigen::Vector3f>& last_obstacles() const { return obstacles_ds_; }
  const std::vector<Eigen::Vector3f>& last_ground() const { return ground_ds_; }

 private:
  LidarOdometryOptions options_;
  Eigen::Isometry3d body_T_lidar_;
  VoxelFilter voxel_;
  VoxelFilter ground_voxel_;
  GroundFilter ground_filter_;
  IcpSolver icp_;
  IcpTarget target_;
  SlidingWindowMap map_;

  PointCloud deskewed_;
  GroundSplit split_;
  std::vector<Eigen::Vector3f> obstacles_ds_;
  std::vector<Eigen::Vector3f> ground_ds_;
  std::vector<Eigen::Vector3f> source_;
  std::vector<Eigen::Vector3f> targets_;

  // Between register_scan() and commit_scan().
  struct PendingInsert {
    bool valid = false;
    bool clear_map = false;  // the scan restarted the odometry
    bool new_slot = false;
    Eigen::Isometry3d world_T_lidar = Eigen::Isometry3d::Identity();
  };
  PendingInsert pending_;
  void reset_motion();  // reset() without the map

  int scans_ = 0;  // since the last restart
  std::size_t restarts_ = 0;
  Eigen::Vector3d keyframe_origin_m_ = Eigen::Vector3d::Zero();  // where the newest slot opened
  std::int64_t last_t_ns_ = 0;
  std::int64_t prev_t_ns_ = 0;
  Eigen::Isometry3d last_world_T_body_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d prev_world_T_body_ = Eigen::Isometry3d::Identity();
  Eigen::Quaterniond last_attitude_ = Eigen::Quaterniond::Identity();
  // Absolute ground: road height under the LiDAR and its gradient, world frame.
  bool have_ground_ = false;
  double ground_z_m_ = 0.0;
  Eigen::Vector2d ground_xy_m_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d ground_gradient_ = Eigen::Vector2d::Zero();
};

}  // namespace canyon
