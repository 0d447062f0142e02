// `canyon decode --format xsens`: every Xbus message as one JSON line, Xsens field names.
#include <cstdio>
#include <span>
#include <string>

#include "drivers/common/json_line.h"
#include "drivers/xsens/mtdata2.h"
#include "drivers/xsens/xsens_parser.h"
#include "tools/lib/decode.h"
#include "tools/lib/decode_common.h"

namespace canyon {
namespace {

using xsens::DataType;

std::string hex16(std::uint16_t v) {
  char buf[8];
  std::snprintf(buf, sizeof(buf), "0x%04X", v);
  return buf;
}

void vec(JsonLine& j, const char* key, const xsens::Vec3& v) {
  j.begin_array(key).value(v.x).value(v.y).value(v.z).end_array();
}
void quat(JsonLine& j, const char* key, const xsens::Quat& q) {
  j.begin_array(key).value(q.q0).value(q.q1).value(q.q2).value(q.q3).end_array();
}

std::string utc_text(const xsens::UtcTime& t) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%04u-%02u-%02uT%02u:%02u:%02u.%09uZ", t.year, t.month, t.day,
                t.hour, t.minute, t.second, t.ns);
  return buf;
}

class JsonSink : public xsens::XsensSink {
 public:
  explicit JsonSink(JsonLineWriter& out) : out_(out) {}

  void on_mtdata2(const xsens::MtData2& m) override {
    JsonLine j;
    if (!out_.start("MTData2", &j)) return;
    // Number format and frame of each packet, as sent (Xsens data identifiers).
    j.begin_array("DataIds");
    for (std::size_t i = 0; i < m.n_packets; ++i)
      j.value(std::string_view(hex16(m.packets[i].data_id)));
    j.end_array();
    if (m.has(DataType::kPacketCounter)) j.field("PacketCounter", unsigned{m.packet_counter});
    if (m.has(DataType::kSampleTimeFine)) j.field("SampleTimeFine", unsigned{m.sample_time_fine});
    if (m.has(DataType::kSampleTimeCoarse)) {
      j.field("SampleTimeCoarse", unsigned{m.sample_time_coarse});
    }
    if (m.has(DataType::kUtcTime)) {
      j.begin_object("UtcTime")
          .field("time", utc_text(m.utc_time))
          .field("flags", unsigned{m.utc_time.flags})
          .end_object();
    }
    if (m.has(DataType::kQuaternion)) quat(j, "Quaternion", m.quaternion);
    if (m.has(DataType::kRotationMatrix)) {
      j.begin_array("RotationMatrix");
      for (double v : m.rotation_matrix) j.value(v);
      j.end_array();
    }
    if (m.has(DataType::kEulerAngles)) vec(j, "EulerAngles", m.euler_deg);
    if (m.has(DataType::kDeltaV)) vec(j, "DeltaV", m.delta_v_m_s);
    if (m.has(DataType::kAcceleration)) vec(j, "Acceleration", m.acceleration_m_s2);
    if (m.has(DataType::kFreeAcceleration)) vec(j, "FreeAcceleration", m.free_acceleration_m_s2);
    if (m.has(DataType::kAccelerationHr)) vec(j, "AccelerationHR", m.acceleration_hr_m_s2);
    if (m.has(DataType::kRateOfTurn)) vec(j, "RateOfTurn", m.rate_of_turn_rad_s);
    if (m.has(DataType::kRateOfTurnHr)) vec(j, "RateOfTurnHR", m.rate_of_turn_hr_rad_s);
    if (m.has(DataType::kDeltaQ)) quat(j, "DeltaQ", m.delta_q);
    if (m.has(DataType::kMagneticField)) vec(j, "MagneticField", m.magnetic_field_au);
    if (m.has(DataType::kVelocityXyz)) vec(j, "VelocityXYZ", m.velocity_m_s);
    if (m.has(DataType::kPositionEcef)) vec(j, "PositionECEF", m.position_ecef_m);
    if (m.has(DataType::kLatLon))
      j.begin_array("LatLon").value(m.lat_deg).value(m.lon_deg).end_array();
    if (m.has(DataType::kAltitudeEllipsoid)) j.field("AltitudeEllipsoid", m.altitude_ellipsoid_m);
    if (m.has(DataType::kTemperature)) j.field("Temperature", m.temperature_c);
    if (m.has(DataType::kBaroPressure)) j.field("BaroPressure", unsigned{m.baro_pressure_pa});
    if (m.has(DataType::kStatusByte)) j.field("StatusByte", unsigned{m.status_byte});
    if (m.has(DataType::kStatusWord)) j.field("StatusWord", unsigned{m.status_word});
    if (m.has(DataType::kGnssPvtData)) {
      const xsens::GnssPvtData& g = m.gnss_pvt;
      j.begin_object("GnssPvtData")
          .field("itow", unsigned{g.itow_ms})
          .field("year", unsigned{g.year})
          .field("month", unsigned{g.month})
          .field("day", unsigned{g.day})
          .field("hour", unsigned{g.hour})
          .field("min", unsigned{g.min})
          .field("sec", unsigned{g.sec})
          .field("valid", unsigned{g.valid})
          .field("tAcc", unsigned{g.t_acc_ns})
          .field("nano", int{g.nano_ns})
          .field("fixType", unsigned{g.fix_type})
          .field("flags", unsigned{g.flags})
          .field("numSV", unsigned{g.num_sv})
          .field("lon", g.lon_1e7_deg * 1e-7)
          .field("lat", g.lat_1e7_deg * 1e-7)
          .field("height", g.height_mm * 1e-3)
          .field("hMSL", g.hmsl_mm * 1e-3)
          .field("hAcc", g.h_acc_mm * 1e-3)
          .field("vAcc", g.v_acc_mm * 1e-3)
          .field("velN", g.vel_n_mm_s * 1e-3)
          .field("velE", g.vel_e_mm_s * 1e-3)
          .field("velD", g.vel_d_mm_s * 1e-3)
          .field("gSpeed", g.g_speed_mm_s * 1e-3)
          .field("headMot", g.head_mot_1e5_deg * 1e-5)
          .field("sAcc", g.s_acc_mm_s * 1e-3)
          .field("headAcc", g.head_acc_1e5_deg * 1e-5)
          .field("headVeh", g.head_veh_1e5_deg * 1e-5)
          .field("gdop", g.gdop_0_01 * 0.01)
          .field("pdop", g.pdop_0_01 * 0.01)
          .field("tdop", g.tdop_0_01 * 0.01)
          .field("vdop", g.vdop_0_01 * 0.01)
          .field("hdop", g.hdop_0_01 * 0.01)
          .field("ndop", g.ndop_0_01 * 0.01)
          .field("edop", g.edop_0_01 * 0.01)
          .end_object();
    }
    if (m.has(DataType::kGnssSatInfo)) {
      const xsens::GnssSatInfo& s = m.gnss_sat_info;
      j.begin_object("GnssSatInfo")
          .field("itow", unsigned{s.itow_ms})
          .field("numSvs", unsigned{s.num_svs});
      j.begin_array("sats");
      for (std::size_t i = 0; i < s.n_sats; ++i) {
        j.begin_object()
            .field("gnssId", unsigned{s.sats[i].gnss_id})
            .field("svId", unsigned{s.sats[i].sv_id})
            .field("cno", unsigned{s.sats[i].cno_dbhz})
            .field("flags", unsigned{s.sats[i].flags})
            .end_object();
      }
      j.end_array().end_object();
    }
    out_.emit(j);
  }

