// canyond's RTK-IG rung (estimator.rtk_ig): the front half of core/fusion/rtk_ig_stage.h (WLS,
// SDs, IMU preintegration) on the estimator thread, its window half (the one sliding window,
// its ambiguities, LAMBDA) on a worker thread of its own.
#pragma once

#include <readerwriterqueue/readerwriterqueue.h>

#include <atomic>
#include <cstdint>
#include <string_view>
#include <vector>

#include "core/estimator/snapshot_stage.h"
#include "core/fusion/rtk_ig_stage.h"
#include "daemon/runtime/estimator.h"
#include "daemon/runtime/notifier.h"

namespace canyon::runtime {

struct RtkIgWorkerOptions {
  fusion::RtkIgOptions ig;  // seeda_rtk_ig_options(), as `canyon solve --mode rtk-ig`
  // Real time: a window solution older than this (epoch time - its keyframe's) is not published;
  // the rung declines and the ladder steps down.
  std::int64_t max_age_ns = 2'500'000'000;
  std::size_t slots = 4;           // keyframe hand-offs in flight (waiting + being solved), >= 2
  std::size_t imu_history = 4096;  // IMU samples kept to move a solution to the epoch (10 s)
  // Test aid only (daemon tests, via CanyondArgs; not in the configuration): the worker sleeps
  // this long per keyframe, as if its solve were that much slower.
  std::int64_t debug_solve_delay_ns = 0;
};

// Threads: solve() (through process()), prepare(), close(), take_waited_ns() on the estimator
// thread; worker_run() on the worker thread; rtk_ig_health() on any.
//
// Hand-off: the estimator takes a free keyframe slot (ring `free_`), the front half fills it
// (RtkIgKeyframe: fixed capacity, its IMU preintegration reserved) and its index goes on
// `ready_`; the worker adds it to the window, solves, and pushes the RtkIgSolution (plain values)
// on `results_`, then gives the slot back. The three moodycamel SPSC rings are sized at
// construction; nothing is allocated on the estimator thread after start-up (Ceres allocates on
// the worker). No slot free (real time: the worker is behind): the epoch's IMU stays in the
// front half's preintegration for the next keyframe (counted).
//
// Output: real time never waits. The epoch publishes the newest solution of the current window,
// moved by the IMU from its keyframe to the epoch (SlidingWindow's propagation; covariance grown
// by the preintegration's), with its age in the reason; when there is none, or it is older than
// max_age_ns, the rung gives the code fix with the reason and its single quality makes the
// ladder step down. --fast: the estimator waits for the epoch's own solution and publishes only
// that (an epoch without one steps down), so the replay is deterministic and equals
// `canyon solve --mode rtk-ig` on the rung's epochs.
class RtkIgWorker final : public SnapshotStage, public AidingProvider {
 public:
  RtkIgWorker(const RtkIgWorkerOptions& options, const MotionHoldOptions& prediction);

  std::string_view name() const override { return "rtk-ig"; }
  void set_initial_position(const Eigen::Vector3d& ecef_m) { front_.set_initial_position(ecef_m); }
  const PositionSolution* snapshot_fix() const override {
    return front_.spp().status == SolutionStatus::kOk ? &front_.spp() : nullptr;
  }

  // AidingProvider: no inputs of its own (the IMU comes with the epoch), a worker thread.
  bool prepare(const ObsEpoch& /*epoch*/, const PointCloud* /*cloud*/, const ImuSample* /*imu*/,
               EpochContext* /*ctx*/) override {
    return true;
  }
  bool used_lidar(const PointCloud* /*cloud*/) const override { return false; }
  bool has_worker() const override { return true; }
  void start_worker(RunMode mode, const std::atomic<bool>* stop) override;
  void worker_run() override;
  void close(bool drain) override;
  std::int64_t take_waited_ns() override;
  void rtk_ig_health(RtkIgWorkerHealth* out) const override;

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;
  bool stopping() const {
    return closing_.load(std::memory_order_seq_cst) ||
           (stop_ != nullptr && stop_->load(std::memory_order_relaxed));
  }
  // Estimator: every result that came back, into the front half and latest_.
  void drain_results();
  void keep_imu(std::span<const ImuSample> samples);
  // latest_ moved by the IMU to t_ns into moved_; false without the samples.
  bool move_to(std::int64_t t_ns);

  RtkIgWorkerOptions options_;
  fusion::RtkIgFront front_;    // estimator thread
  fusion::RtkIgWindow window_;  // worker thread
  std::vector<fusion::RtkIgKeyframe> slots_;
  moodycamel::ReaderWriterQueue<int> free_;                       // estimator <- worker
  moodycamel::ReaderWriterQueue<int> ready_;                      // estimator -> worker
  moodycamel::ReaderWriterQueue<fusion::RtkIgSolution> results_;  // worker -> estimator
  RunMode mode_ = RunMode::kFast;
  bool threaded_ = false;  // start_worker() was called
  const std::atomic<bool>* stop_ = nullptr;
  std::atomic<bool> closing_{false};
  std::atomic<bool> drain_{true};
  std::atomic<bool> done_{false};
  Notifier worker_wake_;     // a keyframe is ready, close
  Notifier estimator_wake_;  // a result is ready, the worker is done

  // --- estimator thread ---
  fusion::RtkIgSolution result_;  // scratch for a dequeued result
  fusion::RtkIgSolution latest_;  // the newest usable solution of the current window
  bool have_latest_ = false;
  fusion::RtkIgSolution moved_;  // latest_ at the epoch
  fusion::ImuPreintegration move_pre_;
  std::vector<ImuSample> imu_;  // ring of imu_history
  std::size_t imu_head_ = 0, imu_n_ = 0;
  std::uint64_t handed_seq_ = 0;  // the newest keyframe handed over
  std::int64_t waited_ns_ = 0;
  LatencyHistogram lag_{10'000'000'000};

  // --- worker thread ---
  fusion::RtkIgSolution work_;
  LatencyHistogram solve_time_{2'000'000'000};

  // Health (relaxed atomics).
  std::atomic<std::uint64_t> handed_{0}, solved_{0}, no_slot_{0}, late_{0};
  std::atomic<std::uint64_t> own_{0}, propagated_{0}, stepped_down_{0};
  std::atomic<double> lag_p50_ms_{0.0}, lag_p99_ms_{0.0}, lag_max_ms_{0.0};
  std::atomic<double> solve_p50_ms_{0.0}, solve_p99_ms_{0.0}, solve_max_ms_{0.0};
};

}  // namespace canyon::runtime
