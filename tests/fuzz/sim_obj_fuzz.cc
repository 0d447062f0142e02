// libFuzzer target: arbitrary bytes through the simulator's OBJ LOD1 mesh importer.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

// The importer lives in canyon_sim, which the fuzz build does not link (yaml-cpp, not
// instrumented): its one translation unit is compiled into this target instead.
#include "tests/fuzz/building_import_check.h"
#include "tools/sim/building_import.cc"  // NOLINT(bugprone-suspicious-include)

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  // The PLATEAU sample's static point; the first input byte picks the CRS so both the
  // JGD2011 zones and UTM are exercised.
  const Eigen::Vector3d origin(35.667387 * M_PI / 180.0, 139.791677 * M_PI / 180.0, 36.7);
  const int epsg = size > 0 && (data[0] & 1) != 0 ? 32654 : 6669 + (size > 0 ? data[0] % 19 : 8);
  canyon::sim::check_import(canyon::sim::parse_obj_buildings(text, "fuzz.obj", epsg, origin, 36.7),
                            "fuzz.obj");
  return 0;
}
