// `canyon listen`: DDS samples -> JSON lines on stdout (one per sample, flushed per line).
#include "tools/canyon/listen_cmd.h"

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "core/nlos/camera_nlos.h"
#include "daemon/dds_listener.h"
#include "drivers/common/json_line.h"

namespace canyon {
namespace {

struct ListenArgs {
  std::vector<std::string> topics{"nav"};
  int count = 0;  // 0 = until interrupted
  int domain_id = 0;
  std::string config_path;
  double timeout_s = 0;  // 0 = wait for ever
};

const char* fix_name(canyon_FixType f) {
  switch (f) {
    case canyon_FIX_NONE:
      return "none";
    case canyon_FIX_SPP:
      return "spp";
    case canyon_FIX_DGNSS:
      return "dgnss";
    case canyon_FIX_RTK_FLOAT:
      return "rtk_float";
    case canyon_FIX_RTK_FIXED:
      return "rtk_fixed";
    case canyon_FIX_PREDICTED:
      return "predicted";
  }
  return "unknown";
}

const char* mode_name(canyon_EstimatorMode m) {
  switch (m) {
    case canyon_MODE_NONE:
      return "none";
    case canyon_MODE_CR_WLS:
      return "cr_wls";
    case canyon_MODE_WLS:
      return "wls";
    case canyon_MODE_IMU_HOLD:
      return "imu_hold";
    case canyon_MODE_MOTION_HOLD:
      return "motion_hold";
    case canyon_MODE_RTK:
      return "rtk";
  }
  return "unknown";
}

const char* status_name(canyon_SolutionStatus s) {
  switch (s) {
    case canyon_STATUS_OK:
      return "ok";
    case canyon_STATUS_NO_OBSERVATIONS:
      return "no_observations";
    case canyon_STATUS_TOO_FEW_SIGNALS:
      return "too_few_signals";
    case canyon_STATUS_NOT_CONVERGED:
      return "not_converged";
    case canyon_STATUS_SINGULAR:
      return "singular";
  }
  return "unknown";
}

const char* quality_name(canyon_NavQuality q) {
  // The same strings as canyon::to_string(NavQuality) (the JSON lines' "quality").
  return to_string(static_cast<NavQuality>(q)).data();
}

const char* los_name(canyon_LosClass c) {
  switch (c) {
    case canyon_LOS_UNKNOWN:
      return "unknown";
    case canyon_LOS_LOS:
      return "los";
    case canyon_LOS_CNLOS:
      return "cnlos";
    case canyon_LOS_FNLOS:
      return "fnlos";
    case canyon_LOS_MULTIPATH:
      return "multipath";
    case canyon_LOS_NLOS:
      return "nlos";
  }
  return "unknown";
}

void array(JsonLine& j, const char* key, const double* v, int n) {
  j.begin_array(key);
  for (int i = 0; i < n; ++i) j.value(v[i]);
  j.end_array();
}

std::string nav_json(const canyon_NavSolution& s) {
  JsonLine j;
  j.field("topic", kNavSolutionTopic)
      .field("seq_no", static_cast<std::uint64_t>(s.seq_no))
      .field("gpst_ns", static_cast<std::int64_t>(s.gpst_ns))
      .field("gps_week", static_cast<unsigned>(s.gps_week))
      .field("tow_s", s.tow_s)
      .field("rx_mono_ns", static_cast<std::int64_t>(s.rx_mono_ns))
      .field("publish_mono_ns", static_cast<std::int64_t>(s.publish_mono_ns))
      .field("fix_type", fix_name(s.fix_type))
      .field("mode", mode_name(s.mode))
      .field("solution_status", status_name(s.solution_status))
      .field("predicted", s.predicted)
      .field("position_valid", s.position_valid);
  array(j, "ecef_m", s.ecef_m, 3);
  j.field("lat_deg", s.lat_deg).field("lon_deg", s.lon_deg).field("height_m", s.height_m);
  j.field("velocity_valid", s.velocity_valid);
  array(j, "vel_enu_m_s", s.vel_enu_m_s, 3);
  j.field("covariance_valid", s.covariance_valid);
  array(j, "pos_cov_enu_m2", s.pos_cov_enu_m2, 6);
  array(j, "vel_cov_enu_m2_s2", s.vel_cov_enu_m2_s2, 6);
  j.field("sats_used", static_cast<unsigned>(s.sats_used))
      .field("sats_tracked", static_cast<unsigned>(s.sats_tracked))
      .field("gdop", s.gdop)
      .field("pdop", s.pdop)
      .field("hdop", s.hdop)
      .field("vdop", s.vdop)
      .field("protection_valid", s.protection_valid)
      .field("hpl_m", s.hpl_m)
      .field("vpl_m", s.vpl_m)
      .field("quality", quality_name(s.quality))
      .field("reason", static_cast<const char*>(s.reason))
      .field("rtk_valid", s.rtk_valid)
      .field("rtk_ratio", static_cast<double>(s.rtk_ratio))
      .field("rtk_age_s", static_cast<double>(s.rtk_age_s))
      .field("rtk_fixed_ambiguities", static_cast<unsigned>(s.rtk_fixed_ambiguities))
      .field("rtk_ambiguities", static_cast<unsigned>(s.rtk_ambiguities))
      .field("base_station_id", static_cast<int>(s.base_station_id))
      .field("integrity", s.integrity == canyon_INTEGRITY_OK      ? "ok"
                          : s.integrity == canyon_INTEGRITY_ALERT ? "alert"
                                                                  : "unavailable")
      .field("integrity_text", static_cast<const char*>(s.integrity_text));
  return j.str();
}

std::string sat_json(const canyon_SatelliteStatus& s) {
  JsonLine j;
  j.field("topic", kSatelliteStatusTopic)
      .field("seq_no", static_cast<std::uint64_t>(s.seq_no))
      .field("gpst_ns", static_cast<std::int64_t>(s.gpst_ns));
  j.begin_array("satellites");
  for (std::uint32_t i = 0; i < s.satellites._length; ++i) {
    const canyon_SatelliteEntry& e = s.satellites._buffer[i];
    char id[8];
    std::snprintf(id, sizeof(id), "%c%02u", e.system, static_cast<unsigned>(e.prn));
    j.begin_object()
        .field("sat", id)
        .field("elevation_deg", static_cast<double>(e.elevation_deg))
        .field("azimuth_deg", static_cast<double>(e.azimuth_deg))
        .field("cn0_dbhz", static_cast<double>(e.cn0_dbhz))
        .field("los_class", los_name(e.los_class))
        .field("delay_valid", e.delay_valid)
        .field("nlos_delay_m", static_cast<double>(e.nlos_delay_m))
        .field("residual_valid", e.residual_valid)
        .field("residual_m", static_cast<double>(e.residual_m))
        .field("weight", static_cast<double>(e.weight))
        .field("used", e.used)
        .field("reason", to_string(static_cast<SatReason>(e.reason)))
        .field("class_sensor", to_string(static_cast<NlosSensor>(e.class_sensor & 3u)))
        .field("kind", e.kind == 1 ? "landmark" : "satellite")
        .end_object();
  }
  j.end_array();
  return j.str();
}

std::string health_json(const canyon_Health& h) {
  JsonLine j;
  j.field("topic", kHealthTopic)
      .field("seq_no", static_cast<std::uint64_t>(h.seq_no))
      .field("publish_mono_ns", static_cast<std::int64_t>(h.publish_mono_ns));
  j.begin_array("sources");
  for (std::uint32_t i = 0; i < h.sources._length; ++i) {
    const canyon_SourceHealth& s = h.sources._buffer[i];
    j.begin_object()
        .field("name", s.name)
        .field("connected", s.connected)
        .field("rate_hz", static_cast<double>(s.rate_hz))
        .field("bytes", static_cast<std::uint64_t>(s.bytes))
        .field("messages", static_cast<std::uint64_t>(s.messages))
        .field("parse_errors", static_cast<std::uint64_t>(s.parse_errors))
        .field("queue_depth", static_cast<std::uint64_t>(s.queue_depth))
        .field("queue_drops", static_cast<std::uint64_t>(s.queue_drops))
        .field("late_inputs", static_cast<std::uint64_t>(s.late_inputs))
        .field("unknown", static_cast<std::uint64_t>(s.unknown))
        .field("skipped_bytes", static_cast<std::uint64_t>(s.skipped_bytes))
        .field("read_errors", static_cast<std::uint64_t>(s.read_errors))
        .field("clock_backsteps", static_cast<std::uint64_t>(s.clock_backsteps))
        .field("clock_jumps", static_cast<std::uint64_t>(s.clock_jumps))
        .field("out_of_order", static_cast<std::uint64_t>(s.out_of_order))
        .field("silent_s", static_cast<double>(s.silent_s))
        .field("last_error", std::string_view(s.last_error))
        .end_object();
  }
  j.end_array();
  j.field("epochs_processed", static_cast<std::uint64_t>(h.epochs_processed))
      .field("deadline_misses", static_cast<std::uint64_t>(h.deadline_misses))
      .field("latency_p50_ms", static_cast<double>(h.latency_p50_ms))
      .field("latency_p99_ms", static_cast<double>(h.latency_p99_ms))
      .field("processing_max_ms", static_cast<double>(h.processing_max_ms))
      .field("mode", mode_name(h.mode))
      .field("publish_drops", static_cast<std::uint64_t>(h.publish_drops))
      .field("processing_p50_ms", static_cast<double>(h.processing_p50_ms))
      .field("processing_p99_ms", static_cast<double>(h.processing_p99_ms));
  j.field("iono", to_string(static_cast<IonoSource>(h.iono)));
  j.begin_array("outputs");
  for (std::uint32_t i = 0; i < h.outputs._length; ++i) {
    const canyon_OutputHealth& o = h.outputs._buffer[i];
    j.begin_object()
        .field("name", std::string_view(o.name))
        .field("target", std::string_view(o.target))
        .field("cycles", static_cast<std::uint64_t>(o.cycles))
        .field("sent", static_cast<std::uint64_t>(o.sent))
        .field("queue_full", static_cast<std::uint64_t>(o.queue_full))
        .field("other_errors", static_cast<std::uint64_t>(o.other_errors))
        .field("last_error", std::string_view(o.last_error))
        .end_object();
  }
  j.end_array();
  const canyon_LidarWorkerHealth& w = h.lidar_worker;
  if (w.active) {
    j.begin_object("lidar_worker")
        .field("queue_depth", static_cast<std::uint64_t>(w.queue_depth))
        .field("scans_processed", static_cast<std::uint64_t>(w.scans_processed))
        .field("scans_dropped", static_cast<std::uint64_t>(w.scans_dropped))
        .field("scan_p50_ms", static_cast<double>(w.scan_p50_ms))
        .field("scan_p99_ms", static_cast<double>(w.scan_p99_ms))
        .field("scan_max_ms", static_cast<double>(w.scan_max_ms))
        .field("late_map_epochs", static_cast<std::uint64_t>(w.late_map_epochs))
        .field("late_map_old", static_cast<std::uint64_t>(w.late_map_old))
        .field("late_map_fallback", static_cast<std::uint64_t>(w.late_map_fallback))
        .end_object();
  }
  return j.str();
}

int run_listen(const ListenArgs& args) {
  DdsListenerOptions o;
  o.domain_id = args.domain_id;
  o.config_path = args.config_path;
  o.nav_solution = o.satellite_status = o.health = false;
  for (const std::string& t : args.topics) {
    if (t == "nav" || t == kNavSolutionTopic) o.nav_solution = true;
    if (t == "sat" || t == kSatelliteStatusTopic) o.satellite_status = true;
    if (t == "health" || t == kHealthTopic) o.health = true;
    if (t == "all") o.nav_solution = o.satellite_status = o.health = true;
  }
  auto listener = DdsListener::create(o);
  if (!listener) {
    std::fprintf(stderr, "canyon listen: %s\n", listener.error().message.c_str());
    return 1;
  }
  int printed = 0;
  auto print = [&](const std::string& line) {
    if (args.count > 0 && printed >= args.count) return;
    std::fputs(line.c_str(), stdout);
    std::fputc('\n', stdout);
    std::fflush(stdout);
    ++printed;
  };
  DdsSampleHandlers handlers;
  handlers.nav = [&](const canyon_NavSolution& s) { print(nav_json(s)); };
  handlers.satellites = [&](const canyon_SatelliteStatus& s) { print(sat_json(s)); };
  handlers.health = [&](const canyon_Health& h) { print(health_json(h)); };
  const auto start = std::chrono::steady_clock::now();
  while (args.count == 0 || printed < args.count) {
    auto n = (*listener)->poll(200, handlers);
    if (!n) {
      std::fprintf(stderr, "canyon listen: %s\n", n.error().message.c_str());
      return 1;
    }
    const double waited =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (args.timeout_s > 0 && waited > args.timeout_s) {
      std::fprintf(stderr, "canyon listen: timeout after %.1f s with %d of %d samples\n", waited,
                   printed, args.count);
      return 3;
    }
  }
  return 0;
}

}  // namespace

void add_listen_command(CLI::App& app) {
  auto args = std::make_shared<ListenArgs>();
  CLI::App* cmd = app.add_subcommand(
      "listen", "Subscribe to canyond's DDS topics and print each sample as a JSON line");
  cmd->add_option("--topic", args->topics,
                  "nav | sat | health | all (or the full topic name); repeatable")
      ->capture_default_str();
  cmd->add_option("--count", args->count, "Exit after N samples (0 = run until interrupted)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--domain", args->domain_id, "DDS domain id")->check(CLI::Range(0, 232));
  cmd->add_option("--dds-config", args->config_path,
                  "Cyclone DDS XML (default: CYCLONEDDS_URI or Cyclone's defaults)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--timeout", args->timeout_s,
                  "Give up (exit 3) after this many seconds without N samples (0 = never)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([args] {
    const int rc = run_listen(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
