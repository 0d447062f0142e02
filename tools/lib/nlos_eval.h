// NLOS detection scoring of a `canyon solve --sat-log` against the simulator's labels.csv:
// precision / recall of the LiDAR classification and the CNLOS excess-delay error.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"

namespace canyon {

struct NlosEvalOptions {
  // Epochs of the two files match when their times differ by at most this.
  double match_tolerance_s = 0.05;
};

struct NlosEvalResult {
  // Satellite-epochs present in both files with a LiDAR class (UNKNOWN rows are not scored).
  std::size_t matched = 0;
  std::size_t unclassified = 0;  // sat-log rows with class UNKNOWN (or empty) that have a label
  std::size_t unlabelled = 0;    // classified sat-log rows without a label
  // Positive = NLOS (truth: label NLOS; LOS and MULTIPATH have a direct path, so negative).
  std::size_t tp = 0, fp = 0, fn = 0, tn = 0;
  double precision = 0.0;  // tp / (tp + fp); NaN without detections
  double recall = 0.0;     // tp / (tp + fn); NaN without truly NLOS satellites
  // CNLOS rows whose label is NLOS with a finite true excess: |delay_m - excess_m|.
  std::size_t cnlos_true_nlos = 0;
  double cnlos_delay_err_median_m = 0.0;  // NaN when none
  double cnlos_delay_err_p90_m = 0.0;
  std::size_t cnlos = 0, fnlos = 0;  // among the matched rows
};

// In-memory form for tests: the text of labels.csv (week,tow,sat,class,excess_m) and of a sat log
// with at least the columns week,tow,sat,class,delay_m (any order, found by header name).
Result<NlosEvalResult> evaluate_nlos(std::string_view labels_csv, std::string_view sat_log_csv,
                                     const NlosEvalOptions& options = NlosEvalOptions{});
// Accumulates several runs (e.g. both canyons) into one score.
NlosEvalResult merge_nlos_results(const std::vector<NlosEvalResult>& parts,
                                  const std::vector<std::vector<double>>& delay_errors);
// The same from files; delay_errors_m (optional) receives the individual CNLOS errors.
Result<NlosEvalResult> evaluate_nlos_files(const std::string& labels_path,
                                           const std::string& sat_log_path,
                                           const NlosEvalOptions& options = NlosEvalOptions{},
                                           std::vector<double>* delay_errors_m = nullptr);
Result<NlosEvalResult> evaluate_nlos(std::string_view labels_csv, std::string_view sat_log_csv,
                                     const NlosEvalOptions& options,
                                     std::vector<double>* delay_errors_m);

// One human-readable line block.
std::string format_nlos_eval(const NlosEvalResult& r, std::string_view label);

}  // namespace canyon
