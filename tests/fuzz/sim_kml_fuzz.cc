// libFuzzer target: arbitrary bytes through the simulator's KML building importer.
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
  // The UrbanNav 2019 TST origin (first GT fix, 1.9 m antenna).
  const Eigen::Vector3d origin(22.30115538 * M_PI / 180.0, 114.17900033 * M_PI / 180.0, 4.696);
  canyon::sim::check_import(canyon::sim::parse_kml_buildings(text, "fuzz.kml", origin), "fuzz.kml");
  return 0;
}
