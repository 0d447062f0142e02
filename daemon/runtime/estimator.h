// The estimator thread: merges the source queues in receive-time order, processes each GNSS epoch
// at its fixed latency through a degradation ladder of estimator stages, predicts between epochs,
// accounts deadlines, and hands everything to the publisher thread.
#pragma once

#include <readerwriterqueue/atomicops.h>
#include <readerwriterqueue/readerwriterqueue.h>

#include <Eigen/Core>
#include <array>
#include <atomic>
#include <cstdint>
#include <string_view>
#include <vector>

#include "core/estimator/motion_hold.h"
#include "core/estimator/stage.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/solution.h"
#include "core/integrity/protection_level.h"
#include "daemon/runtime/channel.h"
#include "daemon/runtime/output.h"
#include "daemon/runtime/time_base.h"

namespace canyon::runtime {

// Turns the LiDAR scans / IMU samples into the typed aiding inputs of an EpochContext for one
// ladder step (e.g. the LiDAR NLOS map feeding CR-WLS and RTK-NE). Called on the estimator thread:
// no allocation. A provider may do its heavy part on a worker thread of its own (has_worker();
// LidarNlosAiding's odometry).
class AidingProvider {
 public:
  static constexpr std::uint64_t kAllReleased = ~std::uint64_t{0};
  virtual ~AidingProvider() = default;
  // Every IMU sample the estimator consumes, in receive order.
  virtual void on_imu(const ImuSample& /*sample*/) {}
  // Every consumed scan exactly once, in time order: after the epochs before its end (GNSS
  // time of its last point) were processed, before any epoch at or after its end is, and once
  // an IMU sample past its end arrived (so the attitude covering it is complete). The cloud is
  // valid during the call only. A scan without GNSS time is handed over on arrival.
  virtual void on_scan(const PointCloud& /*cloud*/) {}
  // The newest cloud / IMU sample measured at or before the epoch (null when none arrived in
  // time). Sets its inputs in *ctx (e.g. ctx->lidar_map; valid until finish_epoch()). Returns
  // false when it cannot aid this epoch, and the ladder moves on to the next step.
  virtual bool prepare(const ObsEpoch& epoch, const PointCloud* cloud, const ImuSample* imu,
                       EpochContext* ctx) = 0;
  // Before an epoch's processing time starts (--fast: a worker catches up here, so the wait is
  // not counted as processing).
  virtual void before_epoch(std::int64_t /*epoch_gnss_ns*/) {}
  // Follows every prepare() once the step's stage has run (or right away when prepare()
  // returned null): what prepare() pointed the stage at may change again.
  virtual void finish_epoch() {}
  // Whether the last prepare() used LiDAR data (published as used_lidar).
  virtual bool used_lidar(const PointCloud* cloud) const { return cloud != nullptr; }

