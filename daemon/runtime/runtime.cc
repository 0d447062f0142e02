// Runtime: thread start-up (priorities, affinity), joins, summaries and the replay entry point.
#include "daemon/runtime/runtime.h"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <regex>
#include <utility>

#include "drivers/io/file_source.h"
#include "drivers/io/pcap_source.h"
#include "drivers/io/recorder.h"
#include "drivers/io/rinex_files.h"

namespace canyon::runtime {

const char* to_string(DecoderKind kind) {
  switch (kind) {
    case DecoderKind::kUbx:
      return "ubx";
    case DecoderKind::kRtcm3:
      return "rtcm3";
    case DecoderKind::kVelodyne:
      return "velodyne";
    case DecoderKind::kXsens:
      return "xsens";
  }
  return "source";
}

std::string apply_thread_options(const ThreadOptions& options, const char* thread_name) {
  std::string warnings;
  pthread_setname_np(pthread_self(), thread_name);
  if (options.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(options.cpu, &set);
    const int rc = pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
    if (rc != 0) {
      warnings += std::string(thread_name) + ": cpu " + std::to_string(options.cpu) +
                  " affinity not applied: " + std::strerror(rc) + "; running on any CPU. ";
    }
  }
  if (options.fifo_priority > 0) {
    sched_param param{};
    param.sched_priority = std::clamp(options.fifo_priority, sched_get_priority_min(SCHED_FIFO),
                                      sched_get_priority_max(SCHED_FIFO));
    const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
    if (rc != 0) {
      warnings += std::string(thread_name) + ": SCHED_FIFO " +
                  std::to_string(param.sched_priority) + " not applied: " + std::strerror(rc) +
                  " (needs CAP_SYS_NICE or an rtprio limit); running with the default "
                  "scheduler. ";
    }
  }
  return warnings;
}

Runtime::Runtime(RuntimeOptions options)
    : options_(std::move(options)), clock_(options_.mode, options_.realtime_speed, &stop_) {}

Runtime::~Runtime() {
  if (started_ && !joined_) {
    request_stop();
    wait();
  }
}

SourceChannel* Runtime::add_channel(ChannelOptions options) {
  channels_.push_back(std::make_unique<SourceChannel>(std::move(options), &wake_,
                                                      options_.mode == RunMode::kFast, &stop_));
  return channels_.back().get();
}

void Runtime::add_byte_source(std::unique_ptr<ByteSource> source, SourceChannel* channel,
                              DecoderKind decoder, SourceTiming timing, ByteWorkerOptions worker,
                              const DecoderConfig& config) {
  if (options_.mode != RunMode::kLive) worker.end_on_error = true;
  auto w = std::make_unique<ByteSourceWorker>(std::move(source), channel, &clock_, timing, &stop_,
                                              worker);
  switch (decoder) {
    case DecoderKind::kUbx:
      w->set_decoder(std::make_unique<UbxStreamDecoder>(w->stamper(), config.rawx));
      break;
    case DecoderKind::kRtcm3:
      w->set_decoder(std::make_unique<Rtcm3StreamDecoder>(w->stamper(), config.rtcm3_approx_time));
      break;
    case DecoderKind::kVelodyne:
      w->set_decoder(std::make_unique<VelodyneStreamDecoder>(
          w->stamper(), config.velodyne_calibration, timing.chunk_clock == ChunkClock::kUnixUtc,
          config.velodyne));
      break;
    case DecoderKind::kXsens:
      w->set_decoder(std::make_unique<XsensStreamDecoder>(w->stamper()));
      break;
  }
  add_worker(std::move(w), decoder);
}

void Runtime::add_worker(std::unique_ptr<SourceWorker> worker, DecoderKind thread_kind) {
  workers_.push_back(std::move(worker));
  worker_kinds_.push_back(thread_kind);
}

Result<bool> Runtime::start() {
  if (started_) return Error{"runtime already started"};
  if (ladder_.empty()) return Error{"runtime: the estimator ladder has no stage"};
  for (const LadderStep& s : ladder_) {
    if (s.stage == nullptr) return Error{"runtime: a ladder step has no stage"};
  }
  for (auto& w : workers_) {
    auto ok = w->prepare();
    if (!ok) return ok.error();
  }
  std::vector<SourceChannel*> channels;
  for (auto& c : channels_) channels.push_back(c.get());
  publisher_ =
      std::make_unique<Publisher>(options_.output_slots, options_.mode == RunMode::kFast, &stop_);
  for (OutputSink* s : sinks_) publisher_->add_sink(s);
  estimator_ = std::make_unique<Estimator>(options_.estimator, options_.mode, channels, ladder_,
                                           std::move(nav_), publisher_.get(), &wake_, &stop_);
  started_ = true;

  // Warnings are collected from the threads themselves (priorities apply to the calling thread).
  auto note = [this](const std::string& w) {
    if (w.empty()) return;
    int expected = 0;
    while (!warnings_busy_.compare_exchange_weak(expected, 1)) expected = 0;
    warnings_.push_back(w);
    warnings_busy_.store(0);
  };
  // Provider workers first: from their start_worker() on, scans go to them.
  std::vector<AidingProvider*> workers;
  for (const LadderStep& s : ladder_) {
    if (s.aiding != nullptr && s.aiding->has_worker() &&
        std::find(workers.begin(), workers.end(), s.aiding) == workers.end()) {
      workers.push_back(s.aiding);
    }
  }
  for (AidingProvider* a : workers) {
    a->start_worker(options_.mode, &stop_);
    worker_threads_.emplace_back([this, a, note] {
      note(apply_thread_options(options_.lidar_thread, "canyon-lidar"));
      if (options_.lidar_thread_hook != nullptr) options_.lidar_thread_hook(true);
      a->worker_run();
      if (options_.lidar_thread_hook != nullptr) options_.lidar_thread_hook(false);
    });
  }
  for (SkyCameraWorker* c : cameras_) {
    c->start(options_.mode, &stop_);
    worker_threads_.emplace_back([this, c, note] {
      note(apply_thread_options(options_.lidar_thread, "canyon-camera"));
      c->run();
    });
  }
  publisher_thread_ = std::thread([this, note] {
    note(apply_thread_options(options_.publisher_thread, "canyon-publish"));
    publisher_->run();
  });
  estimator_thread_ = std::thread([this, note] {
    note(apply_thread_options(options_.estimator_thread, "canyon-estim"));
    estimator_->run(options_.estimator_thread_hook);
    publisher_->close();
    finished_.store(true, std::memory_order_release);
  });
  for (std::size_t i = 0; i < workers_.size(); ++i) {
    SourceWorker* w = workers_[i].get();
    const DecoderKind kind = worker_kinds_[i];
    source_threads_.emplace_back([this, w, note, kind] {
      // One thread per source; two of a kind (a replay's rover and base) share the name.
      const std::string name = std::string("canyon-") + to_string(kind);
      note(apply_thread_options(options_.source_threads[static_cast<std::size_t>(kind)],
                                name.c_str()));
      w->run();
    });
  }
  return true;
}

void Runtime::wait() {
  if (!started_ || joined_) return;
  if (estimator_thread_.joinable()) estimator_thread_.join();
  // The estimator is done (replay over or stop): the sources must end too.
  request_stop();
  for (auto& t : source_threads_) {
    if (t.joinable()) t.join();
  }
  // The estimator closed its providers: their workers have returned or are returning.
  for (auto& t : worker_threads_) {
    if (t.joinable()) t.join();
  }
  publisher_->close();
  if (publisher_thread_.joinable()) publisher_thread_.join();
  joined_ = true;
}

std::uint64_t Runtime::heartbeat() const {
  return estimator_ ? estimator_->heartbeat().load(std::memory_order_relaxed) : 0;
}

std::uint64_t Runtime::epochs() const {
  return estimator_ ? estimator_->counters().epochs.load(std::memory_order_relaxed) : 0;
}

std::uint64_t Runtime::fixes() const {
  return estimator_ ? estimator_->counters().fixes.load(std::memory_order_relaxed) : 0;
}

std::string_view Runtime::current_step() const {
  if (!estimator_) return "none";
  const int step = estimator_->current_step();
  if (step == Estimator::kStepHold) return "hold";
  if (step < 0 || step >= static_cast<int>(ladder_.size())) return "none";
  const LadderStep& s = ladder_[step];
  return s.name.empty() ? s.stage->name() : s.name;
}

RuntimeSummary Runtime::summary() const {
  RuntimeSummary s;
  for (std::size_t j = 0; j < channels_.size(); ++j) {
    const ChannelCounters& c = channels_[j]->counters();
    ChannelSummary cs;
    cs.name = channels_[j]->name();
    cs.messages = c.messages.load();
    cs.bytes = c.bytes.load();
    cs.drops = c.drops_queue.load() + c.drops_pool.load();
    cs.parse_errors = c.parse_errors.load();
    cs.read_errors = c.read_errors.load();
    cs.damaged_inputs = c.damaged_inputs.load();
    cs.clock_backsteps = c.clock_backsteps.load();
    cs.clock_jumps = c.clock_jumps.load();
    cs.late = estimator_ ? estimator_->late_inputs(static_cast<int>(j)) : 0;
    s.channels.push_back(cs);
  }
  if (estimator_) {
    const EstimatorCounters& e = estimator_->counters();
    s.epochs = e.epochs.load();
    s.fixes = e.fixes.load();
    s.holds = e.holds.load();
    s.predictions = e.predictions.load();
    s.no_solutions = e.no_solutions.load();
    s.outage_reports = e.outage_reports.load();
    s.deadline_misses = e.deadline_misses.load();
    s.forced_epochs = e.forced_epochs.load();
    s.late_inputs = e.late_inputs.load();
    s.ephemerides = e.ephemerides.load();
    s.iono_source = static_cast<IonoSource>(e.iono_source.load());
    s.default_iono_epochs = e.default_iono_epochs.load();
    for (std::size_t i = 0; i < ladder_.size() && i < 8; ++i) s.step_used.push_back(e.step_used[i]);
    s.scans_dropped = e.scans_dropped.load();
    s.lidar_worker = estimator_->lidar_worker_health();
    s.camera = estimator_->camera_health();
    s.rtk_ig = estimator_->rtk_ig_health();
    if (joined_) {
      const LatencyHistogram& latency = estimator_->latency_run();
      const LatencyHistogram& processing = estimator_->processing_run();
      s.latency_run_samples = latency.count();
      s.latency_run_p50_ms = latency.percentile_ms(50);
      s.latency_run_p99_ms = latency.percentile_ms(99);
      s.latency_run_max_ms = latency.max_ms();
      s.processing_run_p50_ms = processing.percentile_ms(50);
      s.processing_run_p99_ms = processing.percentile_ms(99);
      s.processing_run_max_ms = processing.max_ms();
      s.min_slack_ms = estimator_->min_slack_ms();
    }
  }
  if (publisher_) {
    s.published = publisher_->published();
    s.publish_drops = publisher_->drops();
  }
  if (joined_) s.warnings = warnings_;
  return s;
}

// ---------------------------------------------------------------------------------------------
// Replay directory

namespace {

namespace fs = std::filesystem;

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// The name without a trailing ".gz".
std::string base_name(const fs::path& p) {
  std::string n = lower(p.filename().string());
  if (n.size() > 3 && n.ends_with(".gz")) n.resize(n.size() - 3);
  return n;
}

bool is_recording(const fs::path& p) {
  FileSourceOptions o;
  o.path = p.string();
  FileSource probe(o);
  if (!probe.open().ok()) return false;
  const bool rec = probe.is_recording();
  probe.close();
  return rec;
}

}  // namespace

Result<ReplayInputs> find_replay_inputs(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Error{dir + ": not a directory"};
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_regular_file()) files.push_back(e.path());
  }
  if (ec) return Error{dir + ": " + ec.message()};
  std::sort(files.begin(), files.end());  // deterministic order of sources
  ReplayInputs in;
  static const std::regex kObs(R"(.*\.(obs|\d\do|rnx_obs)$)");
  static const std::regex kNav(R"(.*\.(nav|rnx|\d\d[nbglqfp])$)");
  std::vector<std::string> obs, pcaps;
  for (const fs::path& p : files) {
    const std::string n = base_name(p);
    if (n == "rover.obs") {
      in.rover_obs = p.string();
    } else if (n == "base.obs") {
      in.base_obs = p.string();
    } else if (n == "lidar.pcap") {
      in.lidar_pcap = p.string();
    } else if (n == "imu.xbus") {
      in.imu_xbus = p.string();
    } else if (n.ends_with(".cnyn") || n.ends_with(".rec") || n.ends_with(".cnynrec")) {
      if (!is_recording(p)) return Error{p.string() + ": not a CNYNREC1 recording"};
      ReplayInputs::Recording r{p.string(), DecoderKind::kUbx};
      if (n.starts_with("rtcm")) {
        r.decoder = DecoderKind::kRtcm3;
      } else if (n.starts_with("velodyne") || n.starts_with("lidar")) {
        r.decoder = DecoderKind::kVelodyne;
      } else if (n.starts_with("xsens") || n.starts_with("imu")) {
        r.decoder = DecoderKind::kXsens;
      } else if (!n.starts_with("ubx") && !n.starts_with("gnss")) {
        return Error{p.string() +
                     ": cannot tell the protocol of this recording; name it ubx*, rtcm*, "
                     "velodyne*/lidar* or xsens*/imu*"};
      }
      in.recordings.push_back(r);
    } else if (n.ends_with(".ubx")) {
      in.ubx_logs.push_back(p.string());
    } else if (n.ends_with(".pcap")) {
      pcaps.push_back(p.string());
    } else if (std::regex_match(n, kObs)) {
      obs.push_back(p.string());
    } else if (std::regex_match(n, kNav)) {
      in.nav.push_back(p.string());
    }
  }
  if (fs::is_regular_file(fs::path(dir) / "fisheye" / "images.csv", ec)) {
    in.sky_images_dir = (fs::path(dir) / "fisheye").string();
  }
  if (in.rover_obs.empty() && obs.size() == 1) in.rover_obs = obs.front();
  if (in.rover_obs.empty() && obs.size() > 1) {
    return Error{dir + ": several observation files and no rover.obs to say which is the rover"};
  }
  if (in.lidar_pcap.empty() && pcaps.size() == 1) in.lidar_pcap = pcaps.front();
  const bool gnss = !in.rover_obs.empty() || !in.ubx_logs.empty() ||
                    std::any_of(in.recordings.begin(), in.recordings.end(), [](const auto& r) {
                      return r.decoder == DecoderKind::kUbx || r.decoder == DecoderKind::kRtcm3;
                    });
  if (!gnss) return Error{dir + ": no GNSS input (rover.obs, *.ubx or a ubx/rtcm recording)"};
  if (!in.rover_obs.empty() && in.nav.empty()) {
    return Error{dir + ": rover observations but no navigation file (nav.rnx, *.nav, *.??n ...)"};
  }
  return in;
}

