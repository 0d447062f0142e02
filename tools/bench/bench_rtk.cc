// End-to-end RTK speed: `canyon solve --mode rtk` against RTKLIB's `rnx2rtkp -p 2` (kinematic).
//
// Both programs run as child processes on the same decompressed RINEX files in the same
// benchmark run, so the ratio is measured on one machine at one time. Prints the ratio and
// exits non-zero when canyon is not at least `--min-ratio` (default 3) times faster.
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
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"

extern char** environ;

namespace {

namespace fs = std::filesystem;

struct DataSet {
  std::string name;
  std::string obs_gz;
  std::string base_gz;
  std::vector<std::string> navs;
  std::string base_llh;        // "lat,lon,h" for both programs (the data set's base position)
  std::string systems_canyon;  // canyon --systems
};

std::vector<DataSet> data_sets() {
  const std::string root = CANYON_SHARED_DATA;
  const std::string nagoya = root + "/matrtklib_static_nagoya_rtk/";
  return {
      {"nagoya_rtk",
       nagoya + "rover.obs.gz",
       nagoya + "base.obs.gz",
       {nagoya + "base.nav"},
       "35.134707705,136.977577939,104.853",
       "GECJ"},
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

// Decompresses an observation file once so that neither program pays for gzip.
std::string plain(const std::string& gz, const std::string& name) {
  const fs::path out = work_dir() / (name + ".obs");
  if (!fs::exists(out)) {
    auto bytes = canyon::read_file(gz);
    if (!bytes) {
      std::fprintf(stderr, "%s\n", bytes.error().message.c_str());
      std::exit(2);
    }
    std::ofstream(out, std::ios::binary) << *bytes;
  }
  return out.string();
}

// CPU seconds (user + system) of the children, per benchmark name: on a shared machine the
// wall time of a short run also measures the neighbours, the CPU time much less so.
std::map<std::string, std::pair<double, int>>& child_cpu() {
  static std::map<std::string, std::pair<double, int>> m;
  return m;
}

int run(const std::vector<std::string>& args, const std::string& cpu_key) {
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
  struct rusage ru {};
  wait4(pid, &status, 0, &ru);
  auto& c = child_cpu()[cpu_key];
  c.first += ru.ru_utime.tv_sec + 1e-6 * ru.ru_utime.tv_usec + ru.ru_stime.tv_sec +
             1e-6 * ru.ru_stime.tv_usec;
  ++c.second;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void bm_canyon(benchmark::State& state, const DataSet& ds) {
  const std::string obs = plain(ds.obs_gz, ds.name + "_rover");
  const std::string base = plain(ds.base_gz, ds.name + "_base");
  const std::string out = (work_dir() / (ds.name + "_canyon.pos")).string();
  std::vector<std::string> args = {std::string(CANYON_BIN_DIR) + "/canyon",
                                   "solve",
                                   "--mode",
                                   "rtk",
                                   "--obs",
                                   obs,
                                   "--base",
                                   base,
                                   "--base-pos",
                                   ds.base_llh,
                                   "--systems",
                                   ds.systems_canyon,
                                   "--out",
                                   out,
                                   "--quiet"};
  for (const auto& n : ds.navs) {
    args.push_back("--nav");
    args.push_back(n);
  }
  for (auto _ : state) {
    if (run(args, "canyon_solve/" + ds.name) != 0) state.SkipWithError("canyon solve failed");
  }
}

// rnx2rtkp options of the comparison (tools/bench/rtk_rnx2rtkp.conf holds the same as a conf
// file for -k): kinematic, L1+L2, 15 deg mask, base position as given.
void bm_rtklib(benchmark::State& state, const DataSet& ds) {
  const std::string obs = plain(ds.obs_gz, ds.name + "_rover");
  const std::string base = plain(ds.base_gz, ds.name + "_base");
  const std::string out = (work_dir() / (ds.name + "_rtklib.pos")).string();
  std::string llh = ds.base_llh;
  for (char& c : llh)
    if (c == ',') c = ' ';
  std::vector<std::string> args = {"rnx2rtkp", "-p", "2", "-f", "2", "-m", "15", "-l"};
  {
    std::istringstream ss(llh);
    std::string tok;
    while (ss >> tok) args.push_back(tok);
  }
  args.insert(args.end(), {"-o", out, obs, base});
  for (const auto& n : ds.navs) args.push_back(n);
  for (auto _ : state) {
    if (run(args, "rnx2rtkp/" + ds.name) != 0) state.SkipWithError("rnx2rtkp failed");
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
      std::fprintf(stderr, "bench_rtk: skipping %s (not found: %s)\n", ds.name.c_str(),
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
    std::printf("%-20s canyon rtk %.1f ms  rnx2rtkp %.1f ms  speed-up %.1fx (target >= %.1fx) %s\n",
                ds.name.c_str(), c->second * 1e3, r->second * 1e3, ratio, min_ratio,
                ratio >= min_ratio ? "OK" : "BELOW TARGET");
    if (ratio < min_ratio) rc = 1;
    const auto& cc = child_cpu()["canyon_solve/" + ds.name];
    const auto& rr = child_cpu()["rnx2rtkp/" + ds.name];
    if (cc.second > 0 && rr.second > 0 && cc.first > 0.0) {
      const double c_cpu = cc.first / cc.second, r_cpu = rr.first / rr.second;
      std::printf("%-20s CPU time (user+sys): canyon %.1f ms  rnx2rtkp %.1f ms  ratio %.1fx\n",
                  ds.name.c_str(), c_cpu * 1e3, r_cpu * 1e3, r_cpu / c_cpu);
    }
  }
  fs::remove_all(work_dir());
  return rc;
}
