// The systemd watchdog supervisor: WATCHDOG=1 only while the estimator heartbeat advances.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "core/estimator/stage.h"
#include "daemon/sd_notify.h"

namespace canyon {

// The decision alone (no clock, no thread), checked every half watchdog interval. Until the
// daemon is ready it always pings: start-up (loading navigation data, opening sources) is
// bounded by TimeoutStartSec=, not by the estimator. After READY=1 it pings only when the
// heartbeat differs from the previous check, so an estimator stuck for one whole check stops the
// pings and systemd restarts the service after WatchdogSec=. The heartbeat must therefore
// advance more often than every WatchdogSec/2 (the estimator ticks per epoch, >= 1 Hz).
class WatchdogGate {
 public:
  bool should_ping(std::uint64_t heartbeat, bool ready);
  std::uint64_t withheld() const { return withheld_; }

 private:
  bool have_last_ = false;
  std::uint64_t last_ = 0;
  std::uint64_t withheld_ = 0;
};

// A thread that applies WatchdogGate every interval/2 (from sd_watchdog_enabled) and keeps
// STATUS= current. Without a watchdog it still refreshes STATUS= at 1 Hz.
class WatchdogSupervisor {
 public:
  // `heartbeat` is advanced by the estimator thread (e.g. epochs processed). `status_text`
  // (optional) is called on the supervisor thread; STATUS= is sent when its text changes.
  WatchdogSupervisor(ServiceNotifier* notifier, const std::atomic<std::uint64_t>* heartbeat,
                     std::function<std::string()> status_text = {});
  ~WatchdogSupervisor();
  WatchdogSupervisor(const WatchdogSupervisor&) = delete;
  WatchdogSupervisor& operator=(const WatchdogSupervisor&) = delete;

  void start();
  // After READY=1: from now on pings need heartbeat progress.
  void mark_ready() { ready_ = true; }
  void stop();

  std::uint64_t pings() const { return pings_; }
  std::uint64_t withheld() const { return withheld_; }

 private:
  void run();

  ServiceNotifier* notifier_;
  const std::atomic<std::uint64_t>* heartbeat_;
  std::function<std::string()> status_text_;
  std::int64_t period_ns_ = 0;
  std::atomic<bool> ready_{false};
  std::atomic<std::uint64_t> pings_{0};
  std::atomic<std::uint64_t> withheld_{0};
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
  std::thread thread_;
};

// Test aid behind `canyond --debug-stall-after N`: passes epochs to the wrapped stage, and on the
// N-th epoch blocks for `stall_ms` before processing it, as a hung estimator would. Lets the
// service tests see WATCHDOG=1 stop and resume; never used otherwise.
class StallAfterStage final : public EstimatorStage {
 public:
  StallAfterStage(EstimatorStage* inner, std::uint64_t stall_after_epochs, int stall_ms)
      : inner_(inner), stall_after_(stall_after_epochs), stall_ms_(stall_ms) {}
  std::string_view name() const override { return inner_->name(); }
  void process(const EpochContext& ctx, PositionSolution* out) override;
  void reset() override { inner_->reset(); }
  bool predict(GnssTime t, const ImuSample* imu, PositionSolution* out,
               PredictionInfo* info) const override {
    return inner_->predict(t, imu, out, info);
  }

 private:
  EstimatorStage* inner_;
  std::uint64_t stall_after_;
  int stall_ms_;
  std::uint64_t epochs_ = 0;
};

}  // namespace canyon
