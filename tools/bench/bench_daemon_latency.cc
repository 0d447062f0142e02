// End-to-end latency of canyond in a real-time replay of the simulated canyon 1 with the full
// pipeline (sources -> queues -> fixed-latency estimator with the configured ladder -> DDS on
// loopback): from the last input byte of a GNSS epoch (its receive stamp) to the return of its
// DDS NavSolution write, p50/p99, the same to the moment a subscriber in another process takes
// the sample (end to end, beside the write-return figure), the CPU the process and each of its
// threads used, the LiDAR worker's timing and late-map epochs, and the sky camera's.
//
//   bench_daemon_latency DIR
//                        [ladder=auto|rtk|rtk_lio|rtk_ig|cr_wls|lio|wls|fused_unet|fused_otsu]
//                        [seconds=60]
//                        [latency_ms=0] [speed=1]
//
// DIR: a replay folder, e.g. `canyon sim --preset canyon1 ... --out DIR`. auto = the ladder the
// folder's inputs give: RTK-NE (base.obs; LiDAR NLOS classes out of the DDs) -> CR-WLS (LiDAR
// NLOS aiding, every scan through the odometry) -> WLS -> hold, as canyond runs with a base, a
// Velodyne and an Xsens; rtk requires the base; cr_wls leaves the RTK rung out; lio is cr_wls
// with seed A's LIO on the LiDAR worker under it (estimator.lio); rtk_lio is auto with the RTK
// rung as seed A's RTK-LIO loop (estimator.rtk_lio: the LIO and its landmarks on the LiDAR
// worker, the landmark rows in the float, the feedback to the LIO); rtk_ig is auto with seed B's
// RTK-IG rung on top (estimator.rtk_ig: RTK and the IMU in the fusion window, solved on its own
// worker thread; RTK-NE below it); fused_unet / fused_otsu are
// cr_wls with the sky camera (DIR/fisheye/, `canyon sim --fisheye`) fused into the NLOS classes,
// its frames segmented by the shipped U-net (config/models) or Otsu-blue on the camera worker.
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "canyon_types.h"
#include "config/canyond_config.h"
#include "daemon/canyond_app.h"
#include "daemon/runtime/time_base.h"
#include "dds/dds.h"

namespace {

double cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct ThreadCpu {
  std::string name;
  double cpu_s = 0.0;
};

// CPU time of every thread of this process, by thread id, from /proc/self/task/*/stat (the
// last sample of a thread that has ended stays in `seen`).
void sample_threads(std::map<long, ThreadCpu>* seen) {
  const double tick_s = 1.0 / static_cast<double>(sysconf(_SC_CLK_TCK));
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/proc/self/task", ec)) {
    std::ifstream in(e.path() / "stat");
    std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const auto open = stat.find('(');
    const auto close = stat.rfind(')');
    if (open == std::string::npos || close == std::string::npos) continue;
    std::istringstream rest(stat.substr(close + 2));
    std::string field;
    // Fields after the name: state(3) ... utime(14) stime(15).
    double utime = 0, stime = 0;
    for (int k = 3; k <= 15 && rest >> field; ++k) {
      if (k == 14) utime = std::atof(field.c_str());
      if (k == 15) stime = std::atof(field.c_str());
    }
    ThreadCpu& t = (*seen)[std::atol(e.path().filename().c_str())];
    t.name = stat.substr(open + 1, close - open - 1);
    t.cpu_s = (utime + stime) * tick_s;
  }
}

