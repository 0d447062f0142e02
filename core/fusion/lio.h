// Seed A's LiDAR-inertial odometry (claim 1) and its GNSS feedback (claim 4) on the fusion core's
// sliding window: every LiDAR scan is a keyframe, tied to the previous one by the IMU
// preintegrated between them (imu_factor.h) and to the map by its point-to-plane matches
// (lidar_factor.h). The scan is deskewed with the IMU's own propagation from the previous
// keyframe, matched against the map at the predicted pose, the window solved, matched again at
// the new pose and solved again (association rounds); then the scan enters the map (the point
// cloud map, PCM: SlidingWindowMap, which the NLOS stage reads).
//
// GNSS feedback. The LiDAR factors tie the window to the map, so what a GNSS position observes
// is the map's drift, not the vehicle's: a position factor in the window would fight hundreds of
// point matches and lose. The drift is therefore its own state, the map's offset d (world =
// map + d, translation: the yaw drift measured on canyon 1 is 0.005 deg / 100 m), a random walk
// whose sigma grows by drift_sigma_fraction of the distance driven. Each GNSS position (RTK
// fixed or float, CR-WLS, with its covariance) updates d (chi-square gated); once |d| passes
// map_shift_m it is fed back: the window's keyframes, its marginalization prior, its LiDAR
// factors and every map slot move by d (the map is rebuilt from the slots' scans), and d
// returns to zero. So when a fix arrives the whole local map, and the keyframes registered to
// it, move together onto the fix; the scans that enter the map afterwards are placed in the
// corrected frame, and the map's drift against the world stays at the fixes' level.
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

// The vehicle's motion constraints on every keyframe (vehicle_factor.h).
struct VehicleMotionOptions {
  // The vehicle frame (x forward, y left, z up; its origin the point that does not slide, e.g.
  // the rear axle's centre) in the IMU frame.
  Eigen::Isometry3d imu_T_vehicle = Eigen::Isometry3d::Identity();
  // Non-holonomic constraint: sigma of the lateral and of the vertical velocity (m/s) on every
  // keyframe (each scan, 10 Hz); 0 = off. Lateral 0.01 m/s measured on the real TST scene
  // without GNSS (segment 2, whose open stretches leave only the road plane to the LiDAR):
  // horizontal drift 10.8 % -> 0.30 % (0.02 m/s: 0.56 %, 0.005 m/s: 0.18 %), yaw 1.51 ->
  // 0.14 deg/100 m; canyon 1 and TST segment 1 unchanged. Vertical off: measured when the
  // scene mode's vehicle kept zero pitch on climbing roads; it now pitches with the road
  // (TruthTrajectory), and the vertical row is not measured on it yet.
  double lateral_sigma_m_s = 0.01;
  double vertical_sigma_m_s = 0.0;
};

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
  // The solve of a (re)started window, before the map has a scan, runs to this many iterations
  // (window.max_iterations bounds the others). Its start state (the AHRS attitude, the GNSS
  // velocity) need not satisfy the vehicle constraint: on the real TST drive the Doppler
  // velocity at rest had 0.04 m/s across the AHRS heading (4 sigma of the constraint) and 0.42
  // m/s vertical, and 10 iterations stopped half way, the window tilted 2.3 deg to turn
  // gravity into the missing lateral velocity; the first scan's map slot froze the tilt and
  // the accelerometer bias took 0.36 m/s^2 of gravity (LIO-aided CR-WLS 49 m). Converged (28
  // iterations, two keyframes, well under a millisecond) the velocity moves, not the tilt.
  int start_iterations = 100;
  // A scan enters the map (a new slot; the oldest beyond map.window_scans leaves) once the
  // LiDAR has moved this far from where the newest slot was opened; closer scans do not.
  double keyframe_spacing_m = 2.0;
  VehicleMotionOptions vehicle;
  // The IMU's own attitude output (AHRS) as a tilt factor on every keyframe; 0 = not used.
  double ahrs_tilt_sigma_rad = 0.0;
  // A GNSS position further than this from the keyframe it attaches to is dropped (counted).
  double max_position_offset_s = 0.1;
  // The map's drift: one sigma per axis grows by this fraction of the distance driven since
  // the last GNSS position (linearly: odometry drift is systematic over a street). Measured on
  // simulated canyon 1 without GNSS: mean 0.07 %, worst 100 m segment 0.65 %, which 3 sigma of
  // 0.25 % covers.
  double drift_sigma_fraction = 0.0025;
  // GNSS positions whose innovation against the map offset exceeds this chi-square (3 dof;
  // 16.27 = 1e-3 false alarm) are rejected (counted).
  double position_gate_chi2 = 16.27;
  // The offset is fed back into the map and the window once it is this large.
  double map_shift_m = 0.05;
  // A scan starting further than this after the newest keyframe restarts the window and the
  // map (LidarOdometryOptions::max_scan_gap_s: across longer gaps the prediction is lost).
  double max_scan_gap_s = 0.5;
  // A (re)start takes the last GNSS velocity no older than this (see add_velocity()).
  double max_velocity_age_s = 1.5;

  bool is_valid(std::string* error) const;
};

