// Building canyond from its configuration: sources, ladder, sinks; the end-of-run report.
#include "daemon/canyond_app.h"

#include <linux/capability.h>
#include <spdlog/spdlog.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "config/logging.h"
#include "config/seeda_config.h"
#include "config/sky_camera.h"
#include "core/geo/geodesy.h"
#include "core/vision/cv/sky_segmenter_factory.h"
#include "drivers/camera/replay_camera.h"
#include "drivers/camera/v4l2_camera.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/serial_source.h"
#include "drivers/io/udp_source.h"
#include "drivers/rtcm3/ntrip_client.h"
#include "drivers/velodyne/velodyne_calibration.h"

namespace canyon {
namespace {

namespace rt = runtime;

NlosSensorMode nlos_sensor_mode(NlosSource s) {
  switch (s) {
    case NlosSource::kCamera:
      return NlosSensorMode::kCamera;
    case NlosSource::kFused:
      return NlosSensorMode::kFused;
    case NlosSource::kLidar:
      break;
  }
  return NlosSensorMode::kLidar;
}

std::int64_t ms_to_ns(double ms) { return static_cast<std::int64_t>(std::llround(ms * 1e6)); }

rt::ThreadOptions thread_options(const ThreadOptions& o) {
  rt::ThreadOptions t;
  t.fifo_priority = o.policy == SchedPolicy::kFifo ? static_cast<int>(o.priority) : 0;
  t.cpu = static_cast<int>(o.cpu);
  return t;
}

// Warns (publisher thread, at most every 10 s) when the LiDAR worker was late for epochs or
// dropped scans since the last warning; the counts are in every Health snapshot too.
class WorkerLateLog final : public rt::OutputSink {
 public:
  void on_solution(const rt::PublishedSolution& /*s*/) override {}
  void on_health(const rt::HealthSnapshot& h) override {
    const rt::LidarWorkerHealth& w = h.lidar_worker;
    if (!w.active) return;
    const std::uint64_t late = w.late_map_epochs - base_.late_map_epochs;
    const std::uint64_t dropped = w.scans_dropped - base_.scans_dropped;
    if (late == 0 && dropped == 0) return;
    if (!limiter_.allow(h.t_mono_ns)) return;
    limiter_.take_suppressed();
    spdlog::warn(
        "LiDAR worker late: {} epoch(s) without the current map ({} with the older map, {} on "
        "the next rung), {} scan(s) dropped since the last report; queue {}, scan p99 {:.1f} "
        "ms",
        late, w.late_map_old - base_.late_map_old, w.late_map_fallback - base_.late_map_fallback,
        dropped, w.queue_depth, w.scan_p99_ms);
    base_ = w;
  }

 private:
  RateLimiter limiter_{0.1, 1};
  rt::LidarWorkerHealth base_;
};

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
  return s;
}

}  // namespace

Result<SppOptions> daemon_spp_options(const EstimatorOptions& e) {
  SppOptions o;
  o.use_gps = o.use_glonass = o.use_galileo = o.use_beidou = o.use_qzss = false;
  for (char c : e.systems) {
    switch (c) {
      case 'G':
        o.use_gps = true;
        break;
      case 'R':
        o.use_glonass = true;
        break;
      case 'E':
        o.use_galileo = true;
        break;
      case 'C':
        o.use_beidou = true;
        break;
      case 'J':
        o.use_qzss = true;
        break;
      default:
        return Error{std::string("estimator.systems: '") + c + "' is not one of G R E C J"};
    }
  }
  // The rest as `canyon solve` defaults (tools/canyon/solve_cmd.cc): the daemon and the offline
  // solver give the same fixes for the same epochs.
  o.elevation_mask_rad = e.elevation_mask_deg * M_PI / 180.0;
  o.fde = true;
  o.robust_loss = RobustLoss::kCauchy;
  o.weighting.model = WeightingModel::kCn0Elevation;
  std::string error;
  if (!o.is_valid(&error)) return Error{"estimator: invalid WLS options: " + error};
  return o;
}

Result<rtk::RtkOptions> daemon_rtk_options(const EstimatorOptions& e) {
  rtk::RtkOptions o;
  // The seeding WLS as `canyon solve --mode rtk` runs it (tools/canyon/solve_cmd.cc run_rtk),
  // with the configured systems; the DDs use the same ones but GLONASS, which stays code-only
  // there (FDMA biases, core/gnss/rtk/double_difference.h).
  const auto has = [&](char c) { return e.systems.find(c) != std::string::npos; };
  o.spp.use_gps = o.use_gps = has('G');
  o.spp.use_glonass = has('R');
  o.spp.use_galileo = o.use_galileo = has('E');
  o.spp.use_beidou = o.use_beidou = has('C');
  o.spp.use_qzss = o.use_qzss = has('J');
  o.spp.weighting.model = WeightingModel::kCn0Elevation;
  o.elevation_mask_rad = e.rtk_elevation_mask_deg * M_PI / 180.0;
  o.ar_elevation_mask_rad = o.elevation_mask_rad;
  o.ratio_threshold = e.rtk_ratio_threshold;
  o.max_base_age_s = e.rtk_max_base_age_s;
  o.code_weighting.cn0_zenith_sigma_m = e.rtk_code_sigma_m;
  std::string error;
  if (!o.is_valid(&error)) return Error{"estimator: invalid RTK options: " + error};
  return o;
}

Canyond::~Canyond() {
  // Threads use the stages and sinks: stop and join them first.
  if (runtime_) {
    runtime_->request_stop();
    runtime_->wait();
  }
}

