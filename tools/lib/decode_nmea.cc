// `canyon decode --format nmea`: every NMEA sentence in a file as one JSON object per line.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <span>
#include <string>

#include "drivers/common/json_line.h"
#include "drivers/nmea/nmea_parser.h"
#include "tools/lib/decode.h"
#include "tools/lib/decode_common.h"

namespace canyon {
namespace {

// Field names follow the u-blox interface description's NMEA chapter (time, lat, numSV, HDOP,
// cogt, sogk ...). lat/lon are signed decimal degrees (the N/S, E/W letters folded in), times
// "hh:mm:ss.sss" UTC, dates "yyyy-mm-dd"; an empty NMEA field is left out of the object.
class JsonSink : public NmeaSink {
 public:
  explicit JsonSink(JsonLineWriter& out) : out_(out) {}

  void on_sentence(const NmeaSentence& s) override {
    const bool proprietary = !s.address.empty() && s.address[0] == 'P';
    if (proprietary || s.address.size() != 5 || !known(s.address.substr(2))) {
      JsonLine j;
      if (!out_.start("unknown", &j)) return;
      j.field("address", s.address).field("sentence", s.body);
      out_.emit(j);
    }
  }

  void on_gga(const NmeaGga& m) override {
    JsonLine j;
    if (!start("GGA", m.header, &j)) return;
    time(j, "time", m.utc_ns_of_day);
    opt(j, "lat", m.lat_deg);
    opt(j, "lon", m.lon_deg);
    opt(j, "quality", m.quality);
    opt(j, "numSV", m.num_sv);
    opt(j, "HDOP", m.hdop);
    opt(j, "alt", m.alt_msl_m);
    opt(j, "sep", m.geoid_sep_m);
    opt(j, "diffAge", m.diff_age_s);
    opt(j, "diffStation", m.diff_station);
    out_.emit(j);
  }
  void on_rmc(const NmeaRmc& m) override {
    JsonLine j;
    if (!start("RMC", m.header, &j)) return;
    time(j, "time", m.utc_ns_of_day);
    chr(j, "status", m.status);
    opt(j, "lat", m.lat_deg);
    opt(j, "lon", m.lon_deg);
    opt(j, "spd", m.speed_knots);
    opt(j, "cog", m.course_deg);
    date(j, m.date);
    opt(j, "mv", m.mag_var_deg);
    chr(j, "posMode", m.pos_mode);
    chr(j, "navStatus", m.nav_status);
    out_.emit(j);
  }
  void on_gsa(const NmeaGsa& m) override {
    JsonLine j;
    if (!start("GSA", m.header, &j)) return;
    chr(j, "opMode", m.op_mode);
    opt(j, "navMode", m.nav_mode);
    j.begin_array("svid");
    for (int i = 0; i < m.num_svid; ++i) j.value(static_cast<std::int64_t>(m.svid[i]));
    j.end_array();
    opt(j, "PDOP", m.pdop);
    opt(j, "HDOP", m.hdop);
    opt(j, "VDOP", m.vdop);
    opt(j, "systemId", m.system_id);
    out_.emit(j);
  }
  void on_gsv(const NmeaGsv& m) override {
    JsonLine j;
    if (!start("GSV", m.header, &j)) return;
    j.field("numMsg", m.num_msg).field("msgNum", m.msg_num).field("numSV", m.num_sv);
    j.begin_array("sats");
    for (int i = 0; i < m.num_sats; ++i) {
      const NmeaGsvSat& s = m.sats[i];
      j.begin_object();
      opt(j, "svid", s.svid);
      opt(j, "elv", s.elev_deg);
      opt(j, "az", s.azim_deg);
      opt(j, "cno", s.cno_dbhz);
      j.end_object();
    }
    j.end_array();
    opt(j, "signalId", m.signal_id);
    out_.emit(j);
  }
  void on_gst(const NmeaGst& m) override {
    JsonLine j;
    if (!start("GST", m.header, &j)) return;
    time(j, "time", m.utc_ns_of_day);
    opt(j, "rangeRms", m.range_rms_m);
    opt(j, "stdMajor", m.std_major_m);
    opt(j, "stdMinor", m.std_minor_m);
    opt(j, "orient", m.orient_deg);
    opt(j, "stdLat", m.std_lat_m);
    opt(j, "stdLong", m.std_lon_m);
    opt(j, "stdAlt", m.std_alt_m);
    out_.emit(j);
  }
  void on_zda(const NmeaZda& m) override {
    JsonLine j;
    if (!start("ZDA", m.header, &j)) return;
    time(j, "time", m.utc_ns_of_day);
    if (m.date) {
      j.field("day", m.date->day).field("month", m.date->month).field("year", m.date->year);
    }
    opt(j, "ltzh", m.local_zone_hours);
    opt(j, "ltzn", m.local_zone_minutes);
    out_.emit(j);
  }
  void on_vtg(const NmeaVtg& m) override {
    JsonLine j;
    if (!start("VTG", m.header, &j)) return;
    opt(j, "cogt", m.course_true_deg);
    opt(j, "cogm", m.course_mag_deg);
    opt(j, "sogn", m.speed_knots);
    opt(j, "sogk", m.speed_kmh);
    chr(j, "posMode", m.pos_mode);
    out_.emit(j);
  }
  void on_gll(const NmeaGll& m) override {
    JsonLine j;
    if (!start("GLL", m.header, &j)) return;
    opt(j, "lat", m.lat_deg);
    opt(j, "lon", m.lon_deg);
    time(j, "time", m.utc_ns_of_day);
    chr(j, "status", m.status);
    chr(j, "posMode", m.pos_mode);
    out_.emit(j);
  }
  void on_txt(const NmeaTxt& m) override {
    JsonLine j;
    if (!start("TXT", m.header, &j)) return;
    j.field("numMsg", m.num_msg).field("msgNum", m.msg_num).field("msgType", m.msg_type);
    j.field("text", m.text);
    out_.emit(j);
  }

