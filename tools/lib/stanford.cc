// Stanford diagram statistics and SVG (see stanford.h).
#include "tools/lib/stanford.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace canyon {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double pct(int n, int d) { return d > 0 ? 100.0 * n / d : kNaN; }

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), f, v);
  return buf;
}

constexpr std::array<const char*, kStanfordRegions> kColours = {
    "#2b8a3e", "#f08c00", "#c92a2a", "#1971c2", "#862e9c", "#868e96", "#ced4da"};

}  // namespace

std::string_view to_string(StanfordRegion r) {
  switch (r) {
    case StanfordRegion::kNormal:
      return "normal";
    case StanfordRegion::kMisleading:
      return "MI";
    case StanfordRegion::kHazardous:
      return "HMI";
    case StanfordRegion::kUnavailable:
      return "unavailable";
    case StanfordRegion::kUnavailableMisleading:
      return "unavailable+MI";
    case StanfordRegion::kFlagged:
      return "fault flagged";
    case StanfordRegion::kNoProtection:
      return "no PL";
  }
  return "no PL";
}

StanfordRegion stanford_region(const StanfordEpoch& e, double al_m) {
  if (e.status == IntegrityStatus::kUnavailable) return StanfordRegion::kNoProtection;
  if (e.separation_fault) return StanfordRegion::kFlagged;
  if (e.hpl_m >= al_m) {
    return e.err_h_m > e.hpl_m ? StanfordRegion::kUnavailableMisleading
                               : StanfordRegion::kUnavailable;
  }
  if (e.err_h_m <= e.hpl_m) return StanfordRegion::kNormal;
  return e.err_h_m < al_m ? StanfordRegion::kMisleading : StanfordRegion::kHazardous;
}

