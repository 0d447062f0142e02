// Bilinear interpolation of a geoid undulation grid with longitude wrap.
#include "core/geo/geoid.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

namespace canyon::geo {

bool GeoidGrid::valid() const {
  if (rows < 2 || cols < 2) return false;
  if (!(std::isfinite(lat0_deg) && std::isfinite(lon0_deg))) return false;
  if (!(dlat_deg > 0.0 && dlon_deg > 0.0 && std::isfinite(dlat_deg) && std::isfinite(dlon_deg))) {
    return false;
  }
  if (n_m.size() != static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols)) return false;
  const double lat1 = lat0_deg + (rows - 1) * dlat_deg;
  constexpr double kSlack = 1e-9;  // header spacings are decimal fractions of a degree
  if (lat0_deg < -90.0 - kSlack || lat1 > 90.0 + kSlack) return false;
  return cols * dlon_deg <= 360.0 + kSlack;
}

bool GeoidGrid::wraps_longitude() const { return std::fabs(cols * dlon_deg - 360.0) < 1e-9; }

double geoid_undulation_m(const GeoidGrid& g, double lat_deg, double lon_deg) {
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  if (!g.valid() || !std::isfinite(lat_deg) || !std::isfinite(lon_deg)) return kNan;
  const double y = (lat_deg - g.lat0_deg) / g.dlat_deg;
  if (y < 0.0 || y > g.rows - 1) return kNan;
  // Longitude onto [lon0, lon0 + 360) in grid steps.
  double x = std::fmod((lon_deg - g.lon0_deg) / g.dlon_deg, 360.0 / g.dlon_deg);
  if (x < 0.0) x += 360.0 / g.dlon_deg;
  int col1 = 0;
  int col = 0;
  if (g.wraps_longitude()) {
    col = static_cast<int>(std::floor(x));
    if (col >= g.cols) {  // x rounded up to exactly 360 degrees
      col = 0;
      x = 0.0;
    }
    col1 = col + 1 == g.cols ? 0 : col + 1;
  } else {
    if (x > g.cols - 1) return kNan;
    col = std::min(static_cast<int>(std::floor(x)), g.cols - 2);
    col1 = col + 1;
  }
  const int row = std::min(static_cast<int>(std::floor(y)), g.rows - 2);
  const double fx = x - col;
  const double fy = y - row;
  const auto at = [&g](int r, int c) {
    return static_cast<double>(
        g.n_m[static_cast<std::size_t>(r) * static_cast<std::size_t>(g.cols) +
              static_cast<std::size_t>(c)]);
  };
  const double south = (1.0 - fx) * at(row, col) + fx * at(row, col1);
  const double north = (1.0 - fx) * at(row + 1, col) + fx * at(row + 1, col1);
  return (1.0 - fy) * south + fy * north;
}

}  // namespace canyon::geo