Result<std::unique_ptr<Canyond>> Canyond::create(const DaemonConfig& config,
                                                 const CanyondArgs& args) {
  std::unique_ptr<Canyond> d(new Canyond());
  const EstimatorOptions& e = config.estimator;
  rt::RuntimeOptions ro;
  ro.mode = args.replay_dir.empty() && !args.replay_inputs ? rt::RunMode::kLive : args.replay_mode;
  ro.realtime_speed = args.speed;
  ro.estimator.latency_ns = ms_to_ns(e.latency_ms);
  ro.estimator.output_rate_hz = e.output_rate_hz;
  ro.estimator.hold_max_s = e.hold_max_s;
  ro.estimator.integrity = config.integrity;
  ro.estimator.health_period_s = 1.0 / config.outputs.dds.health_rate_hz;
  if (e.base_lat_deg != 0.0 || e.base_lon_deg != 0.0 || e.base_height_m != 0.0) {
    ro.estimator.has_configured_base = true;
    ro.estimator.configured_base.ecef_m = geo::llh_to_ecef(Eigen::Vector3d(
        e.base_lat_deg * M_PI / 180.0, e.base_lon_deg * M_PI / 180.0, e.base_height_m));
  }
  ro.estimator_thread = thread_options(config.threads.estimator);
  ro.publisher_thread = thread_options(config.threads.publisher);
  ro.lidar_thread = thread_options(config.threads.lidar);
  ro.estimator_thread_hook = args.estimator_thread_hook;
  ro.lidar_thread_hook = args.lidar_thread_hook;
  auto source_thread = [&](rt::DecoderKind kind) -> rt::ThreadOptions& {
    return ro.source_threads[static_cast<std::size_t>(kind)];
  };
  source_thread(rt::DecoderKind::kUbx) = thread_options(config.threads.ubx);
  source_thread(rt::DecoderKind::kRtcm3) = thread_options(config.threads.rtcm3);
  source_thread(rt::DecoderKind::kVelodyne) = thread_options(config.threads.velodyne);
  source_thread(rt::DecoderKind::kXsens) = thread_options(config.threads.xsens);
  d->runtime_ = std::make_unique<rt::Runtime>(ro);
  d->lock_memory_ = config.threads.lock_memory;

  bool lidar = false, imu = false, base = false;
  Eigen::Vector3d approx = Eigen::Vector3d::Zero();
  if (!args.replay_dir.empty() || args.replay_inputs) {
    auto inputs = args.replay_inputs ? Result<rt::ReplayInputs>(*args.replay_inputs)
                                     : rt::find_replay_inputs(args.replay_dir);
    if (!inputs) return inputs.error();
    rt::ReplayOptions rep;
    rep.runtime = ro;
    rep.lidar_delay_ns = ms_to_ns(e.velodyne_delay_ms);
    rep.imu_delay_ns = ms_to_ns(e.xsens_delay_ms);
    auto built = rt::add_replay_sources(d->runtime_.get(), *inputs, rep);
    if (!built) return built.error();
    lidar = built->lidar;
    imu = built->imu;
    base = built->base;
    if (built->rinex != nullptr) approx = built->rinex->header().approx_pos_m;
    d->sky_images_dir_ = inputs->sky_images_dir;
    d->description_ = "replay " + args.replay_dir + " (" + rt::to_string(ro.mode) + ")";
  } else {
    auto ok = d->add_live_sources(config);
    if (!ok) return ok.error();
    lidar = config.sources.velodyne.enabled;
    imu = config.sources.xsens.enabled;
    base = config.sources.rtcm3.enabled;
    d->description_ = "live";
  }
  if (auto ok = d->build_ladder(config, args, lidar, imu, base, approx); !ok) return ok.error();
  if (auto ok = d->open_outputs(config); !ok) return ok.error();
  return d;
}

