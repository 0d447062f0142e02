// canyond's seed-A aiding provider: the scan half of the core LidarNlosPipeline (deskew, ground
// split, ICP odometry, map insert) on a LiDAR worker thread, the epoch half (the map pointed at
// the NLOS-aided WLS stage) on the estimator thread.
#pragma once

#include <readerwriterqueue/atomicops.h>
#include <readerwriterqueue/readerwriterqueue.h>

#include <Eigen/Geometry>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include "core/fusion/lio.h"
#include "core/fusion/lio_stage.h"
#include "core/fusion/rtk_lio.h"
#include "core/gnss/spp.h"
#include "core/lidar/deskew.h"
#include "core/lidar/lidar_odometry.h"
#include "core/nlos/aided_wls.h"
#include "core/nlos/lidar_nlos_pipeline.h"
#include "daemon/runtime/estimator.h"
#include "daemon/runtime/notifier.h"
#include "daemon/runtime/sky_camera_worker.h"

namespace canyon::runtime {

struct LidarNlosAidingOptions {
  LidarOdometryOptions lidar;
  Eigen::Isometry3d body_T_lidar = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d body_T_imu = Eigen::Isometry3d::Identity();  // the IMU's attitude -> body's
  std::int64_t max_map_age_ns = LidarNlosPipeline::kDefaultMaxMapAgeNs;
  // No scan for this long (GNSS time; counted from the first epoch until a scan arrives): the
  // LiDAR is lost and this rung steps aside, so the ladder degrades to WLS. Shorter gaps run the
  // stage without a map, as `canyon solve` does.
  std::int64_t lidar_timeout_ns = 2'000'000'000;
  std::size_t attitude_history = 4096;     // samples kept (40 s at 100 Hz)
  std::size_t max_cloud_points = 140'000;  // scratch reserved at start-up
  // Scans handed to the worker and not yet in the map; --fast waits for room. Real time: the
  // worker skips a scan when more than worker_backlog newer ones wait behind it (the map stays
  // within a few revolutions of now instead of lagging by the whole queue), and a full queue
  // drops the new scan; both counted as dropped.
  std::size_t worker_queue = 4;
  std::size_t worker_backlog = 2;
  std::size_t max_attitude_per_scan = 1024;  // AHRS samples copied with a scan (reserved)
  // Seed A's LIO (estimator.lio) on the same worker, each scan after the map's odometry: the
  // IMU samples reach it through a queue (imu_queue; the worker keeps imu_history of them until
  // a scan needs them), the fixes of the LIO-aided stage through another (fix_queue), and its
  // newest keyframe comes back as a LioSnapshot (LioLink).
  bool lio = false;
  fusion::LioOptions lio_options;
  Eigen::Isometry3d imu_T_lidar = Eigen::Isometry3d::Identity();
  std::size_t imu_queue = 4096;
  std::size_t imu_history = 8192;
  std::size_t fix_queue = 64;
  // The RTK-LIO rung (estimator.rtk_lio): after each LIO scan the worker also measures the
  // landmarks of the LIO's map in it (fusion::LandmarkSet::measure) and hands them over with the
  // snapshot (RtkLioLink::landmarks). lever_arm_m: the antenna in the IMU frame.
  bool landmarks = false;
  fusion::LandmarkOptions landmark_options;
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();
  // Test aid only (daemon_lidar_worker_test, via CanyondArgs; not in the configuration): the
  // worker sleeps this long per scan before it takes the map, as if it were that much slower.
  std::int64_t debug_scan_delay_ns = 0;
  // The sky camera (seed B; not owned, its thread the runtime's): each epoch's mask goes with the
  // map as EpochContext::sky_mask, for the stage's camera|fused classification.
  SkyCameraWorker* camera = nullptr;
};

// Threads: on_imu/on_scan/prepare/finish_epoch/close/scans_released/wait_scans_released on the
// estimator thread, worker_run() on the LiDAR worker thread, health() on either.
//
// Hand-shake (no lock held for long, no busy wait):
//  * Scans reach the worker in time order through a bounded single-producer ring; the estimator
//    hands a scan ending at e over only after every epoch before e was processed (Estimator's
//    hand-over rule), so inserting it never changes the map an earlier epoch must see.
//  * The map has a gate (one atomic): the worker takes it for add_scan(), the estimator from
//    prepare() to finish_epoch() (the NLOS queries). The estimator never waits for it in real
//    time; the worker waits (semaphore) at most one epoch's queries.
//  * An epoch at t uses the map when every handed scan ending at or before t is in it.
//    Otherwise (worker late): --fast waits for the worker (every handed scan, so the output is
//    the same as with the odometry on the estimator thread); real time takes the older map under
//    the max-map-age rule if the gate is free, else steps aside to the next rung, and counts it.
//  * A cloud is read from its pool slot by the worker; scans_released() tells the estimator
//    when the slot may go back to the pool.
//
// With the LIO (options.lio) the provider is also the LIO-aided stage's LioLink: add_fix() and
// latest() on the estimator thread. The worker gives the LIO, before each scan, the IMU samples
// up to the first past its end and the fixes older than its end: the order `canyon solve` feeds
// them in, so --fast replays equal it. latest() reads the snapshot the worker leaves after each
// scan under a mutex held for the copy; in real time the estimator does not wait for it (it
// reads the previous copy while the worker writes).
class LidarNlosAiding final : public AidingProvider, public fusion::RtkLioLink {
 public:
  // `stage` (owned by the caller) is the ladder step this provider prepares. Until
  // start_worker() the scans are processed inside on_scan() (no thread).
  explicit LidarNlosAiding(const LidarNlosAidingOptions& options);

