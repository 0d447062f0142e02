// The sky camera's worker: frames -> segmenter -> mask slots -> the estimator's epoch.
#include "daemon/runtime/sky_camera_worker.h"

#include <algorithm>
#include <chrono>
#include <opencv2/core.hpp>
#include <utility>

namespace canyon::runtime {
namespace {

constexpr std::int64_t kWaitSliceUs = 20'000;

// When a live frame was captured on CLOCK_MONOTONIC: the driver's buffer time when it is one
// (within a second of the read; a backend may give another clock), else the read time.
std::int64_t capture_mono_ns(const FrameInfo& info) {
  const std::int64_t d = info.device_ns - info.rx_mono_ns;
  return info.device_ns >= 0 && d > -1'000'000'000 && d <= 0 ? info.device_ns : info.rx_mono_ns;
}

}  // namespace

Result<std::unique_ptr<SkyCameraWorker>> SkyCameraWorker::create(
    const SkyCameraWorkerOptions& options, std::unique_ptr<FrameSource> source,
    std::unique_ptr<vision::SkySegmenter> segmenter, ReplayClock* clock) {
  auto cam = vision::FisheyeCamera::create(options.camera);
  if (!cam) return Error{"sky camera: " + cam.error().message};
  if (options.max_mask_age_ns < 0) return Error{"sky camera: negative mask age limit"};
  if (!source || !segmenter) return Error{"sky camera: no source or no segmenter"};
  if (auto r = source->open(); !r) return Error{source->describe() + ": " + r.error().message};
  if (source->width() != cam->width() || source->height() != cam->height()) {
    return Error{source->describe() + ": frames " + std::to_string(source->width()) + " x " +
                 std::to_string(source->height()) + " px, the camera model's " +
                 std::to_string(cam->width()) + " x " + std::to_string(cam->height())};
  }
  if (source->type() != CV_8UC3) return Error{source->describe() + ": frames are not 8-bit BGR"};
  return std::unique_ptr<SkyCameraWorker>(
      new SkyCameraWorker(options, std::move(source), std::move(segmenter), *cam, clock));
}

SkyCameraWorker::SkyCameraWorker(const SkyCameraWorkerOptions& options,
                                 std::unique_ptr<FrameSource> source,
                                 std::unique_ptr<vision::SkySegmenter> segmenter,
                                 const vision::FisheyeCamera& camera, ReplayClock* clock)
    : options_(options),
      source_(std::move(source)),
      segmenter_(std::move(segmenter)),
      camera_(camera),
      clock_(clock),
      pool_(std::max<std::size_t>(options.frame_slots, 1), source_->width(), source_->height(),
            source_->type()),
      slots_(std::max<std::size_t>(options.mask_slots, 3)),
      ready_(slots_.size()),
      free_(slots_.size()) {
  const std::size_t px = static_cast<std::size_t>(camera_.width()) * camera_.height();
  for (std::size_t i = 0; i < slots_.size(); ++i) {
    slots_[i].pixels.resize(px);
    free_.try_enqueue(static_cast<int>(i));
  }
}

std::string SkyCameraWorker::describe() const {
  return std::string(segmenter_->name()) + " on " + source_->describe();
}

void SkyCameraWorker::start(RunMode mode, const std::atomic<bool>* stop) {
  mode_ = mode;
  stop_ = stop;
}

std::int64_t SkyCameraWorker::frame_gpst_ns(const FrameInfo& info) const {
  if (options_.clock == FrameClock::kSidecarUnix) return unix_ns_to_gpst_ns(info.rx_mono_ns);
  // Live: the capture's CLOCK_MONOTONIC moved onto the (disciplined) system clock.
  const std::int64_t mono = capture_mono_ns(info);
  const std::int64_t unix_now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                    std::chrono::system_clock::now().time_since_epoch())
                                    .count();
  return unix_ns_to_gpst_ns(unix_now - (mono_now_ns() - mono));
}

