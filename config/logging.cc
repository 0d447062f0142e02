// spdlog set-up for canyond and the token-bucket rate limiter.
#include "config/logging.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>

#include "spdlog/pattern_formatter.h"
#include "spdlog/sinks/stdout_color_sinks.h"

namespace canyon {
namespace {

// journald reads a leading "<N>" on a stderr line as the syslog priority (SyslogLevelPrefix=).
class SyslogPriorityFlag final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm& /*tm*/,
              spdlog::memory_buf_t& dest) override {
    int prio = 6;  // info
    switch (msg.level) {
      case spdlog::level::trace:
      case spdlog::level::debug:
        prio = 7;
        break;
      case spdlog::level::info:
        prio = 6;
        break;
      case spdlog::level::warn:
        prio = 4;
        break;
      case spdlog::level::err:
        prio = 3;
        break;
      case spdlog::level::critical:
        prio = 2;
        break;
      default:
        break;
    }
    const char text[4] = {'<', static_cast<char>('0' + prio), '>', '\0'};
    dest.append(text, text + 3);
  }
  std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<SyslogPriorityFlag>();
  }
};

}  // namespace

Result<bool> setup_logging(const LoggingOptions& options) {
  const auto level = spdlog::level::from_str(options.level);
  if (level == spdlog::level::off && options.level != "off") {
    return Error{"logging.level: '" + options.level + "' is not a spdlog level"};
  }
  auto sink = std::make_shared<spdlog::sinks::stderr_color_sink_mt>(
      isatty(STDERR_FILENO) ? spdlog::color_mode::automatic : spdlog::color_mode::never);
  auto formatter = std::make_unique<spdlog::pattern_formatter>();
  if (std::getenv("JOURNAL_STREAM") != nullptr) {
    formatter->add_flag<SyslogPriorityFlag>('*').set_pattern("%*%v");
  } else {
    formatter->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
  }
  sink->set_formatter(std::move(formatter));
  auto logger = std::make_shared<spdlog::logger>("canyond", std::move(sink));
  logger->set_level(level);
  // Warnings and errors reach the journal at once; info may wait for the next flush.
  logger->flush_on(spdlog::level::warn);
  spdlog::set_default_logger(std::move(logger));
  return true;
}

RateLimiter::RateLimiter(double per_s, double burst)
    : cost_ns_(static_cast<std::int64_t>(1e9 / std::max(per_s, 1e-6))),
      capacity_ns_(cost_ns_ * static_cast<std::int64_t>(std::max(1.0, std::floor(burst)))),
      credit_ns_(capacity_ns_) {}

bool RateLimiter::allow(std::int64_t now_ns) {
  if (!started_) {
    started_ = true;
    last_ns_ = now_ns;
  }
  // A clock that goes backwards (replay restart) refills nothing rather than underflowing.
  const std::int64_t dt = std::max<std::int64_t>(0, now_ns - last_ns_);
  last_ns_ = std::max(last_ns_, now_ns);
  credit_ns_ = std::min(capacity_ns_, credit_ns_ + std::min(dt, capacity_ns_));
  if (credit_ns_ >= cost_ns_) {
    credit_ns_ -= cost_ns_;
    return true;
  }
  ++suppressed_;
  return false;
}

std::uint64_t RateLimiter::take_suppressed() {
  const std::uint64_t n = suppressed_;
  suppressed_ = 0;
  return n;
}

}  // namespace canyon
