// Pseudorange errors of a real or simulated drive against its ground truth, per satellite and
// epoch (core's pseudorange_errors_at at the true antenna position), with the line-of-sight
// class from a sat log or the simulator's labels, and their Gaussian overbounds by class and
// elevation (the integrity monitor's nominal error model, fitted from data).
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/pseudorange_model.h"
#include "core/gnss/types.h"
#include "core/integrity/overbound.h"
#include "tools/lib/truth.h"

namespace canyon {

struct PrErrorsOptions {
  double match_tolerance_s = 0.05;  // obs epoch to truth epoch and to class rows
  // GPS seconds of week [first, last] kept (empty: all), whole-second bounds as canyon eval.
  std::vector<std::pair<double, double>> tow_ranges;
  PseudorangeErrorOptions model;
};

// The receiver clock of a simulated run (`canyon sim`'s rover_clock.csv: week,tow,bias_s), to
// take errors against instead of an estimate.
Result<std::vector<std::pair<GnssTime, double>>> parse_receiver_clock_csv(std::string_view csv);
// The same read from a file; errors name it.
Result<std::vector<std::pair<GnssTime, double>>> read_receiver_clock_file(const std::string& path);

struct PrErrorRow {
  GnssTime t;
  PseudorangeError e;
  std::string cls;        // the class file's class ("LOS", "NLOS", "CNLOS", ...), "" when none
  double excess_m = 0.0;  // labels.csv's true NLOS excess path (NaN when not given)
};

struct PrErrors {
  std::vector<PrErrorRow> rows;
  int epochs = 0;           // observation epochs with a truth position
  int epochs_no_truth = 0;  // without one (outside the reference or the tow ranges: skipped)
};

// `classes_csv` (may be empty): a `canyon solve --sat-log` (columns week, tow, sat, los_class) or
// the simulator's labels.csv (week, tow, sat, class[, excess_m]). With classes, each clock group's
// reference satellites are its "LOS" ones (a group without one gets no errors in that epoch).
// `clock` (may be empty): the true receiver clock (GPST, bias in s) per epoch; an epoch without
// one within the match tolerance is skipped (counted with the epochs without truth).
Result<PrErrors> compute_pr_errors(const std::vector<ObsEpoch>& epochs, const EphemerisStore& eph,
                                   const Truth& truth, std::string_view classes_csv,
                                   const PrErrorsOptions& options,
                                   std::span<const std::pair<GnssTime, double>> clock = {});

// week,tow,sat,band,el_deg,az_deg,cn0_dbhz,class,clock_ref,error_m,excess_m
std::string format_pr_errors_csv(const PrErrors& errors);

// Per class (every class present, then "all"): the overbound of each elevation bin, as a table
// (class,el_min_deg,el_max_deg,n,mean_m,std_m,median_m,p95_abs_m,sigma_ob_m).
struct ClassOverbound {
  std::string cls;
  std::vector<OverboundBin> bins;
};
std::vector<ClassOverbound> overbound_table(const PrErrors& errors,
                                            std::span<const double> bin_edges_deg);
std::string format_overbound_csv(const std::vector<ClassOverbound>& table);

}  // namespace canyon
