// SVG rendering of empirical error CDFs (canyon eval --plot) and of line plots (bench_lio --plot).
#include "tools/lib/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace canyon {
namespace {

// Colour-blind-safe palette (Okabe-Ito), cycled.
constexpr const char* kPalette[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7",
                                    "#E69F00", "#56B4E9", "#000000", "#F0E442"};

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// Appends " x,y" to a points list (plain appends: GCC 12 warns falsely on chained " " + str).
void add_point(std::string* pts, double x, double y) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), " %.2f,%.2f", x, y);
  pts->append(buf);
}

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.2f", v);
  return buf;
}

std::string tick_label(double v, double step) {
  char buf[32];
  const int decimals = step >= 1.0 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return buf;
}

// The document's start: size, white background, title.
std::string svg_head(double w, double h, const std::string& title) {
  std::string o;
  o += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  o += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + fmt(w) + "\" height=\"" + fmt(h) +
       "\" viewBox=\"0 0 " + fmt(w) + " " + fmt(h) + "\" font-family=\"sans-serif\">\n";
  o +=
      "<rect x=\"0\" y=\"0\" width=\"" + fmt(w) + "\" height=\"" + fmt(h) + "\" fill=\"white\"/>\n";
  o += "<text x=\"" + fmt(w / 2) + "\" y=\"24\" text-anchor=\"middle\" font-size=\"16\">" +
       xml_escape(title) + "</text>\n";
  return o;
}

// The plot area's frame and the axis labels.
std::string svg_frame(double left, double top, double pw, double ph, double h,
                      const std::string& x_label, const std::string& y_label) {
  std::string o;
  o += "<rect x=\"" + fmt(left) + "\" y=\"" + fmt(top) + "\" width=\"" + fmt(pw) + "\" height=\"" +
       fmt(ph) + "\" fill=\"none\" stroke=\"black\" stroke-width=\"1\"/>\n";
  o += "<text x=\"" + fmt(left + pw / 2) + "\" y=\"" + fmt(h - 18) +
       "\" text-anchor=\"middle\" font-size=\"13\">" + xml_escape(x_label) + "</text>\n";
  o += "<text x=\"18\" y=\"" + fmt(top + ph / 2) + "\" text-anchor=\"middle\" font-size=\"13\" " +
       "transform=\"rotate(-90 18 " + fmt(top + ph / 2) + ")\">" + xml_escape(y_label) +
       "</text>\n";
  return o;
}

// A legend box at (lx, ly0): one line sample and label per series.
template <typename LabelOf, typename DashedOf>
std::string svg_legend(double lx, double ly0, int width, std::size_t n, LabelOf label_of,
                       DashedOf dashed_of) {
  std::string o = "<g font-size=\"12\">\n";
  o += "<rect x=\"" + fmt(lx - 8) + "\" y=\"" + fmt(ly0 - 6) + "\" width=\"" +
       std::to_string(width) + "\" height=\"" + fmt(20.0 * static_cast<double>(n) + 8) +
       "\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#999999\"/>\n";
  for (std::size_t k = 0; k < n; ++k) {
    const char* colour = kPalette[k % (sizeof(kPalette) / sizeof(kPalette[0]))];
    const double y = ly0 + 20.0 * static_cast<double>(k) + 8;
    o += "<line x1=\"" + fmt(lx) + "\" y1=\"" + fmt(y) + "\" x2=\"" + fmt(lx + 24) + "\" y2=\"" +
         fmt(y) + "\" stroke=\"" + colour + "\" stroke-width=\"2\"" +
         (dashed_of(k) ? " stroke-dasharray=\"6 4\"" : "") + "/>\n";
    o += "<text x=\"" + fmt(lx + 30) + "\" y=\"" + fmt(y + 4) + "\">" + xml_escape(label_of(k)) +
         "</text>\n";
  }
  o += "</g>\n";
  return o;
}

