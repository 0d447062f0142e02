// CAN frames of config/canyon.dbc: the frame type, the solution -> frames encoder (pure).
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "config/output_meta.h"
#include "core/gnss/solution.h"

namespace canyon {

struct CanFrame {
  std::uint32_t id = 0;  // 11 or 29 bits, without flags
  bool extended = false;
  bool rtr = false;
  bool error_frame = false;
  bool fd = false;
  std::uint8_t fd_flags = 0;  // CANFD_BRS 0x01, CANFD_ESI 0x02
  std::uint8_t len = 0;       // payload bytes: 0..8 classic; 0..8, 12, 16, 20, 24, 32, 48, 64 FD
  std::array<std::uint8_t, 64> data{};

  std::span<const std::uint8_t> payload() const { return {data.data(), len}; }
  friend bool operator==(const CanFrame&, const CanFrame&) = default;
};

// True for a payload length CAN FD can carry.
bool valid_can_fd_length(int len);

// The physical values the five frames carry (units and resolutions as in canyon.dbc).
struct CanSolution {
  double lat_deg = 0, lon_deg = 0;
  double height_m = 0;
  double tow_s = 0;
  double vel_east_m_s = 0, vel_north_m_s = 0, vel_up_m_s = 0;
  double heading_deg = 0;
  double sigma_east_m = 0, sigma_north_m = 0, sigma_up_m = 0;
  double sigma_speed_m_s = 0;
  int fix_type = 0;  // VAL_ table: 0 None, 1 SPP, 2 DGNSS, 3 RTK float, 4 RTK fixed, 5 Predicted
  OutputMode mode = OutputMode::kNone;
  int solution_status = 0;  // canyon::SolutionStatus
  int sats_used = 0, sats_tracked = 0;
  int gps_week = 0;
  double hdop = 0;
  int alive_counter = 0;  // mod 16
  bool position_valid = false, velocity_valid = false, heading_valid = false, predicted = false;
  // CANYON_Integrity: protection levels (valid with protection_valid), IntegrityStatus (0
  // unavailable, 1 ok, 2 alert) and the method (0 none, 1 solution separation, 2 covariance).
  double hpl_m = 0, vpl_m = 0;
  int integrity_status = 0;
  int pl_method = 0;
  bool protection_valid = false;
};

// Heading is only meaningful when moving; below this horizontal speed HeadingValid is 0.
inline constexpr double kMinHeadingSpeed_m_s = 0.2;

// Fills the physical values from a solution; non-finite or unavailable quantities become 0 with
// their *_valid flag cleared (no NaN reaches the bus).
CanSolution to_can_solution(const PositionSolution& sol, const OutputMeta& meta, int alive_counter);

struct CanFrameIds {
  std::uint32_t position = 0x300, altitude = 0x301, velocity = 0x302, accuracy = 0x303,
                status = 0x304, integrity = 0x305;
  bool extended = false;
};

// The six frames, in DBC order (Position, AltitudeTime, Velocity, Accuracy, Status, Integrity),
// each 8 bytes (as FD frames with `fd`). Values beyond a signal's DBC range saturate at the range.
std::array<CanFrame, 6> encode_can_frames(const CanSolution& s, const CanFrameIds& ids, bool fd);

}  // namespace canyon
