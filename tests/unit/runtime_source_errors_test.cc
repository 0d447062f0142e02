// ByteSourceWorker's handling of a failing source: the source's own retry time is respected
// (not a fixed 500 ms), each failure kind is logged once and then at most once per interval with
// its count, and the newest error is the channel's last error (for Health).
#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon/runtime/sources.h"

namespace canyon::runtime {
namespace {

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Never opens; alternates between the given failure messages; after a failure asks for
// `retry_ms` before the next attempt (0: no back-off of its own). Records when it was tried.
class FailingSource final : public ByteSource {
 public:
  FailingSource(std::vector<std::string> messages, int retry_ms)
      : messages_(std::move(messages)), retry_ms_(retry_ms) {}
  Result<bool> open() override {
    const std::lock_guard<std::mutex> lock(mu_);
    attempts_.push_back(now_ns());
    next_ns_ = attempts_.back() + std::int64_t{retry_ms_} * 1'000'000;
    return Error{messages_[(attempts_.size() - 1) % messages_.size()]};
  }
  ReadStatus read(std::span<std::byte>, int, RxChunk*) override { return ReadStatus::kError; }
  void close() override {}
  std::string describe() const override { return "fake"; }
  std::string last_error() const override { return {}; }
  std::int64_t ms_until_retry() const override {
    const std::lock_guard<std::mutex> lock(mu_);
    const std::int64_t d = next_ns_ - now_ns();
    return d > 0 ? (d + 999'999) / 1'000'000 : 0;
  }
  std::vector<std::int64_t> attempts() const {
    const std::lock_guard<std::mutex> lock(mu_);
    return attempts_;
  }

 private:
  std::vector<std::string> messages_;
  int retry_ms_;
  mutable std::mutex mu_;
  std::vector<std::int64_t> attempts_;
  std::int64_t next_ns_ = 0;
};

struct WorkerRun {
  std::vector<std::int64_t> attempts;
  std::vector<std::string> log;
  std::string last_error;
};

WorkerRun run_for(std::vector<std::string> messages, int retry_ms, ByteWorkerOptions options,
                  std::chrono::milliseconds duration) {
  std::ostringstream captured;
  auto previous = spdlog::default_logger();
  auto logger = std::make_shared<spdlog::logger>(
      "capture", std::make_shared<spdlog::sinks::ostream_sink_mt>(captured));
  logger->set_pattern("%l %v");
  spdlog::set_default_logger(logger);

  std::atomic<bool> stop{false};
  moodycamel::spsc_sema::LightweightSemaphore wake;
  SourceChannel channel({"rtcm3", ChannelKind::kGnssBase, 8}, &wake, false, &stop);
  ReplayClock clock(RunMode::kLive, 1.0, &stop);
  auto source = std::make_unique<FailingSource>(std::move(messages), retry_ms);
  FailingSource* src = source.get();
  ByteSourceWorker worker(std::move(source), &channel, &clock, SourceTiming{}, &stop, options);
  worker.set_decoder(std::make_unique<Rtcm3StreamDecoder>(worker.stamper(), GnssTime{}));
  EXPECT_TRUE(worker.prepare().ok());
  std::thread t([&worker] { worker.run(); });
  std::this_thread::sleep_for(duration);
  stop = true;
  t.join();
  spdlog::set_default_logger(previous);

  WorkerRun r;
  r.attempts = src->attempts();
  std::istringstream lines(captured.str());
  for (std::string l; std::getline(lines, l);) r.log.push_back(l);
  std::array<char, 96> last{};
  channel.last_error().copy_to(last.data(), last.size());
  r.last_error = last.data();
  return r;
}

TEST(SourceErrors, TheSourcesOwnBackoffIsRespected) {
  // 150 ms asked by the source: about 13 attempts in 2 s (a fixed 500 ms would give 4-5).
  const WorkerRun r = run_for({"boom"}, 150, ByteWorkerOptions{}, std::chrono::milliseconds(2000));
  ASSERT_GE(r.attempts.size(), 10u);
  EXPECT_LE(r.attempts.size(), 15u);
  for (std::size_t k = 1; k < r.attempts.size(); ++k) {
    const double gap_ms = static_cast<double>(r.attempts[k] - r.attempts[k - 1]) * 1e-6;
    EXPECT_GE(gap_ms, 149.0) << k;
    EXPECT_LE(gap_ms, 260.0) << k;
  }
}

TEST(SourceErrors, WithoutItsOwnBackoffTheReopenDelayIsUsed) {
  ByteWorkerOptions o;
  o.reopen_delay_ms = 100;
  const WorkerRun r = run_for({"boom"}, 0, o, std::chrono::milliseconds(1000));
  EXPECT_GE(r.attempts.size(), 8u);
  EXPECT_LE(r.attempts.size(), 11u);
}

TEST(SourceErrors, EachKindLoggedOnceThenAtMostPerIntervalWithItsCount) {
  ByteWorkerOptions o;
  o.reopen_delay_ms = 20;
  o.error_log_interval_s = 1;
  // Two kinds of failure alternating, one attempt every ~20 ms, for 2.5 s.
  const WorkerRun r = run_for({"fake: 401 Unauthorized", "fake: connection reset by the caster"}, 0,
                              o, std::chrono::milliseconds(2500));
  ASSERT_GE(r.attempts.size(), 60u);
  int first_401 = 0, repeat_401 = 0, first_reset = 0, repeat_reset = 0;
  std::string repeat_line;
  for (const std::string& l : r.log) {
    ASSERT_EQ(l.rfind("warning ", 0), 0u) << l;
    const bool is_401 = l.find("401 Unauthorized") != std::string::npos;
    const bool repeat = l.find(" time(s) in the last 1 s, ") != std::string::npos;
    if (repeat) repeat_line = l;
    (is_401 ? (repeat ? repeat_401 : first_401) : (repeat ? repeat_reset : first_reset))++;
  }
  std::printf("[ rate limit ] %zu attempts, %zu log lines; a repeat: %s\n", r.attempts.size(),
              r.log.size(), repeat_line.c_str());
  EXPECT_EQ(first_401, 1);
  EXPECT_EQ(first_reset, 1);
  // One reminder per kind and second (at ~1 s and ~2 s), each with the count since the last.
  EXPECT_GE(repeat_401, 1);
  EXPECT_LE(repeat_401, 2);
  EXPECT_GE(repeat_reset, 1);
  EXPECT_LE(repeat_reset, 2);
  ASSERT_FALSE(repeat_line.empty());
  const int since = std::atoi(repeat_line.c_str() + repeat_line.find(" (") + 2);
  EXPECT_GE(since, 10) << repeat_line;  // ~25 attempts of a kind per second
  EXPECT_NE(repeat_line.find(" in all; retrying)"), std::string::npos) << repeat_line;
  // The newest error is the channel's last error.
  const std::string newest = r.attempts.size() % 2 == 1 ? "fake: 401 Unauthorized"
                                                        : "fake: connection reset by the caster";
  EXPECT_EQ(r.last_error, newest);
}

}  // namespace
}  // namespace canyon::runtime
