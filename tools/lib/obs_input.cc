// Observation input: RINEX obs, UBX (RAWX + SFRBX) or RTCM3 (MSM + ephemerides), chosen by content.
#include "tools/lib/obs_input.h"

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <set>
#include <span>
#include <tuple>
#include <utility>

#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "drivers/rtcm3/rtcm3_parser.h"
#include "tools/lib/decode.h"

namespace canyon {
namespace {

std::string counted(const std::string& name, const char* what, std::uint64_t n) {
  char buf[96];
  std::snprintf(buf, sizeof(buf), ": %" PRIu64 " %s", n, what);
  return name + buf;
}

// Damaged input is counted by the parsers, not fatal; the user still wants to know.
void add_stream_warnings(const std::string& name, const ParserStats& s,
                         std::vector<std::string>* warnings) {
  if (s.bad_checksum > 0)
    warnings->push_back(counted(name, "frames with a bad checksum", s.bad_checksum));
  if (s.short_payload > 0) warnings->push_back(counted(name, "short payloads", s.short_payload));
  if (s.skipped_bytes > 0) {
    warnings->push_back(counted(name, "bytes outside frames skipped", s.skipped_bytes));
  }
}

Result<ObsInput> load_rinex(std::string_view text, const std::string& name) {
  Result<RinexObsFile> file = parse_rinex_obs(text, name);
  if (!file.ok()) return file.error();
  ObsInput in;
  in.format = ObsInputFormat::kRinex;
  in.epochs = std::move(file->epochs);
  in.approx_pos_m = file->header.approx_pos_m;
  in.warnings = std::move(file->warnings);
  // The damage the reader counted by kind (those epochs were dropped).
  const std::string damage = file->damage.summary();
  if (!damage.empty()) in.warnings.push_back(name + ": " + damage);
  return in;
}

Result<ObsInput> load_ubx(std::string_view bytes, const std::string& name,
                          const ObsInputOptions& options) {
  Result<UbxFileData> d =
      decode_ubx_bytes(std::as_bytes(std::span(bytes.data(), bytes.size())), name, options.ubx);
  if (!d.ok()) return d.error();
  ObsInput in;
  in.format = ObsInputFormat::kUbx;
  in.epochs = std::move(d->epochs);
  in.nav = std::move(d->nav);
  in.nav_arrivals = std::move(d->nav_arrivals);
  add_stream_warnings(name, d->stats, &in.warnings);
  if (!d->nav_decoded) in.warnings.push_back(name + ": this build decodes no RXM-SFRBX");
  if (d->conversion.out_of_order > 0) {
    in.warnings.push_back(counted(name, "RXM-RAWX epochs not after the previous one dropped",
                                  d->conversion.out_of_order));
  }
  return in;
}

// Collects what an RTCM3 stream carries for positioning; each ephemeris once (casters repeat
// them every few seconds).
class Rtcm3Collector : public rtcm3::Sink {
 public:
  explicit Rtcm3Collector(ObsInput* in) : in_(in) {}

  void on_epoch(const ObsEpoch& epoch) override { in_->epochs.push_back(epoch); }
  void on_kepler(const rtcm3::KeplerMessage& m) override {
    if (!m.time_resolved) return;
    if (kepler_seen_.emplace(m.eph.sat.index(), m.eph.toe.ns, m.eph.iode, m.eph.toc.ns).second) {
      in_->nav.kepler.push_back(m.eph);
    }
  }
  void on_glonass(const rtcm3::GlonassMessage& m) override {
    if (!m.time_resolved) return;
    if (glonass_seen_.emplace(m.eph.sat.index(), m.eph.toe.ns).second) {
      in_->nav.glonass.push_back(m.eph);
    }
  }
  void on_station(const rtcm3::StationArp& a) override {
    in_->approx_pos_m = Eigen::Vector3d(a.ecef_m[0], a.ecef_m[1], a.ecef_m[2]);
  }