Result<bool> Canyond::add_live_sources(const DaemonConfig& config) {
  const SourcesOptions& src = config.sources;
  const EstimatorOptions& e = config.estimator;
  rt::Runtime& r = *runtime_;
  auto file_kind_error = [](const char* key) {
    return Error{std::string(key) +
                 ": recorded streams are replayed with `canyond --replay DIR` (live mode stamps "
                 "CLOCK_MONOTONIC at read)"};
  };
  bool rover = false;
  if (src.ubx.enabled) {
    if (src.ubx.kind != SourceKind::kSerial) return file_kind_error("sources.ubx.kind");
    rt::ChannelOptions co;
    co.name = "ubx";
    co.kind = rt::ChannelKind::kGnssRover;
    co.delay_ns = ms_to_ns(e.ubx_delay_ms);
    SerialOptions so;
    so.port = src.ubx.device;
    so.baud = static_cast<int>(src.ubx.baud);
    r.add_byte_source(std::make_unique<SerialSource>(so), r.add_channel(co), rt::DecoderKind::kUbx);
    rover = true;
  }
  if (src.rtcm3.enabled) {
    rt::ChannelOptions co;
    co.name = "rtcm3";
    co.kind = rt::ChannelKind::kGnssBase;
    co.delay_ns = ms_to_ns(e.rtcm3_delay_ms);
    std::unique_ptr<ByteSource> source;
    if (src.rtcm3.kind == SourceKind::kNtrip) {
      rtcm3::NtripOptions no;
      no.host = src.rtcm3.host;
      no.port = static_cast<std::uint16_t>(src.rtcm3.port);
      no.mountpoint = src.rtcm3.mountpoint;
      no.user = src.rtcm3.user;
      if (!src.rtcm3.password_file.empty()) {
        auto pw = read_file(src.rtcm3.password_file);
        if (!pw) return Error{"sources.rtcm3.password_file: " + pw.error().message};
        no.password = trim(*pw);
      }
      source = std::make_unique<rtcm3::NtripClient>(no);
    } else {
      SerialOptions so;
      so.port = src.rtcm3.device;
      so.baud = static_cast<int>(src.rtcm3.baud);
      source = std::make_unique<SerialSource>(so);
    }
    rt::DecoderConfig dc;
    // The week / GLONASS day of RTCM times until an ephemeris resolves them: the system clock.
    const auto unix_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch())
                             .count();
    dc.rtcm3_approx_time = GnssTime{rt::unix_ns_to_gpst_ns(unix_ns)};
    r.add_byte_source(std::move(source), r.add_channel(co), rt::DecoderKind::kRtcm3, {}, {}, dc);
  }
  if (src.velodyne.enabled) {
    if (src.velodyne.kind != SourceKind::kUdp) return file_kind_error("sources.velodyne.kind");
    rt::ChannelOptions co;
    co.name = "velodyne";
    co.kind = rt::ChannelKind::kLidar;
    co.queue_capacity = 8;
    co.delay_ns = ms_to_ns(e.velodyne_delay_ms);
    UdpSourceOptions uo;
    uo.bind_address = src.velodyne.bind_address;
    uo.port = static_cast<std::uint16_t>(src.velodyne.data_port);
    rt::DecoderConfig dc;
    const VelodyneModel model =
        src.velodyne.model == "hdl32e" ? VelodyneModel::kHdl32e : VelodyneModel::kVlp16;
    dc.velodyne_calibration = velodyne_factory_calibration(model);
    if (!src.velodyne.calibration_path.empty()) {
      auto xml = read_file(src.velodyne.calibration_path);
      if (!xml) return Error{"sources.velodyne.calibration_path: " + xml.error().message};
      auto cal = parse_velodyne_db_xml(*xml, model);
      if (!cal) return Error{"sources.velodyne.calibration_path: " + cal.error().message};
      dc.velodyne_calibration = std::move(cal).value();
    }
    dc.velodyne.max_clock_offset_s = src.velodyne.max_clock_offset_s;
    r.add_byte_source(std::make_unique<UdpSource>(uo), r.add_channel(co),
                      rt::DecoderKind::kVelodyne, {}, {}, dc);
  }
  if (src.xsens.enabled) {
    if (src.xsens.kind != SourceKind::kSerial) return file_kind_error("sources.xsens.kind");
    rt::ChannelOptions co;
    co.name = "xsens";
    co.kind = rt::ChannelKind::kImu;
    co.queue_capacity = 512;
    co.delay_ns = ms_to_ns(e.xsens_delay_ms);
    SerialOptions so;
    so.port = src.xsens.device;
    so.baud = static_cast<int>(src.xsens.baud);
    r.add_byte_source(std::make_unique<SerialSource>(so), r.add_channel(co),
                      rt::DecoderKind::kXsens);
  }
  if (!src.cameras.empty() && e.nlos_source == NlosSource::kLidar) {
    spdlog::warn(
        "sources.cameras: {} camera(s) configured and estimator.nlos_source lidar: they are not "
        "opened",
        src.cameras.size());
  }
  if (!rover) return Error{"sources.ubx: no GNSS rover source enabled (nothing to estimate)"};
  return true;
}

Result<std::unique_ptr<rt::SkyCameraWorker>> Canyond::open_sky_camera(
    const DaemonConfig& config, const CameraNlosOptions& /*classification*/) {
  const EstimatorOptions& e = config.estimator;
  const std::string what = "estimator.nlos_source " + std::string(to_string(e.nlos_source));
  std::unique_ptr<FrameSource> source;
  rt::SkyCameraWorkerOptions wo;
  if (runtime_->options().mode != rt::RunMode::kLive) {
    if (sky_images_dir_.empty()) {
      return Error{what +
                   ": the replay folder has no fisheye/images.csv (the sky camera's frames)"};
    }
    source = std::make_unique<ImageSequenceSource>(ImageSequenceOptions{
        sky_images_dir_, sky_images_dir_ + "/images.csv", 0, 0, ImageColor::kBgr, false});
    wo.clock = rt::FrameClock::kSidecarUnix;
  } else {
    const CameraSourceOptions* sky = nullptr;
    for (const CameraSourceOptions& c : config.sources.cameras) {
      if (c.name == "sky" || config.sources.cameras.size() == 1) sky = &c;
    }
    if (sky == nullptr) return Error{what + ": no sources.cameras entry named sky"};
    if (sky->kind != SourceKind::kV4l2) {
      return Error{"sources.cameras " + sky->name +
                   ": recorded frames are replayed with `canyond --replay DIR` (fisheye/)"};
    }
    V4l2CameraOptions vo;
    vo.device = sky->device;
    vo.width = static_cast<int>(sky->width_px);
    vo.height = static_cast<int>(sky->height_px);
    vo.fps = sky->rate_hz;
    source = std::make_unique<V4l2Camera>(vo);
    wo.clock = rt::FrameClock::kMonotonic;
    if (e.camera_fisheye.empty()) {
      return Error{what + ": estimator.camera_fisheye (the sky camera's model and mount) is empty"};
    }
  }
  auto model = load_sky_camera(e.camera_fisheye, sky_images_dir_);
  if (!model) return Error{"estimator.camera_fisheye: " + model.error().message};
  wo.camera = model->camera;
  wo.camera_to_body = model->camera_to_body.linear();
  wo.max_mask_age_ns = static_cast<std::int64_t>(std::llround(e.camera_max_mask_age_s * 1e9));
  wo.budget_ns = ms_to_ns(e.camera_budget_ms);
  auto seg = vision::make_sky_segmenter(to_string(e.camera_segmenter), e.camera_model_path,
                                        static_cast<int>(model->camera.width_px),
                                        static_cast<int>(model->camera.height_px));
  if (!seg) return Error{"estimator.camera_segmenter: " + seg.error().message};
  auto w = rt::SkyCameraWorker::create(wo, std::move(source), std::move(*seg), runtime_->clock());
  if (!w) return Error{what + ": " + w.error().message};
  return std::move(*w);
}