  void on_ack(std::uint8_t mid) override {
    JsonLine j;
    if (!out_.start(xsens::mid_name(mid), &j)) return;
    out_.emit(j);
  }

  void on_output_configuration(const xsens::OutputConfiguration& c) override {
    JsonLine j;
    if (!out_.start("OutputConfiguration", &j)) return;
    j.begin_array("settings");
    for (std::size_t i = 0; i < c.n_settings; ++i) {
      const auto& s = c.settings[i];
      const char* name = xsens::data_type_name(xsens::data_type(s.data_id));
      j.begin_object()
          .field("dataId", hex16(s.data_id))
          .field("name", name != nullptr ? name : "unknown")
          .field("rate",
                 s.rate_hz == xsens::kRateMax ? std::string("max") : std::to_string(s.rate_hz))
          .end_object();
    }
    j.end_array();
    out_.emit(j);
  }

  void on_device_id(std::uint64_t id) override {
    char buf[24];
    std::snprintf(buf, sizeof(buf), "%08llX", static_cast<unsigned long long>(id));
    JsonLine j;
    if (!out_.start("DeviceID", &j)) return;
    j.field("deviceId", buf);
    out_.emit(j);
  }

  void on_error(const xsens::XsensError& e) override {
    JsonLine j;
    if (!out_.start("Error", &j)) return;
    j.field("code", unsigned{e.code}).field("name", xsens::error_code_name(e.code));
    out_.emit(j);
  }

  void on_frame(const xsens::XbusFrame& f) override {
    // Messages the parser does not decode still get a line, so nothing is silently dropped.
    if (decodes_(f.mid)) return;
    JsonLine j;
    const char* name = xsens::mid_name(f.mid);
    if (!out_.start(name != nullptr ? name : "unknown", &j)) return;
    j.field("mid", unsigned{f.mid}).field("length", static_cast<std::uint64_t>(f.payload.size()));
    out_.emit(j);
  }

 private:
  static bool decodes_(std::uint8_t mid) {
    switch (mid) {
      case xsens::mid::kMtData2:
      case xsens::mid::kOutputConfiguration:
      case xsens::mid::kDeviceId:
      case xsens::mid::kError:
      case xsens::mid::kGoToConfigAck:
      case xsens::mid::kGoToMeasurementAck:
      case xsens::mid::kWakeUp:
      case xsens::mid::kWakeUpAck:
        return true;
      default:
        return false;
    }
  }
  JsonLineWriter& out_;
};

}  // namespace

Result<DecodeReport> decode_xsens_json(const std::string& path, std::FILE* out,
                                       const DecodeOptions& options) {
  JsonLineWriter writer(out, options);
  JsonSink sink(writer);
  xsens::XsensParser parser(&sink);
  return feed_file(path, parser, writer);
}

Result<DecodeReport> decode_xsens_json(const std::string& path, std::FILE* out) {
  return decode_xsens_json(path, out, DecodeOptions{});
}

}  // namespace canyon
