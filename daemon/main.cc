// canyond: the positioning daemon. Live sources from /etc/canyon/canyond.yaml, or a recorded
// drive with --replay DIR, through the runtime's threads to the DDS, CAN, NMEA and JSON outputs.
#include <signal.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include "config/canyond_config.h"
#include "config/config_paths.h"
#include "config/logging.h"
#include "daemon/canyond_app.h"
#include "daemon/runtime/time_base.h"
#include "daemon/sd_notify.h"
#include "daemon/watchdog.h"

namespace {

volatile sig_atomic_t g_stop_signal = 0;

// The configuration's text again, for the line numbers of its paths ("" if it cannot be read:
// the findings then carry no line).
std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}
volatile sig_atomic_t g_hup = 0;

void on_stop_signal(int sig) { g_stop_signal = sig; }
void on_hup(int /*sig*/) { g_hup = 1; }

void install_handlers() {
  struct sigaction sa {};
  sigemptyset(&sa.sa_mask);
  sa.sa_handler = on_stop_signal;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  sa.sa_handler = on_hup;
  sigaction(SIGHUP, &sa, nullptr);
  // A TCP NMEA client that goes away must not kill the daemon.
  sa.sa_handler = SIG_IGN;
  sigaction(SIGPIPE, &sa, nullptr);
}

int run_canyond(int argc, char** argv) {
  CLI::App app{"canyond - positioning daemon for urban canyons"};
  std::string config_path;
  std::string check_config_path;
  canyon::CanyondArgs args;
  bool realtime = false;
  bool fast = false;
  app.add_option("--config", config_path, "Configuration (/etc/canyon/canyond.yaml)")
      ->check(CLI::ExistingFile);
  app.add_option("--check-config", check_config_path,
                 "Validate a configuration, print the effective values and exit");
  app.add_option("--replay", args.replay_dir,
                 "Replay a recorded drive: a folder with rover.obs + nav (+ lidar.pcap, "
                 "imu.xbus) from `canyon sim`, or `canyon record` streams")
      ->check(CLI::ExistingDirectory);
  auto* rt_flag =
      app.add_flag("--realtime", realtime, "Replay paced by the recorded receive times (HIL)");
  app.add_flag("--fast", fast, "Replay as fast as possible, deterministic (the default)")
      ->excludes(rt_flag);
  app.add_option("--speed", args.speed, "--realtime pace: 2 = twice as fast as recorded")
      ->check(CLI::Range(0.01, 1000.0))
      ->capture_default_str();
  // Test aid for the systemd watchdog tests: the top rung hangs for --debug-stall-ms once.
  app.add_option("--debug-stall-after", args.debug_stall_after,
                 "TEST AID: block the estimator before the N-th epoch (0 = never)");
  app.add_option("--debug-stall-ms", args.debug_stall_ms, "TEST AID: how long it blocks")
      ->check(CLI::Range(1, 600000))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  args.replay_mode =
      realtime ? canyon::runtime::RunMode::kRealtime : canyon::runtime::RunMode::kFast;

  if (!check_config_path.empty()) {
    const auto checked = canyon::load_daemon_config(check_config_path);
    if (!checked) {
      std::fprintf(stderr, "canyond: %s\n", checked.error().message.c_str());
      return 2;
    }
    // Every file and device the configuration names, as this user sees them.
    int path_errors = 0;
    for (const auto& f :
         canyon::check_config_paths(*checked, read_text(check_config_path), check_config_path)) {
      std::fprintf(stderr, "canyond: %s%s\n", f.error ? "" : "warning: ", f.message.c_str());
      path_errors += f.error ? 1 : 0;
    }
    if (path_errors > 0) return 2;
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
  install_handlers();
  spdlog::debug("effective configuration:\n{}", canyon::format_daemon_config(config));
  if (!config_path.empty() && args.replay_dir.empty()) {
    // What --check-config would report, in the log. Start-up does not stop here: a missing or
    // unreadable file fails where it is opened, with its own message; a readable password
    // file with a too open mode is logged as an error and used.
    for (const auto& f : canyon::check_config_paths(config, read_text(config_path), config_path)) {
      if (f.error) {
        spdlog::error("{}", f.message);
      } else {
        spdlog::warn("{}", f.message);
      }
    }
  }

  canyon::ServiceNotifier notifier;
  // The supervisor reads this copy of the estimator heartbeat, refreshed by the loop below; it
  // pings during start-up (loading navigation data, opening sources) and, once ready, only while
  // the estimator itself advances.
  std::atomic<std::uint64_t> heartbeat{0};
  std::unique_ptr<canyon::Canyond> daemon;
  canyon::WatchdogSupervisor supervisor(&notifier, &heartbeat, [&daemon] {
    return daemon ? daemon->status_text() : std::string("starting");
  });
  supervisor.start();

  auto created = canyon::Canyond::create(config, args);
  if (!created) {
    spdlog::error("{}", created.error().message);
    supervisor.stop();
    notifier.stopping();
    return 1;
  }
  daemon = std::move(created).value();
  spdlog::info("canyond: {}", daemon->description());
  if (auto ok = daemon->start(); !ok) {
    spdlog::error("{}", ok.error().message);
    supervisor.stop();
    notifier.stopping();
    return 1;
  }
  bool ready = false;
  int stop_signal = 0;
  while (!daemon->finished()) {
    heartbeat.store(daemon->runtime().heartbeat(), std::memory_order_relaxed);
    if (!ready && daemon->runtime().epochs() > 0) {
      // Sources are open (start() succeeded) and the first epoch is processed.
      ready = true;
      notifier.ready(daemon->status_text());
      supervisor.mark_ready();
    }
    if (g_hup != 0) {
      g_hup = 0;
      daemon->request_reopen();
      spdlog::info("SIGHUP: reopening the output files");
    }
    if (g_stop_signal != 0 && stop_signal == 0) {
      stop_signal = g_stop_signal;
      spdlog::info("signal {}: stopping", stop_signal);
      supervisor.stop();  // STOPPING=1 is the last message the service manager gets
      notifier.stopping();
      daemon->request_stop();
    }
    canyon::runtime::sleep_until_mono_ns(canyon::runtime::mono_now_ns() + 20'000'000, nullptr);
  }
  daemon->wait();
  if (!ready && daemon->runtime().epochs() > 0 && stop_signal == 0) {
    notifier.ready(daemon->status_text());  // a replay shorter than one loop turn
  }
  supervisor.stop();
  if (stop_signal == 0) notifier.stopping();
  const std::string report = daemon->report();
  std::fputs(report.c_str(), stderr);
  // A replay input used up to its damage (the log names where it stopped) exits 3, as
  // `canyon decode` and `canyon solve` do for the same files.
  std::uint64_t damaged = 0;
  for (const auto& c : daemon->runtime().summary().channels) damaged += c.damaged_inputs;
  if (damaged > 0) {
    std::fprintf(stderr, "canyond: %llu replay input(s) damaged: published what came before\n",
                 static_cast<unsigned long long>(damaged));
    return 3;
  }
  return 0;
}

}  // namespace

// Start-up may throw (allocation, the logging back end); the running daemon does not. A throw
// ends the process with a message and status 1 instead of std::terminate's abort, so systemd
// logs the reason and applies Restart= instead of collecting a core dump.
int main(int argc, char** argv) {
  try {
    return run_canyond(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "canyond: fatal: %s\n", e.what());
  } catch (...) {
    std::fprintf(stderr, "canyond: fatal: unknown exception\n");
  }
  return 1;
}
