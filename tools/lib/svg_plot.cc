// SVG rendering of empirical error CDFs (canyon eval --plot).
#include "tools/lib/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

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

  std::string o;
  o += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  o += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + fmt(w) + "\" height=\"" + fmt(h) +
       "\" viewBox=\"0 0 " + fmt(w) + " " + fmt(h) + "\" font-family=\"sans-serif\">\n";
  o +=
      "<rect x=\"0\" y=\"0\" width=\"" + fmt(w) + "\" height=\"" + fmt(h) + "\" fill=\"white\"/>\n";
  o += "<text x=\"" + fmt(w / 2) + "\" y=\"24\" text-anchor=\"middle\" font-size=\"16\">" +
       xml_escape(options.title) + "</text>\n";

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
  o += "<rect x=\"" + fmt(left) + "\" y=\"" + fmt(top) + "\" width=\"" + fmt(pw) + "\" height=\"" +
       fmt(ph) + "\" fill=\"none\" stroke=\"black\" stroke-width=\"1\"/>\n";
  o += "<text x=\"" + fmt(left + pw / 2) + "\" y=\"" + fmt(h - 18) +
       "\" text-anchor=\"middle\" font-size=\"13\">" + xml_escape(options.x_label) + "</text>\n";
  o += "<text x=\"18\" y=\"" + fmt(top + ph / 2) + "\" text-anchor=\"middle\" font-size=\"13\" " +
       "transform=\"rotate(-90 18 " + fmt(top + ph / 2) + ")\">" + xml_escape(options.y_label) +
       "</text>\n";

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
  o += "<g font-size=\"12\">\n";
  o += "<rect x=\"" + fmt(lx - 8) + "\" y=\"" + fmt(ly0 - 6) + "\" width=\"200\" height=\"" +
       fmt(20.0 * static_cast<double>(series.size()) + 8) +
       "\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#999999\"/>\n";
  for (std::size_t k = 0; k < series.size(); ++k) {
    const char* colour = kPalette[k % (sizeof(kPalette) / sizeof(kPalette[0]))];
    const double y = ly0 + 20.0 * static_cast<double>(k) + 8;
    o += "<line x1=\"" + fmt(lx) + "\" y1=\"" + fmt(y) + "\" x2=\"" + fmt(lx + 24) + "\" y2=\"" +
         fmt(y) + "\" stroke=\"" + colour + "\" stroke-width=\"2\"/>\n";
    o += "<text x=\"" + fmt(lx + 30) + "\" y=\"" + fmt(y + 4) + "\">" +
         xml_escape(series[k].label) + "</text>\n";
  }
  o += "</g>\n</svg>\n";
  return o;
}

}  // namespace canyon
