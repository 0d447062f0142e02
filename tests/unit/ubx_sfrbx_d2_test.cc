// BeiDou D2 (GEO) RXM-SFRBX decoding from a test vector: a real GEO broadcast ephemeris (the HKSC
// station's nav file) encoded into D2 subframe-1 pages 1-10 per the BDS B1I ICD and decoded back.
//
// No log in shared/data carries GEO SFRBX (the two F9P logs hold BeiDou PRN 6-43 only), so the
// vector is built here. What makes it a test and not a mirror of the decoder:
//  - the encoder is written from the ICD's field order and widths (BDS-SIS-ICD-B1I, D2 subframe 1
//    pages 1-10; the same sequence as globsky/SignalSim's independent D2 encoder), appending
//    fields to the information bits and skipping the parity bits, never from the decoder's bit
//    offsets;
//  - the values are another receiver's decode of the real D2 broadcast (Leica Spider, HKSC), so
//    every field must land back on the station's value, on the ICD's grid, to a thousandth of
//    its LSB; a wrong offset, width, sign or scale shows as a gross error;
//  - the satellite position and clock from the decoded ephemeris (GEO rotation) must equal those
//    from the station's record.
// Limits: the BCH(15,11) parity is generated here from the ICD's g(x) = x^4 + x + 1, so the
// parity check is only tested for self-consistency and for rejecting a flipped bit; the u-blox
// word layout (de-interleaved, parity in the low bits) is the one the D1 path decodes from real
// logs, not seen here for D2; the station prints AODE/AODC 0, so the test sets its own values.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <vector>

#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "drivers/ubx/sfrbx.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

constexpr char kNav[] = "ubx_f9p_hk_polyu_2024/hksc269h.24f";
constexpr double kPi = 3.1415926535898;  // the ICD's semicircle

// BCH(15,11) parity of 11 information bits (systematic, g(x) = x^4 + x + 1).
std::uint32_t bch_parity(std::uint32_t info11) {
  std::uint32_t r = info11 << 4;
  for (int i = 14; i >= 4; --i) {
    if ((r >> i) & 1u) r ^= 0x13u << (i - 4);
  }
  return r & 0xFu;
}

// One D2 subframe-1 page: information bits appended in transmission order, then packed into the
// ten 30-bit words u-blox delivers (word 1: 26 information bits and 4 parity bits over its last
// 11; words 2-10: 11 + 11 information bits, then the two 4-bit parities).
class D2Page {
 public:
  D2Page(std::uint32_t sow, int page) {
    put(0x712, 11);  // preamble 11100010010
    put(0, 4);       // Rev
    put(1, 3);       // FraID: subframe 1
    put(sow >> 12, 8);
    put(sow & 0xFFF, 12);
    put(static_cast<std::uint64_t>(page), 4);  // Pnum
  }
  void put(std::uint64_t value, int bits) {
    for (int i = bits - 1; i >= 0; --i) info_.push_back(((value >> i) & 1u) != 0);
  }
  void put_signed(std::int64_t value, int bits) {
    put(static_cast<std::uint64_t>(value) & ((std::uint64_t{1} << bits) - 1), bits);
  }
  std::array<std::uint32_t, 10> words() const {
    std::vector<bool> b = info_;
    EXPECT_LE(b.size(), 224u);  // 26 + 9 x 22 information bits per subframe
    b.resize(224, false);       // reserved bits
    const auto take = [&](int from, int n) {
      std::uint32_t v = 0;
      for (int i = 0; i < n; ++i) v = v << 1 | (b[static_cast<std::size_t>(from + i)] ? 1u : 0u);
      return v;
    };
    std::array<std::uint32_t, 10> w{};
    w[0] = take(0, 26) << 4 | bch_parity(take(15, 11));
    for (int k = 1; k < 10; ++k) {
      const std::uint32_t i1 = take(26 + 22 * (k - 1), 11), i2 = take(37 + 22 * (k - 1), 11);
      w[static_cast<std::size_t>(k)] = i1 << 19 | i2 << 8 | bch_parity(i1) << 4 | bch_parity(i2);
    }
    return w;
  }

 private:
  std::vector<bool> info_;
};

