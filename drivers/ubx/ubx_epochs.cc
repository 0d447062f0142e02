// RXM-RAWX -> ObsEpoch following RTKLIB 2.4.3 b34 ublox.c/convrnx.c, and whole-file decoding.
#include "drivers/ubx/ubx_epochs.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <utility>

#include "drivers/io/file_reader.h"

#if __has_include("drivers/ubx/sfrbx.h")
#include "drivers/ubx/sfrbx.h"
#define CANYON_UBX_HAVE_SFRBX 1
#else
#define CANYON_UBX_HAVE_SFRBX 0
#endif

namespace canyon {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// RTKLIB's MAXOBS: it stops reading a RAWX once this many satellites are in the epoch.
constexpr std::size_t kRtklibMaxSats = 96;

constexpr std::array<char, 3> code(const char* s) { return {s[0], s[1], '\0'}; }

}  // namespace

std::optional<SatId> ubx_sat_id(std::uint8_t gnss_id, std::uint8_t sv_id) {
  auto in = [sv_id](int lo, int hi) { return sv_id >= lo && sv_id <= hi; };
  switch (gnss_id) {
    case 0:
      if (in(1, 32)) return SatId{Constellation::kGps, sv_id};
      break;
    case 1:
      if (in(120, 158)) return SatId{Constellation::kSbas, static_cast<std::uint8_t>(sv_id - 100)};
      break;
    case 2:
      if (in(1, 36)) return SatId{Constellation::kGalileo, sv_id};
      break;
    case 3:
      if (in(1, 63)) return SatId{Constellation::kBeidou, sv_id};
      break;
    case 5:
      if (in(1, 10)) return SatId{Constellation::kQzss, sv_id};
      break;
    case 6:
      if (in(1, 27)) return SatId{Constellation::kGlonass, sv_id};
      break;
    case 7:
      if (in(1, 14)) return SatId{Constellation::kIrnss, sv_id};
      break;
    default:
      break;
  }
  return std::nullopt;
}

std::optional<std::array<char, 3>> ubx_signal_code(std::uint8_t gnss_id, std::uint8_t sig_id,
                                                   bool combine) {
  switch (gnss_id) {
    case 0:  // GPS
      switch (sig_id) {
        case 0:
          return code("1C");
        case 3:
          return combine ? code("2X") : code("2L");
        case 4:
          return combine ? code("2X") : code("2S");
        case 6:
          return combine ? code("5X") : code("5I");
        case 7:
          return combine ? code("5X") : code("5Q");
        default:
          break;
      }
      break;
    case 1:  // SBAS
      if (sig_id == 0) return code("1C");
      break;
    case 2:  // Galileo
      switch (sig_id) {
        case 0:
          return combine ? code("1X") : code("1C");
        case 1:
          return combine ? code("1X") : code("1B");
        case 3:
          return combine ? code("5X") : code("5I");
        case 4:
          return combine ? code("5X") : code("5Q");
        case 5:
          return combine ? code("7X") : code("7I");
        case 6:
          return combine ? code("7X") : code("7Q");
        case 8:
          return combine ? code("6X") : code("6B");
        case 9:
          return combine ? code("6X") : code("6C");
        default:
          break;
      }
      break;
    case 3:  // BeiDou (B1I is "2I" since RINEX 3.04)
      switch (sig_id) {
        case 0:
        case 1:
          return code("2I");
        case 2:
        case 3:
          return code("7I");
        case 4:   // B3I D1 (X20)
        case 10:  // B3I D2
          return code("6I");
        case 5:
          return combine ? code("1X") : code("1P");
        case 6:
          return combine ? code("1X") : code("1D");
        case 7:
          return combine ? code("5X") : code("5P");
        case 8:
          return combine ? code("5X") : code("5D");
        default:
          break;
      }
      break;
    case 5:  // QZSS
      switch (sig_id) {
        case 0:
          return code("1C");
        case 1:
          return code("1Z");
        case 4:
          return combine ? code("2X") : code("2S");
        case 5:
          return combine ? code("2X") : code("2L");
        case 8:
          return combine ? code("5X") : code("5I");
        case 9:
          return combine ? code("5X") : code("5Q");
        default:
          break;
      }
      break;
    case 6:  // GLONASS
      if (sig_id == 0) return code("1C");
      if (sig_id == 2) return code("2C");
      break;
    case 7:  // NavIC
      if (sig_id == 0) return code("5A");
      break;
    default:
      break;
  }
  return std::nullopt;
}

RawxEpochConverter::RawxEpochConverter(RawxConvertOptions options)
    : options_(options), sats_(kMaxSatIndex) {
  glonass_fcn_.fill(-128);
}

RawxEpochConverter::SignalState* RawxEpochConverter::state_for(const SatId& sat,
                                                               const std::array<char, 3>& c) {
  const int idx = sat.index();
  if (idx < 0 || idx >= kMaxSatIndex) return nullptr;
  SatState& s = sats_[static_cast<std::size_t>(idx)];
  for (int i = 0; i < s.n; ++i) {
    if (s.signals[i].code == c) return &s.signals[i];
  }
  if (s.n == static_cast<int>(s.signals.size())) return nullptr;
  SignalState& st = s.signals[s.n++];
  st = SignalState{};
  st.code = c;
  return &st;
}

