// `canyon solve`: reads RINEX obs/nav or a UBX log, runs the chosen estimator stage epoch by epoch,
// writes the solution as RTKLIB .pos (plus optional NMEA and a per-satellite CSV log).
#include "tools/canyon/solve_cmd.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "config/canyond_config.h"
#include "core/common/param_spec.h"
#include "core/fusion/rtk_ig_stage.h"
#include "core/fusion/rtk_lio.h"
#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "core/gnss/spp.h"
#include "core/integrity/protection_level.h"
#include "core/vision/cv/sky_segmenter_factory.h"
#include "core/vision/feature_frame.h"
#include "daemon/canyond_app.h"
#include "daemon/runtime/output.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/geoid_gtx.h"
#include "drivers/io/rinex_files.h"
#include "drivers/nmea/nmea_writer.h"
#include "tools/lib/forward_camera_input.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/obs_input.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/progress.h"
#include "tools/lib/sat_log.h"

namespace canyon {
namespace {

struct SolveArgs {
  std::string obs_path;
  std::string ubx_path;          // instead of --obs: observations and navigation from a u-blox log
  bool nav_as_received = false;  // --ubx: the log's navigation epoch by epoch, as canyond has it
  std::vector<std::string> nav_paths;
  std::string systems = "GRECJ";
  std::string mode = "wls";
  std::string out_path;
  std::string nmea_path;
  // --nmea's geoid grid (GGA altitude above mean sea level); "" = none (ellipsoidal height,
  // separation 0).
  std::string geoid_path = "/usr/share/proj/egm96_15.gtx";
  std::string sat_log_path;
  double elev_mask_deg = 10.0;
  std::string robust = "cauchy";
  bool fde = true;
  std::string weighting = "cn0";
  bool quiet = false;
  // --mode rtk (see run_rtk).
  std::string base_path;
  std::string base_pos;  // "lat,lon,h" (deg, deg, m); empty = the base header's approx position
  int frequencies = 2;
  double ratio_threshold = 3.0;
  bool fix_and_hold = false;
  bool partial_ar = true;
  bool code_variance_factor = true;
  double code_sigma_m = 1.0;  // zenith code sigma of the RTK model (canyond's default: mass-market)
  std::vector<std::string> exclude_sats;
  // RTK-NE source: "", "labels:FILE" (oracle) or "lidar"; in the LiDAR-aided modes the
  // classifying sensor: "" (= lidar), "lidar", "camera", "fused".
  std::string nlos;
  std::string sky_masks_dir;   // --nlos camera|fused: masks.csv + mask PNGs (the sim's fisheye/)
  std::string sky_images_dir;  // ... or images.csv + images, segmented by `segmenter`
  std::string segmenter = "unet";
  std::string skyseg_model = "config/models/skyseg_unet.onnx";
  std::string fisheye_path;  // the sky camera's model and mount (else DIR/../scenario.yaml)
  double max_mask_age_s = 0.6;
  bool elev_mask_given = false;
  // Seed A (LiDAR-aided modes, tools/lib/lidar_aiding.h).
  std::string lidar_path;
  std::string imu_path;
  bool lio = false;
  bool lio_map = false;
  // --mode rtk-lio (seed A embodiment 1, core/fusion/rtk_lio.h).
  bool no_landmarks = false;
  std::string float_feedback = "float-snapshot-cov";
  // Whose map classifies NLOS: the LIO's (seed A claim 1) or the AHRS + ICP sliding window's
  // (RTK-NE's; canyond's rtk-lio rung).
  std::string rtk_lio_classes = "lio";
  double float_feedback_cov_scale = 30.0;
  // --mode rtk-ig: the window's robust code / Doppler (WindowOptions) and the WLS's FDE; when
  // given they override the --config file's rtk_ig section (empty / negative: not given).
  std::string rtk_ig_robust;
  double rtk_ig_gate_false_alarm = -1.0;
  bool rtk_ig_no_wls_fde = false;
  // --mode rtk-ig: the forward camera's folder (features.csv + camera.yaml, the sim's camera/).
  std::string camera_dir;
  double camera_max_offset_s = fusion::RtkIgOptions{}.camera_max_offset_s;
  bool camera_low_lying = false;
  bool rtk_ig_gate_false_alarm_given = false;
  std::string rtk_ig_log_path;  // per-epoch AR report (CSV)
  bool odometry = false;
  double odometry_sigma_fraction = fusion::RtkLioOptions{}.odometry_sigma_fraction;
  double odometry_vertical_sigma_fraction =
      fusion::RtkLioOptions{}.odometry_vertical_sigma_fraction;
  double odometry_floor_sigma_m = fusion::RtkLioOptions{}.odometry_floor_sigma_m;
  std::string config_path;
  // --mode auto: canyond's configuration (its estimator section builds the ladder).
  std::string canyond_config_path;
  std::string json_path;
  // Integrity (core/integrity): alert limits and risk; NaN = the default (auto: the config's).
  double hal_m = NAN;
  double val_m = NAN;
  double integrity_risk = NAN;
  // The integrity monitor's nominal error model: "" = the default (auto: the config's), else
  // "default", "none" or a CSV (config/canyond_config.h: resolve_overbound_table()).
  std::string overbound_table;
  bool inflate_covariance = false;              // on by default already; kept for scripts
  bool no_inflate_covariance = false;           // publish the stage's own covariance
  std::vector<std::string> integrity_settings;  // "KEY=VALUE" of integrity_params()
};

// The integrity options of `base` with the command line's overrides; false with a message when
// out of range.
bool integrity_options(const SolveArgs& args, IntegrityOptions base, IntegrityOptions* out) {
  if (std::isfinite(args.hal_m)) base.horizontal_alert_limit_m = args.hal_m;
  if (std::isfinite(args.val_m)) base.vertical_alert_limit_m = args.val_m;
  if (std::isfinite(args.integrity_risk)) base.integrity_risk = args.integrity_risk;
  for (const std::string& kv : args.integrity_settings) {
    const std::size_t eq = kv.find('=');
    const std::string key = kv.substr(0, std::min(eq, kv.size()));
    const ParamSpec<IntegrityOptions>* spec = find_param(integrity_params(), key);
    const char* text = eq == std::string::npos ? "" : kv.c_str() + eq + 1;
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    if (spec == nullptr || *text == '\0' || *end != '\0') {
      std::fprintf(stderr,
                   "canyon solve: --integrity-param '%s': expected KEY=NUMBER with KEY one of the "
                   "integrity: keys (e.g. p_unknown=1e-5)\n",
                   kv.c_str());
      return false;
    }
    base.*(spec->member) = value;  // the range is checked with the rest below
  }
  std::string error;
  if (args.inflate_covariance) base.inflate_covariance = true;
  if (args.no_inflate_covariance) base.inflate_covariance = false;
  if (!args.overbound_table.empty() &&
      !resolve_overbound_table(args.overbound_table, &base.nominal, &error)) {
    std::fprintf(stderr, "canyon solve: --overbound-table %s: %s\n", args.overbound_table.c_str(),
                 error.c_str());
    return false;
  }
  if (!base.is_valid(&error)) {
    std::fprintf(stderr, "canyon solve: integrity: %s\n", error.c_str());
    return false;
  }
  *out = base;
  return true;
}

// The .pos layout of canyon solve: RTKLIB's columns, then hpl(m) vpl(m) integrity.
PosWriteOptions solve_pos_options() {
  PosWriteOptions o;
  o.integrity_columns = true;
  return o;
}

// Applies the --systems letters to the options; false with a message on an unknown letter.
bool apply_systems(const std::string& systems, SppOptions* o, std::string* error) {
  o->use_gps = o->use_glonass = o->use_galileo = o->use_beidou = o->use_qzss = false;
  for (char c : systems) {
    switch (c) {
      case 'G':
        o->use_gps = true;
        break;
      case 'R':
        o->use_glonass = true;
        break;
      case 'E':
        o->use_galileo = true;
        break;
      case 'C':
        o->use_beidou = true;
        break;
      case 'J':
        o->use_qzss = true;
        break;
      default:
        *error = std::string("--systems: '") + c + "' is not one of G R E C J";
        return false;
    }
  }
  if (systems.empty()) {
    *error = "--systems: empty (use letters from GRECJ)";
    return false;
  }
  return true;
}

int run_rtk(const SolveArgs& args);
bool is_rtk_mode(const std::string& mode) {
  return mode == "rtk" || mode == "rtk-lio" || mode == "rtk-ig";
}
int run_auto(const SolveArgs& args);

// A RINEX observation file's text: mapped read-only when it is a plain file (no copy into a
// zeroed buffer, and the pages come in one populate call instead of a fault per 4 KiB), else
// read and inflated by read_file (gzip, pipes).
class ObsText {
 public:
  ObsText() = default;
  ObsText(const ObsText&) = delete;
  ObsText& operator=(const ObsText&) = delete;
  ~ObsText() {
    if (map_ != nullptr) ::munmap(map_, size_);
  }

