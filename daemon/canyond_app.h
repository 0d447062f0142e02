// canyond assembled from its configuration: sources (live devices or a replay folder), the
// estimator ladder (CR-WLS with LiDAR NLOS aiding -> WLS -> hold), and the DDS/CAN/NMEA/JSON sinks.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "config/canyond_config.h"
#include "core/common/result.h"
#include "core/fusion/fusion_stage.h"
#include "core/fusion/lio_stage.h"
#include "core/fusion/rtk_lio.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "core/gnss/spp.h"
#include "core/nlos/aided_rtk.h"
#include "core/nlos/aided_wls.h"
#include "daemon/can_candump_writer.h"
#include "daemon/can_publisher.h"
#include "daemon/can_socket.h"
#include "daemon/dds_publisher.h"
#include "daemon/output_sinks.h"
#include "daemon/runtime/lidar_nlos_aiding.h"
#include "daemon/runtime/rtk_ig_worker.h"
#include "daemon/runtime/runtime.h"
#include "daemon/watchdog.h"

namespace canyon {

struct CanyondArgs {
  std::string replay_dir;  // empty: live sources from the configuration
  // Instead of a folder: the files to replay (`canyon solve --mode auto`); replay_dir is then
  // only the name in the description.
  std::optional<runtime::ReplayInputs> replay_inputs;
  runtime::RunMode replay_mode = runtime::RunMode::kFast;
  double speed = 1.0;  // --realtime: 2 = twice as fast as recorded
  // Test aid (--debug-stall-after/--debug-stall-ms): the top rung blocks before the N-th epoch.
  std::uint64_t debug_stall_after = 0;
  int debug_stall_ms = 3000;
  // Test aids (C++ only, not flags): the LiDAR worker holds the map this much longer per scan;
  // RuntimeOptions' estimator/LiDAR thread hooks (allocation counting).
  std::int64_t debug_lidar_scan_delay_ns = 0;
  std::int64_t debug_rtk_ig_delay_ns = 0;  // the RTK-IG worker sleeps this long per keyframe
  void (*estimator_thread_hook)(bool entering) = nullptr;
  void (*lidar_thread_hook)(bool entering) = nullptr;
};

// The WLS options `canyon solve` uses by default (Cauchy IRLS, FDE, C/N0 + elevation weights),
// with the configuration's constellations and mask.
Result<SppOptions> daemon_spp_options(const EstimatorOptions& options);

// The RTK options `canyon solve --mode rtk` uses by default, with the configuration's
// constellations, mask, ratio threshold and base age limit.
Result<rtk::RtkOptions> daemon_rtk_options(const EstimatorOptions& options);

class Canyond {
 public:
  // Opens every output (an unavailable CAN bus, NMEA target or DDS domain is an error) and
  // builds the sources and the ladder; nothing runs yet.
  static Result<std::unique_ptr<Canyond>> create(const DaemonConfig& config,
                                                 const CanyondArgs& args);
  ~Canyond();

  Result<bool> start();
  // Async-signal-safe.
  void request_stop() { runtime_->request_stop(); }
  void request_reopen();
  bool finished() const { return runtime_->finished(); }
  void wait() { runtime_->wait(); }

  runtime::Runtime& runtime() { return *runtime_; }
  const runtime::Runtime& runtime() const { return *runtime_; }
  // "estimating (<step>): N fixes in M epochs" for STATUS=.
  std::string status_text() const;
  // Ladder, sources and sinks in one line for the start-up log.
  const std::string& description() const { return description_; }
  // The end-of-run report (counters, latencies, LiDAR pipeline) for stderr.
  std::string report() const;
  const DdsSink* dds() const { return dds_sink_.get(); }
  const runtime::LidarNlosAiding* lidar_aiding() const { return aiding_.get(); }

 private:
  Canyond() = default;
  Result<bool> add_live_sources(const DaemonConfig& config);
  Result<bool> build_ladder(const DaemonConfig& config, const CanyondArgs& args, bool lidar,
                            bool imu, bool base, const Eigen::Vector3d& approx_ecef_m);
  Result<bool> open_outputs(const DaemonConfig& config);
  // The CR-WLS rung's sky camera (estimator.nlos_source camera|fused): the replay folder's
  // fisheye/ or the live sources.cameras entry "sky", segmented by estimator.camera_segmenter.
  Result<std::unique_ptr<runtime::SkyCameraWorker>> open_sky_camera(
      const DaemonConfig& config, const CameraNlosOptions& classification);

  std::unique_ptr<runtime::Runtime> runtime_;
  std::unique_ptr<WlsStage> wls_;
  std::unique_ptr<NlosAidedWls> cr_wls_;
  std::unique_ptr<NlosAidedRtk> rtk_;
  std::unique_ptr<fusion::RtkLioStage> rtk_lio_;  // estimator.rtk_lio (instead of rtk_)
  fusion::RtkLioOptions rtk_lio_options_;
  std::unique_ptr<fusion::FusionStage> fusion_;
  std::unique_ptr<runtime::RtkIgWorker> rtk_ig_;      // estimator.rtk_ig: the top rung
  std::unique_ptr<runtime::SkyCameraWorker> camera_;  // before aiding_, which points at it
  std::unique_ptr<runtime::LidarNlosAiding> aiding_;
  std::string sky_images_dir_;  // the replay folder's fisheye/ (empty: none, or live)
  std::unique_ptr<fusion::LioAidedStage> lio_stage_;  // around cr_wls_ (estimator.lio)
  std::unique_ptr<StallAfterStage> stall_;
  std::unique_ptr<DdsPublisher> dds_;
  std::unique_ptr<DdsSink> dds_sink_;
  std::unique_ptr<CanSocket> can_socket_;
  std::unique_ptr<CandumpFileWriter> can_log_;  // outputs.can.sink: candump
  std::unique_ptr<CanPublisher> can_;
  std::unique_ptr<CanSink> can_sink_;
  std::unique_ptr<NmeaTargetSink> nmea_;
  std::unique_ptr<JsonFileSink> json_;
  std::unique_ptr<runtime::OutputSink> worker_log_;
  std::string description_;
  bool lock_memory_ = false;  // threads.lock_memory: mlockall before the threads start
};

}  // namespace canyon