Result<bool> Canyond::build_ladder(const DaemonConfig& config, const CanyondArgs& args, bool lidar,
                                   bool imu, bool base, const Eigen::Vector3d& approx) {
  const EstimatorOptions& e = config.estimator;
  auto spp = daemon_spp_options(e);
  if (!spp) return spp.error();
  const bool initial = approx.norm() > 6.0e6;
  // Every rung predicts (hold, fixed-rate outputs) from its own last fix, as long as canyond holds.
  MotionHoldOptions prediction;
  prediction.max_age_s = e.hold_max_s;
  wls_ = std::make_unique<WlsStage>(*spp, prediction);
  if (initial) wls_->set_initial_position(approx);

  // A --fast replay is deterministic (and equals `canyon solve`): the fusion windows solve to
  // their iteration limit, not to the wall-clock budget a loaded machine hits at other places
  // in every run. Live and real time keep the budget.
  const bool fast = (!args.replay_dir.empty() || args.replay_inputs.has_value()) &&
                    args.replay_mode == rt::RunMode::kFast;
  const double solver_budget_s =
      fast ? fusion::kNoSolverBudget_s : fusion::WindowOptions{}.max_solver_time_s;
  const bool seeda = lidar && imu && e.mode != EstimatorMode::kWls;
  if (e.mode == EstimatorMode::kCrWls && !seeda) {
    return Error{"estimator.mode cr_wls needs a Velodyne and an Xsens source"};
  }
  if (e.nlos_source != NlosSource::kLidar && !seeda) {
    return Error{"estimator.nlos_source " + std::string(to_string(e.nlos_source)) +
                 " needs the CR-WLS rung: a Velodyne and an Xsens source and mode auto, rtk or "
                 "cr_wls"};
  }
  if (e.lio && !seeda) {
    return Error{
        "estimator.lio needs the CR-WLS rung: a Velodyne and an Xsens source (sources.velodyne, "
        "sources.xsens, or lidar.pcap and imu.xbus in the replay folder) and mode auto, rtk or "
        "cr_wls"};
  }
  const bool rtk = base && (e.mode == EstimatorMode::kAuto || e.mode == EstimatorMode::kRtk);
  if (e.rtk_lio && (!seeda || !rtk)) {
    return Error{
        "estimator.rtk_lio needs the RTK and CR-WLS rungs: a base source (sources.rtcm3 or "
        "base.obs), a Velodyne and an Xsens source (or lidar.pcap and imu.xbus in the replay "
        "folder), and mode auto or rtk"};
  }
  if (e.rtk_lio && e.lio) {
    return Error{
        "estimator.rtk_lio and estimator.lio are both on: the LIO takes its GNSS from one rung "
        "(rtk_lio: the RTK rung's fixes; lio: CR-WLS's); choose one"};
  }
  if (e.rtk_ig && (!rtk || !imu)) {
    return Error{
        "estimator.rtk_ig needs a base source (sources.rtcm3, or base.obs in the replay folder), "
        "an Xsens source (sources.xsens, or imu.xbus in the replay folder) and mode auto or rtk"};
  }
  if (e.rtk_ig && (e.rtk_lio || e.lio)) {
    return Error{std::string("estimator.rtk_ig and estimator.") + (e.rtk_lio ? "rtk_lio" : "lio") +
                 " are both on: choose one"};
  }
  if (e.mode == EstimatorMode::kRtk && !rtk) {
    return Error{
        "estimator.mode rtk needs a base source (sources.rtcm3, or base.obs in the replay "
        "folder)"};
  }
  std::vector<rt::LadderStep> ladder;
  NlosStageOptions classify;  // the CR-WLS rung's, also RTK-NE's classifier (mode r-wls)
  Eigen::Isometry3d body_T_imu = default_seeda_config().body_T_imu;
  if (seeda) {
    Result<SeedaConfig> cfg = e.seeda_config.empty() ? Result<SeedaConfig>(default_seeda_config())
                                                     : load_seeda_config(e.seeda_config);
    if (!cfg) return Error{"estimator.seeda_config: " + cfg.error().message};
    // The stage `canyon solve --mode cr-wls --nlos ...` builds (SeedaSolver::create).
    const auto sensor = nlos_sensor_mode(e.nlos_source);
    auto stage_options = seeda_stage_options(*cfg, NlosMode::kCrWls, *spp, sensor);
    if (!stage_options) return Error{"estimator.seeda_config: " + stage_options.error().message};
    const NlosStageOptions& so = *stage_options;
    body_T_imu = cfg->body_T_imu;
    cr_wls_ = std::make_unique<NlosAidedWls>(so, prediction);
    if (initial) cr_wls_->set_initial_position(approx);
    classify = so;
    rt::LidarNlosAidingOptions ao;
    ao.lidar = cfg->lidar;
    ao.body_T_lidar = cfg->body_T_lidar;
    ao.body_T_imu = cfg->body_T_imu;
    ao.lidar_timeout_ns = static_cast<std::int64_t>(e.lidar_timeout_s * 1e9);
    ao.debug_scan_delay_ns = args.debug_lidar_scan_delay_ns;
    if (e.nlos_source != NlosSource::kLidar) {
      auto cam = open_sky_camera(config, cfg->camera);
      if (!cam) return cam.error();
      camera_ = std::move(*cam);
      ao.camera = camera_.get();
      runtime_->add_camera_worker(camera_.get());
      description_ += ", NLOS " + std::string(to_string(e.nlos_source)) +
                      " (sky camera: " + camera_->describe() + ")";
    }
    if (e.lio || e.rtk_lio) {
      // As SeedaSolver::create builds the LIO for `canyon solve --lio` (--mode rtk-lio).
      ao.lio = true;
      ao.lio_options = seeda_lio_options(*cfg, approx, solver_budget_s);
      ao.imu_T_lidar = seeda_imu_T_lidar(*cfg);
    }
    if (e.rtk_lio) {
      // As `canyon solve --mode rtk-lio` (seeda_rtk_lio_options): the worker measures the
      // landmarks after each LIO scan.
      rtk_lio_options_ =
          seeda_rtk_lio_options(ao.lio_options, true, fusion::FloatFeedback::kFloatSnapshotCov);
      std::string err;
      if (!rtk_lio_options_.is_valid(&err)) return Error{"estimator.rtk_lio: " + err};
      ao.landmarks = true;
      ao.landmark_options = rtk_lio_options_.landmarks;
      ao.lever_arm_m = rtk_lio_options_.lever_arm_m;
    }
    aiding_ = std::make_unique<rt::LidarNlosAiding>(ao);
    if (e.lio) {
      fusion::LioStageOptions lo;
      lo.lever_arm_m = ao.lio_options.window.lever_arm_m;
      lio_stage_ =
          std::make_unique<fusion::LioAidedStage>(cr_wls_.get(), aiding_.get(), lo, prediction);
    }
    worker_log_ = std::make_unique<WorkerLateLog>();
    runtime_->add_sink(worker_log_.get());
  }
  if (rtk) {
    auto ro = daemon_rtk_options(e);
    if (!ro) return ro.error();
    if (e.rtk_ig) {
      // As `canyon solve --mode rtk-ig` builds it (seeda_rtk_ig_options), its window on a worker.
      Result<SeedaConfig> cfg = e.seeda_config.empty() ? Result<SeedaConfig>(default_seeda_config())
                                                       : load_seeda_config(e.seeda_config);
      if (!cfg) return Error{"estimator.seeda_config: " + cfg.error().message};
      rt::RtkIgWorkerOptions wo;
      wo.ig = seeda_rtk_ig_options(*cfg, *ro, approx, solver_budget_s);
      wo.max_age_ns = static_cast<std::int64_t>(std::llround(e.rtk_ig_max_age_s * 1e9));
      wo.debug_solve_delay_ns = args.debug_rtk_ig_delay_ns;
      rtk_ig_ = std::make_unique<rt::RtkIgWorker>(wo, prediction);
      if (initial) rtk_ig_->set_initial_position(approx);
      rt::LadderStep step{rtk_ig_.get(), rtk_ig_.get(), "rtk-ig"};
      // Its float and fixed window solutions; the code-only fix (no solution young enough)
      // leaves the epoch to the rungs below, with the reason.
      step.min_quality = NavQuality::kRtkFloat;
      ladder.push_back(step);
    }
    // RTK-NE as `canyon solve --mode rtk --nlos lidar`: r-wls classes, every NLOS out of the DDs.
    NlosStageOptions c = classify;
    c.mode = NlosMode::kRWls;
    c.spp = ro->spp;
    if (seeda && classify.spp.weighting.model == ro->spp.weighting.model) {
      c.spp.weighting = classify.spp.weighting;
    }
    std::string err;
    if (!c.is_valid(&err)) return Error{"estimator: RTK-NE classifier options: " + err};
    EstimatorStage* rtk_stage = nullptr;
    if (e.rtk_lio) {
      rtk_lio_ = std::make_unique<fusion::RtkLioStage>(*ro, c, rtk_lio_options_, aiding_.get(),
                                                       prediction);
      if (initial) rtk_lio_->set_initial_position(approx);
      rtk_stage = rtk_lio_.get();
    } else {
      rtk_ = std::make_unique<NlosAidedRtk>(*ro, c, prediction);
      if (initial) rtk_->set_initial_position(approx);
      rtk_stage = rtk_.get();
    }
    rt::LadderStep step{rtk_stage, aiding_.get(),
                        e.rtk_lio ? "rtk-lio" : (seeda ? "rtk-ne" : "rtk")};
    switch (e.rtk_accept) {
      case RtkAccept::kDgnss:
        step.min_quality = NavQuality::kDgnss;
        break;
      case RtkAccept::kFloat:
        step.min_quality = NavQuality::kRtkFloat;
        break;
      case RtkAccept::kFixed:
        step.min_quality = NavQuality::kRtkFixed;
        break;
    }
    // RTK-LIO's dead reckoning on the LIO is its own output through an RTK loss (as the LIO
    // rung's), so the rung publishes every epoch it has a position for.
    if (e.rtk_lio) step.min_quality = NavQuality::kDeadReckoning;
    ladder.push_back(step);
  }
  if (e.fusion) {
    if (!imu) {
      return Error{
          "estimator.fusion needs an Xsens source (sources.xsens, or imu.xbus in the replay "
          "folder)"};
    }
    fusion::FusionStageOptions fo;
    fo.max_dead_reckoning_s = e.fusion_max_dead_reckoning_s;
    // The GNSS antenna is the body origin: in the IMU frame it sits at imu_T_body's translation.
    fo.window.lever_arm_m = body_T_imu.inverse().translation();
    fo.window.max_solver_time_s = solver_budget_s;
    std::unique_ptr<EstimatorStage> gnss;
    if (seeda) {
      gnss = std::make_unique<NlosAidedWls>(classify, prediction);
    } else {
      gnss = std::make_unique<WlsStage>(*spp, prediction);
    }
    fusion_ = std::make_unique<fusion::FusionStage>(std::move(gnss), fo, prediction);
    rt::LadderStep step{fusion_.get(), seeda ? aiding_.get() : nullptr, {}};
    step.min_quality = NavQuality::kDeadReckoning;  // its dead reckoning is its own output
    ladder.push_back(step);
  }
  if (seeda && lio_stage_) {
    // CR-WLS under the LIO: its fixes feed the LIO, the LIO's position is published, and dead
    // reckoning on it is this rung's own output through GNSS loss.
    rt::LadderStep step{lio_stage_.get(), aiding_.get(), {}};
    step.min_quality = NavQuality::kDeadReckoning;
    ladder.push_back(step);
  } else if (seeda) {
    rt::LadderStep step{cr_wls_.get(), aiding_.get(), {}};
    step.snapshot_residuals = true;
    ladder.push_back(step);
  }
  // WLS keeps its history while CR-WLS gives the fixes (about 0.2 ms per epoch, after the
  // publication): when the LiDAR is lost it takes over with the fix plain WLS would give.
  rt::LadderStep wls_step{wls_.get(), nullptr, {}, /*keep_warm=*/true};
  wls_step.snapshot_residuals = true;
  ladder.push_back(wls_step);
  if (args.debug_stall_after > 0) {
    // The test aid wraps the top rung; the step keeps its name.
    stall_ = std::make_unique<StallAfterStage>(ladder.front().stage, args.debug_stall_after,
                                               args.debug_stall_ms);
    ladder.front().stage = stall_.get();
  }
  std::string names;
  for (const auto& s : ladder) {
    names += (names.empty() ? "" : " -> ") + std::string(s.name.empty() ? s.stage->name() : s.name);
  }
  description_ += ", ladder " + names + " -> hold";
  runtime_->set_ladder(std::move(ladder));
  return true;
}

