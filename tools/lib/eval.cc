// Solution-vs-truth matching, error statistics and their text/JSON reports.
#include "tools/lib/eval.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "core/geo/geodesy.h"

namespace canyon {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Index of the element of sorted `items` nearest to t, or -1 when none lies within tol_ns. Only
// the two neighbours of t's insertion point can be nearest.
template <typename T, typename GetTime>
int nearest_within(const std::vector<T>& items, GnssTime t, std::int64_t tol_ns, GetTime get) {
  const auto it = std::lower_bound(items.begin(), items.end(), t,
                                   [&](const T& a, GnssTime b) { return get(a) < b; });
  int best = -1;
  std::int64_t best_d = tol_ns;
  if (it != items.end() && get(*it).ns - t.ns <= best_d) {
    best_d = get(*it).ns - t.ns;
    best = static_cast<int>(it - items.begin());
  }
  if (it != items.begin() && t.ns - get(*(it - 1)).ns < best_d + (best < 0 ? 1 : 0)) {
    best = static_cast<int>(it - 1 - items.begin());
  }
  return best;
}

EpochError make_error(GnssTime t_truth, const Eigen::Vector3d& truth_ecef, const SolutionEpoch& s) {
  EpochError e;
  e.t_truth = t_truth;
  e.t_solution = s.t;
  e.enu_m = geo::ecef_to_enu(s.ecef_m, truth_ecef);
  e.err_2d_m = std::hypot(e.enu_m.x(), e.enu_m.y());
  e.err_3d_m = e.enu_m.norm();
  e.q = s.q;
  return e;
}

void finish(EvalResult* r, const EvalOptions& options, const std::vector<SolutionEpoch>& sol,
            GnssTime window_start) {
  r->n_matched = static_cast<int>(r->epochs.size());
  r->availability_pct =
      r->n_evaluated > 0 ? 100.0 * r->n_matched / static_cast<double>(r->n_evaluated) : kNaN;
  std::vector<double> e2, e3;
  for (const EpochError& e : r->epochs) {
    e2.push_back(e.err_2d_m);
    e3.push_back(e.err_3d_m);
  }
  r->err_2d = compute_stats(std::move(e2));
  r->err_3d = compute_stats(std::move(e3));
  std::vector<double> e3_fixed;
  for (const EpochError& e : r->epochs) {
    if (e.q != 1) continue;
    e3_fixed.push_back(e.err_3d_m);
    if (e.err_3d_m > options.wrong_fix_threshold_m) ++r->n_wrong_fix;
  }
  r->n_fixed = static_cast<int>(e3_fixed.size());
  r->err_3d_fixed = compute_stats(std::move(e3_fixed));
  r->fix_rate_pct = r->n_evaluated > 0 ? 100.0 * r->n_fixed / r->n_evaluated : kNaN;
  r->wrong_fix_rate_pct = r->n_fixed > 0 ? 100.0 * r->n_wrong_fix / r->n_fixed : kNaN;
  r->ttff_s = kNaN;
  GnssTime start = window_start;
  bool have_start = options.window_start.has_value();
  for (const SolutionEpoch& s : sol) {
    if (s.t < window_start) continue;
    if (!have_start) {
      start = s.t;
      have_start = true;
    }
    if (s.q == 1) {
      r->ttff_s = s.t - start;
      break;
    }
  }
}

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.4f", v);
  return buf;
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      out += buf;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string stats_json(const ErrorStats& s) {
  return "{\"mean_m\":" + json_number(s.mean_m) + ",\"std_m\":" + json_number(s.std_m) +
         ",\"max_m\":" + json_number(s.max_m) + ",\"rms_m\":" + json_number(s.rms_m) +
         ",\"p50_m\":" + json_number(s.p50_m) + ",\"p95_m\":" + json_number(s.p95_m) + "}";
}

}  // namespace

std::vector<SolutionEpoch> solution_epochs(const std::vector<PosRecord>& records) {
  std::vector<SolutionEpoch> out;
  out.reserve(records.size());
  for (const PosRecord& r : records) out.push_back({r.t, r.ecef_m, r.q});
  return out;
}

double percentile_sorted(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return kNaN;
  const double rank = std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(sorted.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(rank));
  const std::size_t hi = std::min(lo + 1, sorted.size() - 1);
  const double frac = rank - static_cast<double>(lo);
  return sorted[lo] + frac * (sorted[hi] - sorted[lo]);
}

ErrorStats compute_stats(std::vector<double> values) {
  ErrorStats s;
  if (values.empty()) return {kNaN, kNaN, kNaN, kNaN, kNaN, kNaN};
  std::sort(values.begin(), values.end());
  const double n = static_cast<double>(values.size());
  double sum = 0.0, sum_sq = 0.0;
  for (double v : values) {
    sum += v;
    sum_sq += v * v;
  }
  s.mean_m = sum / n;
  double var = 0.0;
  for (double v : values) var += (v - s.mean_m) * (v - s.mean_m);
  s.std_m = std::sqrt(var / n);
  s.max_m = values.back();
  s.rms_m = std::sqrt(sum_sq / n);
  s.p50_m = percentile_sorted(values, 50.0);
  s.p95_m = percentile_sorted(values, 95.0);
  return s;
}

