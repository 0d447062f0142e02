// The RTK-IG rung: front half per epoch on the estimator thread, the window on its worker.
#include "daemon/runtime/rtk_ig_worker.h"

#include <algorithm>
#include <cmath>

#include "daemon/runtime/time_base.h"

namespace canyon::runtime {
namespace {

constexpr std::int64_t kWaitSliceUs = 20'000;

}  // namespace

RtkIgWorker::RtkIgWorker(const RtkIgWorkerOptions& options, const MotionHoldOptions& prediction)
    : SnapshotStage(prediction),
      options_(options),
      front_(options.ig),
      window_(options.ig),
      slots_(std::max<std::size_t>(options.slots, 2)),
      free_(slots_.size()),
      ready_(slots_.size()),
      results_(slots_.size() + 1),
      move_pre_(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), options.ig.noise),
      imu_(std::max<std::size_t>(options.imu_history, 16)),
      lag_(5'000'000'000) {
  for (std::size_t i = 0; i < slots_.size(); ++i) free_.try_enqueue(static_cast<int>(i));
  move_pre_.reserve(fusion::kRtkIgImuSteps);
}

void RtkIgWorker::start_worker(RunMode mode, const std::atomic<bool>* stop) {
  mode_ = mode;
  stop_ = stop;
  threaded_ = true;
}

void RtkIgWorker::worker_run() {
  for (;;) {
    int slot = -1;
    if (!ready_.try_dequeue(slot)) {
      if (closing_.load(std::memory_order_seq_cst) &&
          (!drain_.load(std::memory_order_relaxed) || ready_.peek() == nullptr)) {
        break;
      }
      if (stop_ != nullptr && stop_->load(std::memory_order_relaxed)) break;
      worker_wake_.wait([&] { return ready_.peek() != nullptr || stopping(); }, kWaitSliceUs);
      continue;
    }
    if (closing_.load(std::memory_order_seq_cst) && !drain_.load(std::memory_order_relaxed)) {
      break;
    }
    const std::int64_t t0 = mono_now_ns();
    if (options_.debug_solve_delay_ns > 0) {
      sleep_until_mono_ns(t0 + options_.debug_solve_delay_ns, stop_);
    }
    window_.process(slots_[static_cast<std::size_t>(slot)], &work_);
    const std::int64_t dt = mono_now_ns() - t0;
    solve_time_.add(dt);
    solve_p50_ms_.store(solve_time_.percentile_ms(50.0), std::memory_order_relaxed);
    solve_p99_ms_.store(solve_time_.percentile_ms(99.0), std::memory_order_relaxed);
    solve_max_ms_.store(solve_time_.max_ms(), std::memory_order_relaxed);
    results_.try_enqueue(work_);  // room for every slot's result
    free_.try_enqueue(slot);
    solved_.fetch_add(1, std::memory_order_relaxed);
    estimator_wake_.notify();
  }
  done_.store(true, std::memory_order_seq_cst);
  estimator_wake_.notify();
}

void RtkIgWorker::close(bool drain) {
  drain_.store(drain, std::memory_order_relaxed);
  closing_.store(true, std::memory_order_seq_cst);
  worker_wake_.notify();
}

std::int64_t RtkIgWorker::take_waited_ns() {
  const std::int64_t w = waited_ns_;
  waited_ns_ = 0;
  return w;
}

void RtkIgWorker::reset_solver() {
  // The window half restarts with the front half's next start keyframe (a new window id);
  // results of the old window that are still on their way are ignored.
  front_.reset();
  have_latest_ = false;
  imu_n_ = 0;
}

void RtkIgWorker::keep_imu(std::span<const ImuSample> samples) {
  for (const ImuSample& s : samples) {
    if (!s.has_accel || !s.has_gyro || s.gnss_time_ns == 0) continue;
    if (imu_n_ > 0) {
      const ImuSample& last = imu_[(imu_head_ + imu_.size() - 1) % imu_.size()];
      if (s.gnss_time_ns <= last.gnss_time_ns) continue;
    }
    imu_[imu_head_] = s;
    imu_head_ = (imu_head_ + 1) % imu_.size();
    imu_n_ = std::min(imu_n_ + 1, imu_.size());
  }
}