void RawxEpochConverter::restart_output() {
  have_last_ = false;
  for (SatState& s : sats_) {
    for (int i = 0; i < s.n; ++i) s.signals[i].slip_pending = false;
  }
}

bool RawxEpochConverter::convert(const UbxRxmRawx& rawx, ObsEpoch* epoch) {
  ++counters_.rawx;
  // Without a week the receiver has no time yet; RTKLIB skips such messages too.
  if (rawx.week == 0) {
    ++counters_.week_zero;
    return false;
  }
  epoch->t = GnssTime::from_week_tow(rawx.week, rawx.rcv_tow_s);
  epoch->flag = 0;
  epoch->sats.clear();
  const int max_cp_stdev = (options_.max_cp_stdev_f9 >= 0 && f9_seen_) ? options_.max_cp_stdev_f9
                                                                       : options_.max_cp_stdev;

  for (int i = 0; i < rawx.num_meas && epoch->sats.size() < kRtklibMaxSats; ++i) {
    const UbxRawxMeas& m = rawx.meas[static_cast<std::size_t>(i)];
    const double pr = m.pr_valid() ? m.pr_mes_m : 0.0;
    double cp = m.cp_mes_cycles;
    // cpMes = -0.5 is what the receiver reports for a phase it has no lock on.
    if (!m.cp_valid() || cp == -0.5 || m.cp_stdev > max_cp_stdev) cp = 0.0;
    if (m.sig_id > 1) f9_seen_ = true;

    const std::optional<SatId> sat = ubx_sat_id(m.gnss_id, m.sv_id);
    if (!sat) {
      ++counters_.unknown_satellite;
      continue;
    }
    if (sat->sys == Constellation::kGlonass && glonass_fcn_[sat->prn - 1] == -128) {
      glonass_fcn_[sat->prn - 1] = static_cast<std::int8_t>(static_cast<int>(m.freq_id) - 7);
    }
    std::optional<std::array<char, 3>> c;
    if (rawx.version >= 1) {
      c = ubx_signal_code(m.gnss_id, m.sig_id, options_.combine_codes);
    } else {
      // Version 0 (M8) carries no signal id: one L1 signal per system.
      c = sat->sys == Constellation::kBeidou    ? code("2I")
          : sat->sys == Constellation::kGalileo ? code("1X")
                                                : code("1C");
    }
    if (!c) {
      ++counters_.unknown_signal;
      continue;
    }
    // BeiDou GEO (C01-C05, C59-C63) phase is offset by half a cycle on u-blox receivers.
    if (sat->sys == Constellation::kBeidou && (sat->prn <= 5 || sat->prn >= 59) && cp != 0.0) {
      cp += 0.5;
    }
    SignalState* st = state_for(*sat, *c);
    if (st == nullptr) {
      ++counters_.signals_dropped;
      continue;
    }
    const bool half_valid = m.half_cyc();
    const bool half_sub = m.sub_half_cyc();
    const double lock_s = m.locktime_ms * 1e-3;
    const bool slip = m.locktime_ms == 0 || lock_s < st->lock_s || half_sub != st->half_sub;
    st->lock_s = lock_s;
    st->half_sub = half_sub;
    const std::uint8_t lli = static_cast<std::uint8_t>((slip ? 1 : 0) | (half_valid ? 0 : 2));

    SatObs* so = nullptr;
    for (SatObs& s : epoch->sats) {
      if (s.sat == *sat) {
        so = &s;
        break;
      }
    }
    if (so == nullptr) {
      epoch->sats.emplace_back();
      so = &epoch->sats.back();
      so->sat = *sat;
    }
    SignalObs* sig = nullptr;
    for (int k = 0; k < so->n_signals; ++k) {
      if (so->signals[k].code == *c) sig = &so->signals[k];
    }
    if (sig == nullptr) {
      if (so->n_signals == kMaxSignalsPerSat) {
        ++counters_.signals_dropped;
        continue;
      }
      sig = &so->signals[so->n_signals++];
    }
    sig->code = *c;
    sig->band = static_cast<std::uint8_t>((*c)[0] - '0');
    sig->pseudorange_m = pr != 0.0 ? pr : kNaN;
    sig->carrier_cycles = cp != 0.0 ? cp : kNaN;
    sig->doppler_hz = m.do_mes_hz != 0.0f ? static_cast<double>(m.do_mes_hz) : kNaN;
    sig->cn0_dbhz = m.cno_dbhz;
    sig->lli = lli;
  }
  // A satellite whose every signal was dropped leaves no entry (RTKLIB adds none either).
  if (epoch->sats.empty()) {
    ++counters_.empty;
    return false;
  }
  // convbin writes an epoch only when it is later than the last one written.
  if (have_last_ && (epoch->t - last_t_) < options_.epoch_tolerance_s) {
    ++counters_.out_of_order;
    return false;
  }
  const bool first = !have_last_;
  have_last_ = true;
  last_t_ = epoch->t;
  // A slip seen while the phase was invalid is reported on the next valid phase.
  for (SatObs& s : epoch->sats) {
    for (int k = 0; k < s.n_signals; ++k) {
      SignalObs& sig = s.signals[k];
      SignalState* st = state_for(s.sat, sig.code);
      if (sig.lli & 1) st->slip_pending = true;
      const bool has_phase = !std::isnan(sig.carrier_cycles);
      if (has_phase && st->slip_pending) {
        sig.lli |= 1;
        st->slip_pending = false;
      }
      // The first epoch of a file starts every phase arc.
      if (first && has_phase) sig.lli |= 1;
    }
  }
  ++counters_.epochs;
  return true;
}

