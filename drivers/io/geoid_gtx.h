// Reading a geoid undulation grid in NOAA's GTX format (PROJ's egm96_15.gtx) into memory.
#pragma once

#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/geo/geoid.h"

namespace canyon {

// A loaded grid; grid() views its values (valid while this object lives and is not moved from
// a different thread meanwhile).
struct GeoidModel {
  std::string path;
  double lat0_deg = 0.0;
  double lon0_deg = 0.0;
  double dlat_deg = 0.0;
  double dlon_deg = 0.0;
  int rows = 0;
  int cols = 0;
  std::vector<float> n_m;  // rows * cols, row 0 southernmost

  geo::GeoidGrid grid() const { return {lat0_deg, lon0_deg, dlat_deg, dlon_deg, rows, cols, n_m}; }
};

// GTX: a big-endian header of four doubles (south latitude, west longitude, latitude and
// longitude spacing, degrees) and two int32 (rows, columns), then rows * columns big-endian
// float32 in metres, row by row from the south. PROJ's egm96_15.gtx (Debian proj-data) is EGM96
// on a 15' grid: 721 x 1440 nodes from (-90, -180). Errors name the file and what is wrong: a
// size that does not match the header, a grid geo::GeoidGrid::valid() refuses, a value that is
// not finite.
Result<GeoidModel> load_gtx_geoid(const std::string& path);

}  // namespace canyon