// RXM-SFRBX payload: gnssId 3, svId, sigId 1 (B1I D2), freqId, numWords 10, chn, version 2.
std::vector<std::byte> sfrbx_payload(int prn, const std::array<std::uint32_t, 10>& words) {
  std::vector<std::byte> p(8 + 40);
  p[0] = std::byte{3};
  p[1] = static_cast<std::byte>(prn);
  p[2] = std::byte{1};
  p[4] = std::byte{10};
  p[6] = std::byte{2};
  for (std::size_t k = 0; k < 10; ++k) std::memcpy(&p[8 + 4 * k], &words[k], 4);  // U4, LE host
  return p;
}

// Spider 7.5 keeps the rates (delta n, OMEGAdot, IDOT) and TGDs in single precision before
// printing them (see ubx_sfrbx_test): 2^-23 relative.
constexpr double kFloatKept = 0x1p-23;

// An ICD field from a broadcast value: the integer the satellite sent. The station's value must
// lie on the field's grid (to a thousandth of an LSB, or its float rounding), or the scale is
// wrong.
std::int64_t field(double value, double lsb, const char* name, double rel = 0.0) {
  const double q = value / lsb;
  const double r = std::nearbyint(q);
  EXPECT_NEAR(q, r, 1e-3 + rel * std::fabs(q))
      << name << " = " << value << " is not a multiple of " << lsb;
  return static_cast<std::int64_t>(r);
}

struct Encoded {
  std::vector<std::vector<std::byte>> pages;  // pages 1-10 in transmission order
  GnssTime first_page_gpst;
};

// Test-chosen bookkeeping fields (the station prints 0 for AODE and AODC).
constexpr int kAode = 23, kAodc = 17, kUrai = 3;