bool RtkIgWorker::move_to(std::int64_t t_ns) {
  const std::int64_t t0 = latest_.t_ns;
  move_pre_.reset(latest_.newest.accel_bias(), latest_.newest.gyro_bias());
  // The samples from the last one at or before the keyframe to the epoch, as the front half
  // integrates them (the last one held to the epoch).
  const ImuSample* prev = nullptr;
  std::int64_t cursor = t0;
  std::size_t steps = 0;  // within the reserved room (nothing allocated)
  for (std::size_t k = imu_n_; k > 0; --k) {
    const ImuSample& s = imu_[(imu_head_ + imu_.size() - k) % imu_.size()];
    if (s.gnss_time_ns > t_ns) break;
    if (s.gnss_time_ns <= t0) {
      prev = &s;
      continue;
    }
    if (prev == nullptr) return false;  // the history does not reach back to the keyframe
    if (++steps >= fusion::kRtkIgImuSteps) break;
    move_pre_.integrate(prev->accel_m_s2, prev->gyro_rad_s, s.accel_m_s2, s.gyro_rad_s,
                        static_cast<double>(s.gnss_time_ns - cursor) * 1e-9);
    cursor = s.gnss_time_ns;
    prev = &s;
  }
  if (prev == nullptr) return false;
  if (t_ns > cursor) {
    move_pre_.integrate(prev->accel_m_s2, prev->gyro_rad_s, prev->accel_m_s2, prev->gyro_rad_s,
                        static_cast<double>(t_ns - cursor) * 1e-9);
  }
  moved_ = latest_;
  moved_.t_ns = t_ns;
  moved_.newest = fusion::propagate_keyframe(latest_.newest, move_pre_, latest_.gravity_m_s2);
  fusion::EpochLink at;
  at.anchor = latest_.anchor;
  at.lever_arm_m = options_.ig.window.lever_arm_m;
  fusion::antenna_ecef<double>(at, moved_.newest.pose.data(), moved_.newest.motion.data(),
                               moved_.link.data(), &moved_.ecef_m, &moved_.vel_ecef_m_s);
  // Grown by the preintegration's position covariance (IMU noise over the interval, in the
  // keyframe's body frame), rotated into the world frame.
  const Eigen::Matrix3d r = latest_.newest.attitude().toRotationMatrix();
  const Eigen::Matrix3d pp = move_pre_.covariance().block<3, 3>(fusion::ImuPreintegration::kPos,
                                                                fusion::ImuPreintegration::kPos);
  if (moved_.cov_ok) moved_.cov_world_m2 += r * pp * r.transpose();
  return true;
}

void RtkIgWorker::drain_results() {
  while (results_.try_dequeue(result_)) {
    front_.on_solution(result_);
    // A result back after a later keyframe was handed: the worker took longer than an epoch.
    if (result_.seq < handed_seq_) late_.fetch_add(1, std::memory_order_relaxed);
    if (result_.window_id != front_.window_id()) continue;
    if (!result_.started) {
      have_latest_ = false;
    } else if (result_.usable) {
      latest_ = result_;
      have_latest_ = true;
    }
  }
}

