// Dependency-free SVG plots: empirical CDFs of horizontal error for several labelled solutions.
#pragma once

#include <string>
#include <vector>

namespace canyon {

struct CdfSeries {
  std::string label;
  // One error per epoch; order irrelevant; NaNs ignored; +inf = an epoch without a solution
  // (counted in the denominator, never drawn).
  std::vector<double> values_m;
};

struct CdfPlotOptions {
  std::string title = "CDF of 2D positioning error";
  std::string x_label = "2D error (m)";
  std::string y_label = "Cumulative probability";
  // Right end of the x axis. 0 picks a round number just above the largest 99th percentile of
  // the series, so a few huge outliers do not squeeze the interesting part into one pixel; curves
  // that go further are cut at the axis (they stay below 1 there, which is the honest reading).
  double x_max_m = 0.0;
  int width_px = 720;
  int height_px = 480;
};

// A complete SVG document: axes, ticks, grid, one <polyline> per series (the empirical CDF as a
// step curve), a legend with every label, and the title.
std::string render_cdf_svg(const std::vector<CdfSeries>& series, const CdfPlotOptions& options);

struct LineSeries {
  std::string label;
  std::vector<double> x, y;  // same length; drawn in order as one polyline
  bool dashed = false;
};

struct LinePlotOptions {
  std::string title;
  std::string x_label, y_label;
  int width_px = 720;
  int height_px = 480;
};

// A complete SVG document: axes from 0 (or the smallest value, if negative) to round numbers
// above the largest, ticks, grid, one <polyline> per series, a legend with every label (top
// left), and the title.
std::string render_lines_svg(const std::vector<LineSeries>& series, const LinePlotOptions& options);

// Tick spacing of 1, 2 or 5 times a power of ten giving about `target_ticks` intervals on
// [0, span].
double nice_tick_step(double span, int target_ticks);

}  // namespace canyon
