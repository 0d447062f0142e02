// Cyclone DDS writers for canyon's three topics.
#include "daemon/dds_publisher.h"

namespace canyon {
namespace {

const dds_topic_descriptor_t* descriptor(DdsTopic t) {
  switch (t) {
    case DdsTopic::kNavSolution:
      return &canyon_NavSolution_desc;
    case DdsTopic::kSatelliteStatus:
      return &canyon_SatelliteStatus_desc;
    case DdsTopic::kHealth:
      return &canyon_Health_desc;
  }
  return nullptr;
}

const char* topic_name(DdsTopic t) {
  switch (t) {
    case DdsTopic::kNavSolution:
      return kNavSolutionTopic;
    case DdsTopic::kSatelliteStatus:
      return kSatelliteStatusTopic;
    case DdsTopic::kHealth:
      return kHealthTopic;
  }
  return "";
}

}  // namespace

Result<std::unique_ptr<DdsPublisher>> DdsPublisher::create(const DdsPublisherOptions& options) {
  auto participant = create_dds_participant(options.domain_id, options.config_path);
  if (!participant) return participant.error();
  std::unique_ptr<DdsPublisher> pub(new DdsPublisher());
  pub->participant_ = *participant;
  pub->satellite_status_ = options.satellite_status;
  for (DdsTopic t : {DdsTopic::kNavSolution, DdsTopic::kSatelliteStatus, DdsTopic::kHealth}) {
    if (t == DdsTopic::kSatelliteStatus && !options.satellite_status) continue;
    dds_qos_t* qos = make_topic_qos(t, false);
    const dds_entity_t topic =
        dds_create_topic(pub->participant_.participant, descriptor(t), topic_name(t), qos, nullptr);
    if (topic < 0) {
      dds_delete_qos(qos);
      return Error{std::string("DDS topic ") + topic_name(t) + ": " + dds_error_text(topic)};
    }
    const dds_entity_t writer =
        dds_create_writer(pub->participant_.participant, topic, qos, nullptr);
    dds_delete_qos(qos);
    if (writer < 0) {
      return Error{std::string("DDS writer ") + topic_name(t) + ": " + dds_error_text(writer)};
    }
    pub->writers_[static_cast<int>(t)] = writer;
  }
  pub->sat_buffer_.resize(kMaxDdsSatellites);
  pub->source_buffer_.resize(kMaxDdsSources);
  pub->output_buffer_.resize(kMaxDdsOutputs);
  pub->sats_.satellites._buffer = pub->sat_buffer_.data();
  pub->health_.sources._buffer = pub->source_buffer_.data();
  pub->health_.outputs._buffer = pub->output_buffer_.data();
  return pub;
}

DdsPublisher::~DdsPublisher() { delete_dds_participant(participant_); }

bool DdsPublisher::publish(const PositionSolution& sol, const OutputMeta& meta,
                           std::int64_t publish_mono_ns) {
  bool ok = true;
  to_dds(sol, meta, nav_seq_++, publish_mono_ns, &nav_);
  if (dds_write(writers_[static_cast<int>(DdsTopic::kNavSolution)], &nav_) < 0) {
    ++write_errors_;
    ok = false;
  }
  if (satellite_status_) {
    satellites_truncated_ += to_dds(sol, sat_seq_++, &sats_);
    if (dds_write(writers_[static_cast<int>(DdsTopic::kSatelliteStatus)], &sats_) < 0) {
      ++write_errors_;
      ok = false;
    }
  }
  return ok;
}

bool DdsPublisher::publish_health(const HealthSnapshot& health, std::int64_t publish_mono_ns) {
  to_dds(health, health_seq_++, publish_mono_ns, &health_);
  if (dds_write(writers_[static_cast<int>(DdsTopic::kHealth)], &health_) < 0) {
    ++write_errors_;
    return false;
  }
  return true;
}

int DdsPublisher::matched_readers(DdsTopic topic) const {
  const dds_entity_t w = writers_[static_cast<int>(topic)];
  if (w <= 0) return 0;
  dds_publication_matched_status_t st{};
  if (dds_get_publication_matched_status(w, &st) < 0) return 0;
  return static_cast<int>(st.current_count);
}

bool DdsPublisher::wait_for_acks(int timeout_ms) {
  const dds_entity_t w = writers_[static_cast<int>(DdsTopic::kNavSolution)];
  if (w <= 0) return true;
  return dds_wait_for_acks(w, DDS_MSECS(timeout_ms)) == DDS_RETCODE_OK;
}

}  // namespace canyon