  void on_imu(const ImuSample& sample) override;
  void on_scan(const PointCloud& cloud) override;
  bool prepare(const ObsEpoch& epoch, const PointCloud* cloud, const ImuSample* imu,
               EpochContext* ctx) override;
  void before_epoch(std::int64_t epoch_gnss_ns) override;
  void finish_epoch() override;
  bool used_lidar(const PointCloud* /*cloud*/) const override { return map_used_; }

  bool has_worker() const override { return true; }
  void start_worker(RunMode mode, const std::atomic<bool>* stop) override;
  void worker_run() override;
  void close(bool drain) override;
  std::uint64_t scans_released() const override;
  void wait_scans_released(std::uint64_t n) override;
  void health(LidarWorkerHealth* out) const override;
  void camera_health(CameraWorkerHealth* out) const override;

  // LioLink (options.lio).
  bool latest(fusion::LioSnapshot* out) const override;
  void add_fix(const fusion::LioGnssFix& fix) override;
  // RtkLioLink (options.landmarks): the newest scan's landmarks, read as latest() reads the
  // snapshot (real time: never waits, the copy taken before serves while the worker writes).
  bool landmarks(fusion::LandmarkScan* out) override;

  // Read after the threads ended.
  const LidarNlosPipeline& pipeline() const { return pipeline_; }
  std::uint64_t scans_without_time() const { return scans_without_time_; }
  std::uint64_t samples_without_time() const { return samples_without_time_; }
  std::uint64_t epochs_lidar_lost() const { return epochs_lidar_lost_; }
  std::uint64_t attitude_truncated() const { return attitude_truncated_; }
  const fusion::LioEstimator* lio() const { return lio_.get(); }
  std::uint64_t lio_scans() const { return lio_scans_; }
  std::uint64_t lio_imu_dropped() const { return lio_imu_dropped_.load(std::memory_order_relaxed); }
  std::uint64_t lio_fixes_dropped() const {
    return lio_fixes_dropped_.load(std::memory_order_relaxed);
  }

 private:
  struct ScanJob {
    const PointCloud* cloud = nullptr;     // the pool slot; read by the worker until released
    std::uint64_t call = 0;                // on_scan() call index (the estimator's scan number)
    std::int64_t end_ns = 0;               // GPST of the last point
    std::vector<AttitudeSample> attitude;  // covering the scan, reserved at start-up
  };
  static constexpr std::uint64_t kGateFree = 0, kGateEstimator = 1, kGateWorker = 2;
  static constexpr std::uint64_t kGateMask = 3, kScanUnit = 4;
  static std::uint64_t scans_in(std::uint64_t state) { return state >> 2; }

  void process_inline(const PointCloud& cloud, std::span<const AttitudeSample> attitude);
  void copy_scan(const PointCloud& cloud);
  // Takes the gate if free; `state` gets the map state the decision was made on.
  bool try_gate(std::uint64_t* state);
  void release_gate();
  bool worker_gone() const { return worker_exited_.load(std::memory_order_acquire); }
  bool stopping() const { return stop_ != nullptr && stop_->load(std::memory_order_relaxed); }
  // --- LIO (the worker's thread, or the estimator's before start_worker()) ---
  void lio_keep_imu(const ImuSample& s);
  void lio_take_queued();
  // The scan in scratch_ (ending at end_ns) through the LIO, and the snapshot published.
  void lio_scan(std::int64_t end_ns);

