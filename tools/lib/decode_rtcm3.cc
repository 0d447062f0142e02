// `canyon decode --format rtcm3`: every RTCM 3 message as one JSON line under its DF names.
#include <cstdio>
#include <span>
#include <string>

#include "core/time/gnss_time.h"
#include "drivers/common/json_line.h"
#include "drivers/rtcm3/rtcm3_parser.h"
#include "drivers/rtcm3/rtcm3_signals.h"
#include "tools/lib/decode.h"
#include "tools/lib/decode_common.h"

namespace canyon {

namespace {

std::string type_name(int message_number) { return "RTCM3-" + std::to_string(message_number); }

class JsonSink : public rtcm3::Sink {
 public:
  explicit JsonSink(JsonLineWriter& out) : out_(out) {}

  void on_msm(const rtcm3::MsmMessage& m) override {
    const rtcm3::MsmHeader& h = m.header;
    JsonLine j;
    if (!out_.start(type_name(h.message_type), &j)) return;
    j.field("system", std::string(1, constellation_letter(h.sys)));
    j.field("msm", static_cast<int>(h.msm_level));
    j.field("station_id", static_cast<int>(h.station_id));
    if (h.sys == Constellation::kGlonass) {
      j.field("day_of_week", static_cast<int>(h.glonass_day_of_week));
    }
    j.field("epoch_time_ms", static_cast<std::uint64_t>(h.epoch_time_ms));
    if (h.time_resolved) j.field("time_gpst", to_iso_string(h.time, TimeSystem::kGpst, 3));
    j.field("multiple_message", h.multiple_message);
    j.field("iods", static_cast<int>(h.iods));
    j.field("clock_steering", static_cast<int>(h.clock_steering));
    j.field("external_clock", static_cast<int>(h.external_clock));
    j.field("smoothing", h.smoothing);
    j.field("smoothing_interval", static_cast<int>(h.smoothing_interval));
    j.begin_array("satellites");
    for (int s = 0; s < m.n_sats; ++s) {
      const rtcm3::MsmSatellite& sat = m.sats[static_cast<std::size_t>(s)];
      j.begin_object();
      j.field("satellite_id", static_cast<int>(sat.id));
      if (const auto id = rtcm3::msm_satellite(h.sys, sat.id)) j.field("sat", id->to_string());
      j.field("rough_range_ms", sat.rough_range_ms);
      if (h.msm_level == 5 || h.msm_level == 7) {
        j.field("extended_info", static_cast<int>(sat.extended_info));
        j.field("rough_phase_range_rate_m_s", sat.rough_phase_range_rate_m_s);
      }
      j.end_object();
    }
    j.end_array();
    j.begin_array("signals");
    for (int c = 0; c < m.n_cells; ++c) {
      const rtcm3::MsmCell& cell = m.cells[static_cast<std::size_t>(c)];
      const rtcm3::MsmSatellite& sat = m.sats[cell.sat_slot];
      j.begin_object();
      j.field("satellite_id", static_cast<int>(sat.id));
      j.field("signal_id", static_cast<int>(cell.signal_id));
      j.field("code", rtcm3::msm_signal_code(h.sys, cell.signal_id));
      j.field("pseudorange_m", cell.pseudorange_m);
      j.field("phase_range_m", cell.phase_range_m);
      if (h.msm_level == 5 || h.msm_level == 7) {
        j.field("phase_range_rate_m_s", cell.phase_range_rate_m_s);
      }
      j.field("lock_time_indicator", static_cast<int>(cell.lock_time_indicator));
      j.field("lock_time_ms", static_cast<std::uint64_t>(cell.lock_time_ms));
      j.field("half_cycle_ambiguity", cell.half_cycle_ambiguity);
      j.field("cnr_dbhz", cell.cnr_dbhz);
      j.end_object();
    }
    j.end_array();
    out_.emit(j);
  }

