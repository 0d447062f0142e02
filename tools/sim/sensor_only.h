// "Sensor-only" simulation: LiDAR and AHRS along a real ground-truth trajectory through a real
// building model, time-aligned with a real GNSS observation file (no GNSS outputs).
//
// Output folder: lidar.pcap (HDL-32E), imu.xbus (Xsens MTData2), optionally fisheye/ (sky camera
// renders of the same model, frames at t0 + k / rate_hz inside the segments) and skymask.csv: one
// row per selected GNSS epoch, "week,tow" then 360 columns, column i = the model's true elevation
// mask (deg) at azimuth i + 0.5 deg (clockwise from north; the bins of core/nlos
// elevation_mask_deg) seen from the antenna: the elevation above which that azimuth is open sky.
// With the GNSS half on (SensorOnlyOptions::gnss, `--gnss`): the receiver's observations at the
// selected epochs' own time tags, by the presets' receiver and propagation model (simulate_gnss_at:
// the model's facades, reflections, two bounces, roof-edge diffraction; the model has no buses) on
// the real broadcast ephemerides: rover.obs, nav.rnx, truth.csv, labels.csv, sat_classes.csv,
// rover_clock.csv (sim.h, write_gnss_files).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/time/gnss_time.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim.h"
#include "tools/sim/sim_interfaces.h"

namespace canyon::sim {

// One ground-truth fix of the antenna (the body origin), ECEF.
struct TruthFix {
  GnssTime t;
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
};

struct TruthTrajectoryOptions {
  // Below this horizontal speed the heading is held (the direction of a standing car's GT
  // jitter is noise).
  double stopped_speed_m_s = 0.5;
  // Gaussian smoothing of the heading from the direction of motion: a 1 Hz GT's chord
  // directions step at every sample; a car's yaw rate does not.
  double heading_smoothing_s = 0.5;
  // The vehicle's pitch follows the road: the grade of the truth's height along the track
  // (horizontal distance), a Gaussian-weighted line fit over this sigma of distance (the 1 Hz
  // GT's heights are splined between fixes 5-10 m apart). 0: a level vehicle (zero pitch on
  // climbing roads, the scene mode before session 32). Roll stays zero (one track gives no
  // cross slope).
  double pitch_smoothing_m = 5.0;
};

// The truth through scene ENU: natural cubic splines of E, N, U over time (C2 position, so the
// IMU sees continuous velocity and piecewise-linear acceleration), heading from the spline's
// horizontal velocity, held when stopped, smoothed, splined again for a continuous yaw rate;
// pitch the road's grade along the track (pitch_smoothing_m), splined the same way, so the
// attitude, the body rate and the IMU's specific force follow the climbing road. Roll is zero.
// Scenario time t_s = 0 is `t0`; at() clamps to the truth span.
class TruthTrajectory final : public Trajectory {
 public:
  // fixes sorted by time (>= 2 inside [t0, t0 + duration_s]); enu_from_ecef of the scene origin.
  static Result<TruthTrajectory> build(const std::vector<TruthFix>& fixes,
                                       const Eigen::Vector3d& origin_llh, GnssTime t0,
                                       double duration_s, const TruthTrajectoryOptions& options);

  double duration_s() const override { return duration_s_; }
  VehicleState at(double t_s) const override;
  GnssTime t0() const { return t0_; }
  // Scene-ENU antenna position at scenario time t_s (cheaper than at()).
  Eigen::Vector3d position_m(double t_s) const;
  // The road's profile under the antenna at t_s, at the antenna's level: the height the pitch
  // fit gives there (the GT's heights smoothed along the track; a standing vehicle's GT drift
  // is not the road's), the antenna height itself for a level vehicle.
  double road_profile_m(double t_s) const;

 private:
  struct Spline {              // natural cubic spline on the knots x_
    std::vector<double> y, m;  // values, second derivatives
  };
  void eval(const Spline& s, double t, double* y, double* dy, double* ddy) const;
  static Spline make_spline(const std::vector<double>& x, const std::vector<double>& y);
  void eval_on(const std::vector<double>& x, const Spline& s, double t, double* y, double* dy,
               double* ddy) const;

