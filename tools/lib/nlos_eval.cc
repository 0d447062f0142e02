// NLOS detection scoring of a sat log against the simulator's labels.csv, and the reach ceiling
// of a LiDAR map in the simulator's scene.
#include "tools/lib/nlos_eval.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <tuple>

#include "drivers/io/file_reader.h"
#include "tools/lib/csv_rows.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/hdl32e_encoder.h"

namespace canyon {
namespace {

// (week, tow in tolerance units, sat): tow rounded to the tolerance grid, so two files agreeing
// to within the tolerance share a key (epochs are far more than a tolerance apart).
using Key = std::tuple<int, long long, std::string>;

Key make_key(double week, double tow_s, std::string_view sat, double tol_s) {
  return {static_cast<int>(week), std::llround(tow_s / (2.0 * tol_s)), std::string(sat)};
}

struct Label {
  std::string cls;
  double excess_m = NAN;
};

double median_of(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double quantile_of(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t i =
      std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(q * v.size())) - 1);
  return v[i];
}

void finish(NlosEvalResult* r, const std::vector<double>& errs) {
  r->precision = r->tp + r->fp == 0 ? NAN : static_cast<double>(r->tp) / (r->tp + r->fp);
  r->recall = r->tp + r->fn == 0 ? NAN : static_cast<double>(r->tp) / (r->tp + r->fn);
  const std::size_t all_nlos = r->tp + r->fn + r->unclassified_nlos;
  r->recall_all = all_nlos == 0 ? NAN : static_cast<double>(r->tp) / all_nlos;
  r->cnlos_true_nlos = errs.size();
  r->cnlos_delay_err_median_m = median_of(errs);
  r->cnlos_delay_err_p90_m = quantile_of(errs, 0.9);
}

}  // namespace

Result<NlosEvalResult> evaluate_nlos(std::string_view labels_csv, std::string_view sat_log_csv,
                                     const NlosEvalOptions& options) {
  return evaluate_nlos(labels_csv, sat_log_csv, options, nullptr);
}

Result<NlosEvalResult> evaluate_nlos(std::string_view labels_csv, std::string_view sat_log_csv,
                                     const NlosEvalOptions& options,
                                     std::vector<double>* delay_errors_m) {
  const double tol = options.match_tolerance_s;
  std::map<Key, Label> labels;
  auto r = for_each_row(labels_csv, "labels", {"week", "tow", "sat", "class", "excess_m"},
                        [&](const std::vector<std::string_view>& v) {
                          labels[make_key(csv_to_double(v[0]), csv_to_double(v[1]), v[2], tol)] =
                              Label{std::string(v[3]), csv_to_double(v[4])};
                        });
  if (!r) return r.error();
  NlosEvalResult out;
  std::vector<double> errs;
  r = for_each_row(
      sat_log_csv, "sat log", {"week", "tow", "sat", "class", "delay_m"},
      [&](const std::vector<std::string_view>& v) {
        const auto it = labels.find(make_key(csv_to_double(v[0]), csv_to_double(v[1]), v[2], tol));
        const std::string_view cls = v[3];
        const bool classified = cls == "LOS" || cls == "NLOS" || cls == "CNLOS" || cls == "FNLOS";
        if (it == labels.end()) {
          if (classified) ++out.unlabelled;
          return;
        }
        if (!classified) {
          ++out.unclassified;
          if (it->second.cls == "NLOS") ++out.unclassified_nlos;
          return;
        }
        ++out.matched;
        const bool truth_nlos = it->second.cls == "NLOS";
        const bool det_nlos = cls != "LOS";
        if (cls == "CNLOS") ++out.cnlos;
        if (cls == "FNLOS") ++out.fnlos;
        if (det_nlos && truth_nlos) ++out.tp;
        if (det_nlos && !truth_nlos) ++out.fp;
        if (!det_nlos && truth_nlos) ++out.fn;
        if (!det_nlos && !truth_nlos) ++out.tn;
        if (cls == "CNLOS" && truth_nlos) {
          const double d = csv_to_double(v[4]);
          if (std::isfinite(d) && std::isfinite(it->second.excess_m))
            errs.push_back(std::fabs(d - it->second.excess_m));
        }
      });
  if (!r) return r.error();
  finish(&out, errs);
  if (delay_errors_m != nullptr)
    delay_errors_m->insert(delay_errors_m->end(), errs.begin(), errs.end());
  return out;
}

NlosEvalResult merge_nlos_results(const std::vector<NlosEvalResult>& parts,
                                  const std::vector<std::vector<double>>& delay_errors) {
  NlosEvalResult m;
  std::vector<double> errs;
  for (const auto& p : parts) {
    m.matched += p.matched;
    m.unclassified += p.unclassified;
    m.unclassified_nlos += p.unclassified_nlos;
    m.unlabelled += p.unlabelled;
    m.tp += p.tp;
    m.fp += p.fp;
    m.fn += p.fn;
    m.tn += p.tn;
    m.cnlos += p.cnlos;
    m.fnlos += p.fnlos;
  }
  for (const auto& e : delay_errors) errs.insert(errs.end(), e.begin(), e.end());
  finish(&m, errs);
  return m;
}

