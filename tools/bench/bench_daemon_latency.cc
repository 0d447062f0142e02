// End-to-end latency of the daemon runtime in a real-time replay: from the last input byte of a
// GNSS epoch (its receive stamp) to its publication at the sink, p50/p99, and CPU use.
//
//   bench_daemon_latency [seconds=120] [latency_ms=0] [rate_hz=50] [speed=1]
//
// Replays the UrbanNav HK rover RINEX (+ HKSC nav) and the HDL-32E pcap through the same
// sources -> queues -> estimator -> publisher path canyond runs, at real time.
#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <string>
#include <vector>

#include "core/gnss/spp.h"
#include "daemon/runtime/runtime.h"
#include "drivers/io/pcap_source.h"
#include "drivers/io/rinex_files.h"

namespace {

using canyon::runtime::mono_now_ns;

// Latency of each fix measured where a publisher would put it on the wire.
class LatencySink final : public canyon::runtime::OutputSink {
 public:
  LatencySink() { latency_ns.reserve(1 << 16); }
  void on_solution(const canyon::runtime::PublishedSolution& s) override {
    const std::int64_t now = mono_now_ns();
    if (s.kind == canyon::runtime::OutputKind::kFix) {
      latency_ns.push_back(now - s.rx_mono_ns);
      beyond_l_ns.push_back(now - s.due_mono_ns);
    } else {
      ++other;
    }
  }
  void on_health(const canyon::runtime::HealthSnapshot& /*h*/) override { ++health; }
  std::vector<std::int64_t> latency_ns, beyond_l_ns;
  std::uint64_t other = 0, health = 0;
};

double pct_ms(std::vector<std::int64_t> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::min<double>(
      static_cast<double>(v.size()) - 1, std::ceil(p / 100.0 * static_cast<double>(v.size())) - 1));
  return static_cast<double>(v[i]) * 1e-6;
}

double cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 120.0;
  const double latency_ms = argc > 2 ? std::atof(argv[2]) : 0.0;
  const double rate_hz = argc > 3 ? std::atof(argv[3]) : 50.0;
  const double speed = argc > 4 ? std::atof(argv[4]) : 1.0;
  const std::string data = CANYON_SHARED_DATA;
  const std::string obs = data + "/urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  const std::string pcap = data + "/velodyne_pcap/sample_velodyne_hdl32.pcap";
  if (!std::filesystem::exists(obs)) {
    std::fprintf(stderr, "bench_daemon_latency: %s not found\n", obs.c_str());
    return 1;
  }
  auto nav = canyon::load_nav_files({data + "/urbannav_hk_20190428_tst/hksc1180.19n",
                                     data + "/urbannav_hk_20190428_tst/hksc1180.19b"});
  if (!nav) {
    std::fprintf(stderr, "bench_daemon_latency: %s\n", nav.error().message.c_str());
    return 1;
  }

  namespace rt = canyon::runtime;
  rt::RuntimeOptions options;
  options.mode = rt::RunMode::kRealtime;
  options.realtime_speed = speed;
  options.estimator.latency_ns = static_cast<std::int64_t>(latency_ms * 1e6);
  options.estimator.output_rate_hz = rate_hz;
  // Best effort, as on the vehicle: warnings when not permitted.
  options.estimator_thread.fifo_priority = 50;
  options.source_threads.fifo_priority = 40;
  options.publisher_thread.fifo_priority = 45;  // the sink call is part of the latency
  rt::Runtime runtime(options);
  runtime.set_navigation(std::move(nav).value());
  rt::ChannelOptions gnss;
  gnss.name = "rinex";
  auto rinex = std::make_unique<rt::RinexObsWorker>(obs, runtime.add_channel(gnss), runtime.clock(),
                                                    runtime.stop_flag());
  if (auto ok = rinex->prepare(); !ok) {
    std::fprintf(stderr, "bench_daemon_latency: %s\n", ok.error().message.c_str());
    return 1;
  }
  canyon::WlsStage wls{canyon::SppOptions{}};
  wls.set_initial_position(rinex->header().approx_pos_m);
  runtime.add_worker(std::move(rinex));
  if (std::filesystem::exists(pcap)) {
    // The pcap has other dates than the RINEX: in a paced replay it is delivered at once at the
    // start (as a burst of scans), which loads the queues while the first epochs are processed.
    rt::ChannelOptions lidar;
    lidar.name = "velodyne";
    lidar.kind = rt::ChannelKind::kLidar;
    lidar.queue_capacity = 8;
    canyon::PcapSourceOptions po;
    po.path = pcap;
    rt::SourceTiming timing;
    timing.chunk_clock = rt::ChunkClock::kUnixUtc;
    runtime.add_byte_source(std::make_unique<canyon::PcapSource>(po), runtime.add_channel(lidar),
                            rt::DecoderKind::kVelodyne, timing);
  }
  runtime.set_ladder({rt::LadderStep{&wls, nullptr, {}}});
  LatencySink sink;
  runtime.add_sink(&sink);

  const double cpu0 = cpu_s();
  const std::int64_t wall0 = mono_now_ns();
  if (auto ok = runtime.start(); !ok) {
    std::fprintf(stderr, "bench_daemon_latency: %s\n", ok.error().message.c_str());
    return 1;
  }
  while (!runtime.finished() && static_cast<double>(mono_now_ns() - wall0) * 1e-9 < seconds) {
    rt::sleep_until_mono_ns(mono_now_ns() + 100'000'000, nullptr);
  }
  runtime.request_stop();
  runtime.wait();
  const double wall_s = static_cast<double>(mono_now_ns() - wall0) * 1e-9;
  const double cpu = cpu_s() - cpu0;
  const rt::RuntimeSummary s = runtime.summary();

  std::printf(
      "bench_daemon_latency: real-time replay %.1f s (speed %.1f), L = %.1f ms, "
      "%.0f Hz predicted output\n",
      wall_s, speed, latency_ms, rate_hz);
  std::printf("  fixes %zu, other outputs %llu, epochs %llu, deadline misses %llu, drops %llu\n",
              sink.latency_ns.size(), static_cast<unsigned long long>(sink.other),
              static_cast<unsigned long long>(s.epochs),
              static_cast<unsigned long long>(s.deadline_misses),
              static_cast<unsigned long long>(s.publish_drops));
  std::printf("  last input byte -> sink: p50 %.3f ms, p99 %.3f ms, max %.3f ms\n",
              pct_ms(sink.latency_ns, 50), pct_ms(sink.latency_ns, 99),
              pct_ms(sink.latency_ns, 100));
  std::printf("  beyond t + L:            p50 %.3f ms, p99 %.3f ms\n", pct_ms(sink.beyond_l_ns, 50),
              pct_ms(sink.beyond_l_ns, 99));
  std::printf("  estimator processing:    p50 %.3f ms, p99 %.3f ms, max %.3f ms\n",
              s.processing_p50_ms, s.processing_p99_ms, s.processing_max_ms);
  std::printf("  CPU %.2f s over %.1f s wall = %.1f %% of one core\n", cpu, wall_s,
              100.0 * cpu / wall_s);
  for (const std::string& w : s.warnings) std::printf("  note: %s\n", w.c_str());
  const bool ok = pct_ms(sink.latency_ns, 99) - latency_ms <= 10.0;
  std::printf("  target p99 - L <= 10 ms: %s\n", ok ? "met" : "NOT met");
  return 0;
}
