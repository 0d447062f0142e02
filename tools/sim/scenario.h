// Scenario description of the urban-canyon simulator and its YAML loader.
//
// A scenario file is a YAML map. Every key below is the complete set: an unknown key is an error
// naming it, and a number outside its range is reported as `key: value outside [min, max] unit`.
// Lengths are metres, angles degrees, times seconds, unless the key's unit suffix says otherwise.
// Scene frame: local ENU (x east, y north, z up) with its origin on the ground at `origin`.
//
//   name: canyon1                       # free text, written into the RINEX headers
//   origin: {lat_deg: 22.2988, lon_deg: 114.1722, h_m: 4.0}   # WGS84, ellipsoidal height
//   start_gpst: "2019-04-28T12:45:00"   # GPST, ISO 8601 (fraction of a second allowed)
//   duration_s: 330                     # [1, 86400]; 1 Hz GNSS epochs 0..duration_s
//   interval_s: 1.0                     # GNSS epoch interval [0.05, 60]
//   gnss_outages: [{start_s: 120, duration_s: 30}]  # no signal at all (a tunnel)
//   nav: [file, ...]                    # broadcast RINEX nav; "${CANYON_SHARED_DATA}/" prefix is
//                                       # replaced by the shared-data folder given to the loader,
//                                       # other relative paths are relative to the scenario file
//   systems: [gps, beidou]              # any of gps, beidou, galileo, qzss (default gps+beidou)
//   seed: 1                             # RNG seed [0, 2^53]; same scenario + seed => same bytes
//   buildings:                          # extruded polygons
//     - {footprint_m: [[x, y], ...], height_m: 35, reflectivity: 0.5}   # >= 3 vertices, simple
//   trees:                              # crown = sphere (crown_center_m) or cylinder (bottom/top)
//     - {xy_m: [x, y], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5,
//        crown_center_m: 6.0, attenuation_db: 6, lidar_hit_probability: 0.5}
//     - {xy_m: [x, y], crown: cylinder, crown_radius_m: 2, crown_bottom_m: 3, crown_top_m: 8, ...}
//   bus_lanes:                          # buses drive from_m -> to_m at speed_m_s and wrap round;
//     - {from_m: [x, y], to_m: [x, y], speed_m_s: 5, count: 2, spacing_m: 120, offset_m: 0,
//        length_m: 11, width_m: 2.5, height_m: 4.4}    # lanes should start/end off-scene
//   trajectory:
//     antenna_height_m: 1.9             # antenna phase centre above the road
//     turn_radius_m: 8                  # corners are circular fillets (C1 position and heading)
//     max_accel_m_s2: 1.0               # longitudinal acceleration / braking limit
//     max_lateral_accel_m_s2: 1.5       # caps the speed in turns: v^2 / r
//     waypoints:                        # one waypoint = a static receiver
//       - {xy_m: [x, y], speed_m_s: 5, stop_s: 0}   # speed of the leg that starts here; stop_s
//                                                   # = standstill at this waypoint (not a corner)
//   receiver:  (see ReceiverModel for every key, unit, range and default)
//   atmosphere: {iono_model_error: 0.2, tropo_model_error: 0.05}
//     # truth = Klobuchar (resp. Saastamoinen) x (1 + error): the part a solver's models miss
//   base: {lat_deg: .., lon_deg: .., h_m: ..}   # open-sky reference receiver (no scene)
//   mount:                              # sensor -> body (x fwd, y left, z up, origin = antenna)
//     lidar_to_body: {matrix: [16 numbers, row-major 4x4]}   # as UrbanNav's extrinsic.yaml, or
//     imu_to_body: {translation_m: [x, y, z], rpy_deg: [roll, pitch, yaw]}
//   lidar: {range_noise_m: 0.02, max_range_m: 100, rpm: 600, calibration: path}
//   fisheye:                            # roof sky camera (tools/sim/fisheye_sim.h); off by default
//     enabled: true                     # renders fisheye/img_*.png, mask_*.png + sidecars
//     rate_hz: 2                        # [0.1, 30]; frames at t = k / rate_hz
//     model: equidistant                # or kannala_brandt (k1..k4 used)
//     width_px: 256, height_px: 256     # [16, 4096]
//     f_px: 79                          # [1, 10000]; 185 deg across 256 px needs ~79
//     aspect: 1                         # fy / fx [0.5, 2]
//     cx_px: 127.5, cy_px: 127.5        # default: the image centre
//     fov_deg: 185                      # [180, 190]
//     k1: 0, k2: 0, k3: 0, k4: 0        # [-1, 1]; theta_d must increase over the FOV
//     mount: {translation_m: [0, 0, 0.1], rpy_deg: [0, 0, 90]}   # camera -> body, the default;
//                                       # camera axes are OpenCV's (x right, y down, z optical);
//                                       # give both keys (an absent one is zero)
//   camera:                             # forward camera, feature tracks (forward_camera_sim.h);
//     enabled: true                     # off by default (or canyon sim --forward-camera)
//     rate_hz: 10                       # [0.5, 60]; frames at t = k / rate_hz
//     width_px: 1920, height_px: 1200   # intrinsics: the UrbanNav calibration by default
//     fx: 1086.16, fy: 1090.24, cx: 940.07, cy: 586.74   # px
//     k1: -0.109, k2: 0.0635, p1: -0.0034, p2: -0.0006    # OpenCV radial-tangential
//     mount: {translation_m: [0.172, 0.017, -0.045], rpy_deg: [0, 0, 0]}  # camera -> body as
//                                       # fisheye.mount, rpy on top of the forward-looking axes
//                                       # (or {matrix: 16 numbers}, the full camera -> body)
//     max_range_m: 60, min_range_m: 1   # landmark range from the camera
//     pixel_sigma_px: 1                 # [0, 20] white noise per axis
//     dropout_probability: 0.02         # per track and frame [0, 1]: a new id on re-detection
//     mismatch_probability: 0.01        # per observation [0, 0.5]: flagged in mismatches.csv
//     max_features: 150, min_distance_px: 20   # KLT-like cap, the longest-tracked first
//     facade_spacing_m: 4, road_spacing_m: 3, pole_spacing_m: 25, bus_points_per_side: 12
//   imu: {rate_hz: 100, gyro_noise_rad_s: .., accel_noise_m_s2: .., gyro_bias_rad_s: ..,
//         accel_bias_m_s2: .., roll_pitch_sigma_rad: .., heading_drift_rad_per_s: ..}
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/time/gnss_time.h"
#include "tools/sim/sim_interfaces.h"

