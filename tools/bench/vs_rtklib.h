// Harness of the benchmarks that time `canyon solve` against an RTKLIB program on the same files.
//
// Both programs run as child processes on the same decompressed RINEX files in the same
// benchmark run, so the ratio is measured on one machine at one time. The wall-time ratio is
// the target; the children's CPU time is printed next to it because on a shared machine a short
// run's wall time also measures the neighbours.
#pragma once

#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "drivers/io/file_reader.h"

extern char** environ;

namespace canyon::bench {

inline std::filesystem::path work_dir() {
  static const std::filesystem::path dir = [] {
    std::filesystem::path d =
        std::filesystem::temp_directory_path() / ("canyon_bench_" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

// Decompresses an observation file once (as work_dir()/name.obs) so neither program pays for
// gzip.
inline std::string plain_obs(const std::string& gz, const std::string& name) {
  const std::filesystem::path out = work_dir() / (name + ".obs");
  if (!std::filesystem::exists(out)) {
    auto bytes = read_file(gz);
    if (!bytes) {
      std::fprintf(stderr, "%s\n", bytes.error().message.c_str());
      std::exit(2);
    }
    std::ofstream(out, std::ios::binary) << *bytes;
  }
  return out.string();
}

// CPU seconds (user + system) and runs of the children, per benchmark name.
inline std::map<std::string, std::pair<double, int>>& child_cpu() {
  static std::map<std::string, std::pair<double, int>> m;
  return m;
}

// Runs args (PATH lookup) with stdout/stderr to /dev/null; the exit status, -1 if it could not
// run or was killed.
inline int run_child(const std::vector<std::string>& args, const std::string& cpu_key) {
  std::vector<char*> argv;
  argv.reserve(args.size() + 1);
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return -1;
  int status = 0;
  struct rusage ru {};
  wait4(pid, &status, 0, &ru);
  auto& c = child_cpu()[cpu_key];
  c.first += ru.ru_utime.tv_sec + 1e-6 * ru.ru_utime.tv_usec + ru.ru_stime.tv_sec +
             1e-6 * ru.ru_stime.tv_usec;
  ++c.second;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// One data set of the comparison: the two command lines (built lazily: they may decompress).
struct Comparison {
  std::string name;
  std::string required_file;  // skipped with a message when missing (no shared data)
  std::function<std::vector<std::string>()> canyon_args;
  std::function<std::vector<std::string>()> rtklib_args;
};

// Collects the real time per iteration of every run to print the ratios at the end.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      if (!r.error_occurred && r.iterations > 0) {
        seconds_[r.run_name.function_name] = r.GetAdjustedRealTime() * 1e-3;  // reported in ms
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }
  std::map<std::string, double> seconds_;
};

// The benchmark program: registers canyon_solve/<name> and <rtklib>/<name> for every data set
// present, runs them, prints each wall-time ratio against --min-ratio=X (default 3) and the CPU
// ratio; non-zero exit when a ratio is below the target or a run failed.
inline int run_comparisons(int argc, char** argv, const char* program, const char* rtklib,
                           const std::vector<Comparison>& all) {
  double min_ratio = 3.0;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strncmp(argv[i], "--min-ratio=", 12) == 0) {
      min_ratio = std::atof(argv[i] + 12);
    } else {
      args.push_back(argv[i]);
    }
  }
  int n = static_cast<int>(args.size());
  std::vector<Comparison> sets;
  for (const auto& c : all) {
    if (!std::filesystem::exists(c.required_file)) {
      std::fprintf(stderr, "%s: skipping %s (not found: %s)\n", program, c.name.c_str(),
                   c.required_file.c_str());
      continue;
    }
    sets.push_back(c);
  }
  const std::string canyon_key = "canyon_solve/";
  const std::string rtklib_key = std::string(rtklib) + "/";
  for (const auto& c : sets) {
    const auto bm = [](benchmark::State& state, const std::string& key,
                       const std::function<std::vector<std::string>()>& make) {
      const std::vector<std::string> cmd = make();
      for (auto _ : state) {
        if (run_child(cmd, key) != 0) state.SkipWithError((cmd[0] + " failed").c_str());
      }
    };
    benchmark::RegisterBenchmark((canyon_key + c.name).c_str(), bm, canyon_key + c.name,
                                 c.canyon_args)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
    benchmark::RegisterBenchmark((rtklib_key + c.name).c_str(), bm, rtklib_key + c.name,
                                 c.rtklib_args)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  benchmark::Initialize(&n, args.data());
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  int rc = 0;
  for (const auto& c : sets) {
    const auto ct = reporter.seconds_.find(canyon_key + c.name);
    const auto rt = reporter.seconds_.find(rtklib_key + c.name);
    if (ct == reporter.seconds_.end() || rt == reporter.seconds_.end()) {
      std::printf("%-20s ratio unavailable (a run failed)\n", c.name.c_str());
      rc = 1;
      continue;
    }
    const double ratio = rt->second / ct->second;
    std::printf("%-20s canyon %.1f ms  %s %.1f ms  speed-up %.1fx (target >= %.1fx) %s\n",
                c.name.c_str(), ct->second * 1e3, rtklib, rt->second * 1e3, ratio, min_ratio,
                ratio >= min_ratio ? "OK" : "BELOW TARGET");
    if (ratio < min_ratio) rc = 1;
    const auto& cc = child_cpu()[canyon_key + c.name];
    const auto& rr = child_cpu()[rtklib_key + c.name];
    if (cc.second > 0 && rr.second > 0 && cc.first > 0.0) {
      const double c_cpu = cc.first / cc.second, r_cpu = rr.first / rr.second;
      std::printf("%-20s CPU time (user+sys): canyon %.1f ms  %s %.1f ms  ratio %.1fx\n",
                  c.name.c_str(), c_cpu * 1e3, rtklib, r_cpu * 1e3, r_cpu / c_cpu);
    }
  }
  std::filesystem::remove_all(work_dir());
  return rc;
}

}  // namespace canyon::bench