void RtkIgWorker::solve(const EpochContext& ctx, PositionSolution* out) {
  out->sats.clear();
  if (ctx.rover == nullptr || ctx.ephemerides == nullptr) {
    out->status = SolutionStatus::kNoObservations;
    return;
  }
  drain_results();
  keep_imu(ctx.imu_samples);
  int slot = -1;
  if (!free_.try_dequeue(slot)) slot = -1;
  // Only in real time (--fast has every result back before it returns).
  if (slot < 0) no_slot_.fetch_add(1, std::memory_order_relaxed);
  fusion::RtkIgKeyframe* key = slot >= 0 ? &slots_[static_cast<std::size_t>(slot)] : nullptr;
  const bool handed = front_.measure(ctx, key != nullptr, key);
  *out = front_.spp();
  const std::int64_t t_ns = ctx.rover->t.ns;
  if (handed) {
    handed_seq_ = key->seq;
    handed_.fetch_add(1, std::memory_order_relaxed);
    if (!threaded_) {
      // Before the threads start (no worker yet): the window in line.
      window_.process(*key, &work_);
      results_.try_enqueue(work_);
      free_.try_enqueue(slot);
      solved_.fetch_add(1, std::memory_order_relaxed);
    } else {
      ready_.try_enqueue(slot);  // never full: the ring holds every slot
      worker_wake_.notify();
    }
    if (mode_ == RunMode::kFast) {
      // Deterministic: the epoch's own solution (the wait is the worker's time).
      const std::int64_t w0 = mono_now_ns();
      while (results_.peek() == nullptr && !done_.load(std::memory_order_seq_cst) &&
             !(stop_ != nullptr && stop_->load(std::memory_order_relaxed))) {
        estimator_wake_.wait([&] { return results_.peek() != nullptr || done_.load(); },
                             kWaitSliceUs);
      }
      waited_ns_ += mono_now_ns() - w0;
      drain_results();
    }
  } else if (slot >= 0) {
    free_.try_enqueue(slot);
  }
  const bool current = have_latest_ && front_.started() && latest_.window_id == front_.window_id();
  const std::int64_t age_ns = current ? t_ns - latest_.t_ns : 0;
  // --fast publishes only the epoch's own solution, as `canyon solve` (an epoch the window did
  // not solve, or solved without a usable result, gives the code fix there).
  const bool too_old = mode_ == RunMode::kFast ? age_ns != 0 : age_ns > options_.max_age_ns;
  if (!current || too_old || age_ns < 0) {
    stepped_down_.fetch_add(1, std::memory_order_relaxed);
    if (current && mode_ == RunMode::kFast) {
      out->reason.set("no window solution for this epoch");
    } else if (current) {
      out->reason.format("newest window solution %.2f s old (limit %.2f s)", age_ns * 1e-9,
                         static_cast<double>(options_.max_age_ns) * 1e-9);
    } else {
      out->reason.set("no window solution");
    }
    return;  // the code-only fix: its quality makes the ladder step down
  }
  if (age_ns == 0) {
    own_.fetch_add(1, std::memory_order_relaxed);
    fusion::rtk_ig_output(latest_, ctx, front_.spp().cov_enu_m2, out);
  } else {
    if (!move_to(t_ns)) {
      stepped_down_.fetch_add(1, std::memory_order_relaxed);
      out->reason.set("no IMU from the window solution to the epoch");
      return;
    }
    propagated_.fetch_add(1, std::memory_order_relaxed);
    fusion::rtk_ig_output(moved_, ctx, front_.spp().cov_enu_m2, out);
    out->reason.format("window solution %.2f s old, moved by the IMU (%s)", age_ns * 1e-9,
                       latest_.report.fixed ? "fixed" : "float");
  }
  lag_.add(age_ns);
  lag_p50_ms_.store(lag_.percentile_ms(50.0), std::memory_order_relaxed);
  lag_p99_ms_.store(lag_.percentile_ms(99.0), std::memory_order_relaxed);
  lag_max_ms_.store(lag_.max_ms(), std::memory_order_relaxed);
}

void RtkIgWorker::rtk_ig_health(RtkIgWorkerHealth* out) const {
  out->active = true;
  out->keyframes_handed = handed_.load(std::memory_order_relaxed);
  out->worker_epochs = solved_.load(std::memory_order_relaxed);
  out->no_slot_epochs = no_slot_.load(std::memory_order_relaxed);
  out->late_results = late_.load(std::memory_order_relaxed);
  out->epochs_own = own_.load(std::memory_order_relaxed);
  out->epochs_propagated = propagated_.load(std::memory_order_relaxed);
  out->epochs_stepped_down = stepped_down_.load(std::memory_order_relaxed);
  out->lag_p50_ms = lag_p50_ms_.load(std::memory_order_relaxed);
  out->lag_p99_ms = lag_p99_ms_.load(std::memory_order_relaxed);
  out->lag_max_ms = lag_max_ms_.load(std::memory_order_relaxed);
  out->solve_p50_ms = solve_p50_ms_.load(std::memory_order_relaxed);
  out->solve_p99_ms = solve_p99_ms_.load(std::memory_order_relaxed);
  out->solve_max_ms = solve_max_ms_.load(std::memory_order_relaxed);
}

}  // namespace canyon::runtime