  GnssTime t0_;
  double duration_s_ = 0.0;
  std::vector<double> knots_s_;  // truth times, scenario seconds
  Spline e_, n_, u_;
  std::vector<double> yaw_knots_s_;  // also the pitch knots
  Spline yaw_;
  Spline pitch_;       // nose up, rad
  Spline road_;        // road_profile_m
  bool level_ = true;  // pitch_smoothing_m 0: zero pitch (the attitude as before session 32)
};

// A static ground through the truth's road heights: a 1 m grid over the drive whose cells take
// the road height (road_profile_m minus antenna_height_m) of the nearest point of the track
// (sampled every 2 m of distance), bilinear between cells. Along the track it is the road's
// profile, across it level (the roll the vehicle does not have). Cells farther than reach_m
// from the track take the lowest road height.
class TruthGround {
 public:
  TruthGround(const TruthTrajectory& trajectory, double antenna_height_m, double reach_m);
  double height_m(double x_m, double y_m, Eigen::Vector2d* gradient) const;
  // First crossing of the ray with the ground within max_range_m (Newton from the tangent plane
  // below the origin); false when the ray does not reach it or the origin is below it.
  bool intersect(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit,
                 double max_range_m, double* range_m, Eigen::Vector3d* normal) const;

 private:
  double x0_m_ = 0.0, y0_m_ = 0.0;
  int nx_ = 0, ny_ = 0;
  std::vector<float> z_m_;
};

// The scene seen by the LiDAR on a real drive: the building model's prisms stand on z = 0 (the
// lowest road point); the model has no terrain, real roads climb. The road is either a static
// ground through the truth's road heights (TruthGround, the default) or a level plane at the
// antenna height minus the antenna's height above the road, following the truth in time (the
// same ground seen a few seconds apart then sits at two heights). Rays that reach the road
// before any building return from it.
class RoadFollowingScene final : public RayCaster {
 public:
  // The scene, trajectory and ground (nullptr: the level plane) must outlive this; the plane's
  // height is tabulated at 10 ms.
  RoadFollowingScene(const Scene& scene, const TruthTrajectory& trajectory, double antenna_height_m,
                     const TruthGround* ground = nullptr);
  bool cast(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit, double max_range_m,
            double t_s, RayHit* hit) const override;
  double road_z_m(double t_s) const;

 private:
  const Scene* scene_;
  const TruthGround* ground_;
  std::vector<double> road_z_;
};

// The exact elevation mask of extruded prisms seen from p (scene ENU): for azimuth bin i
// (evaluated at i + 0.5 deg) the largest atan((H - z_p) / d) over the walls the horizontal ray
// crosses at distance d (a prism's silhouette is its nearest top edge), 0 when nothing rises above
// the antenna. nearest_m[i]: horizontal distance to the first wall crossed (+inf when none).
void model_elevation_mask(const std::vector<Building>& buildings, const Eigen::Vector3d& p_m,
                          std::span<double, 360> mask_deg, std::span<double, 360> nearest_m);

struct TowRange {
  double first_s = 0.0, last_s = 0.0;  // GPS time of week, inclusive
};
// "46701-46848,47041-47185" -> ranges; errors name the bad piece.
Result<std::vector<TowRange>> parse_tow_ranges(const std::string& text);

struct SensorOnlyOptions {
  std::string scene_path;  // .kml[.gz] or .obj[.gz]
  int epsg = 0;            // OBJ only
  double geoid_offset_m = kDefaultGeoidOffsetM;
  std::vector<TruthFix> truth;       // sorted
  std::vector<GnssTime> epochs;      // the GNSS epochs of the real obs file, sorted
  std::vector<TowRange> tow_ranges;  // empty: every epoch inside the truth span
  // Antenna phase centre above the road. UrbanNav's extrinsic.yaml gives no antenna height (its
  // body_T_SPAN is identity: the GT refers to the body origin); 1.9 m is the simulator's default
  // for a roof antenna on a van (TrajectorySpec::antenna_height_m).
  double antenna_height_m = 1.9;
  // Sensor time before each selected range's first epoch: the sliding-window map needs its
  // keyframes (N_sw x 1 m of street) before the first epoch it serves. Clipped to the truth.
  double lead_in_s = 3.0;
  // The road under the LiDAR and the sky camera: a static ground through the truth's heights
  // (TruthGround) or, false, the level plane following the truth (RoadFollowingScene).
  bool static_ground = true;
  Mount mount = urbannav_mount();
  LidarSimOptions lidar;  // t0 is set by the run
  ImuSimOptions imu;      // t0 is set by the run
  TruthTrajectoryOptions trajectory;
  bool write_lidar = true, write_imu = true;
  // Sky camera along the selected segments (fisheye/, see fisheye_sim.h); t0 set by the run.
  FisheyeSimOptions fisheye;
  int threads = 1;  // LiDAR ray-casting and sky-camera render workers
  // The GNSS half: off unless enabled; nav_paths (GPS and BeiDou broadcast RINEX) required then.
  struct Gnss {
    bool enabled = false;
    std::vector<std::string> nav_paths;
    ReceiverModel receiver;  // the presets' defaults
    AtmosphereModel atmosphere;
    bool use_gps = true, use_beidou = true;
    std::uint64_t seed = 1;
  };
  Gnss gnss;