 private:
  static bool known(std::string_view type) {
    for (const char* t : {"GGA", "RMC", "GSA", "GSV", "GST", "ZDA", "VTG", "GLL", "TXT"}) {
      if (type == t) return true;
    }
    return false;
  }
  bool start(const char* type, const NmeaHeader& h, JsonLine* j) {
    if (!out_.start(type, j)) return false;
    j->field("talker", std::string_view(h.talker_id.data(), 2));
    return true;
  }
  static void opt(JsonLine& j, const char* key, const std::optional<double>& v) {
    if (v) j.field(key, *v);
  }
  static void opt(JsonLine& j, const char* key, const std::optional<int>& v) {
    if (v) j.field(key, *v);
  }
  static void chr(JsonLine& j, const char* key, char c) {
    if (c != 0) j.field(key, std::string_view(&c, 1));
  }
  static void time(JsonLine& j, const char* key, const std::optional<std::int64_t>& ns) {
    if (!ns) return;
    const std::int64_t s = *ns / 1000000000;
    const std::int64_t frac_ns = *ns % 1000000000;
    char buf[40];
    int len = std::snprintf(buf, sizeof(buf), "%02d:%02d:%02d", static_cast<int>(s / 3600),
                            static_cast<int>(s / 60 % 60), static_cast<int>(s % 60));
    if (frac_ns != 0) {
      char frac[16];
      std::snprintf(frac, sizeof(frac), ".%09lld", static_cast<long long>(frac_ns));
      int n = 10;
      while (frac[n - 1] == '0') --n;  // shortest exact fraction
      std::snprintf(buf + len, sizeof(buf) - static_cast<std::size_t>(len), "%.*s", n, frac);
    }
    j.field(key, buf);
  }
  static void date(JsonLine& j, const std::optional<NmeaDate>& d) {
    if (!d) return;
    char buf[16];
    std::snprintf(buf, sizeof(buf), "%04d-%02d-%02d", d->year, d->month, d->day);
    j.field("date", buf);
  }
  JsonLineWriter& out_;
};

}  // namespace

Result<DecodeReport> decode_nmea_json(const std::string& path, std::FILE* out,
                                      const DecodeOptions& options) {
  JsonLineWriter writer(out, options);
  JsonSink sink(writer);
  NmeaParser parser(&sink);
  return feed_file(path, parser, writer);
}

Result<DecodeReport> decode_nmea_json(const std::string& path, std::FILE* out) {
  return decode_nmea_json(path, out, DecodeOptions{});
}

}  // namespace canyon
