// Two-sided Gaussian tail overbounds of error samples (see overbound.h).
#include "core/integrity/overbound.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "core/integrity/protection_level.h"

namespace canyon {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

}  // namespace

OverboundResult gaussian_overbound(std::span<double> samples, double max_tail) {
  OverboundResult r;
  r.n = static_cast<int>(samples.size());
  r.sigma_m = kNan;
  if (samples.empty()) {
    r.mean_m = r.std_m = r.median_m = r.p95_abs_m = r.binding_abs_m = kNan;
    return r;
  }
  double sum = 0.0, sum2 = 0.0;
  for (const double e : samples) {
    sum += e;
    sum2 += e * e;
  }
  const double n = static_cast<double>(r.n);
  r.mean_m = sum / n;
  r.std_m = std::sqrt(std::max(0.0, sum2 / n - r.mean_m * r.mean_m));
  std::sort(samples.begin(), samples.end());
  r.median_m = r.n % 2 == 1 ? samples[r.n / 2] : 0.5 * (samples[r.n / 2 - 1] + samples[r.n / 2]);
  // |e| in descending order: the k-th (1-based) has k samples at or above it.
  for (double& e : samples) e = std::fabs(e);
  std::sort(samples.begin(), samples.end(), std::greater<>());
  r.p95_abs_m = samples[static_cast<std::size_t>(std::floor(0.05 * (n - 1)))];
  // For t just below |e|_(k) the empirical tail P(|e| > t) is k / n; 2 Q(t / sigma) must reach
  // it, out to the tail max_tail.
  double sigma = 0.0;
  for (int k = 1; k < r.n && k <= max_tail * n; ++k) {
    const double a = samples[k - 1];
    const double z = normal_tail_inverse(0.5 * k / n);
    if (!(z > 0.0)) break;
    const double s = a / z;
    if (s > sigma) {
      sigma = s;
      r.binding_abs_m = a;
    }
  }
  if (r.n >= 2) r.sigma_m = sigma;
  return r;
}

bool overbounds(std::span<const double> samples, double sigma_m, double max_tail) {
  std::vector<double> a(samples.size());
  std::transform(samples.begin(), samples.end(), a.begin(), [](double e) { return std::fabs(e); });
  std::sort(a.begin(), a.end());
  const double n = static_cast<double>(a.size());
  for (const double t : a) {
    // Samples at or above t: the tail just below t.
    const double count = static_cast<double>(a.end() - std::lower_bound(a.begin(), a.end(), t));
    if (count > max_tail * n) continue;  // the core: not bounded by construction
    if (2.0 * normal_tail(t / sigma_m) < count / n * (1.0 - 1e-12)) return false;
  }
  return true;
}

std::vector<OverboundBin> overbound_by_elevation(std::span<const double> bin_edges_deg,
                                                 std::span<const double> elevation_deg,
                                                 std::span<const double> error_m) {
  std::vector<OverboundBin> bins;
  std::vector<double> v;
  for (std::size_t b = 0; b + 1 < bin_edges_deg.size(); ++b) {
    OverboundBin bin;
    bin.el_min_deg = bin_edges_deg[b];
    bin.el_max_deg = bin_edges_deg[b + 1];
    v.clear();
    for (std::size_t i = 0; i < elevation_deg.size() && i < error_m.size(); ++i) {
      const double el = elevation_deg[i];
      const bool last = b + 2 == bin_edges_deg.size();
      if (el >= bin.el_min_deg && (el < bin.el_max_deg || (last && el <= bin.el_max_deg)) &&
          std::isfinite(error_m[i])) {
        v.push_back(error_m[i]);
      }
    }
    bin.r = gaussian_overbound(v);
    bins.push_back(bin);
  }
  return bins;
}

}  // namespace canyon