  // --- providers with a worker thread ---
  // The runtime calls start_worker() before its threads start, runs worker_run() on a thread of
  // its own (threads.lidar) and joins it after the estimator called close().
  virtual bool has_worker() const { return false; }
  virtual void start_worker(RunMode /*mode*/, const std::atomic<bool>* /*stop*/) {}
  virtual void worker_run() {}
  // The estimator is done: the worker finishes what was handed over (drain, the end of a
  // replay) or skips it (stop). Returns once no handed cloud is read any more.
  virtual void close(bool /*drain*/) {}
  // How many of the scans handed over so far the provider no longer reads: an on_scan() cloud
  // stays valid (its pool slot held) until then. Default: during the call only.
  virtual std::uint64_t scans_released() const { return kAllReleased; }
  // Blocks until scans_released() >= n (or stop): --fast, when the slot is needed.
  virtual void wait_scans_released(std::uint64_t /*n*/) {}
  virtual void health(LidarWorkerHealth* /*out*/) const {}
  // A provider with a sky camera (the CR-WLS rung's): its worker's and the epochs' counts.
  virtual void camera_health(CameraWorkerHealth* /*out*/) const {}
  // A provider whose stage waits for its worker inside the epoch's processing (--fast: the
  // RTK-IG window): how long it waited since the last call. That wait is the worker's time, not
  // the ladder's (not counted as processing).
  virtual std::int64_t take_waited_ns() { return 0; }
  virtual void rtk_ig_health(RtkIgWorkerHealth* /*out*/) const {}
};

// One rung of the degradation ladder, best first: e.g. {cr-wls + NLOS aiding}, {wls}. Below the
// last rung the runtime holds the last fix (IMU/motion model), then reports no solution.
struct LadderStep {
  EstimatorStage* stage = nullptr;
  AidingProvider* aiding = nullptr;  // non-null: the step needs its aiding
  std::string_view name;             // published step name; empty = stage->name()
  // A fallback that keeps its own history (WLS: previous fix, motion prior, height track): when
  // a higher step gives the fix, this one still processes the epoch, after the publication (so
  // the latency is unchanged), and it takes over warm. Only for steps without aiding.
  bool keep_warm = false;
  // The step gives the epoch's fix only at this quality or better (RTK: dgnss, so that its
  // code-only fallback leaves the epoch to CR-WLS / WLS); below it the ladder steps down and the
  // published output carries this step's reason ("rtk: base: no data 12.0 s").
  NavQuality min_quality = NavQuality::kSingle;
  // The stage's satellite reports carry its fix's post-fit residuals and weights (WLS, CR-WLS):
  // its fixes get solution-separation protection levels; others (RTK, fusion, LIO) covariance.
  bool snapshot_residuals = false;
};

struct EstimatorOptions {
  std::int64_t latency_ns = 100'000'000;  // L: an epoch received at t is processed at t + L
  // Deadline after t + L for publication (real time); in --fast, for the ladder's own time.
  std::int64_t processing_budget_ns = 50'000'000;
  double output_rate_hz = 0.0;  // predicted outputs between epochs on this grid (0 = off)
  bool output_on_imu = false;   // a predicted output at every IMU sample
  double hold_max_s = 5.0;      // the last fix is propagated (hold, predictions) this long
  // No epoch for this long: a no-solution output (gnss_outage), repeated every
  // outage_report_period_s. Armed at start (live, real time) or by the first epoch (--fast).
  double gnss_timeout_s = 2.0;
  double outage_report_period_s = 1.0;
  double health_period_s = 1.0;
  double max_cloud_age_s = 0.5;  // a scan older than this (measurement time) is not used
  int max_pending_epochs = 16;   // more epochs waiting for their due time: the oldest goes now
  // The base station position from the configuration; it wins over the base stream's
  // (RTCM 1005/1006, base RINEX header) when set.
  bool has_configured_base = false;
  BaseStation configured_base;
  std::size_t imu_history = 1024;
  // Protection levels of every published output (fixes: solution separation or covariance by
  // the rung's quality; holds and predictions: covariance).
  IntegrityOptions integrity;
};

// Latency histogram in 10 us bins over [0, range): percentiles to within one bin (0.01 ms) without
// allocation or sorting once constructed (the bins are allocated then, at start-up). A sample at
// or past the range goes to one overflow bin; a percentile that falls there reads as the largest
// sample (an upper bound, counted by overflow()). Size the range to cover what can occur: for an
// epoch's latency L + processing budget and margin (latency_range_ns()). reset() empties it in
// time proportional to the span of bins used, so a per-period histogram is cheap to restart.
class LatencyHistogram {
 public:
  static constexpr std::int64_t kBin_ns = 10'000;
  explicit LatencyHistogram(std::int64_t range_ns = 200'000'000);
  void add(std::int64_t ns);
  void reset();
  // Nearest rank (the ceil(p/100 n)-th smallest sample) to within its bin: the bin's upper edge,
  // clamped to the smallest and largest samples; 0 when empty.
  double percentile_ms(double p) const;
  std::uint64_t count() const { return n_; }
  std::uint64_t overflow() const { return bins_.back(); }
  double max_ms() const { return static_cast<double>(max_ns_) * 1e-6; }
  std::int64_t range_ns() const { return static_cast<std::int64_t>(bins_.size() - 1) * kBin_ns; }

 private:
  std::vector<std::uint32_t> bins_;  // the last one is the overflow bin
  std::size_t lo_ = 0, hi_ = 0;      // bins used: [lo_, hi_] when n_ > 0
  std::uint64_t n_ = 0;
  std::int64_t min_ns_ = 0, max_ns_ = 0;
};

// What an epoch's receive -> publication latency can be: L + the processing budget, twice over
// (a deadline missed by as much again), plus 100 ms.
std::int64_t latency_range_ns(std::int64_t latency_ns, std::int64_t processing_budget_ns);

// The publisher thread's side: output slots and the queue to the sinks.
class Publisher {
 public:
  Publisher(std::size_t slots, bool backpressure, const std::atomic<bool>* stop);
  void add_sink(OutputSink* sink) { sinks_.push_back(sink); }
  // Estimator side. Null when no slot is free (real time: the output is dropped and counted).
  PublishedSolution* acquire_solution(std::uint32_t* slot);
  void commit_solution(std::uint32_t slot);
  HealthSnapshot* acquire_health(std::uint32_t* slot);
  void commit_health(std::uint32_t slot);
  void close() { closed_.store(true, std::memory_order_release); }
  // Publisher thread body: until close() and everything is delivered.
  void run();
  std::uint64_t drops() const { return drops_.load(std::memory_order_relaxed); }
  std::uint64_t published() const { return published_.load(std::memory_order_relaxed); }

