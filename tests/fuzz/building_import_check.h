// Invariants the sim_kml and sim_obj fuzz targets check on every importer result.
#pragma once

#include <cmath>
#include <cstddef>
#include <string>

#include "tools/sim/building_import.h"

namespace canyon::sim {

// A refusal names the file; an accepted building has >= 3 finite footprint vertices in
// counter-clockwise order (as the scene's walls need) and a finite positive height.
inline void check_import(const Result<ImportReport>& rep, const std::string& file) {
  if (!rep.ok()) {
    if (rep.error().message.rfind(file, 0) != 0) __builtin_trap();
    return;
  }
  for (const ImportedBuilding& b : rep.value().buildings) {
    const auto& fp = b.building.footprint_m;
    if (fp.size() < 3 || !(b.building.height_m > 0.0) || !std::isfinite(b.building.height_m)) {
      __builtin_trap();
    }
    double a2 = 0.0;
    for (std::size_t i = 0, j = fp.size() - 1; i < fp.size(); j = i++) {
      if (!fp[i].allFinite()) __builtin_trap();
      a2 += fp[j].x() * fp[i].y() - fp[i].x() * fp[j].y();
    }
    if (!(a2 > 0.0)) __builtin_trap();
  }
}

}  // namespace canyon::sim
