// Typed RTCM 10403.3 messages: MSM observations, station ARP, descriptors, ephemerides, biases.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "core/gnss/types.h"
#include "core/time/gnss_time.h"

namespace canyon::rtcm3 {

inline constexpr int kMaxMsmSatellites = 64;
inline constexpr int kMaxMsmCells = 64;  // DF394 x DF395 is limited to 64 by the standard

// MSM header (DF002..DF418). Epoch fields stay as transmitted; `time` is the GPST instant
// resolved against the parser's approximate time (only meaningful when time_resolved).
struct MsmHeader {
  std::uint16_t message_type = 0;  // DF002, e.g. 1077
  Constellation sys = Constellation::kGps;
  std::uint8_t msm_level = 0;    // 4..7
  std::uint16_t station_id = 0;  // DF003
  // GPS/GAL/QZS/SBAS: ms of week in the system's scale (DF004/DF248/DF428); BDS: ms of BDT week
  // (DF427); GLONASS: ms of the GLONASST day (DF034).
  std::uint32_t epoch_time_ms = 0;
  std::uint8_t glonass_day_of_week = 7;  // DF416 (0 = Sunday, 7 = unknown); GLONASS only
  bool multiple_message = false;         // DF393: more MSMs of this epoch follow
  std::uint8_t iods = 0;                 // DF409 issue of data station
  std::uint8_t clock_steering = 0;       // DF411
  std::uint8_t external_clock = 0;       // DF412
  bool smoothing = false;                // DF417 divergence-free smoothing
  std::uint8_t smoothing_interval = 0;   // DF418
  std::uint64_t satellite_mask = 0;      // DF394, bit 63 = satellite 1
  std::uint32_t signal_mask = 0;         // DF395, bit 31 = signal 1
  GnssTime time;                         // GPST receiver epoch
  bool time_resolved = false;
};

// Per-satellite MSM data. Values NaN when absent/invalid in the message.
struct MsmSatellite {
  std::uint8_t id = 0;                      // satellite id in the system's numbering (1..64)
  double rough_range_ms = 0.0;              // DF397 + DF398 (ms); NaN when DF397 = 255
  std::uint8_t extended_info = 15;          // DF419 (GLONASS: channel + 7), MSM5/7; 15 when absent
  double rough_phase_range_rate_m_s = 0.0;  // DF399, MSM5/7; NaN when absent
};

// Per-cell (satellite x signal) MSM data. Full values are rough + fine; NaN when absent.
struct MsmCell {
  std::uint8_t sat_slot = 0;   // index into MsmMessage::sats
  std::uint8_t signal_id = 0;  // 1..32 (RTCM signal mask position)
  double pseudorange_m = 0.0;
  double phase_range_m = 0.0;
  double phase_range_rate_m_s = 0.0;      // MSM5/7
  std::uint16_t lock_time_indicator = 0;  // DF402 (MSM4/5) or DF407 (MSM6/7)
  std::uint32_t lock_time_ms = 0;         // minimum lock time the indicator stands for
  bool half_cycle_ambiguity = false;      // DF420
  double cnr_dbhz = 0.0;                  // DF403 / DF408; 0 when not available
};

struct MsmMessage {
  MsmHeader header;
  std::array<MsmSatellite, kMaxMsmSatellites> sats{};
  std::uint8_t n_sats = 0;
  std::array<MsmCell, kMaxMsmCells> cells{};
  std::uint8_t n_cells = 0;
};

// 1005 / 1006: stationary antenna reference point (ECEF, ITRF realisation year DF021).
struct StationArp {
  std::uint16_t message_type = 0;
  std::uint16_t station_id = 0;                        // DF003
  std::uint8_t itrf_year = 0;                          // DF021
  bool gps = false, glonass = false, galileo = false;  // DF022..DF024
  bool reference_station = false;                      // DF141 (0 = physical, 1 = non-physical)
  bool single_oscillator = false;                      // DF142
  std::uint8_t quarter_cycle = 0;                      // DF364
  std::array<double, 3> ecef_m{};                      // DF025..DF027
  double antenna_height_m = 0.0;                       // DF028 (1006 only)
};

// 1007 / 1008 / 1033: antenna and receiver descriptors (strings of at most 31 characters).
struct Descriptor {
  std::uint16_t message_type = 0;
  std::uint16_t station_id = 0;
  std::string antenna_descriptor;     // DF030
  std::uint8_t antenna_setup_id = 0;  // DF031
  std::string antenna_serial;         // DF033
  std::string receiver_type;          // DF228
  std::string firmware_version;       // DF230
  std::string receiver_serial;        // DF232
};

// 1019 / 1042 / 1044 / 1045 / 1046 in RINEX conventions (see core/gnss/rinex_nav.cc), plus the
// raw fields RINEX does not keep.
struct KeplerMessage {
  std::uint16_t message_type = 0;
  KeplerEphemeris eph;
  int week_raw = 0;             // week as transmitted (GPS/QZS mod 1024, GST, BDT)
  int accuracy_index = 0;       // URA index (GPS/QZS/BDS) or SISA index (GAL)
  double toc_s = 0.0;           // toc seconds of week in the system's own scale
  bool l2_p_data_flag = false;  // GPS DF103
  bool time_resolved = false;   // week resolved against an approximate time (GAL/BDS always)
};

// 1020 GLONASS ephemeris in RINEX conventions (tau_n_s = -TauN).
struct GlonassMessage {
  GlonassEphemeris eph;
  std::uint8_t tb = 0;         // DF110, 15-minute index in the GLONASST day
  std::uint16_t tk = 0;        // DF107 raw (hours << 7 | minutes << 1 | 30 s)
  double delta_tau_n_s = 0.0;  // DF125
  std::uint8_t p1 = 0;         // DF106
  bool time_resolved = false;  // toe placed on a day from the approximate time
};

// 1230 GLONASS L1/L2 code-phase biases (m), NaN where the mask has no value.
struct GlonassBiases {
  std::uint16_t station_id = 0;
  bool aligned = false;            // DF421 code-phase bias indicator
  std::uint8_t mask = 0;           // DF422
  std::array<double, 4> bias_m{};  // L1 C/A, L1 P, L2 C/A, L2 P
};

}  // namespace canyon::rtcm3
