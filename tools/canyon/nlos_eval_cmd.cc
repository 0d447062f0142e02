// `canyon nlos-eval`: precision/recall of the sat-log class column against labels.csv, and the
// CNLOS delay error; several --labels/--sat-log pairs are scored one by one and pooled.
#include "tools/canyon/nlos_eval_cmd.h"

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "tools/lib/nlos_eval.h"

namespace canyon {
namespace {

struct NlosEvalArgs {
  std::vector<std::string> labels;
  std::vector<std::string> sat_logs;
  double tolerance_s = 0.05;
};

int run_nlos_eval(const NlosEvalArgs& a) {
  if (a.labels.size() != a.sat_logs.size()) {
    std::fprintf(stderr, "nlos-eval: give one --labels per --sat-log (%zu vs %zu)\n",
                 a.labels.size(), a.sat_logs.size());
    return 2;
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
  cmd->callback([args] {
    const int rc = run_nlos_eval(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