Result<ReplaySources> add_replay_sources(Runtime* rt_ptr, const ReplayInputs& in,
                                         const ReplayOptions& options) {
  Runtime& rt = *rt_ptr;
  if (rt.options().mode == RunMode::kLive) {
    return Error{"replay: mode must be fast or realtime"};
  }
  ReplaySources built;
  NavData nav;
  if (!in.nav.empty()) {
    auto loaded = load_nav_files(in.nav);
    if (!loaded) return loaded.error();
    nav = std::move(loaded).value();
  }
  rt.set_navigation(std::move(nav));

  // A RINEX observation file as a channel; the header is read before start (the rover's is the
  // first linearisation point, the base's the base station position).
  auto add_rinex = [&](const std::string& path, const char* name,
                       ChannelKind kind) -> Result<RinexObsWorker*> {
    ChannelOptions co;
    co.name = name;
    co.kind = kind;
    co.queue_capacity = options.queue_capacity;
    auto w = std::make_unique<RinexObsWorker>(path, rt.add_channel(co), rt.clock(), rt.stop_flag(),
                                              options.rinex_delay_ns);
    auto prepared = w->prepare();
    if (!prepared) return prepared.error();
    RinexObsWorker* added = w.get();
    rt.add_worker(std::move(w));
    return added;
  };
  if (!in.rover_obs.empty()) {
    auto w = add_rinex(in.rover_obs, "rinex", ChannelKind::kGnssRover);
    if (!w) return w.error();
    built.rinex = *w;
  }
  if (!in.base_obs.empty()) {
    auto w = add_rinex(in.base_obs, "rinex-base", ChannelKind::kGnssBase);
    if (!w) return w.error();
    built.base = true;
  }
  for (const std::string& path : in.ubx_logs) {
    ChannelOptions co;
    co.name = "ubx";
    co.kind = in.rover_obs.empty() ? ChannelKind::kGnssRover : ChannelKind::kGnssBase;
    if (co.kind == ChannelKind::kGnssBase) built.base = true;
    co.queue_capacity = options.queue_capacity;
    FileSourceOptions fo;
    fo.path = path;
    fo.format = FileSourceOptions::Format::kRaw;
    SourceTiming timing;
    timing.policy = StampPolicy::kMessageTime;
    timing.message_delay_ns = options.rinex_delay_ns;
    rt.add_byte_source(std::make_unique<FileSource>(fo), rt.add_channel(co), DecoderKind::kUbx,
                       timing);
  }
  for (const auto& r : in.recordings) {
    FileSourceOptions fo;
    fo.path = r.path;
    fo.format = FileSourceOptions::Format::kRecording;
    RecordingReader header_reader;
    auto opened = header_reader.open_file(r.path);
    if (!opened) return opened.error();
    SourceTiming timing;
    timing.chunk_clock = ChunkClock::kRecording;
    timing.recording_realtime_ns = header_reader.header().start_realtime_ns;
    timing.recording_mono_ns = header_reader.header().start_mono_ns;
    ChannelOptions co;
    co.name = fs::path(r.path).filename().string();
    co.queue_capacity = options.queue_capacity;
    switch (r.decoder) {
      case DecoderKind::kUbx:
      case DecoderKind::kRtcm3:
        co.kind = in.rover_obs.empty() && r.decoder == DecoderKind::kUbx ? ChannelKind::kGnssRover
                                                                         : ChannelKind::kGnssBase;
        if (co.kind == ChannelKind::kGnssBase) built.base = true;
        break;
      case DecoderKind::kVelodyne:
        co.kind = ChannelKind::kLidar;
        co.queue_capacity = std::min<std::size_t>(options.queue_capacity, 8);
        co.delay_ns = options.lidar_delay_ns;
        built.lidar = true;
        break;
      case DecoderKind::kXsens:
        co.kind = ChannelKind::kImu;
        co.queue_capacity = std::max<std::size_t>(options.queue_capacity, 512);
        co.delay_ns = options.imu_delay_ns;
        built.imu = true;
        break;
    }
    rt.add_byte_source(std::make_unique<FileSource>(fo), rt.add_channel(co), r.decoder, timing);
  }
  if (!in.lidar_pcap.empty()) {
    ChannelOptions co;
    co.name = "velodyne";
    co.kind = ChannelKind::kLidar;
    co.queue_capacity = 8;
    co.delay_ns = options.lidar_delay_ns;
    PcapSourceOptions po;
    po.path = in.lidar_pcap;
    SourceTiming timing;
    timing.chunk_clock = ChunkClock::kUnixUtc;
    rt.add_byte_source(std::make_unique<PcapSource>(po), rt.add_channel(co), DecoderKind::kVelodyne,
                       timing);
    built.lidar = true;
  }
  if (!in.imu_xbus.empty()) {
    ChannelOptions co;
    co.name = "xsens";
    co.kind = ChannelKind::kImu;
    co.queue_capacity = std::max<std::size_t>(options.queue_capacity, 512);
    co.delay_ns = options.imu_delay_ns;
    FileSourceOptions fo;
    fo.path = in.imu_xbus;
    fo.format = FileSourceOptions::Format::kRaw;
    // Raw Xbus has no receive times: each sample is stamped at its own UtcTime.
    SourceTiming timing;
    timing.policy = StampPolicy::kMessageTime;
    rt.add_byte_source(std::make_unique<FileSource>(fo), rt.add_channel(co), DecoderKind::kXsens,
                       timing);
    built.imu = true;
  }
  return built;
}