Encoded encode_d2(const KeplerEphemeris& e, std::uint32_t sow1) {
  int week = 0;
  double toe_sow = 0.0, toc_sow = 0.0;
  to_bdt_week_sow(e.toe, &week, &toe_sow);
  int toc_week = 0;
  to_bdt_week_sow(e.toc, &toc_week, &toc_sow);
  const std::int64_t toc = field(toc_sow, 8.0, "toc");
  const std::int64_t toe = field(toe_sow, 8.0, "toe");
  const std::int64_t tgd1 = field(e.tgd_s[0], 1e-10, "TGD1", kFloatKept);
  const std::int64_t tgd2 = field(e.tgd_s[1], 1e-10, "TGD2", kFloatKept);
  const std::int64_t a0 = field(e.af0_s, std::ldexp(1.0, -33), "a0");
  const std::int64_t a1 = field(e.af1, std::ldexp(1.0, -50), "a1");
  const std::int64_t a2 = field(e.af2_per_s, std::ldexp(1.0, -66), "a2");
  const std::int64_t dn = field(e.delta_n_rad_s / kPi, std::ldexp(1.0, -43), "dn", kFloatKept);
  const std::int64_t cuc = field(e.cuc_rad, std::ldexp(1.0, -31), "Cuc");
  const std::int64_t m0 = field(e.m0_rad / kPi, std::ldexp(1.0, -31), "M0");
  const std::int64_t cus = field(e.cus_rad, std::ldexp(1.0, -31), "Cus");
  const std::int64_t ecc = field(e.e, std::ldexp(1.0, -33), "e");
  const std::int64_t sqrt_a = field(e.sqrt_a, std::ldexp(1.0, -19), "sqrtA");
  const std::int64_t cic = field(e.cic_rad, std::ldexp(1.0, -31), "Cic");
  const std::int64_t cis = field(e.cis_rad, std::ldexp(1.0, -31), "Cis");
  const std::int64_t i0 = field(e.i0_rad / kPi, std::ldexp(1.0, -31), "i0");
  const std::int64_t crc = field(e.crc_m, std::ldexp(1.0, -6), "Crc");
  const std::int64_t crs = field(e.crs_m, std::ldexp(1.0, -6), "Crs");
  const std::int64_t omega_dot =
      field(e.omega_dot_rad_s / kPi, std::ldexp(1.0, -43), "OMEGAdot", kFloatKept);
  const std::int64_t omega0 = field(e.omega0_rad / kPi, std::ldexp(1.0, -31), "OMEGA0");
  const std::int64_t omega = field(e.omega_rad / kPi, std::ldexp(1.0, -31), "omega");
  const std::int64_t idot = field(e.idot_rad_s / kPi, std::ldexp(1.0, -43), "IDOT", kFloatKept);
  // Splits a two's-complement field of `bits` into its most significant `msb` bits and the rest.
  const auto hi = [](std::int64_t v, int bits, int msb) {
    return (static_cast<std::uint64_t>(v) & ((std::uint64_t{1} << bits) - 1)) >> (bits - msb);
  };
  const auto lo = [](std::int64_t v, int n) {
    return static_cast<std::uint64_t>(v) & ((std::uint64_t{1} << n) - 1);
  };

  Encoded out;
  for (int n = 1; n <= 10; ++n) {
    D2Page p(sow1 + 3u * static_cast<std::uint32_t>(n - 1), n);
    switch (n) {
      case 1:  // SatH1 1, AODC 5, URAI 4, WN 13, toc 17, TGD1 10, TGD2 10
        p.put(static_cast<std::uint64_t>(e.health), 1);
        p.put(kAodc, 5);
        p.put(kUrai, 4);
        p.put(static_cast<std::uint64_t>(week), 13);
        p.put(static_cast<std::uint64_t>(toc), 17);
        p.put_signed(tgd1, 10);
        p.put_signed(tgd2, 10);
        break;
      case 2:  // alpha0-3, beta0-3 (8 bits each): not broadcast values here, zeros
        p.put(0, 64);
        break;
      case 3:  // Rev 6 + 22 + 10, a0 24, a1 MSB 4
        p.put(0, 38);
        p.put_signed(a0, 24);
        p.put(hi(a1, 22, 4), 4);
        break;
      case 4:  // a1 LSB 18, a2 11, AODE 5, dn 16, Cuc MSB 14
        p.put(lo(a1, 18), 18);
        p.put_signed(a2, 11);
        p.put(kAode, 5);
        p.put_signed(dn, 16);
        p.put(hi(cuc, 18, 14), 14);
        break;
      case 5:  // Cuc LSB 4, M0 32, Cus 18, e MSB 10
        p.put(lo(cuc, 4), 4);
        p.put_signed(m0, 32);
        p.put_signed(cus, 18);
        p.put(hi(ecc, 32, 10), 10);
        break;
      case 6:  // e LSB 22, sqrtA 32, Cic MSB 10
        p.put(lo(ecc, 22), 22);
        p.put(static_cast<std::uint64_t>(sqrt_a), 32);
        p.put(hi(cic, 18, 10), 10);
        break;
      case 7:  // Cic LSB 8, Cis 18, toe 17, i0 MSB 21
        p.put(lo(cic, 8), 8);
        p.put_signed(cis, 18);
        p.put(static_cast<std::uint64_t>(toe), 17);
        p.put(hi(i0, 32, 21), 21);
        break;
      case 8:  // i0 LSB 11, Crc 18, Crs 18, OMEGAdot MSB 19
        p.put(lo(i0, 11), 11);
        p.put_signed(crc, 18);
        p.put_signed(crs, 18);
        p.put(hi(omega_dot, 24, 19), 19);
        break;
      case 9:  // OMEGAdot LSB 5, OMEGA0 32, omega MSB 27
        p.put(lo(omega_dot, 5), 5);
        p.put_signed(omega0, 32);
        p.put(hi(omega, 32, 27), 27);
        break;
      case 10:  // omega LSB 5, IDOT 14
        p.put(lo(omega, 5), 5);
        p.put_signed(idot, 14);
        break;
    }
    out.pages.push_back(sfrbx_payload(e.sat.prn, p.words()));
  }
  out.first_page_gpst = from_bdt_week_sow(week, sow1);
  return out;
}

