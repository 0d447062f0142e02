// Logging set-up (journald priority prefix, level check) and the estimator-loop rate limiter.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "config/logging.h"

namespace canyon {
namespace {

constexpr std::int64_t kSecond = 1'000'000'000;

TEST(RateLimiter, BurstThenSteadyRateAndSuppressedCount) {
  RateLimiter limiter(/*per_s=*/2.0, /*burst=*/3);
  int allowed = 0;
  for (int i = 0; i < 10; ++i) allowed += limiter.allow(0) ? 1 : 0;
  EXPECT_EQ(allowed, 3);  // the burst, then nothing within the same instant
  EXPECT_EQ(limiter.take_suppressed(), 7u);
  EXPECT_EQ(limiter.take_suppressed(), 0u);
  // 2 per second: after 0.5 s exactly one more.
  EXPECT_TRUE(limiter.allow(kSecond / 2));
  EXPECT_FALSE(limiter.allow(kSecond / 2 + 1));
  // A long quiet spell refills only up to the burst.
  allowed = 0;
  for (int i = 0; i < 10; ++i) allowed += limiter.allow(100 * kSecond) ? 1 : 0;
  EXPECT_EQ(allowed, 3);
  // A clock going backwards refills nothing.
  EXPECT_FALSE(limiter.allow(kSecond));
}

TEST(RateLimiter, OneMessagePerSecondOverTenSecondsOfTenHertzEvents) {
  RateLimiter limiter(1.0, 1);
  int allowed = 0;
  for (int i = 0; i < 100; ++i) allowed += limiter.allow(i * kSecond / 10) ? 1 : 0;
  EXPECT_EQ(allowed, 10);  // t = 0, 1, ..., 9 s
}

// Captures what the process writes to stderr while `fn` runs.
template <typename Fn>
std::string capture_stderr(Fn fn) {
  std::fflush(stderr);
  char path[] = "/tmp/canyon_log_XXXXXX";
  const int fd = mkstemp(path);
  const int saved = dup(STDERR_FILENO);
  dup2(fd, STDERR_FILENO);
  fn();
  std::fflush(stderr);
  dup2(saved, STDERR_FILENO);
  close(saved);
  std::string text;
  if (std::FILE* f = std::fopen(path, "rb")) {
    char buf[4096];
    std::size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof(buf), f)) > 0) text.append(buf, n);
    std::fclose(f);
  }
  close(fd);
  unlink(path);
  return text;
}

TEST(Logging, JournaldGetsSyslogPrioritiesAndNoColours) {
  setenv("JOURNAL_STREAM", "8:1234", 1);
  const std::string text = capture_stderr([] {
    LoggingOptions o;
    o.level = "debug";
    ASSERT_TRUE(setup_logging(o).ok());
    spdlog::warn("late input {}", 3);
    spdlog::debug("detail");
    spdlog::trace("hidden");
    spdlog::default_logger()->flush();
  });
  unsetenv("JOURNAL_STREAM");
  EXPECT_EQ(text, "<4>late input 3\n<7>detail\n");
}

TEST(Logging, LimitedMacroReportsSuppressedMessages) {
  unsetenv("JOURNAL_STREAM");
  const std::string text = capture_stderr([] {
    LoggingOptions o;
    ASSERT_TRUE(setup_logging(o).ok());
    spdlog::default_logger()->set_pattern("%v");
    RateLimiter limiter(1.0, 1);
    for (int i = 0; i < 5; ++i) CANYON_LOG_LIMITED(limiter, i * kSecond / 4, warn, "late {}", i);
    CANYON_LOG_LIMITED(limiter, 2 * kSecond, warn, "late {}", 9);
    spdlog::default_logger()->flush();
  });
  // t = 0 logs; 0.25..0.75 s are suppressed (3); t = 1 s logs with the count; then t = 2 s.
  EXPECT_EQ(text, "late 0\n(3 similar messages suppressed)\nlate 4\nlate 9\n");
}

TEST(Logging, RejectsUnknownLevel) {
  LoggingOptions o;
  o.level = "loud";
  const auto r = setup_logging(o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("logging.level: 'loud'"), std::string::npos);
}

}  // namespace
}  // namespace canyon
