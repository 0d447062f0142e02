// What the runtime publishes (solutions with timing and ladder step, health snapshots), the sink
// interface publishers implement, and the NMEA and JSON-lines sinks.
#pragma once

#include <array>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "core/geo/geoid.h"
#include "core/gnss/solution.h"
#include "core/integrity/protection_level.h"
#include "drivers/nmea/nmea_writer.h"

namespace canyon::runtime {

enum class OutputKind : std::uint8_t {
  kFix,         // an estimator stage produced this epoch's solution
  kHold,        // every stage failed: the last fix propagated to this epoch (predicted)
  kPredicted,   // fixed-rate / IMU-rate output between epochs (last fix propagated)
  kNoSolution,  // nothing trustworthy; `reason` says why, position fields are zero
};
std::string_view to_string(OutputKind kind);

enum class NoFixReason : std::uint8_t {
  kNone,
  kStagesFailed,   // every stage failed (stage_status: the last stage's status) and no hold
  kHoldExpired,    // the last fix is older than hold_max_s
  kNoPreviousFix,  // nothing to hold yet
  kGnssOutage,     // no GNSS epoch within gnss_timeout_s
  kNonFinite,      // a stage returned a non-finite value (never put on the wire)
};
std::string_view to_string(NoFixReason reason);

struct PublishedSolution {
  std::uint64_t seq = 0;  // publication counter of this run
  OutputKind kind = OutputKind::kNoSolution;
  bool predicted = false;               // kHold and kPredicted
  int step = -1;                        // ladder index used (-1: hold / none)
  std::string_view step_name = "none";  // "wls", "cr-wls", "hold", "none"
  // The estimator's step when this was published: step_name for an epoch's output; for a
  // kPredicted output the step of the last epoch, whose output it propagates (the fix's rung,
  // or "hold" while every stage fails), so a consumer sees the real mode between epochs.
  std::string_view mode_step = "none";
  NoFixReason reason = NoFixReason::kNone;
  SolutionStatus stage_status = SolutionStatus::kOk;  // last stage's status when it failed
  // position/velocity/covariance/satellites; t = GNSS time of the output (for predictions the
  // fix's time + the propagation interval). Every number is finite.
  PositionSolution solution;
  IntegrityInfo integrity;    // protection levels and the alert (core/integrity)
  double prediction_s = 0.0;  // propagation interval (0 for a fix)
  bool used_lidar = false;    // a LiDAR input was given to the stage used
  bool used_imu = false;      // an IMU attitude entered the propagation
  // Timing, all on the receive clock (CLOCK_MONOTONIC; the replay timeline in --fast): last
  // input byte of the epoch, scheduled processing time (rx + L), publication, processing.
  std::int64_t rx_mono_ns = 0;
  std::int64_t due_mono_ns = 0;
  std::int64_t publish_mono_ns = 0;  // wall CLOCK_MONOTONIC when handed to the publisher
  std::int64_t processing_ns = 0;    // wall time of the ladder
};

inline constexpr int kMaxHealthSources = 8;

struct SourceHealth {
  std::array<char, 32> name{};
  std::string_view name_view() const { return name.data(); }
  double rate_hz = 0.0;  // messages per second over the last health period
  std::uint64_t messages = 0;
  std::uint64_t bytes = 0;
  std::uint64_t parse_errors = 0;
  std::uint64_t unknown = 0;
  std::uint64_t skipped_bytes = 0;  // garbage skipped while resynchronising
  std::uint64_t read_errors = 0;
  std::uint64_t queue_depth = 0;
  std::uint64_t drops = 0;  // queue full + no free slot
  std::uint64_t late = 0;   // arrived after the epoch it belonged to was processed
  std::uint64_t clock_backsteps = 0;
  std::uint64_t clock_jumps = 0;
  std::uint64_t out_of_order = 0;  // dropped by the decoder: older than the previous message
  double silent_s = 0.0;           // since the last message
  bool ended = false;
  // The source's newest error ("401 Unauthorized ...", "connection reset ..."), "" if none yet.
  std::array<char, 96> last_error{};
  std::string_view last_error_view() const { return last_error.data(); }
};

// The LiDAR worker thread (seed A's scan half off the estimator thread), when the ladder has one.
struct LidarWorkerHealth {
  bool active = false;
  std::uint64_t queue_depth = 0;      // scans handed to the worker, not yet in the map
  std::uint64_t scans_processed = 0;  // through the odometry into the map
  std::uint64_t scans_dropped = 0;    // real time: the worker queue was full (never in --fast)
  double scan_p50_ms = 0.0;           // worker time per scan (copy + odometry + map insert)
  double scan_p99_ms = 0.0;
  double scan_max_ms = 0.0;
  // Real time: epochs whose map lacked a scan that ended before them (the worker was late);
  // of which aided with the older map (max-map-age rule), or handed to the next rung.
  std::uint64_t late_map_epochs = 0;
  std::uint64_t late_map_old = 0;
  std::uint64_t late_map_fallback = 0;
};

// The RTK-IG rung's window worker (daemon/runtime/rtk_ig_worker.h) and what the epochs got.
struct RtkIgWorkerHealth {
  bool active = false;
  std::uint64_t keyframes_handed = 0;  // epochs handed to the worker
  std::uint64_t worker_epochs = 0;     // keyframes the worker solved
  std::uint64_t no_slot_epochs = 0;    // real time: every hand-off slot busy (kept for the next)
  // Results that came back after the next epoch had been processed (the worker took longer
  // than an epoch interval).
  std::uint64_t late_results = 0;
  std::uint64_t epochs_own = 0;           // published the epoch's own solution (--fast)
  std::uint64_t epochs_propagated = 0;    // published an older solution moved by the IMU
  std::uint64_t epochs_stepped_down = 0;  // no solution young enough: the ladder stepped down
  double lag_p50_ms = 0.0;                // epoch time - the published solution's keyframe time
  double lag_p99_ms = 0.0;
  double lag_max_ms = 0.0;
  double solve_p50_ms = 0.0;  // worker time per keyframe (window add + solve + AR)
  double solve_p99_ms = 0.0;
  double solve_max_ms = 0.0;
};

// The sky camera's worker (daemon/runtime/sky_camera_worker.h) and what the epochs got from it.
struct CameraWorkerHealth {
  bool active = false;
  std::uint64_t frames_received = 0;     // from the source
  std::uint64_t frames_segmented = 0;    // masks handed to the estimator
  std::uint64_t frames_dropped = 0;      // real time: waited past the budget, or no free mask slot
  std::uint64_t frames_over_budget = 0;  // segmented, but slower than the budget
  std::uint64_t frame_errors = 0;        // source or segmenter errors
  double segment_p50_ms = 0.0;           // worker time per frame (segmentation)
  double segment_p99_ms = 0.0;
  double segment_max_ms = 0.0;
  std::uint64_t epochs_with_mask = 0;
  // Epochs LiDAR only for want of a mask: none yet, the newest too old, no attitude.
  std::uint64_t epochs_lidar_only = 0;
  std::uint64_t epochs_no_mask = 0, epochs_mask_too_old = 0, epochs_no_attitude = 0;
  std::uint64_t masks_unused = 0;  // superseded before an epoch used them
};

inline constexpr int kMaxHealthOutputs = 4;

// One publisher's delivery counters (the CAN output: cycles of six frames). Filled on the
// publisher thread, where the sinks run, just before the snapshot is handed to them.
struct OutputHealth {
  std::array<char, 16> name{};        // "can"
  std::array<char, 64> target{};      // "can:can0", "candump:/var/log/canyon/can.log"
  std::uint64_t cycles = 0;           // publications (CAN: one per outputs.can.rate_hz period)
  std::uint64_t sent = 0;             // frames written
  std::uint64_t queue_full = 0;       // frames not written: ENOBUFS / EAGAIN (dropped)
  std::uint64_t other_errors = 0;     // frames not written: any other error (dropped)
  std::array<char, 96> last_error{};  // "No buffer space available (queue full)"; "" if none
  std::string_view name_view() const { return name.data(); }
  std::string_view target_view() const { return target.data(); }
  std::string_view last_error_view() const { return last_error.data(); }
};

struct HealthSnapshot {
  std::int64_t t_mono_ns = 0;  // receive clock
  std::array<SourceHealth, kMaxHealthSources> sources{};
  int n_sources = 0;
  std::uint64_t epochs = 0;
  std::uint64_t fixes = 0, holds = 0, predictions = 0, no_solutions = 0;
  std::uint64_t deadline_misses = 0;
  std::uint64_t forced_epochs = 0;  // processed early: too many epochs pending
  // Broadcast ionosphere coefficients at the last epoch: "default" = none broadcast, RTKLIB's
  // default set in use (a warning: metres of error the broadcast set would remove).
  IonoSource iono_source = IonoSource::kOff;
  // Over the report period (the epochs since the previous snapshot; 0 without any): epoch
  // receive -> publication (wall, real time only) and ladder time per epoch.
  std::uint64_t latency_samples = 0;
  double latency_p50_ms = 0.0;
  double latency_p99_ms = 0.0;
  double processing_p50_ms = 0.0;
  double processing_p99_ms = 0.0;
  double processing_max_ms = 0.0;  // over the run
  double slack_min_ms = 0.0;
  std::string_view step_name = "none";  // step of the last epoch
  std::uint64_t heartbeat = 0;
  std::uint64_t publish_drops = 0;  // publisher queue full (real time)
  // Also in `sources` as "lidar_worker" (so the DDS Health carries it): messages = scans
  // processed, rate_hz = scans/s, queue_depth, drops = scans dropped, late = late-map epochs.
  LidarWorkerHealth lidar_worker;
  // The CR-WLS rung's sky camera (inactive without one); also in `sources` as "camera:sky"
  // (messages = frames received, rate_hz = frames/s, drops = frames dropped, parse_errors =
  // frame errors, late = epochs LiDAR only for want of a mask).
  CameraWorkerHealth camera;
  RtkIgWorkerHealth rtk_ig;  // the RTK-IG rung's window worker (inactive without one)
  // The outputs that count their deliveries (OutputSink::output_health), as of this snapshot's
  // turn on the publisher thread (every output published before it is counted).
  std::array<OutputHealth, kMaxHealthOutputs> outputs{};
  int n_outputs = 0;
};

// Publishers (NMEA, JSON, DDS, CAN) implement this. Calls come from the runtime's publisher
// thread, in order, never concurrently; references are valid during the call only.
class OutputSink {
 public:
  virtual ~OutputSink() = default;
  virtual void on_solution(const PublishedSolution& s) = 0;
  virtual void on_health(const HealthSnapshot& h) = 0;
  virtual void flush() {}
  // A sink that counts its deliveries fills `out` and returns true (called on the publisher
  // thread before each snapshot goes to the sinks).
  virtual bool output_health(OutputHealth* /*out*/) const { return false; }
};

// The NMEA sentences of one output (see NmeaSink). geoid (not owned, may be null): GGA altitude
// above mean sea level and separation from it; null = ellipsoidal height, separation 0. A fix or
// prediction ends with canyon's proprietary integrity sentence (GST carries the error ellipse):
//   $PCNYI,<gps week>,<tow s>,<OK|ALERT|FAULT|UNAVAIL>,<HPL m>,<VPL m>*hh
// FAULT: a subset solution separated beyond its threshold; ALERT: a PL above its alert limit;
// either means "do not use". HPL/VPL are empty when unavailable, at most 99999.99 m.
std::string format_nmea_output(const PublishedSolution& s, const geo::GeoidGrid* geoid = nullptr);

// NMEA GGA/RMC/GSA/GST per output to a FILE* (serial port, pty, file). Predicted outputs carry
// GGA quality 6 (estimated), no-solution outputs a quality-0 GGA plus
// "$PCNYN,<week>,<tow>,NOFIX,<reason>".
class NmeaSink final : public OutputSink {
 public:
  explicit NmeaSink(std::FILE* out, bool predicted_outputs = true,
                    const geo::GeoidGrid* geoid = nullptr)
      : out_(out), predicted_(predicted_outputs), geoid_(geoid) {}
  void on_solution(const PublishedSolution& s) override;
  void on_health(const HealthSnapshot& /*h*/) override {}
  void flush() override { std::fflush(out_); }

 private:
  std::FILE* out_;
  bool predicted_;
  const geo::GeoidGrid* geoid_;
};

// One JSON object per line. `wall_times` adds publish/processing times, which differ from run
// to run; without them a --fast replay writes the same bytes every time.
class JsonLinesSink final : public OutputSink {
 public:
  JsonLinesSink(std::FILE* out, bool wall_times, bool health)
      : out_(out), wall_times_(wall_times), health_(health) {}
  void on_solution(const PublishedSolution& s) override;
  void on_health(const HealthSnapshot& h) override;
  void flush() override { std::fflush(out_); }

 private:
  std::FILE* out_;
  bool wall_times_;
  bool health_;
};

}  // namespace canyon::runtime
