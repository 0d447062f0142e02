// What the daemon attaches to every published solution, shared by the DDS, CAN and NMEA outputs.
#pragma once

#include <cstddef>
#include <cstdint>
#include <iterator>
#include <string_view>

#include "core/gnss/solution.h"
#include "core/integrity/protection_level.h"

namespace canyon {

// The step of the degradation ladder that produced an output. The numbers are on the wire: the
// DBC's VAL_ table for CANYON_Status.Mode and the IDL's canyon::EstimatorMode use the same order.
enum class OutputMode : std::uint8_t {
  kNone = 0,
  kCrWls = 1,
  kWls = 2,
  kImuHold = 3,
  kMotionHold = 4,
  kRtk = 5,  // carrier-phase RTK (RTK-NE with the LiDAR NLOS classes when it has them)
};

inline std::string_view to_string(OutputMode mode) {
  switch (mode) {
    case OutputMode::kNone:
      return "none";
    case OutputMode::kCrWls:
      return "cr_wls";
    case OutputMode::kWls:
      return "wls";
    case OutputMode::kImuHold:
      return "imu_hold";
    case OutputMode::kMotionHold:
      return "motion_hold";
    case OutputMode::kRtk:
      return "rtk";
  }
  return "none";
}

// What a quality is on the wire, by NavQuality (none, hold, dead_reckoning, single, single_aided,
// dgnss, rtk_float, rtk_fixed):
//  - fix type: the DBC VAL_ table of CANYON_Status.FixType and the IDL's canyon::FixType,
//    0 none, 1 SPP, 2 DGNSS, 3 RTK float, 4 RTK fixed, 5 predicted;
//  - NMEA 0183 GGA quality: 0 invalid, 1 autonomous, 2 differential, 4 RTK fixed, 5 RTK float,
//    6 estimated (dead reckoning / hold).
struct QualityCodes {
  int fix_type = 0;
  int gga = 0;
};
inline QualityCodes quality_codes(NavQuality q) {
  constexpr QualityCodes kCodes[] = {{0, 0}, {5, 6}, {5, 6}, {1, 1},
                                     {1, 1}, {2, 2}, {3, 5}, {4, 4}};
  const auto i = static_cast<std::size_t>(q);
  return i < std::size(kCodes) ? kCodes[i] : QualityCodes{};
}
inline int fix_type_code(NavQuality q) { return quality_codes(q).fix_type; }
inline int gga_quality(NavQuality q) { return quality_codes(q).gga; }

struct OutputMeta {
  OutputMode mode = OutputMode::kNone;
  bool predicted = false;       // propagated from the last fix, not a GNSS epoch
  std::int64_t rx_mono_ns = 0;  // CLOCK_MONOTONIC receive time of the epoch's last input
  int sats_tracked = 0;         // satellites with observations this epoch
  IntegrityInfo integrity;      // protection levels and the alert of this output
};

}  // namespace canyon
