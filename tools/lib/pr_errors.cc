// Pseudorange errors against the ground truth, and their overbounds (see pr_errors.h).
#include "tools/lib/pr_errors.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <numbers>
#include <set>
#include <tuple>

#include "core/gnss/constants.h"
#include "drivers/io/file_reader.h"
#include "tools/lib/csv_rows.h"

namespace canyon {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

struct ClassRow {
  std::string cls;
  double excess_m = NAN;
};

// (week, tow on a 0.1 s grid, satellite).
using Key = std::tuple<int, long long, std::string>;
Key make_key(double week, double tow_s, std::string_view sat) {
  return {static_cast<int>(week), std::llround(tow_s * 10.0), std::string(sat)};
}

Result<std::map<Key, ClassRow>> read_classes(std::string_view csv) {
  std::map<Key, ClassRow> out;
  if (csv.empty()) return out;
  const std::string_view first_line = csv.substr(0, csv.find('\n'));
  const bool sat_log = first_line.find("los_class") != std::string_view::npos;
  const bool has_excess = first_line.find("excess_m") != std::string_view::npos;
  std::vector<std::string_view> need = {"week", "tow", "sat", sat_log ? "los_class" : "class"};
  if (!sat_log && has_excess) need.push_back("excess_m");
  auto r = for_each_row(csv, sat_log ? "sat log" : "labels", need,
                        [&](const std::vector<std::string_view>& v) {
                          ClassRow c{std::string(v[3]), NAN};
                          if (v.size() > 4) c.excess_m = csv_to_double(v[4]);
                          out[make_key(csv_to_double(v[0]), csv_to_double(v[1]), v[2])] = c;
                        });
  if (!r) return r.error();
  return out;
}

// The truth epoch within tol of t, or null.
const TruthEpoch* truth_at(const Truth& truth, GnssTime t, double tol_s) {
  if (truth.epochs.empty()) return nullptr;
  if (truth.is_static) return &truth.epochs.front();
  const auto it = std::lower_bound(truth.epochs.begin(), truth.epochs.end(), t,
                                   [](const TruthEpoch& e, GnssTime x) { return e.t < x; });
  const TruthEpoch* best = nullptr;
  double best_dt = tol_s;
  for (auto c = it == truth.epochs.begin() ? it : it - 1; c != truth.epochs.end() && c <= it; ++c) {
    const double dt = std::fabs(c->t - t);
    if (dt <= best_dt) {
      best_dt = dt;
      best = &*c;
    }
  }
  return best;
}

bool in_ranges(const PrErrorsOptions& o, GnssTime t) {
  if (o.tow_ranges.empty()) return true;
  const double tow = t.tow_s();
  return std::any_of(o.tow_ranges.begin(), o.tow_ranges.end(),
                     [&](const auto& r) { return tow >= r.first - 0.5 && tow < r.second + 0.5; });
}

std::string fixed(double v, int decimals) {
  if (!std::isfinite(v)) return "";
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return buf;
}

}  // namespace

Result<std::vector<std::pair<GnssTime, double>>> parse_receiver_clock_csv(std::string_view csv) {
  std::vector<std::pair<GnssTime, double>> out;
  auto r = for_each_row(
      csv, "receiver clock", {"week", "tow", "bias_s"},
      [&](const std::vector<std::string_view>& v) {
        out.emplace_back(
            GnssTime::from_week_tow(static_cast<int>(csv_to_double(v[0])), csv_to_double(v[1])),
            csv_to_double(v[2]));
      });
  if (!r) return r.error();
  std::sort(out.begin(), out.end());
  return out;
}

Result<std::vector<std::pair<GnssTime, double>>> read_receiver_clock_file(const std::string& path) {
  Result<std::string> text = read_file(path);
  if (!text) return Error{path + ": " + text.error().message};
  auto c = parse_receiver_clock_csv(*text);
  if (!c) return Error{path + ": " + c.error().message};
  return c;
}