bool in_tow_ranges(const EvalOptions& options, GnssTime t) {
  if (options.tow_ranges.empty()) return true;
  const double tow = t.tow_s();
  for (const EvalOptions::TowRange& r : options.tow_ranges) {
    if (tow >= r.first_s - 0.5 && tow < r.last_s + 0.5) return true;
  }
  return false;
}

EvalResult evaluate(const std::vector<SolutionEpoch>& solution_in, const Truth& truth,
                    const EvalOptions& options) {
  std::vector<SolutionEpoch> sol = solution_in;
  std::stable_sort(sol.begin(), sol.end(),
                   [](const SolutionEpoch& a, const SolutionEpoch& b) { return a.t < b.t; });
  std::vector<GnssTime> common;
  if (options.common_with) {
    common = *options.common_with;
    std::sort(common.begin(), common.end());
  }
  const std::int64_t tol_ns = std::llround(options.match_tolerance_s * 1e9);
  const auto sol_time = [](const SolutionEpoch& s) { return s.t; };
  const auto plain_time = [](const GnssTime& t) { return t; };

  EvalResult r;
  r.n_truth = static_cast<int>(truth.epochs.size());
  r.n_solution = static_cast<int>(sol.size());

  // The availability window: explicit, else the solution span widened by the tolerance, else
  // (no solution at all) everything.
  GnssTime w0 = GnssTime::from_ns(std::numeric_limits<std::int64_t>::min());
  GnssTime w1 = GnssTime::from_ns(std::numeric_limits<std::int64_t>::max());
  if (!sol.empty()) {
    w0 = GnssTime::from_ns(sol.front().t.ns - tol_ns);
    w1 = GnssTime::from_ns(sol.back().t.ns + tol_ns);
  }
  if (options.window_start) w0 = *options.window_start;
  if (options.window_end) w1 = *options.window_end;
  const auto in_window = [&](GnssTime t) {
    return w0 <= t && t <= w1 && in_tow_ranges(options, t);
  };
  const auto in_common = [&](GnssTime t) {
    return !options.common_with || nearest_within(common, t, tol_ns, plain_time) >= 0;
  };

  if (truth.is_static) {
    if (truth.epochs.empty()) return r;
    const Eigen::Vector3d& p = truth.epochs.front().ecef_m;
    for (const SolutionEpoch& s : sol) {
      if (in_window(s.t) && in_common(s.t)) r.epochs.push_back(make_error(s.t, p, s));
    }
    if (options.common_with) {
      r.n_evaluated = static_cast<int>(std::count_if(common.begin(), common.end(), in_window));
    } else if (sol.size() >= 2) {
      // Expected epochs at the solution's nominal rate; the median interval is immune to gaps.
      std::vector<std::int64_t> dt;
      for (std::size_t i = 1; i < sol.size(); ++i) dt.push_back(sol[i].t.ns - sol[i - 1].t.ns);
      std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
      const std::int64_t step = dt[dt.size() / 2];
      const GnssTime a = options.window_start ? *options.window_start : sol.front().t;
      const GnssTime b = options.window_end ? *options.window_end : sol.back().t;
      int expected = step > 0 ? static_cast<int>(std::llround((b - a) * 1e9 / step)) + 1 : 1;
      if (!options.tow_ranges.empty() && step > 0) {
        // Grid epochs a + k step of [a, b] inside a range [lo, hi) (in every week the window
        // touches, for a window across a rollover).
        expected = 0;
        const auto ceil_div = [](std::int64_t x, std::int64_t y) {
          return x >= 0 ? (x + y - 1) / y : -((-x) / y);
        };
        const auto floor_div = [](std::int64_t x, std::int64_t y) {
          return x >= 0 ? x / y : -((-x + y - 1) / y);
        };
        for (int week = a.week(); week <= b.week(); ++week) {
          for (const EvalOptions::TowRange& tr : options.tow_ranges) {
            const std::int64_t lo = GnssTime::from_week_tow(week, tr.first_s - 0.5).ns - a.ns;
            const std::int64_t hi = GnssTime::from_week_tow(week, tr.last_s + 0.5).ns - a.ns;
            const std::int64_t k0 = std::max<std::int64_t>(0, ceil_div(lo, step));
            const std::int64_t k1 = std::min(floor_div(b.ns - a.ns, step), floor_div(hi - 1, step));
            if (k1 >= k0) expected += static_cast<int>(k1 - k0 + 1);
          }
        }
      }
      r.n_evaluated = std::max(expected, static_cast<int>(r.epochs.size()));
    } else {
      r.n_evaluated = static_cast<int>(r.epochs.size());
    }
    finish(&r, options, sol, w0);
    return r;
  }

  for (const TruthEpoch& te : truth.epochs) {
    if (!in_window(te.t) || !in_common(te.t)) continue;
    ++r.n_evaluated;
    const int k = nearest_within(sol, te.t, tol_ns, sol_time);
    if (k >= 0) r.epochs.push_back(make_error(te.t, te.ecef_m, sol[static_cast<std::size_t>(k)]));
  }
  finish(&r, options, sol, w0);
  return r;
}