  void on_station(const rtcm3::StationArp& a) override {
    JsonLine j;
    if (!out_.start(type_name(a.message_type), &j)) return;
    j.field("station_id", static_cast<int>(a.station_id));
    j.field("itrf_year", static_cast<int>(a.itrf_year));
    j.field("gps_indicator", a.gps);
    j.field("glonass_indicator", a.glonass);
    j.field("galileo_indicator", a.galileo);
    j.field("reference_station_indicator", a.reference_station);
    j.field("single_receiver_oscillator", a.single_oscillator);
    j.field("quarter_cycle_indicator", static_cast<int>(a.quarter_cycle));
    j.field("arp_ecef_x_m", a.ecef_m[0]);
    j.field("arp_ecef_y_m", a.ecef_m[1]);
    j.field("arp_ecef_z_m", a.ecef_m[2]);
    if (a.message_type == 1006) j.field("antenna_height_m", a.antenna_height_m);
    out_.emit(j);
  }

  void on_descriptor(const rtcm3::Descriptor& d) override {
    JsonLine j;
    if (!out_.start(type_name(d.message_type), &j)) return;
    j.field("station_id", static_cast<int>(d.station_id));
    j.field("antenna_descriptor", d.antenna_descriptor);
    j.field("antenna_setup_id", static_cast<int>(d.antenna_setup_id));
    if (d.message_type != 1007) j.field("antenna_serial_number", d.antenna_serial);
    if (d.message_type == 1033) {
      j.field("receiver_type_descriptor", d.receiver_type);
      j.field("receiver_firmware_version", d.firmware_version);
      j.field("receiver_serial_number", d.receiver_serial);
    }
    out_.emit(j);
  }

  void on_kepler(const rtcm3::KeplerMessage& m) override {
    const KeplerEphemeris& e = m.eph;
    JsonLine j;
    if (!out_.start(type_name(m.message_type), &j)) return;
    j.field("sat", e.sat.to_string());
    j.field("satellite_id", static_cast<int>(e.sat.prn));
    j.field("week_number", m.week_raw);
    if (m.time_resolved) {
      j.field("toe_gpst", to_iso_string(e.toe, TimeSystem::kGpst, 0));
      j.field("toc_gpst", to_iso_string(e.toc, TimeSystem::kGpst, 0));
    }
    j.field(e.sat.sys == Constellation::kGalileo ? "sisa_index" : "ura_index", m.accuracy_index);
    j.field("sv_accuracy_m", e.sv_accuracy_m);
    j.field(e.sat.sys == Constellation::kGalileo
                ? "iodnav"
                : (e.sat.sys == Constellation::kBeidou ? "aode" : "iode"),
            e.iode);
    if (e.sat.sys != Constellation::kGalileo) {
      j.field(e.sat.sys == Constellation::kBeidou ? "aodc" : "iodc", e.iodc);
    }
    j.field("toc_s", m.toc_s);
    j.field("toe_s", e.toe_s);
    j.field("af0_s", e.af0_s);
    j.field("af1_s_s", e.af1);
    j.field("af2_s_s2", e.af2_per_s);
    j.field("crs_m", e.crs_m);
    j.field("delta_n_rad_s", e.delta_n_rad_s);
    j.field("m0_rad", e.m0_rad);
    j.field("cuc_rad", e.cuc_rad);
    j.field("eccentricity", e.e);
    j.field("cus_rad", e.cus_rad);
    j.field("sqrt_a_sqrt_m", e.sqrt_a);
    j.field("cic_rad", e.cic_rad);
    j.field("omega0_rad", e.omega0_rad);
    j.field("cis_rad", e.cis_rad);
    j.field("i0_rad", e.i0_rad);
    j.field("crc_m", e.crc_m);
    j.field("omega_rad", e.omega_rad);
    j.field("omega_dot_rad_s", e.omega_dot_rad_s);
    j.field("idot_rad_s", e.idot_rad_s);
    j.field("health", e.health);
    switch (e.sat.sys) {
      case Constellation::kGalileo:
        j.field("bgd_e5a_e1_s", e.tgd_s[0]);
        if (m.message_type == 1046) j.field("bgd_e5b_e1_s", e.tgd_s[1]);
        j.field("data_sources", e.codes_on_l2);
        break;
      case Constellation::kBeidou:
        j.field("tgd1_s", e.tgd_s[0]);
        j.field("tgd2_s", e.tgd_s[1]);
        break;
      default:
        j.field("tgd_s", e.tgd_s[0]);
        j.field("code_on_l2", e.codes_on_l2);
        if (m.message_type == 1019) j.field("l2_p_data_flag", m.l2_p_data_flag);
        j.field("fit_interval_h", e.fit_interval_h);
        break;
    }
    out_.emit(j);
  }

