// End-to-end SPP speed: `canyon solve` against RTKLIB's `rnx2rtkp -p 0` on the same files.
//
// Both programs run as child processes on the same decompressed RINEX files in the same
// benchmark run, so the ratio is measured on one machine at one time. Prints the ratio and
// exits non-zero when canyon is not at least `--min-ratio` (default 3) times faster.
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"

extern char** environ;

namespace {

namespace fs = std::filesystem;

struct DataSet {
  std::string name;
  std::string obs_gz;
  std::vector<std::string> navs;
  std::string systems_rtklib;  // rnx2rtkp -sys
  std::string systems_canyon;  // canyon --systems
};

std::vector<DataSet> data_sets() {
  const std::string root = CANYON_SHARED_DATA;
  return {
      {"urbannav_tst_2019", root + "/urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz",
       {root + "/urbannav_hk_20190428_tst/hksc1180.19n",
        root + "/urbannav_hk_20190428_tst/hksc1180.19b"},
       "G,C", "GC"},
      {"smartloc_berlin", root + "/smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz.obs.gz",
       {root + "/smartloc_berlin_potsdamer_platz/brdc1580.16n",
        root + "/smartloc_berlin_potsdamer_platz/brdc1580.16g"},
       "G,R", "GR"},
  };
}

fs::path work_dir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("canyon_bench_" + std::to_string(getpid()));
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

// Decompresses the observation file once so that neither program pays for gzip.
std::string plain_obs(const DataSet& ds) {
  const fs::path out = work_dir() / (ds.name + ".obs");
  if (!fs::exists(out)) {
    auto bytes = canyon::read_file(ds.obs_gz);
    if (!bytes) {
      std::fprintf(stderr, "%s\n", bytes.error().message.c_str());
      std::exit(2);
    }
    std::ofstream(out, std::ios::binary) << *bytes;
  }
  return out.string();
}

int run(const std::vector<std::string>& args) {
  std::vector<char*> argv;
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
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void bm_canyon(benchmark::State& state, const DataSet& ds) {
  const std::string obs = plain_obs(ds);
  const std::string out = (work_dir() / (ds.name + "_canyon.pos")).string();
  std::vector<std::string> args = {std::string(CANYON_BIN_DIR) + "/canyon", "solve", "--obs", obs,
                                   "--systems", ds.systems_canyon, "--out", out};
  for (const auto& n : ds.navs) {
    args.push_back("--nav");
    args.push_back(n);
  }
  for (auto _ : state) {
    if (run(args) != 0) state.SkipWithError("canyon solve failed");
  }
}

void bm_rtklib(benchmark::State& state, const DataSet& ds) {
  const std::string obs = plain_obs(ds);
  const std::string out = (work_dir() / (ds.name + "_rtklib.pos")).string();
  std::vector<std::string> args = {"rnx2rtkp", "-p", "0", "-sys", ds.systems_rtklib, "-o", out,
                                   obs};
  for (const auto& n : ds.navs) args.push_back(n);
  for (auto _ : state) {
    if (run(args) != 0) state.SkipWithError("rnx2rtkp failed");
  }
}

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

}  // namespace

int main(int argc, char** argv) {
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
  std::vector<DataSet> sets;
  for (const auto& ds : data_sets()) {
    if (!fs::exists(ds.obs_gz)) {
      std::fprintf(stderr, "bench_spp: skipping %s (not found: %s)\n", ds.name.c_str(),
                   ds.obs_gz.c_str());
      continue;
    }
    sets.push_back(ds);
  }
  for (const auto& ds : sets) {
    benchmark::RegisterBenchmark(("canyon_solve/" + ds.name).c_str(), bm_canyon, ds)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
    benchmark::RegisterBenchmark(("rnx2rtkp/" + ds.name).c_str(), bm_rtklib, ds)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  benchmark::Initialize(&n, args.data());
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  int rc = 0;
  for (const auto& ds : sets) {
    const auto c = reporter.seconds_.find("canyon_solve/" + ds.name);
    const auto r = reporter.seconds_.find("rnx2rtkp/" + ds.name);
    if (c == reporter.seconds_.end() || r == reporter.seconds_.end()) {
      std::printf("%-20s ratio unavailable (a run failed)\n", ds.name.c_str());
      rc = 1;
      continue;
    }
    const double ratio = r->second / c->second;
    std::printf("%-20s canyon %.1f ms  rnx2rtkp %.1f ms  speed-up %.1fx (target >= %.1fx) %s\n",
                ds.name.c_str(), c->second * 1e3, r->second * 1e3, ratio, min_ratio,
                ratio >= min_ratio ? "OK" : "BELOW TARGET");
    if (ratio < min_ratio) rc = 1;
  }
  fs::remove_all(work_dir());
  return rc;
}
