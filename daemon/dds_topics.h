// canyon's DDS topic names and QoS (documented in config/canyon_types.idl), for writer and reader.
#pragma once

#include <dds/dds.h>

#include <string>

#include "core/common/result.h"

namespace canyon {

inline constexpr const char* kNavSolutionTopic = "canyon/NavSolution";
inline constexpr const char* kSatelliteStatusTopic = "canyon/SatelliteStatus";
inline constexpr const char* kHealthTopic = "canyon/Health";

enum class DdsTopic { kNavSolution, kSatelliteStatus, kHealth };

// The QoS of a topic; `reader` gives the reader side (a deeper history, so a printing
// subscriber keeps up with bursts). The caller owns the result (dds_delete_qos).
dds_qos_t* make_topic_qos(DdsTopic topic, bool reader);

// Creates a participant on `domain_id`. A non-empty `config_path` (Cyclone DDS XML) configures
// that domain, taking precedence over CYCLONEDDS_URI; the returned domain entity (0 when none
// was created here) must be deleted after the participant.
struct DdsParticipant {
  dds_entity_t participant = 0;
  dds_entity_t domain = 0;
};
Result<DdsParticipant> create_dds_participant(int domain_id, const std::string& config_path);
void delete_dds_participant(const DdsParticipant& p);

std::string dds_error_text(dds_return_t rc);

}  // namespace canyon
