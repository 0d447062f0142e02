// canyond: the positioning daemon. This release runs the GNSS replay pipeline (HIL bench / CI);
// live drivers, DDS and CAN publishers plug into the same estimator thread.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "config/canyond_config.h"
#include "config/logging.h"
#include "core/gnss/spp.h"
#include "daemon/replay_pipeline.h"
#include "daemon/sd_notify.h"
#include "daemon/watchdog.h"

namespace {

struct ServiceHooks {
  canyon::ServiceNotifier* notifier;
  canyon::WatchdogSupervisor* supervisor;
};

// Runs on the estimator thread once the first epoch is processed: the daemon is ready.
void notify_ready(void* user) {
  auto* hooks = static_cast<ServiceHooks*>(user);
  hooks->notifier->ready("estimating (wls), first epoch processed");
  hooks->supervisor->mark_ready();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"canyond - positioning daemon for urban canyons"};
  canyon::ReplayOptions replay;
  std::string out_path = "-";
  std::string config_path;
  std::string check_config_path;
  std::uint64_t stall_after = 0;
  int stall_ms = 3000;
  app.add_option("--config", config_path, "Configuration (/etc/canyon/canyond.yaml)")
      ->check(CLI::ExistingFile);
  app.add_option("--check-config", check_config_path,
                 "Validate a configuration, print the effective values and exit");
  app.add_option("--replay", replay.obs_path, "Replay a RINEX observation file (.gz accepted)")
      ->check(CLI::ExistingFile);
  app.add_option("--nav", replay.nav_paths, "Broadcast navigation file(s)")
      ->check(CLI::ExistingFile);
  app.add_option("--speed", replay.speed, "Replay speed: 0 = as fast as possible, 1 = real time")
      ->check(CLI::Range(0.0, 100.0))
      ->capture_default_str();
  app.add_option("--queue", replay.queue_capacity, "Epoch queue capacity")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--nmea-out", out_path, "Where to publish NMEA ('-' = stdout)")
      ->capture_default_str();
  // Test aid for the systemd watchdog tests: the estimator hangs for --debug-stall-ms once.
  app.add_option("--debug-stall-after", stall_after,
                 "TEST AID: block the estimator before the N-th epoch (0 = never)");
  app.add_option("--debug-stall-ms", stall_ms, "TEST AID: how long the estimator blocks")
      ->check(CLI::Range(1, 600000))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  if (!check_config_path.empty()) {
    const auto checked = canyon::load_daemon_config(check_config_path);
    if (!checked) {
      std::fprintf(stderr, "canyond: %s\n", checked.error().message.c_str());
      return 2;
    }
    const std::string text = canyon::format_daemon_config(*checked);
    std::fwrite(text.data(), 1, text.size(), stdout);
    return 0;
  }
  canyon::DaemonConfig config;
  if (!config_path.empty()) {
    auto loaded = canyon::load_daemon_config(config_path);
    if (!loaded) {
      std::fprintf(stderr, "canyond: %s\n", loaded.error().message.c_str());
      return 2;
    }
    config = std::move(loaded).value();
  }
  if (auto logging = canyon::setup_logging(config.logging); !logging) {
    std::fprintf(stderr, "canyond: %s\n", logging.error().message.c_str());
    return 2;
  }
  spdlog::debug("effective configuration:\n{}", canyon::format_daemon_config(config));
  if (replay.obs_path.empty() || replay.nav_paths.empty()) {
    // The live driver threads are not wired into canyond yet; only the replay runs.
    std::fprintf(stderr, "canyond: this build runs replays only: give --replay OBS --nav NAV\n");
    return 2;
  }

  std::FILE* out = stdout;
  if (out_path != "-") {
    out = std::fopen(out_path.c_str(), "wb");
    if (out == nullptr) {
      std::fprintf(stderr, "canyond: cannot write %s\n", out_path.c_str());
      return 1;
    }
  }
  canyon::WlsStage wls{canyon::SppOptions{}};
  canyon::StallAfterStage stalling(&wls, stall_after, stall_ms);
  canyon::EstimatorStage* stage = stall_after > 0 ? static_cast<canyon::EstimatorStage*>(&stalling)
                                                  : static_cast<canyon::EstimatorStage*>(&wls);
  canyon::PipelineCounters counters;
  canyon::ServiceNotifier notifier;
  canyon::WatchdogSupervisor supervisor(&notifier, &counters.epochs_processed, [&counters] {
    return "estimating (wls): " + std::to_string(counters.solutions.load()) + " fixes in " +
           std::to_string(counters.epochs_processed.load()) + " epochs";
  });
  supervisor.start();
  ServiceHooks hooks{&notifier, &supervisor};
  const auto result = canyon::run_replay(replay, stage, out, &counters, &notify_ready, &hooks);
  supervisor.stop();
  notifier.stopping();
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
