// Simulated against real observations of the same epochs (see sim_vs_real.h).
#include "tools/lib/sim_vs_real.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>

#include "core/gnss/pseudorange_model.h"
#include "tools/lib/csv_rows.h"
#include "tools/lib/eval.h"

namespace canyon {
namespace {

// The model's classes in report order; NO_MODEL and the aggregates follow.
constexpr std::array<std::string_view, 6> kModelClasses = {
    "LOS", "MULTIPATH", "NLOS_REFLECTED", "NLOS_TWO_BOUNCE", "DIFFRACTED", "BLOCKED"};
constexpr std::string_view kNoModel = "NO_MODEL";
constexpr std::string_view kNlosAny = "NLOS_ANY";  // reflected, two-bounce or diffracted
constexpr std::string_view kAll = "all";

using EpochKey = std::pair<int, long long>;  // week, tow on a 0.1 s grid
EpochKey epoch_key(GnssTime t) { return {t.week(), std::llround(t.tow_s() * 10.0)}; }

bool is_nlos(std::string_view cls) {
  return cls == "NLOS_REFLECTED" || cls == "NLOS_TWO_BOUNCE" || cls == "DIFFRACTED";
}

bool in_ranges(const SimVsRealOptions& o, GnssTime t) {
  if (o.tow_ranges.empty()) return true;
  const double tow = t.tow_s();
  return std::any_of(o.tow_ranges.begin(), o.tow_ranges.end(),
                     [&](const auto& r) { return tow >= r.first - 0.5 && tow < r.second + 0.5; });
}

// Tracked signals of the compared systems: satellite -> C/N0 (NaN when not reported).
std::map<SatId, double> tracked(const ObsEpoch& ep, const SimVsRealOptions& o) {
  std::map<SatId, double> out;
  for (const SatObs& so : ep.sats) {
    if (std::find(o.systems.begin(), o.systems.end(), so.sat.sys) == o.systems.end()) continue;
    const SignalObs* sig = primary_signal(so);
    if (sig == nullptr) continue;
    out[so.sat] = sig->cn0_dbhz > 0.0 ? sig->cn0_dbhz : NAN;
  }
  return out;
}

// The simulated epoch within tol of t, or null (sim sorted by time).
const ObsEpoch* sim_at(const std::vector<ObsEpoch>& sim, GnssTime t, double tol_s) {
  const auto it = std::lower_bound(sim.begin(), sim.end(), t.plus_s(-tol_s),
                                   [](const ObsEpoch& e, GnssTime x) { return e.t < x; });
  if (it == sim.end() || std::fabs(it->t - t) > tol_s) return nullptr;
  return &*it;
}

std::string num(double v, int decimals) {
  if (!std::isfinite(v)) return "-";
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return buf;
}

double mean_of(const std::vector<double>& v) {
  double s = 0.0;
  int n = 0;
  for (double x : v) {
    if (std::isfinite(x)) {
      s += x;
      ++n;
    }
  }
  return n > 0 ? s / n : NAN;
}

std::vector<double> sorted_finite(const std::vector<double>& v, bool absolute) {
  std::vector<double> out;
  for (double x : v) {
    if (std::isfinite(x)) out.push_back(absolute ? std::fabs(x) : x);
  }
  std::sort(out.begin(), out.end());
  return out;
}

double pct(const std::vector<double>& v, double p, bool absolute) {
  const std::vector<double> s = sorted_finite(v, absolute);
  return s.empty() ? NAN : percentile_sorted(s, p);
}

}  // namespace

double ks_statistic(std::vector<double> a, std::vector<double> b) {
  a = sorted_finite(a, false);
  b = sorted_finite(b, false);
  if (a.empty() || b.empty()) return NAN;
  std::size_t i = 0, j = 0;
  double d = 0.0;
  while (i < a.size() && j < b.size()) {
    const double x = std::min(a[i], b[j]);
    while (i < a.size() && a[i] <= x) ++i;
    while (j < b.size() && b[j] <= x) ++j;
    d = std::max(d, std::fabs(static_cast<double>(i) / static_cast<double>(a.size()) -
                              static_cast<double>(j) / static_cast<double>(b.size())));
  }
  return d;
}

Result<SimVsReal> compare_sim_real(const std::vector<ObsEpoch>& real,
                                   const std::vector<ObsEpoch>& sim, const EphemerisStore& eph,
                                   const Truth& truth, std::string_view classes_csv,
                                   const SimVsRealOptions& options,
                                   std::span<const std::pair<GnssTime, double>> sim_clock) {
  // The model's classes, per epoch.
  std::map<EpochKey, std::map<SatId, std::string>> model;
  std::string bad_sat;
  auto rows = for_each_row(classes_csv, "sat classes", {"week", "tow", "sat", "class"},
                           [&](const std::vector<std::string_view>& v) {
                             const std::optional<SatId> sat = SatId::parse(v[2]);
                             if (!sat) {
                               bad_sat = std::string(v[2]);
                               return;
                             }
                             const GnssTime t = GnssTime::from_week_tow(
                                 static_cast<int>(csv_to_double(v[0])), csv_to_double(v[1]));
                             model[epoch_key(t)][*sat] = std::string(v[3]);
                           });
  if (!rows) return rows.error();
  if (!bad_sat.empty()) return Error{"sat classes: bad satellite '" + bad_sat + "'"};
  if (model.empty()) return Error{"sat classes: no rows"};

  SimVsReal out;
  std::map<std::string, ClassComparison, std::less<>> by_class;
  for (std::string_view c : kModelClasses) by_class[std::string(c)].cls = std::string(c);
  for (std::string_view c : {kNoModel, kNlosAny, kAll}) by_class[std::string(c)].cls = c;
  auto add_to = [&](std::string_view cls, auto&& fn) {
    auto it = by_class.find(cls);
    if (it == by_class.end()) it = by_class.emplace(std::string(cls), ClassComparison{}).first;
    it->second.cls = std::string(cls);
    fn(it->second);
    if (is_nlos(cls)) fn(by_class[std::string(kNlosAny)]);
    fn(by_class[std::string(kAll)]);
  };

  std::vector<ObsEpoch> real_kept, sim_kept;
  std::vector<double> jaccards;
  for (const ObsEpoch& re : real) {
    if (re.flag > 1 || !in_ranges(options, re.t)) continue;
    const ObsEpoch* se = sim_at(sim, re.t, options.match_tolerance_s);
    const auto mit = model.find(epoch_key(re.t));
    if (se == nullptr || mit == model.end()) {
      ++out.real_epochs_without_sim;
      continue;
    }
    real_kept.push_back(re);
    sim_kept.push_back(*se);
    const std::map<SatId, double> r = tracked(re, options), s = tracked(*se, options);
    EpochComparison ec;
    ec.t = re.t;
    // The sets hold the satellites the model has a row for: one it cannot simulate (no
    // ephemeris, below the mask) is counted apart, not against the simulation.
    for (const auto& [sat, cn0] : r) {
      if (mit->second.count(sat) == 0) {
        ++ec.real_no_model;
        continue;
      }
      ++ec.real_tracked;
      ec.both += s.count(sat) > 0 ? 1 : 0;
    }
    for (const auto& [sat, cn0] : s) ec.sim_tracked += mit->second.count(sat) > 0 ? 1 : 0;
    const int uni = ec.real_tracked + ec.sim_tracked - ec.both;
    ec.jaccard = uni > 0 ? static_cast<double>(ec.both) / uni : 1.0;
    out.epochs.push_back(ec);
    jaccards.push_back(ec.jaccard);
    for (const auto& [sat, cls] : mit->second) {
      const auto ri = r.find(sat), si = s.find(sat);
      add_to(cls, [&](ClassComparison& c) {
        ++c.model_n;
        if (ri != r.end()) {
          ++c.real_tracked;
          c.real_cn0_dbhz.push_back(ri->second);
        }
        if (si != s.end()) {
          ++c.sim_tracked;
          c.sim_cn0_dbhz.push_back(si->second);
        }
        if (ri != r.end() && si != s.end()) ++c.both_tracked;
      });
    }
    // Tracked signals of satellites the model has no row for.
    for (const std::map<SatId, double>* m : {&r, &s}) {
      for (const auto& entry : *m) {
        if (mit->second.count(entry.first) > 0) continue;
        const bool is_real = m == &r;
        const double cn0 = entry.second;
        add_to(kNoModel, [&](ClassComparison& c) {
          if (is_real) {
            ++c.real_tracked;
            c.real_cn0_dbhz.push_back(cn0);
          } else {
            ++c.sim_tracked;
            c.sim_cn0_dbhz.push_back(cn0);
          }
        });
      }
    }
  }
  if (out.epochs.empty()) {
    return Error{"no real epoch (in the ranges) has a simulated epoch and model classes"};
  }

  PrErrorsOptions po;
  po.match_tolerance_s = options.match_tolerance_s;
  for (int pass = 0; pass < 2; ++pass) {
    const bool is_real = pass == 0;
    Result<PrErrors> e = compute_pr_errors(is_real ? real_kept : sim_kept, eph, truth, classes_csv,
                                           po, is_real ? decltype(sim_clock){} : sim_clock);
    if (!e) return Error{std::string(is_real ? "real" : "simulated") + ": " + e.error().message};
    for (const PrErrorRow& row : e->rows) {
      if (!std::isfinite(row.e.error_m)) continue;
      if (std::find(options.systems.begin(), options.systems.end(), row.e.sat.sys) ==
          options.systems.end()) {
        continue;
      }
      std::string_view cls = kNoModel;
      if (!row.cls.empty()) cls = row.cls;
      add_to(cls, [&](ClassComparison& c) {
        (is_real ? c.real_error_m : c.sim_error_m).push_back(row.e.error_m);
      });
    }
  }

  for (std::string_view c : kModelClasses) out.classes.push_back(by_class[std::string(c)]);
  for (const auto& [name, c] : by_class) {
    const bool fixed =
        std::find(kModelClasses.begin(), kModelClasses.end(), name) != kModelClasses.end() ||
        name == kNoModel || name == kNlosAny || name == kAll;
    if (!fixed) out.classes.push_back(c);  // a class this code does not know: still reported
  }
  for (std::string_view c : {kNoModel, kNlosAny, kAll}) {
    out.classes.push_back(by_class[std::string(c)]);
  }
  double rs = 0.0, ss = 0.0, nm = 0.0;
  for (const EpochComparison& e : out.epochs) {
    rs += e.real_tracked;
    ss += e.sim_tracked;
    nm += e.real_no_model;
  }
  const auto n = static_cast<double>(out.epochs.size());
  out.real_mean_tracked = rs / n;
  out.real_mean_no_model = nm / n;
  out.sim_mean_tracked = ss / n;
  out.mean_jaccard = mean_of(jaccards);
  out.median_jaccard = pct(jaccards, 50.0, false);
  return out;
}

std::string format_sim_vs_real(const SimVsReal& r) {
  std::string s;
  s += "| epochs | real signals/epoch | sim signals/epoch | sim/real | Jaccard mean | Jaccard "
       "median |\n| --- | --- | --- | --- | --- | --- |\n";
  s += "| " + std::to_string(r.epochs.size()) + " | " + num(r.real_mean_tracked, 2) + " | " +
       num(r.sim_mean_tracked, 2) + " | " + num(r.sim_mean_tracked / r.real_mean_tracked, 3) +
       " | " + num(r.mean_jaccard, 3) + " | " + num(r.median_jaccard, 3) + " |\n";
  if (r.real_mean_no_model > 0.0) {
    s += "(real also tracks " + num(r.real_mean_no_model, 2) +
         " signals/epoch of satellites the model has no row for: NO_MODEL below, not in the "
         "sets)\n";
  }
  if (r.real_epochs_without_sim > 0) {
    s += "(" + std::to_string(r.real_epochs_without_sim) +
         " real epochs in the ranges without a simulated epoch: not compared)\n";
  }
  s += "\n| model class | sat-epochs | real tracked | sim tracked | both | C/N0 mean real | "
       "C/N0 mean sim | C/N0 KS | err n real / sim | err median real m | err median sim m | "
       "p95 abs real m | p95 abs sim m | err KS |\n"
       "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
  for (const ClassComparison& c : r.classes) {
    if (c.model_n == 0 && c.real_tracked == 0 && c.sim_tracked == 0) continue;
    auto share = [&](int k) {
      return std::to_string(k) +
             (c.model_n > 0 ? " (" + num(100.0 * k / c.model_n, 0) + " %)" : std::string());
    };
    s += "| " + c.cls + " | " + std::to_string(c.model_n) + " | " + share(c.real_tracked) + " | " +
         share(c.sim_tracked) + " | " + std::to_string(c.both_tracked) + " | " +
         num(mean_of(c.real_cn0_dbhz), 1) + " | " + num(mean_of(c.sim_cn0_dbhz), 1) + " | " +
         num(ks_statistic(c.real_cn0_dbhz, c.sim_cn0_dbhz), 3) + " | " +
         std::to_string(c.real_error_m.size()) + " / " + std::to_string(c.sim_error_m.size()) +
         " | " + num(pct(c.real_error_m, 50.0, false), 2) + " | " +
         num(pct(c.sim_error_m, 50.0, false), 2) + " | " + num(pct(c.real_error_m, 95.0, true), 2) +
         " | " + num(pct(c.sim_error_m, 95.0, true), 2) + " | " +
         num(ks_statistic(c.real_error_m, c.sim_error_m), 3) + " |\n";
  }
  return s;
}

std::string format_sim_vs_real_epochs_csv(const SimVsReal& r) {
  std::string s = "week,tow,real_tracked,sim_tracked,both,jaccard,real_no_model\n";
  for (const EpochComparison& e : r.epochs) {
    s += std::to_string(e.t.week()) + ',' + num(e.t.tow_s(), 3) + ',' +
         std::to_string(e.real_tracked) + ',' + std::to_string(e.sim_tracked) + ',' +
         std::to_string(e.both) + ',' + num(e.jaccard, 4) + ',' + std::to_string(e.real_no_model) +
         '\n';
  }
  return s;
}

}  // namespace canyon