 private:
  ObsInput* in_;
  std::set<std::tuple<int, std::int64_t, double, std::int64_t>> kepler_seen_;
  std::set<std::pair<int, std::int64_t>> glonass_seen_;
};

Result<ObsInput> load_rtcm3(std::string_view bytes, const std::string& name,
                            const ObsInputOptions& options) {
  const std::span<const std::byte> data = std::as_bytes(std::span(bytes.data(), bytes.size()));
  auto pass = [&](std::optional<GnssTime> approx, ObsInput* in, rtcm3::ObsBuilderStats* obs,
                  rtcm3::TimeReference* ref, ParserStats* stats) {
    *in = ObsInput{};
    in->format = ObsInputFormat::kRtcm3;
    Rtcm3Collector sink(in);
    rtcm3::Parser parser(&sink);
    if (approx) parser.set_approx_time(*approx);
    parser.feed(data);
    parser.finish();
    *obs = parser.obs_stats();
    *ref = parser.time_reference();
    *stats = parser.stats();
  };
  ObsInput in;
  rtcm3::ObsBuilderStats obs;
  rtcm3::TimeReference ref;
  ParserStats stats;
  pass(options.approx_time, &in, &obs, &ref, &stats);
  if (obs.unresolved_time > 0 && !options.approx_time && ref.known) {
    // The week became known only part-way (first GAL/BDS ephemeris): place the early MSMs too.
    pass(ref.t, &in, &obs, &ref, &stats);
  }
  add_stream_warnings(name, stats, &in.warnings);
  if (obs.unresolved_time > 0) {
    in.warnings.push_back(counted(name,
                                  "MSMs dropped: no week number known for them (give an "
                                  "approximate time)",
                                  obs.unresolved_time));
  }
  if (obs.no_glonass_channel > 0) {
    in.warnings.push_back(counted(name,
                                  "GLONASS cells without a frequency channel (no 1020 / "
                                  "MSM5/7 info): phase and Doppler left out",
                                  obs.no_glonass_channel));
  }
  return in;
}

}  // namespace

const char* to_string(ObsInputFormat format) {
  switch (format) {
    case ObsInputFormat::kRinex:
      return "rinex";
    case ObsInputFormat::kUbx:
      return "ubx";
    case ObsInputFormat::kRtcm3:
      return "rtcm3";
  }
  return "?";
}

Result<ObsInput> load_obs_input_bytes(std::string_view bytes, const std::string& name,
                                      const ObsInputOptions& options) {
  const std::size_t head = std::min<std::size_t>(bytes.size(), std::size_t{1} << 20);
  const StreamFormat format = detect_stream_format(std::as_bytes(std::span(bytes.data(), head)));
  Result<ObsInput> in = Error{name + ": not a RINEX observation file, UBX log or RTCM3 stream (" +
                              to_string(format) + ")"};
  switch (format) {
    case StreamFormat::kRinexObs:
      in = load_rinex(bytes, name);
      break;
    case StreamFormat::kUbx:
      in = load_ubx(bytes, name, options);
      break;
    case StreamFormat::kRtcm3:
      in = load_rtcm3(bytes, name, options);
      break;
    case StreamFormat::kRinexNav:
      return Error{name + ": a RINEX navigation file, not observations"};
    default:
      return in;
  }
  if (in.ok() && in->epochs.empty()) {
    return Error{name + ": no observation epoch in this " + to_string(in->format) + " input"};
  }
  return in;
}

Result<std::size_t> rinex_prefix_before_damage(std::string_view text, const std::string& name) {
  Result<RinexObsReader> reader = RinexObsReader::open(text, name);
  if (!reader.ok()) return reader.error();
  std::size_t last = reader->bytes_read();
  ObsEpoch scratch;
  for (;;) {
    const std::size_t at = reader->bytes_read();
    const std::uint64_t cut_before = reader->damage().count(RinexObsDamage::kTruncatedEpoch);
    const Result<bool> more = reader->next(&scratch);
    if (!more.ok()) return at;
    if (!*more) {
      // The reader itself dropped an epoch cut by the end of the text: the one before it is
      // whole. Otherwise the last epoch it returned may still miss records: drop it too.
      return reader->damage().count(RinexObsDamage::kTruncatedEpoch) > cut_before ? at : last;
    }
    last = at;
  }
}

Result<ObsInput> load_obs_input(const std::string& path, const ObsInputOptions& options) {
  Result<FileBytes> file = read_file_recovering(path);
  if (!file.ok()) return file.error();
  std::string_view bytes = file->bytes;
  if (file->damage) {
    const std::size_t head = std::min<std::size_t>(bytes.size(), std::size_t{1} << 20);
    if (detect_stream_format(std::as_bytes(std::span(bytes.data(), head))) ==
        StreamFormat::kRinexObs) {
      Result<std::size_t> keep = rinex_prefix_before_damage(bytes, path);
      if (!keep.ok()) {
        return Error{keep.error().message + " (" + describe(path, *file->damage) + ")"};
      }
      bytes = bytes.substr(0, *keep);
    }
  }
  Result<ObsInput> in = load_obs_input_bytes(bytes, path, options);
  if (!in.ok()) {
    if (file->damage) return Error{in.error().message + " (" + describe(path, *file->damage) + ")"};
    return in;
  }
  in->input_damage = file->damage;
  return in;
}

}  // namespace canyon