double p99_of(const std::vector<double>& all) {
  std::vector<double> v;
  for (double x : all) {
    if (std::isfinite(x)) v.push_back(x);
  }
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double rank = 0.99 * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(rank);
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (rank - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

}  // namespace

double nice_tick_step(double span, int target_ticks) {
  if (!(span > 0.0) || target_ticks < 1) return 1.0;
  const double raw = span / target_ticks;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double r = raw / mag;
  const double m = r <= 1.0 ? 1.0 : r <= 2.0 ? 2.0 : r <= 5.0 ? 5.0 : 10.0;
  return m * mag;
}

std::string render_cdf_svg(const std::vector<CdfSeries>& series, const CdfPlotOptions& options) {
  std::vector<std::vector<double>> sorted;
  for (const CdfSeries& s : series) {
    std::vector<double> v;
    // +inf stands for an epoch without a solution: it counts in the denominator, so the curve of
    // a solver with 43 % availability tops out at 0.43.
    for (double x : s.values_m) {
      if (!std::isnan(x)) v.push_back(x);
    }
    std::sort(v.begin(), v.end());
    sorted.push_back(std::move(v));
  }

  double x_max = options.x_max_m;
  if (!(x_max > 0.0)) {
    double hi = 0.0;
    for (const auto& v : sorted) hi = std::max(hi, p99_of(v));
    if (!(hi > 0.0)) hi = 1.0;
    const double step = nice_tick_step(hi, 8);
    x_max = std::ceil(hi / step) * step;
  }
  const double x_step = nice_tick_step(x_max, 8);

  const double w = options.width_px, h = options.height_px;
  const double left = 70, right = 20, top = 40, bottom = 60;
  const double pw = w - left - right, ph = h - top - bottom;
  const auto px = [&](double x) { return left + std::clamp(x / x_max, 0.0, 1.0) * pw; };
  const auto py = [&](double p) { return top + (1.0 - p) * ph; };

  std::string o = svg_head(w, h, options.title);

  // Grid and ticks.
  o += "<g stroke=\"#dddddd\" stroke-width=\"1\">\n";
  const int nx = static_cast<int>(std::llround(x_max / x_step));
  for (int i = 0; i <= nx; ++i) {
    const double x = px(i * x_step);
    o += "<line x1=\"" + fmt(x) + "\" y1=\"" + fmt(top) + "\" x2=\"" + fmt(x) + "\" y2=\"" +
         fmt(top + ph) + "\"/>\n";
  }
  for (int i = 0; i <= 10; ++i) {
    const double y = py(i / 10.0);
    o += "<line x1=\"" + fmt(left) + "\" y1=\"" + fmt(y) + "\" x2=\"" + fmt(left + pw) +
         "\" y2=\"" + fmt(y) + "\"/>\n";
  }
  o += "</g>\n";
  o += "<g font-size=\"12\" fill=\"black\">\n";
  for (int i = 0; i <= nx; ++i) {
    o += "<text x=\"" + fmt(px(i * x_step)) + "\" y=\"" + fmt(top + ph + 18) +
         "\" text-anchor=\"middle\">" + tick_label(i * x_step, x_step) + "</text>\n";
  }
  for (int i = 0; i <= 10; i += 2) {
    o += "<text x=\"" + fmt(left - 8) + "\" y=\"" + fmt(py(i / 10.0) + 4) +
         "\" text-anchor=\"end\">" + tick_label(i / 10.0, 0.1) + "</text>\n";
  }
  o += "</g>\n";
  o += svg_frame(left, top, pw, ph, h, options.x_label, options.y_label);

  // The empirical CDF F(x) = (number of errors <= x) / n as a step curve: up at each value, flat
  // in between; cut at the right edge of the axis.
  for (std::size_t k = 0; k < sorted.size(); ++k) {
    const std::vector<double>& v = sorted[k];
    const char* colour = kPalette[k % (sizeof(kPalette) / sizeof(kPalette[0]))];
    std::string pts;
    add_point(&pts, px(0.0), py(0.0));
    const double n = static_cast<double>(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (v[i] > x_max) break;
      // Ties collapse into a single vertical step.
      if (i + 1 < v.size() && v[i + 1] == v[i]) continue;
      std::size_t first = i;
      while (first > 0 && v[first - 1] == v[i]) --first;
      add_point(&pts, px(v[i]), py(static_cast<double>(first) / n));
      add_point(&pts, px(v[i]), py(static_cast<double>(i + 1) / n));
    }
    // Carry the last level to the right edge.
    std::size_t below =
        static_cast<std::size_t>(std::upper_bound(v.begin(), v.end(), x_max) - v.begin());
    add_point(&pts, px(x_max), py(n > 0 ? static_cast<double>(below) / n : 0.0));
    o += "<polyline fill=\"none\" stroke=\"" + std::string(colour) +
         "\" stroke-width=\"2\" points=\"" + pts.substr(1) + "\"/>\n";
  }

  // Legend, bottom right inside the plot area (CDFs live in the upper left).
  const double lx = left + pw - 200,
               ly0 = top + ph - 16 - 20.0 * static_cast<double>(series.size());
  o += svg_legend(
      lx, ly0, 200, series.size(), [&](std::size_t k) { return series[k].label; },
      [](std::size_t) { return false; });
  o += "</svg>\n";
  return o;
}

namespace {

// Round axis range [lo, hi] containing 0 and the values, and its tick step.
void axis_range(double v_lo, double v_hi, double* lo, double* hi, double* step) {
  v_lo = std::min(0.0, v_lo);
  if (!(v_hi > v_lo)) v_hi = v_lo + 1.0;
  *step = nice_tick_step(v_hi - v_lo, 8);
  *lo = std::floor(v_lo / *step) * *step;
  *hi = std::ceil(v_hi / *step) * *step;
}

}  // namespace

std::string render_lines_svg(const std::vector<LineSeries>& series,
                             const LinePlotOptions& options) {
  double x_lo = 0.0, x_hi = 0.0, y_lo = 0.0, y_hi = 0.0;
  for (const LineSeries& s : series) {
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      x_lo = std::min(x_lo, s.x[i]);
      x_hi = std::max(x_hi, s.x[i]);
      y_lo = std::min(y_lo, s.y[i]);
      y_hi = std::max(y_hi, s.y[i]);
    }
  }
  double x_step = 1.0, y_step = 1.0;
  axis_range(x_lo, x_hi, &x_lo, &x_hi, &x_step);
  axis_range(y_lo, y_hi, &y_lo, &y_hi, &y_step);

  const double w = options.width_px, h = options.height_px;
  const double left = 70, right = 20, top = 40, bottom = 60;
  const double pw = w - left - right, ph = h - top - bottom;
  const auto px = [&](double x) { return left + (x - x_lo) / (x_hi - x_lo) * pw; };
  const auto py = [&](double y) { return top + (1.0 - (y - y_lo) / (y_hi - y_lo)) * ph; };

  std::string o = svg_head(w, h, options.title);
  const int nx = static_cast<int>(std::llround((x_hi - x_lo) / x_step));
  const int ny = static_cast<int>(std::llround((y_hi - y_lo) / y_step));
  o += "<g stroke=\"#dddddd\" stroke-width=\"1\">\n";
  for (int i = 0; i <= nx; ++i) {
    const double x = px(x_lo + i * x_step);
    o += "<line x1=\"" + fmt(x) + "\" y1=\"" + fmt(top) + "\" x2=\"" + fmt(x) + "\" y2=\"" +
         fmt(top + ph) + "\"/>\n";
  }
  for (int i = 0; i <= ny; ++i) {
    const double y = py(y_lo + i * y_step);
    o += "<line x1=\"" + fmt(left) + "\" y1=\"" + fmt(y) + "\" x2=\"" + fmt(left + pw) +
         "\" y2=\"" + fmt(y) + "\"/>\n";
  }
  o += "</g>\n<g font-size=\"12\" fill=\"black\">\n";
  for (int i = 0; i <= nx; ++i) {
    o += "<text x=\"" + fmt(px(x_lo + i * x_step)) + "\" y=\"" + fmt(top + ph + 18) +
         "\" text-anchor=\"middle\">" + tick_label(x_lo + i * x_step, x_step) + "</text>\n";
  }
  for (int i = 0; i <= ny; ++i) {
    o += "<text x=\"" + fmt(left - 8) + "\" y=\"" + fmt(py(y_lo + i * y_step) + 4) +
         "\" text-anchor=\"end\">" + tick_label(y_lo + i * y_step, y_step) + "</text>\n";
  }
  o += "</g>\n";
  o += svg_frame(left, top, pw, ph, h, options.x_label, options.y_label);
  for (std::size_t k = 0; k < series.size(); ++k) {
    const LineSeries& s = series[k];
    const char* colour = kPalette[k % (sizeof(kPalette) / sizeof(kPalette[0]))];
    std::string pts;
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) add_point(&pts, px(s.x[i]), py(s.y[i]));
    }
    if (pts.empty()) continue;
    o += "<polyline fill=\"none\" stroke=\"" + std::string(colour) + "\" stroke-width=\"2\"" +
         (s.dashed ? " stroke-dasharray=\"6 4\"" : "") + " points=\"" + pts.substr(1) + "\"/>\n";
  }
  o += svg_legend(
      left + 16, top + 14, 330, series.size(), [&](std::size_t k) { return series[k].label; },
      [&](std::size_t k) { return series[k].dashed; });
  o += "</svg>\n";
  return o;
}

}  // namespace canyon