std::int64_t mono_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// The subscriber process (forked before this one touches DDS): a reliable keep-all reader of
// canyon/NavSolution that writes "<rx_mono_ns> <take_mono_ns>" per fix (not predicted, with a
// position) to `out`. CLOCK_MONOTONIC is one clock for the processes of a host.
[[noreturn]] void run_subscriber(int domain, const std::string& out) {
  FILE* f = std::fopen(out.c_str(), "w");
  const dds_entity_t pp = dds_create_participant(domain, nullptr, nullptr);
  if (f == nullptr || pp < 0) _exit(1);
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(10));
  dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
  const dds_entity_t topic =
      dds_create_topic(pp, &canyon_NavSolution_desc, "canyon/NavSolution", nullptr, nullptr);
  const dds_entity_t reader = dds_create_reader(pp, topic, qos, nullptr);
  dds_delete_qos(qos);
  if (reader < 0) _exit(1);
  // Woken by data, not polled: the take is as soon as the sample is there.
  const dds_entity_t ws = dds_create_waitset(pp);
  const dds_entity_t cond = dds_create_readcondition(reader, DDS_ANY_STATE);
  dds_waitset_attach(ws, cond, 0);
  for (;;) {
    dds_waitset_wait(ws, nullptr, 0, DDS_MSECS(200));
    void* samples[1] = {nullptr};
    dds_sample_info_t info[1];
    while (dds_take(reader, samples, info, 1, 1) > 0) {
      const std::int64_t t = mono_ns();
      const auto* n = static_cast<const canyon_NavSolution*>(samples[0]);
      if (info[0].valid_data && !n->predicted && n->position_valid) {
        std::fprintf(f, "%lld %lld\n", static_cast<long long>(n->rx_mono_ns),
                     static_cast<long long>(t));
        std::fflush(f);
      }
      dds_return_loan(reader, samples, 1);
      samples[0] = nullptr;
    }
  }
}

// Nearest-rank percentile of `v` (sorted), in ms.
double rank_ms(const std::vector<std::int64_t>& v, double p) {
  if (v.empty()) return 0.0;
  const auto r = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return static_cast<double>(v[std::max<std::size_t>(r, 1) - 1]) * 1e-6;
}

}  // namespace

