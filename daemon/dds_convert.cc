// PositionSolution / health -> IDL-generated samples, with every non-finite value mapped to a
// cleared *_valid flag and 0.
#include "daemon/dds_convert.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>

#include "core/geo/geodesy.h"

namespace canyon {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

bool all_finite(const Eigen::MatrixXd& m) { return m.allFinite(); }

void upper_triangle(const Eigen::Matrix3d& m, double out[6]) {
  out[0] = m(0, 0);
  out[1] = m(0, 1);
  out[2] = m(0, 2);
  out[3] = m(1, 1);
  out[4] = m(1, 2);
  out[5] = m(2, 2);
}

canyon_SolutionStatus to_dds(SolutionStatus s) {
  switch (s) {
    case SolutionStatus::kOk:
      return canyon_STATUS_OK;
    case SolutionStatus::kNoObservations:
      return canyon_STATUS_NO_OBSERVATIONS;
    case SolutionStatus::kTooFewSignals:
      return canyon_STATUS_TOO_FEW_SIGNALS;
    case SolutionStatus::kNotConverged:
      return canyon_STATUS_NOT_CONVERGED;
    case SolutionStatus::kSingular:
      return canyon_STATUS_SINGULAR;
  }
  return canyon_STATUS_NOT_CONVERGED;
}

canyon_LosClass to_dds(LosClass c) {
  switch (c) {
    case LosClass::kUnknown:
      return canyon_LOS_UNKNOWN;
    case LosClass::kLos:
      return canyon_LOS_LOS;
    case LosClass::kMultipath:
      return canyon_LOS_MULTIPATH;
    case LosClass::kNlos:
      return canyon_LOS_NLOS;
    case LosClass::kCnlos:
      return canyon_LOS_CNLOS;
    case LosClass::kFnlos:
      return canyon_LOS_FNLOS;
  }
  return canyon_LOS_UNKNOWN;
}

float to_float(double v) {
  double f = 0.0;
  finite_or_zero(v, &f);
  return static_cast<float>(f);
}

// A bounded IDL string (char[N + 1]): the text cut to fit, NUL-terminated.
template <std::size_t N>
void copy_bounded(std::string_view text, char (&out)[N]) {
  const std::size_t len = std::min(text.size(), N - 1);
  std::memcpy(out, text.data(), len);
  out[len] = '\0';
}

}  // namespace