int SkyCameraWorker::take_free_slot() {
  int slot = -1;
  if (free_.try_dequeue(slot)) return slot;
  if (mode_ != RunMode::kFast) return -1;
  while (!stopping()) {
    worker_wake_.wait([&] { return free_.peek() != nullptr || stopping(); }, kWaitSliceUs);
    if (free_.try_dequeue(slot)) return slot;
  }
  return -1;
}

void SkyCameraWorker::run() {
  const bool fast = mode_ == RunMode::kFast;
  while (!stopping()) {
    int fslot = FramePool::kNoSlot;
    const FrameStatus st = source_->next(&pool_, &fslot);
    if (st == FrameStatus::kEnd) break;
    if (st == FrameStatus::kDropped) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    if (st == FrameStatus::kError) {
      errors_.fetch_add(1, std::memory_order_relaxed);
      if (options_.clock == FrameClock::kSidecarUnix) break;  // a replay does not heal
      sleep_until_mono_ns(mono_now_ns() + 100'000'000, stop_);
      continue;
    }
    const Frame& f = pool_.frame(fslot);
    const std::int64_t t_ns = frame_gpst_ns(f.info);
    // Replay: the frame arrives when the timeline says (real time: sleeps until then).
    std::int64_t due_ns = mono_now_ns();
    if (options_.clock == FrameClock::kSidecarUnix && clock_ != nullptr) {
      clock_->deliver(t_ns, &due_ns);
    } else {
      due_ns = capture_mono_ns(f.info);
    }
    received_.fetch_add(1, std::memory_order_relaxed);
    if (!fast && mono_now_ns() - due_ns > options_.budget_ns) {
      // Arrived while the worker was busy with the one before: the next is fresher.
      dropped_.fetch_add(1, std::memory_order_relaxed);
      pool_.release(fslot);
      continue;
    }
    const int m = take_free_slot();
    if (m < 0) {
      if (!stopping()) dropped_.fetch_add(1, std::memory_order_relaxed);
      pool_.release(fslot);
      continue;
    }
    MaskSlot& out = slots_[static_cast<std::size_t>(m)];
    const vision::ImageView iv{f.image.cols, f.image.rows, f.image.channels(),
                               static_cast<std::ptrdiff_t>(f.image.step[0]), f.image.data};
    const vision::MaskView mv{camera_.width(), camera_.height(), camera_.width(),
                              out.pixels.data()};
    const std::int64_t t0 = mono_now_ns();
    const vision::SegmentStatus s = segmenter_->segment(iv, mv);
    const std::int64_t dt = mono_now_ns() - t0;
    pool_.release(fslot);
    seg_time_.add(dt);
    seg_p50_ms_.store(seg_time_.percentile_ms(50.0), std::memory_order_relaxed);
    seg_p99_ms_.store(seg_time_.percentile_ms(99.0), std::memory_order_relaxed);
    seg_max_ms_.store(seg_time_.max_ms(), std::memory_order_relaxed);
    if (s != vision::SegmentStatus::kOk) {
      errors_.fetch_add(1, std::memory_order_relaxed);
      free_.try_enqueue(m);  // the worker's own: room for every slot
      continue;
    }
    if (!fast && dt > options_.budget_ns) over_budget_.fetch_add(1, std::memory_order_relaxed);
    out.t_ns = t_ns;
    ready_.try_enqueue(m);  // never full: the ring holds every slot
    segmented_.fetch_add(1, std::memory_order_relaxed);
    estimator_wake_.notify();
  }
  done_.store(true, std::memory_order_seq_cst);
  estimator_wake_.notify();
}

void SkyCameraWorker::close() {
  closing_.store(true, std::memory_order_seq_cst);
  worker_wake_.notify();
}

void SkyCameraWorker::give_back(int slot) {
  free_.try_enqueue(slot);
  worker_wake_.notify();
}

