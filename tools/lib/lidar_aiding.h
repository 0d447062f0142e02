// Seed A wiring for `canyon solve`: Velodyne/Xsens replay readers and the per-epoch
// LiDAR map update that feeds the NLOS-aided WLS stage.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "config/seeda_config.h"
#include "core/common/result.h"
#include "core/fusion/lio.h"
#include "core/fusion/lio_stage.h"
#include "core/imu/imu_types.h"
#include "core/lidar/lidar_odometry.h"
#include "core/lidar/point_cloud.h"
#include "core/nlos/aided_wls.h"
#include "core/nlos/camera_nlos.h"
#include "core/nlos/lidar_nlos_pipeline.h"
#include "core/nlos/occupancy.h"
#include "core/time/gnss_time.h"
#include "tools/lib/sat_log.h"
#include "tools/lib/sky_mask_source.h"

namespace canyon {

// Attitude samples (body -> ENU) of an Xsens MTData2 recording, stamped in GPST nanoseconds
// from each message's UtcTime (messages without a valid UtcTime or orientation are skipped and
// counted). body_T_imu turns the sensor attitude into the body's.
struct AhrsTrack {
  std::vector<AttitudeSample> samples;  // sorted by t_ns (GPST ns)
  std::size_t skipped_no_time = 0;
  std::size_t skipped_no_attitude = 0;
};
Result<AhrsTrack> load_xsens_attitude(const std::string& path, const Eigen::Isometry3d& body_T_imu);

// The inertial samples of an Xsens MTData2 recording (sensor frame, as the driver delivers them)
// with gnss_time_ns from each message's UtcTime, in time order; messages without a valid UtcTime
// or without both acceleration and rate of turn are skipped (counted in *skipped when given).
Result<std::vector<ImuSample>> load_xsens_imu(const std::string& path,
                                              std::size_t* skipped = nullptr);

// Streams the revolutions of a Velodyne pcap through the driver. Each cloud's t_start_mono_ns is
// set to its GNSS time (GPST ns) so scans, attitude samples and GNSS epochs share one clock;
// scans without GNSS time are counted and dropped.
class VelodyneScanReader {
 public:
  static Result<std::unique_ptr<VelodyneScanReader>> open(const std::string& path);
  ~VelodyneScanReader();
  // The next complete revolution, or false at the end of the file. `cloud` is overwritten
  // (its buffer reused).
  Result<bool> next(PointCloud* cloud);
  std::size_t scans_without_time() const { return no_time_; }
  std::size_t incomplete_scans() const { return incomplete_; }

  struct Impl;

 private:
  explicit VelodyneScanReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  std::size_t no_time_ = 0;
  std::size_t incomplete_ = 0;
};

// scan_end_ns() and ShiftedOccupancy live in core/nlos/lidar_nlos_pipeline.h (shared with
// canyond's LiDAR aiding provider); scan times here are GPST ns.

struct LidarAidingStats {
  std::size_t scans = 0;
  std::size_t scans_icp = 0;     // kIcp or kIcpDegenerate
  std::size_t scans_motion = 0;  // kMotionModel
  std::size_t scans_no_attitude = 0;
  std::size_t epochs_with_map = 0;
  std::size_t epochs_without_map = 0;  // before the first scan or with a stale map
  double scan_time_s = 0.0;            // wall time in LidarOdometry::process
  double max_scan_time_s = 0.0;
  std::size_t last_map_points = 0;
  std::size_t odometry_restarts = 0;  // after gaps in the scans (segments of a recording)
};

// Per-epoch driver of the LiDAR side: before the GNSS epoch at t, every scan that ended at or
// before t goes through the odometry (with the attitude samples covering it), then the stage
// is pointed at the map. Scans come from the reader in time order. The logic is
// LidarNlosPipeline's (core, shared with canyond); this wrapper reads the files and keeps the
// wall-time statistics.
// With a LIO (seed A's claim 1, core/fusion/lio.h) every scan also goes through it, after the IMU
// samples (imu, time order) up to the first past the scan's end.
struct LioFeed {
  fusion::LioEstimator* lio = nullptr;
  const std::vector<ImuSample>* imu = nullptr;
};

class LidarAiding {
 public:
  LidarAiding(const SeedaConfig& config, std::unique_ptr<VelodyneScanReader> reader, AhrsTrack ahrs,
              LioFeed lio = {});

  // Feeds the scans up to t and gives the map for the epoch at t (LidarNlosPipeline::apply_map);
  // an error on a read failure.
  Result<bool> advance_to(GnssTime t, LidarMapInput* map);

  const LidarAidingStats& stats() const { return stats_; }
  const LidarOdometry& odometry() const { return pipeline_.odometry(); }
  const AhrsTrack& ahrs() const { return ahrs_; }