  bool open(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    struct stat st {};
    if (fd >= 0 && ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size >= 2) {
      void* m = ::mmap(nullptr, static_cast<std::size_t>(st.st_size), PROT_READ,
                       MAP_PRIVATE | MAP_POPULATE, fd, 0);
      if (m != MAP_FAILED) {
        const auto* b = static_cast<const unsigned char*>(m);
        if (b[0] == 0x1f && b[1] == 0x8b) {
          ::munmap(m, static_cast<std::size_t>(st.st_size));  // gzip: read_file inflates it
        } else {
          map_ = m;
          size_ = static_cast<std::size_t>(st.st_size);
        }
      }
    }
    if (fd >= 0) ::close(fd);
    if (map_ != nullptr) return true;
    auto file = read_file_recovering(path);
    if (!file) {
      std::fprintf(stderr, "canyon solve: %s\n", file.error().message.c_str());
      return false;
    }
    text_ = std::move(file->bytes);
    damage_ = file->damage;
    return true;
  }
  // A damaged .gz: where it stopped (text() then holds what inflated before).
  const std::optional<GzipDamage>& damage() const { return damage_; }
  // Keeps the first `n` bytes of an inflated text only.
  void truncate(std::size_t n) {
    if (map_ == nullptr && n < text_.size()) text_.resize(n);
  }
  std::string_view view() const {
    return map_ != nullptr ? std::string_view{static_cast<const char*>(map_), size_}
                           : std::string_view{text_};
  }

 private:
  void* map_ = nullptr;
  std::size_t size_ = 0;
  std::string text_;
  std::optional<GzipDamage> damage_;
};

// Exit status of a solve that used a damaged .gz input up to the damage (1: no solve at all).
constexpr int kExitDamagedInput = 3;

// The error line for a damaged input; `what` says what was done with the rest.
void print_damage(const std::string& path, const GzipDamage& damage, const char* what) {
  std::fprintf(stderr, "canyon solve: error: %s; %s\n", describe(path, damage).c_str(), what);
}

// A RINEX observation file read epoch by epoch (only the epochs in use are held): the WLS
// modes' --obs and the RTK rover and base.
struct ObsStream {
  ObsText text;
  std::optional<RinexObsReader> reader;
  std::string path;

  bool open(const std::string& file_path) {
    path = file_path;
    if (!text.open(path)) return false;
    auto r = RinexObsReader::open(text.view(), path);
    if (!r) {
      std::fprintf(stderr, "canyon solve: %s\n", r.error().message.c_str());
      if (text.damage()) print_damage(path, *text.damage(), "not even the header is readable");
      return false;
    }
    reader.emplace(std::move(r).value());
    if (text.damage()) {
      // The text ends where inflating stopped, inside or just after an epoch whose remaining
      // satellites may be lost: keep the epochs before the last one the reader can see.
      const std::size_t cut = *rinex_prefix_before_damage(text.view(), path);
      text.truncate(cut);
      print_damage(path, *text.damage(),
                   ("solving the epochs before it (first " + std::to_string(cut) +
                    " bytes of text; the epoch cut by the damage is dropped)")
                       .c_str());
      reader.emplace(std::move(RinexObsReader::open(text.view(), path)).value());
    }
    return true;
  }
  // The next epoch into *epoch; false at the end, or after printing a syntax error (*failed).
  bool next(ObsEpoch* epoch, bool* failed) {
    auto more = reader->next(epoch);
    if (!more) {
      std::fprintf(stderr, "canyon solve: %s\n", more.error().message.c_str());
      *failed = true;
      return false;
    }
    return *more;
  }
  void print_warnings() const {
    for (const auto& w : reader->warnings())
      std::fprintf(stderr, "canyon solve: warning: %s\n", w.c_str());
    // The damage the reader counted by kind (its epochs were dropped, not solved).
    const std::string damage = reader->damage().summary();
    if (!damage.empty()) {
      std::fprintf(stderr, "canyon solve: warning: %s: %s\n", path.c_str(), damage.c_str());
    }
  }
};

// What the single-receiver modes solve: the epochs, the navigation data and a first position.
// RINEX is streamed (only the epoch being solved is kept: a drive's worth of parsed epochs is
// megabytes of memory to fault in for nothing); a UBX log comes decoded as a whole.
struct SolveInput {
  std::string path;                  // the observation input, for the .pos header
  std::vector<ObsEpoch> epochs;      // UBX
  std::size_t next = 0;              // next of `epochs`
  std::unique_ptr<ObsStream> rinex;  // RINEX
  std::optional<GzipDamage> damage;  // a damaged .gz observation input, used up to the damage
  NavData nav;
  // --nav-as-received: the UBX log's navigation in stream order, applied epoch by epoch.
  std::vector<UbxNavArrival> nav_arrivals;
  std::size_t next_arrival = 0;
  Eigen::Vector3d approx_pos_m = Eigen::Vector3d::Zero();  // zero when unknown

  // Progress units: epochs (UBX) or bytes of RINEX text.
  std::size_t progress_total() const { return rinex ? rinex->text.view().size() : epochs.size(); }
  std::size_t progress_done() const { return rinex ? rinex->reader->bytes_read() : next; }
};

// The next epoch (from the log, or parsed by the reader into `scratch`); false at the end.
Result<bool> next_epoch(SolveInput* in, ObsEpoch* scratch, const ObsEpoch** out) {
  if (!in->rinex) {
    if (in->next >= in->epochs.size()) return false;
    *out = &in->epochs[in->next++];
    return true;
  }
  Result<bool> more = in->rinex->reader->next(scratch);
  if (more.ok() && *more) *out = scratch;
  return more;
}

// --obs RINEX with --nav files, or --ubx: RXM-RAWX observations with the log's own RXM-SFRBX
// ephemerides, unless --nav files are given, which then replace them (the same navigation for a
// UBX and a RINEX solve, or broadcast files for a log that starts cold). False after printing
// the error.
bool read_solve_input(const SolveArgs& args, SolveInput* in) {
  if (args.obs_path.empty() == args.ubx_path.empty()) {
    std::fprintf(stderr, "canyon solve: give exactly one of --obs RINEX or --ubx LOG\n");
    return false;
  }
  if (!args.ubx_path.empty()) {
    in->path = args.ubx_path;
    auto log = load_obs_input(args.ubx_path);
    if (!log) {
      std::fprintf(stderr, "canyon solve: %s\n", log.error().message.c_str());
      return false;
    }
    if (log->format != ObsInputFormat::kUbx) {
      std::fprintf(stderr, "canyon solve: --ubx %s: this is a %s input, not a UBX log\n",
                   args.ubx_path.c_str(), to_string(log->format));
      return false;
    }
    for (const auto& w : log->warnings)
      std::fprintf(stderr, "canyon solve: warning: %s\n", w.c_str());
    if (log->input_damage) {
      in->damage = log->input_damage;
      print_damage(
          args.ubx_path, *log->input_damage,
          ("solving the " + std::to_string(log->epochs.size()) + " epochs decoded before it")
              .c_str());
    }
    in->epochs = std::move(log->epochs);
    if (args.nav_paths.empty()) {
      if (log->nav.kepler.empty() && log->nav.glonass.empty()) {
        std::fprintf(stderr,
                     "canyon solve: %s carries no ephemeris (no decodable RXM-SFRBX): give "
                     "--nav files\n",
                     args.ubx_path.c_str());
        return false;
      }
      in->nav = std::move(log->nav);
      if (args.nav_as_received) in->nav_arrivals = std::move(log->nav_arrivals);
      return true;
    }
  } else {
    in->path = args.obs_path;
    if (args.nav_paths.empty()) {
      std::fprintf(stderr, "canyon solve: --obs needs --nav files\n");
      return false;
    }
  }
  auto nav = load_nav_files(args.nav_paths);
  if (!nav) {
    std::fprintf(stderr, "canyon solve: %s\n", nav.error().message.c_str());
    return false;
  }
  in->nav = std::move(nav).value();
  if (!args.ubx_path.empty()) return true;

  in->rinex = std::make_unique<ObsStream>();
  if (!in->rinex->open(args.obs_path)) return false;
  in->damage = in->rinex->text.damage();
  in->approx_pos_m = in->rinex->reader->header().approx_pos_m;
  return true;
}

// The output files of a solve (--out, and --nmea / --sat-log when given), opened before any
// work so that a bad path fails at once.
struct SolveOutputs {
  std::ofstream pos;
  std::ofstream nmea;
  std::ofstream sat;
  // --geoid, loaded when --nmea is given.
  GeoidModel geoid;
  geo::GeoidGrid geoid_grid;
  bool has_geoid = false;