  LidarNlosAidingOptions options_;
  LidarNlosPipeline pipeline_;  // add_scan: worker (gate), apply_map: estimator (gate)
  Eigen::Quaterniond q_imu_body_;
  // Attitude samples in time order, contiguous (attitude_covering() wants a sorted span): a
  // buffer of twice the history that drops its older half when full, so nothing is allocated.
  std::vector<AttitudeSample> attitude_;
  PointCloud scratch_;  // the scan on the GNSS clock (t_start_mono_ns = GPST of its start)
  LidarMapInput map_;   // what prepare() points EpochContext::lidar_map at
  SkyMaskInput sky_;    // and EpochContext::sky_mask (with a camera)
  bool sky_ok_ = false;
  std::int64_t sky_epoch_ns_ = 0;  // the epoch sky_ is for (rungs sharing this provider)
  bool sky_prepared_ = false;

  // --- estimator thread ---
  bool map_used_ = false;
  bool holding_gate_ = false;
  bool have_first_epoch_ = false;
  std::int64_t first_epoch_ns_ = 0;
  bool have_scan_ = false;             // a scan with GNSS time was handed over
  std::int64_t last_scan_end_ns_ = 0;  // its end (the LiDAR-lost rule)
  std::uint64_t calls_ = 0;
  std::uint64_t scans_without_time_ = 0;
  std::uint64_t samples_without_time_ = 0;
  std::uint64_t epochs_lidar_lost_ = 0;
  std::uint64_t attitude_truncated_ = 0;

  // --- shared ---
  bool threaded_ = false;  // set by start_worker() before the threads start
  RunMode mode_ = RunMode::kFast;
  const std::atomic<bool>* stop_ = nullptr;
  std::vector<ScanJob> jobs_;               // ring of worker_queue entries
  std::atomic<std::uint64_t> enqueued_{0};  // written by the estimator
  std::atomic<std::uint64_t> released_{0};  // worker: clouds copied (slots free)
  // Scans in the map (or skipped) x 4 + the gate, in one word: the worker finishes a scan and
  // opens the gate in one store, so the estimator never sees one without the other.
  std::atomic<std::uint64_t> map_state_{kGateFree};
  std::atomic<bool> closing_{false};
  std::atomic<bool> drain_{true};
  std::atomic<bool> worker_exited_{false};
  Notifier worker_wake_;     // jobs, gate, close
  Notifier estimator_wake_;  // released, completed, exited
  // Health (relaxed atomics: read by the estimator's health snapshot).
  std::atomic<std::uint64_t> scans_processed_{0};
  std::atomic<std::uint64_t> scans_dropped_{0};
  std::atomic<std::uint64_t> scans_skipped_{0};
  std::atomic<std::uint64_t> late_map_epochs_{0};
  std::atomic<std::uint64_t> late_map_old_{0};
  std::atomic<std::uint64_t> late_map_fallback_{0};
  std::atomic<double> scan_p50_ms_{0.0};
  std::atomic<double> scan_p99_ms_{0.0};
  std::atomic<double> scan_max_ms_{0.0};
  // Worker thread. 1 s: a loaded machine's scans take 0.2-0.5 s (the default 200 ms overflowed).
  LatencyHistogram scan_time_{1'000'000'000};

  // LIO.
  std::unique_ptr<fusion::LioEstimator> lio_;  // worker
  std::vector<ImuSample> lio_imu_;             // ring of imu_history, worker
  std::size_t lio_imu_head_ = 0, lio_imu_n_ = 0;
  std::uint64_t lio_scans_ = 0;  // worker
  std::unique_ptr<moodycamel::ReaderWriterQueue<ImuSample>> imu_q_;
  std::unique_ptr<moodycamel::ReaderWriterQueue<fusion::LioGnssFix>> fix_q_;
  mutable std::mutex snapshot_mu_;
  fusion::LioSnapshot snapshot_;      // under snapshot_mu_
  bool have_snapshot_ = false;        // under snapshot_mu_
  mutable fusion::LioSnapshot read_;  // estimator: the last copy taken
  mutable bool have_read_ = false;
  std::unique_ptr<fusion::LandmarkSet> landmark_set_;  // worker (options.landmarks)
  fusion::LandmarkScan landmark_work_;                 // worker
  fusion::LandmarkScan landmarks_;                     // under snapshot_mu_
  fusion::LandmarkScan landmarks_read_;                // estimator: the last copy taken
  std::atomic<std::uint64_t> lio_imu_dropped_{0};
  std::atomic<std::uint64_t> lio_fixes_dropped_{0};
};

}  // namespace canyon::runtime