Result<bool> Canyond::open_outputs(const DaemonConfig& config) {
  const OutputsOptions& o = config.outputs;
  if (o.dds.enabled) {
    DdsPublisherOptions po;
    po.domain_id = static_cast<int>(o.dds.domain_id);
    po.config_path = o.dds.config_path;
    po.satellite_status = o.dds.satellite_status;
    auto pub = DdsPublisher::create(po);
    if (!pub) return Error{"outputs.dds: " + pub.error().message};
    dds_ = std::move(pub).value();
    const bool fast = runtime_->options().mode == rt::RunMode::kFast;
    const rt::EstimatorOptions& e = runtime_->options().estimator;
    dds_sink_ = std::make_unique<DdsSink>(
        dds_.get(), fast, rt::latency_range_ns(e.latency_ns, e.processing_budget_ns));
    runtime_->add_sink(dds_sink_.get());
    description_ += ", DDS domain " + std::to_string(po.domain_id);
    if (o.dds.wait_for_readers_s > 0.0) {
      // A replay for a person watching `canyon listen`: let the subscriber be discovered first.
      const std::int64_t until =
          rt::mono_now_ns() + static_cast<std::int64_t>(o.dds.wait_for_readers_s * 1e9);
      const auto wait_for = [&](DdsTopic topic, std::int64_t deadline_ns) {
        while (dds_->matched_readers(topic) == 0 && rt::mono_now_ns() < deadline_ns) {
          rt::sleep_until_mono_ns(rt::mono_now_ns() + 20'000'000, nullptr);
        }
        return dds_->matched_readers(topic);
      };
      const int readers = wait_for(DdsTopic::kNavSolution, until);
      description_ += " (" + std::to_string(readers) + " NavSolution reader(s)";
      if (po.satellite_status) {
        // A subscriber's endpoints are discovered one by one: its SatelliteStatus reader can
        // match after its NavSolution reader, and a best-effort sample written before that is
        // gone. A listener of NavSolution only costs this grace, not the whole wait.
        constexpr std::int64_t kSecondTopicGrace_ns = 2'000'000'000;
        const int sat_readers = wait_for(DdsTopic::kSatelliteStatus,
                                         std::min(until, rt::mono_now_ns() + kSecondTopicGrace_ns));
        description_ += ", " + std::to_string(sat_readers) + " SatelliteStatus";
      }
      description_ += ")";
    }
  }
  if (o.can.enabled) {
    CanFrameWriter* writer = nullptr;
    if (o.can.sink == "candump") {
      auto log = CandumpFileWriter::open(o.can.candump_path, o.can.bus);
      if (!log) return Error{"outputs.can.candump_path: " + log.error().message};
      can_log_ = std::move(log).value();
      writer = can_log_.get();
    } else {
      auto sock = SocketCan::open(o.can.bus, o.can.fd);
      if (!sock) {
        return Error{"outputs.can: bus " + o.can.bus + " unavailable: " + sock.error().message +
                     " (set outputs.can.enabled: false, or sink: candump, on a machine without "
                     "CAN)"};
      }
      can_socket_ = std::move(sock).value();
      writer = can_socket_.get();
    }
    // A --fast replay stamps its candump lines with the replay's timeline (deterministic).
    can_ = std::make_unique<CanPublisher>(o.can, writer,
                                          runtime_->options().mode == rt::RunMode::kFast
                                              ? CanStampClock::kReplayTimeline
                                              : CanStampClock::kRealtime);
    can_sink_ = std::make_unique<CanSink>(can_.get());
    runtime_->add_sink(can_sink_.get());
    description_ += ", CAN " + writer->describe();
  }
  if (o.nmea.enabled) {
    auto nmea = NmeaTargetSink::open(o.nmea);
    if (!nmea) return Error{"outputs.nmea: " + nmea.error().message};
    nmea_ = std::move(nmea).value();
    runtime_->add_sink(nmea_.get());
    description_ += ", NMEA " + o.nmea.target;
  }
  if (o.json.enabled) {
    auto json = JsonFileSink::open(o.json);
    if (!json) return json.error();
    json_ = std::move(json).value();
    runtime_->add_sink(json_.get());
    description_ += ", JSON " + o.json.path;
  }
  return true;
}

