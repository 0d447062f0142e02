// What the daemon attaches to every published solution, shared by the DDS, CAN and NMEA outputs.
#pragma once

#include <cstdint>
#include <string_view>

namespace canyon {

// The step of the degradation ladder that produced an output. The numbers are on the wire: the
// DBC's VAL_ table for CANYON_Status.Mode and the IDL's canyon::EstimatorMode use the same order.
enum class OutputMode : std::uint8_t {
  kNone = 0,
  kCrWls = 1,
  kWls = 2,
  kImuHold = 3,
  kMotionHold = 4,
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
  }
  return "none";
}

struct OutputMeta {
  OutputMode mode = OutputMode::kNone;
  bool predicted = false;       // propagated from the last fix, not a GNSS epoch
  std::int64_t rx_mono_ns = 0;  // CLOCK_MONOTONIC receive time of the epoch's last input
  int sats_tracked = 0;         // satellites with observations this epoch
};

}  // namespace canyon
