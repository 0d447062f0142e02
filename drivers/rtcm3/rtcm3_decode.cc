// RTCM 10403.3 message decoders (field layouts from the standard's message tables).
#include "drivers/rtcm3/rtcm3_decode.h"

#include <cmath>
#include <limits>

#include "drivers/rtcm3/rtcm3_bits.h"
#include "drivers/rtcm3/rtcm3_signals.h"

namespace canyon::rtcm3 {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kSpeedOfLight = 299'792'458.0;
constexpr double kRangeMs_m = kSpeedOfLight * 1e-3;  // metres per millisecond of range
constexpr double kSemiCircle_rad = 3.1415926535898;  // pi as the GPS ICD scales semicircles
constexpr std::int64_t kNsPerMs = 1'000'000;
constexpr std::int64_t kNsPerDay = 86'400 * kNsPerSecond;
constexpr std::int64_t kGlonasstMinusUtc_ns = 3 * 3600 * kNsPerSecond;

double p2(int n) { return std::ldexp(1.0, n); }

// The instant nearest to `ref` among base + k * period.
std::int64_t nearest(std::int64_t ref_ns, std::int64_t offset_ns, std::int64_t period_ns) {
  std::int64_t start = ref_ns - (((ref_ns % period_ns) + period_ns) % period_ns);
  std::int64_t t = start + offset_ns;
  if (t - ref_ns > period_ns / 2) t -= period_ns;
  if (ref_ns - t > period_ns / 2) t += period_ns;
  return t;
}

// toc of the same ephemeris: the instant with toc_s nearest to toe (the week may differ when
// toe and toc straddle a week boundary).
GnssTime toc_near(GnssTime toe, double toc_s, std::int64_t week_start_offset_ns) {
  const auto toc_ns = static_cast<std::int64_t>(std::llround(toc_s * 1e9));
  return GnssTime{nearest(toe.ns - week_start_offset_ns, toc_ns, kNsPerWeek) +
                  week_start_offset_ns};
}

// BDT week 0 starts 2006-01-01 00:00:00 BDT = GPS week 1356 + 14 s.
constexpr std::int64_t kBdtWeekOffset_ns = 14 * kNsPerSecond;

}  // namespace

int message_number(std::span<const std::uint8_t> payload) {
  if (payload.size() < 2) return 0;
  return (payload[0] << 4) | (payload[1] >> 4);
}

GnssTime resolve_gps_tow_ms(GnssTime ref, std::uint32_t tow_ms) {
  return GnssTime{nearest(ref.ns, static_cast<std::int64_t>(tow_ms) * kNsPerMs, kNsPerWeek)};
}

GnssTime resolve_bdt_tow_ms(GnssTime ref, std::uint32_t tow_ms) {
  // A BDT week starts 14 s after the GPST week (BDT = GPST - 14 s).
  return GnssTime{nearest(ref.ns - kBdtWeekOffset_ns, static_cast<std::int64_t>(tow_ms) * kNsPerMs,
                          kNsPerWeek) +
                  kBdtWeekOffset_ns};
}

GnssTime resolve_glonass_tod_ms(GnssTime ref, std::uint32_t tod_ms) {
  const std::int64_t ref_glot = gpst_to_utc_ns(ref) + kGlonasstMinusUtc_ns;
  const std::int64_t glot =
      nearest(ref_glot, static_cast<std::int64_t>(tod_ms) * kNsPerMs, kNsPerDay);
  return utc_ns_to_gpst(glot - kGlonasstMinusUtc_ns);
}

std::uint32_t lock_time_ms_df402(unsigned indicator) {
  if (indicator == 0) return 0;
  return 1u << (indicator + 4);  // 1 -> 32 ms ... 15 -> 524288 ms
}

std::uint32_t lock_time_ms_df407(unsigned i) {
  if (i < 64) return i;
  if (i > 704) return 67'108'864;  // 705..1023 reserved: the largest defined value
  if (i == 704) return 67'108'864;
  // Ranges of 32 indicators, each doubling the resolution step: 64..95 step 2, 96..127 step 4...
  const unsigned range = (i - 64) / 32;  // 0 .. 19
  const std::uint64_t step = std::uint64_t{2} << range;
  const std::uint64_t base = std::uint64_t{64} << range;  // lock time at the range start
  return static_cast<std::uint32_t>(base + (i - 64 - 32 * range) * step);
}

