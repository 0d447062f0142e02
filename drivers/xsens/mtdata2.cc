// Xsens MTData2 decoding: packet walk, the four number formats, and the ImuSample conversion.
#include "drivers/xsens/mtdata2.h"

#include <bit>
#include <cmath>
#include <cstring>

namespace canyon::xsens {
namespace {

std::uint8_t u8(const std::byte* p) { return static_cast<std::uint8_t>(p[0]); }
std::uint16_t u16(const std::byte* p) {
  return static_cast<std::uint16_t>((u8(p) << 8) | u8(p + 1));
}
std::uint32_t u32(const std::byte* p) {
  return (static_cast<std::uint32_t>(u8(p)) << 24) | (static_cast<std::uint32_t>(u8(p + 1)) << 16) |
         (static_cast<std::uint32_t>(u8(p + 2)) << 8) | u8(p + 3);
}
std::int32_t i32(const std::byte* p) { return static_cast<std::int32_t>(u32(p)); }
std::uint64_t u64(const std::byte* p) {
  return (static_cast<std::uint64_t>(u32(p)) << 32) | u32(p + 4);
}

constexpr DataType kKnownTypes[] = {
    DataType::kTemperature,      DataType::kUtcTime,
    DataType::kPacketCounter,    DataType::kSampleTimeFine,
    DataType::kSampleTimeCoarse, DataType::kQuaternion,
    DataType::kRotationMatrix,   DataType::kEulerAngles,
    DataType::kBaroPressure,     DataType::kDeltaV,
    DataType::kAcceleration,     DataType::kFreeAcceleration,
    DataType::kAccelerationHr,   DataType::kAltitudeEllipsoid,
    DataType::kPositionEcef,     DataType::kLatLon,
    DataType::kGnssPvtData,      DataType::kGnssSatInfo,
    DataType::kRateOfTurn,       DataType::kDeltaQ,
    DataType::kRateOfTurnHr,     DataType::kMagneticField,
    DataType::kVelocityXyz,      DataType::kStatusByte,
    DataType::kStatusWord,
};

Vec3 read_vec3(const std::byte* p, Precision f) {
  const std::size_t n = precision_bytes(f);
  return Vec3{read_real(p, f), read_real(p + n, f), read_real(p + 2 * n, f)};
}
Quat read_quat(const std::byte* p, Precision f) {
  const std::size_t n = precision_bytes(f);
  return Quat{read_real(p, f), read_real(p + n, f), read_real(p + 2 * n, f),
              read_real(p + 3 * n, f)};
}

// Bytes a packet of this type needs; 0 for variable or unknown.
std::size_t required_bytes(DataType t, Precision f) {
  const std::size_t n = precision_bytes(f);
  switch (t) {
    case DataType::kTemperature:
    case DataType::kAltitudeEllipsoid:
      return n;
    case DataType::kLatLon:
      return 2 * n;
    case DataType::kDeltaV:
    case DataType::kAcceleration:
    case DataType::kFreeAcceleration:
    case DataType::kAccelerationHr:
    case DataType::kRateOfTurn:
    case DataType::kRateOfTurnHr:
    case DataType::kEulerAngles:
    case DataType::kPositionEcef:
    case DataType::kVelocityXyz:
    case DataType::kMagneticField:
      return 3 * n;
    case DataType::kQuaternion:
    case DataType::kDeltaQ:
      return 4 * n;
    case DataType::kRotationMatrix:
      return 9 * n;
    case DataType::kUtcTime:
      return 12;
    case DataType::kPacketCounter:
      return 2;
    case DataType::kSampleTimeFine:
    case DataType::kSampleTimeCoarse:
    case DataType::kBaroPressure:
    case DataType::kStatusWord:
      return 4;
    case DataType::kStatusByte:
      return 1;
    case DataType::kGnssPvtData:
      return 94;
    case DataType::kGnssSatInfo:
      return 8;
  }
  return 0;
}

void decode_pvt(const std::byte* p, GnssPvtData* g) {
  g->itow_ms = u32(p);
  g->year = u16(p + 4);
  g->month = u8(p + 6);
  g->day = u8(p + 7);
  g->hour = u8(p + 8);
  g->min = u8(p + 9);
  g->sec = u8(p + 10);
  g->valid = u8(p + 11);
  g->t_acc_ns = u32(p + 12);
  g->nano_ns = i32(p + 16);
  g->fix_type = u8(p + 20);
  g->flags = u8(p + 21);
  g->num_sv = u8(p + 22);
  g->reserved1 = u8(p + 23);
  g->lon_1e7_deg = i32(p + 24);
  g->lat_1e7_deg = i32(p + 28);
  g->height_mm = i32(p + 32);
  g->hmsl_mm = i32(p + 36);
  g->h_acc_mm = u32(p + 40);
  g->v_acc_mm = u32(p + 44);
  g->vel_n_mm_s = i32(p + 48);
  g->vel_e_mm_s = i32(p + 52);
  g->vel_d_mm_s = i32(p + 56);
  g->g_speed_mm_s = i32(p + 60);
  g->head_mot_1e5_deg = i32(p + 64);
  g->s_acc_mm_s = u32(p + 68);
  g->head_acc_1e5_deg = u32(p + 72);
  g->head_veh_1e5_deg = i32(p + 76);
  g->gdop_0_01 = u16(p + 80);
  g->pdop_0_01 = u16(p + 82);
  g->tdop_0_01 = u16(p + 84);
  g->vdop_0_01 = u16(p + 86);
  g->hdop_0_01 = u16(p + 88);
  g->ndop_0_01 = u16(p + 90);
  g->edop_0_01 = u16(p + 92);
}

void decode_packet(DataType t, Precision f, const std::byte* p, std::size_t size, MtData2* m) {
  switch (t) {
    case DataType::kTemperature:
      m->temperature_c = read_real(p, f);
      break;
    case DataType::kUtcTime:
      m->utc_time.ns = u32(p);
      m->utc_time.year = u16(p + 4);
      m->utc_time.month = u8(p + 6);
      m->utc_time.day = u8(p + 7);
      m->utc_time.hour = u8(p + 8);
      m->utc_time.minute = u8(p + 9);
      m->utc_time.second = u8(p + 10);
      m->utc_time.flags = u8(p + 11);
      break;
    case DataType::kPacketCounter:
      m->packet_counter = u16(p);
      break;
    case DataType::kSampleTimeFine:
      m->sample_time_fine = u32(p);
      break;
    case DataType::kSampleTimeCoarse:
      m->sample_time_coarse = u32(p);
      break;
    case DataType::kQuaternion:
      m->quaternion = read_quat(p, f);
      break;
    case DataType::kRotationMatrix:
      for (std::size_t i = 0; i < 9; ++i) {
        m->rotation_matrix[i] = read_real(p + i * precision_bytes(f), f);
      }
      break;
    case DataType::kEulerAngles:
      m->euler_deg = read_vec3(p, f);
      break;
    case DataType::kBaroPressure:
      m->baro_pressure_pa = u32(p);
      break;
    case DataType::kDeltaV:
      m->delta_v_m_s = read_vec3(p, f);
      break;
    case DataType::kAcceleration:
      m->acceleration_m_s2 = read_vec3(p, f);
      break;
    case DataType::kFreeAcceleration:
      m->free_acceleration_m_s2 = read_vec3(p, f);
      break;
    case DataType::kAccelerationHr:
      m->acceleration_hr_m_s2 = read_vec3(p, f);
      break;
    case DataType::kAltitudeEllipsoid:
      m->altitude_ellipsoid_m = read_real(p, f);
      break;
    case DataType::kPositionEcef:
      m->position_ecef_m = read_vec3(p, f);
      break;
    case DataType::kLatLon:
      m->lat_deg = read_real(p, f);
      m->lon_deg = read_real(p + precision_bytes(f), f);
      break;
    case DataType::kGnssPvtData:
      decode_pvt(p, &m->gnss_pvt);
      break;
    case DataType::kGnssSatInfo: {
      GnssSatInfo& s = m->gnss_sat_info;
      s.itow_ms = u32(p);
      s.num_svs = u8(p + 4);
      for (std::size_t i = 0; i < 3; ++i) s.reserved[i] = u8(p + 5 + i);
      std::size_t n = (size - 8) / 4;
      if (n > s.num_svs) n = s.num_svs;
      if (n > GnssSatInfo::kMaxSats) n = GnssSatInfo::kMaxSats;
      for (std::size_t i = 0; i < n; ++i) {
        const std::byte* q = p + 8 + 4 * i;
        s.sats[i] = GnssSatInfo::Sat{u8(q), u8(q + 1), u8(q + 2), u8(q + 3)};
      }
      s.n_sats = n;
      break;
    }
    case DataType::kRateOfTurn:
      m->rate_of_turn_rad_s = read_vec3(p, f);
      break;
    case DataType::kDeltaQ:
      m->delta_q = read_quat(p, f);
      break;
    case DataType::kRateOfTurnHr:
      m->rate_of_turn_hr_rad_s = read_vec3(p, f);
      break;
    case DataType::kMagneticField:
      m->magnetic_field_au = read_vec3(p, f);
      break;
    case DataType::kVelocityXyz:
      m->velocity_m_s = read_vec3(p, f);
      break;
    case DataType::kStatusByte:
      m->status_byte = u8(p);
      break;
    case DataType::kStatusWord:
      m->status_word = u32(p);
      break;
  }
}

// Rotation taking vectors in the device's chosen local frame into ENU.
Eigen::Matrix3d enu_from_local(std::uint8_t coordinate_bits) {
  Eigen::Matrix3d r;
  if (coordinate_bits == static_cast<std::uint8_t>(CoordinateSystem::kNed)) {
    r << 0, 1, 0, 1, 0, 0, 0, 0, -1;  // east = y_ned, north = x_ned, up = -z_ned
  } else if (coordinate_bits == static_cast<std::uint8_t>(CoordinateSystem::kNwu)) {
    r << 0, -1, 0, 1, 0, 0, 0, 0, 1;  // east = -y_nwu, north = x_nwu, up = z_nwu
  } else {
    r.setIdentity();
  }
  return r;
}

}  // namespace

std::size_t precision_bytes(Precision p) {
  switch (p) {
    case Precision::kFloat32:
      return 4;
    case Precision::kFp1220:
      return 4;
    case Precision::kFp1632:
      return 6;
    case Precision::kFloat64:
      return 8;
  }
  return 4;
}

const char* data_type_name(DataType t) {
  switch (t) {
    case DataType::kTemperature:
      return "Temperature";
    case DataType::kUtcTime:
      return "UTCTime";
    case DataType::kPacketCounter:
      return "PacketCounter";
    case DataType::kSampleTimeFine:
      return "SampleTimeFine";
    case DataType::kSampleTimeCoarse:
      return "SampleTimeCoarse";
    case DataType::kQuaternion:
      return "Quaternion";
    case DataType::kRotationMatrix:
      return "RotationMatrix";
    case DataType::kEulerAngles:
      return "EulerAngles";
    case DataType::kBaroPressure:
      return "BaroPressure";
    case DataType::kDeltaV:
      return "DeltaV";
    case DataType::kAcceleration:
      return "Acceleration";
    case DataType::kFreeAcceleration:
      return "FreeAcceleration";
    case DataType::kAccelerationHr:
      return "AccelerationHR";
    case DataType::kAltitudeEllipsoid:
      return "AltitudeEllipsoid";
    case DataType::kPositionEcef:
      return "PositionECEF";
    case DataType::kLatLon:
      return "LatLon";
    case DataType::kGnssPvtData:
      return "GNSSPVTData";
    case DataType::kGnssSatInfo:
      return "GNSSSatInfo";
    case DataType::kRateOfTurn:
      return "RateOfTurn";
    case DataType::kDeltaQ:
      return "DeltaQ";
    case DataType::kRateOfTurnHr:
      return "RateOfTurnHR";
    case DataType::kMagneticField:
      return "MagneticField";
    case DataType::kVelocityXyz:
      return "VelocityXYZ";
    case DataType::kStatusByte:
      return "StatusByte";
    case DataType::kStatusWord:
      return "StatusWord";
  }
  return nullptr;
}

const char* precision_name(Precision p) {
  switch (p) {
    case Precision::kFloat32:
      return "Float32";
    case Precision::kFp1220:
      return "FP1220";
    case Precision::kFp1632:
      return "FP1632";
    case Precision::kFloat64:
      return "Float64";
  }
  return "Float32";
}

const char* coordinate_system_name(std::uint8_t bits) {
  switch (bits) {
    case 0x0:
      return "EastNorthUp";
    case 0x4:
      return "NorthEastDown";
    case 0x8:
      return "NorthWestUp";
    default:
      return "Reserved";
  }
}

bool has_precision(DataType t) {
  switch (t) {
    case DataType::kTemperature:
    case DataType::kQuaternion:
    case DataType::kRotationMatrix:
    case DataType::kEulerAngles:
    case DataType::kDeltaV:
    case DataType::kAcceleration:
    case DataType::kFreeAcceleration:
    case DataType::kAccelerationHr:
    case DataType::kAltitudeEllipsoid:
    case DataType::kPositionEcef:
    case DataType::kLatLon:
    case DataType::kDeltaQ:
    case DataType::kRateOfTurn:
    case DataType::kRateOfTurnHr:
    case DataType::kVelocityXyz:
    case DataType::kMagneticField:
      return true;
    default:
      return false;
  }
}

bool has_coordinate_system(DataType t) {
  return t == DataType::kQuaternion || t == DataType::kRotationMatrix ||
         t == DataType::kEulerAngles || t == DataType::kVelocityXyz;
}

double read_real(const std::byte* p, Precision format) {
  switch (format) {
    case Precision::kFloat32:
      return static_cast<double>(std::bit_cast<float>(u32(p)));
    case Precision::kFp1220:
      return static_cast<double>(i32(p)) / 1048576.0;
    case Precision::kFp1632: {
      // 48-bit two's complement: integer part (signed 16) above the 32-bit fraction. Exact in a
      // double (48 < 53 significant bits).
      const auto integer = static_cast<std::int16_t>(u16(p + 4));
      const std::int64_t fixed =
          (static_cast<std::int64_t>(integer) * 4294967296LL) + static_cast<std::int64_t>(u32(p));
      return static_cast<double>(fixed) / 4294967296.0;
    }
    case Precision::kFloat64:
      return std::bit_cast<double>(u64(p));
  }
  return 0.0;
}

int field_index(DataType t) {
  for (std::size_t i = 0; i < std::size(kKnownTypes); ++i) {
    if (kKnownTypes[i] == t) return static_cast<int>(i);
  }
  return -1;
}

bool MtData2::has(DataType t) const {
  const int i = field_index(t);
  return i >= 0 && (present >> i) & 1U;
}

std::uint16_t MtData2::id_of(DataType t) const {
  const int i = field_index(t);
  return i >= 0 && ((present >> i) & 1U) ? ids[static_cast<std::size_t>(i)] : 0;
}

MtData2Status decode_mtdata2(std::span<const std::byte> payload, MtData2* out,
                             std::size_t* short_packets) {
  // Reset only what tells validity; stale values behind a cleared presence bit are never read.
  out->n_packets = 0;
  out->present = 0;
  std::size_t n_short = 0;
  std::size_t pos = 0;
  while (pos < payload.size()) {
    if (payload.size() - pos < 3) return MtData2Status::kTruncated;
    const std::uint16_t id = u16(payload.data() + pos);
    const std::size_t size = u8(payload.data() + pos + 2);
    pos += 3;
    if (payload.size() - pos < size) return MtData2Status::kTruncated;
    if (out->n_packets == MtData2::kMaxPackets) return MtData2Status::kTooManyPackets;
    MtData2::Packet& packet = out->packets[out->n_packets++];
    packet.data_id = id;
    packet.size = static_cast<std::uint8_t>(size);
    packet.decoded = false;
    const DataType type = data_type(id);
    const int index = field_index(type);
    if (index >= 0) {
      const Precision f = has_precision(type) ? precision(id) : Precision::kFloat32;
      if (size >= required_bytes(type, f)) {
        decode_packet(type, f, payload.data() + pos, size, out);
        out->present |= 1U << index;
        out->ids[static_cast<std::size_t>(index)] = id;
        packet.decoded = true;
      } else {
        ++n_short;
      }
    }
    pos += size;
  }
  if (short_packets != nullptr) *short_packets = n_short;
  return n_short > 0 ? MtData2Status::kShortPacket : MtData2Status::kOk;
}

ImuSample to_imu_sample(const MtData2& m, std::int64_t rx_mono_ns) {
  ImuSample s;
  s.rx_mono_ns = rx_mono_ns;
  constexpr std::int64_t kTickNs = 100'000;  // SampleTimeFine runs at 10 kHz
  if (m.has(DataType::kSampleTimeFine)) {
    if (m.has(DataType::kSampleTimeCoarse)) {
      // Coarse counts whole seconds and does not wrap in practice; fine supplies the sub-second.
      s.sensor_time_ns = static_cast<std::int64_t>(m.sample_time_coarse) * 1'000'000'000LL +
                         static_cast<std::int64_t>(m.sample_time_fine % 10'000) * kTickNs;
    } else {
      s.sensor_time_ns = static_cast<std::int64_t>(m.sample_time_fine) * kTickNs;
    }
  }
  if (m.has(DataType::kAcceleration)) {
    const Vec3& a = m.acceleration_m_s2;
    s.accel_m_s2 = Eigen::Vector3d(a.x, a.y, a.z);
    s.has_accel = true;
  }
  if (m.has(DataType::kRateOfTurn)) {
    const Vec3& w = m.rate_of_turn_rad_s;
    s.gyro_rad_s = Eigen::Vector3d(w.x, w.y, w.z);
    s.has_gyro = true;
  }
  Eigen::Matrix3d local_from_body;
  std::uint16_t id = 0;
  if (m.has(DataType::kQuaternion)) {
    const Quat& q = m.quaternion;
    local_from_body = Eigen::Quaterniond(q.q0, q.q1, q.q2, q.q3).normalized().toRotationMatrix();
    id = m.id_of(DataType::kQuaternion);
  } else if (m.has(DataType::kRotationMatrix)) {
    const auto& r = m.rotation_matrix;
    // Sent column by column: a b c is the first column.
    local_from_body << r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8];
    id = m.id_of(DataType::kRotationMatrix);
  } else if (m.has(DataType::kEulerAngles)) {
    constexpr double kDeg = M_PI / 180.0;
    const Vec3& e = m.euler_deg;
    local_from_body = (Eigen::AngleAxisd(e.z * kDeg, Eigen::Vector3d::UnitZ()) *
                       Eigen::AngleAxisd(e.y * kDeg, Eigen::Vector3d::UnitY()) *
                       Eigen::AngleAxisd(e.x * kDeg, Eigen::Vector3d::UnitX()))
                          .toRotationMatrix();
    id = m.id_of(DataType::kEulerAngles);
  } else {
    return s;
  }
  const Eigen::Matrix3d enu_from_body =
      enu_from_local(coordinate_system_bits(id)) * local_from_body;
  s.attitude = Eigen::Quaterniond(enu_from_body).normalized();
  s.has_attitude = std::isfinite(s.attitude.w()) && std::isfinite(s.attitude.x()) &&
                   std::isfinite(s.attitude.y()) && std::isfinite(s.attitude.z());
  if (!s.has_attitude) s.attitude = Eigen::Quaterniond::Identity();
  return s;
}

std::optional<GnssTime> utc_time_gpst(const MtData2& m) {
  if (!m.has(DataType::kUtcTime) || (m.utc_time.flags & 0x03) != 0x03) return std::nullopt;
  CalendarTime cal;
  cal.year = m.utc_time.year;
  cal.month = m.utc_time.month;
  cal.day = m.utc_time.day;
  cal.hour = m.utc_time.hour;
  cal.minute = m.utc_time.minute;
  cal.second = m.utc_time.second;
  return GnssTime{from_calendar(cal, TimeSystem::kUtc).ns +
                  static_cast<std::int64_t>(m.utc_time.ns)};
}

}  // namespace canyon::xsens