namespace {

bool has_ipc_lock_capability() {
  __user_cap_header_struct header{_LINUX_CAPABILITY_VERSION_3, 0};
  std::array<__user_cap_data_struct, _LINUX_CAPABILITY_U32S_3> data{};
  if (syscall(SYS_capget, &header, data.data()) != 0) return false;
  return (data[CAP_IPC_LOCK / 32].effective & (1u << (CAP_IPC_LOCK % 32))) != 0;
}

// VmLck of this process in kB (-1: unknown).
long locked_kb() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmLck:", 0) == 0) return std::strtol(line.c_str() + 6, nullptr, 10);
  }
  return -1;
}

// Locks canyond's pages in RAM so that no page fault (first touch of a preallocated workspace,
// a page reclaimed under memory pressure) lands on an epoch: the first RTK epoch took 10-13 ms
// in real time without, 1.9 ms with. Future allocations are locked too when the memlock limit
// allows (LimitMEMLOCK=infinity in canyond.service, or CAP_IPC_LOCK); under a finite limit
// MCL_FUTURE would make later allocations fail, so then only the current pages are locked.
void lock_memory() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  // The sanitizers' shadow memory is terabytes of reserved address space.
  spdlog::info("memory not locked: sanitizer build");
  return;
#endif
  rlimit limit{};
  const bool unlimited = getrlimit(RLIMIT_MEMLOCK, &limit) == 0 && limit.rlim_cur == RLIM_INFINITY;
  const bool future = unlimited || has_ipc_lock_capability();
  if (mlockall(MCL_CURRENT | (future ? MCL_FUTURE : 0)) != 0) {
    spdlog::warn(
        "threads.lock_memory: mlockall failed: {} (RLIMIT_MEMLOCK {} kB); page faults may delay "
        "epochs (canyond.service sets LimitMEMLOCK=infinity)",
        std::strerror(errno), unlimited ? -1L : static_cast<long>(limit.rlim_cur / 1024));
    return;
  }
  spdlog::info("memory locked: {} MB{}", locked_kb() / 1024,
               future ? ", future allocations too"
                      : "; future allocations not locked (RLIMIT_MEMLOCK is finite and no "
                        "CAP_IPC_LOCK)");
}

}  // namespace