  void on_glonass(const rtcm3::GlonassMessage& m) override {
    const GlonassEphemeris& g = m.eph;
    JsonLine j;
    if (!out_.start(type_name(1020), &j)) return;
    j.field("sat", g.sat.to_string());
    j.field("satellite_id", static_cast<int>(g.sat.prn));
    j.field("frequency_channel", g.freq_channel);
    j.field("p1", static_cast<int>(m.p1));
    j.field("tk_h", m.tk >> 7);
    j.field("tk_min", (m.tk >> 1) & 0x3F);
    j.field("tk_s", (m.tk & 1) * 30);
    j.field("tb", static_cast<int>(m.tb));
    if (m.time_resolved) j.field("toe_gpst", to_iso_string(g.toe, TimeSystem::kGpst, 0));
    j.field("bn_msb", g.health);
    j.field("x_m", g.pos_m[0]);
    j.field("y_m", g.pos_m[1]);
    j.field("z_m", g.pos_m[2]);
    j.field("vx_m_s", g.vel_m_s[0]);
    j.field("vy_m_s", g.vel_m_s[1]);
    j.field("vz_m_s", g.vel_m_s[2]);
    j.field("ax_m_s2", g.acc_m_s2[0]);
    j.field("ay_m_s2", g.acc_m_s2[1]);
    j.field("az_m_s2", g.acc_m_s2[2]);
    j.field("gamma_n", g.gamma_n);
    j.field("tau_n_s", -g.tau_n_s);  // as transmitted (the RINEX field is -TauN)
    j.field("delta_tau_n_s", m.delta_tau_n_s);
    j.field("e_n_days", g.age_days);
    out_.emit(j);
  }

  void on_glonass_biases(const rtcm3::GlonassBiases& b) override {
    JsonLine j;
    if (!out_.start(type_name(1230), &j)) return;
    j.field("station_id", static_cast<int>(b.station_id));
    j.field("code_phase_bias_indicator", b.aligned);
    j.field("fdma_signals_mask", static_cast<int>(b.mask));
    static constexpr const char* kNames[4] = {"l1_ca_bias_m", "l1_p_bias_m", "l2_ca_bias_m",
                                              "l2_p_bias_m"};
    for (std::size_t k = 0; k < 4; ++k) {
      if (b.mask & (8u >> k)) j.field(kNames[k], b.bias_m[k]);
    }
    out_.emit(j);
  }

  void on_other(int message_number, std::span<const std::uint8_t> payload) override {
    JsonLine j;
    if (!out_.start(type_name(message_number), &j)) return;
    j.field("decoded", false);
    j.field("length", static_cast<std::uint64_t>(payload.size()));
    out_.emit(j);
  }

 private:
  JsonLineWriter& out_;
};

}  // namespace

Result<DecodeReport> decode_rtcm3_json(const std::string& path, std::FILE* out,
                                       const DecodeOptions& options) {
  JsonLineWriter writer(out, options);
  JsonSink sink(writer);
  rtcm3::Parser parser(&sink);
  return feed_file(path, parser, writer);
}

Result<DecodeReport> decode_rtcm3_json(const std::string& path, std::FILE* out) {
  return decode_rtcm3_json(path, out, DecodeOptions{});
}

}  // namespace canyon
