// UBX-RXM-SFRBX navigation-message decoder (see sfrbx.h). Bit positions are the ICDs' as the
// u-blox interface description lays the words out; scale factors and conventions are RTKLIB's.
#include "drivers/ubx/sfrbx.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <initializer_list>
#include <utility>

namespace canyon {
namespace {

// IS-GPS-200's pi for semi-circles; RTKLIB's SC2RAD, so that our radians equal convbin's.
constexpr double kSemiCircleRad = 3.1415926535898;

constexpr double p2(int n) {  // 2^n, exact
  double v = 1.0;
  for (int i = 0; i < (n < 0 ? -n : n); ++i) v = n < 0 ? v * 0.5 : v * 2.0;
  return v;
}

// UBX gnssId values (interface description, "GNSS identifiers").
constexpr std::uint8_t kGnssGps = 0, kGnssGalileo = 2, kGnssBeidou = 3, kGnssQzss = 5,
                       kGnssGlonass = 6;
constexpr std::size_t kHeaderBytes = 8;  // gnssId svId sigId freqId numWords chn version reserved

std::uint32_t le32(const std::byte* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

// MSB-first bit access into a byte buffer (the order the bits are transmitted in).
std::uint32_t bitu(const std::uint8_t* b, int pos, int len) {
  std::uint32_t v = 0;
  for (int i = pos; i < pos + len; ++i) v = (v << 1) | ((b[i >> 3] >> (7 - (i & 7))) & 1u);
  return v;
}
std::int32_t sign_extend(std::uint32_t v, int len) {
  if (len >= 32) return static_cast<std::int32_t>(v);
  return static_cast<std::int32_t>(v << (32 - len)) >> (32 - len);
}
std::int32_t bits(const std::uint8_t* b, int pos, int len) {
  return sign_extend(bitu(b, pos, len), len);
}
// A field split over several words (BeiDou): parts {pos, len}, most significant first.
std::uint32_t catu(const std::uint8_t* b, std::initializer_list<std::pair<int, int>> parts) {
  std::uint32_t v = 0;
  for (const auto& [pos, len] : parts) v = (v << len) | bitu(b, pos, len);
  return v;
}
std::int32_t cats(const std::uint8_t* b, std::initializer_list<std::pair<int, int>> parts) {
  int len = 0;
  for (const auto& part : parts) len += part.second;
  return sign_extend(catu(b, parts), len);
}
// GLONASS sign-magnitude fields (MSB is the sign).
double bitg(const std::uint8_t* b, int pos, int len) {
  const double magnitude = bitu(b, pos + 1, len - 1);
  return bitu(b, pos, 1) ? -magnitude : magnitude;
}
void setbitu(std::uint8_t* b, int pos, int len, std::uint32_t v) {
  for (int i = 0; i < len; ++i) {
    const int p = pos + i;
    const std::uint8_t mask = static_cast<std::uint8_t>(1u << (7 - (p & 7)));
    if ((v >> (len - 1 - i)) & 1u) {
      b[p >> 3] |= mask;
    } else {
      b[p >> 3] &= static_cast<std::uint8_t>(~mask);
    }
  }
}

// IS-GPS-200 20.3.3.3.1.3 nominal URA (m) per index; RTKLIB writes these into RINEX.
double ura_value_m(int index) {
  static constexpr double kUra[] = {2.0,  2.8,   4.0,   5.7,   8.0,    11.3,   16.0,   32.0,
                                    64.0, 128.0, 256.0, 512.0, 1024.0, 2048.0, 4096.0, 8192.0};
  return index >= 0 && index < 16 ? kUra[index] : 8192.0;
}
// Galileo OS SIS ICD 5.1.12 SISA index -> metres; 255 (NAPA) reads as -1 like RTKLIB's.
double sisa_value_m(int index) {
  if (index <= 49) return index * 0.01;
  if (index <= 74) return 0.5 + (index - 50) * 0.02;
  if (index <= 99) return 1.0 + (index - 75) * 0.04;
  if (index <= 125) return 2.0 + (index - 100) * 0.16;
  return -1.0;
}

// --- GPS/QZSS LNAV parity (IS-GPS-200 20.3.5.2) -------------------------------------------------
// Data-bit masks of D25..D30 over d1..d24 (d1 = bit 23 of the 24-bit data).
constexpr std::uint32_t mask24(std::initializer_list<int> idx) {
  std::uint32_t m = 0;
  for (int i : idx) m |= 1u << (24 - i);
  return m;
}
constexpr std::uint32_t kParityMask[6] = {
    mask24({1, 2, 3, 5, 6, 10, 11, 12, 13, 14, 17, 18, 20, 23}),
    mask24({2, 3, 4, 6, 7, 11, 12, 13, 14, 15, 18, 19, 21, 24}),
    mask24({1, 3, 4, 5, 7, 8, 12, 13, 14, 15, 16, 19, 20, 22}),
    mask24({2, 4, 5, 6, 8, 9, 13, 14, 15, 16, 17, 20, 21, 23}),
    mask24({1, 3, 5, 6, 7, 9, 10, 14, 15, 16, 17, 18, 21, 22, 24}),
    mask24({3, 5, 6, 8, 9, 10, 11, 13, 15, 19, 22, 23, 24})};
constexpr int kParityPrevBit[6] = {29, 30, 29, 30, 30, 29};  // D29* or D30* of the last word

// `word` as transmitted (30 bits), `prev` the previous transmitted word.
bool lnav_word_parity_ok(std::uint32_t word, std::uint32_t prev) {
  const std::uint32_t d30s = prev & 1u, d29s = (prev >> 1) & 1u;
  const std::uint32_t source = ((word >> 6) & 0xFFFFFFu) ^ (d30s ? 0xFFFFFFu : 0u);
  for (int j = 0; j < 6; ++j) {
    const std::uint32_t expect =
        (static_cast<std::uint32_t>(std::popcount(source & kParityMask[j])) & 1u) ^
        (kParityPrevBit[j] == 29 ? d29s : d30s);
    if (((word >> (5 - j)) & 1u) != expect) return false;
  }
  return true;
}

// --- Galileo CRC-24Q (OS SIS ICD 4.3.2.2)
// ----------------------------------------------------------
std::uint32_t crc24q(const std::uint8_t* data, std::size_t n) {
  std::uint32_t crc = 0;
  for (std::size_t i = 0; i < n; ++i) {
    crc ^= static_cast<std::uint32_t>(data[i]) << 16;
    for (int b = 0; b < 8; ++b) {
      crc <<= 1;
      if (crc & 0x1000000u) crc ^= 0x1864CFBu;
    }
  }
  return crc & 0xFFFFFFu;
}

// --- BeiDou BCH(15,11,1), generator x^4 + x + 1 (BDS-SIS-ICD-B1I 5.1.3)
// ----------------------------
bool bch15_ok(std::uint32_t codeword) {
  std::uint32_t r = codeword & 0x7FFFu;
  for (int i = 14; i >= 4; --i) {
    if ((r >> i) & 1u) r ^= 0x13u << (i - 4);
  }
  return r == 0;
}
// One 30-bit word after u-blox's de-interleaving: word 1 = 15 plain bits + (11 info, 4 parity);
// words 2-10 = 22 info bits (two blocks of 11) then the two blocks' 4 parity bits.
bool bds_word_ok(std::uint32_t w, bool first) {
  if (first) return bch15_ok(w & 0x7FFFu);
  const std::uint32_t info1 = (w >> 19) & 0x7FFu, info2 = (w >> 8) & 0x7FFu;
  const std::uint32_t par1 = (w >> 4) & 0xFu, par2 = w & 0xFu;
  return bch15_ok(info1 << 4 | par1) && bch15_ok(info2 << 4 | par2);
}
bool bds_is_geo(int prn) { return prn <= 5 || prn >= 59; }

// --- GLONASS Hamming code (ICD 4.7): string bit k (85..1) sits at buffer position 85 - k --------
struct HammingSets {
  std::array<std::array<std::uint8_t, 11>, 7> masks{};  // data bits b9..b85 of C1..C7
};
HammingSets make_hamming_sets() {
  auto in_ranges = [](int k, std::initializer_list<std::pair<int, int>> r) {
    for (const auto& [lo, hi] : r) {
      if (k >= lo && k <= hi) return true;
    }
    return false;
  };
  HammingSets s;
  for (int k = 9; k <= 85; ++k) {
    // C1/C2/C3 follow the Hamming positions of the data bits; written as ranges from the ICD.
    const bool c[7] = {
        in_ranges(k,
                  {{9, 10},  {12, 13}, {15, 15}, {17, 17}, {19, 20}, {22, 22}, {24, 24}, {26, 26},
                   {28, 28}, {30, 30}, {32, 32}, {34, 35}, {37, 37}, {39, 39}, {41, 41}, {43, 43},
                   {45, 45}, {47, 47}, {49, 49}, {51, 51}, {53, 53}, {55, 55}, {57, 57}, {59, 59},
                   {61, 61}, {63, 63}, {65, 66}, {68, 68}, {70, 70}, {72, 72}, {74, 74}, {76, 76},
                   {78, 78}, {80, 80}, {82, 82}, {84, 84}}),
        in_ranges(k, {{9, 9},   {11, 12}, {14, 15}, {18, 19}, {21, 22}, {25, 26}, {29, 30},
                      {33, 34}, {36, 37}, {40, 41}, {44, 45}, {48, 49}, {52, 53}, {56, 57},
                      {60, 61}, {64, 65}, {67, 68}, {71, 72}, {75, 76}, {79, 80}, {83, 84}}),
        in_ranges(k, {{10, 12},
                      {16, 19},
                      {23, 26},
                      {31, 34},
                      {38, 41},
                      {46, 49},
                      {54, 57},
                      {62, 65},
                      {69, 72},
                      {77, 80},
                      {85, 85}}),
        in_ranges(k, {{13, 19}, {27, 34}, {42, 49}, {58, 65}, {73, 80}}),
        in_ranges(k, {{20, 34}, {50, 65}, {81, 85}}),
        in_ranges(k, {{35, 65}}),
        in_ranges(k, {{66, 85}})};
    const int pos = 85 - k;
    for (int j = 0; j < 7; ++j) {
      if (c[j]) s.masks[j][pos >> 3] |= static_cast<std::uint8_t>(1u << (7 - (pos & 7)));
    }
  }
  return s;
}
// Accepts only strings whose eight checks are all zero: u-blox outputs parity-checked strings,
// so a single-error syndrome here means the bytes were damaged after the receiver.
bool glonass_string_ok(const std::uint8_t* s) {
  static const HammingSets sets = make_hamming_sets();
  for (int j = 0; j < 7; ++j) {
    int parity = static_cast<int>(bitu(s, 85 - (j + 1), 1));  // beta_{j+1} = bit j+1
    for (int i = 0; i < 11; ++i)
      parity ^= std::popcount(static_cast<unsigned>(s[i] & sets.masks[j][i])) & 1;
    if (parity) return false;
  }
  int all = 0;  // C_sigma: every bit b1..b85 (b85, the idle chip, included as the ICD's r = 9..85)
  for (int pos = 0; pos < 85; ++pos) all ^= static_cast<int>(bitu(s, pos, 1));
  return all == 0;
}

}  // namespace

SfrbxDecoder::SfrbxDecoder() : sats_(static_cast<std::size_t>(kMaxSatIndex)) {
  nav_.kepler.reserve(256);
  nav_.glonass.reserve(64);
}

void SfrbxDecoder::clear_nav() {
  nav_.kepler.clear();
  nav_.glonass.clear();
}

void SfrbxDecoder::reset() {
  std::fill(sats_.begin(), sats_.end(), SatState{});
  clear_nav();
  nav_.gps_iono = nav_.bds_iono = nav_.qzss_iono = KlobucharParams{};
  nav_.leap_seconds = -1;
  stats_ = SfrbxStats{};
  last_update_ = SfrbxUpdate::kNone;
  gps_utc_ = qzss_utc_ = galileo_utc_ = UtcParams{};
  glonass_time_ = GlonassTimeParams{};
}

bool SfrbxDecoder::decode(std::span<const std::byte> payload, GnssTime approx_time_gpst) {
  last_update_ = SfrbxUpdate::kNone;
  ++stats_.payloads;
  if (payload.size() < kHeaderBytes) {
    ++stats_.short_payload;
    return false;
  }
  const auto u8 = [&](std::size_t i) { return static_cast<std::uint8_t>(payload[i]); };
  const std::uint8_t gnss = u8(0), sv = u8(1), sig = u8(2), freq_id = u8(3), n_words = u8(4);
  if (payload.size() < kHeaderBytes + 4u * n_words) {
    ++stats_.short_payload;
    return false;
  }
  const std::span<const std::byte> words = payload.subspan(kHeaderBytes, 4u * n_words);
  Constellation sys;
  int max_prn = 0;
  switch (gnss) {
    case kGnssGps:
      sys = Constellation::kGps;
      max_prn = 32;
      break;
    case kGnssGalileo:
      sys = Constellation::kGalileo;
      max_prn = 36;
      break;
    case kGnssBeidou:
      sys = Constellation::kBeidou;
      max_prn = 63;
      break;
    case kGnssQzss:
      sys = Constellation::kQzss;
      max_prn = 10;
      break;
    case kGnssGlonass:
      sys = Constellation::kGlonass;
      max_prn = 24;
      break;
    default:
      ++stats_.unknown;
      return false;
  }
  SfrbxSystemStats& ss = sys_stats(sys);
  ++ss.messages;
  if (sys == Constellation::kGlonass && sv == 255) {  // string decoded before the slot is known
    ++ss.skipped;
    return false;
  }
  if (sv < 1 || sv > max_prn) {
    ++stats_.unknown;
    return false;
  }
  const SatId sat{sys, sv};
  switch (sys) {
    case Constellation::kGps:
    case Constellation::kQzss:
      // sigId 0 is L1C/A (LNAV); L2C/L5 CNAV and QZSS L1S are not decoded here.
      if (sig != 0) {
        ++ss.skipped;
        return false;
      }
      return decode_lnav(sat, words, approx_time_gpst);
    case Constellation::kGalileo:
      // sigId 1 E1-B and 5 E5b-I carry I/NAV (0: protocol versions without sigId).
      if (sig != 0 && sig != 1 && sig != 5) {
        ++ss.skipped;
        return false;
      }
      return decode_inav(sat, words, approx_time_gpst);
    case Constellation::kBeidou:
      // B1I/B2I D1/D2 (sigId 0-3) and B3I D1/D2 (4, 10): the same D1/D2 navigation message on
      // every one of them (BDS-SIS-ICD-B3I 1.0 5); a triple-band receiver without B1I (X20P:
      // B1C, B2a, B3I) has its D1/D2 on B3I. B1C/B2a carry B-CNAV1/2, not decoded here.
      if (sig > 4 && sig != 10) {
        ++ss.skipped;
        return false;
      }
      return decode_bds(sat, words, approx_time_gpst);
    case Constellation::kGlonass:
      if (sig != 0 && sig != 2) {
        ++ss.skipped;
        return false;
      }
      return decode_glonass(sat, freq_id, words, approx_time_gpst);
    default:
      return false;
  }
}

bool SfrbxDecoder::emit(SatState& st, const KeplerEphemeris& eph, double toc_s) {
  // toe/toc fields are wider than a week; a value past it is no ephemeris any ICD allows.
  if (!(eph.toe_s < 604800.0 && toc_s < 604800.0)) {
    ++sys_stats(eph.sat.sys).inconsistent;
    return false;
  }
  if (st.has_last && st.last_iode == eph.iode && st.last_iodc == eph.iodc &&
      st.last_toe_ns == eph.toe.ns && st.last_toc_ns == eph.toc.ns) {
    return false;
  }
  st.has_last = true;
  st.last_iode = eph.iode;
  st.last_iodc = eph.iodc;
  st.last_toe_ns = eph.toe.ns;
  st.last_toc_ns = eph.toc.ns;
  nav_.kepler.push_back(eph);
  ++sys_stats(eph.sat.sys).ephemerides;
  last_update_ = SfrbxUpdate::kKepler;
  return true;
}

bool SfrbxDecoder::set_utc(UtcParams* dst, const UtcParams& src) {
  const bool changed = !dst->valid || dst->a0_s != src.a0_s || dst->a1_s_per_s != src.a1_s_per_s ||
                       dst->tot_s != src.tot_s || dst->wnt != src.wnt ||
                       dst->dt_ls_s != src.dt_ls_s || dst->wn_lsf != src.wn_lsf ||
                       dst->dn != src.dn || dst->dt_lsf_s != src.dt_lsf_s;
  *dst = src;
  dst->valid = true;
  nav_.leap_seconds = src.dt_ls_s;  // GPST - UTC; GST - UTC is the same count
  if (changed) {
    ++stats_.iono_utc;
    last_update_ = SfrbxUpdate::kIonoUtc;
  }
  return changed;
}

bool SfrbxDecoder::set_iono(KlobucharParams* dst, const KlobucharParams& src) {
  const bool changed = !dst->valid || dst->alpha != src.alpha || dst->beta != src.beta;
  *dst = src;
  dst->valid = true;
  if (changed) {
    ++stats_.iono_utc;
    last_update_ = SfrbxUpdate::kIonoUtc;
  }
  return changed;
}

// --- GPS / QZSS LNAV ---------------------------------------------------------------------------
bool SfrbxDecoder::decode_lnav(SatId sat, std::span<const std::byte> words, GnssTime approx) {
  SfrbxSystemStats& ss = sys_stats(sat.sys);
  if (words.size() < 40) {
    ++stats_.short_payload;
    return false;
  }
  // u-blox undoes the D30* inversion on all 30 bits of a word (parity bits included); re-invert
  // to get the transmitted word. A TLM word follows a word 10 whose D29/D30 are zero.
  std::array<std::uint8_t, 30> sf{};
  std::uint32_t prev = 0;
  ss.words += 10;
  for (int k = 0; k < 10; ++k) {
    const std::uint32_t u = le32(&words[4 * static_cast<std::size_t>(k)]) & 0x3FFFFFFFu;
    const std::uint32_t t = (prev & 1u) ? u ^ 0x3FFFFFFFu : u;
    if (!lnav_word_parity_ok(t, prev)) {
      ++ss.parity_failures;
      return false;
    }
    setbitu(sf.data(), 24 * k, 24, u >> 6);
    prev = t;
  }
  if (bitu(sf.data(), 0, 8) != 0x8B) {  // TLM preamble
    ++ss.parity_failures;
    return false;
  }
  const int id = static_cast<int>(bitu(sf.data(), 43, 3));
  SatState& st = sats_[static_cast<std::size_t>(sat.index())];
  if (id >= 1 && id <= 3) {
    st.lnav[static_cast<std::size_t>(id - 1)] = sf;
    st.lnav_have |= static_cast<std::uint16_t>(1u << id);
  } else if (id == 4 || id == 5) {
    // Page 18 (SV ID 56) of subframe 4 holds Klobuchar and UTC; QZSS also sends it in
    // subframe 5 (data ID 3), which RTKLIB reads too.
    const std::uint8_t* b = sf.data();
    const bool page18 = bitu(b, 50, 6) == 56 && (id == 4 || bitu(b, 48, 2) != 1);
    if (!page18) {
      ++ss.skipped;
      return false;
    }
    KlobucharParams ion;
    ion.alpha = {bits(b, 56, 8) * p2(-30), bits(b, 64, 8) * p2(-27), bits(b, 72, 8) * p2(-24),
                 bits(b, 80, 8) * p2(-24)};
    ion.beta = {bits(b, 88, 8) * p2(11), bits(b, 96, 8) * p2(14), bits(b, 104, 8) * p2(16),
                bits(b, 112, 8) * p2(16)};
    UtcParams utc;
    utc.a1_s_per_s = bits(b, 120, 24) * p2(-50);
    utc.a0_s = bits(b, 144, 32) * p2(-30);
    utc.tot_s = bitu(b, 176, 8) * p2(12);
    utc.wnt = static_cast<int>(bitu(b, 184, 8));
    utc.dt_ls_s = bits(b, 192, 8);
    utc.wn_lsf = static_cast<int>(bitu(b, 200, 8));
    utc.dn = static_cast<int>(bitu(b, 208, 8));
    utc.dt_lsf_s = bits(b, 216, 8);
    const bool qzss = sat.sys == Constellation::kQzss;
    const bool a = set_iono(qzss ? &nav_.qzss_iono : &nav_.gps_iono, ion);
    const bool u = set_utc(qzss ? &qzss_utc_ : &gps_utc_, utc);
    return a || u;
  } else {
    ++ss.parity_failures;  // subframe id 0, 6, 7 does not exist: a damaged HOW
    return false;
  }
  if (st.lnav_have != 0b1110) return false;

  const std::uint8_t* s1 = st.lnav[0].data();
  const std::uint8_t* s2 = st.lnav[1].data();
  const std::uint8_t* s3 = st.lnav[2].data();
  const double tow1_s = bitu(s1, 24, 17) * 6.0;
  const int week10 = static_cast<int>(bitu(s1, 48, 10));
  const int iodc = static_cast<int>(bitu(s1, 70, 2) << 8 | bitu(s1, 168, 8));
  const int iode2 = static_cast<int>(bitu(s2, 48, 8)), iode3 = static_cast<int>(bitu(s3, 216, 8));
  // Subframes of one issue only (IS-GPS-200 20.3.4.4): else wait for the rest of the new issue.
  if (iode2 != iode3 || iode2 != (iodc & 0xFF)) return false;

  KeplerEphemeris e;
  e.sat = sat;
  e.codes_on_l2 = bitu(s1, 58, 2);
  e.sv_accuracy_m = ura_value_m(static_cast<int>(bitu(s1, 60, 4)));
  e.health = bitu(s1, 64, 6);
  const int tgd = bits(s1, 160, 8);
  e.tgd_s[0] = tgd == -128 ? 0.0 : tgd * p2(-31);  // -128: not available (IS-QZSS)
  e.iodc = iodc;
  const double toc_s = bitu(s1, 176, 16) * 16.0;
  e.af2_per_s = bits(s1, 192, 8) * p2(-55);
  e.af1 = bits(s1, 200, 16) * p2(-43);
  e.af0_s = bits(s1, 216, 22) * p2(-31);

  e.iode = iode2;
  e.crs_m = bits(s2, 56, 16) * p2(-5);
  e.delta_n_rad_s = bits(s2, 72, 16) * p2(-43) * kSemiCircleRad;
  e.m0_rad = bits(s2, 88, 32) * p2(-31) * kSemiCircleRad;
  e.cuc_rad = bits(s2, 120, 16) * p2(-29);
  e.e = bitu(s2, 136, 32) * p2(-33);
  e.cus_rad = bits(s2, 168, 16) * p2(-29);
  e.sqrt_a = bitu(s2, 184, 32) * p2(-19);
  e.toe_s = bitu(s2, 216, 16) * 16.0;
  const bool fit_flag = bitu(s2, 232, 1) != 0;
  // GPS: hours as RTKLIB approximates them; QZSS: the RINEX 3 fit interval flag itself.
  e.fit_interval_h =
      sat.sys == Constellation::kQzss ? (fit_flag ? 1.0 : 0.0) : (fit_flag ? 6.0 : 4.0);

  e.cic_rad = bits(s3, 48, 16) * p2(-29);
  e.omega0_rad = bits(s3, 64, 32) * p2(-31) * kSemiCircleRad;
  e.cis_rad = bits(s3, 96, 16) * p2(-29);
  e.i0_rad = bits(s3, 112, 32) * p2(-31) * kSemiCircleRad;
  e.crc_m = bits(s3, 144, 16) * p2(-5);
  e.omega_rad = bits(s3, 160, 32) * p2(-31) * kSemiCircleRad;
  e.omega_dot_rad_s = bits(s3, 192, 24) * p2(-43) * kSemiCircleRad;
  e.idot_rad_s = bits(s3, 224, 14) * p2(-43) * kSemiCircleRad;

  int week = resolve_week_rollover(week10, approx.week());
  if (e.toe_s < tow1_s - 302400.0) ++week;  // toe in the next week (week of subframe 1 is now)
  if (e.toe_s > tow1_s + 302400.0) --week;
  e.toe = GnssTime::from_week_tow(week, e.toe_s);
  e.toc = GnssTime::from_week_tow(week, toc_s);
  e.week = e.toe.week();
  return emit(st, e, toc_s);
}

// --- Galileo I/NAV -------------------------------------------------------------------------------
bool SfrbxDecoder::decode_inav(SatId sat, std::span<const std::byte> words, GnssTime approx) {
  SfrbxSystemStats& ss = sys_stats(sat.sys);
  if (words.size() < 32) {
    ++stats_.short_payload;
    return false;
  }
  // Eight words: the even page half (bits 0-127) then the odd half (bits 128-255), as paired by
  // the receiver (OS SIS ICD 4.3.2.1).
  std::array<std::uint8_t, 32> pg{};
  for (int k = 0; k < 8; ++k) {
    setbitu(pg.data(), 32 * k, 32, le32(&words[4 * static_cast<std::size_t>(k)]));
  }
  ss.words += 2;
  const std::uint8_t* b = pg.data();
  if (bitu(b, 0, 1) != 0 || bitu(b, 128, 1) != 1) {  // even/odd flags out of order
    ++ss.parity_failures;
    return false;
  }
  // CRC-24Q over even bits 0-113 and odd bits 128-209 (196 bits), left-padded to 200 bits.
  std::array<std::uint8_t, 25> crc_in{};
  for (int i = 0; i < 114; ++i) setbitu(crc_in.data(), 4 + i, 1, bitu(b, i, 1));
  for (int i = 0; i < 82; ++i) setbitu(crc_in.data(), 118 + i, 1, bitu(b, 128 + i, 1));
  if (crc24q(crc_in.data(), crc_in.size()) != bitu(b, 210, 24)) {
    ++ss.parity_failures;
    return false;
  }
  if (bitu(b, 1, 1) != 0 || bitu(b, 129, 1) != 0) {  // alert page
    ++ss.skipped;
    return false;
  }
  const int type = static_cast<int>(bitu(b, 2, 6));
  if (type > 6) {  // almanac, reduced CED, dummy: not used
    ++ss.skipped;
    return false;
  }
  SatState& st = sats_[static_cast<std::size_t>(sat.index())];
  std::uint8_t* w = st.inav[static_cast<std::size_t>(type)].data();
  for (int i = 0; i < 112; ++i) setbitu(w, i, 1, bitu(b, 2 + i, 1));
  for (int i = 0; i < 16; ++i) setbitu(w, 112 + i, 1, bitu(b, 130 + i, 1));
  st.inav_have |= static_cast<std::uint16_t>(1u << type);

  if (type == 6) {
    UtcParams utc;
    utc.a0_s = bits(w, 6, 32) * p2(-30);
    utc.a1_s_per_s = bits(w, 38, 24) * p2(-50);
    utc.dt_ls_s = bits(w, 62, 8);
    utc.tot_s = bitu(w, 70, 8) * 3600.0;
    utc.wnt = static_cast<int>(bitu(w, 78, 8));
    utc.wn_lsf = static_cast<int>(bitu(w, 86, 8));
    utc.dn = static_cast<int>(bitu(w, 94, 3));
    utc.dt_lsf_s = bits(w, 97, 8);
    return set_utc(&galileo_utc_, utc);
  }
  if (type == 0 || (st.inav_have & 0b111110) != 0b111110) return false;

  const std::uint8_t* w1 = st.inav[1].data();
  const std::uint8_t* w2 = st.inav[2].data();
  const std::uint8_t* w3 = st.inav[3].data();
  const std::uint8_t* w4 = st.inav[4].data();
  const std::uint8_t* w5 = st.inav[5].data();
  const std::uint32_t iod = bitu(w1, 6, 10);
  if (bitu(w2, 6, 10) != iod || bitu(w3, 6, 10) != iod || bitu(w4, 6, 10) != iod) return false;
  if (static_cast<int>(bitu(w4, 16, 6)) != sat.prn) {
    ++ss.inconsistent;
    return false;
  }
  KeplerEphemeris e;
  e.sat = sat;
  e.iode = iod;
  e.toe_s = bitu(w1, 16, 14) * 60.0;
  e.m0_rad = bits(w1, 30, 32) * p2(-31) * kSemiCircleRad;
  e.e = bitu(w1, 62, 32) * p2(-33);
  e.sqrt_a = bitu(w1, 94, 32) * p2(-19);
  e.omega0_rad = bits(w2, 16, 32) * p2(-31) * kSemiCircleRad;
  e.i0_rad = bits(w2, 48, 32) * p2(-31) * kSemiCircleRad;
  e.omega_rad = bits(w2, 80, 32) * p2(-31) * kSemiCircleRad;
  e.idot_rad_s = bits(w2, 112, 14) * p2(-43) * kSemiCircleRad;
  e.omega_dot_rad_s = bits(w3, 16, 24) * p2(-43) * kSemiCircleRad;
  e.delta_n_rad_s = bits(w3, 40, 16) * p2(-43) * kSemiCircleRad;
  e.cuc_rad = bits(w3, 56, 16) * p2(-29);
  e.cus_rad = bits(w3, 72, 16) * p2(-29);
  e.crc_m = bits(w3, 88, 16) * p2(-5);
  e.crs_m = bits(w3, 104, 16) * p2(-5);
  e.sv_accuracy_m = sisa_value_m(static_cast<int>(bitu(w3, 120, 8)));
  e.cic_rad = bits(w4, 22, 16) * p2(-29);
  e.cis_rad = bits(w4, 38, 16) * p2(-29);
  const double toc_s = bitu(w4, 54, 14) * 60.0;
  e.af0_s = bits(w4, 68, 31) * p2(-34);
  e.af1 = bits(w4, 99, 21) * p2(-46);
  e.af2_per_s = bits(w4, 120, 6) * p2(-59);
  e.tgd_s[0] = bits(w5, 47, 10) * p2(-32);  // BGD E5a/E1
  e.tgd_s[1] = bits(w5, 57, 10) * p2(-32);  // BGD E5b/E1
  const std::uint32_t e5b_hs = bitu(w5, 67, 2), e1b_hs = bitu(w5, 69, 2);
  const std::uint32_t e5b_dvs = bitu(w5, 71, 1), e1b_dvs = bitu(w5, 72, 1);
  e.health = static_cast<double>(e5b_hs << 7 | e5b_dvs << 6 | e1b_hs << 1 | e1b_dvs);
  e.codes_on_l2 = 513;  // RINEX data sources: I/NAV E1-B (bit 0), clock for E5b/E1 (bit 9)

  int ref_week = 0;
  double ref_tow = 0.0;
  to_gst_week_tow(approx, &ref_week, &ref_tow);
  int week = resolve_week_modulo(static_cast<int>(bitu(w5, 73, 12)), 4096, ref_week);
  const double tow_s = bitu(w5, 85, 20);
  const double dt = e.toe_s - tow_s;  // toe relative to the word-5 time, same week assumed
  if (dt > 302400.0) --week;
  if (dt < -302400.0) ++week;
  e.toe = from_gst_week_tow(week, e.toe_s);
  e.toc = from_gst_week_tow(week, toc_s);
  e.week = e.toe.week();
  return emit(st, e, toc_s);
}

// --- BeiDou D1 (MEO/IGSO) and D2 (GEO)
// -------------------------------------------------------------
bool SfrbxDecoder::decode_bds(SatId sat, std::span<const std::byte> words, GnssTime approx) {
  SfrbxSystemStats& ss = sys_stats(sat.sys);
  if (words.size() < 40) {
    ++stats_.short_payload;
    return false;
  }
  std::array<std::uint8_t, 38> sf{};
  ss.words += 10;
  for (int k = 0; k < 10; ++k) {
    const std::uint32_t w = le32(&words[4 * static_cast<std::size_t>(k)]) & 0x3FFFFFFFu;
    if (!bds_word_ok(w, k == 0)) {
      ++ss.parity_failures;
      return false;
    }
    setbitu(sf.data(), 30 * k, 30, w);
  }
  const std::uint8_t* b = sf.data();
  if (bitu(b, 0, 11) != 0x712) {  // preamble 11100010010
    ++ss.parity_failures;
    return false;
  }
  const int fraid = static_cast<int>(bitu(b, 15, 3));
  SatState& st = sats_[static_cast<std::size_t>(sat.index())];
  const bool geo = bds_is_geo(sat.prn);
  if (!geo) {
    if (fraid < 1 || fraid > 3) {
      ++ss.skipped;  // almanac / UTC subframes 4-5
      return false;
    }
    st.bds[static_cast<std::size_t>(fraid - 1)] = sf;
    st.bds_have |= static_cast<std::uint16_t>(1u << fraid);
    bool updated = false;
    if (fraid == 1) {
      KlobucharParams ion;
      ion.alpha = {bits(b, 126, 8) * p2(-30), bits(b, 134, 8) * p2(-27), bits(b, 150, 8) * p2(-24),
                   bits(b, 158, 8) * p2(-24)};
      ion.beta = {cats(b, {{166, 6}, {180, 2}}) * p2(11), bits(b, 182, 8) * p2(14),
                  bits(b, 190, 8) * p2(16), cats(b, {{198, 4}, {210, 4}}) * p2(16)};
      updated = set_iono(&nav_.bds_iono, ion);
    }
    if ((st.bds_have & 0b1110) != 0b1110) return updated;
    const std::uint8_t* s1 = st.bds[0].data();
    const std::uint8_t* s2 = st.bds[1].data();
    const std::uint8_t* s3 = st.bds[2].data();
    const std::uint32_t sow1 = catu(s1, {{18, 8}, {30, 12}});
    const std::uint32_t sow2 = catu(s2, {{18, 8}, {30, 12}});
    const std::uint32_t sow3 = catu(s3, {{18, 8}, {30, 12}});
    if (sow2 != sow1 + 6 || sow3 != sow2 + 6) return updated;  // not one frame yet

    KeplerEphemeris e;
    e.sat = sat;
    e.health = bitu(s1, 42, 1);  // SatH1
    e.iodc = bitu(s1, 43, 5);    // AODC
    e.sv_accuracy_m = ura_value_m(static_cast<int>(bitu(s1, 48, 4)));
    const int bdt_week13 = static_cast<int>(bitu(s1, 60, 13));
    const double toc_s = catu(s1, {{73, 9}, {90, 8}}) * 8.0;
    e.tgd_s[0] = bits(s1, 98, 10) * 0.1e-9;
    e.tgd_s[1] = cats(s1, {{108, 4}, {120, 6}}) * 0.1e-9;
    e.af2_per_s = bits(s1, 214, 11) * p2(-66);
    e.af0_s = cats(s1, {{225, 7}, {240, 17}}) * p2(-33);
    e.af1 = cats(s1, {{257, 5}, {270, 17}}) * p2(-50);
    e.iode = bitu(s1, 287, 5);  // AODE
    e.delta_n_rad_s = cats(s2, {{42, 10}, {60, 6}}) * p2(-43) * kSemiCircleRad;
    e.cuc_rad = cats(s2, {{66, 16}, {90, 2}}) * p2(-31);
    e.m0_rad = cats(s2, {{92, 20}, {120, 12}}) * p2(-31) * kSemiCircleRad;
    e.e = catu(s2, {{132, 10}, {150, 22}}) * p2(-33);
    e.cus_rad = bits(s2, 180, 18) * p2(-31);
    e.crc_m = cats(s2, {{198, 4}, {210, 14}}) * p2(-6);
    e.crs_m = cats(s2, {{224, 8}, {240, 10}}) * p2(-6);
    e.sqrt_a = catu(s2, {{250, 12}, {270, 20}}) * p2(-19);
    const std::uint32_t toe_msb = bitu(s2, 290, 2);
    e.toe_s = (toe_msb << 15 | catu(s3, {{42, 10}, {60, 5}})) * 8.0;
    e.i0_rad = cats(s3, {{65, 17}, {90, 15}}) * p2(-31) * kSemiCircleRad;
    e.cic_rad = cats(s3, {{105, 7}, {120, 11}}) * p2(-31);
    e.omega_dot_rad_s = cats(s3, {{131, 11}, {150, 13}}) * p2(-43) * kSemiCircleRad;
    e.cis_rad = cats(s3, {{163, 9}, {180, 9}}) * p2(-31);
    e.idot_rad_s = cats(s3, {{189, 13}, {210, 1}}) * p2(-43) * kSemiCircleRad;
    e.omega0_rad = cats(s3, {{211, 21}, {240, 11}}) * p2(-31) * kSemiCircleRad;
    e.omega_rad = cats(s3, {{251, 11}, {270, 21}}) * p2(-31) * kSemiCircleRad;
    if (toc_s != e.toe_s) {  // the ICD's ephemeris always has toc = toe
      ++ss.inconsistent;
      return updated;
    }
    int ref_week = 0;
    double ref_sow = 0.0;
    to_bdt_week_sow(approx, &ref_week, &ref_sow);
    int week = resolve_week_modulo(bdt_week13, 8192, ref_week);
    if (e.toe_s > sow1 + 302400.0) ++week;
    if (e.toe_s < sow1 - 302400.0) --week;
    e.toe = from_bdt_week_sow(week, e.toe_s);
    e.toc = from_bdt_week_sow(week, toc_s);
    e.week = e.toe.week();
    return emit(st, e, toc_s) || updated;
  }

  // GEO (D2): the ephemeris is spread over pages 1-10 of subframe 1 (page 2 carries iono).
  if (fraid != 1) {
    ++ss.skipped;
    return false;
  }
  const int page = static_cast<int>(bitu(b, 42, 4));
  if (page < 1 || page > 10) {
    ++ss.parity_failures;
    return false;
  }
  st.bds[static_cast<std::size_t>(page - 1)] = sf;
  st.bds_have |= static_cast<std::uint16_t>(1u << page);
  constexpr std::uint16_t kNeeded = 0b11111111010;  // pages 1, 3-10
  if ((st.bds_have & kNeeded) != kNeeded) return false;
  const auto pg = [&](int n) { return st.bds[static_cast<std::size_t>(n - 1)].data(); };
  const auto sow = [&](int n) { return catu(pg(n), {{18, 8}, {30, 12}}); };
  // Page n of subframe 1 repeats every 3 s frame: pages 1, 3..10 of one ephemeris are 6 s, then
  // 3 s apart.
  if (sow(3) != sow(1) + 6) return false;
  for (int n = 4; n <= 10; ++n) {
    if (sow(n) != sow(n - 1) + 3) return false;
  }
  const std::uint8_t* p1 = pg(1);
  KeplerEphemeris e;
  e.sat = sat;
  e.health = bitu(p1, 46, 1);
  e.iodc = bitu(p1, 47, 5);
  e.sv_accuracy_m = ura_value_m(static_cast<int>(bitu(p1, 60, 4)));
  const int bdt_week13 = static_cast<int>(bitu(p1, 64, 13));
  const double toc_s = catu(p1, {{77, 5}, {90, 12}}) * 8.0;
  e.tgd_s[0] = bits(p1, 102, 10) * 0.1e-9;
  e.tgd_s[1] = bits(p1, 120, 10) * 0.1e-9;
  e.af0_s = cats(pg(3), {{100, 12}, {120, 12}}) * p2(-33);
  e.af1 = sign_extend(bitu(pg(3), 132, 4) << 18 | catu(pg(4), {{46, 6}, {60, 12}}), 22) * p2(-50);
  e.af2_per_s = cats(pg(4), {{72, 10}, {90, 1}}) * p2(-66);
  e.iode = bitu(pg(4), 91, 5);  // AODE
  e.delta_n_rad_s = bits(pg(4), 96, 16) * p2(-43) * kSemiCircleRad;
  e.cuc_rad = sign_extend(bitu(pg(4), 120, 14) << 4 | bitu(pg(5), 46, 4), 18) * p2(-31);
  e.m0_rad = cats(pg(5), {{50, 2}, {60, 22}, {90, 8}}) * p2(-31) * kSemiCircleRad;
  e.cus_rad = cats(pg(5), {{98, 14}, {120, 4}}) * p2(-31);
  e.e = (bitu(pg(5), 124, 10) << 22 | catu(pg(6), {{46, 6}, {60, 16}})) * p2(-33);
  e.sqrt_a = catu(pg(6), {{76, 6}, {90, 22}, {120, 4}}) * p2(-19);
  e.cic_rad =
      sign_extend(bitu(pg(6), 124, 10) << 8 | catu(pg(7), {{46, 6}, {60, 2}}), 18) * p2(-31);
  e.cis_rad = bits(pg(7), 62, 18) * p2(-31);
  e.toe_s = catu(pg(7), {{80, 2}, {90, 15}}) * 8.0;
  e.i0_rad =
      sign_extend(catu(pg(7), {{105, 7}, {120, 14}}) << 11 | catu(pg(8), {{46, 6}, {60, 5}}), 32) *
      p2(-31) * kSemiCircleRad;
  e.crc_m = cats(pg(8), {{65, 17}, {90, 1}}) * p2(-6);
  e.crs_m = bits(pg(8), 91, 18) * p2(-6);
  e.omega_dot_rad_s =
      sign_extend(catu(pg(8), {{109, 3}, {120, 16}}) << 5 | bitu(pg(9), 46, 5), 24) * p2(-43) *
      kSemiCircleRad;
  e.omega0_rad = cats(pg(9), {{51, 1}, {60, 22}, {90, 9}}) * p2(-31) * kSemiCircleRad;
  e.omega_rad = sign_extend(catu(pg(9), {{99, 13}, {120, 14}}) << 5 | bitu(pg(10), 46, 5), 32) *
                p2(-31) * kSemiCircleRad;
  e.idot_rad_s = cats(pg(10), {{51, 1}, {60, 13}}) * p2(-43) * kSemiCircleRad;
  if (toc_s != e.toe_s) {
    ++ss.inconsistent;
    return false;
  }
  int ref_week = 0;
  double ref_sow = 0.0;
  to_bdt_week_sow(approx, &ref_week, &ref_sow);
  int week = resolve_week_modulo(bdt_week13, 8192, ref_week);
  const double sow1 = sow(1);
  if (e.toe_s > sow1 + 302400.0) ++week;
  if (e.toe_s < sow1 - 302400.0) --week;
  e.toe = from_bdt_week_sow(week, e.toe_s);
  e.toc = from_bdt_week_sow(week, toc_s);
  e.week = e.toe.week();
  return emit(st, e, toc_s);
}

// --- GLONASS strings
// ---------------------------------------------------------------------------------
bool SfrbxDecoder::decode_glonass(SatId sat, int freq_id, std::span<const std::byte> words,
                                  GnssTime approx) {
  SfrbxSystemStats& ss = sys_stats(sat.sys);
  if (words.size() < 16) {
    ++stats_.short_payload;
    return false;
  }
  // Words 0-2 carry the 85 string bits MSB first; word 3 the receiver's superframe (bits 31-16)
  // and frame (bits 7-0) numbers, 0 when unknown.
  std::array<std::uint8_t, 11> s{};
  for (int k = 0; k < 3; ++k) {
    const std::uint32_t w = le32(&words[4 * static_cast<std::size_t>(k)]);
    setbitu(s.data(), 32 * k, k < 2 ? 32 : 21, k < 2 ? w : w >> 11);
  }
  const std::uint32_t w3 = le32(&words[12]);
  const std::uint32_t frame = (w3 >> 16) << 8 | (w3 & 0xFFu);
  ++ss.words;
  if (!glonass_string_ok(s.data())) {
    ++ss.parity_failures;
    return false;
  }
  const int m = static_cast<int>(bitu(s.data(), 1, 4));
  if (m < 1 || m > 5) {
    ++ss.skipped;  // almanac strings 6-15 (or 0)
    return false;
  }
  SatState& st = sats_[static_cast<std::size_t>(sat.index())];
  if (frame != st.glo_frame) {  // strings 1-4 of one ephemeris come from one 30 s frame
    st.glo_have = 0;
    st.glo_frame = frame;
  }
  st.glo[static_cast<std::size_t>(m - 1)] = s;
  st.glo_have |= static_cast<std::uint16_t>(1u << m);
  if (m == 5) {
    const std::uint8_t* b = s.data();
    GlonassTimeParams t;
    t.tau_c_s = bitg(b, 16, 32) * p2(-31);
    t.n4 = static_cast<int>(bitu(b, 49, 5));
    t.tau_gps_s = bitg(b, 54, 22) * p2(-30);
    t.valid = true;
    const bool changed = !glonass_time_.valid || glonass_time_.tau_c_s != t.tau_c_s ||
                         glonass_time_.tau_gps_s != t.tau_gps_s || glonass_time_.n4 != t.n4;
    glonass_time_ = t;
    if (changed) {
      ++stats_.iono_utc;
      last_update_ = SfrbxUpdate::kIonoUtc;
    }
    return changed;
  }
  if ((st.glo_have & 0b11110) != 0b11110) return false;
  const std::uint8_t* s1 = st.glo[0].data();
  const std::uint8_t* s2 = st.glo[1].data();
  const std::uint8_t* s3 = st.glo[2].data();
  const std::uint8_t* s4 = st.glo[3].data();
  if (static_cast<int>(bitu(s4, 70, 5)) != sat.prn || freq_id > 13) {
    ++ss.inconsistent;
    return false;
  }
  GlonassEphemeris g;
  g.sat = sat;
  const int tk_h = static_cast<int>(bitu(s1, 9, 5)), tk_m = static_cast<int>(bitu(s1, 14, 6));
  const int tk_s = static_cast<int>(bitu(s1, 20, 1)) * 30;
  const std::uint8_t* xyz[3] = {s1, s2, s3};
  for (std::size_t i = 0; i < 3; ++i) {
    g.vel_m_s[i] = bitg(xyz[i], 21, 24) * p2(-20) * 1e3;
    g.acc_m_s2[i] = bitg(xyz[i], 45, 5) * p2(-30) * 1e3;
    g.pos_m[i] = bitg(xyz[i], 50, 27) * p2(-11) * 1e3;
  }
  g.health = static_cast<int>(bitu(s2, 5, 1));  // Bn MSB: the health flag RINEX carries
  const int tb = static_cast<int>(bitu(s2, 9, 7));
  g.gamma_n = bitg(s3, 6, 11) * p2(-40);
  g.tau_n_s = -bitg(s4, 5, 22) * p2(-30);  // RINEX "SV clock bias" = -TauN
  g.age_days = static_cast<int>(bitu(s4, 32, 5));
  g.freq_channel = freq_id - 7;

  // tk and tb are Moscow time (UTC(SU) + 3 h) of a day the strings do not name: take the day of
  // the reference time, within +-12 h (RTKLIB does the same with the receiver time).
  const std::int64_t ref_utc_ns = gpst_to_utc_ns(approx);
  constexpr std::int64_t kDayNs = 86400 * kNsPerSecond;
  std::int64_t day0_ns = ref_utc_ns - ref_utc_ns % kDayNs;
  if (ref_utc_ns % kDayNs < 0) day0_ns -= kDayNs;
  const double tod_s = static_cast<double>(ref_utc_ns - day0_ns) * 1e-9;
  const auto near_tod = [&](double t_s) {
    if (t_s < tod_s - 43200.0) t_s += 86400.0;
    if (t_s > tod_s + 43200.0) t_s -= 86400.0;
    return t_s;
  };
  const double tof_s = near_tod(tk_h * 3600.0 + tk_m * 60.0 + tk_s - 10800.0);
  const double toe_s = near_tod(tb * 900.0 - 10800.0);
  g.tof_s = std::fmod(tof_s, 86400.0);
  if (g.tof_s < 0.0) g.tof_s += 86400.0;
  g.toe = utc_ns_to_gpst(day0_ns + static_cast<std::int64_t>(std::llround(toe_s)) * kNsPerSecond);

  if (st.has_last && st.last_toe_ns == g.toe.ns) return false;
  st.has_last = true;
  st.last_toe_ns = g.toe.ns;
  nav_.glonass.push_back(g);
  ++ss.ephemerides;
  last_update_ = SfrbxUpdate::kGlonass;
  return true;
}

}  // namespace canyon
