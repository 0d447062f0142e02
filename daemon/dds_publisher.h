// Publishes canyon/NavSolution, canyon/SatelliteStatus and canyon/Health with Cyclone DDS.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "daemon/dds_convert.h"
#include "daemon/dds_topics.h"

namespace canyon {

struct DdsPublisherOptions {
  int domain_id = 0;
  std::string config_path;  // Cyclone XML; empty = CYCLONEDDS_URI or Cyclone's defaults
  bool satellite_status = true;
};

// One participant with a writer per topic. publish*() run on the estimator (or publisher)
// thread: samples and their sequence buffers are preallocated, nothing is allocated per call,
// a failed write is counted and never throws. Not thread-safe: one publishing thread.
class DdsPublisher {
 public:
  static Result<std::unique_ptr<DdsPublisher>> create(const DdsPublisherOptions& options);
  ~DdsPublisher();
  DdsPublisher(const DdsPublisher&) = delete;
  DdsPublisher& operator=(const DdsPublisher&) = delete;

  // NavSolution, and SatelliteStatus when enabled. False when a write failed.
  bool publish(const PositionSolution& sol, const OutputMeta& meta, std::int64_t publish_mono_ns);
  bool publish_health(const HealthSnapshot& health, std::int64_t publish_mono_ns);

  std::uint64_t write_errors() const { return write_errors_; }
  std::uint64_t satellites_truncated() const { return satellites_truncated_; }
  // Readers currently matched on a topic (start-up diagnostics; tests wait on it).
  int matched_readers(DdsTopic topic) const;
  // Blocks until every matched reader acknowledged every NavSolution sample written, or the
  // timeout. A --fast replay writes far faster than the writer's KEEP_LAST history can be
  // drained; waiting makes the batch replay lossless for the readers present (back-pressure, as
  // the runtime applies to its own queues in --fast). False on timeout.
  bool wait_for_acks(int timeout_ms);

 private:
  DdsPublisher() = default;

  DdsParticipant participant_;
  dds_entity_t writers_[3] = {0, 0, 0};
  bool satellite_status_ = true;
  std::uint32_t nav_seq_ = 0, sat_seq_ = 0, health_seq_ = 0;
  canyon_NavSolution nav_{};
  canyon_SatelliteStatus sats_{};
  canyon_Health health_{};
  std::vector<canyon_SatelliteEntry> sat_buffer_;
  std::vector<canyon_SourceHealth> source_buffer_;
  std::vector<canyon_OutputHealth> output_buffer_;
  std::uint64_t write_errors_ = 0;
  std::uint64_t satellites_truncated_ = 0;
};

}  // namespace canyon