double ura_m(int index) {
  // RINEX convention (RINEX 3.04 table A6): the nominal URA of IS-GPS-200 20.3.3.3.1.3,
  // 2^(1 + N/2) for N <= 6 rounded to one decimal, 2^(N - 2) above.
  static constexpr double kUra[16] = {2.0,  2.8,   4.0,   5.7,   8.0,    11.3,   16.0,   32.0,
                                      64.0, 128.0, 256.0, 512.0, 1024.0, 2048.0, 4096.0, 8192.0};
  if (index < 0 || index > 15) return 8192.0;
  return kUra[index];
}

double sisa_m(int index) {
  if (index < 0) return -1.0;
  if (index < 50) return index * 0.01;
  if (index < 75) return 0.5 + (index - 50) * 0.02;
  if (index < 100) return 1.0 + (index - 75) * 0.04;
  if (index < 126) return 2.0 + (index - 100) * 0.16;
  return -1.0;  // 126..254 spare, 255 NAPA
}

DecodeStatus decode_msm(std::span<const std::uint8_t> payload, const TimeReference& ref,
                        MsmMessage* out) {
  BitReader r(payload);
  MsmHeader& h = out->header;
  h = MsmHeader{};
  h.message_type = static_cast<std::uint16_t>(r.u(12));
  const auto sys = msm_constellation(h.message_type);
  if (!sys) return DecodeStatus::kInvalid;
  h.sys = *sys;
  h.msm_level = static_cast<std::uint8_t>(msm_level(h.message_type));
  if (h.msm_level < 4) return DecodeStatus::kInvalid;  // MSM1-3 carry no full observables
  h.station_id = static_cast<std::uint16_t>(r.u(12));
  if (h.sys == Constellation::kGlonass) {
    h.glonass_day_of_week = static_cast<std::uint8_t>(r.u(3));
    h.epoch_time_ms = static_cast<std::uint32_t>(r.u(27));
  } else {
    h.epoch_time_ms = static_cast<std::uint32_t>(r.u(30));
  }
  h.multiple_message = r.flag();
  h.iods = static_cast<std::uint8_t>(r.u(3));
  r.skip(7);  // DF001 reserved
  h.clock_steering = static_cast<std::uint8_t>(r.u(2));
  h.external_clock = static_cast<std::uint8_t>(r.u(2));
  h.smoothing = r.flag();
  h.smoothing_interval = static_cast<std::uint8_t>(r.u(3));
  h.satellite_mask = r.u(64);
  h.signal_mask = static_cast<std::uint32_t>(r.u(32));
  if (r.overrun()) return DecodeStatus::kShort;

  std::array<std::uint8_t, 32> sig_ids{};
  int n_sig = 0;
  for (int k = 0; k < 32; ++k) {
    if (h.signal_mask & (1u << (31 - k))) sig_ids[static_cast<std::size_t>(n_sig++)] = k + 1;
  }
  int n_sat = 0;
  for (int k = 0; k < 64; ++k) {
    if (h.satellite_mask & (std::uint64_t{1} << (63 - k))) {
      out->sats[static_cast<std::size_t>(n_sat++)] = MsmSatellite{static_cast<std::uint8_t>(k + 1)};
    }
  }
  if (n_sat * n_sig > kMaxMsmCells) return DecodeStatus::kInvalid;
  out->n_sats = static_cast<std::uint8_t>(n_sat);
  int n_cell = 0;
  for (int s = 0; s < n_sat; ++s) {
    for (int g = 0; g < n_sig; ++g) {
      if (r.flag()) {
        MsmCell& c = out->cells[static_cast<std::size_t>(n_cell++)];
        c = MsmCell{};
        c.sat_slot = static_cast<std::uint8_t>(s);
        c.signal_id = sig_ids[static_cast<std::size_t>(g)];
      }
    }
  }
  out->n_cells = static_cast<std::uint8_t>(n_cell);
  const bool ext = h.msm_level == 5 || h.msm_level == 7;
  const bool high_res = h.msm_level >= 6;
  const std::size_t sat_bits = static_cast<std::size_t>(n_sat) * (ext ? 36 : 18);
  const std::size_t cell_bits =
      static_cast<std::size_t>(n_cell) * (high_res ? 65 : 48) + (ext ? 15u * n_cell : 0u);
  if (r.overrun() || r.bits_left() < sat_bits + cell_bits) return DecodeStatus::kShort;

  auto sat = [&](int s) -> MsmSatellite& { return out->sats[static_cast<std::size_t>(s)]; };
  auto cell = [&](int c) -> MsmCell& { return out->cells[static_cast<std::size_t>(c)]; };
  for (int s = 0; s < n_sat; ++s) {
    const auto ms = r.u(8);
    sat(s).rough_range_ms = ms == 255 ? kNaN : static_cast<double>(ms);
  }
  if (ext) {
    for (int s = 0; s < n_sat; ++s) sat(s).extended_info = static_cast<std::uint8_t>(r.u(4));
  }
  for (int s = 0; s < n_sat; ++s)
    sat(s).rough_range_ms += std::ldexp(static_cast<double>(r.u(10)), -10);
  for (int s = 0; s < n_sat; ++s) {
    if (ext) {
      const auto rate = r.s(14);
      sat(s).rough_phase_range_rate_m_s = rate == -8192 ? kNaN : static_cast<double>(rate);
    } else {
      sat(s).rough_phase_range_rate_m_s = kNaN;
    }
  }
  const int pr_bits = high_res ? 20 : 15, cp_bits = high_res ? 24 : 22;
  const int pr_scale = high_res ? -29 : -24, cp_scale = high_res ? -31 : -29;
  for (int c = 0; c < n_cell; ++c) {
    const auto v = r.s(pr_bits);
    const double rough = sat(cell(c).sat_slot).rough_range_ms;
    cell(c).pseudorange_m =
        v == -(std::int64_t{1} << (pr_bits - 1))
            ? kNaN
            : (rough + std::ldexp(static_cast<double>(v), pr_scale)) * kRangeMs_m;
  }
  for (int c = 0; c < n_cell; ++c) {
    const auto v = r.s(cp_bits);
    const double rough = sat(cell(c).sat_slot).rough_range_ms;
    cell(c).phase_range_m =
        v == -(std::int64_t{1} << (cp_bits - 1))
            ? kNaN
            : (rough + std::ldexp(static_cast<double>(v), cp_scale)) * kRangeMs_m;
  }
  for (int c = 0; c < n_cell; ++c) {
    const auto v = static_cast<unsigned>(r.u(high_res ? 10 : 4));
    cell(c).lock_time_indicator = static_cast<std::uint16_t>(v);
    cell(c).lock_time_ms = high_res ? lock_time_ms_df407(v) : lock_time_ms_df402(v);
  }
  for (int c = 0; c < n_cell; ++c) cell(c).half_cycle_ambiguity = r.flag();
  for (int c = 0; c < n_cell; ++c) {
    cell(c).cnr_dbhz =
        high_res ? static_cast<double>(r.u(10)) * 0.0625 : static_cast<double>(r.u(6));
  }
  for (int c = 0; c < n_cell; ++c) {
    if (ext) {
      const auto v = r.s(15);
      const double rough = sat(cell(c).sat_slot).rough_phase_range_rate_m_s;
      cell(c).phase_range_rate_m_s = v == -16384 ? kNaN : rough + static_cast<double>(v) * 1e-4;
    } else {
      cell(c).phase_range_rate_m_s = kNaN;
    }
  }
  if (r.overrun()) return DecodeStatus::kShort;

  if (ref.known) {
    switch (h.sys) {
      case Constellation::kGlonass:
        h.time = resolve_glonass_tod_ms(ref.t, h.epoch_time_ms);
        break;
      case Constellation::kBeidou:
        h.time = resolve_bdt_tow_ms(ref.t, h.epoch_time_ms);
        break;
      default:
        h.time = resolve_gps_tow_ms(ref.t, h.epoch_time_ms);
        break;
    }
    h.time_resolved = true;
  }
  return DecodeStatus::kOk;
}

