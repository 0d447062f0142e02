// NLOS detection scoring of a sat log against the simulator's labels.csv.
#include "tools/lib/nlos_eval.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <tuple>

#include "drivers/io/file_reader.h"

namespace canyon {
namespace {

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t b = 0;
  for (;;) {
    const std::size_t e = line.find(',', b);
    out.push_back(line.substr(b, e == std::string_view::npos ? std::string_view::npos : e - b));
    if (e == std::string_view::npos) break;
    b = e + 1;
  }
  return out;
}

double to_double(std::string_view s) {
  const std::string tmp(s);
  char* end = nullptr;
  const double v = std::strtod(tmp.c_str(), &end);
  return end == tmp.c_str() ? NAN : v;
}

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

template <typename Fn>
Result<bool> for_each_row(std::string_view text, std::string_view what,
                          const std::vector<std::string_view>& need, Fn&& fn) {
  std::size_t pos = 0;
  std::vector<int> col(need.size(), -1);
  bool header = true;
  std::size_t line_no = 0;
  while (pos < text.size()) {
    std::size_t e = text.find('\n', pos);
    if (e == std::string_view::npos) e = text.size();
    std::string_view line = text.substr(pos, e - pos);
    pos = e + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.empty() || line.front() == '#') continue;
    const auto f = split(line);
    if (header) {
      for (std::size_t k = 0; k < need.size(); ++k) {
        for (std::size_t i = 0; i < f.size(); ++i)
          if (f[i] == need[k]) col[k] = static_cast<int>(i);
        if (col[k] < 0)
          return Error{std::string(what) + ": header has no column '" + std::string(need[k]) + "'"};
      }
      header = false;
      continue;
    }
    std::vector<std::string_view> v(need.size());
    for (std::size_t k = 0; k < need.size(); ++k) {
      if (static_cast<std::size_t>(col[k]) >= f.size())
        return Error{std::string(what) + ":" + std::to_string(line_no) + ": short row"};
      v[k] = f[col[k]];
    }
    fn(v);
  }
  if (header) return Error{std::string(what) + ": empty (no header)"};
  return true;
}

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
                          labels[make_key(to_double(v[0]), to_double(v[1]), v[2], tol)] =
                              Label{std::string(v[3]), to_double(v[4])};
                        });
  if (!r) return r.error();
  NlosEvalResult out;
  std::vector<double> errs;
  r = for_each_row(
      sat_log_csv, "sat log", {"week", "tow", "sat", "class", "delay_m"},
      [&](const std::vector<std::string_view>& v) {
        const auto it = labels.find(make_key(to_double(v[0]), to_double(v[1]), v[2], tol));
        const std::string_view cls = v[3];
        const bool classified = cls == "LOS" || cls == "NLOS" || cls == "CNLOS" || cls == "FNLOS";
        if (it == labels.end()) {
          if (classified) ++out.unlabelled;
          return;
        }
        if (!classified) {
          ++out.unclassified;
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
          const double d = to_double(v[4]);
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
                "%zu  precision %.3f recall %.3f  CNLOS %zu FNLOS %zu  CNLOS-true-NLOS %zu: "
                "|delay err| median %.2f m p90 %.2f m\n",
                static_cast<int>(label.size()), label.data(), r.matched, r.unclassified,
                r.unlabelled, r.tp, r.fp, r.fn, r.tn, r.precision, r.recall, r.cnlos, r.fnlos,
                r.cnlos_true_nlos, r.cnlos_delay_err_median_m, r.cnlos_delay_err_p90_m);
  return buf;
}

}  // namespace canyon