Result<NlosEvalResult> evaluate_nlos_files(const std::string& labels_path,
                                           const std::string& sat_log_path,
                                           const NlosEvalOptions& options,
                                           std::vector<double>* delay_errors_m) {
  auto labels = read_file(labels_path);
  if (!labels) return labels.error();
  auto log = read_file(sat_log_path);
  if (!log) return log.error();
  return evaluate_nlos(*labels, *log, options, delay_errors_m);
}

std::string format_nlos_eval(const NlosEvalResult& r, std::string_view label) {
  char buf[640];
  std::snprintf(buf, sizeof(buf),
                "%-12.*s matched %zu (unclassified %zu, unlabelled %zu)  TP %zu FP %zu FN %zu TN "
                "%zu  precision %.3f recall %.3f (%.3f of all NLOS, %zu unclassified)  CNLOS %zu "
                "FNLOS %zu  CNLOS-true-NLOS %zu: |delay err| median %.2f m p90 %.2f m\n",
                static_cast<int>(label.size()), label.data(), r.matched, r.unclassified,
                r.unlabelled, r.tp, r.fp, r.fn, r.tn, r.precision, r.recall, r.recall_all,
                r.unclassified_nlos, r.cnlos, r.fnlos, r.cnlos_true_nlos,
                r.cnlos_delay_err_median_m, r.cnlos_delay_err_p90_m);
  return buf;
}

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// (week, tow in tolerance units): the epoch part of Key.
using EpochKey = std::pair<int, long long>;

EpochKey epoch_key(double week, double tow_s, double tol_s) {
  return {static_cast<int>(week), std::llround(tow_s / (2.0 * tol_s))};
}

std::string outside(const char* key, double v, double lo, double hi, const char* unit) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), "%s: %g outside [%g, %g] %s", key, v, lo, hi, unit);
  return buf;
}

}  // namespace

Result<ReachOptions> reach_options_from_scenario(const sim::Scenario& sc, ReachOptions base) {
  Result<sim::Hdl32eBeams> beams = sim::load_hdl32e_beams(sc.lidar.calibration_path);
  if (!beams) return beams.error();
  double top_deg = -std::numeric_limits<double>::infinity();
  for (const sim::Hdl32eLaser& l : beams->lasers) top_deg = std::max(top_deg, l.vert_deg);
  base.top_beam_deg = top_deg;
  base.range_m = sc.lidar.max_range_m;
  // The LiDAR origin in the body frame (origin = antenna, z up); only its height matters for a
  // level sensor.
  base.lidar_below_antenna_m = -sc.mount.lidar_to_body.translation().z();
  return base;
}

std::string validate_reach_options(const ReachOptions& o) {
  auto bad = [](double v, double lo, double hi) { return !(v >= lo && v <= hi); };
  if (bad(o.window_m, 0.0, 10000.0)) return outside("window_m", o.window_m, 0.0, 10000.0, "m");
  if (bad(o.top_beam_deg, -89.0, 89.0))
    return outside("top_beam_deg", o.top_beam_deg, -89.0, 89.0, "deg");
  if (bad(o.range_m, 0.1, 1000.0)) return outside("range_m", o.range_m, 0.1, 1000.0, "m");
  if (bad(o.lidar_below_antenna_m, -10.0, 10.0))
    return outside("lidar_below_antenna_m", o.lidar_below_antenna_m, -10.0, 10.0, "m");
  if (bad(o.match_tolerance_s, 1e-6, 0.5))
    return outside("match_tolerance_s", o.match_tolerance_s, 1e-6, 0.5, "s");
  return {};
}

ReachRay trace_reach_ray(const sim::Scene& scene, const Eigen::Vector3d& antenna_m,
                         const Eigen::Vector3d& u, double t_s) {
  constexpr double kSky_m = std::numeric_limits<double>::infinity();
  ReachRay r;
  sim::FacadeHit f;
  if (scene.first_facade_hit(antenna_m, u, kSky_m, &f)) {
    r.blocker = ReachBlocker::kFacade;
    r.entry_horizontal_m = std::hypot(f.point_m.x() - antenna_m.x(), f.point_m.y() - antenna_m.y());
    r.entry_height_m = f.point_m.z();
    // Only a bus can block the segment before the first facade (a roof is met after one).
    r.bus_in_front = scene.blocked(antenna_m, u, f.range_m * (1.0 - 1e-9), t_s);
    return r;
  }
  r.blocker = scene.blocked(antenna_m, u, kSky_m, t_s) ? ReachBlocker::kBus : ReachBlocker::kNone;
  return r;
}

