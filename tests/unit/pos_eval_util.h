// Accuracy of a `canyon solve` .pos against a simulator's truth.csv, for the tests that run the
// command line.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>

#include "tools/lib/eval.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/truth.h"

namespace canyon::testing {

// The eval library's statistics of `pos` against `truth_csv` (relative times taken from the
// solution's first epoch); a read failure is a test failure and an empty result. `options` picks
// the epochs (tow_ranges) and the statistics' settings.
inline EvalResult eval_pos(const std::filesystem::path& pos, const std::filesystem::path& truth_csv,
                           const EvalOptions& options = EvalOptions{}) {
  auto recs = read_pos_file(pos.string());
  EXPECT_TRUE(recs) << pos;
  TruthOptions topt;
  if (recs && !recs->empty()) topt.reference_time = recs->front().t;
  auto truth = read_truth_file(truth_csv.string(), topt);
  EXPECT_TRUE(truth) << truth_csv;
  if (!recs || !truth) return {};
  return evaluate(solution_epochs(*recs), *truth, options);
}

}  // namespace canyon::testing