// The station's GEO records (C01-C05, C59-C63) from its BeiDou nav file.
std::vector<KeplerEphemeris> geo_records() {
  std::vector<KeplerEphemeris> out;
  const Result<std::string> text = read_file(testing::shared_data(kNav));
  EXPECT_TRUE(text.ok());
  if (!text.ok()) return out;
  const Result<NavData> nav = parse_rinex_nav(*text, kNav);
  EXPECT_TRUE(nav.ok()) << nav.error().message;
  if (!nav.ok()) return out;
  for (const KeplerEphemeris& e : nav->kepler) {
    if (e.sat.sys == Constellation::kBeidou && (e.sat.prn <= 5 || e.sat.prn >= 59)) {
      out.push_back(e);
    }
  }
  return out;
}

// Feeds the pages (each with the GPST of its own transmission).
void feed(SfrbxDecoder* d, const Encoded& enc, int skip_page = 0) {
  for (std::size_t k = 0; k < enc.pages.size(); ++k) {
    if (static_cast<int>(k) + 1 == skip_page) continue;
    d->decode(enc.pages[k], enc.first_page_gpst.plus_s(3.0 * static_cast<double>(k)));
  }
}

std::uint32_t sow_before_toe(const KeplerEphemeris& e) {
  int week = 0;
  double toe_sow = 0.0;
  to_bdt_week_sow(e.toe, &week, &toe_sow);
  return static_cast<std::uint32_t>(toe_sow) - 1800u;  // broadcast half an hour before toe
}

TEST(UbxSfrbxD2, GeoEphemerisRoundTripsThroughTheIcdLayout) {
  CANYON_REQUIRE_SHARED(kNav);
  const std::vector<KeplerEphemeris> geos = geo_records();
  ASSERT_GE(geos.size(), 5u);  // C01-C05 at 06:00 and 07:00
  for (const KeplerEphemeris& r : geos) {
    SCOPED_TRACE(r.sat.to_string());
    const Encoded enc = encode_d2(r, sow_before_toe(r));
    SfrbxDecoder d;
    feed(&d, enc);
    ASSERT_EQ(d.nav().kepler.size(), 1u);
    EXPECT_EQ(d.stats().of(Constellation::kBeidou).parity_failures, 0u);
    const KeplerEphemeris& e = d.nav().kepler.front();
    EXPECT_EQ(e.sat, r.sat);
    EXPECT_EQ(e.toe.ns, r.toe.ns);
    EXPECT_EQ(e.toc.ns, r.toc.ns);
    EXPECT_EQ(e.week, r.week);
    EXPECT_EQ(e.iode, kAode);
    EXPECT_EQ(e.iodc, kAodc);
    EXPECT_EQ(e.health, r.health);
    EXPECT_EQ(e.sv_accuracy_m, 5.7);  // URAI 3 (ICD table)
    // Within a thousandth of each field's LSB of the station's value (plus its print rounding).
    const auto near = [](double got, double want, double lsb, const char* name, double rel = 0.0) {
      EXPECT_NEAR(got, want, 1e-3 * lsb + std::max(1e-12, rel) * std::fabs(want)) << name;
    };
    near(e.tgd_s[0], r.tgd_s[0], 1e-10, "TGD1", kFloatKept);
    near(e.tgd_s[1], r.tgd_s[1], 1e-10, "TGD2", kFloatKept);
    near(e.af0_s, r.af0_s, std::ldexp(1.0, -33), "a0");
    near(e.af1, r.af1, std::ldexp(1.0, -50), "a1");
    near(e.af2_per_s, r.af2_per_s, std::ldexp(1.0, -66), "a2");
    near(e.delta_n_rad_s, r.delta_n_rad_s, kPi * std::ldexp(1.0, -43), "dn", kFloatKept);
    near(e.cuc_rad, r.cuc_rad, std::ldexp(1.0, -31), "Cuc");
    near(e.m0_rad, r.m0_rad, kPi * std::ldexp(1.0, -31), "M0");
    near(e.cus_rad, r.cus_rad, std::ldexp(1.0, -31), "Cus");
    near(e.e, r.e, std::ldexp(1.0, -33), "e");
    near(e.sqrt_a, r.sqrt_a, std::ldexp(1.0, -19), "sqrtA");
    near(e.cic_rad, r.cic_rad, std::ldexp(1.0, -31), "Cic");
    near(e.cis_rad, r.cis_rad, std::ldexp(1.0, -31), "Cis");
    near(e.toe_s, r.toe_s, 8.0, "toe");
    near(e.i0_rad, r.i0_rad, kPi * std::ldexp(1.0, -31), "i0");
    near(e.crc_m, r.crc_m, std::ldexp(1.0, -6), "Crc");
    near(e.crs_m, r.crs_m, std::ldexp(1.0, -6), "Crs");
    near(e.omega_dot_rad_s, r.omega_dot_rad_s, kPi * std::ldexp(1.0, -43), "OMEGAdot", kFloatKept);
    near(e.omega0_rad, r.omega0_rad, kPi * std::ldexp(1.0, -31), "OMEGA0");
    near(e.omega_rad, r.omega_rad, kPi * std::ldexp(1.0, -31), "omega");
    near(e.idot_rad_s, r.idot_rad_s, kPi * std::ldexp(1.0, -43), "IDOT", kFloatKept);

    // Position (GEO rotation) and clock over +-1 h about toe, decoded against the station's.
    NavData mine, theirs;
    mine.kepler.push_back(e);
    theirs.kepler.push_back(r);
    mine.kepler.back().iode = theirs.kepler.back().iode;  // same key for the store's selection
    const EphemerisStore a(mine), b(theirs);
    for (double dt = -3600.0; dt <= 3600.0; dt += 600.0) {
      const GnssTime t = r.toe.plus_s(dt);
      const std::optional<SatState> sa = a.compute(r.sat, t), sb = b.compute(r.sat, t);
      ASSERT_TRUE(sa && sb) << dt;
      EXPECT_LT((sa->pos_m - sb->pos_m).norm(), 1e-3) << dt;
      EXPECT_NEAR(sa->clock_bias_s, sb->clock_bias_s, 1e-12) << dt;
      EXPECT_GT(sa->pos_m.norm(), 4.2e7);  // geostationary radius
    }
  }
}