void SkyCameraWorker::advance(std::int64_t epoch_ns) {
  for (;;) {
    if (pending_ < 0 && !ready_.try_dequeue(pending_)) {
      pending_ = -1;
      break;
    }
    if (slots_[static_cast<std::size_t>(pending_)].t_ns > epoch_ns) break;
    if (current_ >= 0) {
      if (!current_used_) unused_.fetch_add(1, std::memory_order_relaxed);
      give_back(current_);
    }
    current_ = pending_;
    current_used_ = false;
    pending_ = -1;
  }
}

void SkyCameraWorker::catch_up(std::int64_t epoch_ns) {
  advance(epoch_ns);
  if (mode_ == RunMode::kFast) {
    // Every frame up to the epoch segmented: a later one waits, or the source has ended.
    auto settled = [&] { return pending_ >= 0 || ready_.peek() != nullptr || worker_done(); };
    while (pending_ < 0 && !(stop_ != nullptr && stop_->load(std::memory_order_relaxed))) {
      estimator_wake_.wait(settled, kWaitSliceUs);
      const bool done = worker_done();  // before the last look at the queue
      advance(epoch_ns);
      if (done && ready_.peek() == nullptr) break;
    }
  }
}

bool SkyCameraWorker::prepare(std::int64_t epoch_ns, std::span<const AttitudeSample> attitude,
                              SkyMaskInput* out) {
  catch_up(epoch_ns);
  SkyMaskForEpoch in;
  if (current_ >= 0) {
    const MaskSlot& c = slots_[static_cast<std::size_t>(current_)];
    in.mask = vision::SkyMaskView{c.pixels.data(), camera_.width(), camera_.height(),
                                  static_cast<std::size_t>(camera_.width())};
    in.mask_t_ns = c.t_ns;
  }
  in.epoch_ns = epoch_ns;
  in.max_age_ns = options_.max_mask_age_ns;
  in.camera = &camera_;
  in.camera_to_body = options_.camera_to_body;
  switch (sky_mask_for_epoch(in, attitude, out)) {
    case SkyMaskUse::kUsed:
      current_used_ = true;
      with_mask_.fetch_add(1, std::memory_order_relaxed);
      return true;
    case SkyMaskUse::kNoMask:
      no_mask_.fetch_add(1, std::memory_order_relaxed);
      break;
    case SkyMaskUse::kTooOld:
      too_old_.fetch_add(1, std::memory_order_relaxed);
      break;
    case SkyMaskUse::kNoAttitude:
      no_attitude_.fetch_add(1, std::memory_order_relaxed);
      break;
  }
  return false;
}

void SkyCameraWorker::health(CameraWorkerHealth* out) const {
  out->active = true;
  out->frames_received = received_.load(std::memory_order_relaxed);
  out->frames_segmented = segmented_.load(std::memory_order_relaxed);
  out->frames_dropped = dropped_.load(std::memory_order_relaxed);
  out->frames_over_budget = over_budget_.load(std::memory_order_relaxed);
  out->frame_errors = errors_.load(std::memory_order_relaxed);
  out->segment_p50_ms = seg_p50_ms_.load(std::memory_order_relaxed);
  out->segment_p99_ms = seg_p99_ms_.load(std::memory_order_relaxed);
  out->segment_max_ms = seg_max_ms_.load(std::memory_order_relaxed);
  out->epochs_with_mask = with_mask_.load(std::memory_order_relaxed);
  out->epochs_no_mask = no_mask_.load(std::memory_order_relaxed);
  out->epochs_mask_too_old = too_old_.load(std::memory_order_relaxed);
  out->epochs_no_attitude = no_attitude_.load(std::memory_order_relaxed);
  out->epochs_lidar_only = out->epochs_no_mask + out->epochs_mask_too_old + out->epochs_no_attitude;
  out->masks_unused = unused_.load(std::memory_order_relaxed);
}

}  // namespace canyon::runtime