int main(int argc, char** argv) {
  namespace rt = canyon::runtime;
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: bench_daemon_latency DIR "
                 "[auto|rtk|rtk_lio|rtk_ig|cr_wls|lio|wls|fused_unet|fused_otsu] "
                 "[seconds=60] [latency_ms=0] [speed=1]\n");
    return 2;
  }
  const std::string dir = argv[1];
  const std::string ladder = argc > 2 ? argv[2] : "auto";
  const double seconds = argc > 3 ? std::atof(argv[3]) : 60.0;
  const double latency_ms = argc > 4 ? std::atof(argv[4]) : 0.0;
  const double speed = argc > 5 ? std::atof(argv[5]) : 1.0;
  if (!std::filesystem::is_directory(dir)) {
    std::fprintf(stderr, "bench_daemon_latency: %s is not a directory\n", dir.c_str());
    return 1;
  }
  canyon::DaemonConfig config;
  const bool camera = ladder == "fused_unet" || ladder == "fused_otsu";
  config.estimator.mode = ladder == "wls" ? canyon::EstimatorMode::kWls
                          : ladder == "cr_wls" || ladder == "lio" || camera
                              ? canyon::EstimatorMode::kCrWls
                          : ladder == "rtk" ? canyon::EstimatorMode::kRtk
                                            : canyon::EstimatorMode::kAuto;
  config.estimator.lio = ladder == "lio";
  config.estimator.rtk_lio = ladder == "rtk_lio";
  config.estimator.rtk_ig = ladder == "rtk_ig";
  if (camera) {
    config.estimator.nlos_source = canyon::NlosSource::kFused;
    config.estimator.camera_segmenter =
        ladder == "fused_otsu" ? canyon::SkySegmenterKind::kOtsu : canyon::SkySegmenterKind::kUnet;
    config.estimator.camera_model_path = std::string(CANYON_MODEL_DIR) + "/skyseg_unet.onnx";
  }
  config.estimator.latency_ms = latency_ms;
  config.estimator.velodyne_delay_ms = 0;
  config.estimator.xsens_delay_ms = 0;
  config.estimator.output_rate_hz = 50;  // predictions between epochs, as on the vehicle
  config.outputs.dds.enabled = true;
  // CYCLONEDDS_URI (config/cyclonedds-loopback.xml) keeps it on loopback; a private domain.
  config.outputs.dds.domain_id = 117;
  // Best effort, as on the vehicle: warnings when not permitted.
  config.threads.estimator.policy = canyon::SchedPolicy::kFifo;
  config.threads.estimator.priority = 50;
  config.threads.publisher.policy = canyon::SchedPolicy::kFifo;
  config.threads.publisher.priority = 45;  // the DDS write is part of the latency
  config.threads.ubx.policy = canyon::SchedPolicy::kFifo;
  config.threads.ubx.priority = 40;
  // The LiDAR worker (30-80 % of a core): the default scheduler, below every FIFO thread.
  config.threads.lidar.policy = canyon::SchedPolicy::kOther;
  canyon::CanyondArgs args;
  args.replay_dir = dir;
  args.replay_mode = rt::RunMode::kRealtime;
  args.speed = speed;

  // The subscriber first (fork before any DDS entity here); canyond waits for it.
  config.outputs.dds.wait_for_readers_s = 10.0;
  const std::string sub_out = "/tmp/bench_daemon_latency_sub_" + std::to_string(getpid());
  const pid_t sub = fork();
  if (sub == 0) run_subscriber(static_cast<int>(config.outputs.dds.domain_id), sub_out);

  auto created = canyon::Canyond::create(config, args);
  if (!created) {
    std::fprintf(stderr, "bench_daemon_latency: %s\n", created.error().message.c_str());
    return 1;
  }
  canyon::Canyond& d = **created;
  const double cpu0 = cpu_s();
  const std::int64_t wall0 = rt::mono_now_ns();
  if (auto ok = d.start(); !ok) {
    std::fprintf(stderr, "bench_daemon_latency: %s\n", ok.error().message.c_str());
    return 1;
  }
  std::map<long, ThreadCpu> threads;
  while (!d.finished() && static_cast<double>(rt::mono_now_ns() - wall0) * 1e-9 < seconds) {
    rt::sleep_until_mono_ns(rt::mono_now_ns() + 100'000'000, nullptr);
    sample_threads(&threads);
  }
  d.request_stop();
  d.wait();
  const double wall_s = static_cast<double>(rt::mono_now_ns() - wall0) * 1e-9;
  const double cpu = cpu_s() - cpu0;
  const rt::RuntimeSummary s = d.runtime().summary();
  const rt::LatencyHistogram& l = d.dds()->latency();
  // The subscriber has had its last sample when the writer's acks are in; give it a moment.
  rt::sleep_until_mono_ns(rt::mono_now_ns() + 500'000'000, nullptr);
  if (sub > 0) {
    kill(sub, SIGTERM);
    waitpid(sub, nullptr, 0);
  }
  std::vector<std::int64_t> e2e;
  {
    std::ifstream in(sub_out);
    for (long long rx = 0, take = 0; in >> rx >> take;) e2e.push_back(take - rx);
  }
  std::filesystem::remove(sub_out);
  std::sort(e2e.begin(), e2e.end());

  std::printf("bench_daemon_latency: %s, real-time replay %.1f s (speed %.1f), %s, L = %.1f ms\n",
              dir.c_str(), wall_s, speed, d.description().c_str(), latency_ms);
  std::printf("  epochs %llu, fixes %llu, predictions %llu, deadline misses %llu, drops %llu\n",
              static_cast<unsigned long long>(s.epochs), static_cast<unsigned long long>(s.fixes),
              static_cast<unsigned long long>(s.predictions),
              static_cast<unsigned long long>(s.deadline_misses),
              static_cast<unsigned long long>(s.publish_drops));
  std::printf(
      "  last input byte -> DDS publication: p50 %.3f ms, p99 %.3f ms, max %.3f ms (%llu)\n",
      l.percentile_ms(50), l.percentile_ms(99), l.max_ms(),
      static_cast<unsigned long long>(l.count()));
  std::printf(
      "  last input byte -> taken by a subscriber process: p50 %.3f ms, p99 %.3f ms, max %.3f "
      "ms (%zu)\n",
      rank_ms(e2e, 50), rank_ms(e2e, 99), e2e.empty() ? 0.0 : rank_ms(e2e, 100), e2e.size());
  std::printf("  estimator processing: p50 %.3f ms, p99 %.3f ms, max %.3f ms\n",
              s.processing_run_p50_ms, s.processing_run_p99_ms, s.processing_run_max_ms);
  std::printf("  CPU %.2f s over %.1f s wall = %.1f %% of one core (2 cores here)\n", cpu, wall_s,
              100.0 * cpu / wall_s);
  std::map<std::string, double> by_name;  // source threads summed by name prefix
  for (const auto& [tid, t] : threads) by_name[t.name] += t.cpu_s;
  std::printf("  CPU per thread (%% of one core):");
  for (const auto& [name, c] : by_name) {
    if (c >= 0.01) std::printf(" %s %.1f", name.c_str(), 100.0 * c / wall_s);
  }
  std::printf("\n");
  const rt::LidarWorkerHealth& lw = s.lidar_worker;
  if (lw.active) {
    std::printf(
        "  LiDAR worker: %llu scans, per scan p50 %.3f ms, p99 %.3f ms, max %.3f ms; %llu "
        "dropped; late-map epochs %llu of %llu (%llu older map, %llu next rung)\n",
        static_cast<unsigned long long>(lw.scans_processed), lw.scan_p50_ms, lw.scan_p99_ms,
        lw.scan_max_ms, static_cast<unsigned long long>(lw.scans_dropped) + s.scans_dropped,
        static_cast<unsigned long long>(lw.late_map_epochs),
        static_cast<unsigned long long>(s.epochs), static_cast<unsigned long long>(lw.late_map_old),
        static_cast<unsigned long long>(lw.late_map_fallback));
  }
  const rt::CameraWorkerHealth& cw = s.camera;
  if (cw.active) {
    std::printf(
        "  sky camera: %llu frames, %llu segmented (p50 %.3f ms, p99 %.3f ms, max %.3f ms), %llu "
        "dropped, %llu over budget; epochs with a mask %llu, LiDAR only %llu\n",
        static_cast<unsigned long long>(cw.frames_received),
        static_cast<unsigned long long>(cw.frames_segmented), cw.segment_p50_ms, cw.segment_p99_ms,
        cw.segment_max_ms, static_cast<unsigned long long>(cw.frames_dropped),
        static_cast<unsigned long long>(cw.frames_over_budget),
        static_cast<unsigned long long>(cw.epochs_with_mask),
        static_cast<unsigned long long>(cw.epochs_lidar_only));
  }
  const rt::RtkIgWorkerHealth& gw = s.rtk_ig;
  if (gw.active) {
    std::printf(
        "  RTK-IG worker: %llu keyframes handed, %llu solved (p50 %.3f ms, p99 %.3f ms, max %.3f "
        "ms), %llu late results, %llu epochs without a free slot; epochs %llu own, %llu "
        "IMU-propagated (lag p50 %.1f ms, p99 %.1f ms, max %.1f ms), %llu stepped down\n",
        static_cast<unsigned long long>(gw.keyframes_handed),
        static_cast<unsigned long long>(gw.worker_epochs), gw.solve_p50_ms, gw.solve_p99_ms,
        gw.solve_max_ms, static_cast<unsigned long long>(gw.late_results),
        static_cast<unsigned long long>(gw.no_slot_epochs),
        static_cast<unsigned long long>(gw.epochs_own),
        static_cast<unsigned long long>(gw.epochs_propagated), gw.lag_p50_ms, gw.lag_p99_ms,
        gw.lag_max_ms, static_cast<unsigned long long>(gw.epochs_stepped_down));
  }
  std::printf("  ladder use:");
  for (std::size_t i = 0; i < s.step_used.size(); ++i) {
    std::printf(" step%zu=%llu", i, static_cast<unsigned long long>(s.step_used[i]));
  }
  std::printf("\n");
  for (const std::string& w : s.warnings) std::printf("  note: %s\n", w.c_str());
  const bool met = l.count() > 0 && l.percentile_ms(99) - latency_ms <= 10.0;
  std::printf("  target p99 - L <= 10 ms: %s\n", met ? "met" : "NOT met");
  return 0;
}
