// Subscribes to canyon's DDS topics and hands each received sample to a callback.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "core/common/result.h"
#include "daemon/dds_convert.h"
#include "daemon/dds_topics.h"

namespace canyon {

struct DdsListenerOptions {
  int domain_id = 0;
  std::string config_path;
  bool nav_solution = true;
  bool satellite_status = false;
  bool health = false;
};

struct DdsSampleHandlers {
  std::function<void(const canyon_NavSolution&)> nav;
  std::function<void(const canyon_SatelliteStatus&)> satellites;
  std::function<void(const canyon_Health&)> health;
};

// A reader per selected topic and a waitset; poll() blocks up to a timeout and dispatches
// every sample then available, in arrival order per topic.
class DdsListener {
 public:
  static Result<std::unique_ptr<DdsListener>> create(const DdsListenerOptions& options);
  ~DdsListener();
  DdsListener(const DdsListener&) = delete;
  DdsListener& operator=(const DdsListener&) = delete;

  // Returns how many samples were dispatched (0 on timeout), or an error.
  Result<int> poll(int timeout_ms, const DdsSampleHandlers& handlers);

 private:
  DdsListener() = default;
  DdsParticipant participant_;
  dds_entity_t waitset_ = 0;
  dds_entity_t readers_[3] = {0, 0, 0};
};

}  // namespace canyon
