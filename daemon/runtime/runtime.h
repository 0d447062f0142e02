// canyond's runtime: one thread per source, the fixed-latency estimator thread and the publisher
// thread, wired through bounded SPSC queues; and the HIL replay entry point run_replay_dir().
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/spp.h"
#include "core/gnss/types.h"
#include "daemon/runtime/channel.h"
#include "daemon/runtime/estimator.h"
#include "daemon/runtime/output.h"
#include "daemon/runtime/sky_camera_worker.h"
#include "daemon/runtime/sources.h"
#include "daemon/runtime/time_base.h"

namespace canyon::runtime {

struct ThreadOptions {
  int fifo_priority = 0;  // 1..99: SCHED_FIFO at this priority; 0: the default scheduler
  int cpu = -1;           // pin to this CPU; -1: any
};
// Applies the options to the calling thread. Failures (no CAP_SYS_NICE, no such CPU) are
// returned as a message for the log; the thread keeps running with the default.
std::string apply_thread_options(const ThreadOptions& options, const char* thread_name);

enum class DecoderKind : std::uint8_t { kUbx, kRtcm3, kVelodyne, kXsens };
inline constexpr std::size_t kDecoderKinds = 4;
const char* to_string(DecoderKind kind);  // "ubx", "rtcm3", "velodyne", "xsens"

struct RuntimeOptions {
  RunMode mode = RunMode::kLive;
  double realtime_speed = 1.0;  // kRealtime: 2 = twice as fast as recorded
  EstimatorOptions estimator;
  ThreadOptions estimator_thread;
  // Source threads, by what they read (indexed by DecoderKind; a RINEX replay worker is the GNSS
  // receiver, kUbx).
  std::array<ThreadOptions, kDecoderKinds> source_threads{};
  ThreadOptions publisher_thread;
  ThreadOptions lidar_thread;  // the aiding providers' worker threads (LiDAR odometry)
  std::size_t output_slots = 256;
  // Called on the estimator thread when its start-up is over (true) and before it exits (false):
  // tests count allocations in between. The same for a provider's worker thread.
  void (*estimator_thread_hook)(bool entering) = nullptr;
  void (*lidar_thread_hook)(bool entering) = nullptr;
};

struct DecoderConfig {
  RawxConvertOptions rawx;
  GnssTime rtcm3_approx_time;                // 0: none (ephemerides resolve it)
  VelodyneCalibration velodyne_calibration;  // model kUnknown: factory table of the first packet
  VelodyneOptions velodyne;
};

struct ChannelSummary {
  std::string name;
  std::uint64_t messages = 0, bytes = 0, drops = 0, late = 0, parse_errors = 0, read_errors = 0;
  std::uint64_t clock_backsteps = 0, clock_jumps = 0;
  std::uint64_t damaged_inputs = 0;  // replay files used up to their damage
};
struct RuntimeSummary {
  std::vector<ChannelSummary> channels;
  std::uint64_t epochs = 0, fixes = 0, holds = 0, predictions = 0, no_solutions = 0;
  std::uint64_t outage_reports = 0, deadline_misses = 0, forced_epochs = 0, late_inputs = 0;
  std::uint64_t ephemerides = 0, published = 0, publish_drops = 0;
  IonoSource iono_source = IonoSource::kOff;  // at the last epoch (HealthSnapshot::iono_source)
  std::uint64_t default_iono_epochs = 0;      // epochs with only the default coefficients
  std::vector<std::uint64_t> step_used;       // per ladder step
  std::uint64_t scans_dropped = 0;            // real time: the scan hold was full (worker behind)
  LidarWorkerHealth lidar_worker;             // the ladder's LiDAR worker (inactive without one)
  CameraWorkerHealth camera;                  // the ladder's sky camera (inactive without one)
  RtkIgWorkerHealth rtk_ig;                   // the ladder's RTK-IG worker (inactive without one)
  // Over the whole run (every epoch since the start); Health carries them per report period.
  std::uint64_t latency_run_samples = 0;
  double latency_run_p50_ms = 0, latency_run_p99_ms = 0, latency_run_max_ms = 0;
  double processing_run_p50_ms = 0, processing_run_p99_ms = 0, processing_run_max_ms = 0;
  double min_slack_ms = 0;
  std::vector<std::string> warnings;  // thread priority / affinity, source errors
};

class Runtime {
 public:
  explicit Runtime(RuntimeOptions options);
  ~Runtime();
  Runtime(const Runtime&) = delete;
  Runtime& operator=(const Runtime&) = delete;

  // --- set-up (before start) ---
  SourceChannel* add_channel(ChannelOptions options);
  // A ByteSource read by its own thread through `decoder` into `channel`.
  void add_byte_source(std::unique_ptr<ByteSource> source, SourceChannel* channel,
                       DecoderKind decoder, SourceTiming timing = {}, ByteWorkerOptions worker = {},
                       const DecoderConfig& config = {});
  // A worker of the source kind `thread_kind` (whose thread options it runs with).
  void add_worker(std::unique_ptr<SourceWorker> worker,
                  DecoderKind thread_kind = DecoderKind::kUbx);
  // The sky camera's worker (not owned), run on a thread of its own with lidar_thread's options;
  // its provider closes it when the estimator is done.
  void add_camera_worker(SkyCameraWorker* camera) { cameras_.push_back(camera); }
  void set_ladder(std::vector<LadderStep> ladder) { ladder_ = std::move(ladder); }
  void set_navigation(NavData nav) { nav_ = std::move(nav); }
  void add_sink(OutputSink* sink) { sinks_.push_back(sink); }
  ReplayClock* clock() { return &clock_; }
  const std::atomic<bool>* stop_flag() const { return &stop_; }
  const RuntimeOptions& options() const { return options_; }

