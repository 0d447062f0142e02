// `canyon decode --format ubx`: every UBX message (and pass-through NMEA/RTCM3) as one JSON line.
#include <cstdio>
#include <span>
#include <string>

#include "drivers/common/json_line.h"
#include "drivers/ubx/ubx_parser.h"
#include "tools/lib/decode.h"
#include "tools/lib/decode_common.h"

namespace canyon {
namespace {

// Field names are the UBX protocol names (u-blox interface description), values scaled to the
// units the manual gives for them (degrees, metres, m/s, Hz, cycles).
class JsonUbxSink : public UbxSink {
 public:
  explicit JsonUbxSink(JsonLineWriter& out) : out_(out) {}

  void on_rawx(const UbxRxmRawx& m) override {
    JsonLine j;
    if (!out_.start("RXM-RAWX", &j)) return;
    j.field("rcvTow", m.rcv_tow_s)
        .field("week", m.week)
        .field("leapS", m.leap_s)
        .field("numMeas", m.num_meas)
        .field("recStat", m.rec_stat)
        .field("leapSec", m.leap_sec_valid())
        .field("clkReset", m.clk_reset())
        .field("version", m.version)
        .begin_array("meas");
    for (int i = 0; i < m.num_meas; ++i) {
      const UbxRawxMeas& s = m.meas[static_cast<std::size_t>(i)];
      j.begin_object()
          .field("gnssId", s.gnss_id)
          .field("svId", s.sv_id)
          .field("sigId", s.sig_id)
          .field("freqId", s.freq_id)
          .field("prMes", s.pr_mes_m)
          .field("cpMes", s.cp_mes_cycles)
          .field("doMes", static_cast<double>(s.do_mes_hz))
          .field("locktime", s.locktime_ms)
          .field("cno", s.cno_dbhz)
          .field("prStdev", s.pr_stdev_m())
          .field("cpStdev", s.cp_stdev_cycles())
          .field("doStdev", s.do_stdev_hz())
          .field("trkStat", s.trk_stat)
          .field("prValid", s.pr_valid())
          .field("cpValid", s.cp_valid())
          .field("halfCyc", s.half_cyc())
          .field("subHalfCyc", s.sub_half_cyc())
          .end_object();
    }
    j.end_array();
    out_.emit(j);
  }
  void on_sfrbx(const UbxSfrbx& m) override {
    JsonLine j;
    if (!out_.start("RXM-SFRBX", &j)) return;
    j.field("gnssId", m.gnss_id)
        .field("svId", m.sv_id)
        .field("sigId", m.sig_id)
        .field("freqId", m.freq_id)
        .field("numWords", m.num_words)
        .field("chn", m.chn)
        .field("version", m.version)
        .begin_array("dwrd");
    for (int i = 0; i < m.num_words; ++i) j.value(static_cast<std::int64_t>(m.dwrd[i]));
    j.end_array();
    out_.emit(j);
  }
  void on_nav_pvt(const UbxNavPvt& m) override {
    JsonLine j;
    if (!out_.start("NAV-PVT", &j)) return;
    j.field("iTOW", m.i_tow_ms)
        .field("year", m.year)
        .field("month", m.month)
        .field("day", m.day)
        .field("hour", m.hour)
        .field("min", m.min)
        .field("sec", m.sec)
        .field("valid", m.valid)
        .field("tAcc", m.t_acc_ns)
        .field("nano", m.nano_ns)
        .field("fixType", m.fix_type)
        .field("flags", m.flags)
        .field("flags2", m.flags2)
        .field("numSV", m.num_sv)
        .field("lon", m.lon_deg)
        .field("lat", m.lat_deg)
        .field("height", m.height_m)
        .field("hMSL", m.h_msl_m)
        .field("hAcc", m.h_acc_m)
        .field("vAcc", m.v_acc_m)
        .field("velN", m.vel_n_m_s)
        .field("velE", m.vel_e_m_s)
        .field("velD", m.vel_d_m_s)
        .field("gSpeed", m.g_speed_m_s)
        .field("headMot", m.head_mot_deg)
        .field("sAcc", m.s_acc_m_s)
        .field("headAcc", m.head_acc_deg)
        .field("pDOP", m.p_dop)
        .field("flags3", m.flags3)
        .field("headVeh", m.head_veh_deg)
        .field("magDec", m.mag_dec_deg)
        .field("magAcc", m.mag_acc_deg);
    out_.emit(j);
  }
  void on_nav_sat(const UbxNavSat& m) override {
    JsonLine j;
    if (!out_.start("NAV-SAT", &j)) return;
    j.field("iTOW", m.i_tow_ms)
        .field("version", m.version)
        .field("numSvs", m.num_svs)
        .begin_array("svs");
    for (int i = 0; i < m.num_svs; ++i) {
      const UbxNavSatSv& s = m.svs[static_cast<std::size_t>(i)];
      j.begin_object()
          .field("gnssId", s.gnss_id)
          .field("svId", s.sv_id)
          .field("cno", s.cno_dbhz)
          .field("elev", s.elev_deg)
          .field("azim", s.azim_deg)
          .field("prRes", s.pr_res_m)
          .field("flags", s.flags)
          .field("qualityInd", s.quality_ind())
          .field("svUsed", s.sv_used())
          .field("health", s.health())
          .end_object();
    }
    j.end_array();
    out_.emit(j);
  }
  void on_nav_status(const UbxNavStatus& m) override {
    JsonLine j;
    if (!out_.start("NAV-STATUS", &j)) return;
    j.field("iTOW", m.i_tow_ms)
        .field("gpsFix", m.gps_fix)
        .field("flags", m.flags)
        .field("gpsFixOk", m.gps_fix_ok())
        .field("wknSet", m.wkn_set())
        .field("towSet", m.tow_set())
        .field("fixStat", m.fix_stat)
        .field("flags2", m.flags2)
        .field("ttff", m.ttff_ms)
        .field("msss", m.msss_ms);
    out_.emit(j);
  }
  void on_mon_hw(const UbxMonHw& m) override {
    JsonLine j;
    if (!out_.start("MON-HW", &j)) return;
    j.field("noisePerMS", m.noise_per_ms)
        .field("agcCnt", m.agc_cnt)
        .field("aStatus", m.a_status)
        .field("aPower", m.a_power)
        .field("flags", m.flags)
        .field("jammingState", m.jamming_state())
        .field("jamInd", m.jam_ind)
        .field("usedMask", m.used_mask);
    out_.emit(j);
  }
  void on_tim_tp(const UbxTimTp& m) override {
    JsonLine j;
    if (!out_.start("TIM-TP", &j)) return;
    j.field("towMS", m.tow_ms)
        .field("towSubMS", m.tow_sub_ms)
        .field("qErr", m.q_err_ps)
        .field("week", m.week)
        .field("flags", m.flags)
        .field("refInfo", m.ref_info);
    out_.emit(j);
  }
  void on_ack(const UbxAck& m) override {
    JsonLine j;
    if (!out_.start(m.ack ? "ACK-ACK" : "ACK-NAK", &j)) return;
    j.field("clsID", m.cls_id).field("msgID", m.msg_id);
    out_.emit(j);
  }
  void on_cfg_valget(const UbxCfgValget& m) override {
    JsonLine j;
    if (!out_.start("CFG-VALGET", &j)) return;
    j.field("version", m.version).field("layer", m.layer).field("position", m.position);
    items(&j, m.items.data(), m.n_items, m.version != 0);
    out_.emit(j);
  }
  void on_cfg_valset(const UbxCfgValset& m) override {
    JsonLine j;
    if (!out_.start("CFG-VALSET", &j)) return;
    j.field("version", m.version).field("layers", m.layers);
    items(&j, m.items.data(), m.n_items, true);
    out_.emit(j);
  }
  void on_other_ubx(std::uint8_t cls, std::uint8_t id, std::span<const std::byte> p) override {
    JsonLine j;
    const char* name = ubx_message_name(cls, id);
    if (!out_.start(name != nullptr ? name : "UBX", &j)) return;
    j.field("class", cls).field("id", id).field("len", static_cast<std::uint64_t>(p.size()));
    out_.emit(j);
  }
  void on_nmea(std::string_view sentence) override {
    JsonLine j;
    if (!out_.start("NMEA", &j)) return;
    j.field("sentence", sentence);
    out_.emit(j);
  }
  void on_rtcm3(std::span<const std::byte> f) override {
    JsonLine j;
    if (!out_.start("RTCM3", &j)) return;
    // Message number: the first 12 bits after the 3-byte header (a frame has >= 6 bytes).
    const int msg =
        f.size() >= 8 ? (static_cast<int>(f[3]) << 4) | (static_cast<int>(f[4]) >> 4) : 0;
    j.field("msg", msg).field("len", static_cast<std::uint64_t>(f.size() - 6));
    out_.emit(j);
  }

 private:
  static void items(JsonLine* j, const UbxCfgItem* it, int n, bool with_values) {
    j->begin_array("cfgData");
    for (int i = 0; i < n; ++i) {
      char key[16];
      std::snprintf(key, sizeof(key), "0x%08X", it[i].key);
      j->begin_object().field("key", key);
      if (with_values) j->field("value", static_cast<std::uint64_t>(it[i].value));
      j->end_object();
    }
    j->end_array();
  }
  JsonLineWriter& out_;
};

}  // namespace

Result<DecodeReport> decode_ubx_json(const std::string& path, std::FILE* out,
                                     const DecodeOptions& options) {
  JsonLineWriter writer(out, options);
  JsonUbxSink sink(writer);
  UbxParser parser(&sink);
  return feed_file(path, parser, writer);
}

Result<DecodeReport> decode_ubx_json(const std::string& path, std::FILE* out) {
  return decode_ubx_json(path, out, DecodeOptions{});
}

}  // namespace canyon
