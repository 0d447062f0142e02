// `canyon eval`: reads solutions and a truth file, prints one table (or JSON) row per solution.
#include "tools/canyon/eval_cmd.h"

#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "tools/lib/eval.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/stanford.h"
#include "tools/lib/svg_plot.h"
#include "tools/lib/truth.h"
#include "tools/sim/sensor_only.h"

namespace canyon {
namespace {

struct EvalArgs {
  std::vector<std::string> solutions;
  std::vector<std::string> labels;
  std::string truth;
  std::string truth_format = "auto";
  std::string t0;
  std::string common_with;
  std::string obs_span;
  std::string tow_ranges;
  double tolerance_s = 0.05;
  int truth_max_q = 0;
  bool json = false;
  std::string plot;
  std::string plot_title = "CDF of 2D positioning error";
  std::string errors_csv;
  std::string stanford;  // Stanford diagram SVG (several solutions: one per label)
  double al_m = 10.0;
};

bool write_text(const std::string& path, const std::string& content) {
  std::ofstream f(path, std::ios::binary);
  f << content;
  f.close();
  if (!f) {
    std::cerr << "eval: cannot write " << path << "\n";
    return false;
  }
  return true;
}

// "errors.csv" for one solution; "errors_<label>.csv" for each of several.
std::string errors_path(const std::string& base, const std::string& label, bool several) {
  if (!several) return base;
  std::filesystem::path p(base);
  std::string safe;
  for (char c : label) safe += (std::isalnum(static_cast<unsigned char>(c)) || c == '-') ? c : '_';
  return (p.parent_path() / (p.stem().string() + "_" + safe + p.extension().string())).string();
}

int run_eval(const EvalArgs& a) {
  if (!a.labels.empty() && a.labels.size() != a.solutions.size()) {
    std::cerr << "eval: give one --label per --solution (" << a.solutions.size() << " solutions, "
              << a.labels.size() << " labels)\n";
    return 2;
  }
  std::vector<std::vector<PosRecord>> sols;
  for (const std::string& path : a.solutions) {
    Result<std::vector<PosRecord>> recs = read_pos_file(path);
    if (!recs) {
      std::cerr << "eval: " << recs.error().message << "\n";
      return 1;
    }
    sols.push_back(std::move(*recs));
  }

  TruthOptions topt;
  const std::optional<TruthFormat> fmt = truth_format_from_string(a.truth_format);
  if (!fmt) {
    std::cerr << "eval: unknown --truth-format '" << a.truth_format
              << "' (auto, graphgnss-csv, ppc-csv, span-text, librsf, pos, static)\n";
    return 2;
  }
  topt.format = *fmt;
  topt.pos_max_quality = a.truth_max_q;
  if (!a.t0.empty()) {
    Result<GnssTime> t0 = parse_time_spec(a.t0);
    if (!t0) {
      std::cerr << "eval: --t0: " << t0.error().message << "\n";
      return 2;
    }
    topt.t0 = *t0;
  }
  for (const auto& s : sols) {
    if (!s.empty()) {
      topt.reference_time = s.front().t;
      break;
    }
  }
  Result<Truth> truth = read_truth_file(a.truth, topt);
  if (!truth) {
    std::cerr << "eval: " << truth.error().message << "\n";
    return 1;
  }

  EvalOptions eopt;
  eopt.match_tolerance_s = a.tolerance_s;
  if (!a.obs_span.empty()) {
    Result<ObsSpan> span = read_rinex_obs_span(a.obs_span);
    if (!span) {
      std::cerr << "eval: --obs-span: " << span.error().message << "\n";
      return 1;
    }
    eopt.window_start = span->first.plus_s(-a.tolerance_s);
    if (span->last) eopt.window_end = span->last->plus_s(a.tolerance_s);
  }
  if (!a.tow_ranges.empty()) {
    // The parser of `canyon sim --tow-ranges`: one syntax for "the epochs the model covers".
    Result<std::vector<sim::TowRange>> ranges = sim::parse_tow_ranges(a.tow_ranges);
    if (!ranges) {
      std::cerr << "eval: " << ranges.error().message << "\n";
      return 2;
    }
    for (const sim::TowRange& r : *ranges) eopt.tow_ranges.push_back({r.first_s, r.last_s});
  }
  if (!a.common_with.empty()) {
    Result<std::vector<PosRecord>> other = read_pos_file(a.common_with);
    if (!other) {
      std::cerr << "eval: --common-with: " << other.error().message << "\n";
      return 1;
    }
    std::vector<GnssTime> times;
    for (const PosRecord& r : *other) times.push_back(r.t);
    eopt.common_with = std::move(times);
  }

  std::vector<EvalResult> results;
  for (std::size_t i = 0; i < sols.size(); ++i) {
    EvalResult r = evaluate(solution_epochs(sols[i]), *truth, eopt);
    r.label =
        a.labels.empty() ? std::filesystem::path(a.solutions[i]).stem().string() : a.labels[i];
    results.push_back(std::move(r));
  }

  std::cout << (a.json ? format_eval_json(results) : format_eval_table(results));

  if (!a.errors_csv.empty()) {
    for (const EvalResult& r : results) {
      if (!write_text(errors_path(a.errors_csv, r.label, results.size() > 1),
                      format_epoch_errors_csv(r))) {
        return 1;
      }
    }
  }
  if (!a.stanford.empty()) {
    std::vector<StanfordStats> stats;
    for (std::size_t i = 0; i < results.size(); ++i) {
      stats.push_back(stanford_stats(results[i], sols[i], a.al_m));
      const std::string path = errors_path(a.stanford, results[i].label, results.size() > 1);
      if (!write_text(path,
                      render_stanford_svg(stats.back(), "Stanford diagram: " + results[i].label))) {
        return 1;
      }
    }
    std::cout << format_stanford_table(stats);
  }
  if (!a.plot.empty()) {
    std::vector<CdfSeries> series;
    for (const EvalResult& r : results) {
      CdfSeries s{r.label, {}};
      for (const EpochError& e : r.epochs) s.values_m.push_back(e.err_2d_m);
      // Evaluated epochs without a solution pull the curve down instead of vanishing.
      for (int i = r.n_matched; i < r.n_evaluated; ++i) {
        s.values_m.push_back(std::numeric_limits<double>::infinity());
      }
      char avail[32];
      std::snprintf(avail, sizeof(avail), " (%.1f %% avail.)", r.availability_pct);
      s.label += avail;
      series.push_back(std::move(s));
    }
    CdfPlotOptions popt;
    popt.title = a.plot_title;
    if (!write_text(a.plot, render_cdf_svg(series, popt))) return 1;
  }
  return 0;
}

}  // namespace

void add_eval_command(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd = app.add_subcommand(
      "eval", "Accuracy (2D/3D error statistics) and availability of .pos solutions vs truth");
  cmd->add_option("--solution", args->solutions, "RTKLIB .pos solution file (repeatable)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--label", args->labels, "Name of each solution in the table (repeatable)");
  cmd->add_option("--truth", args->truth,
                  "Ground truth: GraphGNSSLib csv, PPC reference.csv, SPAN text, libRSF point3, "
                  ".pos, or a static 'lat lon h' file")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth-format", args->truth_format,
                  "auto, graphgnss-csv, ppc-csv, span-text, librsf, pos, static")
      ->capture_default_str();
  cmd->add_option("--t0", args->t0,
                  "Origin of relative truth time (libRSF/smartLoc): the run's RINEX obs file, "
                  "WEEK,TOW or 'YYYY/MM/DD hh:mm:ss' GPST");
  cmd->add_option("--tolerance", args->tolerance_s, "Max |t_solution - t_truth| to match (s)")
      ->capture_default_str();
  cmd->add_option("--common-with", args->common_with,
                  "Evaluate only truth epochs where this .pos also has a solution");
  cmd->add_option("--obs-span", args->obs_span,
                  "RINEX obs file whose TIME OF FIRST/LAST OBS bound the availability window "
                  "(default: the solution's own span)");
  cmd->add_option("--tow-ranges", args->tow_ranges,
                  "Evaluate only truth epochs in these GPS time-of-week ranges, e.g. "
                  "46701-46848,47041-47185 (the syntax of canyon sim --tow-ranges; each range "
                  "takes [first - 0.5 s, last + 0.5 s))");
  cmd->add_option("--truth-max-q", args->truth_max_q,
                  "For a .pos truth: keep records with 1 <= Q <= this (1 = fixed only; 0 = all)")
      ->capture_default_str();
  cmd->add_flag("--json", args->json, "Print JSON instead of the table");
  cmd->add_option("--plot", args->plot, "Write the 2D-error CDFs as SVG to this file");
  cmd->add_option("--plot-title", args->plot_title, "Title of the CDF plot")->capture_default_str();
  cmd->add_option("--stanford", args->stanford,
                  "Write the Stanford diagram (error vs HPL from the .pos integrity columns) as "
                  "SVG and print regions, MI counts, availability at AL and the covariance "
                  "consistency (several solutions: one file per label)");
  cmd->add_option("--al", args->al_m, "Horizontal alert limit of the Stanford diagram (m)")
      ->capture_default_str();
  cmd->add_option("--errors-csv", args->errors_csv,
                  "Write per-epoch errors (several solutions: one file per label)");
  cmd->callback([args] {
    const int rc = run_eval(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