ReachDecision decide_reach(const ReachRay& ray, double antenna_z_m, const ReachOptions& o) {
  if (ray.blocker != ReachBlocker::kFacade) return {true, true};
  const double z_lidar_m = antenna_z_m - o.lidar_below_antenna_m;
  const double tan_top = std::tan(o.top_beam_deg * kDegToRad);
  // From w m back along the drive the entry is hypot(w, d) away; beyond the range no return.
  const double window_dist_m = std::min(std::hypot(o.window_m, ray.entry_horizontal_m), o.range_m);
  ReachDecision d;
  d.any_window = ray.entry_height_m <= z_lidar_m + o.range_m * tan_top;
  d.window = ray.entry_height_m <= z_lidar_m + window_dist_m * tan_top;
  return d;
}

std::vector<ScenePoint> truth_in_scene(const Truth& truth, const sim::Scenario& sc) {
  // The simulator's own scene frame, so the truth lands where the scene was built.
  const sim::SceneFrame frame(sc);
  std::vector<ScenePoint> out;
  out.reserve(truth.epochs.size());
  for (const TruthEpoch& e : truth.epochs) out.push_back({e.t, frame.to_enu(e.ecef_m)});
  return out;
}

Result<ReachResult> evaluate_reach(std::string_view labels_csv, std::string_view sat_log_csv,
                                   const std::vector<ScenePoint>& truth, const sim::Scenario& sc,
                                   const sim::Scene& scene, const ReachOptions& o) {
  if (const std::string err = validate_reach_options(o); !err.empty()) return Error{err};
  const double tol = o.match_tolerance_s;
  std::map<EpochKey, const ScenePoint*> at;
  for (const ScenePoint& p : truth) at[epoch_key(p.t.week(), p.t.tow_s(), tol)] = &p;
  std::map<Key, bool> nlos;
  auto r = for_each_row(labels_csv, "labels", {"week", "tow", "sat", "class"},
                        [&](const std::vector<std::string_view>& v) {
                          nlos[make_key(csv_to_double(v[0]), csv_to_double(v[1]), v[2], tol)] =
                              v[3] == "NLOS";
                        });
  if (!r) return r.error();
  ReachResult out;
  r = for_each_row(
      sat_log_csv, "sat log", {"week", "tow", "sat", "az_deg", "el_deg", "class"},
      [&](const std::vector<std::string_view>& v) {
        const double week = csv_to_double(v[0]), tow = csv_to_double(v[1]);
        const auto it = nlos.find(make_key(week, tow, v[2], tol));
        if (it == nlos.end() || !it->second) return;
        const auto pt = at.find(epoch_key(week, tow, tol));
        if (pt == at.end()) {
          ++out.no_truth;
          return;
        }
        const double az = csv_to_double(v[3]) * kDegToRad, el = csv_to_double(v[4]) * kDegToRad;
        if (!std::isfinite(az) || !std::isfinite(el)) {
          ++out.no_direction;  // an epoch without a position: the pipeline could not classify
          return;
        }
        ++out.labelled_nlos;
        const std::string_view cls = v[5];
        if (cls == "NLOS" || cls == "CNLOS" || cls == "FNLOS") ++out.detected;
        const Eigen::Vector3d u(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el),
                                std::sin(el));
        const ScenePoint& p = *pt->second;
        const ReachRay ray = trace_reach_ray(scene, p.enu_m, u, p.t - sc.start);
        switch (ray.blocker) {
          case ReachBlocker::kFacade:
            ++out.facade;
            if (ray.bus_in_front) ++out.facade_bus_in_front;
            break;
          case ReachBlocker::kBus:
            ++out.bus_only;
            break;
          case ReachBlocker::kNone:
            ++out.no_blocker;
            break;
        }
        const ReachDecision d = decide_reach(ray, p.enu_m.z(), o);
        if (d.any_window) ++out.reach_any;
        if (d.window) ++out.reach_window;
      });
  if (!r) return r.error();
  const double n = static_cast<double>(out.labelled_nlos);
  out.recall = out.labelled_nlos == 0 ? NAN : out.detected / n;
  out.ceiling_window = out.labelled_nlos == 0 ? NAN : out.reach_window / n;
  out.ceiling_any = out.labelled_nlos == 0 ? NAN : out.reach_any / n;
  return out;
}

std::string format_reach(const ReachResult& r, const ReachOptions& o, std::string_view label) {
  char buf[900];
  std::snprintf(
      buf, sizeof(buf),
      "%-12.*s reach (LiDAR top beam %+.2f deg, range %.0f m, %.2f m below the antenna):\n"
      "  labelled NLOS %zu: detected %zu (recall %.3f); ceiling with a %.0f m window %.3f (%zu); "
      "ceiling with any window %.3f (%zu)\n"
      "  rays: facade entry %zu (a bus in front too %zu), bus only %zu, no blocker %zu; left out: "
      "%zu without az/el (no fix), %zu without truth\n",
      static_cast<int>(label.size()), label.data(), o.top_beam_deg, o.range_m,
      o.lidar_below_antenna_m, r.labelled_nlos, r.detected, r.recall, o.window_m, r.ceiling_window,
      r.reach_window, r.ceiling_any, r.reach_any, r.facade, r.facade_bus_in_front, r.bus_only,
      r.no_blocker, r.no_direction, r.no_truth);
  return buf;
}

}  // namespace canyon