void to_dds(const PositionSolution& sol, const OutputMeta& meta, std::uint32_t seq_no,
            std::int64_t publish_mono_ns, canyon_NavSolution* out) {
  *out = canyon_NavSolution{};
  out->seq_no = seq_no;
  out->gpst_ns = sol.t.ns;
  const int week = sol.t.week();
  out->gps_week = static_cast<std::uint16_t>(std::clamp(week, 0, 65535));
  finite_or_zero(sol.t.tow_s(), &out->tow_s);
  out->rx_mono_ns = meta.rx_mono_ns;
  out->publish_mono_ns = publish_mono_ns;
  out->mode = static_cast<canyon_EstimatorMode>(meta.mode);
  out->predicted = meta.predicted;
  out->solution_status = to_dds(sol.status);
  out->sats_used = static_cast<std::uint8_t>(std::clamp(sol.n_used, 0, 255));
  out->sats_tracked = static_cast<std::uint8_t>(std::clamp(meta.sats_tracked, 0, 255));

  const bool fix = sol.status == SolutionStatus::kOk && sol.ecef_m.allFinite() &&
                   sol.ecef_m.norm() > 1.0;  // the zero vector is "never solved", not a fix
  out->fix_type = !fix ? canyon_FIX_NONE
                  : meta.predicted
                      ? canyon_FIX_PREDICTED
                      : static_cast<canyon_FixType>(fix_type_code(published_quality(sol)));
  out->quality = static_cast<canyon_NavQuality>(fix ? published_quality(sol) : NavQuality::kNone);
  copy_bounded(sol.reason.view(), out->reason);
  copy_bounded(meta.integrity.text.view(), out->integrity_text);
  switch (meta.integrity.status) {
    case IntegrityStatus::kUnavailable:
      out->integrity = canyon_INTEGRITY_UNAVAILABLE;
      break;
    case IntegrityStatus::kOk:
      out->integrity = canyon_INTEGRITY_OK;
      break;
    case IntegrityStatus::kAlert:
      out->integrity = canyon_INTEGRITY_ALERT;
      break;
  }
  out->base_station_id = -1;
  if (fix && sol.rtk.valid) {
    out->rtk_valid = true;
    out->rtk_ratio = to_float(sol.rtk.ratio);
    out->rtk_age_s = to_float(sol.rtk.age_s);
    out->rtk_fixed_ambiguities = static_cast<std::uint8_t>(std::clamp(sol.rtk.n_fixed, 0, 255));
    out->rtk_ambiguities = static_cast<std::uint8_t>(std::clamp(sol.rtk.n_ambiguities, 0, 255));
    out->base_station_id = sol.rtk.base_station_id;
  }
  if (!fix) return;

  out->position_valid = true;
  for (int i = 0; i < 3; ++i) out->ecef_m[i] = sol.ecef_m[i];
  const Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
  out->lat_deg = llh[0] * kRadToDeg;
  out->lon_deg = llh[1] * kRadToDeg;
  out->height_m = llh[2];
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh[0], llh[1]);

  if (all_finite(sol.cov_enu_m2) && sol.cov_enu_m2.diagonal().minCoeff() >= 0.0) {
    out->covariance_valid = true;
    upper_triangle(sol.cov_enu_m2, out->pos_cov_enu_m2);
  }
  if (sol.has_velocity && sol.vel_ecef_m_s.allFinite()) {
    out->velocity_valid = true;
    const Eigen::Vector3d v = r * sol.vel_ecef_m_s;
    for (int i = 0; i < 3; ++i) out->vel_enu_m_s[i] = v[i];
    if (all_finite(sol.vel_cov_ecef_m2_s2)) {
      upper_triangle(r * sol.vel_cov_ecef_m2_s2 * r.transpose(), out->vel_cov_enu_m2_s2);
    }
  }
  finite_or_zero(sol.gdop, &out->gdop);
  finite_or_zero(sol.pdop, &out->pdop);
  finite_or_zero(sol.hdop, &out->hdop);
  finite_or_zero(sol.vdop, &out->vdop);
  // Protection levels from the integrity monitor; 0 and not valid when it had none.
  out->protection_valid = meta.integrity.status != IntegrityStatus::kUnavailable &&
                          std::isfinite(meta.integrity.hpl_m) &&
                          std::isfinite(meta.integrity.vpl_m);
  out->hpl_m = out->protection_valid ? meta.integrity.hpl_m : 0.0;
  out->vpl_m = out->protection_valid ? meta.integrity.vpl_m : 0.0;
}

std::size_t to_dds(const PositionSolution& sol, std::uint32_t seq_no, canyon_SatelliteStatus* out) {
  out->seq_no = seq_no;
  out->gpst_ns = sol.t.ns;
  const std::size_t n = std::min(sol.sats.size(), kMaxDdsSatellites);
  out->satellites._maximum = static_cast<std::uint32_t>(kMaxDdsSatellites);
  out->satellites._length = static_cast<std::uint32_t>(n);
  out->satellites._release = false;
  for (std::size_t i = 0; i < n; ++i) {
    const SatReport& s = sol.sats[i];
    canyon_SatelliteEntry& e = out->satellites._buffer[i];
    e = canyon_SatelliteEntry{};
    e.system = s.kind == SatKind::kLandmark ? 'L' : constellation_letter(s.sat.sys);
    e.prn = s.sat.prn;
    e.elevation_deg = to_float(s.el_rad * kRadToDeg);
    e.azimuth_deg = to_float(s.az_rad * kRadToDeg);
    e.cn0_dbhz = to_float(s.cn0_dbhz);
    e.los_class = to_dds(s.los_class);
    double delay = 0.0;
    e.delay_valid = finite_or_zero(s.nlos_delay_m, &delay);
    e.nlos_delay_m = static_cast<float>(delay);
    double residual = 0.0;
    e.residual_valid = finite_or_zero(s.residual_m, &residual);
    e.residual_m = static_cast<float>(residual);
    e.weight = to_float(s.weight);
    e.used = s.used;
    e.reason = static_cast<std::uint8_t>(s.reason);
    e.class_sensor = static_cast<std::uint8_t>(s.class_sensor);
    e.kind = static_cast<std::uint8_t>(s.kind);
  }
  return sol.sats.size() - n;
}

