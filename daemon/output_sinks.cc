// Runtime outputs -> DDS samples, CAN frames, NMEA sentences and JSON lines.
#include "daemon/output_sinks.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace canyon {

OutputMode output_mode(std::string_view step, bool used_imu) {
  if (step == "cr-wls" || step == "cr_wls") return OutputMode::kCrWls;
  if (step == "rtk" || step == "rtk-ne" || step == "rtk-lio" || step == "rtk-ig") {
    return OutputMode::kRtk;
  }
  if (step == "hold" || step == "predicted") {
    return used_imu ? OutputMode::kImuHold : OutputMode::kMotionHold;
  }
  if (step == "none" || step.empty()) return OutputMode::kNone;
  // Every other stage is a flavour of weighted least squares (wls, r-wls, wls-ne).
  return OutputMode::kWls;
}

OutputMeta output_meta(const runtime::PublishedSolution& s) {
  OutputMeta m;
  // A prediction between epochs carries the mode of the step it propagates (a CR-WLS fix
  // extrapolated is CR-WLS, flagged predicted), not "hold".
  const std::string_view step =
      s.kind == runtime::OutputKind::kPredicted ? s.mode_step : s.step_name;
  m.mode = s.kind == runtime::OutputKind::kNoSolution ? OutputMode::kNone
                                                      : output_mode(step, s.used_imu);
  m.predicted = s.predicted;
  m.rx_mono_ns = s.rx_mono_ns;
  m.sats_tracked = satellites_tracked(s.solution);
  m.integrity = s.integrity;
  return m;
}

// ---- DDS ----

void DdsSink::on_solution(const runtime::PublishedSolution& s) {
  publisher_->publish(s.solution, output_meta(s), s.publish_mono_ns);
  ++samples_;
  // The writer keeps the last 10 NavSolutions (dds_topics.cc): before it could overwrite one a
  // reader has not acknowledged, wait for the acks (one round trip per batch, not per sample).
  if (lossless_ && samples_ % kAckBatch == 0) publisher_->wait_for_acks(2000);
  if (s.kind == runtime::OutputKind::kFix) latency_.add(runtime::mono_now_ns() - s.rx_mono_ns);
}

void DdsSink::on_health(const runtime::HealthSnapshot& h) {
  const int n = std::min<int>(h.n_sources, static_cast<int>(sources_.size()));
  for (int i = 0; i < n; ++i) {
    const runtime::SourceHealth& in = h.sources[i];
    SourceHealthSnapshot& out = sources_[i];
    out.name = in.name_view();
    // Connected: delivering (a replay source that ended, or one silent for 2 s, is not).
    out.connected = !in.ended && in.messages > 0 && in.silent_s < 2.0;
    out.rate_hz = in.rate_hz;
    out.bytes = in.bytes;
    out.messages = in.messages;
    out.parse_errors = in.parse_errors;
    out.queue_depth = static_cast<std::uint32_t>(in.queue_depth);
    out.queue_drops = in.drops;
    out.late_inputs = in.late;
    out.unknown = in.unknown;
    out.skipped_bytes = in.skipped_bytes;
    out.read_errors = in.read_errors;
    out.clock_backsteps = in.clock_backsteps;
    out.clock_jumps = in.clock_jumps;
    out.out_of_order = in.out_of_order;
    out.silent_s = in.silent_s;
    out.last_error = in.last_error_view();
  }
  HealthSnapshot d;
  d.sources = std::span<const SourceHealthSnapshot>(sources_.data(), static_cast<std::size_t>(n));
  d.epochs_processed = h.epochs;
  d.deadline_misses = h.deadline_misses;
  d.latency_p50_ms = h.latency_p50_ms;
  d.latency_p99_ms = h.latency_p99_ms;
  d.processing_max_ms = h.processing_max_ms;
  d.mode = output_mode(h.step_name, false);
  d.publish_drops = h.publish_drops;
  d.processing_p50_ms = h.processing_p50_ms;
  d.processing_p99_ms = h.processing_p99_ms;
  d.lidar_worker = h.lidar_worker;
  d.iono = h.iono_source;
  d.outputs = std::span<const runtime::OutputHealth>(h.outputs.data(),
                                                     static_cast<std::size_t>(h.n_outputs));
  publisher_->publish_health(d, runtime::mono_now_ns());
}

