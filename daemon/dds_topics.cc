// Topic QoS and participant creation shared by the publisher and `canyon listen`.
#include "daemon/dds_topics.h"

namespace canyon {

dds_qos_t* make_topic_qos(DdsTopic topic, bool reader) {
  dds_qos_t* q = dds_create_qos();
  switch (topic) {
    case DdsTopic::kNavSolution:
      dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
      dds_qset_history(q, DDS_HISTORY_KEEP_LAST, reader ? 64 : 10);
      dds_qset_durability(q, DDS_DURABILITY_VOLATILE);
      break;
    case DdsTopic::kSatelliteStatus:
      dds_qset_reliability(q, DDS_RELIABILITY_BEST_EFFORT, 0);
      dds_qset_history(q, DDS_HISTORY_KEEP_LAST, reader ? 16 : 1);
      dds_qset_durability(q, DDS_DURABILITY_VOLATILE);
      break;
    case DdsTopic::kHealth:
      dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
      dds_qset_history(q, DDS_HISTORY_KEEP_LAST, reader ? 16 : 1);
      dds_qset_durability(q, DDS_DURABILITY_TRANSIENT_LOCAL);
      break;
  }
  return q;
}

std::string dds_error_text(dds_return_t rc) { return dds_strretcode(rc); }

Result<DdsParticipant> create_dds_participant(int domain_id, const std::string& config_path) {
  DdsParticipant p;
  if (!config_path.empty()) {
    const std::string uri = "file://" + config_path;
    const dds_entity_t d = dds_create_domain(static_cast<dds_domainid_t>(domain_id), uri.c_str());
    // PRECONDITION_NOT_MET: the domain exists already in this process (publisher and listener
    // side by side); it keeps the configuration it was created with.
    if (d < 0 && d != DDS_RETCODE_PRECONDITION_NOT_MET) {
      return Error{"DDS domain " + std::to_string(domain_id) + " with " + config_path + ": " +
                   dds_error_text(d)};
    }
    if (d > 0) p.domain = d;
  }
  p.participant = dds_create_participant(static_cast<dds_domainid_t>(domain_id), nullptr, nullptr);
  if (p.participant < 0) {
    const std::string why = dds_error_text(p.participant);
    if (p.domain > 0) dds_delete(p.domain);
    return Error{"DDS participant on domain " + std::to_string(domain_id) + ": " + why +
                 " (check CYCLONEDDS_URI / outputs.dds.config_path)"};
  }
  return p;
}

void delete_dds_participant(const DdsParticipant& p) {
  if (p.participant > 0) dds_delete(p.participant);
  if (p.domain > 0) dds_delete(p.domain);
}

}  // namespace canyon