Result<bool> Canyond::start() {
  if (lock_memory_) lock_memory();
  return runtime_->start();
}

void Canyond::request_reopen() {
  if (can_log_) can_log_->request_reopen();
  if (nmea_) nmea_->request_reopen();
  if (json_) json_->request_reopen();
}

std::string Canyond::status_text() const {
  return "estimating (" + std::string(runtime_->current_step()) +
         "): " + std::to_string(runtime_->fixes()) + " fixes in " +
         std::to_string(runtime_->epochs()) + " epochs";
}

std::string Canyond::report() const {
  const rt::RuntimeSummary s = runtime_->summary();
  char buf[1024];
  std::string out;
  std::snprintf(
      buf, sizeof(buf),
      "canyond: %llu epochs, %llu fixes, %llu holds, %llu predictions, %llu without "
      "solution (%llu outage reports), %llu deadline misses, %llu late inputs, %llu "
      "published, %llu publish drops\n",
      static_cast<unsigned long long>(s.epochs), static_cast<unsigned long long>(s.fixes),
      static_cast<unsigned long long>(s.holds), static_cast<unsigned long long>(s.predictions),
      static_cast<unsigned long long>(s.no_solutions),
      static_cast<unsigned long long>(s.outage_reports),
      static_cast<unsigned long long>(s.deadline_misses),
      static_cast<unsigned long long>(s.late_inputs), static_cast<unsigned long long>(s.published),
      static_cast<unsigned long long>(s.publish_drops));
  out += buf;
  if (s.default_iono_epochs > 0) {
    std::snprintf(buf, sizeof(buf),
                  "canyond: warning: %llu epochs without broadcast ionosphere coefficients "
                  "(RTKLIB's default Klobuchar set applied); at the end: %s\n",
                  static_cast<unsigned long long>(s.default_iono_epochs), to_string(s.iono_source));
    out += buf;
  }
  const auto& ladder_steps = s.step_used;
  out += "canyond: ladder use:";
  for (std::size_t i = 0; i < ladder_steps.size(); ++i) {
    out += " step" + std::to_string(i) + "=" + std::to_string(ladder_steps[i]);
  }
  out += "\n";
  if (can_) {
    std::snprintf(buf, sizeof(buf),
                  "canyond: CAN %s: %llu cycles, %llu frames sent, %llu not sent (%llu queue "
                  "full, %llu other errors)\n",
                  can_->health_target().c_str(), static_cast<unsigned long long>(can_->cycles()),
                  static_cast<unsigned long long>(can_->frames_sent()),
                  static_cast<unsigned long long>(can_->send_errors()),
                  static_cast<unsigned long long>(can_->queue_full()),
                  static_cast<unsigned long long>(can_->other_errors()));
    out += buf;
  }
  for (const auto& c : s.channels) {
    std::snprintf(buf, sizeof(buf),
                  "canyond: source %s: %llu messages, %llu bytes, %llu drops, %llu late, %llu "
                  "parse errors, %llu read errors\n",
                  c.name.c_str(), static_cast<unsigned long long>(c.messages),
                  static_cast<unsigned long long>(c.bytes),
                  static_cast<unsigned long long>(c.drops), static_cast<unsigned long long>(c.late),
                  static_cast<unsigned long long>(c.parse_errors),
                  static_cast<unsigned long long>(c.read_errors));
    out += buf;
  }
  std::snprintf(buf, sizeof(buf),
                "canyond: over the run: estimator processing p50 %.3f ms, p99 %.3f ms, max %.3f "
                "ms; epoch receive -> publication p50 %.3f ms, p99 %.3f ms, max %.3f ms (%llu "
                "epochs)\n",
                s.processing_run_p50_ms, s.processing_run_p99_ms, s.processing_run_max_ms,
                s.latency_run_p50_ms, s.latency_run_p99_ms, s.latency_run_max_ms,
                static_cast<unsigned long long>(s.latency_run_samples));
  out += buf;
  if (dds_sink_ && runtime_->options().mode != rt::RunMode::kFast) {
    const auto& l = dds_sink_->latency();
    std::snprintf(buf, sizeof(buf),
                  "canyond: over the run: last input byte -> DDS publication: p50 %.3f ms, p99 "
                  "%.3f ms, max "
                  "%.3f ms (%llu fixes)\n",
                  l.percentile_ms(50), l.percentile_ms(99), l.max_ms(),
                  static_cast<unsigned long long>(l.count()));
    out += buf;
  }
  if (aiding_) {
    const LidarNlosPipelineStats& p = aiding_->pipeline().stats();
    std::snprintf(buf, sizeof(buf),
                  "canyond: LiDAR: %zu scans (%zu ICP, %zu motion model, %zu without attitude, "
                  "%llu without GNSS time), %zu epochs with map, %zu without, %llu with the "
                  "LiDAR lost; map %zu points\n",
                  p.scans, p.scans_icp, p.scans_motion, p.scans_no_attitude,
                  static_cast<unsigned long long>(aiding_->scans_without_time()), p.epochs_with_map,
                  p.epochs_without_map,
                  static_cast<unsigned long long>(aiding_->epochs_lidar_lost()), p.last_map_points);
    out += buf;
    const rt::LidarWorkerHealth& w = s.lidar_worker;
    if (w.active) {
      std::snprintf(buf, sizeof(buf),
                    "canyond: LiDAR worker: %llu scans processed (p50 %.3f ms, p99 %.3f ms, max "
                    "%.3f ms per scan), %llu dropped; %llu late-map epochs (%llu with the older "
                    "map, %llu on the next rung)\n",
                    static_cast<unsigned long long>(w.scans_processed), w.scan_p50_ms,
                    w.scan_p99_ms, w.scan_max_ms,
                    static_cast<unsigned long long>(w.scans_dropped) + s.scans_dropped,
                    static_cast<unsigned long long>(w.late_map_epochs),
                    static_cast<unsigned long long>(w.late_map_old),
                    static_cast<unsigned long long>(w.late_map_fallback));
      out += buf;
    }
    if (const fusion::LioEstimator* lio = aiding_->lio(); lio != nullptr && lio_stage_) {
      std::snprintf(buf, sizeof(buf),
                    "canyond: LIO: %llu scans, %llu epochs on fixes, %llu dead reckoning; %zu "
                    "fixes rejected by the gate, %zu map shifts by the feedback, %zu restarts; "
                    "%llu IMU samples and %llu fixes dropped (queues full)\n",
                    static_cast<unsigned long long>(aiding_->lio_scans()),
                    static_cast<unsigned long long>(lio_stage_->lio_fixes()),
                    static_cast<unsigned long long>(lio_stage_->lio_dead_reckoning()),
                    lio->positions_rejected(), lio->map_shifts(), lio->restarts(),
                    static_cast<unsigned long long>(aiding_->lio_imu_dropped()),
                    static_cast<unsigned long long>(aiding_->lio_fixes_dropped()));
      out += buf;
    }
    if (const fusion::LioEstimator* lio = aiding_->lio(); lio != nullptr && rtk_lio_) {
      const fusion::RtkLioStats& ls = rtk_lio_->loop().stats();
      std::snprintf(buf, sizeof(buf),
                    "canyond: RTK-LIO: %llu LIO scans, %zu epochs with landmarks (%zu rows used); "
                    "fed back %zu fixed, %zu float, %zu not (%zu rejected fixes); %zu dead "
                    "reckoning; the LIO: %zu positions rejected by its gate, %zu map shifts, %zu "
                    "restarts; %llu IMU samples and %llu fixes dropped (queues full)\n",
                    static_cast<unsigned long long>(aiding_->lio_scans()), ls.epochs_with_landmarks,
                    ls.landmark_rows, ls.fed_fixed, ls.fed_float, ls.not_fed,
                    ls.rejected_fixes_not_fed, ls.dead_reckoning, lio->positions_rejected(),
                    lio->map_shifts(), lio->restarts(),
                    static_cast<unsigned long long>(aiding_->lio_imu_dropped()),
                    static_cast<unsigned long long>(aiding_->lio_fixes_dropped()));
      out += buf;
    }
  }
  if (const rt::RtkIgWorkerHealth& g = s.rtk_ig; g.active) {
    std::snprintf(buf, sizeof(buf),
                  "canyond: RTK-IG worker: %llu keyframes handed, %llu solved (p50 %.3f ms, p99 "
                  "%.3f ms, max %.3f ms), %llu late results, %llu epochs without a free slot; "
                  "epochs: %llu own solution, %llu IMU-propagated (lag p50 %.3f ms, p99 %.3f ms, "
                  "max %.3f ms), %llu stepped down\n",
                  static_cast<unsigned long long>(g.keyframes_handed),
                  static_cast<unsigned long long>(g.worker_epochs), g.solve_p50_ms, g.solve_p99_ms,
                  g.solve_max_ms, static_cast<unsigned long long>(g.late_results),
                  static_cast<unsigned long long>(g.no_slot_epochs),
                  static_cast<unsigned long long>(g.epochs_own),
                  static_cast<unsigned long long>(g.epochs_propagated), g.lag_p50_ms, g.lag_p99_ms,
                  g.lag_max_ms, static_cast<unsigned long long>(g.epochs_stepped_down));
    out += buf;
  }
  if (const rt::CameraWorkerHealth& c = s.camera; c.active) {
    std::snprintf(buf, sizeof(buf),
                  "canyond: sky camera: %llu frames received, %llu segmented (p50 %.3f ms, p99 "
                  "%.3f ms, max %.3f ms), %llu dropped, %llu over budget, %llu errors; %llu "
                  "epochs with a mask, %llu LiDAR only (%llu before the first mask, %llu with "
                  "the mask too old, %llu without attitude)\n",
                  static_cast<unsigned long long>(c.frames_received),
                  static_cast<unsigned long long>(c.frames_segmented), c.segment_p50_ms,
                  c.segment_p99_ms, c.segment_max_ms,
                  static_cast<unsigned long long>(c.frames_dropped),
                  static_cast<unsigned long long>(c.frames_over_budget),
                  static_cast<unsigned long long>(c.frame_errors),
                  static_cast<unsigned long long>(c.epochs_with_mask),
                  static_cast<unsigned long long>(c.epochs_lidar_only),
                  static_cast<unsigned long long>(c.epochs_no_mask),
                  static_cast<unsigned long long>(c.epochs_mask_too_old),
                  static_cast<unsigned long long>(c.epochs_no_attitude));
    out += buf;
  }
  for (const std::string& w : s.warnings) out += "canyond: note: " + w + "\n";
  return out;
}

}  // namespace canyon
