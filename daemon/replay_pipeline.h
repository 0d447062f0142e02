// The first daemon pipeline: a replay thread feeding GNSS epochs through a bounded SPSC queue to
// the estimator thread, which runs the configured estimator stage and publishes NMEA.
#pragma once

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/estimator/stage.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/types.h"

namespace canyon {

struct ReplayOptions {
  std::string obs_path;
  std::vector<std::string> nav_paths;
  // 0 = as fast as possible (back-pressure, nothing dropped); 1 = real time (HIL bench: the
  // producer never blocks, a full queue drops the epoch and counts it).
  double speed = 0.0;
  std::size_t queue_capacity = 64;  // epochs; a full queue drops the newest and counts it
};

struct PipelineCounters {
  std::atomic<std::uint64_t> epochs_read{0};
  std::atomic<std::uint64_t> epochs_dropped{0};  // queue full
  std::atomic<std::uint64_t> epochs_processed{0};
  std::atomic<std::uint64_t> solutions{0};
  std::atomic<std::uint64_t> no_solution{0};  // published with their reason
  std::atomic<std::int64_t> max_processing_ns{0};
};

// Loads the navigation data and the observation file, then runs producer and estimator threads
// until the replay ends. Every processed epoch is written to `out` as NMEA GGA/RMC/GST (or a
// `$PCNYN,<time>,NOFIX,<reason>` line when there is no solution). `on_first_epoch` runs once, on
// the estimator thread, after the first epoch is processed (systemd READY=1).
Result<bool> run_replay(const ReplayOptions& options, EstimatorStage* stage, std::FILE* out,
                        PipelineCounters* counters, void (*on_first_epoch)(void*), void* user);

}  // namespace canyon