namespace canyon::sim {

struct Building {
  std::vector<Eigen::Vector2d> footprint_m;  // counter-clockwise after loading
  double height_m = 0.0;
  double reflectivity = 0.5;  // LiDAR intensity 0..1
};

enum class CrownShape : std::uint8_t { kSphere, kCylinder };

struct Tree {
  Eigen::Vector2d xy_m = Eigen::Vector2d::Zero();
  double trunk_radius_m = 0.15;
  CrownShape crown = CrownShape::kSphere;
  double crown_radius_m = 2.5;
  double crown_center_m = 6.0;  // sphere: height of the centre
  double crown_bottom_m = 3.0;  // cylinder
  double crown_top_m = 8.0;     // cylinder
  // GNSS loss through the crown's full diameter; a chord of length l loses l / (2 r) of it
  // (foliage loss is roughly proportional to the path length in leaves, ITU-R P.833).
  double attenuation_db = 6.0;
  // Probability that a LiDAR ray through the full diameter returns from the crown.
  double lidar_hit_probability = 0.5;

  double crown_low_m() const {
    return crown == CrownShape::kSphere ? crown_center_m - crown_radius_m : crown_bottom_m;
  }
  double crown_high_m() const {
    return crown == CrownShape::kSphere ? crown_center_m + crown_radius_m : crown_top_m;
  }
};

struct BusLane {
  Eigen::Vector2d from_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d to_m = Eigen::Vector2d::Zero();
  double speed_m_s = 5.0;
  int count = 1;
  double spacing_m = 100.0;  // between consecutive buses' centres along the lane
  double offset_m = 0.0;     // position of the first bus along the lane at t = 0
  double length_m = 11.0;
  double width_m = 2.5;
  double height_m = 4.4;
};

struct Waypoint {
  Eigen::Vector2d xy_m = Eigen::Vector2d::Zero();
  double speed_m_s = 5.0;
  double stop_s = 0.0;
};

struct TrajectorySpec {
  double antenna_height_m = 1.9;
  double turn_radius_m = 8.0;
  double max_accel_m_s2 = 1.0;
  double max_lateral_accel_m_s2 = 1.5;
  std::vector<Waypoint> waypoints;
};

// GNSS receiver model. Defaults are a mass-market dual-constellation receiver.
struct ReceiverModel {
  // C/N0 of a direct signal: horizon + (zenith - horizon) * sqrt(sin el) (fast rise, then
  // saturation, as antenna gain patterns give), plus white noise of cn0_noise_db.
  double cn0_zenith_dbhz = 48.0;
  double cn0_horizon_dbhz = 32.0;
  double cn0_noise_db = 1.0;
  // Lock: a lost signal is (re)acquired at acquisition_threshold_dbhz and kept down to
  // tracking_threshold_dbhz (hysteresis, as real loops).
  double acquisition_threshold_dbhz = 27.0;
  double tracking_threshold_dbhz = 22.0;
  double elevation_mask_deg = 0.0;
  // One-bounce specular reflection off a facade (or bus side): power loss of the reflected ray.
  double reflection_loss_db = 7.0;
  double max_reflection_distance_m = 150.0;  // facades farther than this are not searched
  bool bus_reflections = true;
  // Two-bounce paths (facade -> facade -> antenna, 2 x reflection_loss_db) between facades
  // within this distance, searched for blocked signals without a one-bounce path; 0 = off.
  double two_bounce_distance_m = 40.0;
  // Diffraction over the roof edge of the facade that blocks the direct path (ITU-R P.526
  // single knife edge, Fresnel-Kirchhoff loss J(nu)): a signal a few degrees inside a roof's
  // shadow arrives 6-20 dB down with centimetres of excess path and is tracked when that is
  // above the thresholds; the stronger of it and the best reflection is the tracked path.
  bool edge_diffraction = true;
  // Loss added to J(nu) of every diffracted path (rough, non-straight real roof edges, clutter on
  // the roof); 0 = the ideal knife edge.
  double diffraction_loss_db = 0.0;
  // Slowly varying C/N0 of each satellite (antenna pattern ripple, foliage and body shadowing the
  // scene lacks): a first-order Gauss-Markov fade x added to the C/N0 the loops see, stationary
  // N(0, sigma^2) with correlation exp(-dt / tau): x' = phi x + sqrt(1 - phi^2) sigma w, phi =
  // exp(-dt / tau), drawn afresh when the satellite rises or after a gap. 0 = off.
  double cn0_fade_sigma_db = 0.0;
  double cn0_fade_tau_s = 30.0;
  // Diffuse scattering from rough and glass facades: a blocked signal also reaches the antenna
  // scattered, at cn0(el) - scatter_loss_db; when that beats its specular or diffracted path (or
  // it has none) the scattered one is tracked, labelled NLOS, with an excess path drawn once per
  // lock from scatter_excess_min_m + Exponential(mean scatter_excess_mean_m) (a scatterer
  // anywhere on the surrounding facades: a point at distance r off the direct ray adds up to
  // ~2 r). sat_classes.csv keeps the model's geometric class (BLOCKED may then be tracked).
  bool diffuse_scattering = false;
  double scatter_loss_db = 20.0;
  double scatter_excess_min_m = 0.0;
  double scatter_excess_mean_m = 20.0;
  // Blockers the model lacks (trees, lamp posts, vehicles) on the direct path: per satellite-second
  // a blocker starts with probability blocker_rate_hz dt at the horizon, falling linearly to 0 at
  // blocker_max_elevation_deg; it lasts Exponential(mean blocker_duration_s) and costs the direct
  // path blocker_loss_db. 0 = off.
  double blocker_rate_hz = 0.0;
  double blocker_max_elevation_deg = 60.0;
  double blocker_duration_s = 10.0;
  double blocker_loss_db = 25.0;
  // DLL: coherent early-minus-late with spacing correlator_spacing_chips, noise bandwidth
  // dll_bandwidth_hz, predetection integration integration_time_s (Kaplan & Hegarty 5.6.2).
  double dll_bandwidth_hz = 1.0;
  double correlator_spacing_chips = 0.5;
  double integration_time_s = 0.02;
  // PLL phase jitter sqrt(B / cn0 (1 + 1 / (2 T cn0))) / (2 pi) cycles (thermal noise).
  double pll_bandwidth_hz = 10.0;
  // Doppler noise at 45 dB-Hz; scales with 10^((45 - C/N0) / 20).
  double doppler_noise_hz = 0.05;
  // Receiver clock: bias b and drift d, b += d dt + w_b, d += w_d, with w ~ N(0, q^2 dt).
  double clock_bias_s = 1e-4;
  double clock_drift_s_s = 5e-9;
  double clock_bias_rw_s = 3e-10;     // per sqrt(s): TCXO white FM, h0 ~ 2e-19
  double clock_drift_rw_s_s = 2e-11;  // per sqrt(s)
};

struct AtmosphereModel {
  double iono_model_error = 0.2;    // true iono = Klobuchar * (1 + this)
  double tropo_model_error = 0.05;  // true tropo = Saastamoinen * (1 + this)
};

// Where relative and ${CANYON_SHARED_DATA}/ nav paths point.
struct ScenarioPaths {
  std::string base_dir;         // folder of the scenario file ("" = current directory)
  std::string shared_data_dir;  // replaces ${CANYON_SHARED_DATA}; "" = such a path is an error
};

struct Scenario {
  std::string name;
  ScenarioPaths paths;      // how its paths were resolved
  std::string source_path;  // the file it was loaded from ("" when parsed from text)
  std::string text;         // the YAML text as given
  double lat0_rad = 0.0, lon0_rad = 0.0, h0_m = 0.0;
  GnssTime start;
  double duration_s = 300.0;
  double interval_s = 1.0;
  // GNSS outages (a tunnel, an underpass): [start_s, start_s + duration_s) of scenario time, the
  // rover receives no signal at all (LiDAR and IMU go on).
  struct Outage {
    double start_s = 0.0, duration_s = 0.0;
  };
  std::vector<Outage> gnss_outages;
  bool in_gnss_outage(double t_s) const {
    for (const Outage& o : gnss_outages)
      if (t_s >= o.start_s && t_s < o.start_s + o.duration_s) return true;
    return false;
  }
  std::vector<std::string> nav_paths;      // resolved
  std::vector<std::string> nav_paths_raw;  // as written
  bool use_gps = true, use_beidou = true, use_galileo = false, use_qzss = false;
  std::uint64_t seed = 1;
  std::vector<Building> buildings;
  std::vector<Tree> trees;
  std::vector<BusLane> bus_lanes;
  TrajectorySpec trajectory;
  ReceiverModel receiver;
  AtmosphereModel atmosphere;
  double base_lat_rad = 0.0, base_lon_rad = 0.0, base_h_m = 0.0;
  bool has_base = false;
  Mount mount;
  LidarSimOptions lidar;
  ImuSimOptions imu;
  FisheyeSimOptions fisheye;
  ForwardCameraOptions camera;
};

Result<Scenario> parse_scenario(std::string_view yaml_text, const ScenarioPaths& paths);
Result<Scenario> load_scenario(const std::string& path, const std::string& shared_data_dir);

// The keys of a scenario's `fisheye:` section as a file of their own (`canyon sim --scene ...
// --fisheye FILE`); `enabled` defaults to true there. Errors name `name`.
Result<FisheyeSimOptions> parse_fisheye_options(std::string_view yaml_text,
                                                const std::string& name);

// The keys of a scenario's `receiver:` section as a file of their own (`canyon sim --scene ...
// --gnss --receiver FILE`), on `base` (the ReceiverModel defaults; `canyon sim --preset P
// --receiver X` gives the scenario's receiver). Errors name `name` and the key.
Result<ReceiverModel> parse_receiver_options(std::string_view yaml_text, const std::string& name,
                                             const ReceiverModel& base = ReceiverModel{});

// "YYYY-MM-DDThh:mm:ss[.fff]" (also with a space or '/' separators) read as GPST.
Result<GnssTime> parse_iso_gpst(std::string_view text);

// Replaces a leading "${CANYON_SHARED_DATA}/" and resolves relative paths against base_dir.
Result<std::string> resolve_data_path(const std::string& raw, const ScenarioPaths& paths);

}  // namespace canyon::sim
