// Geoid undulation N (geoid height above the WGS84 ellipsoid) from a regular latitude/longitude
// grid, bilinear, as PROJ's vgridshift and GeographicLib's Geoid (cubic=false) interpolate it.
// The grid is data handed in (drivers/io/geoid_gtx.h reads EGM96's GTX file); nothing here
// reads files.
#pragma once

#include <span>

namespace canyon::geo {

// A grid of N values in metres: node (row, col) is at latitude lat0_deg + row * dlat_deg and
// longitude lon0_deg + col * dlon_deg, row 0 the southernmost, values row by row. A grid whose
// columns span 360 degrees (cols * dlon_deg == 360) wraps in longitude; otherwise it covers
// [lon0_deg, lon0_deg + (cols - 1) * dlon_deg].
struct GeoidGrid {
  double lat0_deg = 0.0;
  double lon0_deg = 0.0;
  double dlat_deg = 0.0;
  double dlon_deg = 0.0;
  int rows = 0;
  int cols = 0;
  std::span<const float> n_m;  // rows * cols values

  // Consistent sizes, positive finite spacings, at least 2 x 2 nodes, a latitude range within
  // [-90, 90] and at most 360 degrees of longitude.
  bool valid() const;
  bool wraps_longitude() const;
};

// N at (lat_deg, lon_deg) in metres: the bilinear blend of the four surrounding nodes, exactly
// the stored value at a node. Longitude is taken modulo 360 onto the grid. NaN when the point is
// outside the grid (or the grid is not valid()). No allocation.
double geoid_undulation_m(const GeoidGrid& grid, double lat_deg, double lon_deg);

}  // namespace canyon::geo
