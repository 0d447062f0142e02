// canyond's sky-camera channel: frames from a FrameSource (the image-sequence replay, a V4L2
// camera) segmented on a worker thread of their own into sky masks, handed to the estimator
// thread through lock-free single-producer queues of preallocated mask slots.
#pragma once

#include <readerwriterqueue/readerwriterqueue.h>

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/lidar/deskew.h"
#include "core/nlos/camera_nlos.h"
#include "core/vision/fisheye_camera.h"
#include "core/vision/sky_segmenter.h"
#include "daemon/runtime/estimator.h"
#include "daemon/runtime/notifier.h"
#include "daemon/runtime/output.h"
#include "daemon/runtime/time_base.h"
#include "drivers/camera/frame_pool.h"
#include "drivers/camera/frame_source.h"

namespace canyon::runtime {

// How a frame's time becomes GPST.
enum class FrameClock : std::uint8_t {
  kSidecarUnix,  // replay: FrameInfo::rx_mono_ns is the sidecar's Unix UTC ns (canyon sim's)
  kMonotonic,    // live: CLOCK_MONOTONIC (the V4L2 buffer time), mapped through the system clock
};

struct SkyCameraWorkerOptions {
  vision::FisheyeOptions camera;
  Eigen::Matrix3d camera_to_body = Eigen::Matrix3d::Identity();
  std::int64_t max_mask_age_ns = kDefaultMaxMaskAgeNs;
  // Real time: a frame that waited longer than this for the worker (it arrived while the worker
  // was busy) is dropped; a segmentation that takes longer is counted. Not used in --fast.
  std::int64_t budget_ns = 100'000'000;
  FrameClock clock = FrameClock::kSidecarUnix;
  std::size_t mask_slots = 4;  // the estimator holds two (the epoch's and the next), >= 3
  std::size_t frame_slots = 2;
};

// Threads: run() on the camera worker thread; prepare(), close(), health() on the estimator's
// (health() on any).
//
// Hand-off: the worker takes a free mask slot (queue `free_`), segments into it and pushes the
// slot index on `ready_`; the estimator pops ready masks in time order, keeps the newest not
// later than the epoch (and the first later one, for the next epochs) and gives the superseded
// ones back on `free_`. Both queues are moodycamel SPSC rings sized at construction; nothing is
// allocated after start-up. The estimator never waits in real time (a mask not ready is a mask
// not there: the older one within the age limit, else LiDAR only, counted); in --fast it waits
// until the worker has segmented every frame up to the epoch (deterministic: the output equals
// `canyon solve --nlos ... --sky-images`), and the worker waits for a free slot instead of
// dropping a frame.
class SkyCameraWorker {
 public:
  // Opens the source; its frames must have the camera model's size (colour, 8 bit).
  static Result<std::unique_ptr<SkyCameraWorker>> create(
      const SkyCameraWorkerOptions& options, std::unique_ptr<FrameSource> source,
      std::unique_ptr<vision::SkySegmenter> segmenter, ReplayClock* clock);

  // Before the threads start.
  void start(RunMode mode, const std::atomic<bool>* stop);
  void run();
  // The estimator is done: the worker stops at its next frame or wait.
  void close();

  // --fast: waits until every frame up to the epoch is segmented (or the source ended); real
  // time: takes what is ready. Before the epoch's processing time starts.
  void catch_up(std::int64_t epoch_ns);
  // catch_up(), then the epoch's mask into *out (null mask: none for this epoch, counted).
  // `attitude` is the body attitude track (time order) to interpolate the epoch's from.
  bool prepare(std::int64_t epoch_ns, std::span<const AttitudeSample> attitude, SkyMaskInput* out);
  void health(CameraWorkerHealth* out) const;
  std::string describe() const;

 private:
  SkyCameraWorker(const SkyCameraWorkerOptions& options, std::unique_ptr<FrameSource> source,
                  std::unique_ptr<vision::SkySegmenter> segmenter,
                  const vision::FisheyeCamera& camera, ReplayClock* clock);
  struct MaskSlot {
    std::vector<std::uint8_t> pixels;
    std::int64_t t_ns = 0;  // GPST of the frame
  };
  bool stopping() const {
    return closing_.load(std::memory_order_seq_cst) ||
           (stop_ != nullptr && stop_->load(std::memory_order_relaxed));
  }
  bool worker_done() const { return done_.load(std::memory_order_acquire); }
  std::int64_t frame_gpst_ns(const FrameInfo& info) const;
  // Worker: a free mask slot (--fast: waits for one), or -1.
  int take_free_slot();
  // Estimator: the ready masks up to the epoch into current_, the first later one in pending_.
  void advance(std::int64_t epoch_ns);
  void give_back(int slot);

  SkyCameraWorkerOptions options_;
  std::unique_ptr<FrameSource> source_;
  std::unique_ptr<vision::SkySegmenter> segmenter_;
  vision::FisheyeCamera camera_;
  ReplayClock* clock_;
  FramePool pool_;
  std::vector<MaskSlot> slots_;
  moodycamel::ReaderWriterQueue<int> ready_;  // worker -> estimator
  moodycamel::ReaderWriterQueue<int> free_;   // estimator -> worker
  RunMode mode_ = RunMode::kFast;
  const std::atomic<bool>* stop_ = nullptr;
  std::atomic<bool> closing_{false};
  std::atomic<bool> done_{false};
  Notifier worker_wake_;     // a slot is free, close
  Notifier estimator_wake_;  // a mask is ready, the worker is done

  // Estimator thread.
  int current_ = -1, pending_ = -1;
  bool current_used_ = false;

  // Health (relaxed atomics).
  std::atomic<std::uint64_t> received_{0}, segmented_{0}, dropped_{0}, over_budget_{0};
  std::atomic<std::uint64_t> errors_{0};
  std::atomic<std::uint64_t> with_mask_{0}, no_mask_{0}, too_old_{0}, no_attitude_{0};
  std::atomic<std::uint64_t> unused_{0};
  std::atomic<double> seg_p50_ms_{0.0}, seg_p99_ms_{0.0}, seg_max_ms_{0.0};
  LatencyHistogram seg_time_{1'000'000'000};  // worker thread
};

}  // namespace canyon::runtime