StanfordStats stanford_stats(const EvalResult& result, const std::vector<PosRecord>& records,
                             double al_m) {
  StanfordStats s;
  s.label = result.label;
  s.al_m = al_m;
  s.n_evaluated = result.n_evaluated;
  s.n_matched = result.n_matched;
  s.plain_avail_pct = result.availability_pct;
  std::vector<std::size_t> order(records.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return records[a].t.ns < records[b].t.ns; });
  int usable10 = 0, usable3 = 0, within = 0, be = 0, bn = 0, bu = 0;
  std::vector<double> hpls;
  for (const EpochError& ee : result.epochs) {
    const auto it =
        std::lower_bound(order.begin(), order.end(), ee.t_solution.ns,
                         [&](std::size_t i, std::int64_t ns) { return records[i].t.ns < ns; });
    if (it == order.end() || records[*it].t.ns != ee.t_solution.ns) continue;
    const PosRecord& r = records[*it];
    StanfordEpoch e;
    e.t = ee.t_solution;
    e.err_h_m = ee.err_2d_m;
    e.err_v_m = std::abs(ee.enu_m.z());
    e.hpl_m = r.hpl_m;
    e.vpl_m = r.vpl_m;
    e.status = r.has_integrity ? r.integrity : IntegrityStatus::kUnavailable;
    e.separation_fault = r.separation_fault;
    e.z_e = r.sde_m > 0.0 ? ee.enu_m.x() / r.sde_m : kNaN;
    e.z_n = r.sdn_m > 0.0 ? ee.enu_m.y() / r.sdn_m : kNaN;
    e.z_u = r.sdu_m > 0.0 ? ee.enu_m.z() / r.sdu_m : kNaN;
    e.mahalanobis_2d = kNaN;
    if (r.sde_m > 0.0 && r.sdn_m > 0.0) {
      const double cee = r.sde_m * r.sde_m, cnn = r.sdn_m * r.sdn_m;
      const double cen = (r.sdne_m < 0.0 ? -1.0 : 1.0) * r.sdne_m * r.sdne_m;
      const double det = cee * cnn - cen * cen;
      if (det > 0.0) {
        const double x = ee.enu_m.x(), y = ee.enu_m.y();
        const double d2 = (cnn * x * x - 2.0 * cen * x * y + cee * y * y) / det;
        e.mahalanobis_2d = std::sqrt(std::max(0.0, d2));
        const double a = 0.5 * (cee + cnn), b = 0.5 * (cee - cnn);
        e.sigma_major_m = std::sqrt(a + std::sqrt(b * b + cen * cen));
      }
    }
    if (std::isfinite(e.mahalanobis_2d)) {
      ++s.n_with_cov;
      within += e.mahalanobis_2d <= 3.0 ? 1 : 0;
      be += std::abs(e.z_e) > 3.0 ? 1 : 0;
      bn += std::abs(e.z_n) > 3.0 ? 1 : 0;
      bu += std::abs(e.z_u) > 3.0 ? 1 : 0;
    }
    const bool has_pl = e.status != IntegrityStatus::kUnavailable;
    if (has_pl) {
      ++s.n_with_pl;
      hpls.push_back(e.hpl_m);
      if (e.err_h_m > e.hpl_m) {
        ++s.mi_h;
        if (e.status == IntegrityStatus::kOk) ++s.mi_h_usable;
      }
      if (e.err_v_m > e.vpl_m) ++s.mi_v;
      if (!e.separation_fault && e.hpl_m <= 10.0) ++usable10;
      if (!e.separation_fault && e.hpl_m <= 3.0) ++usable3;
    }
    if (e.err_h_m > 100.0) {
      ++s.n_over_100m;
      if (has_pl && !e.separation_fault && e.err_h_m <= e.hpl_m) {
        ++s.n_over_100m_bounded;
      } else if (e.status != IntegrityStatus::kOk) {
        ++s.n_over_100m_flagged;
      }
    }
    ++s.regions[static_cast<std::size_t>(stanford_region(e, al_m))];
    s.epochs.push_back(e);
  }
  s.avail_al10_pct = pct(usable10, s.n_evaluated);
  s.avail_al3_pct = pct(usable3, s.n_evaluated);
  s.within_3sigma_2d_pct = pct(within, s.n_with_cov);
  s.beyond_3sigma_e_pct = pct(be, s.n_with_cov);
  s.beyond_3sigma_n_pct = pct(bn, s.n_with_cov);
  s.beyond_3sigma_u_pct = pct(bu, s.n_with_cov);
  std::sort(hpls.begin(), hpls.end());
  s.hpl_p50_m = hpls.empty() ? kNaN : percentile_sorted(hpls, 50.0);
  s.hpl_p95_m = hpls.empty() ? kNaN : percentile_sorted(hpls, 95.0);
  return s;
}