  // Opens the sources and starts every thread.
  Result<bool> start();
  // Async-signal-safe (one atomic store): SIGTERM/SIGINT handlers call it.
  void request_stop() { stop_.store(true, std::memory_order_relaxed); }
  // Until the replay is over (every source ended, every epoch published) or stop; joins all.
  void wait();
  bool finished() const { return finished_.load(std::memory_order_acquire); }
  // The estimator heartbeat (0 before start).
  std::uint64_t heartbeat() const;
  // GNSS epochs processed so far (0 before start); any thread.
  std::uint64_t epochs() const;
  std::uint64_t fixes() const;
  // Name of the ladder step of the last output ("cr-wls", "wls", "hold", "none"); any thread.
  std::string_view current_step() const;
  const Estimator* estimator() const { return estimator_.get(); }
  RuntimeSummary summary() const;

 private:
  RuntimeOptions options_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> finished_{false};
  moodycamel::spsc_sema::LightweightSemaphore wake_;
  ReplayClock clock_;
  std::vector<std::unique_ptr<SourceChannel>> channels_;
  std::vector<std::unique_ptr<SourceWorker>> workers_;
  std::vector<DecoderKind> worker_kinds_;  // parallel to workers_
  std::vector<LadderStep> ladder_;
  std::vector<SkyCameraWorker*> cameras_;
  NavData nav_;
  std::vector<OutputSink*> sinks_;
  std::unique_ptr<Publisher> publisher_;
  std::unique_ptr<Estimator> estimator_;
  std::vector<std::thread> source_threads_;
  std::thread estimator_thread_;
  std::thread publisher_thread_;
  std::vector<std::thread> worker_threads_;
  std::vector<std::string> warnings_;
  std::atomic<int> warnings_busy_{0};
  bool started_ = false;
  bool joined_ = false;
};

// ---------------------------------------------------------------------------------------------
// HIL replay

// What a replay directory holds.
struct ReplayInputs {
  std::string rover_obs;         // rover.obs[.gz] (else the only *.obs / *.??o)
  std::string base_obs;          // base.obs[.gz]: the RTK base (with its header position)
  std::vector<std::string> nav;  // nav.rnx, *.nav, *.rnx, *.??n/b/g/l/q/f/p (not .??m)
  std::string lidar_pcap;        // lidar.pcap (else the only *.pcap)
  std::string imu_xbus;          // imu.xbus
  // The sky camera's frames: fisheye/ with images.csv ("file,t_ns", Unix UTC ns; canyon sim's).
  std::string sky_images_dir;
  std::vector<std::string> ubx_logs;  // raw *.ubx[.gz] (receiver logs without rx times)
  struct Recording {
    std::string path;
    DecoderKind decoder;
  };
  std::vector<Recording> recordings;  // CNYNREC1 files: ubx*/rtcm*/velodyne*|lidar*/xsens*|imu*
};
// Scans `dir`; an Error when it holds nothing to replay or names an unreadable file.
Result<ReplayInputs> find_replay_inputs(const std::string& dir);

struct ReplayOptions {
  RuntimeOptions runtime;           // mode kFast or kRealtime
  SppOptions spp;                   // the default ladder: one WLS stage with these options
  std::vector<LadderStep> ladder;   // non-empty: used instead (stages owned by the caller)
  std::int64_t rinex_delay_ns = 0;  // receive time = GNSS time + this (receiver output latency)
  std::size_t queue_capacity = 64;
  std::int64_t lidar_delay_ns = 0;  // per-sensor delays (measurement = receive - delay)
  std::int64_t imu_delay_ns = 0;
};

// What add_replay_sources() built.
struct ReplaySources {
  RinexObsWorker* rinex = nullptr;  // the rover RINEX worker (prepared), null without rover.obs
  bool lidar = false;               // a Velodyne pcap or recording is replayed
  bool imu = false;                 // an Xsens Xbus file or recording is replayed
  bool base = false;                // a base input (base.obs, an RTCM3 recording) is replayed
};
// Loads the navigation files into `rt` and adds a source for every input (before rt->start()).
Result<ReplaySources> add_replay_sources(Runtime* rt, const ReplayInputs& inputs,
                                         const ReplayOptions& options);

struct ReplaySummary {
  ReplayInputs inputs;
  RuntimeSummary runtime;
};

// Finds the inputs, builds their sources (RINEX obs, pcap, Xbus, UBX logs, recordings), runs
// them through the runtime into `sinks` until the end of the replay.
Result<ReplaySummary> run_replay_dir(const std::string& dir, const ReplayOptions& options,
                                     std::span<OutputSink* const> sinks);

}  // namespace canyon::runtime