 private:
  struct Item {
    bool health = false;
    std::uint32_t slot = 0;
  };
  template <typename Pool>
  bool take(Pool& pool, std::uint32_t* slot);
  SlotPool<PublishedSolution> solutions_;
  SlotPool<HealthSnapshot> health_;
  moodycamel::BlockingReaderWriterQueue<Item> queue_;
  std::vector<OutputSink*> sinks_;
  bool backpressure_;
  const std::atomic<bool>* stop_;
  std::atomic<bool> closed_{false};
  std::atomic<std::uint64_t> drops_{0};
  std::atomic<std::uint64_t> published_{0};
};

struct EstimatorCounters {
  std::atomic<std::uint64_t> epochs{0};
  std::atomic<std::uint64_t> fixes{0};
  std::atomic<std::uint64_t> holds{0};
  std::atomic<std::uint64_t> predictions{0};
  std::atomic<std::uint64_t> no_solutions{0};
  std::atomic<std::uint64_t> outage_reports{0};
  std::atomic<std::uint64_t> deadline_misses{0};
  std::atomic<std::uint64_t> forced_epochs{0};
  std::atomic<std::uint64_t> late_inputs{0};
  std::atomic<std::uint64_t> ephemerides{0};
  std::atomic<std::uint64_t> scans_handed{0};  // scans given to the aiding providers
  std::atomic<std::uint64_t> scans_forced{0};  // handed early: the scan hold was full
  // Real time: a scan arrived while the hold was full of scans a worker still reads (dropped).
  std::atomic<std::uint64_t> scans_dropped{0};
  std::atomic<std::uint64_t> step_used[8] = {};  // per ladder index (first 8)
  // Base epochs moved by whole weeks to the rover's (RTCM week from a wrong system clock).
  std::atomic<std::uint64_t> base_week_fixes{0};
  // The broadcast ionosphere the single-point models have (IonoSource of the navigation store at
  // the last epoch) and the epochs that had only RTKLIB's default coefficients.
  std::atomic<std::uint8_t> iono_source{0};
  std::atomic<std::uint64_t> default_iono_epochs{0};
};

class Estimator {
 public:
  Estimator(EstimatorOptions options, RunMode mode, std::vector<SourceChannel*> channels,
            std::vector<LadderStep> ladder, NavData nav, Publisher* publisher,
            moodycamel::spsc_sema::LightweightSemaphore* wake, const std::atomic<bool>* stop);

  // Thread body: returns when every source ended and every epoch is published (replay), or on
  // stop. `hook(true)` runs once start-up is over, `hook(false)` before returning.
  void run(void (*hook)(bool entering));

  // Advanced every loop, also while idle (at least every 20 ms): the watchdog watches it.
  const std::atomic<std::uint64_t>& heartbeat() const { return heartbeat_; }
  const EstimatorCounters& counters() const { return counters_; }
  // The ladder step of the last output: an index, kStepHold or kStepNone (any thread).
  static constexpr int kStepHold = -2;
  static constexpr int kStepNone = -1;
  int current_step() const { return step_now_.load(std::memory_order_relaxed); }
  std::uint64_t late_inputs(int channel) const;
  // Statistics of the whole run, every epoch since the start (read after the thread ended).
  // Health carries the same per report period (reset at each snapshot).
  const LatencyHistogram& latency_run() const { return latency_run_; }
  const LatencyHistogram& processing_run() const { return processing_run_; }
  double min_slack_ms() const { return static_cast<double>(min_slack_ns_) * 1e-6; }
  // The ladder's LiDAR worker (inactive without one); any thread.
  LidarWorkerHealth lidar_worker_health() const;
  CameraWorkerHealth camera_health() const;  // the ladder's sky camera (inactive without one)
  RtkIgWorkerHealth rtk_ig_health() const;   // the ladder's RTK-IG worker (inactive without)
  // The distinct aiding providers of the ladder.
  const std::vector<AidingProvider*>& providers() const { return providers_; }

 private:
  struct Pending {
    int channel = 0;
    std::uint32_t slot = 0;
    std::int64_t rx_ns = 0;
    std::int64_t due_ns = 0;
    std::int64_t meas_ns = 0;
  };
  static constexpr std::uint64_t kNotHanded = ~std::uint64_t{0};
  struct HeldCloud {
    int channel = -1;
    std::uint32_t slot = 0;
    std::int64_t meas_ns = 0;
    std::int64_t end_gnss_ns = kNever;  // GNSS time of the last point; kNever: none
    std::uint64_t handed = kNotHanded;  // its number among the scans given to the providers
  };
  static constexpr int kHeldClouds = 16;
  struct ImuEntry {
    ImuSample sample;
    std::int64_t meas_ns = 0;
  };

