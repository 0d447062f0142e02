// Seed-A aiding: attitude history and scan hand-over (estimator), odometry (LiDAR worker), map
// per epoch (estimator), and the gate between them.
#include "daemon/runtime/lidar_nlos_aiding.h"

#include <algorithm>

namespace canyon::runtime {
namespace {

// Waits re-check their condition at least this often (stop flag, a lost race at start-up).
constexpr std::int64_t kWaitSliceUs = 20'000;

}  // namespace

LidarNlosAiding::LidarNlosAiding(const LidarNlosAidingOptions& options)
    : options_(options),
      pipeline_(options.lidar, options.body_T_lidar, options.max_map_age_ns),
      // q_enu_body = q_enu_imu * q_imu_body, q_imu_body = (body_R_imu)^T.
      q_imu_body_(options.body_T_imu.rotation().transpose()) {
  options_.attitude_history = std::max<std::size_t>(options_.attitude_history, 16);
  options_.worker_queue = std::max<std::size_t>(options_.worker_queue, 1);
  options_.max_attitude_per_scan = std::max<std::size_t>(options_.max_attitude_per_scan, 4);
  attitude_.reserve(2 * options_.attitude_history);
  scratch_.points.reserve(options_.max_cloud_points);
  jobs_.resize(options_.worker_queue);
  for (ScanJob& j : jobs_) j.attitude.reserve(options_.max_attitude_per_scan);
  if (options_.lio) {
    lio_ = std::make_unique<fusion::LioEstimator>(options_.lio_options, options_.imu_T_lidar);
    options_.imu_history = std::max<std::size_t>(options_.imu_history, 16);
    lio_imu_.resize(options_.imu_history);
    imu_q_ = std::make_unique<moodycamel::ReaderWriterQueue<ImuSample>>(
        std::max<std::size_t>(options_.imu_queue, 16));
    fix_q_ = std::make_unique<moodycamel::ReaderWriterQueue<fusion::LioGnssFix>>(
        std::max<std::size_t>(options_.fix_queue, 4));
    if (options_.landmarks) {
      landmark_set_ = std::make_unique<fusion::LandmarkSet>(options_.landmark_options);
    }
  }
}

// ---- LIO ----------------------------------------------------------------------------------

void LidarNlosAiding::lio_keep_imu(const ImuSample& s) {
  const std::size_t k = lio_imu_.size();
  if (lio_imu_n_ == k) {  // the oldest goes: a scan that needed it is long gone
    lio_imu_head_ = (lio_imu_head_ + 1) % k;
    --lio_imu_n_;
  }
  lio_imu_[(lio_imu_head_ + lio_imu_n_) % k] = s;
  ++lio_imu_n_;
}

void LidarNlosAiding::lio_take_queued() {
  ImuSample s;
  while (imu_q_->try_dequeue(s)) lio_keep_imu(s);
}

void LidarNlosAiding::lio_scan(std::int64_t end_ns) {
  lio_take_queued();
  // As LioEstimator::add_imu_through: up to the first sample past the scan's end.
  const std::size_t k = lio_imu_.size();
  while (lio_imu_n_ > 0) {
    const ImuSample& s = lio_imu_[lio_imu_head_];
    lio_->add_imu(s);
    const bool past = s.gnss_time_ns > end_ns;
    lio_imu_head_ = (lio_imu_head_ + 1) % k;
    --lio_imu_n_;
    if (past) break;
  }
  // The fixes of the epochs before the scan's end (`canyon solve` processes a scan ending at e
  // before the epoch at e, and gives that epoch's fix to the next scan).
  for (const fusion::LioGnssFix* f = fix_q_->peek(); f != nullptr && f->t_ns < end_ns;
       f = fix_q_->peek()) {
    fusion::give_fix(lio_.get(), *f);
    fix_q_->pop();
  }
  lio_->add_scan(scratch_);
  ++lio_scans_;
  const fusion::LioSnapshot snap = fusion::snapshot_of(*lio_);
  // The landmarks change only with a scan: measured here, off the estimator thread.
  if (landmark_set_) landmark_set_->measure(*lio_, options_.lever_arm_m, &landmark_work_);
  const std::lock_guard<std::mutex> lock(snapshot_mu_);
  snapshot_ = snap;
  have_snapshot_ = lio_->started();
  if (landmark_set_) landmarks_ = landmark_work_;
}

bool LidarNlosAiding::latest(fusion::LioSnapshot* out) const {
  if (!lio_) return false;
  if (!threaded_ || mode_ == RunMode::kFast) {
    // Inline, or --fast (the worker is idle at an epoch: prepare() waited for it).
    const std::lock_guard<std::mutex> lock(snapshot_mu_);
    read_ = snapshot_;
    have_read_ = have_snapshot_;
  } else if (snapshot_mu_.try_lock()) {
    // Real time: never wait; while the worker writes, the copy taken before serves.
    read_ = snapshot_;
    have_read_ = have_snapshot_;
    snapshot_mu_.unlock();
  }
  if (!have_read_) return false;
  *out = read_;
  return true;
}

bool LidarNlosAiding::landmarks(fusion::LandmarkScan* out) {
  if (!landmark_set_) {
    out->n = 0;
    return false;
  }
  if (!threaded_ || mode_ == RunMode::kFast) {
    const std::lock_guard<std::mutex> lock(snapshot_mu_);
    landmarks_read_ = landmarks_;
  } else if (snapshot_mu_.try_lock()) {
    landmarks_read_ = landmarks_;
    snapshot_mu_.unlock();
  }
  *out = landmarks_read_;
  return out->n > 0;
}

void LidarNlosAiding::add_fix(const fusion::LioGnssFix& fix) {
  if (!fix_q_) return;
  if (!fix_q_->try_enqueue(fix)) lio_fixes_dropped_.fetch_add(1, std::memory_order_relaxed);
}

void LidarNlosAiding::on_imu(const ImuSample& s) {
  if (imu_q_ && s.gnss_time_ns != 0 && !imu_q_->try_enqueue(s)) {
    lio_imu_dropped_.fetch_add(1, std::memory_order_relaxed);
  }
  if (!s.has_attitude) return;
  if (s.gnss_time_ns == 0) {
    ++samples_without_time_;
    return;
  }
  if (attitude_.size() == attitude_.capacity()) {
    attitude_.erase(attitude_.begin(),
                    attitude_.begin() + static_cast<std::ptrdiff_t>(options_.attitude_history));
  }
  AttitudeSample a;
  a.t_ns = s.gnss_time_ns;
  a.q_enu_body = (s.attitude * q_imu_body_).normalized();
  // Samples come in time order from one device; a step back (device reset) restarts the track.
  if (!attitude_.empty() && a.t_ns < attitude_.back().t_ns) attitude_.clear();
  attitude_.push_back(a);
}

void LidarNlosAiding::copy_scan(const PointCloud& cloud) {
  scratch_.t_start_mono_ns = cloud.t_start.ns;
  scratch_.t_start = cloud.t_start;
  scratch_.has_gnss_time = true;
  scratch_.rings = cloud.rings;
  scratch_.points.assign(cloud.points.begin(), cloud.points.end());
}

void LidarNlosAiding::process_inline(const PointCloud& cloud,
                                     std::span<const AttitudeSample> attitude) {
  copy_scan(cloud);
  pipeline_.add_scan(scratch_, attitude);
  if (lio_) lio_scan(scan_end_ns(scratch_));
  scans_processed_.fetch_add(1, std::memory_order_relaxed);
}

void LidarNlosAiding::on_scan(const PointCloud& cloud) {
  const std::uint64_t call = calls_++;
  if (!cloud.has_gnss_time) {
    ++scans_without_time_;  // cannot be put next to the attitude and the epochs
    return;
  }
  std::int32_t dt_max = 0;
  for (const LidarPoint& p : cloud.points) dt_max = std::max(dt_max, p.dt_ns);
  const std::int64_t end_ns = cloud.t_start.ns + dt_max;
  have_scan_ = true;
  last_scan_end_ns_ = end_ns;
  // The attitude as it is now (an IMU sample past the scan's end has arrived): the worker gets
  // a copy, so the track can move on meanwhile and the odometry still sees the same samples.
  const auto att = attitude_covering(attitude_, cloud.t_start.ns, end_ns);
  if (!threaded_) {
    process_inline(cloud, att);
    return;
  }
  const std::size_t k = jobs_.size();
  const std::uint64_t n = enqueued_.load(std::memory_order_relaxed);
  auto has_room = [&] { return n - scans_in(map_state_.load(std::memory_order_acquire)) < k; };
  if (mode_ == RunMode::kFast) {
    while (!has_room() && !stopping() && !worker_gone()) {
      estimator_wake_.wait([&] { return has_room() || worker_gone(); }, kWaitSliceUs);
    }
  }
  if (!has_room() || worker_gone()) {
    // Real time: the worker is `worker_queue` revolutions behind; this one is not processed
    // (the odometry bridges the gap with its motion model). Counted, published in Health.
    scans_dropped_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  ScanJob& job = jobs_[n % k];
  job.cloud = &cloud;
  job.call = call;
  job.end_ns = end_ns;
  const std::size_t m = std::min(att.size(), job.attitude.capacity());
  if (m < att.size()) ++attitude_truncated_;
  job.attitude.assign(att.begin(), att.begin() + static_cast<std::ptrdiff_t>(m));
  enqueued_.store(n + 1, std::memory_order_release);
  worker_wake_.notify();
}

std::uint64_t LidarNlosAiding::scans_released() const {
  if (!threaded_ || worker_gone()) return calls_;
  const std::uint64_t r = released_.load(std::memory_order_acquire);
  if (r < enqueued_.load(std::memory_order_relaxed)) return jobs_[r % jobs_.size()].call;
  return calls_;
}

void LidarNlosAiding::wait_scans_released(std::uint64_t n) {
  while (scans_released() < n && !stopping() && !worker_gone()) {
    estimator_wake_.wait([&] { return scans_released() >= n || worker_gone(); }, kWaitSliceUs);
  }
}

bool LidarNlosAiding::try_gate(std::uint64_t* state) {
  std::uint64_t s = map_state_.load(std::memory_order_seq_cst);
  // A failed exchange reloads `s`: retried while the gate stays free (a skipped scan counted).
  while ((s & kGateMask) == kGateFree) {
    if (map_state_.compare_exchange_weak(s, s | kGateEstimator, std::memory_order_seq_cst)) {
      holding_gate_ = true;
      break;
    }
  }
  *state = s;
  return holding_gate_;
}

void LidarNlosAiding::release_gate() {
  if (!holding_gate_) return;
  holding_gate_ = false;
  map_state_.fetch_sub(kGateEstimator, std::memory_order_seq_cst);
  worker_wake_.notify();
}

void LidarNlosAiding::before_epoch(std::int64_t epoch_gnss_ns) {
  if (options_.camera != nullptr) options_.camera->catch_up(epoch_gnss_ns);
  if (!threaded_ || mode_ != RunMode::kFast) return;
  const std::uint64_t handed = enqueued_.load(std::memory_order_relaxed);
  auto caught_up = [&] {
    return scans_in(map_state_.load(std::memory_order_acquire)) == handed || worker_gone();
  };
  while (!caught_up() && !stopping()) estimator_wake_.wait(caught_up, kWaitSliceUs);
}

void LidarNlosAiding::finish_epoch() { release_gate(); }

bool LidarNlosAiding::prepare(const ObsEpoch& epoch, const PointCloud* /*cloud*/,
                              const ImuSample* /*imu*/, EpochContext* ctx) {
  map_ = LidarMapInput{};
  ctx->lidar_map = &map_;
  map_used_ = false;
  if (!have_first_epoch_) {
    have_first_epoch_ = true;
    first_epoch_ns_ = epoch.t.ns;
  }
  // The newest scan handed over, processed or not: the rule is about the LiDAR source.
  const std::int64_t since = have_scan_ ? last_scan_end_ns_ : first_epoch_ns_;
  if (epoch.t.ns - since > options_.lidar_timeout_ns) {
    ++epochs_lidar_lost_;
    return false;
  }
  if (options_.camera != nullptr) {
    // Once per epoch: the rungs that share this provider (RTK-NE, fusion, CR-WLS) see one mask.
    if (!sky_prepared_ || sky_epoch_ns_ != epoch.t.ns) {
      sky_ok_ = options_.camera->prepare(epoch.t.ns, attitude_, &sky_);
      sky_epoch_ns_ = epoch.t.ns;
      sky_prepared_ = true;
    }
    ctx->sky_mask = sky_ok_ ? &sky_ : nullptr;
  }
  if (!threaded_) {
    map_used_ = pipeline_.apply_map(epoch.t.ns, &map_);
    return true;
  }
  const std::uint64_t handed = enqueued_.load(std::memory_order_relaxed);
  std::uint64_t state = 0;
  if (mode_ == RunMode::kFast) {
    // Deterministic: every scan handed over so far is in the map, as if the odometry ran here.
    auto ready = [&] {
      const std::uint64_t s = map_state_.load(std::memory_order_seq_cst);
      return scans_in(s) == handed && (s & kGateMask) == kGateFree;
    };
    for (;;) {
      if (ready() && try_gate(&state) && scans_in(state) == handed) break;
      release_gate();
      if (stopping() || worker_gone()) break;
      estimator_wake_.wait([&] { return ready() || worker_gone(); }, kWaitSliceUs);
    }
    if (!holding_gate_) {  // stopped
      return false;
    }
    map_used_ = pipeline_.apply_map(epoch.t.ns, &map_);
    return true;
  }
  // Real time: never wait. With the gate the map cannot change until finish_epoch(); the scans
  // are in time order, so the first one not in the map says whether the map is current.
  const bool gate = try_gate(&state);
  const std::uint64_t done = scans_in(state);
  const bool current = done == handed || jobs_[done % jobs_.size()].end_ns > epoch.t.ns;
  if (gate && current) {
    map_used_ = pipeline_.apply_map(epoch.t.ns, &map_);
    return true;
  }
  late_map_epochs_.fetch_add(1, std::memory_order_relaxed);
  if (gate) {
    // The map without the newest scan(s), if young enough for the motion shift.
    if (pipeline_.apply_map(epoch.t.ns, &map_)) {
      late_map_old_.fetch_add(1, std::memory_order_relaxed);
      map_used_ = true;
      return true;
    }
    release_gate();
  }
  // The worker is inserting (the map is changing) or the older map is too old: next rung.
  late_map_fallback_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void LidarNlosAiding::start_worker(RunMode mode, const std::atomic<bool>* stop) {
  mode_ = mode;
  stop_ = stop;
  threaded_ = true;
}

void LidarNlosAiding::worker_run() {
  const std::size_t k = jobs_.size();
  for (;;) {
    // At least every wait slice, so the queue never fills while no scan comes.
    if (lio_) lio_take_queued();
    const std::uint64_t n = scans_in(map_state_.load(std::memory_order_acquire));
    if (n == enqueued_.load(std::memory_order_acquire)) {
      if (closing_.load(std::memory_order_seq_cst) || stopping()) break;
      worker_wake_.wait(
          [&] {
            return enqueued_.load(std::memory_order_acquire) > n ||
                   closing_.load(std::memory_order_seq_cst) || stopping();
          },
          kWaitSliceUs);
      continue;
    }
    const ScanJob& job = jobs_[n % k];
    const bool stale = mode_ != RunMode::kFast &&
                       enqueued_.load(std::memory_order_acquire) - n > options_.worker_backlog + 1;
    if (stale || stopping() || (closing_.load(std::memory_order_seq_cst) && !drain_.load())) {
      // Real time, behind: the newer scans matter more than this one (counted as dropped).
      if (stale) scans_dropped_.fetch_add(1, std::memory_order_relaxed);
      scans_skipped_.fetch_add(1, std::memory_order_relaxed);
      released_.store(n + 1, std::memory_order_release);
      map_state_.fetch_add(kScanUnit, std::memory_order_seq_cst);
      estimator_wake_.notify();
      continue;
    }
    const std::int64_t t0 = mono_now_ns();
    copy_scan(*job.cloud);
    released_.store(n + 1, std::memory_order_release);  // the pool slot may go back
    estimator_wake_.notify();
    if (options_.debug_scan_delay_ns > 0) {
      sleep_until_mono_ns(mono_now_ns() + options_.debug_scan_delay_ns, stop_);
    }
    // Registration only reads the map (an epoch may query it meanwhile); the gate is held for
    // the insert alone.
    pipeline_.register_scan(scratch_, job.attitude);
    // The LIO does not read the map the epochs query (it has its own): before the gate.
    if (lio_) lio_scan(job.end_ns);
    const std::int64_t t1 = mono_now_ns();
    for (;;) {
      std::uint64_t s = map_state_.load(std::memory_order_seq_cst);
      if ((s & kGateMask) == kGateFree &&
          map_state_.compare_exchange_strong(s, s | kGateWorker, std::memory_order_seq_cst)) {
        break;
      }
      // The estimator is querying the map for an epoch (at most its NLOS-aided WLS).
      worker_wake_.wait(
          [&] { return (map_state_.load(std::memory_order_seq_cst) & kGateMask) == kGateFree; },
          kWaitSliceUs);
    }
    const std::int64_t t2 = mono_now_ns();
    pipeline_.commit_scan();
    // In the map and the gate open, in one store (only this thread changes the count).
    map_state_.store((n + 1) * kScanUnit + kGateFree, std::memory_order_seq_cst);
    estimator_wake_.notify();
    const std::int64_t t3 = mono_now_ns();
    // The worker's own time per scan: copy, (test delay,) registration, insert; not the wait
    // for the gate.
    scan_time_.add((t1 - t0) + (t3 - t2));
    scan_p50_ms_.store(scan_time_.percentile_ms(50.0), std::memory_order_relaxed);
    scan_p99_ms_.store(scan_time_.percentile_ms(99.0), std::memory_order_relaxed);
    scan_max_ms_.store(scan_time_.max_ms(), std::memory_order_relaxed);
    scans_processed_.fetch_add(1, std::memory_order_relaxed);
  }
  worker_exited_.store(true, std::memory_order_seq_cst);
  estimator_wake_.notify();
}

void LidarNlosAiding::close(bool drain) {
  release_gate();
  if (options_.camera != nullptr) options_.camera->close();
  if (!threaded_) return;
  drain_.store(drain);
  closing_.store(true, std::memory_order_seq_cst);
  worker_wake_.notify();
  // Until the worker has let go of every handed cloud: it exits once the ring is empty.
  while (!worker_gone()) estimator_wake_.wait([&] { return worker_gone(); }, kWaitSliceUs);
}

void LidarNlosAiding::camera_health(CameraWorkerHealth* out) const {
  if (options_.camera != nullptr) options_.camera->health(out);
}

void LidarNlosAiding::health(LidarWorkerHealth* out) const {
  out->active = threaded_;
  const std::uint64_t e = enqueued_.load(std::memory_order_relaxed);
  const std::uint64_t c = scans_in(map_state_.load(std::memory_order_relaxed));
  out->queue_depth = e > c ? e - c : 0;
  out->scans_processed = scans_processed_.load(std::memory_order_relaxed);
  out->scans_dropped = scans_dropped_.load(std::memory_order_relaxed);
  out->scan_p50_ms = scan_p50_ms_.load(std::memory_order_relaxed);
  out->scan_p99_ms = scan_p99_ms_.load(std::memory_order_relaxed);
  out->scan_max_ms = scan_max_ms_.load(std::memory_order_relaxed);
  out->late_map_epochs = late_map_epochs_.load(std::memory_order_relaxed);
  out->late_map_old = late_map_old_.load(std::memory_order_relaxed);
  out->late_map_fallback = late_map_fallback_.load(std::memory_order_relaxed);
}

}  // namespace canyon::runtime
