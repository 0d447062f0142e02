// A Google Benchmark main that also checks a time target: every benchmark's real time per
// iteration must stay under --max-s=S (default 0.5 s), else the exit status is 1 (the resync
// floods of bench_rtcm3 and bench_ubx_resync: 9 MiB of adversarial bytes each).
#pragma once

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

namespace canyon::bench {

// Keeps each run's real time per iteration (ms) for the target check.
class TimeReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      if (!r.error_occurred) {
        ms_[r.run_name.function_name] = r.GetAdjustedRealTime();
      } else {
        failed_ = true;
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }
  std::map<std::string, double> ms_;
  bool failed_ = false;
};

// `what`: the unit of one iteration in the message ("per 9 MiB").
inline int run_with_time_target(int argc, char** argv, const char* what) {
  double max_s = 0.5;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strncmp(argv[i], "--max-s=", 8) == 0) {
      max_s = std::atof(argv[i] + 8);
    } else {
      args.push_back(argv[i]);
    }
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  TimeReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  int rc = reporter.failed_ ? 1 : 0;
  for (const auto& [name, ms] : reporter.ms_) {
    if (ms / 1e3 > max_s) {
      std::fprintf(stderr, "%s: %.3f s %s, above the %.3f s target\n", name.c_str(), ms / 1e3, what,
                   max_s);
      rc = 1;
    }
  }
  benchmark::Shutdown();
  return rc;
}

}  // namespace canyon::bench
