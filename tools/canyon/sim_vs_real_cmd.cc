// `canyon sim-vs-real`: tracked sets, C/N0 and pseudorange errors, real against simulated.
#include "tools/canyon/sim_vs_real_cmd.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tools/lib/obs_input.h"
#include "tools/lib/sim_vs_real.h"
#include "tools/lib/svg_plot.h"
#include "tools/lib/truth.h"
#include "tools/sim/sensor_only.h"

namespace canyon {
namespace {

struct SimVsRealArgs {
  std::string real;
  std::string sim;
  std::string classes;
  std::vector<std::string> nav;
  std::string truth;
  std::string sim_clock;
  std::string tow_ranges;
  std::string epochs_out;
  std::string plot_cn0;
  std::string plot_error;
};

bool write_file(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  f.close();
  if (!f) std::fprintf(stderr, "sim-vs-real: cannot write %s\n", path.c_str());
  return static_cast<bool>(f);
}

const ClassComparison* find_class(const SimVsReal& r, const std::string& name) {
  for (const ClassComparison& c : r.classes) {
    if (c.cls == name) return &c;
  }
  return nullptr;
}

// CDF of real against simulated, LOS and any NLOS; `error` plots |pseudorange error|.
std::string cdf_plot(const SimVsReal& r, bool error) {
  std::vector<CdfSeries> series;
  for (const char* name : {"LOS", "NLOS_ANY"}) {
    const ClassComparison* c = find_class(r, name);
    if (c == nullptr) continue;
    for (int real = 1; real >= 0; --real) {
      CdfSeries s;
      s.label = std::string(real != 0 ? "real " : "sim ") + name;
      const std::vector<double>& v = error ? (real != 0 ? c->real_error_m : c->sim_error_m)
                                           : (real != 0 ? c->real_cn0_dbhz : c->sim_cn0_dbhz);
      for (double x : v) s.values_m.push_back(error ? std::fabs(x) : x);
      series.push_back(std::move(s));
    }
  }
  CdfPlotOptions o;
  o.title = error ? "Pseudorange error by model class, real vs simulated"
                  : "C/N0 by model class, real vs simulated";
  o.x_label = error ? "|pseudorange error| (m)" : "C/N0 (dB-Hz)";
  if (!error) o.x_max_m = 60.0;
  return render_cdf_svg(series, o);
}

int run_sim_vs_real(const SimVsRealArgs& a) {
  Result<ObsInput> real = load_obs_input(a.real);
  if (!real) {
    std::fprintf(stderr, "sim-vs-real: %s\n", real.error().message.c_str());
    return 1;
  }
  Result<ObsInput> sim = load_obs_input(a.sim);
  if (!sim) {
    std::fprintf(stderr, "sim-vs-real: %s\n", sim.error().message.c_str());
    return 1;
  }
  const std::string classes_path =
      a.classes.empty() ? (std::filesystem::path(a.sim).parent_path() / "sat_classes.csv").string()
                        : a.classes;
  Result<std::string> classes = read_file(classes_path);
  if (!classes) {
    std::fprintf(stderr, "sim-vs-real: %s: %s (--classes)\n", classes_path.c_str(),
                 classes.error().message.c_str());
    return 1;
  }
  Result<NavData> nav = load_nav_files(a.nav);
  if (!nav) {
    std::fprintf(stderr, "sim-vs-real: %s\n", nav.error().message.c_str());
    return 1;
  }
  TruthOptions topt;
  if (!real->epochs.empty()) topt.reference_time = real->epochs.front().t;
  Result<Truth> truth = read_truth_file(a.truth, topt);
  if (!truth) {
    std::fprintf(stderr, "sim-vs-real: %s: %s\n", a.truth.c_str(), truth.error().message.c_str());
    return 1;
  }
  std::vector<std::pair<GnssTime, double>> clock;
  if (!a.sim_clock.empty()) {
    auto c = read_receiver_clock_file(a.sim_clock);
    if (!c) {
      std::fprintf(stderr, "sim-vs-real: %s\n", c.error().message.c_str());
      return 1;
    }
    clock = std::move(*c);
  }
  SimVsRealOptions opt;
  if (!a.tow_ranges.empty()) {
    Result<std::vector<sim::TowRange>> ranges = sim::parse_tow_ranges(a.tow_ranges);
    if (!ranges) {
      std::fprintf(stderr, "sim-vs-real: %s\n", ranges.error().message.c_str());
      return 2;
    }
    for (const sim::TowRange& r : *ranges) opt.tow_ranges.emplace_back(r.first_s, r.last_s);
  }
  const EphemerisStore eph(std::move(*nav));
  Result<SimVsReal> r =
      compare_sim_real(real->epochs, sim->epochs, eph, *truth, *classes, opt, clock);
  if (!r) {
    std::fprintf(stderr, "sim-vs-real: %s\n", r.error().message.c_str());
    return 1;
  }
  std::printf("%s", format_sim_vs_real(*r).c_str());
  if (!a.epochs_out.empty() && !write_file(a.epochs_out, format_sim_vs_real_epochs_csv(*r))) {
    return 1;
  }
  if (!a.plot_cn0.empty() && !write_file(a.plot_cn0, cdf_plot(*r, false))) return 1;
  if (!a.plot_error.empty() && !write_file(a.plot_error, cdf_plot(*r, true))) return 1;
  return 0;
}

}  // namespace

void add_sim_vs_real_command(CLI::App& app) {
  auto args = std::make_shared<SimVsRealArgs>();
  CLI::App* cmd = app.add_subcommand(
      "sim-vs-real",
      "Real against simulated observations of the same epochs (canyon sim --scene --gnss): "
      "per-epoch tracked counts and Jaccard index, C/N0 and pseudorange errors by the model's "
      "class of each satellite");
  cmd->add_option("--real", args->real, "Real rover observations (RINEX, UBX, RTCM3; .gz ok)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--sim", args->sim, "Simulated rover.obs")->required()->check(CLI::ExistingFile);
  cmd->add_option("--classes", args->classes,
                  "The model's classes (default: sat_classes.csv beside --sim)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--nav", args->nav, "Broadcast navigation file(s)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth", args->truth, "Ground truth (any format canyon eval reads)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--sim-clock", args->sim_clock,
                  "The simulated receiver's true clock (rover_clock.csv) instead of estimating it "
                  "from the model-LOS satellites as for the real file")
      ->check(CLI::ExistingFile);
  cmd->add_option("--tow-ranges", args->tow_ranges,
                  "Only these GPS-seconds-of-week ranges, e.g. 46701-46848,47041-47185");
  cmd->add_option("--epochs-out", args->epochs_out, "Per-epoch counts and Jaccard CSV");
  cmd->add_option("--plot-cn0", args->plot_cn0, "CDF SVG of C/N0, real vs sim, LOS and NLOS");
  cmd->add_option("--plot-error", args->plot_error,
                  "CDF SVG of |pseudorange error|, real vs sim, LOS and NLOS");
  cmd->callback([args] {
    const int rc = run_sim_vs_real(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
