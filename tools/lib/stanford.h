// Stanford diagrams (horizontal error vs HPL) and covariance consistency of a .pos solution
// against truth: region counts, availability at alert limits, normalized errors per axis.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "tools/lib/eval.h"
#include "tools/lib/pos_format.h"

namespace canyon {

// The regions of a Stanford diagram for alert limit AL (Tossaint, Samson et al., "The Stanford -
// ESA Integrity Diagram", ION GNSS 2007), plus the epochs with no protection level.
enum class StanfordRegion : int {
  kNormal,                 // err <= PL < AL
  kMisleading,             // PL < err < AL (MI)
  kHazardous,              // PL < AL <= err (HMI)
  kUnavailable,            // PL >= AL, err <= PL (the system says "do not use", rightly)
  kUnavailableMisleading,  // AL <= PL < err
  kFlagged,                // a separation test raised the alert (PL not relied on)
  kNoProtection,           // no protection level (unavailable)
};
inline constexpr int kStanfordRegions = 7;
std::string_view to_string(StanfordRegion r);

struct StanfordEpoch {
  GnssTime t;
  double err_h_m = 0.0, err_v_m = 0.0;
  double hpl_m = 0.0, vpl_m = 0.0;
  IntegrityStatus status = IntegrityStatus::kUnavailable;
  bool separation_fault = false;
  double z_e = 0.0, z_n = 0.0, z_u = 0.0;  // error over sigma per axis (NaN without sigma)
  double mahalanobis_2d = 0.0;             // sqrt(e^T C^-1 e) horizontal (NaN without cov)
  double sigma_major_m = 0.0;              // largest horizontal sigma (ellipse major axis)
};

struct StanfordStats {
  std::string label;
  double al_m = 10.0;
  int n_evaluated = 0;  // truth epochs that count (as EvalResult)
  int n_matched = 0;    // of which with a solution
  int n_with_pl = 0;    // matched epochs with integrity columns and a protection level
  std::array<int, kStanfordRegions> regions{};
  int mi_h = 0;         // matched epochs with err_h > HPL (any status with a PL)
  int mi_h_usable = 0;  // ... published as usable (status ok)
  int mi_v = 0;         // err_v > VPL
  // Epochs usable at AL 10 m and 3 m (PL available, no separation fault, HPL <= AL) over
  // n_evaluated, in percent, beside the plain availability.
  double avail_al10_pct = 0.0;
  double avail_al3_pct = 0.0;
  double plain_avail_pct = 0.0;
  double hpl_p50_m = 0.0;
  double hpl_p95_m = 0.0;
  // Consistency: share of matched epochs with a covariance whose 2-D Mahalanobis error is <= 3
  // (98.9 % for an honest Gaussian), and per axis |z| > 3 (0.27 %).
  int n_with_cov = 0;
  double within_3sigma_2d_pct = 0.0;
  double beyond_3sigma_e_pct = 0.0;
  double beyond_3sigma_n_pct = 0.0;
  double beyond_3sigma_u_pct = 0.0;
  // Large errors (> 100 m horizontal): bounded by their HPL, flagged (alert/fault/unavailable)
  // or neither (published as usable and unbounded).
  int n_over_100m = 0;
  int n_over_100m_bounded = 0;
  int n_over_100m_flagged = 0;
  std::vector<StanfordEpoch> epochs;  // matched, in time order
};

// Joins the matched epochs of `result` (from evaluate() on `records`) with the records' integrity
// columns and sigmas.
StanfordStats stanford_stats(const EvalResult& result, const std::vector<PosRecord>& records,
                             double al_m);
StanfordRegion stanford_region(const StanfordEpoch& e, double al_m);

// One table: regions, MI, availability at AL, HPL percentiles, consistency; then the worst epochs
// by normalized error.
std::string format_stanford_table(const std::vector<StanfordStats>& stats, int worst = 5);

// The diagram as SVG: log-log HPL (x) vs horizontal error (y), the diagonal and the AL lines,
// points coloured by region and the counts in the legend.
std::string render_stanford_svg(const StanfordStats& stats, const std::string& title);

}  // namespace canyon
