// Typed messages, preallocated slot pools and the bounded SPSC channel from a source thread to the
// estimator (moodycamel ReaderWriterQueue, try_enqueue only, drops counted per queue).
#pragma once

#include <readerwriterqueue/atomicops.h>
#include <readerwriterqueue/readerwriterqueue.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "core/estimator/stage.h"
#include "core/gnss/types.h"
#include "core/imu/imu_types.h"
#include "core/lidar/point_cloud.h"
#include "drivers/common/parser_stats.h"

namespace canyon::runtime {

// Large payloads stay in their pool slot; the queue carries the index.
struct EpochRef {
  std::uint32_t slot = 0;
};
struct CloudRef {
  std::uint32_t slot = 0;
};
// A broadcast ephemeris decoded from a stream (SFRBX, RTCM 1019/1020/1042/1046), by value.
struct EphemerisUpdate {
  enum class Kind : std::uint8_t { kKepler, kGlonass, kIono };
  Kind kind = Kind::kKepler;
  KeplerEphemeris kepler;
  GlonassEphemeris glonass;
  // kIono: the stream's broadcast ionosphere sets as decoded so far (invalid: not yet seen).
  KlobucharParams gps_iono, bds_iono, qzss_iono;
};

// The base station's antenna reference point (RTCM 1005/1006, a base RINEX header), by value.
struct BaseStationUpdate {
  BaseStation station;
};

// Every message carries its receive time: CLOCK_MONOTONIC ns (live, real-time replay) or the
// replay timeline (fast replay), see RunMode.
struct Message {
  std::int64_t rx_mono_ns = 0;
  std::variant<EpochRef, CloudRef, ImuSample, EphemerisUpdate, BaseStationUpdate> body;
};

// Fixed set of slots, allocated and reserved at start-up. The free list is itself an SPSC queue:
// the producer (source thread) takes slots, the consumer (estimator) gives them back.
template <typename T>
class SlotPool {
 public:
  explicit SlotPool(std::size_t n) : slots_(n), free_(n) {
    for (std::size_t i = 0; i < n; ++i) free_.try_enqueue(static_cast<std::uint32_t>(i));
  }
  bool acquire(std::uint32_t* slot) { return free_.try_dequeue(*slot); }
  void release(std::uint32_t slot) { free_.try_enqueue(slot); }
  T& operator[](std::uint32_t slot) { return slots_[slot]; }
  const T& operator[](std::uint32_t slot) const { return slots_[slot]; }
  std::size_t size() const { return slots_.size(); }
  std::size_t free_approx() const { return free_.size_approx(); }

 private:
  std::vector<T> slots_;
  moodycamel::ReaderWriterQueue<std::uint32_t> free_;
};

// What a channel carries; decides the pools and how the estimator treats its messages.
enum class ChannelKind : std::uint8_t {
  kGnssRover,  // observation epochs that trigger an estimator step (+ ephemerides)
  kGnssBase,   // base/reference epochs for RTK stages (latest one kept) (+ ephemerides)
  kLidar,      // point clouds
  kImu,        // inertial samples
};
const char* to_string(ChannelKind kind);

struct ChannelOptions {
  std::string name;  // "ubx", "velodyne" ... (health reports)
  ChannelKind kind = ChannelKind::kGnssRover;
  std::size_t queue_capacity = 64;  // messages; a full queue drops the newest (counted)
  std::size_t pool_slots = 0;       // epoch/cloud slots; 0 = queue_capacity + 20
  // Measurement time = receive time - delay_ns (sensor and transport latency), used to pick the
  // inputs of an epoch and to count late ones.
  std::int64_t delay_ns = 0;
  std::size_t max_sats = 128;              // per epoch slot (reserved)
  std::size_t max_cloud_points = 140'000;  // per cloud slot (reserved; HDL-32E ~70 k / rev)
};

// Counters a source thread publishes (relaxed atomics; the estimator reads them for health).
struct ChannelCounters {
  std::atomic<std::uint64_t> messages{0};     // enqueued
  std::atomic<std::uint64_t> drops_queue{0};  // queue full (real time) -> dropped
  std::atomic<std::uint64_t> drops_pool{0};   // no free slot (real time) -> dropped
  std::atomic<std::uint64_t> bytes{0};        // bytes read from the device/file
  std::atomic<std::uint64_t> chunks{0};
  std::atomic<std::uint64_t> parse_errors{0};     // bad checksum + short payload + oversize
  std::atomic<std::uint64_t> unknown{0};          // valid frames of types not decoded
  std::atomic<std::uint64_t> skipped_bytes{0};    // garbage skipped while resynchronising
  std::atomic<std::uint64_t> read_errors{0};      // kError from the source (disconnect, I/O)
  std::atomic<std::uint64_t> timeouts{0};         // reads that returned nothing
  std::atomic<std::uint64_t> clock_backsteps{0};  // receive time went backwards (clamped)
  std::atomic<std::uint64_t> clock_jumps{0};      // receive time jumped forward > 10 s
  std::atomic<std::uint64_t> out_of_order{0};     // decoder dropped a message older than the last
  std::atomic<std::uint64_t> partial_scans{0};    // LiDAR revolutions not begun at the cut
  std::atomic<std::uint64_t> damaged_inputs{0};   // replay files that ended at damage (a cut or
                                                  // corrupt .gz, a truncated recording)
  std::atomic<std::int64_t> last_rx_ns{0};
};

inline constexpr std::size_t kLastErrorChars = 96;  // with the terminating NUL

// The newest source error as text, written by the source thread when an error happens and
// copied by the estimator thread into each health snapshot: a fixed buffer (no allocation) behind
// a mutex that is only ever held for a copy of at most kLastErrorChars bytes.
class LastError {
 public:
  void set(std::string_view text) {
    const std::lock_guard<std::mutex> lock(mutex_);
    const std::size_t n = std::min(text.size(), text_.size() - 1);
    std::memcpy(text_.data(), text.data(), n);
    text_[n] = '\0';
  }
  // NUL-terminated into out[0, size) (cut to fit).
  void copy_to(char* out, std::size_t size) const {
    if (size == 0) return;
    const std::lock_guard<std::mutex> lock(mutex_);
    const std::size_t n = std::min(std::strlen(text_.data()), size - 1);
    std::memcpy(out, text_.data(), n);
    out[n] = '\0';
  }

