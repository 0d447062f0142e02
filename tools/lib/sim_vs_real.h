// Simulated against real GNSS observations of the same epochs (`canyon sim-vs-real`): per epoch
// and satellite, tracked or not (per-epoch counts, Jaccard index of the tracked sets), C/N0 and
// pseudorange error, reported by the simulator model's class of each satellite (sat_classes.csv
// of `canyon sim --scene --gnss`: LOS, MULTIPATH, NLOS_REFLECTED, NLOS_TWO_BOUNCE, DIFFRACTED,
// BLOCKED).
//
// The pseudorange error of both files is the same computation (pr_errors.h: pseudorange minus the
// geometric range at the true antenna position, satellite clock, group delay, broadcast
// ionosphere and Saastamoinen troposphere, minus each clock group's receiver clock as the median
// over its model-LOS satellites), so what differs is the receivers and the streets, not the
// bookkeeping. The simulated file's clock may instead be its truth (rover_clock.csv).
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/types.h"
#include "tools/lib/pr_errors.h"
#include "tools/lib/truth.h"

namespace canyon {

struct SimVsRealOptions {
  double match_tolerance_s = 0.05;  // real epoch to simulated epoch, to class rows and truth
  // GPS seconds of week [first, last] kept (empty: every real epoch with a simulated one).
  std::vector<std::pair<double, double>> tow_ranges;
  // Constellations compared (the simulator's): a signal of another one is ignored in both files.
  std::vector<Constellation> systems = {Constellation::kGps, Constellation::kBeidou};
};

// R, S: the satellites tracked (a pseudorange on the primary signal) in the real and the
// simulated epoch among those the model has a class row for.
struct EpochComparison {
  GnssTime t;
  int real_tracked = 0, sim_tracked = 0, both = 0;  // |R|, |S|, |R n S|
  double jaccard = 1.0;                             // |R n S| / |R u S|; 1 when both are empty
  int real_no_model = 0;  // real signals of satellites without a model row (not in R)
};

// One model class (or "all" over every class row, "NO_MODEL" for real signals of satellites the
// model has no row for: below its mask or without an ephemeris).
struct ClassComparison {
  std::string cls;
  int model_n = 0;  // satellite-epochs of the class
  int real_tracked = 0, sim_tracked = 0, both_tracked = 0;
  std::vector<double> real_cn0_dbhz, sim_cn0_dbhz;  // of the tracked signals
  std::vector<double> real_error_m, sim_error_m;    // finite pseudorange errors
};

struct SimVsReal {
  std::vector<EpochComparison> epochs;
  int real_epochs_without_sim = 0;       // real epochs (in the ranges) with no simulated epoch
  std::vector<ClassComparison> classes;  // model classes in a fixed order, then NO_MODEL, all
  double real_mean_tracked = 0.0, sim_mean_tracked = 0.0;
  double real_mean_no_model = 0.0;  // EpochComparison::real_no_model per epoch
  double mean_jaccard = 0.0, median_jaccard = 0.0;
};

// real/sim: the two files' epochs; classes_csv: sat_classes.csv (week, tow, sat, class; more
// columns ignored); sim_clock: the simulated receiver's true clock (may be empty: estimated as
// for the real file).
Result<SimVsReal> compare_sim_real(const std::vector<ObsEpoch>& real,
                                   const std::vector<ObsEpoch>& sim, const EphemerisStore& eph,
                                   const Truth& truth, std::string_view classes_csv,
                                   const SimVsRealOptions& options,
                                   std::span<const std::pair<GnssTime, double>> sim_clock = {});

// Two-sample Kolmogorov-Smirnov statistic sup |F_a - F_b| (NaN when either is empty).
double ks_statistic(std::vector<double> a, std::vector<double> b);

// The summary and per-class tables as Markdown (what `canyon sim-vs-real` prints).
std::string format_sim_vs_real(const SimVsReal& r);
// Per epoch: week,tow,real_tracked,sim_tracked,both,jaccard.
std::string format_sim_vs_real_epochs_csv(const SimVsReal& r);

}  // namespace canyon