std::string format_eval_table(const std::vector<EvalResult>& results) {
  std::size_t label_w = 8;
  for (const EvalResult& r : results) label_w = std::max(label_w, r.label.size());
  std::string out;
  char buf[512];
  std::snprintf(buf, sizeof(buf), "%-*s %7s %7s %7s %7s", static_cast<int>(label_w), "solution",
                "n_truth", "n_eval", "matched", "avail%");
  out += buf;
  for (const char* dim : {"2D", "3D"}) {
    for (const char* stat : {"mean", "std", "max", "rms", "p50", "p95"}) {
      std::snprintf(buf, sizeof(buf), " %8s", (std::string(dim) + "_" + stat).c_str());
      out += buf;
    }
  }
  out += "    fix%  wrong%  ttff_s\n";
  const auto num = [](double v) {
    char b[32];
    if (std::isfinite(v))
      std::snprintf(b, sizeof(b), " %8.3f", v);
    else
      std::snprintf(b, sizeof(b), " %8s", "-");
    return std::string(b);
  };
  for (const EvalResult& r : results) {
    char avail[16];
    if (std::isfinite(r.availability_pct))
      std::snprintf(avail, sizeof(avail), "%.2f", r.availability_pct);
    else
      std::snprintf(avail, sizeof(avail), "-");
    std::snprintf(buf, sizeof(buf), "%-*s %7d %7d %7d %7s", static_cast<int>(label_w),
                  r.label.c_str(), r.n_truth, r.n_evaluated, r.n_matched, avail);
    out += buf;
    for (const ErrorStats* s : {&r.err_2d, &r.err_3d}) {
      out += num(s->mean_m) + num(s->std_m) + num(s->max_m) + num(s->rms_m) + num(s->p50_m) +
             num(s->p95_m);
    }
    const auto pct = [](double v, int width, int decimals) {
      char b[32];
      if (std::isfinite(v))
        std::snprintf(b, sizeof(b), " %*.*f", width, decimals, v);
      else
        std::snprintf(b, sizeof(b), " %*s", width, "-");
      return std::string(b);
    };
    out += pct(r.fix_rate_pct, 7, 2) + pct(r.wrong_fix_rate_pct, 7, 2) + pct(r.ttff_s, 7, 1);
    out += "\n";
  }
  return out;
}

std::string format_eval_json(const std::vector<EvalResult>& results) {
  std::string out = "{\"results\":[";
  for (std::size_t i = 0; i < results.size(); ++i) {
    const EvalResult& r = results[i];
    if (i) out += ",";
    out += "{\"label\":" + json_string(r.label) + ",\"n_truth\":" + std::to_string(r.n_truth) +
           ",\"n_solution\":" + std::to_string(r.n_solution) +
           ",\"n_evaluated\":" + std::to_string(r.n_evaluated) +
           ",\"n_matched\":" + std::to_string(r.n_matched) +
           ",\"availability_pct\":" + json_number(r.availability_pct) +
           ",\"err_2d\":" + stats_json(r.err_2d) + ",\"err_3d\":" + stats_json(r.err_3d) +
           ",\"n_fixed\":" + std::to_string(r.n_fixed) +
           ",\"fix_rate_pct\":" + json_number(r.fix_rate_pct) +
           ",\"n_wrong_fix\":" + std::to_string(r.n_wrong_fix) +
           ",\"wrong_fix_rate_pct\":" + json_number(r.wrong_fix_rate_pct) +
           ",\"ttff_s\":" + json_number(r.ttff_s) +
           ",\"err_3d_fixed\":" + stats_json(r.err_3d_fixed) + "}";
  }
  return out + "]}\n";
}

std::string format_epoch_errors_csv(const EvalResult& result) {
  std::string out = "week,tow_truth,tow_solution,e_m,n_m,u_m,err_2d_m,err_3d_m\n";
  char buf[256];
  for (const EpochError& e : result.epochs) {
    std::snprintf(buf, sizeof(buf), "%d,%.3f,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f\n", e.t_truth.week(),
                  e.t_truth.tow_s(), e.t_solution.tow_s(), e.enu_m.x(), e.enu_m.y(), e.enu_m.z(),
                  e.err_2d_m, e.err_3d_m);
    out += buf;
  }
  return out;
}

}  // namespace canyon
