// Seed A's LiDAR-inertial odometry (claim 1) and its GNSS feedback (claim 4) on the fusion core's
// sliding window: every LiDAR scan is a keyframe, tied to the previous one by the IMU
// preintegrated between them (imu_factor.h) and to the map by its point-to-plane matches
// (lidar_factor.h); GNSS positions (RTK fixed or float, CR-WLS, with their covariance) are
// position factors on the keyframe nearest in time. The scan is deskewed with the IMU's own
// propagation from the previous keyframe, matched against the map at the predicted pose, the
// window solved, matched again at the new pose and solved again (association rounds); then the
// scan enters the map (the point cloud map, PCM: SlidingWindowMap, which the NLOS stage reads).
//
// How the map moves when a fix arrives: the fix pulls the keyframes of the window (the last
// max_keyframes scans) through their IMU and LiDAR factors, and the scans that enter the map
// from then on carry the corrected poses; map scans already inserted are not moved, so a fix
// removes the drift from the map as the vehicle drives on (the map is a window of the last
// map.n_sw keyframes that are keyframe_spacing_m apart, i.e. tens of metres of street).
//
// World frame: a local level frame with gravity (0, 0, -g): ENU when the start state's attitude
// is (the IMU's AHRS output, a GNSS heading). Pure: no threads, clocks or I/O.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <span>
#include <string>
#include <vector>

#include "core/fusion/imu_preintegration.h"
#include "core/fusion/lidar_factor.h"
#include "core/fusion/sliding_window.h"
#include "core/imu/imu_types.h"
#include "core/lidar/deskew.h"
#include "core/lidar/ground_filter.h"
#include "core/lidar/icp.h"
#include "core/lidar/point_cloud.h"
#include "core/lidar/sliding_window_map.h"
#include "core/lidar/voxel_filter.h"

namespace canyon::fusion {

struct LioOptions {
  WindowOptions window;  // lever_arm_m: the GNSS antenna in the IMU frame
  ImuNoise noise;
  KeyframePrior first_keyframe;  // the uncertainty of a start without a given state
  DeskewOptions deskew;
  VoxelFilterOptions voxel{.voxel_m = 0.4, .min_range_m = 2.0, .max_range_m = 80.0};
  VoxelFilterOptions ground_voxel{.voxel_m = 1.0, .min_range_m = 2.0, .max_range_m = 80.0};
  GroundFilterOptions ground;
  SlidingWindowMapOptions map;
  // The plane fit of a match (knn, max_plane_rms_m) and its reach (max_correspondence_m).
  IcpOptions match;
  int max_matches_per_scan = 800;  // scan points tried per round (subsampled by stride)
  double point_sigma_m = 0.05;     // point-to-plane one sigma
  double huber_m = 0.10;           // robust kernel on the point-to-plane distance
  int association_rounds = 2;      // match, solve; the last solve marginalizes
  // A scan opens a new map slot once the LiDAR has moved this far from where the newest slot
  // was opened; closer scans replace the newest slot (LidarOdometryOptions' policy).
  double keyframe_spacing_m = 2.0;
  // The IMU's own attitude output (AHRS) as a tilt factor on every keyframe; 0 = not used.
  double ahrs_tilt_sigma_rad = 0.0;
  // A GNSS position further than this from the keyframe it attaches to is dropped (counted).
  double max_position_offset_s = 0.1;

  bool is_valid(std::string* error) const;
};

struct LioScanReport {
  std::int64_t t_ns = 0;  // the keyframe's time: the scan's last point
  bool started = false;   // this scan started the window (no map yet, no LiDAR factor)
  int source_points = 0;  // downsampled points tried per round
  int matches = 0;        // matched in the last round
  int rounds = 0;
  int positions = 0;  // GNSS positions attached to this keyframe
  double imu_extrapolated_s = 0.0;  // scan end past the newest IMU sample (held)
  DeskewStats deskew;
  SolveReport solve;
};

class LioEstimator {
 public:
  LioEstimator(const LioOptions& options, const Eigen::Isometry3d& imu_T_lidar);

  // Starts the window at t_ns with the IMU's state (world frame; t_s is ignored) and its
  // uncertainty. Without a start, the first scan starts it at the origin with the newest IMU
  // sample's attitude (AHRS) and zero velocity, uncertain by options.first_keyframe.
  void start(std::int64_t t_ns, const KeyframeState& state, const KeyframePrior& prior);
  // IMU samples in time order (gnss_time_ns, the clock of the scans' t_start_mono_ns); feed
  // them past a scan's end before the scan.
  void add_imu(const ImuSample& sample);
  // A GNSS antenna position (world frame) at t_ns; it enters with the next scan's keyframe.
  void add_position(std::int64_t t_ns, const Eigen::Vector3d& position_m,
                    const Eigen::Matrix3d& cov_m2);
  // One LiDAR revolution (LiDAR frame, per-point times), after the IMU that covers it.
  LioScanReport add_scan(const PointCloud& cloud);

  bool started() const { return window_.started(); }
  const SlidingWindow& window() const { return window_; }
  const SlidingWindowMap& map() const { return map_; }
  // The newest keyframe: the IMU's pose in the world frame at newest_t_ns().
  Eigen::Isometry3d world_T_imu() const;
  std::int64_t newest_t_ns() const;
  const Eigen::Isometry3d& imu_T_lidar() const { return imu_T_lidar_; }
  // The last scan, deskewed and downsampled (LiDAR frame at its keyframe): obstacles then ground.
  std::span<const Eigen::Vector3f> last_points() const { return source_; }
  std::size_t positions_dropped() const { return positions_dropped_; }

 private:
  struct PendingPosition {
    std::int64_t t_ns;
    Eigen::Vector3d position_m;
    Eigen::Matrix3d cov_m2;
  };
  double seconds(std::int64_t t_ns) const { return static_cast<double>(t_ns - t0_ns_) * 1e-9; }
  // Preintegrates the buffered IMU from the newest keyframe to t_ns into pre_ and the deskew
  // attitudes; returns how long past the newest sample the end was held.
  double integrate_to(std::int64_t t_ns);
  void associate(std::vector<PlaneMatch>* out);

  LioOptions options_;
  Eigen::Isometry3d imu_T_lidar_;
  SlidingWindow window_;
  ImuPreintegration pre_;
  VoxelFilter voxel_;
  VoxelFilter ground_voxel_;
  GroundFilter ground_filter_;
  SlidingWindowMap map_;
  IcpTarget target_;

  std::deque<ImuSample> imu_;  // from just before the newest keyframe on
  std::vector<PendingPosition> pending_;
  std::int64_t t0_ns_ = 0;
  std::int64_t newest_ns_ = 0;
  Eigen::Vector3d slot_origin_m_ = Eigen::Vector3d::Zero();
  bool have_slot_ = false;
  std::size_t positions_dropped_ = 0;

  // Scratch, reused scan to scan.
  std::vector<AttitudeSample> attitude_;
  PointCloud deskewed_;
  GroundSplit split_;
  std::vector<Eigen::Vector3f> obstacles_;
  std::vector<Eigen::Vector3f> ground_;
  std::vector<Eigen::Vector3f> source_;
  std::vector<Eigen::Vector3f> targets_;
  std::vector<PlaneMatch> matches_;
};

}  // namespace canyon::fusion