std::string format_stanford_table(const std::vector<StanfordStats>& stats, int worst) {
  std::string out;
  char buf[512];
  for (const StanfordStats& s : stats) {
    std::snprintf(buf, sizeof(buf),
                  "Stanford %s (AL %g m): %d evaluated, %d matched, %d with PL; MI (err > HPL) "
                  "%d, of them published ok %d; VPL exceeded %d\n",
                  s.label.c_str(), s.al_m, s.n_evaluated, s.n_matched, s.n_with_pl, s.mi_h,
                  s.mi_h_usable, s.mi_v);
    out += buf;
    out += "  regions:";
    for (int r = 0; r < kStanfordRegions; ++r) {
      std::snprintf(buf, sizeof(buf), " %s %d",
                    std::string(to_string(static_cast<StanfordRegion>(r))).c_str(),
                    s.regions[static_cast<std::size_t>(r)]);
      out += buf;
      out += r + 1 < kStanfordRegions ? "," : "\n";
    }
    std::snprintf(buf, sizeof(buf),
                  "  availability: plain %.1f %%, HPL <= 10 m %.1f %%, HPL <= 3 m %.1f %%; HPL p50 "
                  "%.2f m, p95 %.2f m\n",
                  s.plain_avail_pct, s.avail_al10_pct, s.avail_al3_pct, s.hpl_p50_m, s.hpl_p95_m);
    out += buf;
    std::snprintf(buf, sizeof(buf),
                  "  consistency (%d epochs with covariance): 2-D within 3 sigma %.2f %%; beyond 3 "
                  "sigma E %.2f %%, N %.2f %%, U %.2f %%\n",
                  s.n_with_cov, s.within_3sigma_2d_pct, s.beyond_3sigma_e_pct,
                  s.beyond_3sigma_n_pct, s.beyond_3sigma_u_pct);
    out += buf;
    if (s.n_over_100m > 0) {
      std::snprintf(buf, sizeof(buf),
                    "  errors > 100 m: %d, bounded by HPL %d, flagged %d, published unbounded %d\n",
                    s.n_over_100m, s.n_over_100m_bounded, s.n_over_100m_flagged,
                    s.n_over_100m - s.n_over_100m_bounded - s.n_over_100m_flagged);
      out += buf;
    }
    std::vector<const StanfordEpoch*> w;
    for (const StanfordEpoch& e : s.epochs) {
      if (std::isfinite(e.mahalanobis_2d)) w.push_back(&e);
    }
    const auto n_worst = std::min<std::size_t>(w.size(), static_cast<std::size_t>(worst));
    std::partial_sort(w.begin(), w.begin() + static_cast<std::ptrdiff_t>(n_worst), w.end(),
                      [](const StanfordEpoch* a, const StanfordEpoch* b) {
                        return a->mahalanobis_2d > b->mahalanobis_2d;
                      });
    for (std::size_t i = 0; i < n_worst; ++i) {
      const StanfordEpoch& e = *w[i];
      std::snprintf(buf, sizeof(buf),
                    "  worst %zu: tow %.1f s err %.1f m sigma %.2f m (%.1f sigma) HPL %.1f m %s\n",
                    i + 1, e.t.tow_s(), e.err_h_m, e.sigma_major_m, e.mahalanobis_2d, e.hpl_m,
                    e.status == IntegrityStatus::kOk      ? "ok"
                    : e.status == IntegrityStatus::kAlert ? (e.separation_fault ? "fault" : "alert")
                                                          : "unavailable");
      out += buf;
    }
  }
  return out;
}

