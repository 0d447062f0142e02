// Top level of `canyon sim`: scenario -> scene, trajectory, GNSS, LiDAR and IMU output files.
//
// Output folder: rover.obs, base.obs (RINEX 3.04), nav.rnx (mixed RINEX 3.04, the ephemerides
// used), truth.csv (week,tow,lat,lon,h of the antenna at 1 Hz, GraphGNSSLib format, no header),
// labels.csv (week,tow,sat,class,excess_m per tracked rover signal), sat_classes.csv
// (week,tow,sat,az_deg,el_deg,class,excess_m,cn0_dbhz,tracked: the model's PathMechanism of every
// rover satellite above the mask, tracked or not; cn0 "nan" when BLOCKED), rover_clock.csv and
// base_clock.csv (week,tow,bias_s,drift_s_s: the simulated receiver clocks), scenario.yaml (the
// scenario as run), lidar.pcap (HDL-32E), imu.xbus (Xsens MTData2) and, with the scenario's
// fisheye section enabled, fisheye/ (sky-camera PNGs, true sky masks, sidecars: fisheye_sim.h).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/ephemeris.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/scenario.h"

namespace canyon::sim {

// Command-line overrides of the scenario (the main job runs the HK presets from a fresh clone on
// the bundled MIT nav file: --nav tests/data/nagoya_static/base.nav --start 2024-06-24T08:10:00).
struct ScenarioOverrides {
  std::vector<std::string> nav_paths;  // replaces `nav` when not empty
  std::string start_gpst;              // replaces `start_gpst` when not empty
  double duration_s = 0.0;             // replaces `duration_s` when > 0
  std::int64_t seed = -1;              // replaces `seed` when >= 0
  std::string fisheye_yaml;            // replaces the `fisheye` section when not empty
  bool forward_camera = false;         // sets camera.enabled (the forward camera's tracks)
};

// Applies the overrides to a loaded scenario, and returns the YAML to save as the run's copy:
// the original text untouched when nothing was overridden, otherwise the scenario re-emitted with
// the new values (so the copy re-runs to the same bytes).
Result<std::string> apply_overrides(const ScenarioOverrides& o, Scenario* sc);

// Reads and merges the scenario's nav files.
Result<EphemerisStore> load_nav(const Scenario& sc);

struct SimReport {
  int rover_epochs = 0;
  int base_epochs = 0;
  std::int64_t los = 0, nlos = 0, multipath = 0, blocked = 0;
  int ephemerides = 0;
  double drive_time_s = 0.0;
  double path_length_m = 0.0;
  double stopped_time_s = 0.0;
  std::int64_t lidar_packets = -1;  // -1: not written
  std::int64_t imu_messages = -1;
  int fisheye_frames = -1;  // -1: not rendered
  double fisheye_ms_per_frame = 0.0;
  double fisheye_sky_fraction = 0.0;  // mean over the frames
  int camera_frames = -1;             // -1: the forward camera is off
  double camera_features_per_frame = 0.0;
  std::int64_t camera_tracks = 0;
  std::int64_t camera_landmarks = 0;
  double camera_ms = 0.0;  // landmark generation + tracking, without file writing
};

// GNSS outputs only (rover/base obs, nav, truth, labels, clocks, scenario copy).
Result<SimReport> write_gnss_outputs(const Scenario& sc, const std::string& scenario_copy,
                                     const std::string& out_dir);

// The files of a simulated GNSS run g (of scenario sc, on the ephemerides eph) into out_dir
// (created): rover.obs, base.obs and base_clock.csv when g has a base, nav.rnx, truth.csv,
// labels.csv, sat_classes.csv, rover_clock.csv, and scenario.yaml when scenario_copy is not
// empty. Sets the report's epoch, signal and ephemeris counts (the drive's are the caller's).
Result<SimReport> write_gnss_files(const Scenario& sc, const EphemerisStore& eph,
                                   const GnssSimOutput& g, const std::string& scenario_copy,
                                   const std::string& out_dir);

struct SimOptions {
  bool lidar = true;
  bool imu = true;
  bool fisheye = true;  // render the sky camera when the scenario enables it
  bool camera = true;   // the forward camera's feature tracks when the scenario enables it
  int threads = 1;      // sky-camera render workers (the output does not depend on it)
};
// Everything: write_gnss_outputs, then lidar.pcap and imu.xbus through the sensor half, and the
// sky camera's fisheye/ folder when the scenario's fisheye.enabled is set, and the forward
// camera's camera/ folder (forward_camera_sim.h) when camera.enabled is.
Result<SimReport> run_simulation(const Scenario& sc, const std::string& scenario_copy,
                                 const std::string& out_dir, const SimOptions& options);

// Where presets live (config/scenarios of the source tree this binary was built from) and the
// default shared-data folder (the CANYON_SHARED_DATA of the build); both compiled in.
std::string default_scenario_dir();
std::string default_shared_data_dir();
// Where named receiver models live (config/receivers of the source tree, compiled in).
std::string default_receiver_dir();

// `--receiver X`: a path when X names a folder or ends in .yaml / .yml, else the model X.yaml
// in `dir` (an unknown name is an error that lists the known ones).
Result<std::string> resolve_receiver(const std::string& name_or_path, const std::string& dir);

}  // namespace canyon::sim
