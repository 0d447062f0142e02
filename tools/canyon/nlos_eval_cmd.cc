// `canyon nlos-eval`: precision/recall of the sat-log class column against labels.csv, and the
// CNLOS delay error; several --labels/--sat-log pairs are scored one by one and pooled. With a
// scenario (--reach), also the recall ceiling of any LiDAR map in that simulated scene.
#include "tools/canyon/nlos_eval_cmd.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"
#include "tools/lib/nlos_eval.h"
#include "tools/lib/truth.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim.h"

namespace canyon {
namespace {

struct NlosEvalArgs {
  std::vector<std::string> labels;
  std::vector<std::string> sat_logs;
  double tolerance_s = 0.05;
  // Reach ceiling.
  bool reach = false;
  std::string scenario;
  std::string preset;
  std::string shared_data;
  std::vector<std::string> truth;
  double window_m = ReachOptions{}.window_m;
  std::optional<double> top_beam_deg, range_m, lidar_below_antenna_m;
};

// The scene the labels were simulated in, with the sensor options it implies.
struct ReachSetup {
  sim::Scenario scenario;
  std::optional<sim::Scene> scene;
  ReachOptions options;
};

Result<bool> setup_reach(const NlosEvalArgs& a, ReachSetup* out) {
  if (a.scenario.empty() == a.preset.empty())
    return Error{"--reach needs exactly one of --scenario FILE or --preset NAME"};
  // The same lookup as `canyon sim --preset`.
  const std::string path =
      a.scenario.empty()
          ? (std::filesystem::path(sim::default_scenario_dir()) / (a.preset + ".yaml")).string()
          : a.scenario;
  if (!a.preset.empty() && !std::filesystem::exists(path))
    return Error{"no preset '" + a.preset + "' in " + sim::default_scenario_dir()};
  std::string shared = a.shared_data;
  if (shared.empty()) {
    const char* env = std::getenv("CANYON_SHARED_DATA");
    shared = env != nullptr && *env != '\0' ? env : sim::default_shared_data_dir();
  }
  Result<sim::Scenario> sc = sim::load_scenario(path, shared);
  if (!sc) return sc.error();
  out->scenario = std::move(*sc);
  out->scene.emplace(out->scenario);
  ReachOptions base;
  base.window_m = a.window_m;
  base.match_tolerance_s = a.tolerance_s;
  Result<ReachOptions> o = reach_options_from_scenario(out->scenario, base);
  if (!o) return o.error();
  if (a.top_beam_deg) o->top_beam_deg = *a.top_beam_deg;
  if (a.range_m) o->range_m = *a.range_m;
  if (a.lidar_below_antenna_m) o->lidar_below_antenna_m = *a.lidar_below_antenna_m;
  if (const std::string err = validate_reach_options(*o); !err.empty()) return Error{err};
  out->options = *o;
  return true;
}

// The truth for labels i: --truth i, the only --truth, or truth.csv beside the labels.
std::string truth_path(const NlosEvalArgs& a, std::size_t i) {
  if (a.truth.size() == 1) return a.truth.front();
  if (i < a.truth.size()) return a.truth[i];
  return (std::filesystem::path(a.labels[i]).parent_path() / "truth.csv").string();
}

Result<ReachResult> reach_one(const NlosEvalArgs& a, const ReachSetup& s, std::size_t i) {
  Result<Truth> truth = read_truth_file(truth_path(a, i), TruthOptions{});
  if (!truth) return Error{truth_path(a, i) + ": " + truth.error().message};
  if (truth->is_static || truth->epochs.empty())
    return Error{truth_path(a, i) + ": no trajectory (a static point or no epochs)"};
  // Buses sit where they were at t - start: a truth from another start (a --start override of
  // `canyon sim`) would put them elsewhere. The run's own SIMDIR/scenario.yaml always matches.
  if (std::fabs(truth->epochs.front().t - s.scenario.start) > s.options.match_tolerance_s) {
    return Error{truth_path(a, i) + " starts " +
                 std::to_string(truth->epochs.front().t - s.scenario.start) +
                 " s after the scenario's start_gpst: pass the run's scenario.yaml"};
  }
  auto labels = read_file(a.labels[i]);
  if (!labels) return labels.error();
  auto log = read_file(a.sat_logs[i]);
  if (!log) return log.error();
  return evaluate_reach(*labels, *log, truth_in_scene(*truth, s.scenario), s.scenario, *s.scene,
                        s.options);
}

int run_nlos_eval(const NlosEvalArgs& a) {
  if (a.labels.size() != a.sat_logs.size()) {
    std::fprintf(stderr, "nlos-eval: give one --labels per --sat-log (%zu vs %zu)\n",
                 a.labels.size(), a.sat_logs.size());
    return 2;
  }
  if (a.truth.size() > 1 && a.truth.size() != a.labels.size()) {
    std::fprintf(stderr, "nlos-eval: give one --truth, or one per --labels (%zu vs %zu)\n",
                 a.truth.size(), a.labels.size());
    return 2;
  }
  const bool reach = a.reach || !a.scenario.empty() || !a.preset.empty();
  ReachSetup setup;
  if (reach) {
    if (auto r = setup_reach(a, &setup); !r) {
      std::fprintf(stderr, "nlos-eval: %s\n", r.error().message.c_str());
      return 2;
    }
  }
  NlosEvalOptions o;
  o.match_tolerance_s = a.tolerance_s;
  std::vector<NlosEvalResult> parts;
  std::vector<std::vector<double>> errs;
  for (std::size_t i = 0; i < a.labels.size(); ++i) {
    std::vector<double> e;
    auto r = evaluate_nlos_files(a.labels[i], a.sat_logs[i], o, &e);
    if (!r) {
      std::fprintf(stderr, "nlos-eval: %s\n", r.error().message.c_str());
      return 1;
    }
    std::fputs(format_nlos_eval(*r, a.sat_logs[i]).c_str(), stdout);
    if (reach) {
      Result<ReachResult> rr = reach_one(a, setup, i);
      if (!rr) {
        std::fprintf(stderr, "nlos-eval: %s\n", rr.error().message.c_str());
        return 1;
      }
      std::fputs(format_reach(*rr, setup.options, a.sat_logs[i]).c_str(), stdout);
    }
    parts.push_back(*r);
    errs.push_back(std::move(e));
  }
  if (parts.size() > 1)
    std::fputs(format_nlos_eval(merge_nlos_results(parts, errs), "all").c_str(), stdout);
  return 0;
}

}  // namespace

void add_nlos_eval_command(CLI::App& app) {
  auto args = std::make_shared<NlosEvalArgs>();
  CLI::App* cmd = app.add_subcommand(
      "nlos-eval", "Score a solve --sat-log's class/delay_m columns against a sim labels.csv");
  cmd->add_option("--labels", args->labels, "labels.csv of `canyon sim` (repeatable)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--sat-log", args->sat_logs, "sat log of `canyon solve` (repeatable, paired)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--tolerance", args->tolerance_s, "Epoch match tolerance (s)")
      ->check(CLI::Range(1e-6, 0.5))
      ->capture_default_str();
  cmd->add_flag("--reach", args->reach,
                "Also the recall ceiling of any LiDAR map in the simulated scene: for each "
                "labelled NLOS, whether a level LiDAR could have put a point where the ray from "
                "the true antenna enters its building (implied by --scenario/--preset)");
  cmd->add_option("--scenario", args->scenario,
                  "Scenario the labels were simulated in (SIMDIR/scenario.yaml is the exact one)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--preset", args->preset, "Or a `canyon sim` preset (canyon1, canyon2, seedb1)");
  cmd->add_option("--shared-data", args->shared_data,
                  "Folder that ${CANYON_SHARED_DATA}/ in the scenario means (as canyon sim)");
  cmd->add_option("--truth", args->truth,
                  "truth.csv of the sim run (one, or one per --labels; default: beside --labels)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--window-m", args->window_m,
                  "How far back along the drive the map reaches (m; 40 keyframes x 2 m)")
      ->capture_default_str();
  cmd->add_option("--top-beam-deg", args->top_beam_deg,
                  "LiDAR top beam elevation (deg; default: the scenario's HDL-32E calibration)");
  cmd->add_option("--range-m", args->range_m,
                  "LiDAR maximum range (m; default: the scenario's lidar.max_range_m)");
  cmd->add_option(
      "--lidar-below-antenna-m", args->lidar_below_antenna_m,
      "LiDAR origin below the antenna (m; default: the scenario's mount.lidar_to_body)");
  cmd->callback([args] {
    const int rc = run_nlos_eval(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