Result<PrErrors> compute_pr_errors(const std::vector<ObsEpoch>& epochs, const EphemerisStore& eph,
                                   const Truth& truth, std::string_view classes_csv,
                                   const PrErrorsOptions& options,
                                   std::span<const std::pair<GnssTime, double>> clock) {
  auto classes = read_classes(classes_csv);
  if (!classes) return classes.error();
  PrErrors out;
  std::vector<PseudorangeError> errs;
  // Per epoch, by SatId::index(): the satellite's class row and whether it is a LOS reference.
  std::vector<const ClassRow*> cls(kMaxSatIndex);
  const auto los = std::make_unique<bool[]>(kMaxSatIndex);
  const std::span<const bool> reference =
      classes->empty() ? std::span<const bool>() : std::span<const bool>(los.get(), kMaxSatIndex);
  for (const ObsEpoch& ep : epochs) {
    if (!in_ranges(options, ep.t)) continue;
    const TruthEpoch* tr = truth_at(truth, ep.t, options.match_tolerance_s);
    if (tr == nullptr) {
      ++out.epochs_no_truth;
      continue;
    }
    ++out.epochs;
    const int week = ep.t.week();
    const double tow = ep.t.tow_s();
    std::fill(cls.begin(), cls.end(), nullptr);
    std::fill(los.get(), los.get() + kMaxSatIndex, false);
    for (const SatObs& so : ep.sats) {
      const int idx = so.sat.index();
      if (idx < 0 || idx >= kMaxSatIndex) continue;
      const auto it = classes->find(make_key(week, tow, so.sat.to_string()));
      if (it == classes->end()) continue;
      cls[idx] = &it->second;
      los[idx] = it->second.cls == "LOS";
    }
    PseudorangeErrorOptions model = options.model;
    if (!clock.empty()) {
      const auto c = std::lower_bound(
          clock.begin(), clock.end(), ep.t.plus_s(-options.match_tolerance_s),
          [](const std::pair<GnssTime, double>& a, GnssTime t) { return a.first < t; });
      if (c == clock.end() || std::fabs(c->first - ep.t) > options.match_tolerance_s) {
        --out.epochs;
        ++out.epochs_no_truth;
        continue;
      }
      model.known_clock_m = c->second * kSpeedOfLight_m_s;
    } else if (!classes->empty()) {
      // The LOS satellites set the clock; a group without one has no honest clock.
      model.clock_min_satellites = 1;
      model.clock_fallback_to_all = false;
    }
    pseudorange_errors_at(ep, eph, tr->ecef_m, model, reference, &errs);
    for (const PseudorangeError& e : errs) {
      PrErrorRow row{ep.t, e, "", NAN};
      const int idx = e.sat.index();
      if (idx >= 0 && idx < kMaxSatIndex && cls[idx] != nullptr) {
        row.cls = cls[idx]->cls;
        row.excess_m = cls[idx]->excess_m;
      }
      out.rows.push_back(row);
    }
  }
  return out;
}

std::string format_pr_errors_csv(const PrErrors& errors) {
  std::string s = "week,tow,sat,band,el_deg,az_deg,cn0_dbhz,class,clock_ref,error_m,excess_m\n";
  for (const PrErrorRow& r : errors.rows) {
    s += std::to_string(r.t.week()) + ',' + fixed(r.t.tow_s(), 3) + ',' + r.e.sat.to_string() +
         ',' + std::to_string(r.e.band) + ',' + fixed(r.e.el_rad * kRadToDeg, 2) + ',' +
         fixed(r.e.az_rad * kRadToDeg, 2) + ',' + fixed(r.e.cn0_dbhz, 1) + ',' + r.cls + ',' +
         (r.e.clock_reference ? "1" : "0") + ',' + fixed(r.e.error_m, 3) + ',' +
         fixed(r.excess_m, 3) + '\n';
  }
  return s;
}

std::vector<ClassOverbound> overbound_table(const PrErrors& errors,
                                            std::span<const double> bin_edges_deg) {
  std::set<std::string> names;
  for (const PrErrorRow& r : errors.rows) {
    if (!r.cls.empty()) names.insert(r.cls);
  }
  std::vector<std::string> order(names.begin(), names.end());
  order.push_back("all");
  std::vector<ClassOverbound> table;
  std::vector<double> el, err;
  for (const std::string& name : order) {
    el.clear();
    err.clear();
    for (const PrErrorRow& r : errors.rows) {
      if (!std::isfinite(r.e.error_m) || (name != "all" && r.cls != name)) continue;
      el.push_back(r.e.el_rad * kRadToDeg);
      err.push_back(r.e.error_m);
    }
    table.push_back({name, overbound_by_elevation(bin_edges_deg, el, err)});
  }
  return table;
}

std::string format_overbound_csv(const std::vector<ClassOverbound>& table) {
  std::string s = "class,el_min_deg,el_max_deg,n,mean_m,std_m,median_m,p95_abs_m,sigma_ob_m\n";
  for (const ClassOverbound& c : table) {
    for (const OverboundBin& b : c.bins) {
      s += c.cls + ',' + fixed(b.el_min_deg, 0) + ',' + fixed(b.el_max_deg, 0) + ',' +
           std::to_string(b.r.n) + ',' + fixed(b.r.mean_m, 2) + ',' + fixed(b.r.std_m, 2) + ',' +
           fixed(b.r.median_m, 2) + ',' + fixed(b.r.p95_abs_m, 2) + ',' + fixed(b.r.sigma_m, 2) +
           '\n';
    }
  }
  return s;
}

}  // namespace canyon
