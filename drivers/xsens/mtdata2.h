// Xsens MTData2 (MID 0x36): data identifiers, number formats and the typed decoded message.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "core/imu/imu_types.h"
#include "core/time/gnss_time.h"

namespace canyon::xsens {

// A data identifier is group|type (mask 0xF8F0), coordinate system (0x000C) and number format
// (0x0003).
enum class DataType : std::uint16_t {
  kTemperature = 0x0810,
  kUtcTime = 0x1010,
  kPacketCounter = 0x1020,
  kSampleTimeFine = 0x1060,
  kSampleTimeCoarse = 0x1070,
  kQuaternion = 0x2010,
  kRotationMatrix = 0x2020,
  kEulerAngles = 0x2030,
  kBaroPressure = 0x3010,
  kDeltaV = 0x4010,
  kAcceleration = 0x4020,
  kFreeAcceleration = 0x4030,
  kAccelerationHr = 0x4040,
  kAltitudeEllipsoid = 0x5020,
  kPositionEcef = 0x5030,
  kLatLon = 0x5040,
  kGnssPvtData = 0x7010,
  kGnssSatInfo = 0x7020,
  kRateOfTurn = 0x8020,
  kDeltaQ = 0x8030,
  kRateOfTurnHr = 0x8040,
  kMagneticField = 0xC020,
  kVelocityXyz = 0xD010,
  kStatusByte = 0xE010,
  kStatusWord = 0xE020,
};

enum class Precision : std::uint8_t { kFloat32 = 0, kFp1220 = 1, kFp1632 = 2, kFloat64 = 3 };
enum class CoordinateSystem : std::uint8_t { kEnu = 0x0, kNed = 0x4, kNwu = 0x8 };

inline constexpr std::uint16_t kDataTypeMask = 0xF8F0;
inline DataType data_type(std::uint16_t data_id) {
  return static_cast<DataType>(data_id & kDataTypeMask);
}
inline Precision precision(std::uint16_t data_id) {
  return static_cast<Precision>(data_id & 0x0003);
}
// 0x000C is reserved (not a coordinate system); it is reported as-is.
inline std::uint8_t coordinate_system_bits(std::uint16_t data_id) { return data_id & 0x000C; }
// Bytes one number takes in the format: 4, 4, 6 or 8.
std::size_t precision_bytes(Precision p);

// Xsens name of a data type ("Acceleration", "GNSSPVTData" ...), nullptr when unknown.
const char* data_type_name(DataType t);
const char* precision_name(Precision p);                // "Float32", "FP1220", "FP1632", "Float64"
const char* coordinate_system_name(std::uint8_t bits);  // "EastNorthUp", ... or "Reserved"
// Whether the type's low nibble selects a number format / coordinate system at all.
bool has_precision(DataType t);
bool has_coordinate_system(DataType t);

// Number readers for the four formats (big-endian on the wire). Fixed point: 12.20 is an int32
// scaled by 2^-20; 16.32 is the 32-bit fraction followed by the signed 16-bit integer part.
double read_real(const std::byte* p, Precision format);

struct Vec3 {
  double x = 0, y = 0, z = 0;
};
struct Quat {
  double q0 = 1, q1 = 0, q2 = 0, q3 = 0;  // q0 scalar; rotation sensor -> local frame
};

struct UtcTime {
  std::uint32_t ns = 0;
  std::uint16_t year = 0;
  std::uint8_t month = 0, day = 0, hour = 0, minute = 0, second = 0;
  std::uint8_t flags = 0;  // bit 0 date valid, bit 1 time of day valid, bit 2 fully resolved
};

// GnssPvtData (0x7010, 94 bytes; the u-blox NAV-PVT subset the MTi forwards).
struct GnssPvtData {
  std::uint32_t itow_ms = 0;
  std::uint16_t year = 0;
  std::uint8_t month = 0, day = 0, hour = 0, min = 0, sec = 0;
  std::uint8_t valid = 0;
  std::uint32_t t_acc_ns = 0;
  std::int32_t nano_ns = 0;
  std::uint8_t fix_type = 0, flags = 0, num_sv = 0, reserved1 = 0;
  std::int32_t lon_1e7_deg = 0, lat_1e7_deg = 0;
  std::int32_t height_mm = 0, hmsl_mm = 0;
  std::uint32_t h_acc_mm = 0, v_acc_mm = 0;
  std::int32_t vel_n_mm_s = 0, vel_e_mm_s = 0, vel_d_mm_s = 0;
  std::int32_t g_speed_mm_s = 0;
  std::int32_t head_mot_1e5_deg = 0;
  std::uint32_t s_acc_mm_s = 0;
  std::uint32_t head_acc_1e5_deg = 0;
  std::int32_t head_veh_1e5_deg = 0;
  std::uint16_t gdop_0_01 = 0, pdop_0_01 = 0, tdop_0_01 = 0, vdop_0_01 = 0, hdop_0_01 = 0,
                ndop_0_01 = 0, edop_0_01 = 0;
};

// GnssSatInfo (0x7020): 8-byte header plus 4 bytes per satellite.
struct GnssSatInfo {
  struct Sat {
    std::uint8_t gnss_id = 0, sv_id = 0, cno_dbhz = 0, flags = 0;
  };
  static constexpr std::size_t kMaxSats = 64;
  std::uint32_t itow_ms = 0;
  std::uint8_t num_svs = 0;  // as sent; sats holds min(num_svs, bytes present, kMaxSats)
  std::array<std::uint8_t, 3> reserved{};
  std::array<Sat, kMaxSats> sats{};
  std::size_t n_sats = 0;
};

// One MTData2 message. `packets` lists every packet in wire order (known or not); a field is
// valid when has(type) is true, and its data identifier (format, frame) is id_of(type).
struct MtData2 {
  struct Packet {
    std::uint16_t data_id = 0;
    std::uint8_t size = 0;
    bool decoded = false;  // false: unknown type, or shorter than the type needs
  };
  static constexpr std::size_t kMaxPackets = 64;  // 255-byte packets cannot fill 2048 B past 64
  std::array<Packet, kMaxPackets> packets{};
  std::size_t n_packets = 0;