DecodeStatus decode_station_arp(std::span<const std::uint8_t> payload, StationArp* out) {
  BitReader r(payload);
  StationArp a;
  a.message_type = static_cast<std::uint16_t>(r.u(12));
  a.station_id = static_cast<std::uint16_t>(r.u(12));
  a.itrf_year = static_cast<std::uint8_t>(r.u(6));
  a.gps = r.flag();
  a.glonass = r.flag();
  a.galileo = r.flag();
  a.reference_station = r.flag();
  a.ecef_m[0] = static_cast<double>(r.s(38)) * 1e-4;
  a.single_oscillator = r.flag();
  r.skip(1);
  a.ecef_m[1] = static_cast<double>(r.s(38)) * 1e-4;
  a.quarter_cycle = static_cast<std::uint8_t>(r.u(2));
  a.ecef_m[2] = static_cast<double>(r.s(38)) * 1e-4;
  if (a.message_type == 1006) a.antenna_height_m = static_cast<double>(r.u(16)) * 1e-4;
  if (r.overrun()) return DecodeStatus::kShort;
  *out = a;
  return DecodeStatus::kOk;
}

DecodeStatus decode_descriptor(std::span<const std::uint8_t> payload, Descriptor* out) {
  BitReader r(payload);
  out->message_type = static_cast<std::uint16_t>(r.u(12));
  out->station_id = static_cast<std::uint16_t>(r.u(12));
  auto text = [&r](std::string* s) {
    const auto n = static_cast<std::size_t>(r.u(8));
    s->clear();
    if (r.bits_left() < 8 * n) {
      r.skip(static_cast<int>(8 * n));
      return;
    }
    for (std::size_t k = 0; k < n; ++k) s->push_back(static_cast<char>(r.u(8)));
  };
  text(&out->antenna_descriptor);
  out->antenna_setup_id = static_cast<std::uint8_t>(r.u(8));
  out->antenna_serial.clear();
  out->receiver_type.clear();
  out->firmware_version.clear();
  out->receiver_serial.clear();
  if (out->message_type == 1008 || out->message_type == 1033) text(&out->antenna_serial);
  if (out->message_type == 1033) {
    text(&out->receiver_type);
    text(&out->firmware_version);
    text(&out->receiver_serial);
  }
  return r.overrun() ? DecodeStatus::kShort : DecodeStatus::kOk;
}