  // The earliest receive time channel j may still deliver; `exact` when it is a queued message.
  std::int64_t lower_bound(int j) const;
  bool ready(std::int64_t event_ns, int candidate) const;
  bool all_done() const;
  bool rovers_ended() const;  // every rover channel ended and drained
  void consume(int channel, std::int64_t now_ns);
  // Scans to the providers in order: every one ending at or before force_until_gnss_ns, then
  // (unless only_forced) every further one that is ready (see AidingProvider::on_scan).
  void hand_over_scans(std::int64_t force_until_gnss_ns, bool only_forced);
  bool scan_ready(const HeldCloud& h) const;
  void hand_next_scan();
  // Whether no provider reads the cloud any more (its slot may go back to the pool).
  bool cloud_released(const HeldCloud& h) const;
  void process_epoch(std::int64_t now_ns);
  // The last fix's stage moved to receive-clock time t_ns (hold, predictions).
  bool predict_fix(std::int64_t t_ns, const ImuSample* imu, PositionSolution* out, double* dt_s,
                   bool* used_imu) const;
  void publish_prediction(std::int64_t t_ns, OutputKind kind);
  void publish_outage(std::int64_t now_ns);
  void publish_health(std::int64_t now_ns);

  const ImuSample* imu_at(std::int64_t meas_ns) const;
  void schedule_tick(std::int64_t after_ns);

  EstimatorOptions options_;
  RunMode mode_;
  std::vector<SourceChannel*> channels_;
  std::vector<LadderStep> ladder_;
  EphemerisStore store_;
  NavData nav_update_;
  Publisher* publisher_;
  moodycamel::spsc_sema::LightweightSemaphore* wake_;
  const std::atomic<bool>* stop_;

  std::atomic<std::uint64_t> heartbeat_{0};
  std::atomic<int> step_now_{kStepNone};
  EstimatorCounters counters_;
  std::vector<std::atomic<std::uint64_t>> late_;
  std::vector<std::uint64_t> rate_base_;  // messages at the last health snapshot
  std::int64_t rate_base_t_ns_ = kNever;
  std::uint64_t worker_base_ = 0;  // worker scans at the last health snapshot
  std::uint64_t camera_base_ = 0;  // camera frames at the last health snapshot

  std::array<Pending, 64> pending_{};
  int pending_head_ = 0;
  int pending_n_ = 0;
  // Scans in arrival order (a ring): the first clouds_handed_ of them went to the providers,
  // the newest are kept for prepare()'s `cloud` until the ring needs their place.
  std::array<HeldCloud, kHeldClouds> clouds_{};
  int cloud_head_ = 0;
  int cloud_n_ = 0;
  int clouds_handed_ = 0;
  std::uint64_t scans_handed_ = 0;          // handed over in total (HeldCloud::handed)
  std::vector<AidingProvider*> providers_;  // distinct providers of the ladder
  int imu_channels_ = 0;
  std::int64_t newest_imu_gnss_ns_ = 0;
  std::vector<ImuEntry> imu_;         // ring, imu_history entries
  std::vector<ImuSample> epoch_imu_;  // the samples since the previous epoch (capacity reserved)
  std::size_t imu_head_ = 0;          // next write
  std::size_t imu_n_ = 0;
  int base_channel_ = -1;
  std::uint32_t base_slot_ = 0;
  BaseStation base_station_;  // the newest base position (RTCM 1005/1006, base RINEX header)
  bool have_base_station_ = false;
  ReasonText step_down_;  // why the steps above the one used declined this epoch

  IntegrityMonitor integrity_;
  IntegrityInfo integrity_fix_;  // of the epoch's fix
  PositionSolution sol_;         // stage output scratch
  PositionSolution warm_sol_;    // output of the keep-warm steps (discarded)
  // The stage of the last published fix: holds and predictions are its predict() (its own state).
  const EstimatorStage* fix_stage_ = nullptr;
  bool have_fix_ = false;
  std::int64_t fix_meas_ns_ = 0;  // the fix's receive-clock time
  GnssTime fix_t_;                // and its GNSS time (the stage's time base)
  bool have_processed_ = false;
  std::int64_t last_processed_meas_ns_ = 0;
  std::string_view last_step_ = "none";

  std::int64_t clock_ns_ = 0;  // the estimator's clock: replay timeline or CLOCK_MONOTONIC
  std::int64_t next_tick_ns_ = kNever;
  std::int64_t next_health_ns_ = kNever;
  std::int64_t next_outage_ns_ = kNever;
  std::int64_t last_rover_rx_ns_ = kNever;
  GnssTime last_rover_t_;
  std::uint64_t seq_ = 0;

  // Epoch receive -> publication and ladder time: over the run, and since the last Health.
  LatencyHistogram latency_run_, latency_period_;
  LatencyHistogram processing_run_, processing_period_;
  std::int64_t min_slack_ns_ = kNever;
};

}  // namespace canyon::runtime