  std::uint16_t packet_counter = 0;
  std::uint32_t sample_time_fine = 0;    // 10 kHz ticks, wraps at 2^32
  std::uint32_t sample_time_coarse = 0;  // s
  UtcTime utc_time;
  Quat quaternion;
  std::array<double, 9> rotation_matrix{};  // a b c d e f g h i in wire (column-major) order
  Vec3 euler_deg;                           // roll, pitch, yaw
  double temperature_c = 0;
  std::uint32_t baro_pressure_pa = 0;
  Vec3 delta_v_m_s;
  Vec3 acceleration_m_s2;
  Vec3 free_acceleration_m_s2;
  Vec3 acceleration_hr_m_s2;
  double altitude_ellipsoid_m = 0;
  Vec3 position_ecef_m;
  double lat_deg = 0, lon_deg = 0;
  GnssPvtData gnss_pvt;
  GnssSatInfo gnss_sat_info;
  Vec3 rate_of_turn_rad_s;
  Quat delta_q;
  Vec3 rate_of_turn_hr_rad_s;
  Vec3 magnetic_field_au;  // normalised to 1.0 at calibration
  Vec3 velocity_m_s;
  std::uint8_t status_byte = 0;
  std::uint32_t status_word = 0;

  // Presence per known type (bit = field_index(type)) and the identifier each arrived with.
  std::uint32_t present = 0;
  std::array<std::uint16_t, 32> ids{};

  bool has(DataType t) const;
  // The data identifier the field arrived with (last occurrence), 0 when absent.
  std::uint16_t id_of(DataType t) const;
};

// Dense index 0..24 of a known data type, -1 for others.
int field_index(DataType t);

enum class MtData2Status : std::uint8_t {
  kOk,
  kShortPacket,  // a packet shorter than its type needs (skipped; the rest decoded)
  kTruncated,    // a packet header or size runs past the payload end: message unusable
  kTooManyPackets,
};

// Decodes an MTData2 payload into `out` (reset first). kOk and kShortPacket leave a usable
// message; the count of short packets goes to *short_packets.
MtData2Status decode_mtdata2(std::span<const std::byte> payload, MtData2* out,
                             std::size_t* short_packets = nullptr);

// Inertial sample: Acceleration and RateOfTurn as measured; attitude from Quaternion (else
// RotationMatrix, else EulerAngles) rotated into ENU whatever frame the device was set to;
// sensor time from SampleTimeFine (100 us ticks), extended past its 2^32 wrap by
// SampleTimeCoarse when present.
ImuSample to_imu_sample(const MtData2& m, std::int64_t rx_mono_ns);

// The packet's UtcTime as GPST: whole seconds through the calendar (leap seconds applied), the
// nanoseconds added as integers, so the stamp is exact. nullopt unless UtcTime is present with
// its date and time-of-day valid flags (bits 0 and 1) set.
std::optional<GnssTime> utc_time_gpst(const MtData2& m);

}  // namespace canyon::xsens