 private:
  mutable std::mutex mutex_;
  std::array<char, kLastErrorChars> text_{};
};

// One source's channel: its queue, its pools, its counters and its replay watermark.
class SourceChannel {
 public:
  // `wake` is signalled after every enqueue (the estimator waits on it); `backpressure` makes the
  // producer wait for space instead of dropping (fast replay only); `stop` ends such a wait.
  SourceChannel(ChannelOptions options, moodycamel::spsc_sema::LightweightSemaphore* wake,
                bool backpressure, const std::atomic<bool>* stop);

  const ChannelOptions& options() const { return options_; }
  const std::string& name() const { return options_.name; }
  ChannelKind kind() const { return options_.kind; }

  // --- producer side (the source thread) ---
  bool push_epoch(const ObsEpoch& epoch, std::int64_t rx_ns);
  bool push_cloud(const PointCloud& cloud, std::int64_t rx_ns);
  bool push_imu(const ImuSample& sample);  // sample.rx_mono_ns is its receive time
  bool push_ephemeris(const EphemerisUpdate& eph, std::int64_t rx_ns);
  bool push_base_station(const BaseStationUpdate& station, std::int64_t rx_ns);
  // Everything up to rx_ns has been delivered although no message was pushed (live timeouts).
  void advance_watermark(std::int64_t rx_ns);
  // The decoder's counters: framing (ParserStats) and messages it dropped as out of order.
  void set_parser_stats(const ParserStats& stats, std::uint64_t out_of_order);
  void end();  // no more messages (replay finished or the source failed for good)
  ChannelCounters& counters() { return counters_; }
  const ChannelCounters& counters() const { return counters_; }
  // The source's newest error ("" until one happens; kept after recovery, as the last one).
  LastError& last_error() { return last_error_; }
  const LastError& last_error() const { return last_error_; }
  // Receive time as the channel will stamp it: clamped to be non-decreasing (counted).
  std::int64_t monotone_rx(std::int64_t rx_ns);

  // --- consumer side (the estimator thread) ---
  Message* peek() { return queue_.peek(); }
  bool pop(Message* out) { return queue_.try_dequeue(*out); }
  bool ended() const { return ended_.load(std::memory_order_acquire); }
  std::int64_t watermark() const { return watermark_.load(std::memory_order_acquire); }
  std::size_t depth() const { return queue_.size_approx(); }
  ObsEpoch& epoch(std::uint32_t slot) { return (*epochs_)[slot]; }
  PointCloud& cloud(std::uint32_t slot) { return (*clouds_)[slot]; }
  void release_epoch(std::uint32_t slot) { epochs_->release(slot); }
  void release_cloud(std::uint32_t slot) { clouds_->release(slot); }

 private:
  bool enqueue(Message&& m);
  bool acquire(SlotPool<ObsEpoch>* pool, std::uint32_t* slot);
  bool acquire(SlotPool<PointCloud>* pool, std::uint32_t* slot);
  template <typename Pool>
  bool acquire_slot(Pool* pool, std::uint32_t* slot);

  ChannelOptions options_;
  moodycamel::spsc_sema::LightweightSemaphore* wake_;
  bool backpressure_;
  const std::atomic<bool>* stop_;
  moodycamel::ReaderWriterQueue<Message> queue_;
  std::unique_ptr<SlotPool<ObsEpoch>> epochs_;
  std::unique_ptr<SlotPool<PointCloud>> clouds_;
  ChannelCounters counters_;
  LastError last_error_;
  std::int64_t last_rx_ns_ = std::numeric_limits<std::int64_t>::min();
  std::atomic<std::int64_t> watermark_{std::numeric_limits<std::int64_t>::min()};
  std::atomic<bool> ended_{false};
};

}  // namespace canyon::runtime
