// canyond's publishers behind the runtime's OutputSink: DDS, CAN, NMEA targets, JSON-lines file.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include "config/canyond_config.h"
#include "config/output_meta.h"
#include "core/common/result.h"
#include "daemon/can_publisher.h"
#include "daemon/dds_publisher.h"
#include "daemon/nmea_out.h"
#include "daemon/runtime/estimator.h"
#include "daemon/runtime/output.h"
#include "drivers/io/geoid_gtx.h"

namespace canyon {

// What DDS, CAN and NMEA attach to a runtime output (ladder step -> OutputMode, predicted flag).
OutputMeta output_meta(const runtime::PublishedSolution& s);
OutputMode output_mode(std::string_view step_name, bool used_imu);

// canyon/NavSolution (+ SatelliteStatus) per output, canyon/Health per snapshot. Measures the
// latency from the epoch's last input byte to the return of dds_write (the bench's figure).
class DdsSink final : public runtime::OutputSink {
 public:
  // `lossless` (--fast replays): each NavSolution waits for the matched readers' acks.
  // `latency_range_ns`: the latency histogram's range (runtime::latency_range_ns of the config).
  explicit DdsSink(DdsPublisher* publisher, bool lossless = false,
                   std::int64_t latency_range_ns = 200'000'000)
      : publisher_(publisher), lossless_(lossless), latency_(latency_range_ns) {}
  void on_solution(const runtime::PublishedSolution& s) override;
  void on_health(const runtime::HealthSnapshot& h) override;

  // Fixes only (GNSS epochs), on CLOCK_MONOTONIC, over the run: meaningful in live and
  // --realtime runs.
  const runtime::LatencyHistogram& latency() const { return latency_; }
  std::uint64_t samples() const { return samples_; }

 private:
  static constexpr std::uint64_t kAckBatch = 8;  // below the writer's KEEP_LAST depth
  DdsPublisher* publisher_;
  bool lossless_;
  std::array<SourceHealthSnapshot, runtime::kMaxHealthSources> sources_{};
  runtime::LatencyHistogram latency_;
  std::uint64_t samples_ = 0;
};

// The six canyon.dbc frames at outputs.can.rate_hz (the publisher's own rate limit, on the
// receive clock of the outputs, so a --fast replay sends one cycle per period of data time).
class CanSink final : public runtime::OutputSink {
 public:
  explicit CanSink(CanPublisher* publisher) : publisher_(publisher) {}
  void on_solution(const runtime::PublishedSolution& s) override;
  void on_health(const runtime::HealthSnapshot& /*h*/) override {}
  void flush() override { publisher_->finish(); }
  bool output_health(runtime::OutputHealth* out) const override {
    publisher_->health(out);
    return true;
  }

 private:
  CanPublisher* publisher_;
};

// GGA/RMC/GST of each fix, hold and no-solution (not the fixed-rate predictions: legacy consumers
// expect about one fix per epoch) to a serial port, TCP clients, a pty or a file. A file target
// is reopened on request (SIGHUP, log rotation).
class NmeaTargetSink final : public runtime::OutputSink {
 public:
  static Result<std::unique_ptr<NmeaTargetSink>> open(const NmeaOutputOptions& options);
  void on_solution(const runtime::PublishedSolution& s) override;
  void on_health(const runtime::HealthSnapshot& /*h*/) override {}
  // Async-signal-safe: the reopen happens on the publisher thread with the next output.
  void request_reopen() { reopen_.store(true, std::memory_order_relaxed); }
  const NmeaOutput& output() const { return *out_; }

 private:
  NmeaOutputOptions options_;
  std::unique_ptr<NmeaOutput> out_;
  // outputs.nmea.geoid_path, loaded at open; has_geoid_ false when the key is "".
  GeoidModel geoid_;
  geo::GeoidGrid geoid_grid_;
  bool has_geoid_ = false;
  std::atomic<bool> reopen_{false};
};

// JSON lines appended to a file, reopened on request (SIGHUP).
class JsonFileSink final : public runtime::OutputSink {
 public:
  static Result<std::unique_ptr<JsonFileSink>> open(const JsonOutputOptions& options);
  ~JsonFileSink() override;
  void on_solution(const runtime::PublishedSolution& s) override;
  void on_health(const runtime::HealthSnapshot& h) override;
  void flush() override;
  void request_reopen() { reopen_.store(true, std::memory_order_relaxed); }
  std::uint64_t reopens() const { return reopens_; }

 private:
  JsonFileSink() = default;
  void maybe_reopen();
  JsonOutputOptions options_;
  std::FILE* file_ = nullptr;
  std::unique_ptr<runtime::JsonLinesSink> inner_;
  std::atomic<bool> reopen_{false};
  std::uint64_t reopens_ = 0;
};

}  // namespace canyon
