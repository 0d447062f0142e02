// canyond's configuration (/etc/canyon/canyond.yaml) as typed options, its loader and printer.
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/param_spec.h"
#include "core/common/result.h"
#include "core/integrity/protection_level.h"

namespace canyon {

// Numbers follow core/common/param_spec.h: stored as double, integers flagged and checked to be
// whole, every one with a unit and an inclusive range in the *_params() table below.

enum class SourceKind { kSerial, kFile, kNtrip, kUdp, kPcap, kV4l2 };
std::string_view to_string(SourceKind kind);

struct UbxSourceOptions {
  bool enabled = false;
  SourceKind kind = SourceKind::kSerial;  // serial | file
  std::string device = "/dev/ttyACM0";
  double baud = 460800;
  std::string path;  // recorded stream for kind=file
  bool operator==(const UbxSourceOptions&) const = default;
};

struct Rtcm3SourceOptions {
  bool enabled = false;
  SourceKind kind = SourceKind::kNtrip;  // ntrip | serial
  std::string host;
  double port = 2101;
  std::string mountpoint;
  std::string user;
  // The password lives in its own file (mode 0600, readable by the canyon user), not here.
  std::string password_file;
  std::string device;
  double baud = 115200;
  bool operator==(const Rtcm3SourceOptions&) const = default;
};

struct VelodyneSourceOptions {
  bool enabled = false;
  SourceKind kind = SourceKind::kUdp;  // udp | pcap
  std::string model = "vlp16";         // vlp16 | hdl32e
  std::string bind_address = "0.0.0.0";
  double data_port = 2368;
  double position_port = 8308;
  // Without position packets the sensor's "microseconds past the hour" is checked against the
  // receive clock; beyond this the sensor clock is not trusted (VelodyneOptions).
  double max_clock_offset_s = 0.1;
  std::string path;  // pcap for kind=pcap
  std::string calibration_path;
  bool operator==(const VelodyneSourceOptions&) const = default;
};

struct XsensSourceOptions {
  bool enabled = false;
  SourceKind kind = SourceKind::kSerial;  // serial | file
  std::string device = "/dev/ttyUSB0";
  double baud = 921600;
  std::string path;
  bool operator==(const XsensSourceOptions&) const = default;
};

struct CameraSourceOptions {
  std::string name;
  SourceKind kind = SourceKind::kV4l2;  // v4l2 | file
  std::string device;                   // /dev/videoN for v4l2
  std::string path;                     // recording for kind=file
  double width_px = 1280;
  double height_px = 720;
  double rate_hz = 10;
  bool operator==(const CameraSourceOptions&) const = default;
};

struct SourcesOptions {
  UbxSourceOptions ubx;
  Rtcm3SourceOptions rtcm3;
  VelodyneSourceOptions velodyne;
  XsensSourceOptions xsens;
  std::vector<CameraSourceOptions> cameras;
  bool operator==(const SourcesOptions&) const = default;
};

// auto: RTK (a base source configured) -> CR-WLS (LiDAR + IMU) -> WLS -> hold; rtk: the same,
// and a base source is required; cr_wls: no RTK rung, LiDAR + IMU required; wls: WLS -> hold.
enum class EstimatorMode { kAuto, kCrWls, kWls, kRtk };
std::string_view to_string(EstimatorMode mode);

enum class RtkAccept { kDgnss, kFloat, kFixed };
std::string_view to_string(RtkAccept accept);

// Whose evidence classifies a satellite in the CR-WLS rung (core/nlos/camera_nlos.h's
// NlosSensorMode): the LiDAR map, the sky camera's mask, or both fused.
enum class NlosSource { kLidar, kCamera, kFused };
std::string_view to_string(NlosSource source);
// The sky camera's segmenter: the U-net (OpenCV dnn, camera_model_path) or Otsu on blue.
enum class SkySegmenterKind { kUnet, kOtsu };
std::string_view to_string(SkySegmenterKind kind);

struct EstimatorOptions {
  EstimatorMode mode = EstimatorMode::kAuto;  // auto walks the ladder CR-WLS -> WLS -> hold
  double latency_ms = 200;                    // L: epoch t is processed at t + L
  // How long after its time of validity each sensor's data may still arrive (transport + driver).
  double ubx_delay_ms = 60;
  double rtcm3_delay_ms = 1500;
  double velodyne_delay_ms = 110;
  double xsens_delay_ms = 5;
  double camera_delay_ms = 80;
  double output_rate_hz = 50;  // predicted output between GNSS epochs; 0 = epochs only
  double hold_max_s = 10;      // IMU/motion-model hold before "no solution"
  // WLS options, as `canyon solve` takes them: constellation letters from GRECJ, mask.
  std::string systems = "GRECJ";
  double elevation_mask_deg = 10;
  // Seed-A parameter file (tools/lib/lidar_aiding.h: lidar, nlos, weighting, extrinsic); empty =
  // the built-in defaults. Used by the CR-WLS rung (a Velodyne and an Xsens source configured).
  std::string seeda_config;
  // The IMU fusion rung (core/fusion: sliding window, IMU preintegration, the GNSS rung's fixes as
  // position factors) on top of the GNSS rungs, with dead reckoning through GNSS loss. Needs an
  // Xsens source.
  bool fusion = false;
  double fusion_max_dead_reckoning_s = 30;
  // Seed A's LiDAR-inertial odometry (core/fusion/lio.h) on the LiDAR worker, fed back by the
  // CR-WLS fixes (claim 4): the CR-WLS rung publishes the LIO's position, and dead-reckons on it
  // through GNSS loss. Needs the CR-WLS rung (a Velodyne and an Xsens source).
  bool lio = false;
  // Seed A's first embodiment as the RTK rung (core/fusion/rtk_lio.h, `canyon solve --mode
  // rtk-lio --rtk-lio-classes window`): RTK-NE with the LIO's map landmarks as auxiliary
  // satellites in the float, its fixes (and floats) fed back to the LIO on the LiDAR worker, the
  // LIO's dead reckoning when RTK has none. Needs a base, a Velodyne and an Xsens source; the LIO
  // then takes its GNSS from this rung alone (estimator.lio, CR-WLS feeding it, stays off).
  bool rtk_lio = false;
  // Seed B without the camera as the top rung (core/fusion/rtk_ig_stage.h, `canyon solve --mode
  // rtk-ig`): the per-epoch front half (WLS, SDs, IMU preintegration) on the estimator thread,
  // the window (DD code / carrier / Doppler factors, ambiguities, LAMBDA) on a worker thread of
  // its own. Real time: the epoch publishes the worker's newest solution moved by the IMU to the
  // epoch, with its age, when it is at most rtk_ig_max_age_s old; else the ladder steps down
  // (RTK-NE / RTK / WLS). Needs a base and an Xsens source; not with rtk_lio or lio.
  bool rtk_ig = false;
  double rtk_ig_max_age_s = 2.5;
  double lidar_timeout_s = 2;  // no LiDAR scan for this long: CR-WLS steps aside for WLS
  // The sky camera in the CR-WLS rung (nlos_source camera|fused need a camera: sources.cameras
  // entry "sky", or a fisheye/ folder with images.csv in the replay folder). Its frames are
  // segmented on a worker thread; an epoch uses the newest mask not later than it within
  // camera_max_mask_age_s, else LiDAR only (counted in Health).
  NlosSource nlos_source = NlosSource::kLidar;
  SkySegmenterKind camera_segmenter = SkySegmenterKind::kUnet;
  std::string camera_model_path = "/usr/share/canyon/models/skyseg_unet.onnx";  // U-net ONNX
  // The camera model and mount (the keys of a scenario's fisheye section); "" = the
  // scenario.yaml of the replay folder (canyon sim's).
  std::string camera_fisheye;
  double camera_max_mask_age_s = 0.6;
  // Real time: a frame that waited longer than this for the worker is dropped (it arrived
  // while the worker was busy); a segmentation over it is counted.
  double camera_budget_ms = 100;
  // The RTK rung (a base source: RTCM3 over NTRIP/serial, base.obs in a replay folder).
  // Its fix is published down to this quality; below it the ladder steps down.
  RtkAccept rtk_accept = RtkAccept::kDgnss;
  double rtk_max_base_age_s = 10;  // older base data: the rung steps down ("base: no data")
  double rtk_ratio_threshold = 3;  // LAMBDA ratio test
  double rtk_elevation_mask_deg = 15;
  // Zenith code sigma of the RTK model at high C/N0: ~1 m mass-market antennas in a street (the
  // default: canyond's receivers), 0.3 m geodetic receivers (RTKLIB's default).
  double rtk_code_sigma_m = 1.0;
  // Base antenna position (WGS84 geodetic); all three 0 = from the base stream (RTCM 1005/1006,
  // the base RINEX header).
  double base_lat_deg = 0;
  double base_lon_deg = 0;
  double base_height_m = 0;
  bool operator==(const EstimatorOptions&) const = default;
};

struct DdsOutputOptions {
  bool enabled = true;
  double domain_id = 0;
  std::string config_path;  // Cyclone DDS XML (CYCLONEDDS_URI); empty = Cyclone's defaults
  bool satellite_status = true;
  double health_rate_hz = 1;
  // Before starting, wait up to this long for a NavSolution subscriber (0 = no wait): replays
  // shown with `canyon listen`, whose first samples would go out before discovery.
  double wait_for_readers_s = 0;
  bool operator==(const DdsOutputOptions&) const = default;
};

struct CanOutputOptions {
  bool enabled = false;
  // socket: SocketCAN on `bus`. candump: `candump -L` lines "(sec.usec) <bus> ID#DATA" appended
  // to candump_path, the same frames at the same cycle (a bench replay without CAN hardware).
  std::string sink = "socket";
  std::string candump_path;
  std::string bus = "can0";  // the interface, or the bus name written in a candump log
  bool fd = false;           // CAN FD frames (the payloads still fit classic 8-byte frames)
  bool extended_ids = false;
  double rate_hz = 10;
  double position_id = 0x300;
  double altitude_id = 0x301;
  double velocity_id = 0x302;
  double accuracy_id = 0x303;
  double status_id = 0x304;
  double integrity_id = 0x305;
  bool operator==(const CanOutputOptions&) const = default;
};

struct NmeaOutputOptions {
  bool enabled = false;
  // serial:/dev/ttyS1 | tcp:<bind address>:<port> | pty:<symlink path> | file:<path>
  std::string target = "tcp:127.0.0.1:10110";
  double baud = 9600;
  // Geoid grid (GTX) for GGA: altitude above mean sea level = ellipsoidal height - N, field 11 =
  // N. The default is EGM96 from Debian's proj-data; a missing or broken file is a start-up
  // error. "" = no geoid model: a start-up warning, and GGA carries the ellipsoidal height as
  // the altitude with a separation of 0.
  std::string geoid_path = "/usr/share/proj/egm96_15.gtx";
  bool operator==(const NmeaOutputOptions&) const = default;
};

// Every output as one JSON object per line (daemon/runtime/output.h JsonLinesSink), appended to
// a file that SIGHUP reopens (log rotation).
struct JsonOutputOptions {
  bool enabled = false;
  std::string path;
  bool wall_times = false;  // publish/processing wall times (differ between runs)
  bool health = true;       // health snapshots too
  bool operator==(const JsonOutputOptions&) const = default;
};

struct OutputsOptions {
  DdsOutputOptions dds;
  CanOutputOptions can;
  NmeaOutputOptions nmea;
  JsonOutputOptions json;
  bool operator==(const OutputsOptions&) const = default;
};

struct LoggingOptions {
  std::string level = "info";   // trace | debug | info | warn | error | critical | off
  double rate_limit_per_s = 1;  // estimator-loop messages per call site and second
  double rate_limit_burst = 5;  // messages a call site may send at once before limiting
  bool operator==(const LoggingOptions&) const = default;
};

enum class SchedPolicy { kOther, kFifo };
std::string_view to_string(SchedPolicy policy);

struct ThreadOptions {
  SchedPolicy policy = SchedPolicy::kOther;
  double priority = 0;  // SCHED_FIFO priority 1..99; 0 with policy other
  double cpu = -1;      // CPU to pin to; -1 = any
  bool operator==(const ThreadOptions&) const = default;
};

struct ThreadsOptions {
  // lidar: the LiDAR worker (seed A's scan odometry, 30-80 % of a core at 10 Hz).
  ThreadOptions ubx, rtcm3, velodyne, xsens, camera, estimator, publisher, lidar;
  // mlockall at start-up: no page fault on an epoch (needs LimitMEMLOCK=infinity or
  // CAP_IPC_LOCK; otherwise a warning and canyond runs unlocked).
  bool lock_memory = true;
  bool operator==(const ThreadsOptions&) const = default;
};

// integrity.overbound_table's values besides a file name: the table compiled into canyon (the
// default) and no table (the weights alone; "" means the same).
inline constexpr std::string_view kOverboundTableDefault = "default";
inline constexpr std::string_view kOverboundTableNone = "none";
// The default table: config/integrity/overbound_sim_canyon1_lidar_classes.csv, compiled in at
// build time (config/CMakeLists.txt), so that canyond and canyon solve need no file for it. Its
// "all" rows (every signal of the simulated canyon 1, whatever its class) serve the fixes
// without NLOS aiding, its LOS / CNLOS / FNLOS / UNKNOWN rows (by the classes canyon's own CR-WLS
// gave there) the aided ones (IntegrityOptions::nominal).
std::string_view default_overbound_table_file();  // the CSV's path in the source tree
std::string_view default_overbound_table_csv();   // its text
// The table an integrity.overbound_table value names: "default" the compiled-in one, "none" or ""
// none (empty), anything else a file (load_overbound_table). false with the reason.
bool resolve_overbound_table(const std::string& value, OverboundTable* out, std::string* error);
// The integrity defaults canyond and canyon solve share: IntegrityOptions' numbers, the default
// table as the nominal error model and inflate_covariance on (the published covariance at least
// the table's: a sigma the street's errors respect, not the weights' alone).
const IntegrityOptions& default_integrity_options();

struct DaemonConfig {
  SourcesOptions sources;
  EstimatorOptions estimator;
  // Protection levels and the alert (core/integrity/protection_level.h), section `integrity`.
  // integrity.overbound_table ("default", "none" or a CSV such as
  // config/integrity/overbound_*.csv) is resolved into integrity.nominal at load.
  IntegrityOptions integrity = default_integrity_options();
  std::string integrity_overbound_table{kOverboundTableDefault};
  OutputsOptions outputs;
  LoggingOptions logging;
  ThreadsOptions threads;
  bool operator==(const DaemonConfig&) const = default;
};

// Parameter tables (key, unit, range, default meaning) for every numeric option.
std::span<const ParamSpec<UbxSourceOptions>> ubx_source_params();
std::span<const ParamSpec<Rtcm3SourceOptions>> rtcm3_source_params();
std::span<const ParamSpec<VelodyneSourceOptions>> velodyne_source_params();
std::span<const ParamSpec<XsensSourceOptions>> xsens_source_params();
std::span<const ParamSpec<CameraSourceOptions>> camera_source_params();
std::span<const ParamSpec<EstimatorOptions>> estimator_params();
std::span<const ParamSpec<DdsOutputOptions>> dds_output_params();
std::span<const ParamSpec<CanOutputOptions>> can_output_params();
std::span<const ParamSpec<NmeaOutputOptions>> nmea_output_params();
std::span<const ParamSpec<LoggingOptions>> logging_params();
std::span<const ParamSpec<ThreadOptions>> thread_params();

// Parses YAML text. `origin` (the file name) starts every error message, followed by the line
// and column, the full key path, the offending value and what is allowed, e.g.
//   canyond.yaml:14:14: outputs.can.rate_hz: 500 outside [1, 100] Hz
// Unknown keys are errors. An empty document gives the defaults.
Result<DaemonConfig> parse_daemon_config(std::string_view yaml_text, std::string_view origin);
// Reads and parses a file.
Result<DaemonConfig> load_daemon_config(const std::string& path);

// Reads an overbound table (config/integrity/overbound_*.csv; a regular file of at most 1 MiB):
// false with the reason (unreadable, or the parser's "line N: ...").
bool load_overbound_table(const std::string& path, OverboundTable* out, std::string* error);

// The effective configuration as YAML with every key (defaults included), each number commented
// with its unit and range; parse_daemon_config() reads it back to an equal DaemonConfig.
std::string format_daemon_config(const DaemonConfig& config);

}  // namespace canyon
