// NMEA and JSON-lines output sinks.
#include "daemon/runtime/output.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "config/output_meta.h"
#include "core/geo/geodesy.h"
#include "drivers/common/json_line.h"

namespace canyon::runtime {

std::string_view to_string(OutputKind kind) {
  switch (kind) {
    case OutputKind::kFix:
      return "fix";
    case OutputKind::kHold:
      return "hold";
    case OutputKind::kPredicted:
      return "predicted";
    case OutputKind::kNoSolution:
      return "no_solution";
  }
  return "?";
}

std::string_view to_string(NoFixReason reason) {
  switch (reason) {
    case NoFixReason::kNone:
      return "none";
    case NoFixReason::kStagesFailed:
      return "stages_failed";
    case NoFixReason::kHoldExpired:
      return "hold_expired";
    case NoFixReason::kNoPreviousFix:
      return "no_previous_fix";
    case NoFixReason::kGnssOutage:
      return "gnss_outage";
    case NoFixReason::kNonFinite:
      return "non_finite";
  }
  return "?";
}

void NmeaSink::on_solution(const PublishedSolution& s) {
  if (s.kind == OutputKind::kPredicted && !predicted_) return;
  const std::string text = format_nmea_output(s, geoid_);
  std::fwrite(text.data(), 1, text.size(), out_);
}

std::string format_nmea_output(const PublishedSolution& s, const geo::GeoidGrid* geoid) {
  std::string text;
  if (s.kind == OutputKind::kNoSolution) {
    PositionSolution none = s.solution;
    if (none.status == SolutionStatus::kOk) none.status = SolutionStatus::kNoObservations;
    text = format_gga(none, NmeaOptions{});
    std::string body = "PCNYN," + std::to_string(s.solution.t.week()) + ",";
    char tow[32];
    std::snprintf(tow, sizeof(tow), "%.3f", s.solution.t.tow_s());
    body += tow;
    body += ",NOFIX,";
    body += to_string(s.reason);
    if (s.reason == NoFixReason::kStagesFailed) {
      body += ":";
      body += to_string(s.stage_status);
    }
    text += nmea_sentence(body);
  } else {
    NmeaOptions options;
    // GGA quality from the solution's: 4 RTK fixed, 5 float, 2 DGNSS, 1 single; 6 = estimated
    // (dead reckoning): a propagated, not measured, fix.
    options.fix_quality = s.predicted ? 6 : gga_quality(published_quality(s.solution));
    options.geoid = geoid;
    text = format_nmea_epoch(s.solution, options);
    const IntegrityInfo& in = s.integrity;
    const char* word = in.status == IntegrityStatus::kOk ? "OK"
                       : in.status == IntegrityStatus::kAlert
                           ? (in.separation_fault ? "FAULT" : "ALERT")
                           : "UNAVAIL";
    char body[96];
    const double tow = std::isfinite(s.solution.t.tow_s()) ? s.solution.t.tow_s() : 0.0;
    if (in.status == IntegrityStatus::kUnavailable) {
      std::snprintf(body, sizeof(body), "PCNYI,%d,%.3f,%s,,", s.solution.t.week(), tow, word);
    } else {
      std::snprintf(body, sizeof(body), "PCNYI,%d,%.3f,%s,%.2f,%.2f", s.solution.t.week(), tow,
                    word, std::clamp(in.hpl_m, 0.0, 99999.99), std::clamp(in.vpl_m, 0.0, 99999.99));
    }
    text += nmea_sentence(body);
  }
  return text;
}

void JsonLinesSink::on_solution(const PublishedSolution& s) {
  const PositionSolution& sol = s.solution;
  JsonLine j;
  j.field("type", "solution")
      .field("seq", s.seq)
      .field("kind", to_string(s.kind))
      .field("step", s.step_name)
      .field("predicted", s.predicted)
      .field("week", sol.t.week())
      .field("tow_s", sol.t.tow_s())
      .field("rx_ns", s.rx_mono_ns)
      .field("due_ns", s.due_mono_ns);
  j.field("quality", to_string(s.predicted ? sol.quality : published_quality(sol)));
  if (!sol.reason.empty()) j.field("why", sol.reason.view());
  if (s.kind == OutputKind::kNoSolution) {
    j.field("reason", to_string(s.reason));
    if (s.reason == NoFixReason::kStagesFailed) j.field("stage_status", to_string(s.stage_status));
  } else {
    const Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
    j.field("x_m", sol.ecef_m.x())
        .field("y_m", sol.ecef_m.y())
        .field("z_m", sol.ecef_m.z())
        .field("lat_deg", llh.x() * 180.0 / M_PI)
        .field("lon_deg", llh.y() * 180.0 / M_PI)
        .field("h_m", llh.z())
        .field("vx_m_s", sol.vel_ecef_m_s.x())
        .field("vy_m_s", sol.vel_ecef_m_s.y())
        .field("vz_m_s", sol.vel_ecef_m_s.z())
        .field("sd_e_m", std::sqrt(std::max(0.0, sol.cov_enu_m2(0, 0))))
        .field("sd_n_m", std::sqrt(std::max(0.0, sol.cov_enu_m2(1, 1))))
        .field("sd_u_m", std::sqrt(std::max(0.0, sol.cov_enu_m2(2, 2))))
        .field("n_used", sol.n_used)
        .field("n_tracked", static_cast<std::uint64_t>(satellites_tracked(sol)))
        .field("n_aiding_rows", sol.n_aiding_rows)
        .field("hdop", sol.hdop)
        .field("prediction_s", s.prediction_s)
        .field("lidar", s.used_lidar)
        .field("imu", s.used_imu)
        .field("hpl_m", s.integrity.hpl_m)
        .field("vpl_m", s.integrity.vpl_m)
        .field("pl_method", to_string(s.integrity.method));
    if (sol.rtk.valid) {
      j.field("rtk_ratio", sol.rtk.ratio)
          .field("rtk_age_s", sol.rtk.age_s)
          .field("rtk_fixed", sol.rtk.n_fixed)
          .field("rtk_ambiguities", sol.rtk.n_ambiguities);
    }
  }
  j.field("integrity", to_string(s.integrity.status));
  if (!s.integrity.text.empty()) j.field("integrity_why", s.integrity.text.view());
  if (wall_times_) {
    j.field("publish_ns", s.publish_mono_ns).field("processing_ns", s.processing_ns);
  }
  const std::string line = j.str();
  std::fwrite(line.data(), 1, line.size(), out_);
  std::fputc('\n', out_);
}

void JsonLinesSink::on_health(const HealthSnapshot& h) {
  if (!health_) return;
  JsonLine j;
  j.field("type", "health")
      .field("t_ns", h.t_mono_ns)
      .field("epochs", h.epochs)
      .field("fixes", h.fixes)
      .field("holds", h.holds)
      .field("predictions", h.predictions)
      .field("no_solutions", h.no_solutions)
      .field("deadline_misses", h.deadline_misses)
      .field("latency_samples", h.latency_samples)
      .field("latency_p50_ms", h.latency_p50_ms)
      .field("latency_p99_ms", h.latency_p99_ms)
      .field("processing_p50_ms", h.processing_p50_ms)
      .field("processing_p99_ms", h.processing_p99_ms)
      .field("step", h.step_name)
      .field("iono", to_string(h.iono_source))
      .field("heartbeat", h.heartbeat)
      .field("publish_drops", h.publish_drops);
  if (h.lidar_worker.active) {
    const LidarWorkerHealth& w = h.lidar_worker;
    j.begin_object("lidar_worker")
        .field("queue_depth", w.queue_depth)
        .field("scans_processed", w.scans_processed)
        .field("scans_dropped", w.scans_dropped)
        .field("scan_p50_ms", w.scan_p50_ms)
        .field("scan_p99_ms", w.scan_p99_ms)
        .field("scan_max_ms", w.scan_max_ms)
        .field("late_map_epochs", w.late_map_epochs)
        .field("late_map_old", w.late_map_old)
        .field("late_map_fallback", w.late_map_fallback)
        .end_object();
  }
  if (h.camera.active) {
    const CameraWorkerHealth& c = h.camera;
    j.begin_object("camera")
        .field("frames_received", c.frames_received)
        .field("frames_segmented", c.frames_segmented)
        .field("frames_dropped", c.frames_dropped)
        .field("frames_over_budget", c.frames_over_budget)
        .field("frame_errors", c.frame_errors)
        .field("segment_p50_ms", c.segment_p50_ms)
        .field("segment_p99_ms", c.segment_p99_ms)
        .field("segment_max_ms", c.segment_max_ms)
        .field("epochs_with_mask", c.epochs_with_mask)
        .field("epochs_lidar_only", c.epochs_lidar_only)
        .field("epochs_no_mask", c.epochs_no_mask)
        .field("epochs_mask_too_old", c.epochs_mask_too_old)
        .field("epochs_no_attitude", c.epochs_no_attitude)
        .field("masks_unused", c.masks_unused)
        .end_object();
  }
  j.begin_array("sources");
  for (int i = 0; i < h.n_sources; ++i) {
    const SourceHealth& s = h.sources[i];
    j.begin_object()
        .field("name", s.name_view())
        .field("rate_hz", s.rate_hz)
        .field("messages", s.messages)
        .field("bytes", s.bytes)
        .field("parse_errors", s.parse_errors)
        .field("unknown", s.unknown)
        .field("skipped_bytes", s.skipped_bytes)
        .field("read_errors", s.read_errors)
        .field("queue_depth", s.queue_depth)
        .field("drops", s.drops)
        .field("late", s.late)
        .field("clock_backsteps", s.clock_backsteps)
        .field("clock_jumps", s.clock_jumps)
        .field("out_of_order", s.out_of_order)
        .field("silent_s", s.silent_s)
        .field("ended", s.ended)
        .field("last_error", s.last_error_view())
        .end_object();
  }
  j.end_array();
  j.begin_array("outputs");
  for (int i = 0; i < h.n_outputs; ++i) {
    const OutputHealth& o = h.outputs[i];
    j.begin_object()
        .field("name", o.name_view())
        .field("target", o.target_view())
        .field("cycles", o.cycles)
        .field("sent", o.sent)
        .field("queue_full", o.queue_full)
        .field("other_errors", o.other_errors)
        .field("last_error", o.last_error_view())
        .end_object();
  }
  j.end_array();
  const std::string line = j.str();
  std::fwrite(line.data(), 1, line.size(), out_);
  std::fputc('\n', out_);
}

}  // namespace canyon::runtime