namespace {

// Fit interval (hours) from the GPS fit flag and IODC (IS-GPS-200 20.3.4.4).
double gps_fit_interval_h(bool flag, int iodc) {
  if (!flag) return 4.0;
  if (iodc >= 240 && iodc <= 247) return 8.0;
  if ((iodc >= 248 && iodc <= 255) || iodc == 496) return 14.0;
  if ((iodc >= 497 && iodc <= 503) || (iodc >= 1021 && iodc <= 1023)) return 26.0;
  return 6.0;
}

DecodeStatus decode_gps_like(BitReader& r, bool qzss, const TimeReference& ref,
                             KeplerMessage* out) {
  KeplerEphemeris& e = out->eph;
  int prn = 0, week = 0, ura = 0, code = 0, health = 0;
  double toc_s = 0.0;
  bool fit = false;
  auto sc = [](std::int64_t v, int n) { return static_cast<double>(v) * p2(n) * kSemiCircle_rad; };
  auto sd = [](std::int64_t v, int n) { return static_cast<double>(v) * p2(n); };
  if (!qzss) {
    prn = static_cast<int>(r.u(6));
    week = static_cast<int>(r.u(10));
    ura = static_cast<int>(r.u(4));
    code = static_cast<int>(r.u(2));
    e.idot_rad_s = sc(r.s(14), -43);
    e.iode = static_cast<double>(r.u(8));
    toc_s = static_cast<double>(r.u(16)) * 16.0;
    e.af2_per_s = sd(r.s(8), -55);
    e.af1 = sd(r.s(16), -43);
    e.af0_s = sd(r.s(22), -31);
    e.iodc = static_cast<double>(r.u(10));
  } else {
    prn = static_cast<int>(r.u(4));
    toc_s = static_cast<double>(r.u(16)) * 16.0;
    e.af2_per_s = sd(r.s(8), -55);
    e.af1 = sd(r.s(16), -43);
    e.af0_s = sd(r.s(22), -31);
    e.iode = static_cast<double>(r.u(8));
  }
  e.crs_m = sd(r.s(16), -5);
  e.delta_n_rad_s = sc(r.s(16), -43);
  e.m0_rad = sc(r.s(32), -31);
  e.cuc_rad = sd(r.s(16), -29);
  e.e = static_cast<double>(r.u(32)) * p2(-33);
  e.cus_rad = sd(r.s(16), -29);
  e.sqrt_a = static_cast<double>(r.u(32)) * p2(-19);
  e.toe_s = static_cast<double>(r.u(16)) * 16.0;
  e.cic_rad = sd(r.s(16), -29);
  e.omega0_rad = sc(r.s(32), -31);
  e.cis_rad = sd(r.s(16), -29);
  e.i0_rad = sc(r.s(32), -31);
  e.crc_m = sd(r.s(16), -5);
  e.omega_rad = sc(r.s(32), -31);
  e.omega_dot_rad_s = sc(r.s(24), -43);
  if (!qzss) {
    e.tgd_s[0] = sd(r.s(8), -31);
    health = static_cast<int>(r.u(6));
    out->l2_p_data_flag = r.flag();
    fit = r.flag();
  } else {
    e.idot_rad_s = sc(r.s(14), -43);
    code = static_cast<int>(r.u(2));
    week = static_cast<int>(r.u(10));
    ura = static_cast<int>(r.u(4));
    health = static_cast<int>(r.u(6));
    e.tgd_s[0] = sd(r.s(8), -31);
    e.iodc = static_cast<double>(r.u(10));
    fit = r.flag();
  }
  if (r.overrun()) return DecodeStatus::kShort;
  if (prn < 1 || (qzss && prn > 10) || prn >= kMaxPrnPerSystem) return DecodeStatus::kInvalid;
  e.sat = SatId{qzss ? Constellation::kQzss : Constellation::kGps, static_cast<std::uint8_t>(prn)};
  e.codes_on_l2 = code;
  e.sv_accuracy_m = ura_m(ura);
  e.health = health;
  e.fit_interval_h = qzss ? (fit ? 0.0 : 2.0) : gps_fit_interval_h(fit, static_cast<int>(e.iodc));
  out->week_raw = week;
  out->accuracy_index = ura;
  out->toc_s = toc_s;
  const int full_week = ref.known ? resolve_week_rollover(week, ref.t.week()) : week;
  out->time_resolved = ref.known;
  e.toe = GnssTime::from_week_tow(full_week, e.toe_s);
  e.toc = toc_near(e.toe, toc_s, 0);
  e.week = e.toe.week();
  return DecodeStatus::kOk;
}

DecodeStatus decode_galileo(BitReader& r, bool inav, KeplerMessage* out) {
  KeplerEphemeris& e = out->eph;
  auto sc = [](std::int64_t v, int n) { return static_cast<double>(v) * p2(n) * kSemiCircle_rad; };
  auto sd = [](std::int64_t v, int n) { return static_cast<double>(v) * p2(n); };
  const int prn = static_cast<int>(r.u(6));
  const int week = static_cast<int>(r.u(12));
  e.iode = static_cast<double>(r.u(10));
  const int sisa = static_cast<int>(r.u(8));
  e.idot_rad_s = sc(r.s(14), -43);
  const double toc_s = static_cast<double>(r.u(14)) * 60.0;
  e.af2_per_s = sd(r.s(6), -59);
  e.af1 = sd(r.s(21), -46);
  e.af0_s = sd(r.s(31), -34);
  e.crs_m = sd(r.s(16), -5);
  e.delta_n_rad_s = sc(r.s(16), -43);
  e.m0_rad = sc(r.s(32), -31);
  e.cuc_rad = sd(r.s(16), -29);
  e.e = static_cast<double>(r.u(32)) * p2(-33);
  e.cus_rad = sd(r.s(16), -29);
  e.sqrt_a = static_cast<double>(r.u(32)) * p2(-19);
  e.toe_s = static_cast<double>(r.u(14)) * 60.0;
  e.cic_rad = sd(r.s(16), -29);
  e.omega0_rad = sc(r.s(32), -31);
  e.cis_rad = sd(r.s(16), -29);
  e.i0_rad = sc(r.s(32), -31);
  e.crc_m = sd(r.s(16), -5);
  e.omega_rad = sc(r.s(32), -31);
  e.omega_dot_rad_s = sc(r.s(24), -43);
  e.tgd_s[0] = sd(r.s(10), -32);  // BGD E5a/E1
  int health = 0;
  if (inav) {
    e.tgd_s[1] = sd(r.s(10), -32);  // BGD E5b/E1
    const int e5b_hs = static_cast<int>(r.u(2));
    const int e5b_dvs = static_cast<int>(r.u(1));
    const int e1_hs = static_cast<int>(r.u(2));
    const int e1_dvs = static_cast<int>(r.u(1));
    // RINEX health bits: 0 E1-B DVS, 1-2 E1-B HS, 3 E5a DVS, 4-5 E5a HS, 6 E5b DVS, 7-8 E5b HS.
    health = (e5b_hs << 7) | (e5b_dvs << 6) | (e1_hs << 1) | e1_dvs;
    e.codes_on_l2 = (1 << 0) | (1 << 9);  // I/NAV E1-B; af0-af2, toc, SISA for E5b,E1
  } else {
    const int e5a_hs = static_cast<int>(r.u(2));
    const int e5a_dvs = static_cast<int>(r.u(1));
    health = (e5a_hs << 4) | (e5a_dvs << 3);
    e.codes_on_l2 = (1 << 1) | (1 << 8);  // F/NAV E5a-I; af0-af2, toc, SISA for E5a,E1
  }
  if (r.overrun()) return DecodeStatus::kShort;
  if (prn < 1 || prn >= kMaxPrnPerSystem) return DecodeStatus::kInvalid;
  e.sat = SatId{Constellation::kGalileo, static_cast<std::uint8_t>(prn)};
  e.health = health;
  e.sv_accuracy_m = sisa_m(sisa);
  out->week_raw = week;
  out->accuracy_index = sisa;
  out->toc_s = toc_s;
  out->time_resolved = true;  // 12-bit GST week: unambiguous until 2078
  e.toe = from_gst_week_tow(week, e.toe_s);
  e.toc = toc_near(e.toe, toc_s, 0);
  e.week = e.toe.week();
  return DecodeStatus::kOk;
}

DecodeStatus decode_beidou(BitReader& r, KeplerMessage* out) {
  KeplerEphemeris& e = out->eph;
  auto sc = [](std::int64_t v, int n) { return static_cast<double>(v) * p2(n) * kSemiCircle_rad; };
  auto sd = [](std::int64_t v, int n) { return static_cast<double>(v) * p2(n); };
  const int prn = static_cast<int>(r.u(6));
  const int week = static_cast<int>(r.u(13));
  const int ura = static_cast<int>(r.u(4));
  e.idot_rad_s = sc(r.s(14), -43);
  e.iode = static_cast<double>(r.u(5));  // AODE
  const double toc_s = static_cast<double>(r.u(17)) * 8.0;
  e.af2_per_s = sd(r.s(11), -66);
  e.af1 = sd(r.s(22), -50);
  e.af0_s = sd(r.s(24), -33);
  e.iodc = static_cast<double>(r.u(5));  // AODC
  e.crs_m = sd(r.s(18), -6);
  e.delta_n_rad_s = sc(r.s(16), -43);
  e.m0_rad = sc(r.s(32), -31);
  e.cuc_rad = sd(r.s(18), -31);
  e.e = static_cast<double>(r.u(32)) * p2(-33);
  e.cus_rad = sd(r.s(18), -31);
  e.sqrt_a = static_cast<double>(r.u(32)) * p2(-19);
  e.toe_s = static_cast<double>(r.u(17)) * 8.0;
  e.cic_rad = sd(r.s(18), -31);
  e.omega0_rad = sc(r.s(32), -31);
  e.cis_rad = sd(r.s(18), -31);
  e.i0_rad = sc(r.s(32), -31);
  e.crc_m = sd(r.s(18), -6);
  e.omega_rad = sc(r.s(32), -31);
  e.omega_dot_rad_s = sc(r.s(24), -43);
  e.tgd_s[0] = static_cast<double>(r.s(10)) * 1e-10;  // TGD1 B1I/B3I, 0.1 ns
  e.tgd_s[1] = static_cast<double>(r.s(10)) * 1e-10;  // TGD2 B2I/B3I
  e.health = static_cast<double>(r.u(1));             // SatH1
  if (r.overrun()) return DecodeStatus::kShort;
  if (prn < 1 || prn >= kMaxPrnPerSystem) return DecodeStatus::kInvalid;
  e.sat = SatId{Constellation::kBeidou, static_cast<std::uint8_t>(prn)};
  e.sv_accuracy_m = ura_m(ura);
  out->week_raw = week;
  out->accuracy_index = ura;
  out->toc_s = toc_s;
  out->time_resolved = true;  // 13-bit BDT week: unambiguous until 2163
  e.toe = from_bdt_week_sow(week, e.toe_s);
  e.toc = toc_near(e.toe, toc_s, kBdtWeekOffset_ns);
  e.week = e.toe.week();
  return DecodeStatus::kOk;
}

}  // namespace