namespace {

class FileSink : public UbxSink {
 public:
  FileSink(UbxFileData* data, const RawxConvertOptions& options)
      : data_(data), converter_(options) {}

  void on_rawx(const UbxRxmRawx& msg) override {
    if (msg.week != 0) {
      approx_time_ = GnssTime::from_week_tow(msg.week, msg.rcv_tow_s);
      have_time_ = true;
    }
    if (converter_.convert(msg, &scratch_)) data_->epochs.push_back(scratch_);
  }
  void on_nav_pvt(const UbxNavPvt& msg) override {
    if (have_time_) return;
    if (const auto t = msg.utc_time_gpst()) {
      approx_time_ = *t;
      have_time_ = true;
    }
  }
  void on_sfrbx(const UbxSfrbx& msg) override {
#if CANYON_UBX_HAVE_SFRBX
    if (!have_time_ || !sfrbx_.decode(msg.payload, approx_time_)) return;
    ++data_->nav_updates;
    const NavData& nav = sfrbx_.nav();
    UbxNavArrival a;
    a.epochs = data_->epochs.size();
    switch (sfrbx_.last_update()) {
      case SfrbxUpdate::kKepler:
        a.index = nav.kepler.size() - 1;
        break;
      case SfrbxUpdate::kGlonass:
        a.kind = UbxNavArrival::Kind::kGlonass;
        a.index = nav.glonass.size() - 1;
        break;
      case SfrbxUpdate::kIonoUtc:
        a.kind = UbxNavArrival::Kind::kIono;
        a.gps_iono = nav.gps_iono;
        a.bds_iono = nav.bds_iono;
        a.qzss_iono = nav.qzss_iono;
        break;
      case SfrbxUpdate::kNone:
        return;
    }
    data_->nav_arrivals.push_back(a);
#else
    (void)msg;
#endif
  }
  void on_nmea(std::string_view /*sentence*/) override { ++nmea_; }
  void on_rtcm3(std::span<const std::byte> /*frame*/) override { ++rtcm3_; }

  void finish() {
    data_->conversion = converter_.counters();
    data_->glonass_fcn = converter_.glonass_fcn();
#if CANYON_UBX_HAVE_SFRBX
    data_->nav = sfrbx_.nav();
    data_->nav_decoded = true;
#endif
    if (nmea_ > 0) data_->message_counts["NMEA"] = nmea_;
    if (rtcm3_ > 0) data_->message_counts["RTCM3"] = rtcm3_;
  }

 private:
  UbxFileData* data_;
  RawxEpochConverter converter_;
  ObsEpoch scratch_;
  GnssTime approx_time_;
  bool have_time_ = false;
  std::uint64_t nmea_ = 0;
  std::uint64_t rtcm3_ = 0;
#if CANYON_UBX_HAVE_SFRBX
  SfrbxDecoder sfrbx_;
#endif
};

}  // namespace

Result<UbxFileData> decode_ubx_bytes(std::span<const std::byte> bytes, const std::string& name,
                                     const RawxConvertOptions& options) {
  UbxFileData data;
  FileSink sink(&data, options);
  UbxParser parser(&sink);
  parser.feed(bytes);
  parser.finish();
  sink.finish();
  data.stats = parser.stats();
  data.framing = parser.framer_counters();
  data.invalid = parser.invalid();
  parser.message_counts().for_each([&](int cls, int id, std::uint64_t n) {
    const char* msg_name =
        ubx_message_name(static_cast<std::uint8_t>(cls), static_cast<std::uint8_t>(id));
    if (msg_name != nullptr) {
      data.message_counts[msg_name] = n;
    } else {
      char buf[24];
      std::snprintf(buf, sizeof(buf), "UBX-0x%02X-0x%02X", cls, id);
      data.message_counts[buf] = n;
    }
  });
  if (data.framing.ubx_frames == 0) {
    return Error{name + ": no valid UBX frame in " + std::to_string(bytes.size()) +
                 " bytes (not a u-blox log?)"};
  }
  return data;
}

Result<UbxFileData> read_ubx_file(const std::string& path, const RawxConvertOptions& options) {
  Result<std::string> bytes = read_file(path);
  if (!bytes.ok()) return bytes.error();
  const std::string& s = bytes.value();
  return decode_ubx_bytes(
      std::span<const std::byte>(reinterpret_cast<const std::byte*>(s.data()), s.size()), path,
      options);
}

}  // namespace canyon
