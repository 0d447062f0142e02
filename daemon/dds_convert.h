// PositionSolution / health -> the IDL-generated DDS samples (pure: no DDS entities, no NaN out).
#pragma once

#include <cmath>
#include <cstdint>
#include <span>
#include <string_view>

#include "canyon_types.h"
#include "config/output_meta.h"
#include "core/gnss/solution.h"
#include "daemon/runtime/output.h"

namespace canyon {

// One source's counters as the daemon keeps them; copied into canyon_SourceHealth.
struct SourceHealthSnapshot {
  std::string_view name;  // at most 15 characters are sent
  bool connected = false;
  double rate_hz = 0.0;
  std::uint64_t bytes = 0;
  std::uint64_t messages = 0;
  std::uint64_t parse_errors = 0;
  std::uint32_t queue_depth = 0;
  std::uint64_t queue_drops = 0;
  std::uint64_t late_inputs = 0;
  std::uint64_t unknown = 0;
  std::uint64_t skipped_bytes = 0;
  std::uint64_t read_errors = 0;
  std::uint64_t clock_backsteps = 0;
  std::uint64_t clock_jumps = 0;
  std::uint64_t out_of_order = 0;
  double silent_s = 0.0;
  std::string_view last_error = {};  // at most 95 characters are sent
};

struct HealthSnapshot {
  std::span<const SourceHealthSnapshot> sources;  // at most 16 are sent
  std::uint64_t epochs_processed = 0;
  std::uint64_t deadline_misses = 0;
  double latency_p50_ms = 0.0;
  double latency_p99_ms = 0.0;
  double processing_max_ms = 0.0;
  OutputMode mode = OutputMode::kNone;
  std::uint64_t publish_drops = 0;
  double processing_p50_ms = 0.0;
  double processing_p99_ms = 0.0;
  runtime::LidarWorkerHealth lidar_worker;  // as the runtime reports it
  IonoSource iono = IonoSource::kOff;
  std::span<const runtime::OutputHealth> outputs;  // at most kMaxDdsOutputs are sent
};

inline constexpr std::size_t kMaxDdsSatellites = 160;  // sequence bound in canyon_types.idl
inline constexpr std::size_t kMaxDdsSources = 16;
inline constexpr std::size_t kMaxDdsOutputs = 4;

// Fills `out` from a solution. Position, velocity, covariance and DOPs are copied only when the
// solution has them and they are finite; otherwise the matching *_valid flag is false and the
// fields are 0, so no NaN or infinity ever reaches the wire.
void to_dds(const PositionSolution& sol, const OutputMeta& meta, std::uint32_t seq_no,
            std::int64_t publish_mono_ns, canyon_NavSolution* out);

// Fills `out` with one entry per satellite report (at most kMaxDdsSatellites; returns how many
// were left out). `out->satellites._buffer` must point to kMaxDdsSatellites entries owned by the
// caller: nothing is allocated here.
std::size_t to_dds(const PositionSolution& sol, std::uint32_t seq_no, canyon_SatelliteStatus* out);

// Same for health; `out->sources._buffer` must hold kMaxDdsSources entries and
// `out->outputs._buffer` kMaxDdsOutputs.
void to_dds(const HealthSnapshot& health, std::uint32_t seq_no, std::int64_t publish_mono_ns,
            canyon_Health* out);

// Replaces NaN/inf by 0 and reports whether the value was finite.
inline bool finite_or_zero(double v, double* out) {
  const bool finite = std::isfinite(v);
  *out = finite ? v : 0.0;
  return finite;
}

}  // namespace canyon