std::string render_stanford_svg(const StanfordStats& s, const std::string& title) {
  const int w = 760, h = 600, left = 70, right = 230, top = 40, bottom = 60;
  const int pw = w - left - right, ph = h - top - bottom;
  double vmax = std::max(10.0, s.al_m * 2.0);
  for (const StanfordEpoch& e : s.epochs) {
    if (e.status == IntegrityStatus::kUnavailable) continue;
    vmax = std::max({vmax, e.hpl_m, e.err_h_m});
  }
  const double lo = -1.0;                                // 0.1 m
  const double hi = std::ceil(std::log10(vmax) + 1e-9);  // a power of ten above everything
  auto px = [&](double v) {
    const double l = std::log10(std::max(v, 0.1));
    return left + (l - lo) / (hi - lo) * pw;
  };
  auto py = [&](double v) {
    const double l = std::log10(std::max(v, 0.1));
    return top + ph - (l - lo) / (hi - lo) * ph;
  };
  std::string o;
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" "
                "font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%%\" "
                "height=\"100%%\" fill=\"white\"/>\n",
                w, h);
  o += buf;
  std::snprintf(buf, sizeof(buf), "<text x=\"%d\" y=\"24\" font-size=\"15\">%s</text>\n", left,
                title.c_str());
  o += buf;
  // Grid and ticks at every power of ten.
  for (int d = static_cast<int>(lo); d <= static_cast<int>(hi); ++d) {
    const double v = std::pow(10.0, d);
    std::snprintf(buf, sizeof(buf),
                  "<line x1=\"%.1f\" y1=\"%d\" x2=\"%.1f\" y2=\"%d\" stroke=\"#e9ecef\"/>\n"
                  "<line x1=\"%d\" y1=\"%.1f\" x2=\"%d\" y2=\"%.1f\" stroke=\"#e9ecef\"/>\n"
                  "<text x=\"%.1f\" y=\"%d\" text-anchor=\"middle\">%g</text>\n"
                  "<text x=\"%d\" y=\"%.1f\" text-anchor=\"end\">%g</text>\n",
                  px(v), top, px(v), top + ph, left, py(v), left + pw, py(v), px(v), top + ph + 16,
                  v, left - 6, py(v) + 4, v);
    o += buf;
  }
  // Diagonal and alert limit.
  std::snprintf(buf, sizeof(buf),
                "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"black\"/>\n"
                "<line x1=\"%.1f\" y1=\"%d\" x2=\"%.1f\" y2=\"%d\" stroke=\"#c92a2a\" "
                "stroke-dasharray=\"6,4\"/>\n"
                "<line x1=\"%d\" y1=\"%.1f\" x2=\"%d\" y2=\"%.1f\" stroke=\"#c92a2a\" "
                "stroke-dasharray=\"6,4\"/>\n",
                px(0.1), py(0.1), px(std::pow(10.0, hi)), py(std::pow(10.0, hi)), px(s.al_m), top,
                px(s.al_m), top + ph, left, py(s.al_m), left + pw, py(s.al_m));
  o += buf;
  std::snprintf(buf, sizeof(buf),
                "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" "
                "stroke=\"black\"/>\n<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">horizontal "
                "protection level HPL (m)</text>\n<text x=\"18\" y=\"%d\" text-anchor=\"middle\" "
                "transform=\"rotate(-90 18 %d)\">horizontal error (m)</text>\n",
                left, top, pw, ph, left + pw / 2, h - 18, top + ph / 2, top + ph / 2);
  o += buf;
  for (const StanfordEpoch& e : s.epochs) {
    if (e.status == IntegrityStatus::kUnavailable) continue;
    const auto r = static_cast<std::size_t>(stanford_region(e, s.al_m));
    std::snprintf(buf, sizeof(buf),
                  "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"1.6\" fill=\"%s\" fill-opacity=\"0.6\"/>\n",
                  px(e.hpl_m), py(e.err_h_m), kColours[r]);
    o += buf;
  }
  // Legend with the counts.
  int y = top + 10;
  for (int r = 0; r < kStanfordRegions; ++r) {
    std::snprintf(buf, sizeof(buf),
                  "<rect x=\"%d\" y=\"%d\" width=\"10\" height=\"10\" fill=\"%s\"/>\n<text "
                  "x=\"%d\" y=\"%d\">%s: %d</text>\n",
                  left + pw + 16, y, kColours[static_cast<std::size_t>(r)], left + pw + 32, y + 10,
                  std::string(to_string(static_cast<StanfordRegion>(r))).c_str(),
                  s.regions[static_cast<std::size_t>(r)]);
    o += buf;
    y += 20;
  }
  const std::string lines[] = {
      "AL " + fmt("%g", s.al_m) + " m",
      "epochs " + std::to_string(s.n_matched),
      "avail. HPL &lt;= 10 m " + fmt("%.1f", s.avail_al10_pct) + " %",
      "avail. HPL &lt;= 3 m " + fmt("%.1f", s.avail_al3_pct) + " %",
      "within 3 sigma " + fmt("%.1f", s.within_3sigma_2d_pct) + " %",
  };
  y += 10;
  for (const std::string& l : lines) {
    std::snprintf(buf, sizeof(buf), "<text x=\"%d\" y=\"%d\">%s</text>\n", left + pw + 16, y,
                  l.c_str());
    o += buf;
    y += 18;
  }
  o += "</svg>\n";
  return o;
}

}  // namespace canyon