  static constexpr double kDefaultGeoidOffsetM = 36.7;  // PLATEAU Tokyo sample, see import
  // UrbanNav-HK-Data20190428 extrinsic.yaml (= tools/lib/lidar_aiding default_seeda_config()):
  // body = the Xsens IMU = the SPAN-CPT reference the GT refers to (body_T_SPAN identity), the
  // HDL-32E yawed +90 deg and 0.28 m below it.
  static Mount urbannav_mount();
};

struct SensorOnlyReport {
  Eigen::Vector3d origin_llh = Eigen::Vector3d::Zero();  // scene origin (lat, lon rad, h m)
  double ground_h_m = 0.0;                               // ellipsoidal height of the scene's z = 0
  int buildings = 0;
  int epochs = 0;               // skymask rows
  int epochs_without_scan = 0;  // selected epochs with no complete revolution before them
  int segments = 0;
  double lidar_seconds = 0.0;  // simulated sensor time
  std::int64_t lidar_packets = 0;
  std::int64_t imu_messages = 0;
  double max_scan_lag_s = 0.0;  // largest epoch - end of the revolution before it
  double mean_mask_deg = 0.0;   // mean over rows and azimuths of skymask.csv
  GnssTime t0;                  // scenario t = 0 (a LiDAR revolution boundary)
  double duration_s = 0.0;      // the trajectory's span from t0 (TruthTrajectory::build)
  int fisheye_frames = -1;      // -1: not rendered
  double fisheye_ms_per_frame = 0.0;
  double fisheye_sky_fraction = 0.0;
  SimReport gnss;  // rover_epochs 0: the GNSS half was off
};

// Runs the sensor-only simulation into out_dir. The LiDAR's revolutions are phase-locked to the
// GNSS epochs (a PPS-synchronised HDL-32E): the revolution boundary is placed just before the
// epochs' time tags (modulo the revolution period), so every epoch has a revolution completed at
// most a few ms before it. Only the selected ranges (plus lead-in) are written to lidar.pcap
// (gaps between ranges are gaps in the stream); imu.xbus covers the whole span continuously.
Result<SensorOnlyReport> run_sensor_only(const SensorOnlyOptions& options,
                                         const std::string& out_dir);

// The first epoch times of a RINEX obs file (GPST), for `--obs`.
Result<std::vector<GnssTime>> read_obs_epoch_times(const std::string& path);

// Imports the scene named by path (.kml / .obj, optionally .gz) around origin_llh.
Result<std::vector<Building>> import_scene(const std::string& path, int epsg,
                                           const Eigen::Vector3d& origin_llh,
                                           double geoid_offset_m);

}  // namespace canyon::sim
