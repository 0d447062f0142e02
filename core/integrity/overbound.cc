// Two-sided Gaussian tail overbounds of error samples (see overbound.h).
#include "core/integrity/overbound.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <functional>
#include <limits>

#include "core/gnss/rinex_text.h"
#include "core/integrity/protection_level.h"

namespace canyon {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

using rinex_text::trim;

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const auto lower = [](char c) { return c >= 'A' && c <= 'Z' ? static_cast<char>(c + 32) : c; };
    if (lower(a[i]) != lower(b[i])) return false;
  }
  return true;
}

bool parse_class(std::string_view s, OverboundClass* c) {
  constexpr std::array<std::pair<std::string_view, OverboundClass>, 7> kNames{{
      {"all", OverboundClass::kAll},
      {"los", OverboundClass::kLos},
      {"multipath", OverboundClass::kMultipath},
      {"nlos", OverboundClass::kNlos},
      {"cnlos", OverboundClass::kCnlos},
      {"fnlos", OverboundClass::kFnlos},
      {"unknown", OverboundClass::kUnknown},
  }};
  for (const auto& [name, value] : kNames) {
    if (iequals(s, name)) {
      *c = value;
      return true;
    }
  }
  return false;
}

bool parse_number(std::string_view s, double* v) {
  s = trim(s);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(*v);
}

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

bool OverboundTable::has(OverboundClass cls) const {
  for (int i = 0; i < n_rows; ++i) {
    if (rows[i].cls == cls) return true;
  }
  return false;
}

double OverboundTable::sigma_m(OverboundClass cls, double el_deg) const {
  const OverboundClass use = has(cls) ? cls : OverboundClass::kAll;
  const Row* lowest = nullptr;
  const Row* highest = nullptr;
  for (int i = 0; i < n_rows; ++i) {
    const Row& r = rows[i];
    if (r.cls != use) continue;
    if (el_deg >= r.el_min_deg && el_deg < r.el_max_deg) return r.sigma_m;
    if (lowest == nullptr || r.el_min_deg < lowest->el_min_deg) lowest = &r;
    if (highest == nullptr || r.el_max_deg > highest->el_max_deg) highest = &r;
  }
  if (lowest == nullptr) return kNan;
  if (el_deg < lowest->el_min_deg) return lowest->sigma_m;
  if (el_deg >= highest->el_max_deg) return highest->sigma_m;
  // In a gap between bins: the larger sigma of the bins on either side (conservative).
  const Row* below = lowest;
  const Row* above = highest;
  for (int i = 0; i < n_rows; ++i) {
    const Row& r = rows[i];
    if (r.cls != use) continue;
    if (r.el_max_deg <= el_deg && r.el_max_deg >= below->el_max_deg) below = &r;
    if (r.el_min_deg > el_deg && r.el_min_deg <= above->el_min_deg) above = &r;
  }
  return std::max(below->sigma_m, above->sigma_m);
}

bool parse_overbound_table(std::string_view csv, OverboundTable* out, std::string* error) {
  OverboundTable t;
  constexpr int kColumns = 4;  // class, el_min_deg, el_max_deg, sigma_ob_m
  constexpr std::array<std::string_view, kColumns> kNeeded{"class", "el_min_deg", "el_max_deg",
                                                           "sigma_ob_m"};
  std::array<int, kColumns> column{-1, -1, -1, -1};
  bool header = false;
  int line_no = 0;
  const auto fail = [&](const std::string& what) {
    *error = "line " + std::to_string(line_no) + ": " + what;
    return false;
  };
  while (!csv.empty()) {
    const std::size_t nl = csv.find('\n');
    const std::string_view line = trim(csv.substr(0, nl));
    csv.remove_prefix(nl == std::string_view::npos ? csv.size() : nl + 1);
    ++line_no;
    if (line.empty() || line.front() == '#') continue;
    // The fields of the line, at most 16.
    std::array<std::string_view, 16> f{};
    int n = 0;
    for (std::string_view rest = line;; ++n) {
      if (n == static_cast<int>(f.size())) return fail("more than 16 columns");
      const std::size_t comma = rest.find(',');
      f[n] = trim(rest.substr(0, comma));
      if (comma == std::string_view::npos) {
        ++n;
        break;
      }
      rest.remove_prefix(comma + 1);
    }
    if (!header) {
      for (int k = 0; k < kColumns; ++k) {
        for (int i = 0; i < n; ++i) {
          if (f[i] == kNeeded[k]) column[k] = i;
        }
        if (column[k] < 0)
          return fail("the header has no column '" + std::string(kNeeded[k]) + "'");
      }
      header = true;
      continue;
    }
    for (int k = 0; k < kColumns; ++k) {
      if (column[k] >= n) return fail("no value for " + std::string(kNeeded[k]));
    }
    OverboundTable::Row r;
    if (!parse_class(f[column[0]], &r.cls)) {
      return fail("class '" + std::string(f[column[0]]) +
                  "' is not one of all, LOS, MULTIPATH, NLOS, CNLOS, FNLOS, UNKNOWN");
    }
    if (!parse_number(f[column[1]], &r.el_min_deg) || !parse_number(f[column[2]], &r.el_max_deg) ||
        !(r.el_min_deg >= 0.0 && r.el_min_deg < r.el_max_deg && r.el_max_deg <= 90.0)) {
      return fail("el_min_deg '" + std::string(f[column[1]]) + "', el_max_deg '" +
                  std::string(f[column[2]]) + "': need 0 <= el_min_deg < el_max_deg <= 90");
    }
    if (f[column[3]].empty()) continue;  // a bin without enough samples
    if (!parse_number(f[column[3]], &r.sigma_m) || !(r.sigma_m > 0.0)) {
      return fail("sigma_ob_m '" + std::string(f[column[3]]) + "' is not a number > 0");
    }
    if (t.n_rows == OverboundTable::kMaxRows) {
      return fail("more than " + std::to_string(OverboundTable::kMaxRows) + " rows");
    }
    t.rows[t.n_rows++] = r;
  }
  if (!header) {
    *error = "no header line";
    return false;
  }
  if (t.empty()) {
    *error = "no rows";
    return false;
  }
  *out = t;
  return true;
}

}  // namespace canyon
