// `canyon decode --format velodyne`: a pcap's revolutions and position packets as JSON lines.
#include <array>
#include <cstddef>
#include <cstdio>
#include <vector>

#include "drivers/common/json_line.h"
#include "drivers/io/pcap_source.h"
#include "drivers/velodyne/velodyne_parser.h"
#include "tools/lib/decode.h"
#include "tools/lib/decode_common.h"

namespace canyon {
namespace {

class JsonSink final : public VelodyneSink {
 public:
  explicit JsonSink(JsonLineWriter& out) : out_(out) {}

  void on_scan(const VelodyneScan& s) override {
    JsonLine j;
    if (!out_.start("scan", &j)) return;
    j.field("model", velodyne_model_name(s.model))
        .field("return_mode", velodyne_return_mode_name(s.return_mode))
        .field("points", static_cast<std::uint64_t>(s.cloud.points.size()))
        .field("rings", static_cast<unsigned>(s.cloud.rings))
        .field("firings", s.firings)
        .field("measurements", s.measurements)
        .field("packets", s.packets)
        .field("packets_lost", s.packets_lost)
        .field("complete", s.complete)
        .field("azimuth_start_deg", s.start_azimuth_deg)
        .field("azimuth_end_deg", s.end_azimuth_deg)
        .field("duration_s", s.duration_s)
        .field("timestamp_us", s.first_timestamp_us)
        .field("t_start_rx_ns", s.cloud.t_start_mono_ns);
    if (s.cloud.has_gnss_time) {
      j.field("t_start", to_iso_string(s.cloud.t_start, TimeSystem::kUtc, 6))
          .field("t_start_gpst_week", s.cloud.t_start.week())
          .field("t_start_gpst_tow_s", s.cloud.t_start.tow_s());
    }
    j.field("time_source", velodyne_time_source_name(s.time_source));
    if (s.time_source == VelodyneTimeSource::kSensor ||
        s.time_source == VelodyneTimeSource::kReceive) {
      j.field("clock_offset_s", static_cast<double>(s.clock_offset_ns) * 1e-9);
    }
    out_.emit(j);
  }

  // As a JSON line (filterable with --type clock_warning) and on stderr: scans are not on the
  // time the sensor's stamps say.
  void on_clock_warning(const VelodyneClockWarning& w) override {
    std::fprintf(stderr,
                 "canyon decode: warning: Velodyne clock %+.6f s off the capture time (bound "
                 "%.3f s) and no position packet seen: scans stamped by the %s clock\n",
                 static_cast<double>(w.offset_ns) * 1e-9, static_cast<double>(w.bound_ns) * 1e-9,
                 w.stamping == VelodyneTimeSource::kReceive ? "capture" : "sensor");
    JsonLine j;
    if (!out_.start("clock_warning", &j)) return;
    j.field("rx_ns", w.rx_ns)
        .field("clock_offset_s", static_cast<double>(w.offset_ns) * 1e-9)
        .field("bound_s", static_cast<double>(w.bound_ns) * 1e-9)
        .field("packets", w.packets)
        .field("stamping", velodyne_time_source_name(w.stamping));
    out_.emit(j);
  }

  void on_position(const VelodynePosition& p) override {
    JsonLine j;
    if (!out_.start("position", &j)) return;
    j.field("timestamp_us", p.timestamp_us)
        .field("pps", static_cast<unsigned>(p.pps_status))
        .field("pps_status", velodyne_pps_name(p.pps_status))
        .field("nmea", p.nmea())
        .field("nmea_checksum_ok", p.nmea_checksum_ok);
    if (p.rmc) {
      j.field("rmc_valid", p.rmc_valid)
          .field("rmc_time", to_iso_string(p.rmc_time, TimeSystem::kUtc, 3))
          .field("lat_deg", p.lat_deg)
          .field("lon_deg", p.lon_deg);
    }
    if (p.has_time) j.field("t", to_iso_string(p.t, TimeSystem::kUtc, 6));
    out_.emit(j);
  }

 private:
  JsonLineWriter& out_;
};

}  // namespace

Result<DecodeReport> decode_velodyne_json(const std::string& path, std::FILE* out,
                                          const DecodeOptions& options) {
  PcapSource source(PcapSourceOptions{path});
  if (auto r = source.open(); !r.ok()) return r.error();
  JsonLineWriter writer(out, options);
  JsonSink sink(writer);
  // Factory tables picked from the packets' product ID; replay time comes from the pcap stamps.
  VelodyneParser parser(VelodyneCalibration{}, &sink);
  parser.set_rx_clock_is_unix_utc(true);
  std::vector<std::byte> buf(65536);
  RxChunk chunk;
  while (!writer.done()) {
    const ReadStatus st = source.read(buf, 0, &chunk);
    if (st == ReadStatus::kEndOfInput) break;
    if (st == ReadStatus::kError) return Error{source.last_error()};
    if (st != ReadStatus::kData) continue;
    parser.feed(std::span<const std::byte>(buf.data(), chunk.size), chunk.rx_mono_ns);
  }
  if (!writer.done()) parser.flush();
  const VelodyneStreamStats& s = parser.stream_stats();
  JsonLine j;
  if (writer.start("summary", &j)) {
    j.field("data_packets", s.data_packets)
        .field("position_packets", s.position_packets)
        .field("scans", s.scans)
        .field("packets_lost", s.packets_lost)
        .field("azimuth_gaps", s.azimuth_gaps)
        .field("out_of_order", s.out_of_order)
        .field("model_mismatch", s.model_mismatch)
        .field("bad_nmea", s.bad_nmea)
        .field("clock_offset_exceeded", s.clock_offset_exceeded)
        .field("clock_offset_max_abs_s", static_cast<double>(s.clock_offset_max_abs_ns) * 1e-9)
        .field("receive_stamped_scans", s.receive_stamped_scans)
        .field("pcap_skipped", source.skipped())
        .field("pcap_truncated", source.truncated());
    writer.emit(j);
  }
  DecodeReport report;
  static_cast<ParserStats&>(report) = parser.stats();
  return report;
}

Result<DecodeReport> decode_velodyne_json(const std::string& path, std::FILE* out) {
  return decode_velodyne_json(path, out, DecodeOptions{});
}

}  // namespace canyon
