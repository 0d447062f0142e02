// libFuzzer target: arbitrary bytes through the simulator's KML building importer.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

// The importer lives in canyon_sim, which the fuzz build does not link (yaml-cpp, not
// instrumented): its one translation unit is compiled into this target instead.
#include "tools/sim/building_import.cc"  // NOLINT(bugprone-suspicious-include)

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  // The UrbanNav 2019 TST origin (first GT fix, 1.9 m antenna).
  const Eigen::Vector3d origin(22.30115538 * M_PI / 180.0, 114.17900033 * M_PI / 180.0, 4.696);
  const auto rep = canyon::sim::parse_kml_buildings(text, "fuzz.kml", origin);
  if (!rep.ok()) {
    // Every refusal names the file.
    if (rep.error().message.rfind("fuzz.kml", 0) != 0) __builtin_trap();
    return 0;
  }
  for (const canyon::sim::ImportedBuilding& b : rep.value().buildings) {
    const auto& fp = b.building.footprint_m;
    if (fp.size() < 3 || !(b.building.height_m > 0.0) || !std::isfinite(b.building.height_m)) {
      __builtin_trap();
    }
    double a2 = 0.0;
    for (std::size_t i = 0, j = fp.size() - 1; i < fp.size(); j = i++) {
      if (!fp[i].allFinite()) __builtin_trap();
      a2 += fp[j].x() * fp[i].y() - fp[i].x() * fp[j].y();
    }
    if (!(a2 > 0.0)) __builtin_trap();  // counter-clockwise, as the scene's walls need
  }
  return 0;
}
