// `canyon sim`: scenario (preset or file) + overrides -> RINEX obs/nav, truth, labels, LiDAR pcap
// and Xsens stream in an output folder (see tools/sim/sim.h for the files); with --scene, the
// sensor-only run along a real drive (tools/sim/sensor_only.h).
#include "tools/canyon/sim_cmd.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"
#include "tools/lib/truth.h"
#include "tools/sim/scenario.h"
#include "tools/sim/sensor_only.h"
#include "tools/sim/sim.h"

namespace canyon {
namespace {

struct SimArgs {
  std::string preset;
  std::string scenario;
  std::string presets_dir;
  std::string shared_data;
  std::string out;
  std::vector<std::string> nav;
  std::string start;
  double duration_s = 0.0;
  std::int64_t seed = -1;
  bool no_lidar = false;
  bool no_imu = false;
  bool no_fisheye = false;
  bool forward_camera = false;     // enables the scenario's camera: section
  bool no_forward_camera = false;  // skips it even when the scenario enables it
  std::string fisheye;             // a file with the keys of a scenario's fisheye: section
  bool list = false;
  // Sensor-only mode (--scene): a real building model and a real drive.
  std::string scene;
  int epsg = 0;
  double geoid_offset_m = sim::SensorOnlyOptions::kDefaultGeoidOffsetM;
  std::string trajectory;
  std::string obs;
  std::string tow_ranges;
  double antenna_height_m = 1.9;
  double lead_in_s = 3.0;
  double pitch_smoothing_m = 5.0;  // 0: a level vehicle
  bool level_road = false;         // the level road plane following the truth, not TruthGround
  int threads = 1;
  bool gnss = false;     // --scene: the GNSS half too (rover.obs, ... on --nav)
  std::string receiver;  // a name in config/receivers or a file of a receiver: section's keys
};

// --receiver NAME|FILE (a name in config/receivers or a file of a receiver: section's keys): its
// file, text and the model its keys make on `base`. 0, or the exit code after the message.
struct NamedReceiver {
  std::string path;
  std::string text;
  sim::ReceiverModel model;
};
int load_receiver(const std::string& name, const sim::ReceiverModel& base, NamedReceiver* out) {
  Result<std::string> path = sim::resolve_receiver(name, sim::default_receiver_dir());
  if (!path) {
    std::fprintf(stderr, "canyon sim: --receiver: %s\n", path.error().message.c_str());
    return 2;
  }
  Result<std::string> text = read_file(*path);
  if (!text) {
    std::fprintf(stderr, "canyon sim: %s: %s\n", path->c_str(), text.error().message.c_str());
    return 1;
  }
  Result<sim::ReceiverModel> m = sim::parse_receiver_options(*text, *path, base);
  if (!m) {
    std::fprintf(stderr, "canyon sim: %s\n", m.error().message.c_str());
    return 2;
  }
  *out = NamedReceiver{*path, *text, *m};
  return 0;
}

int list_presets(const std::string& dir) {
  std::error_code ec;
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    if (e.path().extension() == ".yaml") names.push_back(e.path().stem().string());
  }
  if (ec) {
    std::fprintf(stderr, "canyon sim: %s: %s\n", dir.c_str(), ec.message().c_str());
    return 1;
  }
  std::sort(names.begin(), names.end());
  for (const std::string& n : names) std::printf("%s\n", n.c_str());
  return 0;
}

int run_sensor_only(const SimArgs& a) {
  if (!a.preset.empty() || !a.scenario.empty()) {
    std::fprintf(stderr,
                 "canyon sim: --scene runs the sensor-only mode; it takes no --preset or "
                 "--scenario\n");
    return 2;
  }
  if (a.trajectory.empty() || a.obs.empty() || a.out.empty()) {
    std::fprintf(stderr,
                 "canyon sim: --scene needs --trajectory TRUTH, --obs ROVER.obs and --out DIR\n");
    return 2;
  }
  const auto t_start = std::chrono::steady_clock::now();
  sim::SensorOnlyOptions o;
  o.scene_path = a.scene;
  o.epsg = a.epsg;
  o.geoid_offset_m = a.geoid_offset_m;
  o.antenna_height_m = a.antenna_height_m;
  o.lead_in_s = a.lead_in_s;
  o.trajectory.pitch_smoothing_m = a.pitch_smoothing_m;
  o.static_ground = !a.level_road;
  o.threads = a.threads;
  if (a.seed >= 0) {
    o.lidar.seed = static_cast<std::uint64_t>(a.seed);
    o.imu.seed = static_cast<std::uint64_t>(a.seed) + 1;
  }
  o.write_lidar = !a.no_lidar;
  o.write_imu = !a.no_imu;
  if (a.gnss) {
    if (a.nav.empty()) {
      std::fprintf(stderr, "canyon sim: --scene --gnss needs the broadcast nav file(s): --nav\n");
      return 2;
    }
    o.gnss.enabled = true;
    o.gnss.nav_paths = a.nav;
    if (!a.receiver.empty()) {
      NamedReceiver rx;
      if (const int rc = load_receiver(a.receiver, sim::ReceiverModel{}, &rx); rc != 0) return rc;
      o.gnss.receiver = rx.model;
    }
    if (a.seed >= 0) o.gnss.seed = static_cast<std::uint64_t>(a.seed) + 3;
  }
  if (!a.fisheye.empty() && !a.no_fisheye) {
    Result<std::string> text = read_file(a.fisheye);
    if (!text) {
      std::fprintf(stderr, "canyon sim: %s: %s\n", a.fisheye.c_str(), text.error().message.c_str());
      return 1;
    }
    Result<sim::FisheyeSimOptions> f = sim::parse_fisheye_options(*text, a.fisheye);
    if (!f) {
      std::fprintf(stderr, "canyon sim: %s\n", f.error().message.c_str());
      return 2;
    }
    o.fisheye = *f;
    if (a.seed >= 0) o.fisheye.seed = static_cast<std::uint64_t>(a.seed) + 2;
  }
  Result<std::vector<GnssTime>> epochs = sim::read_obs_epoch_times(a.obs);
  if (!epochs) {
    std::fprintf(stderr, "canyon sim: %s\n", epochs.error().message.c_str());
    return 1;
  }
  o.epochs = std::move(*epochs);
  TruthOptions to;
  to.reference_time = o.epochs.front();  // files with a TOW but no week
  Result<Truth> truth = read_truth_file(a.trajectory, to);
  if (!truth) {
    std::fprintf(stderr, "canyon sim: %s: %s\n", a.trajectory.c_str(),
                 truth.error().message.c_str());
    return 1;
  }
  if (truth->is_static) {
    std::fprintf(stderr, "canyon sim: %s is a static point, not a trajectory\n",
                 a.trajectory.c_str());
    return 1;
  }
  for (const TruthEpoch& e : truth->epochs) o.truth.push_back(sim::TruthFix{e.t, e.ecef_m});
  if (!a.tow_ranges.empty()) {
    Result<std::vector<sim::TowRange>> r = sim::parse_tow_ranges(a.tow_ranges);
    if (!r) {
      std::fprintf(stderr, "canyon sim: %s\n", r.error().message.c_str());
      return 2;
    }
    o.tow_ranges = std::move(*r);
  }
  Result<sim::SensorOnlyReport> rep = sim::run_sensor_only(o, a.out);
  if (!rep) {
    std::fprintf(stderr, "canyon sim: %s\n", rep.error().message.c_str());
    return 1;
  }
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  std::fprintf(stderr,
               "canyon sim: sensor-only %s along %s -> %s in %.1f s\n"
               "  scene: %d buildings, origin %.8f %.8f, ground h %.3f m (z = 0)\n"
               "  %d epochs in %d segment(s), %d without a completed revolution before them, "
               "max lag %.1f ms; mean model mask %.1f deg\n"
               "  lidar.pcap: %lld packets (%.1f s); imu.xbus: %lld messages; skymask.csv\n",
               a.scene.c_str(), a.trajectory.c_str(), a.out.c_str(), secs, rep->buildings,
               rep->origin_llh.x() * 180.0 / 3.14159265358979323846,
               rep->origin_llh.y() * 180.0 / 3.14159265358979323846, rep->ground_h_m, rep->epochs,
               rep->segments, rep->epochs_without_scan, rep->max_scan_lag_s * 1e3,
               rep->mean_mask_deg, static_cast<long long>(rep->lidar_packets), rep->lidar_seconds,
               static_cast<long long>(rep->imu_messages));
  if (rep->fisheye_frames >= 0) {
    std::fprintf(stderr, "  fisheye/: %d frames, %.1f ms/frame to render, mean sky %.1f %%\n",
                 rep->fisheye_frames, rep->fisheye_ms_per_frame, 100.0 * rep->fisheye_sky_fraction);
  }
  if (rep->gnss.rover_epochs > 0) {
    const sim::SimReport& g = rep->gnss;
    const std::int64_t signals = g.los + g.multipath + g.nlos;
    std::fprintf(stderr,
                 "  rover.obs: %d epochs, %d ephemerides, signals %lld: LOS %lld, MULTIPATH %lld, "
                 "NLOS %lld; %lld blocked (not tracked); sat_classes.csv, labels.csv\n",
                 g.rover_epochs, g.ephemerides, static_cast<long long>(signals),
                 static_cast<long long>(g.los), static_cast<long long>(g.multipath),
                 static_cast<long long>(g.nlos), static_cast<long long>(g.blocked));
  }
  return 0;
}

int run_sim(const SimArgs& a) {
  if (!a.scene.empty()) return run_sensor_only(a);
  const std::string presets = a.presets_dir.empty() ? sim::default_scenario_dir() : a.presets_dir;
  if (a.list) return list_presets(presets);
  if (a.preset.empty() == a.scenario.empty()) {
    std::fprintf(stderr, "canyon sim: give exactly one of --preset NAME or --scenario FILE\n");
    return 2;
  }
  if (a.out.empty()) {
    std::fprintf(stderr, "canyon sim: --out DIR is required\n");
    return 2;
  }
  const std::string path = a.scenario.empty()
                               ? (std::filesystem::path(presets) / (a.preset + ".yaml")).string()
                               : a.scenario;
  if (!a.preset.empty() && !std::filesystem::exists(path)) {
    std::fprintf(stderr, "canyon sim: no preset '%s' in %s (--list-presets)\n", a.preset.c_str(),
                 presets.c_str());
    return 2;
  }
  std::string shared = a.shared_data;
  if (shared.empty()) {
    const char* env = std::getenv("CANYON_SHARED_DATA");
    shared = env != nullptr && *env != '\0' ? env : sim::default_shared_data_dir();
  }
  const auto t0 = std::chrono::steady_clock::now();
  Result<sim::Scenario> sc = sim::load_scenario(path, shared);
  if (!sc) {
    std::fprintf(stderr, "canyon sim: %s\n", sc.error().message.c_str());
    return 1;
  }
  sim::ScenarioOverrides o;
  o.nav_paths = a.nav;
  o.start_gpst = a.start;
  o.duration_s = a.duration_s;
  o.seed = a.seed;
  o.forward_camera = a.forward_camera && !a.no_forward_camera;
  if (!a.fisheye.empty()) {
    Result<std::string> text = read_file(a.fisheye);
    if (!text) {
      std::fprintf(stderr, "canyon sim: %s: %s\n", a.fisheye.c_str(), text.error().message.c_str());
      return 1;
    }
    o.fisheye_yaml = *text;
  }
  Result<std::string> copy = sim::apply_overrides(o, &*sc);
  if (!copy) {
    std::fprintf(stderr, "canyon sim: %s: %s\n", path.c_str(), copy.error().message.c_str());
    return 1;
  }
  if (!a.receiver.empty()) {
    // The named model's keys on the scenario's receiver; the copy records them.
    NamedReceiver rx;
    if (const int rc = load_receiver(a.receiver, sc->receiver, &rx); rc != 0) return rc;
    sc->receiver = rx.model;
    *copy += "\n# receiver: keys replaced by --receiver " + rx.path + ":\n";
    std::size_t pos = 0;
    while (pos < rx.text.size()) {
      const std::size_t nl = std::min(rx.text.find('\n', pos), rx.text.size());
      *copy += "#   " + rx.text.substr(pos, nl - pos) + "\n";
      pos = nl + 1;
    }
  }
  sim::SimOptions opt;
  opt.lidar = !a.no_lidar;
  opt.imu = !a.no_imu;
  opt.fisheye = !a.no_fisheye;
  opt.camera = !a.no_forward_camera;
  opt.threads = a.threads;
  Result<sim::SimReport> rep = sim::run_simulation(*sc, *copy, a.out, opt);
  if (!rep) {
    std::fprintf(stderr, "canyon sim: %s\n", rep.error().message.c_str());
    return 1;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::int64_t total = rep->los + rep->nlos + rep->multipath;
  std::fprintf(stderr,
               "canyon sim: %s -> %s in %.1f s\n"
               "  drive %.0f m in %.0f s (%.0f s standing), %d rover / %d base epochs, %d "
               "ephemerides\n"
               "  rover signals %lld: LOS %lld, MULTIPATH %lld, NLOS %lld; %lld blocked (not "
               "tracked)\n",
               path.c_str(), a.out.c_str(), secs, rep->path_length_m, rep->drive_time_s,
               rep->stopped_time_s, rep->rover_epochs, rep->base_epochs, rep->ephemerides,
               static_cast<long long>(total), static_cast<long long>(rep->los),
               static_cast<long long>(rep->multipath), static_cast<long long>(rep->nlos),
               static_cast<long long>(rep->blocked));
  if (rep->lidar_packets >= 0) {
    std::fprintf(stderr, "  lidar.pcap: %lld packets\n",
                 static_cast<long long>(rep->lidar_packets));
  }
  if (rep->imu_messages >= 0) {
    std::fprintf(stderr, "  imu.xbus: %lld messages\n", static_cast<long long>(rep->imu_messages));
  }
  if (rep->fisheye_frames >= 0) {
    std::fprintf(stderr, "  fisheye/: %d frames, %.1f ms/frame to render, mean sky %.1f %%\n",
                 rep->fisheye_frames, rep->fisheye_ms_per_frame, 100.0 * rep->fisheye_sky_fraction);
  }
  if (rep->camera_frames >= 0) {
    std::fprintf(stderr,
                 "  camera/: %d frames, %.1f features/frame, %lld tracks on %lld landmarks, "
                 "%.0f ms\n",
                 rep->camera_frames, rep->camera_features_per_frame,
                 static_cast<long long>(rep->camera_tracks),
                 static_cast<long long>(rep->camera_landmarks), rep->camera_ms);
  }
  return 0;
}

}  // namespace

void add_sim_command(CLI::App& app) {
  auto args = std::make_shared<SimArgs>();
  CLI::App* cmd = app.add_subcommand(
      "sim",
      "Urban-canyon physics simulator: RINEX rover/base obs + nav, truth, NLOS labels, HDL-32E "
      "pcap and Xsens stream. The HK presets use the GPL HKSC nav files of shared/data; from a "
      "fresh clone run them on the bundled MIT file: --nav tests/data/nagoya_static/base.nav "
      "--start 2024-06-24T08:10:00. With --scene (sensor-only mode): a real building model and a "
      "real drive: canyon sim --scene MODEL.kml|MODEL.obj [--epsg N] --trajectory TRUTH --obs "
      "ROVER.obs --out DIR [--tow-ranges A-B,...] writes lidar.pcap, imu.xbus, skymask.csv (and "
      "with --gnss --nav NAV... the simulated rover.obs, labels.csv, sat_classes.csv). "
      "Either mode renders a roof sky camera (fisheye/: PNG, true sky mask, sidecars) with "
      "--fisheye CAM.yaml or a scenario's fisheye: section");
  cmd->add_option("--preset", args->preset,
                  "Scenario in the presets folder (canyon1, canyon2, seedb1: seed B's street with "
                  "the m8t; --list-presets)");
  cmd->add_option("--scenario", args->scenario, "Scenario YAML file")->check(CLI::ExistingFile);
  cmd->add_option("--presets-dir", args->presets_dir,
                  "Presets folder (default: config/scenarios of the source tree)");
  cmd->add_option("--shared-data", args->shared_data,
                  "Folder that ${CANYON_SHARED_DATA}/ in scenario paths means (default: "
                  "$CANYON_SHARED_DATA, else the build's shared/data)");
  cmd->add_option("--out", args->out, "Output folder (created)");
  cmd->add_option("--nav", args->nav, "Broadcast nav file(s) replacing the scenario's")
      ->check(CLI::ExistingFile);
  cmd->add_option("--start", args->start,
                  "Start GPST 'YYYY-MM-DDThh:mm:ss' replacing the scenario's (inside the nav's "
                  "validity)");
  cmd->add_option("--duration", args->duration_s, "Duration (s) replacing the scenario's");
  cmd->add_option("--seed", args->seed, "RNG seed replacing the scenario's");
  cmd->add_flag("--no-lidar", args->no_lidar, "Do not write lidar.pcap");
  cmd->add_flag("--no-imu", args->no_imu, "Do not write imu.xbus");
  cmd->add_flag("--no-fisheye", args->no_fisheye,
                "Do not render the sky camera even when the scenario enables it");
  cmd->add_flag("--forward-camera", args->forward_camera,
                "Simulate the forward camera's feature tracks (camera/: features.csv, tracks.csv "
                "truth, mismatches.csv, camera.yaml, poses.csv) with the scenario's camera: keys "
                "(UrbanNav calibration by default)");
  cmd->add_flag("--no-forward-camera", args->no_forward_camera,
                "Do not simulate the forward camera even when the scenario enables it");
  cmd->add_option("--fisheye", args->fisheye,
                  "Render the sky camera (fisheye/: PNG + true sky mask + sidecars) with the keys "
                  "of a scenario's fisheye: section in this YAML file (enabled defaults to true; "
                  "with a scenario it replaces that section, and the run's scenario.yaml says so)")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--list-presets", args->list, "List the presets and exit");
  cmd->add_option("--scene", args->scene,
                  "Sensor-only mode: building model (.kml Google Earth extruded footprints, "
                  ".obj LOD1 mesh; .gz ok). Writes lidar.pcap, imu.xbus and skymask.csv along "
                  "--trajectory, aligned with the epochs of --obs; the GNSS outputs with --gnss")
      ->check(CLI::ExistingFile);
  cmd->add_option("--epsg", args->epsg,
                  "OBJ projected CRS: 6669-6687 (JGD2011 Japan Plane Rectangular I-XIX), "
                  "326NN/327NN (WGS 84 UTM)");
  cmd->add_option("--geoid-offset", args->geoid_offset_m,
                  "OBJ: geoid undulation N (m) added to its orthometric heights (default 36.7, "
                  "GSIGEO2011 at the PLATEAU Tokyo sample)");
  cmd->add_option("--trajectory", args->trajectory,
                  "Ground truth the vehicle follows (any format canyon eval reads)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--obs", args->obs, "The real rover RINEX obs whose epochs the sensors serve")
      ->check(CLI::ExistingFile);
  cmd->add_option("--tow-ranges", args->tow_ranges,
                  "Only these GPS-seconds-of-week ranges, e.g. 46701-46848,47041-47185");
  cmd->add_option("--antenna-height", args->antenna_height_m,
                  "Antenna phase centre above the road (m, default 1.9)");
  cmd->add_option("--lead-in", args->lead_in_s,
                  "Sensor time simulated before each range's first epoch (s, default 3)");
  cmd->add_option("--pitch-smoothing", args->pitch_smoothing_m,
                  "Sensor-only mode: the vehicle's pitch follows the truth's road grade, fitted "
                  "over this sigma of distance (m, default 5; 0: a level vehicle)");
  cmd->add_flag("--level-road", args->level_road,
                "Sensor-only mode: the road is a level plane at the truth's current road height "
                "(moving with the vehicle) instead of a static ground through the truth's heights");
  cmd->add_flag("--gnss", args->gnss,
                "Sensor-only mode: simulate the GNSS receiver too (the presets' receiver and "
                "propagation on the model, at the epochs of --obs, on the ephemerides of --nav): "
                "rover.obs, nav.rnx, truth.csv, labels.csv, sat_classes.csv, rover_clock.csv");
  cmd->add_option("--receiver", args->receiver,
                  "--scene --gnss: the receiver model: a name in config/receivers (m8t) or a "
                  "YAML file (the keys of a scenario's receiver: section; absent keys keep the "
                  "presets' defaults)");
  cmd->add_option("--threads", args->threads,
                  "LiDAR ray-casting (--scene) and sky-camera render threads (default 1)");
  cmd->callback([args] {
    const int rc = run_sim(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