  const geo::GeoidGrid* geoid_or_null() const { return has_geoid ? &geoid_grid : nullptr; }
  NmeaOptions nmea_options() const {
    NmeaOptions o;
    o.geoid = geoid_or_null();
    return o;
  }
};

bool open_outputs(const SolveArgs& args, SolveOutputs* out) {
  const std::pair<const std::string*, std::ofstream*> files[] = {
      {&args.out_path, &out->pos}, {&args.nmea_path, &out->nmea}, {&args.sat_log_path, &out->sat}};
  for (const auto& [path, stream] : files) {
    if (path->empty() && stream != &out->pos) continue;
    stream->open(*path, std::ios::binary);
    if (!*stream) {
      std::fprintf(stderr, "canyon solve: cannot write %s\n", path->c_str());
      return false;
    }
  }
  if (!args.nmea_path.empty()) {
    if (args.geoid_path.empty()) {
      std::fprintf(stderr,
                   "canyon solve: --geoid \"\": no geoid model, the NMEA altitude is the "
                   "ellipsoidal height with a separation of 0\n");
    } else {
      auto geoid = load_gtx_geoid(args.geoid_path);
      if (!geoid) {
        std::fprintf(stderr,
                     "canyon solve: --geoid: %s (install proj-data, or --geoid \"\" for "
                     "ellipsoidal heights)\n",
                     geoid.error().message.c_str());
        return false;
      }
      out->geoid = std::move(geoid).value();
      out->geoid_grid = out->geoid.grid();
      out->has_geoid = true;
    }
  }
  return true;
}

int run_solve(const SolveArgs& args) {
  if (!args.camera_dir.empty() && args.mode != "rtk-ig") {
    std::fprintf(stderr, "canyon solve: --camera is for --mode rtk-ig (not %s)\n",
                 args.mode.c_str());
    return 2;
  }
  if (args.mode == "auto") return run_auto(args);
  if (is_rtk_mode(args.mode)) {
    if (!args.ubx_path.empty()) {
      std::fprintf(stderr, "canyon solve: --mode %s reads RINEX (--obs and --base), not --ubx\n",
                   args.mode.c_str());
      return 2;
    }
    if (args.obs_path.empty()) {
      std::fprintf(stderr, "canyon solve: --mode %s needs --obs ROVER\n", args.mode.c_str());
      return 2;
    }
    return run_rtk(args);
  }
  SppOptions options;
  std::string error;
  if (!apply_systems(args.systems, &options, &error)) {
    std::fprintf(stderr, "canyon solve: %s\n", error.c_str());
    return 2;
  }
  options.elevation_mask_rad = args.elev_mask_deg * M_PI / 180.0;
  options.fde = args.fde;
  if (args.robust == "none") {
    options.robust_loss = RobustLoss::kNone;
  } else if (args.robust == "huber") {
    options.robust_loss = RobustLoss::kHuber;
    options.robust_threshold = 1.345;
  } else {
    options.robust_loss = RobustLoss::kCauchy;
  }
  options.weighting.model =
      args.weighting == "elevation" ? WeightingModel::kElevation : WeightingModel::kCn0Elevation;
  if (!options.is_valid(&error)) {
    std::fprintf(stderr, "canyon solve: invalid options: %s\n", error.c_str());
    return 2;
  }

  SolveInput input;
  if (!read_solve_input(args, &input)) return 1;
  if (args.nav_as_received && (args.ubx_path.empty() || !args.nav_paths.empty())) {
    std::fprintf(stderr, "canyon solve: --nav-as-received needs --ubx and no --nav files\n");
    return 2;
  }
  // --nav-as-received starts with nothing (NavData's ionosphere sets invalid, leap seconds
  // unknown) and takes each piece of the log's navigation when its receiver had it.
  NavData whole_log_nav;
  if (args.nav_as_received) {
    whole_log_nav = std::move(input.nav);
    input.nav = NavData{};
  }
  EphemerisStore ephemerides(std::move(input.nav));
  if (!args.nav_as_received &&
      choose_broadcast_iono(ephemerides.nav()).source == IonoSource::kDefault) {
    // Said even with --quiet: metres of ionospheric error a broadcast set would remove.
    std::fprintf(stderr,
                 "canyon solve: warning: the navigation data carry no GPS or QZSS ionosphere "
                 "coefficients; RTKLIB's default Klobuchar set is applied\n");
  }

  std::unique_ptr<EstimatorStage> stage;
  std::unique_ptr<SeedaSolver> seeda;
  if (const auto nlos_mode = nlos_mode_from_string(args.mode);
      nlos_mode && (*nlos_mode != NlosMode::kWls || !args.lidar_path.empty())) {
    SeedaSolverInputs in{*nlos_mode,      options,       args.config_path,
                         args.lidar_path, args.imu_path, input.approx_pos_m,
                         args.lio,        args.lio_map};
    if (!args.nlos.empty()) {
      const auto sensor = nlos_sensor_mode_from_string(args.nlos);
      if (!sensor) {
        std::fprintf(stderr, "canyon solve: --nlos '%s': --mode %s takes lidar, camera or fused\n",
                     args.nlos.c_str(), args.mode.c_str());
        return 2;
      }
      in.sensor = *sensor;
    }
    in.sky_masks_dir = args.sky_masks_dir;
    in.sky_images_dir = args.sky_images_dir;
    if (!args.sky_images_dir.empty()) {
      in.make_segmenter = [method = args.segmenter, model = args.skyseg_model](int w, int h) {
        return vision::make_sky_segmenter(method, model, w, h);
      };
    }
    in.fisheye_path = args.fisheye_path;
    in.max_mask_age_s = args.max_mask_age_s;
    auto s = SeedaSolver::create(in);
    if (!s) {
      std::fprintf(stderr, "canyon solve: %s\n", s.error().message.c_str());
      return 2;
    }
    seeda = std::move(*s);
  } else if (args.mode == "wls") {
    auto wls = std::make_unique<WlsStage>(options);
    if (input.approx_pos_m.norm() > 6.0e6) wls->set_initial_position(input.approx_pos_m);
    stage = std::move(wls);
  } else {
    std::fprintf(stderr, "canyon solve: --mode %s is not available (modes: wls, rtk)\n",
                 args.mode.c_str());
    return 2;
  }

  IntegrityOptions integrity;
  if (!integrity_options(args, default_integrity_options(), &integrity)) return 2;
  IntegrityMonitor monitor(integrity);
  IntegrityInfo integrity_info;
  // WLS and CR-WLS publish their own snapshot fix; with --lio the LIO's position.
  const bool snapshot = !args.lio;
  SolveOutputs out;
  if (!open_outputs(args, &out)) return 1;
  std::ofstream& pos_out = out.pos;
  std::ofstream& nmea_out = out.nmea;
  std::ofstream& sat_out = out.sat;
  if (sat_out.is_open()) {
    sat_out << (seeda ? sat_log_header(seeda->sat_log_columns()) : sat_log_header());
  }

  // The .pos header names the observation span, known after the last epoch: the records wait in
  // memory (tens of bytes per epoch) and follow the header at the end.
  const PosWriteOptions pos_options = solve_pos_options();
  std::string pos_records;
  ProgressBar progress("solve", input.progress_total());
  PositionSolution sol;
  std::size_t n_epochs = 0;
  std::size_t n_ok = 0;
  std::size_t n_fail = 0;
  std::array<std::size_t, 8> fail_by_status{};
  GnssTime first_t, last_t;
  ObsEpoch scratch;
  for (;;) {
    const ObsEpoch* epoch = nullptr;
    const Result<bool> more = next_epoch(&input, &scratch, &epoch);
    if (!more) {
      std::fprintf(stderr, "canyon solve: %s\n", more.error().message.c_str());
      return 1;
    }
    if (!*more) break;
    // The navigation a receiver's stream had when it output this epoch: what arrived before the
    // next epoch (as canyond's estimator consumes it).
    for (NavData update; input.next_arrival < input.nav_arrivals.size() &&
                         input.nav_arrivals[input.next_arrival].epochs <= n_epochs + 1;
         ++input.next_arrival) {
      const UbxNavArrival& a = input.nav_arrivals[input.next_arrival];
      if (a.kind == UbxNavArrival::Kind::kIono) {
        ephemerides.update_iono(a.gps_iono, a.bds_iono, a.qzss_iono);
        continue;
      }
      update.kepler.clear();
      update.glonass.clear();
      if (a.kind == UbxNavArrival::Kind::kKepler) {
        update.kepler.push_back(whole_log_nav.kepler[a.index]);
      } else {
        update.glonass.push_back(whole_log_nav.glonass[a.index]);
      }
      ephemerides.add(update);
    }
    if (n_epochs++ == 0) first_t = epoch->t;
    last_t = epoch->t;
    EpochContext ctx;
    ctx.rover = epoch;
    ctx.ephemerides = &ephemerides;
    if (seeda) {
      if (auto r = seeda->process(ctx, &sol); !r) {
        std::fprintf(stderr, "canyon solve: %s\n", r.error().message.c_str());
        return 1;
      }
    } else {
      stage->process(ctx, &sol);
    }
    monitor.compute(sol, snapshot, seeda ? seeda->snapshot_fix() : stage->snapshot_fix(),
                    &integrity_info);
    monitor.inflate_covariance(&sol);
    if (sol.status == SolutionStatus::kOk) {
      ++n_ok;
      pos_records +=
          format_pos_line(sol, PosQuality::kSingle, pos_options, PosRtkColumns{}, integrity_info);
      if (nmea_out.is_open()) nmea_out << format_nmea_epoch(sol, out.nmea_options());
    } else {
      ++n_fail;
      ++fail_by_status[static_cast<std::size_t>(sol.status)];
    }
    if (sat_out.is_open()) {
      sat_out << (seeda ? format_sat_log_rows(epoch->t, sol, seeda->sat_log_columns())
                        : format_sat_log_rows(epoch->t, sol));
    }
    progress.update(input.progress_done());
  }
  progress.finish();
  if (input.rinex) input.rinex->print_warnings();
  PosHeader header;
  header.inp_files.push_back(input.path);
  for (const auto& n : args.nav_paths) header.inp_files.push_back(n);
  if (n_epochs > 0) {
    header.obs_start = first_t;
    header.obs_end = last_t;
  }
  PosProcessingInfo info;
  info.elev_mask_deg = args.elev_mask_deg;
  for (char c : args.systems) {
    if (auto sys = constellation_from_letter(c)) info.navi_sys.push_back(*sys);
  }
  header.options = info;
  pos_out << format_pos_header(header, pos_options) << pos_records;
  if (seeda && !args.quiet) std::fputs(seeda->summary().c_str(), stderr);
  if (!args.quiet) {
    std::fprintf(stderr, "canyon solve: %zu epochs, %zu solved (%.1f %%)", n_epochs, n_ok,
                 n_epochs == 0 ? 0.0 : 100.0 * static_cast<double>(n_ok) / n_epochs);
    for (std::size_t s = 1; s < fail_by_status.size(); ++s) {
      if (fail_by_status[s] == 0) continue;
      std::fprintf(stderr, ", %zu %s", fail_by_status[s],
                   std::string(to_string(static_cast<SolutionStatus>(s))).c_str());
    }
    std::fprintf(stderr, "\n");
  }
  if (input.damage) {
    std::fprintf(stderr, "canyon solve: solved up to the damaged input only (exit status 3)\n");
    return kExitDamagedInput;
  }
  return 0;
}

// ---- --mode rtk ------------------------------------------------------------------------------
// Rover + base RINEX through the RTK stage (core/gnss/rtk): each rover epoch is paired with the
// base epoch nearest in time (within the stage's max_base_age_s), Q = 1 fixed / 2 float / 5
// single in the .pos, with the age and AR ratio columns.

// RTK-NE oracle: the simulator's labels.csv (week,tow,sat,class,excess_m), reduced to the
// (epoch, satellite) pairs labelled NLOS, sorted by time. It is the truth of the simulation, so a
// solution that uses it is an upper bound of what a classifier can give, never a result.
struct NlosLabel {
  std::int64_t t_ns = 0;
  int sat_index = 0;
  bool operator<(const NlosLabel& o) const {
    return t_ns != o.t_ns ? t_ns < o.t_ns : sat_index < o.sat_index;
  }
};

bool load_nlos_labels(const std::string& path, std::vector<NlosLabel>* out, std::string* error) {
  auto text = read_file(path);
  if (!text) {
    *error = text.error().message;
    return false;
  }
  std::size_t pos = 0, line_no = 0;
  const std::string& t = *text;
  while (pos < t.size()) {
    std::size_t end = t.find('\n', pos);
    if (end == std::string::npos) end = t.size();
    const std::string line = t.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (line.empty() || line.rfind("week", 0) == 0) continue;
    int week = 0;
    double tow = 0.0;
    char sat[8] = {}, cls[16] = {};
    if (std::sscanf(line.c_str(), "%d,%lf,%7[^,],%15[^,]", &week, &tow, sat, cls) != 4) {
      *error = path + ":" + std::to_string(line_no) + ": expected week,tow,sat,class,excess_m";
      return false;
    }
    if (std::string_view(cls) != "NLOS") continue;
    const auto id = SatId::parse(sat);
    if (!id) {
      *error = path + ":" + std::to_string(line_no) + ": '" + sat + "' is not a satellite";
      return false;
    }
    out->push_back({GnssTime::from_week_tow(week, tow).ns, id->index()});
  }
  std::sort(out->begin(), out->end());
  return true;
}

bool parse_base_pos(const std::string& text, Eigen::Vector3d* ecef_m, std::string* error) {
  double lat = 0.0, lon = 0.0, h = 0.0;
  char extra = 0;
  if (std::sscanf(text.c_str(), "%lf,%lf,%lf%c", &lat, &lon, &h, &extra) != 3 ||
      std::fabs(lat) > 90.0 || std::fabs(lon) > 360.0) {
    *error = "--base-pos: expected lat,lon,h in degrees and metres, got '" + text + "'";
    return false;
  }
  *ecef_m = geo::llh_to_ecef(Eigen::Vector3d(lat * M_PI / 180.0, lon * M_PI / 180.0, h));
  return true;
}

// The median of the finite values (NaN when there is none).
double nan_median(std::vector<double> v) {
  std::erase_if(v, [](double x) { return !std::isfinite(x); });
  if (v.empty()) return std::nan("");
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

int run_rtk(const SolveArgs& args) {
  if (args.base_path.empty()) {
    std::fprintf(stderr, "canyon solve: --mode rtk needs --base FILE\n");
    return 2;
  }
  rtk::RtkOptions options;
  std::string error;
  options.use_gps = options.use_galileo = options.use_beidou = options.use_qzss = false;
  for (char c : args.systems) {
    switch (c) {
      case 'G':
        options.use_gps = true;
        break;
      case 'E':
        options.use_galileo = true;
        break;
      case 'C':
        options.use_beidou = true;
        break;
      case 'J':
        options.use_qzss = true;
        break;
      case 'R':
        break;  // GLONASS: code-only in the seeding WLS (see rtk/double_difference.h)
      default:
        std::fprintf(stderr, "canyon solve: --systems: '%c' is not one of G R E C J\n", c);
        return 2;
    }
  }
  if (!apply_systems(args.systems, &options.spp, &error)) {
    std::fprintf(stderr, "canyon solve: %s\n", error.c_str());
    return 2;
  }
  // RTK's default mask is 15 deg (RTKLIB's); an explicit --elev-mask applies to both stages.
  if (args.elev_mask_given) {
    options.elevation_mask_rad = args.elev_mask_deg * M_PI / 180.0;
    options.ar_elevation_mask_rad = options.elevation_mask_rad;
  }
  options.frequencies = args.frequencies;
  options.ratio_threshold = args.ratio_threshold;
  options.fix_and_hold = args.fix_and_hold;
  options.partial_ar = args.partial_ar;
  options.ar_code_variance_factor = args.code_variance_factor;
  options.code_weighting.cn0_zenith_sigma_m = args.code_sigma_m;
  options.spp.weighting.model =
      args.weighting == "elevation" ? WeightingModel::kElevation : WeightingModel::kCn0Elevation;
  for (const std::string& s : args.exclude_sats) {
    const auto id = SatId::parse(s);
    if (!id) {
      std::fprintf(stderr, "canyon solve: --exclude-sats: '%s' is not a satellite (G05)\n",
                   s.c_str());
      return 2;
    }
    options.excluded_sats.push_back(*id);
  }
  if (!options.is_valid(&error)) {
    std::fprintf(stderr, "canyon solve: invalid options: %s\n", error.c_str());
    return 2;
  }

  auto nav = load_nav_files(args.nav_paths);
  if (!nav) {
    std::fprintf(stderr, "canyon solve: %s\n", nav.error().message.c_str());
    return 1;
  }
  const EphemerisStore ephemerides(std::move(nav).value());
  // Both files are streamed: the rover epoch being solved and the two base epochs around it.
  ObsStream rover_in, base_in;
  if (!rover_in.open(args.obs_path) || !base_in.open(args.base_path)) return 1;
  const RinexObsHeader& rover_header = rover_in.reader->header();
  const RinexObsHeader& base_header = base_in.reader->header();
  Eigen::Vector3d base_pos = base_header.approx_pos_m;
  if (!args.base_pos.empty() && !parse_base_pos(args.base_pos, &base_pos, &error)) {
    std::fprintf(stderr, "canyon solve: %s\n", error.c_str());
    return 2;
  }
  if (base_pos.norm() < 6.0e6) {
    std::fprintf(stderr,
                 "canyon solve: the base file has no APPROX POSITION XYZ; give --base-pos\n");
    return 2;
  }

  // RTK-NE: per-epoch NLOS classes as SppAiding weights (scale < 1 leaves the RTK sets).
  std::vector<NlosLabel> labels;
  std::unique_ptr<SeedaSolver> seeda;
  // RTK-LIO: the NLOS classes from the LIO's PCM (r-wls: every NLOS leaves the DDs), the PCM's
  // landmarks in the float, the RTK solution fed back to the PCM.
  const bool rtk_lio = args.mode == "rtk-lio";
  std::unique_ptr<fusion::DirectRtkLioLink> link;
  std::unique_ptr<fusion::RtkLioLoop> loop;
  std::vector<double> hdop_gnss, hdop_landmarks;
  std::size_t n_landmark_rows = 0;
  if (rtk_lio) {
    if (!args.nlos.empty() && args.nlos != "lidar") {
      std::fprintf(stderr,
                   "canyon solve: --mode rtk-lio classifies on the LIO's map (--nlos '%s')\n",
                   args.nlos.c_str());
      return 2;
    }
    SeedaSolverInputs in{NlosMode::kRWls, options.spp,   args.config_path,
                         args.lidar_path, args.imu_path, rover_header.approx_pos_m};
    in.lio = true;
    if (args.rtk_lio_classes != "lio" && args.rtk_lio_classes != "window") {
      std::fprintf(stderr, "canyon solve: --rtk-lio-classes '%s': one of lio, window\n",
                   args.rtk_lio_classes.c_str());
      return 2;
    }
    in.lio_map = args.rtk_lio_classes == "lio";
    in.lio_external_feedback = true;
    auto s = SeedaSolver::create(in);
    if (!s) {
      std::fprintf(stderr, "canyon solve: --mode rtk-lio: %s\n", s.error().message.c_str());
      return 2;
    }
    seeda = std::move(*s);
    auto cfg = args.config_path.empty() ? Result<SeedaConfig>(default_seeda_config())
                                        : load_seeda_config(args.config_path);
    if (!cfg) {
      std::fprintf(stderr, "canyon solve: %s\n", cfg.error().message.c_str());
      return 2;
    }
    if (!(args.float_feedback_cov_scale >= 1.0 && args.float_feedback_cov_scale <= 1e4)) {
      std::fprintf(stderr, "canyon solve: --float-feedback-cov-scale %g: outside [1, 10000]\n",
                   args.float_feedback_cov_scale);
      return 2;
    }
    fusion::FloatFeedback ff = fusion::FloatFeedback::kFloatSnapshotCov;
    if (args.float_feedback == "none") {
      ff = fusion::FloatFeedback::kNone;
    } else if (args.float_feedback == "float") {
      ff = fusion::FloatFeedback::kFloat;
    } else if (args.float_feedback == "snapshot") {
      ff = fusion::FloatFeedback::kSnapshot;
    } else if (args.float_feedback != "float-snapshot-cov") {
      std::fprintf(stderr,
                   "canyon solve: --float-feedback '%s': one of none, float, float-snapshot-cov, "
                   "snapshot\n",
                   args.float_feedback.c_str());
      return 2;
    }
    fusion::RtkLioOptions lo = seeda_rtk_lio_options(
        seeda_lio_options(*cfg, rover_header.approx_pos_m, fusion::kNoSolverBudget_s),
        !args.no_landmarks, ff);
    lo.float_feedback_cov_scale = args.float_feedback_cov_scale;
    lo.use_odometry = args.odometry;
    lo.odometry_sigma_fraction = args.odometry_sigma_fraction;
    lo.odometry_vertical_sigma_fraction = args.odometry_vertical_sigma_fraction;
    lo.odometry_floor_sigma_m = args.odometry_floor_sigma_m;
    if (!lo.is_valid(&error)) {
      std::fprintf(stderr, "canyon solve: %s\n", error.c_str());
      return 2;
    }
    link = std::make_unique<fusion::DirectRtkLioLink>(seeda->lio_for_feedback(), lo.landmarks,
                                                      lo.lever_arm_m);
    loop = std::make_unique<fusion::RtkLioLoop>(lo, link.get());
  } else if (args.nlos.rfind("labels:", 0) == 0) {
    if (!load_nlos_labels(args.nlos.substr(7), &labels, &error)) {
      std::fprintf(stderr, "canyon solve: --nlos: %s\n", error.c_str());
      return 1;
    }
  } else if (args.nlos == "lidar") {
    // r-wls: NLOS get K_w < 1, so they leave the DDs and the seeding WLS de-weights them.
    SeedaSolverInputs in{NlosMode::kRWls, options.spp,   args.config_path,
                         args.lidar_path, args.imu_path, rover_header.approx_pos_m};
    auto s = SeedaSolver::create(in);
    if (!s) {
      std::fprintf(stderr, "canyon solve: --nlos lidar: %s\n", s.error().message.c_str());
      return 2;
    }
    seeda = std::move(*s);
  } else if (!args.nlos.empty()) {
    std::fprintf(stderr, "canyon solve: --nlos: '%s' is not labels:FILE or lidar\n",
                 args.nlos.c_str());
    return 2;
  }
  std::vector<double> label_scale(kMaxSatIndex, 1.0);
  std::size_t label_i = 0, n_label_excluded = 0;
  SppAiding aiding;
  PositionSolution seeda_sol;

  rtk::RtkStage stage(options);
  BaseStation base_station;
  base_station.ecef_m = base_pos;
  if (rover_header.approx_pos_m.norm() > 6.0e6)
    stage.set_initial_position(rover_header.approx_pos_m);
  // RTK-IG: GNSS-RTK and the IMU in the fusion window (no EKF: the window holds the
  // ambiguities), built as canyond builds it (seeda_rtk_ig_options).
  const bool rtk_ig = args.mode == "rtk-ig";
  std::unique_ptr<fusion::RtkIgStage> ig;
  std::vector<ImuSample> imu;
  std::size_t imu_i = 0, ig_epochs = 0, ig_rejected = 0;
  std::vector<double> ig_adop;
  std::vector<vision::FeatureFrame> camera_frames;  // --camera, t_ns in GPST
  std::size_t cam_i = 0, ig_visual = 0, ig_landmarks = 0;
  std::ofstream ig_log;
  if (rtk_ig) {
    if (args.imu_path.empty()) {
      std::fprintf(stderr, "canyon solve: --mode rtk-ig needs --imu (Xsens MTData2)\n");
      return 2;
    }
    auto cfg = args.config_path.empty() ? Result<SeedaConfig>(default_seeda_config())
                                        : load_seeda_config(args.config_path);
    if (!cfg) {
      std::fprintf(stderr, "canyon solve: %s\n", cfg.error().message.c_str());
      return 2;
    }
    auto samples = load_xsens_imu(args.imu_path);
    if (!samples) {
      std::fprintf(stderr, "canyon solve: --imu: %s\n", samples.error().message.c_str());
      return 1;
    }
    imu = std::move(samples).value();
    fusion::RtkIgOptions igo =
        seeda_rtk_ig_options(*cfg, options, rover_header.approx_pos_m, fusion::kNoSolverBudget_s);
    // The flags given override the configuration's rtk_ig section (seeda_rtk_ig_options).
    if (!args.rtk_ig_robust.empty() &&
        !parse_robust_loss(args.rtk_ig_robust, &igo.window.gnss_robust_loss)) {
      std::fprintf(stderr, "canyon solve: --rtk-ig-robust: '%s' is not none, huber or cauchy\n",
                   args.rtk_ig_robust.c_str());
      return 2;
    }
    if (args.rtk_ig_gate_false_alarm_given) {
      RtkIgConfig flags = cfg->rtk_ig;
      flags.gate_false_alarm = args.rtk_ig_gate_false_alarm;
      std::string err;
      if (!check_params(flags, rtk_ig_params(), &err)) {
        std::fprintf(stderr, "canyon solve: --rtk-ig-gate-false-alarm: %s (0 = no gate)\n",
                     err.c_str());
        return 2;
      }
      igo.window.gnss_gate_false_alarm = args.rtk_ig_gate_false_alarm;
    }
    if (args.rtk_ig_no_wls_fde) igo.exclude_wls_fde = false;
    if (!args.camera_dir.empty()) {
      Result<ForwardCameraInput> cam = load_forward_camera_dir(args.camera_dir);
      if (!cam) {
        std::fprintf(stderr, "canyon solve: --camera: %s\n", cam.error().message.c_str());
        return 1;
      }
      if (cam->bad_lines > 0) {
        std::fprintf(stderr,
                     "canyon solve: warning: --camera: %lld bad features.csv lines skipped "
                     "(first: %s)\n",
                     static_cast<long long>(cam->bad_lines), cam->first_bad.c_str());
      }
      camera_frames = std::move(cam->frames);
      const CameraCalibration cal = cam->calibration;
      if (!(args.camera_max_offset_s >= 0.0 && args.camera_max_offset_s <= 1.0)) {
        std::fprintf(stderr, "canyon solve: --camera-max-offset: %g is outside [0, 1] s\n",
                     args.camera_max_offset_s);
        return 2;
      }
      seeda_rtk_ig_camera(*cfg, cal, &igo);
      igo.camera_max_offset_s = args.camera_max_offset_s;
      igo.window.visual_low_lying = args.camera_low_lying;
    }
    ig = std::make_unique<fusion::RtkIgStage>(igo);
    if (!args.rtk_ig_log_path.empty()) {
      ig_log.open(args.rtk_ig_log_path);
      if (!ig_log) {
        std::fprintf(stderr, "canyon solve: --rtk-ig-log: cannot write %s\n",
                     args.rtk_ig_log_path.c_str());
        return 1;
      }
      ig_log << "gpst_s,window,n_amb,n_fixed,fixed,rejected,ratio,model_success,success,"
                "code_variance_factor,adop_float_cycles\n";
    }
    if (rover_header.approx_pos_m.norm() > 6.0e6)
      ig->set_initial_position(rover_header.approx_pos_m);
  }

  SolveOutputs out;
  if (!open_outputs(args, &out)) return 1;
  std::ofstream& pos_out = out.pos;
  std::ofstream& nmea_out = out.nmea;
  std::ofstream& sat_out = out.sat;
  if (sat_out.is_open()) sat_out << sat_log_header();
  PosHeader header;
  header.inp_files = {args.obs_path, args.base_path};
  for (const auto& n : args.nav_paths) header.inp_files.push_back(n);
  PosProcessingInfo info;
  info.pos_mode = "Kinematic";
  info.elev_mask_deg = options.elevation_mask_rad * 180.0 / M_PI;
  for (char c : args.systems) {
    if (auto sys = constellation_from_letter(c); sys && *sys != Constellation::kGlonass)
      info.navi_sys.push_back(*sys);
  }
  header.options = info;
  const PosWriteOptions pos_options = solve_pos_options();
  IntegrityOptions integrity;
  if (!integrity_options(args, default_integrity_options(), &integrity)) return 2;
  IntegrityMonitor monitor(integrity);
  IntegrityInfo integrity_info;
  // The header names the observation span, known after the last epoch: the records wait in
  // memory (a hundred bytes per epoch) and follow the header at the end.
  std::string pos_records;

  ProgressBar progress("solve", rover_in.text.view().size());
  PositionSolution sol;
  std::array<std::size_t, 6> by_quality{};
  std::size_t n_epochs = 0;
  bool failed = false;
  ObsEpoch rover_epoch, base_cur, base_next;
  bool have_base = base_in.next(&base_cur, &failed);
  bool have_next = have_base && base_in.next(&base_next, &failed);
  if (failed) return 1;
  while (rover_in.next(&rover_epoch, &failed)) {
    const GnssTime t = rover_epoch.t;
    if (n_epochs++ == 0) header.obs_start = t;
    header.obs_end = t;
    // Nearest base epoch (both files are in time order).
    while (have_next && std::fabs(base_next.t - t) <= std::fabs(base_cur.t - t)) {
      std::swap(base_cur, base_next);
      have_next = base_in.next(&base_next, &failed);
    }
    if (failed) return 1;
    EpochContext ctx;
    ctx.rover = &rover_epoch;
    ctx.ephemerides = &ephemerides;
    ctx.base = have_base ? &base_cur : nullptr;
    ctx.base_station = &base_station;
    if (!args.nlos.empty() && seeda == nullptr) {
      std::fill(label_scale.begin(), label_scale.end(), 1.0);
      while (label_i < labels.size() && labels[label_i].t_ns < t.ns) ++label_i;
      for (; label_i < labels.size() && labels[label_i].t_ns == t.ns; ++label_i) {
        label_scale[static_cast<std::size_t>(labels[label_i].sat_index)] = 0.0;
        ++n_label_excluded;
      }
      aiding.weight_scale = label_scale;
      ctx.aiding = &aiding;
    } else if (seeda) {
      if (auto r = seeda->process(ctx, &seeda_sol); !r) {
        std::fprintf(stderr, "canyon solve: %s\n", r.error().message.c_str());
        return 1;
      }
      aiding = seeda->stage().aiding();
      ctx.aiding = &aiding;
    }
    if (loop) {
      ctx.landmarks = loop->landmarks_for(t);
      ctx.odometry = loop->odometry_for(t);
    }
    rtk::RtkInfo ig_info;
    if (ig) {
      // The IMU samples up to the epoch.
      const std::size_t i0 = imu_i;
      while (imu_i < imu.size() && imu[imu_i].gnss_time_ns <= t.ns) ++imu_i;
      ctx.imu_samples = std::span<const ImuSample>(imu.data() + i0, imu_i - i0);
      // The camera frame nearest the epoch (the stage checks its offset).
      cam_i = nearest_frame(camera_frames, cam_i, t.ns);
      ctx.camera_features = cam_i < camera_frames.size() ? &camera_frames[cam_i] : nullptr;
      ig->process(ctx, &sol);
      const fusion::RtkIgInfo& gi = ig->info();
      if (gi.window_epoch) {
        ig_visual += static_cast<std::size_t>(gi.n_visual);
        ig_landmarks += static_cast<std::size_t>(gi.report.n_landmarks);
        ++ig_epochs;
        ig_rejected += gi.report.fix_rejected ? 1 : 0;
        if (gi.report.adop_float_cycles > 0.0) ig_adop.push_back(gi.report.adop_float_cycles);
      }
      if (ig_log.is_open()) {
        const fusion::SolveReport& r = gi.report;
        char line[256];
        std::snprintf(line, sizeof(line), "%.3f,%d,%d,%d,%d,%d,%.3f,%.6f,%.6f,%.4g,%.4f\n",
                      static_cast<double>(t.ns) * 1e-9, gi.window_epoch ? 1 : 0, r.n_ambiguities,
                      r.n_fixed, r.fixed ? 1 : 0, r.fix_rejected ? 1 : 0, r.ratio,
                      r.model_success_rate, r.success_rate, r.code_variance_factor,
                      r.adop_float_cycles);
        ig_log << line;
      }
      ig_info.quality = sol.status != SolutionStatus::kOk      ? rtk::RtkQuality::kNone
                        : sol.quality == NavQuality::kRtkFixed ? rtk::RtkQuality::kFixed
                        : sol.quality == NavQuality::kRtkFloat ? rtk::RtkQuality::kFloat
                                                               : rtk::RtkQuality::kSingle;
      ig_info.ratio = sol.rtk.ratio;
      ig_info.age_s = sol.rtk.age_s;
    } else {
      stage.process(ctx, &sol);
    }
    const rtk::RtkInfo& ri = ig ? ig_info : stage.info();
    if (loop) {
      if (ri.quality == rtk::RtkQuality::kFixed || ri.quality == rtk::RtkQuality::kFloat) {
        hdop_gnss.push_back(ri.hdop_gnss);
        hdop_landmarks.push_back(ri.hdop_landmarks);
        n_landmark_rows += static_cast<std::size_t>(ri.n_landmarks);
      }
      loop->after_epoch(t, stage, &seeda_sol, &sol);
    }
    // The RTK stage's reports are double differences, not a snapshot fix's: the float is bounded
    // through the epoch's snapshot fix (RTK-NE's NLOS-aided WLS, as canyond's rung does, else the
    // filter's own WLS), a validated fix by its covariance and wrong-fix probability.
    const PositionSolution* anchor = seeda && seeda_sol.status == SolutionStatus::kOk ? &seeda_sol
                                     : ig ? ig->snapshot_fix()
                                          : stage.snapshot_fix();
    monitor.compute(sol, false, anchor, &integrity_info);
    monitor.inflate_covariance(&sol);
    if (sol.status == SolutionStatus::kOk && sol.quality == NavQuality::kDeadReckoning) {
      ++by_quality[0];  // the LIO's dead reckoning (RTK-LIO without an RTK solution)
      pos_records +=
          format_pos_line(sol, PosQuality::kSingle, pos_options, PosRtkColumns{}, integrity_info);
    } else if (sol.status == SolutionStatus::kOk && ri.quality != rtk::RtkQuality::kNone) {
      ++by_quality[std::min<std::size_t>(static_cast<std::size_t>(ri.quality), 5)];
      PosRtkColumns cols;
      cols.age_s = ri.quality == rtk::RtkQuality::kSingle ? 0.0 : ri.age_s;
      cols.ratio = ri.ratio;
      pos_records += format_pos_line(sol, static_cast<PosQuality>(static_cast<int>(ri.quality)),
                                     pos_options, cols, integrity_info);
      if (nmea_out.is_open()) nmea_out << format_nmea_epoch(sol, out.nmea_options());
    }
    if (sat_out.is_open()) sat_out << format_sat_log_rows(t, sol);
    progress.update(rover_in.reader->bytes_read());
  }
  if (failed) return 1;
  // The rest of the base file, for its warnings (as when it was read whole).
  while (have_next) {
    have_next = base_in.next(&base_next, &failed);
    if (failed) return 1;
  }
  progress.finish();
  rover_in.print_warnings();
  base_in.print_warnings();
  pos_out << format_pos_header(header, pos_options) << pos_records;
  if (!args.quiet) {
    const double n = n_epochs == 0 ? 1.0 : static_cast<double>(n_epochs);
    std::fprintf(stderr,
                 "canyon solve: %zu epochs, %zu fixed (%.1f %%), %zu float, %zu dgps, %zu single\n",
                 n_epochs, by_quality[1], 100.0 * by_quality[1] / n, by_quality[2], by_quality[4],
                 by_quality[5]);
    if (!labels.empty()) {
      std::fprintf(stderr,
                   "canyon solve: ORACLE --nlos labels: %zu NLOS-labelled signals excluded\n",
                   n_label_excluded);
    }
    if (seeda) std::fputs(seeda->summary().c_str(), stderr);
    if (ig) {
      std::fprintf(stderr,
                   "canyon solve: rtk-ig: %zu window epochs, %zu fixes rejected by the residual "
                   "test, median float ADOP %.3f cycles\n",
                   ig_epochs, ig_rejected, nan_median(ig_adop));
      if (!camera_frames.empty()) {
        const double n = ig_epochs == 0 ? 1.0 : static_cast<double>(ig_epochs);
        std::fprintf(stderr,
                     "canyon solve: rtk-ig camera: %zu frames, %.1f features and %.1f landmarks "
                     "in the window per window epoch\n",
                     camera_frames.size(), static_cast<double>(ig_visual) / n,
                     static_cast<double>(ig_landmarks) / n);
      }
    }
    if (loop) {
      const fusion::RtkLioStats& ls = loop->stats();
      std::fprintf(stderr,
                   "canyon solve: rtk-lio: %zu epochs with landmarks (%zu rows used), median HDOP "
                   "%.2f without / %.2f with them; fed back %zu fixed, %zu float, %zu not (%zu "
                   "rejected fixes); %zu dead reckoning; %zu epochs predicted by the LIO's "
                   "odometry\n",
                   ls.epochs_with_landmarks, n_landmark_rows, nan_median(hdop_gnss),
                   nan_median(hdop_landmarks), ls.fed_fixed, ls.fed_float, ls.not_fed,
                   ls.rejected_fixes_not_fed, ls.dead_reckoning, ls.epochs_with_odometry);
      const fusion::LioEstimator* lio = seeda->lio();
      std::fprintf(
          stderr,
          "canyon solve: rtk-lio: the LIO took %zu positions (%zu rejected by its gate, "
          "%zu dropped), %zu map shifts, %zu restarts\n",
          ls.fed_fixed + ls.fed_float - lio->positions_rejected() - lio->positions_dropped(),
          lio->positions_rejected(), lio->positions_dropped(), lio->map_shifts(), lio->restarts());
    }
  }
  for (const ObsStream* in : {&rover_in, &base_in}) {
    if (in->text.damage()) {
      std::fprintf(stderr, "canyon solve: solved up to the damaged input only (exit status 3)\n");
      return kExitDamagedInput;
    }
  }
  return 0;
}

// ---- --mode auto ---------------------------------------------------------------------------
// canyond's ladder offline: the files as a replay through the same Canyond (sources, queues,
// estimator, the ladder its configuration builds) in --fast mode, every output to this command's
// files instead of DDS/CAN/NMEA. So the positions are canyond --replay --fast's, byte for byte
// (the same JSON lines with --json).
class AutoSolveSink final : public runtime::OutputSink {
 public:
  AutoSolveSink(SolveOutputs* out, std::FILE* json, const std::vector<SatLogColumn>* columns)
      : out_(out), json_(json, false, false), columns_(columns) {}
  void on_solution(const runtime::PublishedSolution& s) override {
    if (json_file()) json_.on_solution(s);
    const PositionSolution& sol = s.solution;
    if (s.kind == runtime::OutputKind::kPredicted) return;
    if (n_++ == 0) first_ = sol.t;
    last_ = sol.t;
    if (out_->sat.is_open()) out_->sat << format_sat_log_rows(sol.t, sol, *columns_);
    if (s.kind == runtime::OutputKind::kNoSolution) return;
    PosQuality q = PosQuality::kSingle;
    switch (published_quality(sol)) {
      case NavQuality::kRtkFixed:
        q = PosQuality::kFix;
        break;
      case NavQuality::kRtkFloat:
        q = PosQuality::kFloat;
        break;
      case NavQuality::kDgnss:
        q = PosQuality::kDgps;
        break;
      default:
        break;
    }
    ++by_quality_[static_cast<int>(q)];
    PosRtkColumns cols;
    if (sol.rtk.valid) {
      cols.age_s = sol.rtk.age_s;
      cols.ratio = sol.rtk.ratio;
    }
    records_ += format_pos_line(sol, q, solve_pos_options(), cols, s.integrity);
    if (out_->nmea.is_open()) {
      out_->nmea << runtime::format_nmea_output(s, out_->geoid_or_null());
    }
  }
  void on_health(const runtime::HealthSnapshot& /*h*/) override {}
  void flush() override { json_.flush(); }

  bool json_file() const { return json_enabled_; }
  void set_json(bool on) { json_enabled_ = on; }
  const std::string& records() const { return records_; }
  std::size_t outputs() const { return n_; }
  std::size_t by_quality(PosQuality q) const { return by_quality_[static_cast<int>(q)]; }
  GnssTime first() const { return first_; }
  GnssTime last() const { return last_; }

 private:
  SolveOutputs* out_;
  runtime::JsonLinesSink json_;
  bool json_enabled_ = false;
  const std::vector<SatLogColumn>* columns_;
  std::string records_;
  std::size_t n_ = 0;
  std::array<std::size_t, 8> by_quality_{};
  GnssTime first_, last_;
};

int run_auto(const SolveArgs& args) {
  if (args.obs_path.empty() || args.nav_paths.empty()) {
    std::fprintf(stderr, "canyon solve: --mode auto needs --obs ROVER and --nav\n");
    return 2;
  }
  DaemonConfig config;
  if (!args.canyond_config_path.empty()) {
    auto loaded = load_daemon_config(args.canyond_config_path);
    if (!loaded) {
      std::fprintf(stderr, "canyon solve: %s\n", loaded.error().message.c_str());
      return 2;
    }
    config = std::move(loaded).value();
  } else {
    // canyond's defaults (config/canyond.yaml's values), one output per GNSS epoch.
    config.estimator.output_rate_hz = 0;
    config.estimator.systems = args.systems;
  }
  if (!args.config_path.empty()) config.estimator.seeda_config = args.config_path;
  // The files go to this command's outputs only.
  config.outputs.dds.enabled = false;
  config.outputs.can.enabled = false;
  config.outputs.nmea.enabled = false;
  config.outputs.json.enabled = false;
  config.threads = ThreadsOptions{};
  if (!integrity_options(args, config.integrity, &config.integrity)) return 2;

  runtime::ReplayInputs in;
  in.rover_obs = args.obs_path;
  in.base_obs = args.base_path;
  in.nav = args.nav_paths;
  in.lidar_pcap = args.lidar_path;
  in.imu_xbus = args.imu_path;
  CanyondArgs ca;
  ca.replay_dir = "files";
  ca.replay_inputs = in;
  ca.replay_mode = runtime::RunMode::kFast;
  auto d = Canyond::create(config, ca);
  if (!d) {
    std::fprintf(stderr, "canyon solve: %s\n", d.error().message.c_str());
    return 2;
  }
  SolveOutputs out;
  if (!open_outputs(args, &out)) return 1;
  std::FILE* json = nullptr;
  if (!args.json_path.empty()) {
    json = std::fopen(args.json_path.c_str(), "w");
    if (json == nullptr) {
      std::fprintf(stderr, "canyon solve: cannot write %s\n", args.json_path.c_str());
      return 1;
    }
  }
  const std::vector<SatLogColumn> columns = estimator_sat_log_columns();
  if (out.sat.is_open()) out.sat << sat_log_header(columns);
  AutoSolveSink sink(&out, json, &columns);
  sink.set_json(json != nullptr);
  (*d)->runtime().add_sink(&sink);
  if (auto ok = (*d)->start(); !ok) {
    std::fprintf(stderr, "canyon solve: %s\n", ok.error().message.c_str());
    return 1;
  }
  (*d)->wait();
  if (json != nullptr) std::fclose(json);
  PosHeader header;
  header.inp_files = {args.obs_path};
  if (!args.base_path.empty()) header.inp_files.push_back(args.base_path);
  for (const auto& n : args.nav_paths) header.inp_files.push_back(n);
  if (sink.outputs() > 0) {
    header.obs_start = sink.first();
    header.obs_end = sink.last();
  }
  out.pos << format_pos_header(header, solve_pos_options()) << sink.records();
  if (!args.quiet) {
    std::fprintf(stderr, "canyon solve: %s\n", (*d)->description().c_str());
    std::fprintf(stderr, "canyon solve: %zu epochs, %zu fixed, %zu float, %zu dgps, %zu single\n",
                 sink.outputs(), sink.by_quality(PosQuality::kFix),
                 sink.by_quality(PosQuality::kFloat), sink.by_quality(PosQuality::kDgps),
                 sink.by_quality(PosQuality::kSingle));
    std::fputs((*d)->report().c_str(), stderr);
  }
  return 0;
}
}  // namespace

void add_solve_command(CLI::App& app) {
  auto args = std::make_shared<SolveArgs>();
  CLI::App* cmd = app.add_subcommand("solve", "Solve RINEX observations epoch by epoch");
  auto* obs_opt =
      cmd->add_option("--obs", args->obs_path, "Rover RINEX observation file (.gz accepted)")
          ->check(CLI::ExistingFile);
  cmd->add_option("--ubx", args->ubx_path,
                  "Instead of --obs: u-blox UBX log (.gz accepted), observations from RXM-RAWX and "
                  "ephemerides from RXM-SFRBX (--nav files, when given, replace the latter)")
      ->check(CLI::ExistingFile)
      ->excludes(obs_opt);
  cmd->add_option("--nav", args->nav_paths,
                  "Broadcast navigation file(s), any system mix (needed with --obs)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--systems", args->systems, "Constellations to use, letters of GRECJ")
      ->capture_default_str();
  cmd->add_option(
         "--mode", args->mode,
         "Estimator: wls, wls-ne, r-wls, cr-wls (LiDAR-aided, need --lidar --imu), rtk "
         "(needs --base), rtk-ig (RTK and the IMU in the fusion window; needs --base --imu), "
         "rtk-lio (RTK on the LIO's map: NLOS out, landmark satellites, feedback; "
         "needs --base --lidar --imu), auto (canyond's ladder: RTK-NE/RTK -> CR-WLS -> WLS -> hold "
         "with the inputs given)")
      ->capture_default_str();
  cmd->add_option("--lidar", args->lidar_path, "Velodyne pcap for the LiDAR-aided modes")
      ->check(CLI::ExistingFile);
  cmd->add_option("--imu", args->imu_path, "Xsens MTData2 recording (AHRS attitude)")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--lio", args->lio,
                "LiDAR-aided modes: output seed A's LiDAR-inertial odometry, its map fed back by "
                "the fixes (dead_reckoning through GNSS loss)");
  cmd->add_flag(
      "--lio-map", args->lio_map,
      "with --lio: classify NLOS on the LIO's point cloud map (seed A claim 1) instead of "
      "the AHRS + ICP sliding-window map");
  cmd->add_flag("--no-landmarks", args->no_landmarks,
                "--mode rtk-lio: no auxiliary landmark satellites from the LIO's map in the float");
  cmd->add_option("--float-feedback", args->float_feedback,
                  "--mode rtk-lio: what corrects the LIO's map without a fix: none, float (the "
                  "GNSS float, its covariance x the code variance factor), float-snapshot-cov "
                  "(the float with the snapshot code solution's covariance), snapshot (the "
                  "NLOS-excluded WLS itself)")
      ->capture_default_str();
  cmd->add_option("--float-feedback-cov-scale", args->float_feedback_cov_scale,
                  "--mode rtk-lio: the float feedback's covariance x this (its errors last as "
                  "long as a street; the map takes each position as independent)")
      ->capture_default_str();
  cmd->add_option("--rtk-ig-robust", args->rtk_ig_robust,
                  "--mode rtk-ig: the window's robust loss on the SD code and Doppler, re-weighted "
                  "before every solve: none, huber, cauchy (default: --config's "
                  "rtk_ig.robust_loss, cauchy)");
  cmd->add_option("--rtk-ig-gate-false-alarm", args->rtk_ig_gate_false_alarm,
                  "--mode rtk-ig: code / Doppler signals beyond the normal quantile of this false "
                  "alarm (in robust-scale units) leave the solve; 0 = no gate (default: --config's "
                  "rtk_ig.gate_false_alarm, 1e-3)")
      ->each([args](const std::string&) { args->rtk_ig_gate_false_alarm_given = true; });
  cmd->add_option("--camera", args->camera_dir,
                  "--mode rtk-ig: the forward camera's folder (features.csv: t_ns in Unix UTC ns, "
                  "track_id, u_px, v_px; camera.yaml: intrinsics and body_T_cam; the simulator's "
                  "camera/): its tracks become the window's visual landmarks");
  cmd->add_option("--camera-max-offset", args->camera_max_offset_s,
                  "--mode rtk-ig --camera: a keyframe takes the frame nearest its epoch within "
                  "this many seconds (default 0.05)");
  cmd->add_flag("--camera-low-lying", args->camera_low_lying,
                "--mode rtk-ig --camera: a track becomes a landmark only when seed B's low-lying "
                "selection passes it (stationary, never above 20 deg; vision::assess_landmark)");
  cmd->add_flag("--rtk-ig-no-wls-fde", args->rtk_ig_no_wls_fde,
                "--mode rtk-ig: keep the code of satellites the epoch's WLS excluded by FDE "
                "(--config: rtk_ig.exclude_wls_fde: 0)");
  cmd->add_option("--rtk-ig-log", args->rtk_ig_log_path,
                  "--mode rtk-ig: per-epoch ambiguity resolution report (CSV: ratio, success rate "
                  "with the model's and the scaled Qa, code variance factor, float ADOP)");
  cmd->add_flag("--odometry", args->odometry,
                "--mode rtk-lio: the LIO's displacement between epochs as the RTK float's motion "
                "model instead of its constant velocity (measured worse on simulated canyon 1)");
  cmd->add_option("--odometry-sigma-fraction", args->odometry_sigma_fraction,
                  "--mode rtk-lio: the odometry's sigma per axis per metre driven between two "
                  "epochs, (0, 0.1]")
      ->capture_default_str();
  cmd->add_option("--odometry-vertical-sigma-fraction", args->odometry_vertical_sigma_fraction,
                  "--mode rtk-lio: the same for the vertical, (0, 0.1]")
      ->capture_default_str();
  cmd->add_option("--odometry-floor-sigma", args->odometry_floor_sigma_m,
                  "--mode rtk-lio: the odometry's sigma per axis per epoch on top, metres, [0, 10]")
      ->capture_default_str();
  cmd->add_option("--rtk-lio-classes", args->rtk_lio_classes,
                  "--mode rtk-lio: whose map classifies NLOS: lio (the LIO's point cloud map) or "
                  "window (the AHRS + ICP sliding-window map, as RTK-NE and canyond's rtk-lio "
                  "rung)")
      ->capture_default_str();
  cmd->add_option("--config", args->config_path,
                  "Seed-A parameters YAML (sections lidar, nlos, weighting, extrinsic)")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--nav-as-received", args->nav_as_received,
                "--ubx: each ephemeris and ionosphere set of the log from the epoch its receiver "
                "had it (as canyond replaying the log), not the whole log's navigation for every "
                "epoch");
  cmd->add_option("--out", args->out_path, "Output solution, RTKLIB .pos format")->required();
  cmd->add_option("--canyond-config", args->canyond_config_path,
                  "--mode auto: canyond's YAML (its estimator section builds the ladder; outputs "
                  "are this command's)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--hal", args->hal_m,
                  "Horizontal alert limit in m (default 10; auto: the config's integrity section)");
  cmd->add_option("--val", args->val_m, "Vertical alert limit in m (0 = not monitored)");
  cmd->add_option("--integrity-risk", args->integrity_risk,
                  "Integrity risk per epoch (default 1e-4)");
  cmd->add_option("--overbound-table", args->overbound_table,
                  "Nominal error overbounds by class and elevation for the protection levels: "
                  "a CSV (config/integrity/overbound_*.csv), 'default' (the street table "
                  "compiled in, config/integrity/overbound_sim_canyon1_lidar_classes.csv) or "
                  "'none' (the weights alone) (default: default; auto: the config's "
                  "integrity.overbound_table)");
  cmd->add_option("--integrity-param", args->integrity_settings,
                  "Set one integrity: key, KEY=VALUE (repeatable; e.g. p_unknown=1e-5 for "
                  "ARAIM's open-sky satellite fault prior; auto: over the config's)");
  cmd->add_flag("--inflate-covariance", args->inflate_covariance,
                "Publish at least the integrity model's covariance for WLS / CR-WLS fixes and the "
                "positions anchored to them (RTK float, LIO) (the overbound table's errors; on "
                "by default; auto: integrity.inflate_covariance)");
  cmd->add_flag("--no-inflate-covariance", args->no_inflate_covariance,
                "Publish the stages' own covariances (integrity.inflate_covariance: false)")
      ->excludes("--inflate-covariance");
  cmd->add_option("--json", args->json_path,
                  "--mode auto: canyond's JSON lines (as outputs.json writes them)");
  cmd->add_option("--nmea", args->nmea_path, "Also write NMEA GGA/RMC/GSA/GST");
  cmd->add_option("--geoid", args->geoid_path,
                  "GTX geoid grid for the NMEA altitude above mean sea level (\"\" = none: "
                  "ellipsoidal height, separation 0)")
      ->capture_default_str();
  cmd->add_option("--sat-log", args->sat_log_path, "Per-satellite CSV log, one row per sat/epoch");
  cmd->add_option("--elev-mask", args->elev_mask_deg, "Elevation mask in degrees (rtk: default 15)")
      ->check(CLI::Range(0.0, 60.0))
      ->capture_default_str()
      ->each([args](const std::string&) { args->elev_mask_given = true; });
  cmd->add_option("--robust", args->robust, "M-estimator: none, huber, cauchy")
      ->check(CLI::IsMember({"none", "huber", "cauchy"}))
      ->capture_default_str();
  cmd->add_option("--weighting", args->weighting, "Weight model: cn0 (seed A Eq. 12), elevation")
      ->check(CLI::IsMember({"cn0", "elevation"}))
      ->capture_default_str();
  cmd->add_flag("!--no-fde", args->fde, "Disable residual fault detection and exclusion");
  cmd->add_flag("--quiet", args->quiet, "No summary on stderr");
  // --mode rtk
  cmd->add_option("--base", args->base_path, "Base RINEX observation file (--mode rtk)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--base-pos", args->base_pos,
                  "Base antenna position lat,lon,h (deg, deg, m ellipsoidal); default: the base "
                  "file's APPROX POSITION XYZ");
  cmd->add_option("--freqs", args->frequencies, "RTK frequencies: 1 (L1) or 2 (L1+L2/E5b/B2I)")
      ->check(CLI::Range(1, 2))
      ->capture_default_str();
  cmd->add_option("--ratio", args->ratio_threshold, "AR ratio-test threshold")
      ->check(CLI::Range(1.0, 100.0))
      ->capture_default_str();
  cmd->add_flag("--fix-and-hold", args->fix_and_hold, "Feed validated fixes back to the filter");
  cmd->add_flag("!--no-partial-ar", args->partial_ar, "Disable partial ambiguity resolution");
  cmd->add_flag("!--no-code-variance-factor", args->code_variance_factor,
                "AR success rate with the model's Qa, not scaled by the code residuals' "
                "a-posteriori variance factor (for comparison)");
  cmd->add_option(
         "--code-sigma", args->code_sigma_m,
         "RTK zenith pseudorange sigma (m) at high C/N0: ~1 mass-market (canyond's default), "
         "0.3 geodetic (RTKLIB's 0.003 m x eratio 100)")
      ->check(CLI::Range(0.01, 30.0))
      ->capture_default_str();
  cmd->add_option("--exclude-sats", args->exclude_sats,
                  "Satellites excluded from RTK (configured NLOS mask), e.g. G05 C14")
      ->delimiter(',');
  cmd->add_option("--nlos", args->nlos,
                  "wls/wls-ne/r-wls/cr-wls: the NLOS classifier, lidar (default), camera (sky "
                  "masks, --sky-masks) or fused (NLOS when either says blocked). RTK-NE: drop "
                  "NLOS satellites from the DDs; lidar = seed-A classification (needs --lidar "
                  "--imu); labels:FILE = the simulator's labels.csv (ORACLE, evaluation only)");
  cmd->add_option("--sky-masks", args->sky_masks_dir,
                  "--nlos camera|fused: folder with masks.csv (file,t_ns in Unix UTC ns) and "
                  "the sky-mask PNGs, e.g. canyon sim's fisheye/");
  cmd->add_option("--sky-images", args->sky_images_dir,
                  "--nlos camera|fused, instead of --sky-masks: folder with images.csv and the sky "
                  "camera's images (canyon sim's fisheye/), each segmented by --segmenter");
  cmd->add_option("--segmenter", args->segmenter, "--sky-images: unet or otsu (Otsu-blue)")
      ->check(CLI::IsMember({"unet", "otsu"}))
      ->capture_default_str();
  cmd->add_option("--skyseg-model", args->skyseg_model, "--segmenter unet: the ONNX model")
      ->capture_default_str();
  cmd->add_option("--fisheye", args->fisheye_path,
                  "Sky camera model and mount (keys of a scenario's fisheye section); default: "
                  "the scenario.yaml beside the --sky-masks folder");
  cmd->add_option("--mask-max-age", args->max_mask_age_s,
                  "Oldest sky mask an epoch uses, s (else LiDAR only, counted)")
      ->check(CLI::Range(0.0, 10.0));
  cmd->callback([args] {
    const int rc = run_solve(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
