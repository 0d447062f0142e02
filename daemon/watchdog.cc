// Watchdog supervisor thread and the heartbeat gate it applies.
#include "daemon/watchdog.h"

#include <spdlog/spdlog.h>

#include <chrono>

namespace canyon {

bool WatchdogGate::should_ping(std::uint64_t heartbeat, bool ready) {
  const bool advanced = !have_last_ || heartbeat != last_;
  have_last_ = true;
  last_ = heartbeat;
  if (!ready || advanced) return true;
  ++withheld_;
  return false;
}

WatchdogSupervisor::WatchdogSupervisor(ServiceNotifier* notifier,
                                       const std::atomic<std::uint64_t>* heartbeat,
                                       std::function<std::string()> status_text)
    : notifier_(notifier), heartbeat_(heartbeat), status_text_(std::move(status_text)) {
  const std::int64_t wd = notifier_->watchdog_interval_ns();
  // Half the interval (sd_watchdog_enabled(3)'s advice); 1 s STATUS= refresh without watchdog.
  period_ns_ = wd > 0 ? wd / 2 : 1'000'000'000;
}

WatchdogSupervisor::~WatchdogSupervisor() { stop(); }

void WatchdogSupervisor::start() {
  if (!notifier_->enabled() || thread_.joinable()) return;
  thread_ = std::thread([this] { run(); });
}

void WatchdogSupervisor::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void WatchdogSupervisor::run() {
  WatchdogGate gate;
  std::string last_status;
  const bool watchdog = notifier_->watchdog_interval_ns() > 0;
  auto next = std::chrono::steady_clock::now();
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    next += std::chrono::nanoseconds(period_ns_);
    if (wake_.wait_until(lock, next, [this] { return stop_; })) break;
    const bool ready = ready_.load();
    if (watchdog) {
      if (gate.should_ping(heartbeat_->load(std::memory_order_relaxed), ready)) {
        notifier_->watchdog();
        pings_.fetch_add(1);
      } else {
        withheld_.store(gate.withheld());
        // Once per stalled check: the journal shows why systemd is about to restart us.
        spdlog::warn("estimator heartbeat stalled at {}: WATCHDOG=1 withheld", heartbeat_->load());
      }
    }
    if (status_text_ && ready) {
      std::string text = status_text_();
      if (text != last_status) {
        notifier_->status(text);
        last_status = std::move(text);
      }
    }
  }
}

void StallAfterStage::process(const EpochContext& ctx, PositionSolution* out) {
  if (++epochs_ == stall_after_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(stall_ms_));
  }
  inner_->process(ctx, out);
}

}  // namespace canyon
