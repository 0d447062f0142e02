// `canyon pr-errors`: pseudorange errors at the true antenna position (per satellite and epoch,
// as CSV) and their two-sided Gaussian overbounds per class and elevation bin.
#include "tools/canyon/pr_errors_cmd.h"

#include <cstdio>
#include <fstream>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tools/lib/obs_input.h"
#include "tools/lib/pr_errors.h"
#include "tools/lib/truth.h"
#include "tools/sim/sensor_only.h"

namespace canyon {
namespace {

struct PrErrorsArgs {
  std::string obs;
  std::vector<std::string> nav;
  std::string truth;
  std::string classes;
  std::string clock;
  std::string tow_ranges;
  std::string out;
  std::string overbound_out;
  std::vector<double> el_bins_deg = {0, 15, 30, 45, 60, 90};
  double clock_min_elevation_deg = 30.0;
};

int run_pr_errors(const PrErrorsArgs& a) {
  Result<ObsInput> obs = load_obs_input(a.obs);
  if (!obs) {
    std::fprintf(stderr, "pr-errors: %s\n", obs.error().message.c_str());
    return 1;
  }
  Result<NavData> nav = load_nav_files(a.nav);
  if (!nav) {
    std::fprintf(stderr, "pr-errors: %s\n", nav.error().message.c_str());
    return 1;
  }
  TruthOptions topt;
  if (!obs->epochs.empty()) topt.reference_time = obs->epochs.front().t;
  Result<Truth> truth = read_truth_file(a.truth, topt);
  if (!truth) {
    std::fprintf(stderr, "pr-errors: %s: %s\n", a.truth.c_str(), truth.error().message.c_str());
    return 1;
  }
  std::string classes;
  if (!a.classes.empty()) {
    auto text = read_file(a.classes);
    if (!text) {
      std::fprintf(stderr, "pr-errors: %s\n", text.error().message.c_str());
      return 1;
    }
    classes = std::move(*text);
  }
  std::vector<std::pair<GnssTime, double>> clock;
  if (!a.clock.empty()) {
    auto c = read_receiver_clock_file(a.clock);
    if (!c) {
      std::fprintf(stderr, "pr-errors: %s\n", c.error().message.c_str());
      return 1;
    }
    clock = std::move(*c);
  }
  PrErrorsOptions opt;
  opt.model.clock_min_elevation_rad = a.clock_min_elevation_deg * std::numbers::pi / 180.0;
  if (!a.tow_ranges.empty()) {
    Result<std::vector<sim::TowRange>> ranges = sim::parse_tow_ranges(a.tow_ranges);
    if (!ranges) {
      std::fprintf(stderr, "pr-errors: %s\n", ranges.error().message.c_str());
      return 2;
    }
    for (const sim::TowRange& r : *ranges) opt.tow_ranges.emplace_back(r.first_s, r.last_s);
  }
  for (std::size_t i = 1; i < a.el_bins_deg.size(); ++i) {
    if (!(a.el_bins_deg[i] > a.el_bins_deg[i - 1])) {
      std::fprintf(stderr, "pr-errors: --el-bins must ascend (%g after %g)\n", a.el_bins_deg[i],
                   a.el_bins_deg[i - 1]);
      return 2;
    }
  }
  const EphemerisStore eph(std::move(*nav));
  Result<PrErrors> errors = compute_pr_errors(obs->epochs, eph, *truth, classes, opt, clock);
  if (!errors) {
    std::fprintf(stderr, "pr-errors: %s\n", errors.error().message.c_str());
    return 1;
  }
  if (!a.out.empty()) {
    std::ofstream f(a.out);
    f << format_pr_errors_csv(*errors);
    if (!f) {
      std::fprintf(stderr, "pr-errors: cannot write %s\n", a.out.c_str());
      return 1;
    }
  }
  const std::string table = format_overbound_csv(overbound_table(*errors, a.el_bins_deg));
  if (!a.overbound_out.empty()) {
    std::ofstream f(a.overbound_out);
    f << table;
    if (!f) {
      std::fprintf(stderr, "pr-errors: cannot write %s\n", a.overbound_out.c_str());
      return 1;
    }
  }
  std::printf("%d epochs with truth (%d without), %zu signal errors\n%s", errors->epochs,
              errors->epochs_no_truth, errors->rows.size(), table.c_str());
  return 0;
}

}  // namespace

void add_pr_errors_command(CLI::App& app) {
  auto args = std::make_shared<PrErrorsArgs>();
  CLI::App* cmd = app.add_subcommand(
      "pr-errors",
      "pseudorange errors against the ground truth by class and elevation, with their Gaussian "
      "overbounds");
  cmd->add_option("--obs", args->obs, "Rover observations (RINEX, UBX or RTCM3; .gz accepted)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--nav", args->nav, "Broadcast navigation file(s)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth", args->truth, "Ground truth (any format canyon eval reads)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--classes", args->classes,
                  "Line-of-sight classes: a canyon solve --sat-log (los_class) or the "
                  "simulator's labels.csv (class, excess_m); their LOS satellites set the clock")
      ->check(CLI::ExistingFile);
  cmd->add_option("--clock", args->clock,
                  "The true receiver clock instead of an estimate (canyon sim's rover_clock.csv)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--tow-ranges", args->tow_ranges,
                  "Only these GPS-seconds-of-week ranges, e.g. 46701-46848,47041-47185");
  cmd->add_option("--out", args->out, "Per-signal errors CSV");
  cmd->add_option("--overbound-out", args->overbound_out, "Overbound table CSV");
  cmd->add_option("--el-bins", args->el_bins_deg, "Elevation bin edges (deg, ascending)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--clock-min-elevation", args->clock_min_elevation_deg,
                  "Without classes: satellites at or above this elevation (deg) set the clock")
      ->check(CLI::Range(0.0, 90.0))
      ->capture_default_str();
  cmd->callback([args] {
    const int rc = run_pr_errors(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