TEST(UbxSfrbxD2, FlippedBitIsRejectedAndThePageRetransmissionCompletesIt) {
  CANYON_REQUIRE_SHARED(kNav);
  const std::vector<KeplerEphemeris> geos = geo_records();
  ASSERT_FALSE(geos.empty());
  const Encoded enc = encode_d2(geos.front(), sow_before_toe(geos.front()));
  SfrbxDecoder d;
  for (std::size_t k = 0; k < enc.pages.size(); ++k) {
    std::vector<std::byte> p = enc.pages[k];
    if (k == 5) p[8 + 4 * 4] ^= std::byte{0x40};  // page 6, word 5, an information bit
    d.decode(p, enc.first_page_gpst.plus_s(3.0 * static_cast<double>(k)));
  }
  EXPECT_EQ(d.stats().of(Constellation::kBeidou).parity_failures, 1u);
  EXPECT_TRUE(d.nav().kepler.empty());
  // Subframe 1 repeats every 30 s: the next cycle brings a clean page 6 and the set completes.
  const Encoded next = encode_d2(geos.front(), sow_before_toe(geos.front()) + 30u);
  feed(&d, next);
  EXPECT_EQ(d.nav().kepler.size(), 1u);
}

TEST(UbxSfrbxD2, PagesFromDifferentCyclesDoNotMakeAnEphemeris) {
  CANYON_REQUIRE_SHARED(kNav);
  const std::vector<KeplerEphemeris> geos = geo_records();
  ASSERT_FALSE(geos.empty());
  const std::uint32_t sow1 = sow_before_toe(geos.front());
  const Encoded enc = encode_d2(geos.front(), sow1);
  const Encoded later = encode_d2(geos.front(), sow1 + 60u);
  SfrbxDecoder d;
  feed(&d, enc, /*skip_page=*/7);
  // Page 7 two cycles later: its SOW breaks the 3 s sequence of the others.
  d.decode(later.pages[6], later.first_page_gpst.plus_s(18.0));
  EXPECT_TRUE(d.nav().kepler.empty());
  EXPECT_EQ(d.stats().of(Constellation::kBeidou).parity_failures, 0u);
}

}  // namespace
}  // namespace canyon
