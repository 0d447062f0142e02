// Gaussian overbounds of measured error samples, for the integrity monitor's nominal error model.
//
// A zero-mean Gaussian N(0, sigma^2) overbounds an error distribution in the two-sided tail sense
// when, for every threshold t >= 0, P(|e| > t) <= 2 Q(t / sigma): a protection level built on
// sigma then never understates the probability of an error beyond it. (DeCleene's CDF overbound,
// ION GPS 2000, bounds each tail separately; the folded form here is its two-sided variant, which
// also covers an asymmetric distribution such as the one-sided NLOS delays, at the price of a
// larger sigma.) On n samples the empirical tail beyond the k-th largest |e| is k / n, so
//   sigma_ob = max_k |e|_(k) / Q^-1(k / (2 n)),
// the smallest sigma that overbounds the sample, where the tail is at most `max_tail` (default
// 0.5: the errors beyond the median |e|). The core is left out: there the empirical CDF's sampling
// noise decides (a Gaussian's own 20000 samples would need 2.2 times its sigma to be bounded down
// to the smallest |e|), and a protection level never works in it. Nothing is added for the
// sampling error of the tail (a confidence margin would inflate it further); with few samples
// the deep tail is unobserved, which the table shows by its n.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace canyon {

struct OverboundResult {
  int n = 0;
  double sigma_m = 0.0;  // the overbounding sigma (NaN when n == 0)
  double mean_m = 0.0;   // sample mean and standard deviation, for comparison
  double std_m = 0.0;
  double median_m = 0.0;
  double p95_abs_m = 0.0;      // 95th percentile of |e|
  double binding_abs_m = 0.0;  // |e| of the sample that sets sigma
};

// `samples` are reordered (by |e|). NaN samples must not be passed.
OverboundResult gaussian_overbound(std::span<double> samples, double max_tail = 0.5);

// The overbound holds on the samples: P_emp(|e| > t) <= 2 Q(t / sigma) at every sample's |e|
// whose tail is at most max_tail (an independent check of gaussian_overbound, by direct
// counting; O(n log n)).
bool overbounds(std::span<const double> samples, double sigma_m, double max_tail = 0.5);

// Elevation-binned table of overbounds for one class of signals.
struct OverboundBin {
  double el_min_deg = 0.0, el_max_deg = 90.0;
  OverboundResult r;
};
// bins_deg: ascending bin edges (e.g. 0 15 30 45 60 90); samples as (elevation deg, error m).
std::vector<OverboundBin> overbound_by_elevation(std::span<const double> bin_edges_deg,
                                                 std::span<const double> elevation_deg,
                                                 std::span<const double> error_m);

// Which rows of a table a signal takes its sigma from. The tables' class column: "all" (every
// signal, whatever its class), the simulator's true classes "LOS", "MULTIPATH", "NLOS", or an
// estimator's (a sat log's) "LOS", "CNLOS", "FNLOS", "UNKNOWN", as `canyon pr-errors --classes`
// writes them; case-insensitive.
enum class OverboundClass : std::uint8_t {
  kAll,
  kLos,
  kMultipath,
  kNlos,
  kCnlos,
  kFnlos,
  kUnknown
};

// An overbound table as the integrity monitor's nominal error model: sigma_ob by class and
// elevation bin (config/integrity/overbound_*.csv, written by `canyon pr-errors
// --overbound-out`). Fixed size, nothing allocated; empty (n_rows == 0) means not used.
struct OverboundTable {
  static constexpr int kMaxRows = 32;
  struct Row {
    OverboundClass cls = OverboundClass::kAll;
    double el_min_deg = 0.0, el_max_deg = 90.0;
    double sigma_m = 0.0;
    bool operator==(const Row&) const = default;
  };
  std::array<Row, kMaxRows> rows{};
  int n_rows = 0;

  bool empty() const { return n_rows == 0; }
  bool has(OverboundClass cls) const;
  // sigma_ob of a signal of class `cls` at `el_deg`: from the class's own rows when the table has
  // any, else from the "all" rows; below the lowest bin the lowest bin's sigma, above the highest
  // the highest's. NaN when the table has neither.
  double sigma_m(OverboundClass cls, double el_deg) const;
  bool operator==(const OverboundTable&) const = default;
};

// Parses a table's CSV text: '#' comments, a header naming at least class, el_min_deg,
// el_max_deg and sigma_ob_m (any order, other columns ignored), then one row per bin with
// sigma_ob_m > 0 and el_min_deg < el_max_deg in [0, 90]; a row with an empty sigma_ob_m (a bin
// with fewer than two samples) is skipped. false with "line N: ..." in *error.
bool parse_overbound_table(std::string_view csv, OverboundTable* out, std::string* error);

}  // namespace canyon
