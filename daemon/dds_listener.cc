// Cyclone DDS readers for `canyon listen` and the loopback tests.
#include "daemon/dds_listener.h"

namespace canyon {
namespace {

// Takes every available sample from `reader` (loaned by Cyclone, returned after the callback).
template <typename Sample>
int take_all(dds_entity_t reader, const std::function<void(const Sample&)>& handler) {
  constexpr int kBatch = 16;
  int dispatched = 0;
  for (;;) {
    void* samples[kBatch] = {};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = dds_take(reader, samples, infos, kBatch, kBatch);
    if (n <= 0) break;
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      if (handler) handler(*static_cast<const Sample*>(samples[i]));
      ++dispatched;
    }
    dds_return_loan(reader, samples, n);
    if (n < kBatch) break;
  }
  return dispatched;
}

}  // namespace

Result<std::unique_ptr<DdsListener>> DdsListener::create(const DdsListenerOptions& options) {
  auto participant = create_dds_participant(options.domain_id, options.config_path);
  if (!participant) return participant.error();
  std::unique_ptr<DdsListener> l(new DdsListener());
  l->participant_ = *participant;
  l->waitset_ = dds_create_waitset(l->participant_.participant);
  if (l->waitset_ < 0) return Error{"DDS waitset: " + dds_error_text(l->waitset_)};
  struct Wanted {
    bool on;
    DdsTopic topic;
    const dds_topic_descriptor_t* desc;
    const char* name;
  };
  const Wanted wanted[] = {
      {options.nav_solution, DdsTopic::kNavSolution, &canyon_NavSolution_desc, kNavSolutionTopic},
      {options.satellite_status, DdsTopic::kSatelliteStatus, &canyon_SatelliteStatus_desc,
       kSatelliteStatusTopic},
      {options.health, DdsTopic::kHealth, &canyon_Health_desc, kHealthTopic},
  };
  for (const Wanted& w : wanted) {
    if (!w.on) continue;
    dds_qos_t* writer_qos = make_topic_qos(w.topic, false);
    const dds_entity_t topic =
        dds_create_topic(l->participant_.participant, w.desc, w.name, writer_qos, nullptr);
    dds_delete_qos(writer_qos);
    if (topic < 0) return Error{std::string("DDS topic ") + w.name + ": " + dds_error_text(topic)};
    dds_qos_t* qos = make_topic_qos(w.topic, true);
    const dds_entity_t reader = dds_create_reader(l->participant_.participant, topic, qos, nullptr);
    dds_delete_qos(qos);
    if (reader < 0) {
      return Error{std::string("DDS reader ") + w.name + ": " + dds_error_text(reader)};
    }
    const dds_entity_t cond = dds_create_readcondition(reader, DDS_ANY_STATE);
    const dds_return_t rc = dds_waitset_attach(l->waitset_, cond, reader);
    if (cond < 0 || rc < 0) return Error{std::string("DDS waitset attach ") + w.name};
    l->readers_[static_cast<int>(w.topic)] = reader;
  }
  return l;
}

DdsListener::~DdsListener() { delete_dds_participant(participant_); }

Result<int> DdsListener::poll(int timeout_ms, const DdsSampleHandlers& handlers) {
  const dds_return_t rc = dds_waitset_wait(waitset_, nullptr, 0, DDS_MSECS(timeout_ms));
  if (rc < 0) return Error{"DDS wait: " + dds_error_text(rc)};
  int n = 0;
  if (readers_[0] > 0) n += take_all<canyon_NavSolution>(readers_[0], handlers.nav);
  if (readers_[1] > 0) n += take_all<canyon_SatelliteStatus>(readers_[1], handlers.satellites);
  if (readers_[2] > 0) n += take_all<canyon_Health>(readers_[2], handlers.health);
  return n;
}

}  // namespace canyon