void to_dds(const HealthSnapshot& h, std::uint32_t seq_no, std::int64_t publish_mono_ns,
            canyon_Health* out) {
  out->seq_no = seq_no;
  out->publish_mono_ns = publish_mono_ns;
  const std::size_t n = std::min(h.sources.size(), kMaxDdsSources);
  out->sources._maximum = static_cast<std::uint32_t>(kMaxDdsSources);
  out->sources._length = static_cast<std::uint32_t>(n);
  out->sources._release = false;
  for (std::size_t i = 0; i < n; ++i) {
    const SourceHealthSnapshot& s = h.sources[i];
    canyon_SourceHealth& e = out->sources._buffer[i];
    e = canyon_SourceHealth{};
    copy_bounded(s.name, e.name);
    e.connected = s.connected;
    e.rate_hz = to_float(s.rate_hz);
    e.bytes = s.bytes;
    e.messages = s.messages;
    e.parse_errors = s.parse_errors;
    e.queue_depth = s.queue_depth;
    e.queue_drops = s.queue_drops;
    e.late_inputs = s.late_inputs;
    e.unknown = s.unknown;
    e.skipped_bytes = s.skipped_bytes;
    e.read_errors = s.read_errors;
    e.clock_backsteps = s.clock_backsteps;
    e.clock_jumps = s.clock_jumps;
    e.out_of_order = s.out_of_order;
    e.silent_s = to_float(s.silent_s);
    copy_bounded(s.last_error, e.last_error);
  }
  out->epochs_processed = h.epochs_processed;
  out->deadline_misses = h.deadline_misses;
  out->latency_p50_ms = to_float(h.latency_p50_ms);
  out->latency_p99_ms = to_float(h.latency_p99_ms);
  out->processing_max_ms = to_float(h.processing_max_ms);
  out->mode = static_cast<canyon_EstimatorMode>(h.mode);
  out->publish_drops = h.publish_drops;
  out->processing_p50_ms = to_float(h.processing_p50_ms);
  out->processing_p99_ms = to_float(h.processing_p99_ms);
  const runtime::LidarWorkerHealth& w = h.lidar_worker;
  canyon_LidarWorkerHealth& o = out->lidar_worker;
  o = canyon_LidarWorkerHealth{};
  o.active = w.active;
  o.queue_depth = static_cast<std::uint32_t>(w.queue_depth);
  o.scans_processed = w.scans_processed;
  o.scans_dropped = w.scans_dropped;
  o.scan_p50_ms = to_float(w.scan_p50_ms);
  o.scan_p99_ms = to_float(w.scan_p99_ms);
  o.scan_max_ms = to_float(w.scan_max_ms);
  o.late_map_epochs = w.late_map_epochs;
  o.late_map_old = w.late_map_old;
  o.late_map_fallback = w.late_map_fallback;
  out->iono = static_cast<canyon_IonoSource>(h.iono);
  const std::size_t n_out = std::min(h.outputs.size(), kMaxDdsOutputs);
  out->outputs._maximum = static_cast<std::uint32_t>(kMaxDdsOutputs);
  out->outputs._length = static_cast<std::uint32_t>(n_out);
  out->outputs._release = false;
  for (std::size_t i = 0; i < n_out; ++i) {
    const runtime::OutputHealth& in = h.outputs[i];
    canyon_OutputHealth& e = out->outputs._buffer[i];
    e = canyon_OutputHealth{};
    copy_bounded(in.name_view(), e.name);
    copy_bounded(in.target_view(), e.target);
    e.cycles = in.cycles;
    e.sent = in.sent;
    e.queue_full = in.queue_full;
    e.other_errors = in.other_errors;
    copy_bounded(in.last_error_view(), e.last_error);
  }
}

}  // namespace canyon