 private:
  LidarNlosPipeline pipeline_;
  std::unique_ptr<VelodyneScanReader> reader_;
  AhrsTrack ahrs_;
  PointCloud pending_;
  bool have_pending_ = false;
  bool at_end_ = false;
  LidarAidingStats stats_;
  LioFeed lio_;
  std::size_t next_imu_ = 0;
};

struct SeedaSolverInputs {
  NlosMode mode = NlosMode::kCrWls;
  SppOptions spp;           // the solver's WLS options (systems, mask, robust loss, weights)
  std::string config_path;  // empty: default_seeda_config()
  std::string lidar_path;   // Velodyne pcap
  std::string imu_path;     // Xsens MTData2 recording
  Eigen::Vector3d initial_ecef_m = Eigen::Vector3d::Zero();  // zero: none
  // Seed A's LIO fed back by the stage's fixes (claims 1 and 4): the output is the LIO's
  // position at each epoch (dead_reckoning through GNSS loss), the fixes update its map offset.
  bool lio = false;
  // With lio: the NLOS classification ray-casts the LIO's point cloud map (seed A's claim 1:
  // NLOS detection from the LIO's PCM) instead of the AHRS + ICP sliding-window map.
  bool lio_map = false;
  // With lio: the stage's fixes do not feed the LIO (no LIO rung around it): the caller feeds
  // it (RTK-LIO: core/fusion/rtk_lio.h) through lio_for_feedback().
  bool lio_external_feedback = false;
  // Whose evidence classifies (core/nlos/camera_nlos.h). camera and fused need sky masks:
  // sky_masks_dir holds masks.csv + the mask PNGs (the simulator's fisheye/ folder); the camera
  // model and mount come from fisheye_path (the keys of a scenario's fisheye section) or the
  // scenario.yaml beside that folder.
  NlosSensorMode sensor = NlosSensorMode::kLidar;
  std::string sky_masks_dir = {};
  // Instead of sky_masks_dir: the camera's images (images.csv + PNGs), each segmented by
  // make_segmenter (U-net or Otsu-blue): the camera side without a true mask.
  std::string sky_images_dir = {};
  SkySegmenterFactory make_segmenter = {};
  std::string fisheye_path = {};
  double max_mask_age_s = 0.6;  // an epoch uses the newest mask not later than it, up to this old
};

// `canyon solve --mode wls|wls-ne|r-wls|cr-wls --lidar --imu`: the NlosAidedWls stage fed by the
// LiDAR map, with wall-clock accounting per scan and per epoch.
class SeedaSolver {
 public:
  static Result<std::unique_ptr<SeedaSolver>> create(const SeedaSolverInputs& in);

  // Scans up to the epoch, then the stage. Read errors end the run (returned).
  Result<bool> process(const EpochContext& ctx, PositionSolution* out);

  // The default sat-log columns plus class,delay_m,cn0_deficit_db (class of this epoch's
  // satellite; delay in metres for CNLOS, empty otherwise; for blocked satellites in cr-wls the
  // learned LOS C/N0 level minus theirs, empty while unknown).
  std::vector<SatLogColumn> sat_log_columns() const;
  // With sensor camera or fused, also nlos_sensor (lidar, camera, both: whose evidence made the
  // class; empty when unclassified), sky (sky, non-sky, unknown; empty without a mask) and
  // sky_margin_px.
  // Scans, ICP share, ms per scan (mean, max), ms per epoch (stage only, and with scans).
  std::string summary() const;

  const NlosAidedWls& stage() const { return *nlos_; }
  // The snapshot fix behind the last output (with --lio: the CR-WLS fix the LIO was given).
  const PositionSolution* snapshot_fix() const { return stage_->snapshot_fix(); }
  const LidarAiding& aiding() const { return *aiding_; }
  const fusion::LioEstimator* lio() const { return lio_.get(); }
  // The LIO for a caller's feedback (lio_external_feedback), null without a LIO.
  fusion::LioEstimator* lio_for_feedback() { return lio_.get(); }

 private:
  SeedaSolver() = default;
  std::unique_ptr<NlosAidedWls> nlos_;
  std::unique_ptr<fusion::LioAidedStage> lio_stage_;  // around nlos_ (--lio)
  EstimatorStage* stage_ = nullptr;                   // what process() runs: one of the two
  LidarMapInput map_;  // this epoch's (EpochContext::lidar_map of the stage)
  std::unique_ptr<LidarAiding> aiding_;
  std::unique_ptr<CameraAiding> camera_;  // sensor camera or fused
  SkyMaskInput sky_;                      // this epoch's (EpochContext::sky_mask of the stage)
  std::array<std::size_t, 4> decided_by_nlos_{};  // NLOS sat-epochs by NlosSensor
  std::size_t epochs_ = 0;
  double stage_time_s_ = 0.0;
  double total_time_s_ = 0.0;
  double max_stage_time_s_ = 0.0;
  std::size_t nlos_detected_ = 0, cnlos_ = 0, fnlos_ = 0, classified_ = 0;
  // LIO aiding.
  std::vector<ImuSample> imu_;
  std::unique_ptr<fusion::LioEstimator> lio_;
  std::unique_ptr<fusion::DirectLioLink> lio_link_;
  bool lio_map_ = false;
  ShiftedOccupancy lio_shifted_;  // the LIO's map re-anchored at the LiDAR at the epoch
  std::size_t epochs_lio_map_ = 0;
};

}  // namespace canyon
