// canyond: the positioning daemon. This release runs the GNSS replay pipeline (HIL bench / CI);
// live drivers, DDS and CAN publishers plug into the same estimator thread.
#include <systemd/sd-daemon.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "core/gnss/spp.h"
#include "daemon/replay_pipeline.h"

namespace {

void notify_ready(void* /*user*/) {
  // No-op outside systemd (NOTIFY_SOCKET unset).
  sd_notify(0, "READY=1\nSTATUS=estimating (wls)");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"canyond - positioning daemon for urban canyons"};
  canyon::ReplayOptions replay;
  std::string out_path = "-";
  app.add_option("--replay", replay.obs_path, "Replay a RINEX observation file (.gz accepted)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--nav", replay.nav_paths, "Broadcast navigation file(s)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--speed", replay.speed, "Replay speed: 0 = as fast as possible, 1 = real time")
      ->check(CLI::Range(0.0, 100.0))
      ->capture_default_str();
  app.add_option("--queue", replay.queue_capacity, "Epoch queue capacity")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--nmea-out", out_path, "Where to publish NMEA ('-' = stdout)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  std::FILE* out = stdout;
  if (out_path != "-") {
    out = std::fopen(out_path.c_str(), "wb");
    if (out == nullptr) {
      std::fprintf(stderr, "canyond: cannot write %s\n", out_path.c_str());
      return 1;
    }
  }
  canyon::WlsStage stage{canyon::SppOptions{}};
  canyon::PipelineCounters counters;
  const auto result = canyon::run_replay(replay, &stage, out, &counters, &notify_ready, nullptr);
  sd_notify(0, "STOPPING=1");
  if (out != stdout) std::fclose(out);
  std::fprintf(stderr,
               "canyond: %llu epochs read, %llu dropped (queue full), %llu processed, %llu "
               "solutions, %llu without solution, max processing %.3f ms\n",
               static_cast<unsigned long long>(counters.epochs_read.load()),
               static_cast<unsigned long long>(counters.epochs_dropped.load()),
               static_cast<unsigned long long>(counters.epochs_processed.load()),
               static_cast<unsigned long long>(counters.solutions.load()),
               static_cast<unsigned long long>(counters.no_solution.load()),
               static_cast<double>(counters.max_processing_ns.load()) * 1e-6);
  if (!result) {
    std::fprintf(stderr, "canyond: %s\n", result.error().message.c_str());
    return 1;
  }
  return 0;
}