// ---- CAN ----

void CanSink::on_solution(const runtime::PublishedSolution& s) {
  publisher_->publish(s.solution, output_meta(s), s.rx_mono_ns);
}

// ---- NMEA ----

Result<std::unique_ptr<NmeaTargetSink>> NmeaTargetSink::open(const NmeaOutputOptions& options) {
  auto out = NmeaOutput::open(options);
  if (!out) return out.error();
  auto sink = std::make_unique<NmeaTargetSink>();
  sink->options_ = options;
  sink->out_ = std::move(out).value();
  if (options.geoid_path.empty()) {
    spdlog::warn(
        "outputs.nmea.geoid_path is \"\": no geoid model, GGA altitude is the ellipsoidal height "
        "with a geoid separation of 0 (not above mean sea level)");
  } else {
    auto geoid = load_gtx_geoid(options.geoid_path);
    if (!geoid) {
      return Error{"geoid_path: " + geoid.error().message +
                   " (install proj-data for EGM96, or set geoid_path: \"\" to send ellipsoidal "
                   "heights with a separation of 0)"};
    }
    sink->geoid_ = std::move(geoid).value();
    sink->geoid_grid_ = sink->geoid_.grid();
    sink->has_geoid_ = true;
    spdlog::info("NMEA: geoid {} ({} x {} nodes, {} x {} deg)", options.geoid_path,
                 sink->geoid_.rows, sink->geoid_.cols, sink->geoid_.dlat_deg,
                 sink->geoid_.dlon_deg);
  }
  return sink;
}

void NmeaTargetSink::on_solution(const runtime::PublishedSolution& s) {
  if (reopen_.exchange(false, std::memory_order_relaxed) &&
      options_.target.rfind("file:", 0) == 0) {
    // A rotated file: the old descriptor still points at the renamed one.
    auto again = NmeaOutput::open(options_);
    if (again) out_ = std::move(again).value();
  }
  if (s.kind == runtime::OutputKind::kPredicted) return;
  out_->write(runtime::format_nmea_output(s, has_geoid_ ? &geoid_grid_ : nullptr));
}

// ---- JSON lines ----

Result<std::unique_ptr<JsonFileSink>> JsonFileSink::open(const JsonOutputOptions& options) {
  std::unique_ptr<JsonFileSink> sink(new JsonFileSink());
  sink->options_ = options;
  // Truncated at start-up: one file per run (a --fast replay is compared byte for byte);
  // reopened for append after a rotation.
  sink->file_ = std::fopen(options.path.c_str(), "wb");
  if (sink->file_ == nullptr) {
    return Error{"outputs.json.path: " + options.path + ": " + std::strerror(errno)};
  }
  sink->inner_ =
      std::make_unique<runtime::JsonLinesSink>(sink->file_, options.wall_times, options.health);
  return sink;
}

JsonFileSink::~JsonFileSink() {
  if (file_ != nullptr) std::fclose(file_);
}

void JsonFileSink::maybe_reopen() {
  if (!reopen_.exchange(false, std::memory_order_relaxed)) return;
  std::FILE* f = std::fopen(options_.path.c_str(), "ab");
  if (f == nullptr) return;  // keep writing to the old one rather than lose output
  std::fclose(file_);
  file_ = f;
  inner_ = std::make_unique<runtime::JsonLinesSink>(file_, options_.wall_times, options_.health);
  ++reopens_;
}

void JsonFileSink::on_solution(const runtime::PublishedSolution& s) {
  maybe_reopen();
  inner_->on_solution(s);
}

void JsonFileSink::on_health(const runtime::HealthSnapshot& h) {
  maybe_reopen();
  inner_->on_health(h);
}

void JsonFileSink::flush() { inner_->flush(); }

}  // namespace canyon
