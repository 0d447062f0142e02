// Tests of the CDF SVG writer: well-formed XML, one curve per series, legend, monotone curves.
#include "tools/lib/svg_plot.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace canyon {
namespace {

// Minimal XML check: every <tag> is closed in order (self-closing allowed), nothing left open.
bool well_formed(const std::string& xml, std::string* why) {
  std::vector<std::string> stack;
  std::size_t i = 0;
  while ((i = xml.find('<', i)) != std::string::npos) {
    const std::size_t end = xml.find('>', i);
    if (end == std::string::npos) {
      *why = "unterminated tag";
      return false;
    }
    const std::string tag = xml.substr(i + 1, end - i - 1);
    i = end + 1;
    if (tag.empty()) {
      *why = "empty tag";
      return false;
    }
    if (tag[0] == '?' || tag[0] == '!') continue;
    if (tag[0] == '/') {
      if (stack.empty() || stack.back() != tag.substr(1)) {
        *why = "mismatched </" + tag.substr(1) + ">";
        return false;
      }
      stack.pop_back();
      continue;
    }
    if (tag.back() == '/') continue;
    stack.push_back(tag.substr(0, tag.find_first_of(" \t\n")));
  }
  if (!stack.empty()) *why = "unclosed <" + stack.back() + ">";
  return stack.empty();
}

std::vector<std::string> attribute_values(const std::string& xml, const std::string& element,
                                          const std::string& attribute) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while ((i = xml.find("<" + element + " ", i)) != std::string::npos) {
    const std::size_t end = xml.find('>', i);
    const std::size_t a = xml.find(" " + attribute + "=\"", i);
    if (a != std::string::npos && a < end) {
      const std::size_t v = a + attribute.size() + 3;
      out.push_back(xml.substr(v, xml.find('"', v) - v));
    }
    i = end;
  }
  return out;
}

std::vector<std::pair<double, double>> points(const std::string& list) {
  std::vector<std::pair<double, double>> out;
  std::size_t i = 0;
  while (i < list.size()) {
    double x = 0, y = 0;
    int n = 0;
    if (std::sscanf(list.c_str() + i, "%lf,%lf%n", &x, &y, &n) != 2) break;
    out.emplace_back(x, y);
    i += static_cast<std::size_t>(n);
    while (i < list.size() && list[i] == ' ') ++i;
  }
  return out;
}

TEST(SvgPlot, CdfPlotStructure) {
  // 199 errors 0.05..9.95 m (with ties at 3 m) and one 500 m outlier: the automatic axis ends near
  // the 99th percentile (10 m), so the outlier is cut off.
  std::vector<double> wls;
  for (int i = 1; i <= 199; ++i) wls.push_back(i % 20 == 0 ? 3.0 : 0.05 * i);
  wls.push_back(500.0);
  const std::vector<CdfSeries> series = {
      {"canyon WLS", wls},
      {"RTKLIB <spp> & co", {2.0, 9.0, 4.0, 6.0}},
      {"empty", {}},
  };
  const std::string svg = render_cdf_svg(series, CdfPlotOptions{});
  std::string why;
  EXPECT_TRUE(well_formed(svg, &why)) << why;
  EXPECT_NE(svg.find("<svg xmlns=\"http://www.w3.org/2000/svg\""), std::string::npos);
  EXPECT_NE(svg.find(">CDF of 2D positioning error<"), std::string::npos);
  EXPECT_NE(svg.find(">2D error (m)<"), std::string::npos);
  // Legend labels, escaped.
  EXPECT_NE(svg.find(">canyon WLS<"), std::string::npos);
  EXPECT_NE(svg.find(">RTKLIB &lt;spp&gt; &amp; co<"), std::string::npos);
  EXPECT_NE(svg.find(">empty<"), std::string::npos);

  const std::vector<std::string> curves = attribute_values(svg, "polyline", "points");
  ASSERT_EQ(curves.size(), series.size());
  for (const std::string& c : curves) {
    const auto p = points(c);
    ASSERT_GE(p.size(), 2u) << c;
    for (std::size_t i = 1; i < p.size(); ++i) {
      // Error never decreases along the curve; probability never decreases (SVG y grows down).
      EXPECT_GE(p[i].first, p[i - 1].first) << c;
      EXPECT_LE(p[i].second, p[i - 1].second) << c;
    }
  }
  // The second series reaches probability 1 inside the axis (its max 9 m is below the axis end),
  // the first stops at 199/200 (the 500 m epoch is off the axis): its last point is lower in
  // probability, i.e. larger in SVG y, than the second's.
  const auto first = points(curves[0]);
  const auto second = points(curves[1]);
  EXPECT_GT(first.back().second, second.back().second);
}

TEST(SvgPlot, FixedAxisAndTicks) {
  CdfPlotOptions o;
  o.x_max_m = 20.0;
  o.title = "TST 2019";
  const std::string svg = render_cdf_svg({{"a", {1.0, 2.0}}}, o);
  // Step 5 m on a 20 m axis: ticks 0, 5, 10, 15, 20.
  for (const char* t : {">0<", ">5<", ">10<", ">15<", ">20<"}) {
    EXPECT_NE(svg.find(t), std::string::npos) << t;
  }
  EXPECT_NE(svg.find(">TST 2019<"), std::string::npos);
  EXPECT_NE(svg.find(">0.6<"), std::string::npos);  // y ticks every 0.2
}

TEST(SvgPlot, NiceTickStep) {
  EXPECT_DOUBLE_EQ(nice_tick_step(20.0, 4), 5.0);
  EXPECT_DOUBLE_EQ(nice_tick_step(37.0, 8), 5.0);    // raw 4.6 -> 5
  EXPECT_DOUBLE_EQ(nice_tick_step(7.0, 8), 1.0);     // raw 0.875 -> 1
  EXPECT_DOUBLE_EQ(nice_tick_step(130.0, 8), 20.0);  // raw 16.25 -> 20
  EXPECT_NEAR(nice_tick_step(0.9, 8), 0.2, 1e-12);   // raw 0.1125 -> 0.2
}

}  // namespace
}  // namespace canyon