Result<ReplaySummary> run_replay_dir(const std::string& dir, const ReplayOptions& options,
                                     std::span<OutputSink* const> sinks) {
  auto found = find_replay_inputs(dir);
  if (!found) return found.error();
  ReplaySummary summary;
  summary.inputs = *found;
  if (options.runtime.mode == RunMode::kLive) {
    return Error{"run_replay_dir: mode must be fast or realtime"};
  }
  Runtime rt(options.runtime);
  auto built = add_replay_sources(&rt, summary.inputs, options);
  if (!built) return built.error();

  std::unique_ptr<WlsStage> wls;
  if (!options.ladder.empty()) {
    rt.set_ladder(options.ladder);
  } else {
    wls = std::make_unique<WlsStage>(options.spp);
    // As `canyon solve` does: the RINEX header's approximate position is the first
    // linearisation point (it only saves iterations on the first epoch).
    if (built->rinex != nullptr && built->rinex->header().approx_pos_m.norm() > 6.0e6) {
      wls->set_initial_position(built->rinex->header().approx_pos_m);
    }
    rt.set_ladder({LadderStep{wls.get(), nullptr, {}}});
  }
  for (OutputSink* s : sinks) rt.add_sink(s);
  auto started = rt.start();
  if (!started) return started.error();
  rt.wait();
  summary.runtime = rt.summary();
  return summary;
}

}  // namespace canyon::runtime