struct LioScanReport {
  std::int64_t t_ns = 0;   // the keyframe's time: the scan's last point
  bool started = false;    // this scan started the window (no map yet, no LiDAR factor)
  bool restarted = false;  // ... after a gap of more than max_scan_gap_s
  int source_points = 0;   // downsampled points tried per round
  int matches = 0;         // matched in the last round
  int wall_matches = 0;    // of which on near-vertical planes (|n_z| < 0.5): what fixes x, y, yaw
  int rounds = 0;
  int positions = 0;                // GNSS positions that updated the map offset at this keyframe
  int positions_rejected = 0;       // failed the chi-square gate
  bool map_shifted = false;         // the offset was fed back into the map and the window
  bool new_map_slot = false;        // the scan entered the map as a new slot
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
  // The samples of a time-sorted recording from *next up to the first past t_end_ns (what a
  // scan ending at t_end_ns needs before add_scan()); *next moves past them.
  void add_imu_through(std::span<const ImuSample> sorted, std::size_t* next, std::int64_t t_end_ns);
  // A GNSS antenna position (world frame) at t_ns; it enters with the next scan's keyframe.
  void add_position(std::int64_t t_ns, const Eigen::Vector3d& position_m,
                    const Eigen::Matrix3d& cov_m2);
  // A GNSS velocity (Doppler; world frame, covariance m^2/s^2) at t_ns: a start or restart
  // within max_velocity_age_s of it starts moving at it, not at rest.
  void add_velocity(std::int64_t t_ns, const Eigen::Vector3d& velocity_m_s,
                    const Eigen::Matrix3d& cov_m2_s2);
  // One LiDAR revolution (LiDAR frame, per-point times), after the IMU that covers it.
  LioScanReport add_scan(const PointCloud& cloud);

  bool started() const { return window_.started(); }
  // Started and placed in the world by a GNSS position (or an explicit start) since.
  bool placed() const;
  std::size_t restarts() const { return restarts_; }
  const SlidingWindow& window() const { return window_; }
  const SlidingWindowMap& map() const { return map_; }
  // The newest keyframe: the IMU's pose in the world frame at newest_t_ns() (the window's pose
  // plus the map offset not yet fed back).
  Eigen::Isometry3d world_T_imu() const;
  std::int64_t newest_t_ns() const;
  // The newest keyframe as the odometry alone has it: world_T_imu() without the GNSS
  // corrections (the map offset and every shift fed back since the start), so that the
  // difference of two of them is the LIO's own relative motion. Its frame changes at a
  // (re)start: starts() counts them.
  Eigen::Isometry3d odometry_T_imu() const;
  std::size_t starts() const { return starts_; }
  // The newest keyframe's position covariance (world, m^2): the window's marginal against the
  // map (computed when options.window.newest_covariance is on, else zero) plus the map
  // offset's.
  Eigen::Matrix3d position_cov_m2() const;
  const Eigen::Vector3d& map_offset_m() const { return offset_m_; }
  const Eigen::Matrix3d& map_offset_cov_m2() const { return offset_cov_m2_; }
  // Total correction fed back into the map (sum of the shifts, including each placement by
  // the first fix after a start), metres, and the number of shifts.
  const Eigen::Vector3d& map_shift_total_m() const { return shift_total_m_; }
  std::size_t map_shifts() const { return map_shifts_; }
  // Distance the IMU travelled since the last GNSS position (or the start), metres.
  double distance_since_fix_m() const { return distance_since_fix_m_; }
  const Eigen::Isometry3d& imu_T_lidar() const { return imu_T_lidar_; }
  // The last scan, deskewed and downsampled (LiDAR frame at its keyframe): obstacles then ground.
  std::span<const Eigen::Vector3f> last_points() const { return source_; }
  std::size_t positions_dropped() const { return positions_dropped_; }
  std::size_t positions_rejected() const { return positions_rejected_; }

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
  // One GNSS position at the newest keyframe's time against the map offset; false if gated.
  bool update_offset(const Eigen::Vector3d& position_m, const Eigen::Matrix3d& cov_m2);
  // Moves the window and the map by the offset (claim 4) and zeroes it.
  void feed_back_offset();

  LioOptions options_;
  Eigen::Isometry3d imu_T_lidar_;
  SlidingWindow window_;
  ImuPreintegration pre_;
  VoxelFilter voxel_;
  VoxelFilter ground_voxel_;
  GroundFilter ground_filter_;
  SlidingWindowMap map_;
  IcpTarget target_;
  bool target_stale_ = true;  // the map changed since target_ was built

  std::deque<ImuSample> imu_;  // from just before the newest keyframe on
  std::vector<PendingPosition> pending_;
  struct Velocity {
    bool valid = false;
    std::int64_t t_ns = 0;
    Eigen::Vector3d v_m_s = Eigen::Vector3d::Zero();
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  };
  Velocity last_velocity_;
  std::int64_t t0_ns_ = 0;
  std::int64_t newest_ns_ = 0;
  Eigen::Vector3d slot_origin_m_ = Eigen::Vector3d::Zero();
  std::size_t positions_dropped_ = 0;
  std::size_t positions_rejected_ = 0;
  std::size_t restarts_ = 0;
  std::size_t starts_ = 0;
  std::size_t map_shifts_ = 0;
  double distance_since_fix_m_ = 0.0;
  // The offset's variance of a start without a given state: anywhere.
  static constexpr double kUnplacedVariance = 1e8;
  Eigen::Vector3d offset_m_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d offset_cov_m2_ = Eigen::Matrix3d::Zero();
  Eigen::Vector3d shift_total_m_ = Eigen::Vector3d::Zero();
  // The map's slots as inserted (LiDAR-frame points and pose), oldest first: the map is rebuilt
  // from them when the offset is fed back. A ring of map.window_scans, buffers reused.
  struct MapSlot {
    std::vector<Eigen::Vector3f> obstacles, ground;
    Eigen::Isometry3d world_T_lidar = Eigen::Isometry3d::Identity();
  };
  std::vector<MapSlot> slots_;
  std::size_t slot_head_ = 0;  // index of the oldest slot
  std::size_t slot_count_ = 0;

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