DecodeStatus decode_kepler(std::span<const std::uint8_t> payload, const TimeReference& ref,
                           KeplerMessage* out) {
  BitReader r(payload);
  *out = KeplerMessage{};
  out->message_type = static_cast<std::uint16_t>(r.u(12));
  switch (out->message_type) {
    case 1019:
      return decode_gps_like(r, false, ref, out);
    case 1044:
      return decode_gps_like(r, true, ref, out);
    case 1042:
      return decode_beidou(r, out);
    case 1045:
      return decode_galileo(r, false, out);
    case 1046:
      return decode_galileo(r, true, out);
    default:
      return DecodeStatus::kInvalid;
  }
}

DecodeStatus decode_glonass_eph(std::span<const std::uint8_t> payload, const TimeReference& ref,
                                GlonassMessage* out) {
  BitReader r(payload);
  *out = GlonassMessage{};
  GlonassEphemeris& g = out->eph;
  r.skip(12);
  const int prn = static_cast<int>(r.u(6));
  const int channel = static_cast<int>(r.u(5));
  r.skip(2);  // DF104 almanac health, DF105 health availability
  out->p1 = static_cast<std::uint8_t>(r.u(2));
  out->tk = static_cast<std::uint16_t>(r.u(12));
  g.health = static_cast<int>(r.u(1));  // DF108 MSB of Bn
  r.skip(1);                            // DF109 P2
  out->tb = static_cast<std::uint8_t>(r.u(7));
  for (std::size_t k = 0; k < 3; ++k) {
    g.vel_m_s[k] = static_cast<double>(r.sm(24)) * p2(-20) * 1e3;
    g.pos_m[k] = static_cast<double>(r.sm(27)) * p2(-11) * 1e3;
    g.acc_m_s2[k] = static_cast<double>(r.sm(5)) * p2(-30) * 1e3;
  }
  r.skip(1);  // DF120 P3
  g.gamma_n = static_cast<double>(r.sm(11)) * p2(-40);
  r.skip(3);  // DF122 P, DF123 ln (third string)
  const double tau_n = static_cast<double>(r.sm(22)) * p2(-30);
  out->delta_tau_n_s = static_cast<double>(r.sm(5)) * p2(-30);
  g.age_days = static_cast<int>(r.u(5));                  // DF126 E_n
  r.skip(1 + 4 + 11 + 2 + 1 + 11 + 32 + 5 + 22 + 1 + 7);  // P4 FT NT M avail NA tauc N4 tauGPS ln
  if (r.overrun()) return DecodeStatus::kShort;
  if (prn < 1 || prn >= kMaxPrnPerSystem || channel > 20) return DecodeStatus::kInvalid;
  g.sat = SatId{Constellation::kGlonass, static_cast<std::uint8_t>(prn)};
  g.freq_channel = channel - 7;
  g.tau_n_s = -tau_n;  // RINEX stores -TauN
  const int tk_h = out->tk >> 7, tk_min = (out->tk >> 1) & 0x3F, tk_30 = out->tk & 1;
  const double tk_glot_s = tk_h * 3600.0 + tk_min * 60.0 + tk_30 * 30.0;
  g.tof_s = std::fmod(tk_glot_s - 10800.0 + 86400.0, 86400.0);  // UTC(SU) seconds of day
  out->time_resolved = ref.known;
  if (ref.known) {
    g.toe = resolve_glonass_tod_ms(ref.t, static_cast<std::uint32_t>(out->tb) * 900'000u);
  } else {
    g.toe = GnssTime{};
  }
  return DecodeStatus::kOk;
}

DecodeStatus decode_glonass_biases(std::span<const std::uint8_t> payload, GlonassBiases* out) {
  BitReader r(payload);
  GlonassBiases b;
  r.skip(12);
  b.station_id = static_cast<std::uint16_t>(r.u(12));
  b.aligned = r.flag();
  r.skip(3);
  b.mask = static_cast<std::uint8_t>(r.u(4));
  for (std::size_t k = 0; k < 4; ++k) {
    b.bias_m[k] = kNaN;
    if (b.mask & (8u >> k)) b.bias_m[k] = static_cast<double>(r.s(16)) * 0.02;
  }
  if (r.overrun()) return DecodeStatus::kShort;
  *out = b;
  return DecodeStatus::kOk;
}

}  // namespace canyon::rtcm3
