// Accuracy and availability of position solutions against a ground truth (canyon eval).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/time/gnss_time.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/truth.h"

namespace canyon {

struct SolutionEpoch {
  GnssTime t;
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
  int q = 0;  // RTKLIB quality flag (1 fixed, 2 float, 5 single; 0 unknown)
};
std::vector<SolutionEpoch> solution_epochs(const std::vector<PosRecord>& records);

struct EvalOptions {
  // A solution epoch matches a truth epoch when their stamps differ by at most this. Receivers
  // tag epochs by their own clock (u-blox: 46700.997 for the truth's 46701), and RTKLIB writes the
  // clock-corrected time; both are within a few ms of the truth stamp, while the next epoch is
  // >= 0.1 s away at rates up to 10 Hz. The nearest solution epoch is taken; no interpolation
  // (a 3 ms offset at 15 m/s is 4.5 cm, far below SPP errors).
  double match_tolerance_s = 0.05;
  // Truth epochs counted for availability: those inside [window_start, window_end]. Left empty,
  // the window is the solution's own span (first to last solution epoch, +- tolerance), so truth
  // recorded while the receiver was off does not count against it. Give the observation span
  // (RINEX TIME OF FIRST/LAST OBS) to also charge epochs dropped at the start or the end.
  std::optional<GnssTime> window_start;
  std::optional<GnssTime> window_end;
  // When set, only truth epochs that also have one of these solution times (within tolerance)
  // are evaluated: compares two solutions on the epochs both produced (--common-with).
  std::optional<std::vector<GnssTime>> common_with;
  // When non-empty, only truth epochs (static truth: solution epochs) whose GPS time of week lies
  // in one of these ranges are evaluated, e.g. the stretches a building model covers (--tow-ranges
  // "46701-46848,47041-47185", the syntax of `canyon sim --tow-ranges`). A range [first, last]
  // takes [first - 0.5 s, last + 0.5 s): whole-second bounds select whole epochs whatever the
  // receiver's few-ms tag offset, the same rule the simulator uses to pick its epochs.
  struct TowRange {
    double first_s = 0.0;
    double last_s = 0.0;
  };
  std::vector<TowRange> tow_ranges;
  // A fixed (Q = 1) epoch whose 3-D error exceeds this is a wrong fix (issue 6: > 10 cm).
  double wrong_fix_threshold_m = 0.10;
};

// Statistics of a set of errors: mean, population standard deviation (divide by n), max, root
// mean square, and the 50th/95th percentiles with linear interpolation between order statistics
// (rank p/100 * (n - 1), numpy's default). All NaN for an empty set.
struct ErrorStats {
  double mean_m = 0.0;
  double std_m = 0.0;
  double max_m = 0.0;
  double rms_m = 0.0;
  double p50_m = 0.0;
  double p95_m = 0.0;
};
ErrorStats compute_stats(std::vector<double> values);
// Linear-interpolation percentile of sorted values (p in [0, 100]).
double percentile_sorted(const std::vector<double>& sorted, double p);

struct EpochError {
  GnssTime t_truth;
  GnssTime t_solution;
  Eigen::Vector3d enu_m = Eigen::Vector3d::Zero();  // solution - truth in the ENU frame at truth
  double err_2d_m = 0.0;                            // horizontal: hypot(e, n)
  double err_3d_m = 0.0;
  int q = 0;  // quality flag of the solution epoch
};

struct EvalResult {
  std::string label;
  int n_truth = 0;     // epochs in the truth file (1 for a static point)
  int n_solution = 0;  // epochs in the solution file
  // Truth epochs that count for availability: inside the window and, with common_with, present
  // there. For a static truth, every expected solution epoch of the window: the common_with
  // epochs when given, otherwise the window length over the median solution interval, + 1.
  int n_evaluated = 0;
  int n_matched = 0;              // evaluated truth epochs with a solution within the tolerance
  double availability_pct = 0.0;  // 100 * n_matched / n_evaluated (NaN when n_evaluated == 0)
  ErrorStats err_2d;
  ErrorStats err_3d;
  // Ambiguity resolution, from the Q column (RTKLIB's files and ours).
  int n_fixed = 0;                  // matched epochs with Q = 1
  double fix_rate_pct = 0.0;        // 100 * n_fixed / n_evaluated (NaN when n_evaluated == 0)
  int n_wrong_fix = 0;              // fixed epochs with a 3-D error > wrong_fix_threshold_m
  double wrong_fix_rate_pct = 0.0;  // 100 * n_wrong_fix / n_fixed (NaN without fixes)
  // Time to first fix: first Q = 1 epoch minus the start of the window (the window start when
  // given, else the first solution epoch); NaN when nothing is fixed.
  double ttff_s = 0.0;
  ErrorStats err_3d_fixed;         // 3-D errors of the fixed epochs only
  std::vector<EpochError> epochs;  // one per matched truth epoch, in time order
};

EvalResult evaluate(const std::vector<SolutionEpoch>& solution, const Truth& truth,
                    const EvalOptions& options);
// True when options.tow_ranges is empty or t's time of week lies in one of them.
bool in_tow_ranges(const EvalOptions& options, GnssTime t);

// Aligned text table, one row per result, with a header line.
std::string format_eval_table(const std::vector<EvalResult>& results);
// {"results":[{"label":..., "n_truth":..., ..., "err_2d":{"mean_m":...}, ...}]}; NaN -> null.
std::string format_eval_json(const std::vector<EvalResult>& results);
// Per-epoch errors: "week,tow_truth,tow_solution,e_m,n_m,u_m,err_2d_m,err_3d_m".
std::string format_epoch_errors_csv(const EvalResult& result);

}  // namespace canyon
