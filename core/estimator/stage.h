// The estimator stage interface: WLS, CR-WLS (seed A), RTK and RTK-NE implement it; a Ceres
// sliding-window stage plugs in beside them (core/estimator/README.md says how).
//
// Inputs are typed and travel with the epoch: no `void*`, no setter beside process(). What a
// stage knows about its output (quality, reason, RTK details, per-satellite class and delay)
// goes into PositionSolution, so every publisher sees it without knowing the concrete stage.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string_view>

#include "core/gnss/solution.h"
#include "core/gnss/types.h"
#include "core/imu/imu_types.h"

namespace canyon {

class EphemerisStore;
class OccupancyQuery;
struct SkyMaskInput;  // core/nlos/camera_nlos.h
namespace vision {
struct FeatureFrame;  // core/vision/feature_frame.h
}  // namespace vision

// Per-satellite aiding from an NLOS classifier (LiDAR map, sky camera, labels). Spans are indexed
// by SatId::index() and either empty or kMaxSatIndex long; they stay valid during process().
struct SppAiding {
  // Multiplies the model weight: 1 = LOS, (0, 1) = de-weighted NLOS (the seed's K_w), 0 = exclude
  // (reported as kNlosExcluded). RTK stages leave every satellite with a scale < 1 out of the
  // double differences (RTK-NE).
  std::span<const double> weight_scale;
  // Metres subtracted from the pseudorange (corrected NLOS, the seed's "CNLOS"); NaN = none.
  std::span<const double> pseudorange_correction_m;
  // The class behind the two above, copied into each SatReport (empty: unknown).
  std::span<const LosClass> los_class;
  // Which sensor decided that class (empty: none), copied likewise.
  std::span<const NlosSensor> class_sensor;
};

// The base station of an RTK epoch: antenna reference point (RTCM 1005/1006 or the base RINEX
// header) and its RTCM station id (-1: unknown).
struct BaseStation {
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
  int station_id = -1;
};

// A georeferenced LiDAR map for the NLOS ray casts of this epoch (seed A's sliding-window map or
// the LIO point cloud map), with the LiDAR's attitude for the antenna lever arm.
struct LidarMapInput {
  const OccupancyQuery* map = nullptr;
  Eigen::Matrix3d enu_from_lidar = Eigen::Matrix3d::Identity();
};

// Seed A's "auxiliary landmark satellites" (claim 1): planes of the LIO's point cloud map, each
// measured in the newest scan, as linear observations of the antenna position,
// u_ecef . p_ecef = value_m (u_ecef a unit normal: a "satellite" at the plane's azimuth and the
// normal's elevation, ~0 for a facade). var_m2 is the scan's own noise (points, attitude); the
// map's georeferencing uncertainty is one error common to every landmark of the map, so it comes
// once, as map_cov_ecef_m2, and a stage adds U map_cov U^T to the rows' covariance (it is not
// independent information per landmark). The spans stay valid during process().
struct LandmarkRange {
  Eigen::Vector3d u_ecef = Eigen::Vector3d::UnitX();
  double value_m = 0.0;
  double var_m2 = 0.0;
};
struct LandmarkInput {
  std::span<const LandmarkRange> ranges;
  Eigen::Matrix3d map_cov_ecef_m2 = Eigen::Matrix3d::Zero();
};

// The antenna's displacement between two epochs from an odometry (RTK-LIO: the LIO's own relative
// motion, without the GNSS corrections of its map offset), ECEF, with its covariance: a filter
// whose previous epoch is t_from predicts its position by it instead of its own motion model.
struct OdometryInput {
  GnssTime t_from;
  GnssTime t_to;
  Eigen::Vector3d displacement_ecef_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov_ecef_m2 = Eigen::Matrix3d::Zero();
};

// Everything a stage may use for one rover epoch. Optional inputs are null when absent.
struct EpochContext {
  const ObsEpoch* rover = nullptr;
  const EphemerisStore* ephemerides = nullptr;
  const ObsEpoch* base = nullptr;             // RTK base epoch nearest the rover's
  const BaseStation* base_station = nullptr;  // where that base is (RTK needs it)
  const SppAiding* aiding = nullptr;          // per-satellite NLOS classes
  const LidarMapInput* lidar_map = nullptr;   // map for stages that classify themselves
  const SkyMaskInput* sky_mask = nullptr;     // sky-camera mask for the same (NLOS camera|fused)
  const ImuSample* imu = nullptr;             // the IMU sample at the epoch (its attitude)
  const LandmarkInput* landmarks = nullptr;   // map landmarks as ranges (RTK-LIO's float)
  const OdometryInput* odometry = nullptr;    // displacement since the previous epoch (RTK-LIO)
  // Every IMU sample since the previous epoch up to this one, in time order (fusion stages).
  std::span<const ImuSample> imu_samples;
  // The forward camera's feature tracks nearest the epoch, t_ns on the GNSS time scale (GPST ns,
  // as the epoch's), for the fusion stages' visual landmarks (RTK-IG); the stage checks the
  // frame's offset from the epoch.
  const vision::FeatureFrame* camera_features = nullptr;
};

// What EstimatorStage::predict() did.
struct PredictionInfo {
  double dt_s = 0.0;      // from the state's time to the predicted time
  bool used_imu = false;  // an IMU attitude turned the motion (dead reckoning), else hold
};

// A stage turns an epoch into a solution. It keeps whatever state it needs between epochs
// (previous fix as the linearisation point, filters), allocates nothing on the hot path after
// its first epochs, throws nothing, and always fills `out->status`, `out->quality` and, when it
// fails or steps down, `out->reason`.
//
// predict(t) moves the stage's own state to t: the fixed-latency publisher's output at t + L and
// the ladder's hold after its last fix. Snapshot stages (WLS, CR-WLS, RTK: SnapshotStage) move
// their last solution; a fusion stage propagates its newest keyframe with its preintegrated IMU.
class EstimatorStage {
 public:
  virtual ~EstimatorStage() = default;
  virtual std::string_view name() const = 0;
  virtual void process(const EpochContext& ctx, PositionSolution* out) = 0;
  virtual void reset() = 0;
  // The state at GNSS time t (not before the state's own time) into *out: position, velocity,
  // covariance grown for the interval, quality hold or dead_reckoning, no satellites. `imu`: the
  // IMU sample at t (null: none). False when the stage has no state yet, t is before it or
  // beyond the stage's horizon, or the result is not finite.
  virtual bool predict(GnssTime t, const ImuSample* imu, PositionSolution* out,
                       PredictionInfo* info) const = 0;
  // The snapshot least-squares fix of the last process() behind a published position that is not
  // that fix (RTK float or fixed, the LIO's or the fusion window's position), with its satellite
  // reports' post-fit residuals and weights; null when there is none (a WLS / CR-WLS stage, whose
  // output is the fix itself, or an epoch without one). The integrity monitor bounds such a
  // position by the snapshot's solution separation plus the known distance between the two.
  virtual const PositionSolution* snapshot_fix() const { return nullptr; }
};

// The snapshot fix behind a stage that publishes its own position on top of a GNSS stage's (LIO,
// fusion): the GNSS stage's own anchor (RTK: its WLS), else that stage's fix of the epoch.
inline const PositionSolution* snapshot_fix_behind(const EstimatorStage& gnss,
                                                   const PositionSolution& gnss_fix) {
  if (const PositionSolution* inner = gnss.snapshot_fix()) return inner;
  return gnss_fix.status == SolutionStatus::kOk ? &gnss_fix : nullptr;
}

}  // namespace canyon
