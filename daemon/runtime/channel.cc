// SourceChannel: slot pools, bounded enqueue with drop counting, watermarks.
#include "daemon/runtime/channel.h"

#include <chrono>
#include <thread>

namespace canyon::runtime {

const char* to_string(ChannelKind kind) {
  switch (kind) {
    case ChannelKind::kGnssRover:
      return "gnss_rover";
    case ChannelKind::kGnssBase:
      return "gnss_base";
    case ChannelKind::kLidar:
      return "lidar";
    case ChannelKind::kImu:
      return "imu";
  }
  return "?";
}

SourceChannel::SourceChannel(ChannelOptions options,
                             moodycamel::spsc_sema::LightweightSemaphore* wake, bool backpressure,
                             const std::atomic<bool>* stop)
    : options_(std::move(options)),
      wake_(wake),
      backpressure_(backpressure),
      stop_(stop),
      queue_(options_.queue_capacity) {
  // Slots beyond the queue: the estimator holds pending epochs (<= max_pending_epochs, 16 by
  // default), the base epoch and up to 4 scans.
  if (options_.pool_slots == 0) options_.pool_slots = options_.queue_capacity + 20;
  if (options_.kind == ChannelKind::kGnssRover || options_.kind == ChannelKind::kGnssBase) {
    epochs_ = std::make_unique<SlotPool<ObsEpoch>>(options_.pool_slots);
    for (std::uint32_t i = 0; i < epochs_->size(); ++i) {
      (*epochs_)[i].sats.reserve(options_.max_sats);
    }
  }
  if (options_.kind == ChannelKind::kLidar) {
    clouds_ = std::make_unique<SlotPool<PointCloud>>(options_.pool_slots);
    for (std::uint32_t i = 0; i < clouds_->size(); ++i) {
      (*clouds_)[i].points.reserve(options_.max_cloud_points);
    }
  }
}

std::int64_t SourceChannel::monotone_rx(std::int64_t rx_ns) {
  if (last_rx_ns_ != std::numeric_limits<std::int64_t>::min()) {
    if (rx_ns < last_rx_ns_) {
      // A receive clock that steps back (replayed file spliced, NTP on a wall clock) must not
      // reorder the estimator's inputs: the message keeps the last time, and it is counted.
      counters_.clock_backsteps.fetch_add(1, std::memory_order_relaxed);
      rx_ns = last_rx_ns_;
    } else if (rx_ns - last_rx_ns_ > 10 * kNsPerSecond) {
      counters_.clock_jumps.fetch_add(1, std::memory_order_relaxed);
    }
  }
  last_rx_ns_ = rx_ns;
  return rx_ns;
}

template <typename Pool>
bool SourceChannel::acquire_slot(Pool* pool, std::uint32_t* slot) {
  if (pool == nullptr) return false;
  while (!pool->acquire(slot)) {
    if (!backpressure_ || (stop_ != nullptr && stop_->load(std::memory_order_relaxed))) {
      counters_.drops_pool.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
  return true;
}
bool SourceChannel::acquire(SlotPool<ObsEpoch>* pool, std::uint32_t* slot) {
  return acquire_slot(pool, slot);
}
bool SourceChannel::acquire(SlotPool<PointCloud>* pool, std::uint32_t* slot) {
  return acquire_slot(pool, slot);
}

bool SourceChannel::enqueue(Message&& m) {
  const std::int64_t rx = m.rx_mono_ns;
  // The moodycamel queue rounds its capacity up; the configured bound is enforced here.
  // try_enqueue() checks for room before it constructs, so a failed attempt leaves m intact.
  for (;;) {
    if (queue_.size_approx() < options_.queue_capacity &&
        queue_.try_enqueue(std::move(m))) {  // NOLINT(bugprone-use-after-move): see above
      break;
    }
    if (!backpressure_ || (stop_ != nullptr && stop_->load(std::memory_order_relaxed))) {
      counters_.drops_queue.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
  counters_.messages.fetch_add(1, std::memory_order_relaxed);
  counters_.last_rx_ns.store(rx, std::memory_order_relaxed);
  watermark_.store(rx, std::memory_order_release);
  if (wake_ != nullptr) wake_->signal();
  return true;
}

bool SourceChannel::push_epoch(const ObsEpoch& epoch, std::int64_t rx_ns) {
  rx_ns = monotone_rx(rx_ns);
  std::uint32_t slot = 0;
  if (!acquire(epochs_.get(), &slot)) return false;
  ObsEpoch& dst = (*epochs_)[slot];
  dst.t = epoch.t;
  dst.flag = epoch.flag;
  dst.sats.assign(epoch.sats.begin(), epoch.sats.end());  // within the reserved capacity
  if (!enqueue(Message{rx_ns, EpochRef{slot}})) {
    epochs_->release(slot);
    return false;
  }
  return true;
}

bool SourceChannel::push_cloud(const PointCloud& cloud, std::int64_t rx_ns) {
  rx_ns = monotone_rx(rx_ns);
  std::uint32_t slot = 0;
  if (!acquire(clouds_.get(), &slot)) return false;
  PointCloud& dst = (*clouds_)[slot];
  dst.t_start_mono_ns = cloud.t_start_mono_ns;
  dst.t_start = cloud.t_start;
  dst.has_gnss_time = cloud.has_gnss_time;
  dst.rings = cloud.rings;
  dst.points.assign(cloud.points.begin(), cloud.points.end());
  if (!enqueue(Message{rx_ns, CloudRef{slot}})) {
    clouds_->release(slot);
    return false;
  }
  return true;
}

bool SourceChannel::push_imu(const ImuSample& sample) {
  ImuSample s = sample;
  s.rx_mono_ns = monotone_rx(s.rx_mono_ns);
  return enqueue(Message{s.rx_mono_ns, s});
}

bool SourceChannel::push_ephemeris(const EphemerisUpdate& eph, std::int64_t rx_ns) {
  rx_ns = monotone_rx(rx_ns);
  return enqueue(Message{rx_ns, eph});
}

bool SourceChannel::push_base_station(const BaseStationUpdate& station, std::int64_t rx_ns) {
  rx_ns = monotone_rx(rx_ns);
  return enqueue(Message{rx_ns, station});
}

void SourceChannel::advance_watermark(std::int64_t rx_ns) {
  if (rx_ns > watermark_.load(std::memory_order_relaxed)) {
    watermark_.store(rx_ns, std::memory_order_release);
    if (wake_ != nullptr) wake_->signal();
  }
}

void SourceChannel::set_parser_stats(const ParserStats& s, std::uint64_t out_of_order) {
  counters_.parse_errors.store(s.bad_checksum + s.short_payload + s.oversize,
                               std::memory_order_relaxed);
  counters_.unknown.store(s.unknown, std::memory_order_relaxed);
  counters_.skipped_bytes.store(s.skipped_bytes, std::memory_order_relaxed);
  counters_.out_of_order.store(out_of_order, std::memory_order_relaxed);
}

void SourceChannel::end() {
  ended_.store(true, std::memory_order_release);
  if (wake_ != nullptr) wake_->signal();
}

}  // namespace canyon::runtime
