// RTCM 3 framing, message decoding, time resolution and MSM -> ObsEpoch, on hand-built bytes.
#include "drivers/rtcm3/rtcm3_parser.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "drivers/rtcm3/http_chunked.h"
#include "drivers/rtcm3/ntrip_client.h"
#include "drivers/rtcm3/rtcm3_bits.h"
#include "drivers/rtcm3/rtcm3_signals.h"

namespace canyon::rtcm3 {
namespace {

constexpr double kC = 299'792'458.0;

// The 1005 example of RTCM 10403.3 (station 2003, ARP 1114104.5999, -4850729.7108,
// 3975521.4643 m), complete with its CRC-24Q 0x360B98.
const std::vector<std::uint8_t> kExample1005 = {
    0xD3, 0x00, 0x13, 0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98, 0x0E, 0xDE, 0xEF, 0x34,
    0xB4, 0xBD, 0x62, 0xAC, 0x09, 0x41, 0x98, 0x6F, 0x33, 0x36, 0x0B, 0x98};

std::span<const std::byte> as_bytes(const std::vector<std::uint8_t>& v) {
  return std::as_bytes(std::span<const std::uint8_t>(v));
}

// MSB-first bit writer to build messages field by field from the standard's tables.
class BitWriter {
 public:
  void put(std::uint64_t v, int len) {
    for (int k = len - 1; k >= 0; --k) bits_.push_back(((v >> k) & 1) != 0);
  }
  void put_signed(std::int64_t v, int len) { put(static_cast<std::uint64_t>(v), len); }
  // Payload bytes padded with zero bits, wrapped into a frame with preamble, length and CRC.
  std::vector<std::uint8_t> frame() const {
    std::vector<std::uint8_t> payload((bits_.size() + 7) / 8, 0);
    for (std::size_t i = 0; i < bits_.size(); ++i) {
      if (bits_[i]) payload[i / 8] |= static_cast<std::uint8_t>(0x80 >> (i % 8));
    }
    std::vector<std::uint8_t> f = {0xD3, static_cast<std::uint8_t>(payload.size() >> 8),
                                   static_cast<std::uint8_t>(payload.size() & 0xFF)};
    f.insert(f.end(), payload.begin(), payload.end());
    const std::uint32_t crc = crc24q(f);
    f.push_back(static_cast<std::uint8_t>(crc >> 16));
    f.push_back(static_cast<std::uint8_t>(crc >> 8));
    f.push_back(static_cast<std::uint8_t>(crc));
    return f;
  }

 private:
  std::vector<bool> bits_;
};

struct Collector : Sink {
  std::vector<MsmMessage> msm;
  std::vector<ObsEpoch> epochs;
  std::vector<StationArp> stations;
  std::vector<GlonassBiases> biases;
  std::vector<int> other;
  void on_msm(const MsmMessage& m) override { msm.push_back(m); }
  void on_epoch(const ObsEpoch& e) override { epochs.push_back(e); }
  void on_station(const StationArp& s) override { stations.push_back(s); }
  void on_glonass_biases(const GlonassBiases& b) override { biases.push_back(b); }
  void on_other(int type, std::span<const std::uint8_t>) override { other.push_back(type); }
};

TEST(Rtcm3Crc, StandardExample) {
  EXPECT_EQ(crc24q(std::span<const std::uint8_t>(kExample1005.data(), kExample1005.size() - 3)),
            0x360B98u);
  EXPECT_EQ(crc24q({}), 0u);
}

TEST(Rtcm3Parser, DecodesStandard1005Example) {
  Collector c;
  Parser p(&c);
  p.feed(as_bytes(kExample1005));
  ASSERT_EQ(c.stations.size(), 1u);
  const StationArp& s = c.stations[0];
  EXPECT_EQ(s.message_type, 1005);
  EXPECT_EQ(s.station_id, 2003);
  EXPECT_NEAR(s.ecef_m[0], 1114104.5999, 1e-6);
  EXPECT_NEAR(s.ecef_m[1], -4850729.7108, 1e-6);
  EXPECT_NEAR(s.ecef_m[2], 3975521.4643, 1e-6);
  EXPECT_EQ(p.stats().frames, 1u);
  EXPECT_EQ(p.stats().decoded, 1u);
  EXPECT_EQ(p.stats().bytes, kExample1005.size());
}

TEST(Rtcm3Framer, ResyncsOnGarbageBadCrcAndKeepsTruncatedTail) {
  std::vector<std::uint8_t> in = {0x00, 0xD3, 0x00, 0x05, 0xD3, 0xFF};  // fake header inside
  in.insert(in.end(), kExample1005.begin(), kExample1005.end());
  std::vector<std::uint8_t> bad = kExample1005;
  bad[10] ^= 0x04;  // one flipped payload bit
  in.insert(in.end(), bad.begin(), bad.end());
  in.insert(in.end(), kExample1005.begin(), kExample1005.end());
  // The bad frame's payload holds "D3 02 02": a plausible header declaring 514 bytes, which
  // holds back what follows until that many bytes arrived and its CRC failed too.
  in.insert(in.end(), 600, 0x00);
  in.insert(in.end(), kExample1005.begin(), kExample1005.end());
  in.insert(in.end(), kExample1005.begin(), kExample1005.begin() + 12);  // truncated last frame
  for (std::size_t piece : {std::size_t{1}, std::size_t{7}, in.size()}) {
    Collector c;
    Parser p(&c);
    for (std::size_t pos = 0; pos < in.size(); pos += piece) {
      p.feed(std::as_bytes(
          std::span<const std::uint8_t>(in.data() + pos, std::min(piece, in.size() - pos))));
    }
    EXPECT_EQ(c.stations.size(), 3u) << "piece " << piece;
    EXPECT_EQ(p.stats().frames, 3u);
    // The fake header at the start, the corrupted frame, the false header inside it.
    EXPECT_EQ(p.stats().bad_checksum, 3u);
    EXPECT_GE(p.stats().resyncs, 2u);
    EXPECT_EQ(p.pending_bytes(), 12u);
    EXPECT_EQ(p.stats().bytes, in.size());
  }
}

TEST(Rtcm3Parser, CountsUnknownAndShortMessages) {
  BitWriter w;
  w.put(1013, 12);  // system parameters: framed but not decoded here
  w.put(0, 60);
  BitWriter s;
  s.put(1005, 12);
  s.put(2003, 12);  // then the message ends: far too short for a 1005
  Collector c;
  Parser p(&c);
  p.feed(as_bytes(w.frame()));
  p.feed(as_bytes(s.frame()));
  EXPECT_EQ(p.stats().unknown, 1u);
  EXPECT_EQ(p.stats().short_payload, 1u);
  ASSERT_EQ(c.other.size(), 1u);
  EXPECT_EQ(c.other[0], 1013);
  EXPECT_TRUE(c.stations.empty());
}

TEST(Rtcm3Time, GpsTowResolvesAcrossTheWeek) {
  const GnssTime ref = GnssTime::from_week_tow(2384, 604790.0);
  EXPECT_EQ(resolve_gps_tow_ms(ref, 5000), GnssTime::from_week_tow(2385, 5.0));
  EXPECT_EQ(resolve_gps_tow_ms(ref, 604799000), GnssTime::from_week_tow(2384, 604799.0));
  const GnssTime ref2 = GnssTime::from_week_tow(2385, 3.0);
  EXPECT_EQ(resolve_gps_tow_ms(ref2, 604795000), GnssTime::from_week_tow(2384, 604795.0));
}

TEST(Rtcm3Time, BeidouAndGlonassEpochsMapToGpst) {
  // 2025-09-16 02:00:54.006 GPST: BDT is 14 s behind; GLONASST = UTC + 3 h = GPST - 18 s + 3 h.
  const GnssTime t = GnssTime::from_week_tow(2384, 180054.006);
  const GnssTime approx = GnssTime::from_week_tow(2384, 172800.0);
  EXPECT_EQ(resolve_bdt_tow_ms(approx, 180040006), t);
  const std::uint32_t glo_tod_ms = ((5 * 60 + 0) * 60 + 36) * 1000 + 6;  // 05:00:36.006
  EXPECT_EQ(resolve_glonass_tod_ms(approx, glo_tod_ms), t);
  // Across the GLONASS day: GPST 20:59:50 is GLONASST 23:59:32; tod 0.1 s is the next day,
  // UTC 21:00:00.1 = GPST 21:00:18.1.
  const GnssTime late = from_calendar(CalendarTime{2025, 9, 16, 20, 59, 50.0}, TimeSystem::kGpst);
  EXPECT_EQ(resolve_glonass_tod_ms(late, 100),
            from_calendar(CalendarTime{2025, 9, 16, 21, 0, 18.1}, TimeSystem::kGpst));
}

TEST(Rtcm3LockTime, IndicatorTables) {
  // DF402: 0 -> < 32 ms, k -> 2^(k+4) ms. DF407: piecewise, table 3.5-75.
  EXPECT_EQ(lock_time_ms_df402(0), 0u);
  EXPECT_EQ(lock_time_ms_df402(1), 32u);
  EXPECT_EQ(lock_time_ms_df402(15), 524288u);
  EXPECT_EQ(lock_time_ms_df407(63), 63u);
  EXPECT_EQ(lock_time_ms_df407(64), 64u);
  EXPECT_EQ(lock_time_ms_df407(95), 126u);  // 2 i - 64
  EXPECT_EQ(lock_time_ms_df407(96), 128u);  // 4 i - 256
  EXPECT_EQ(lock_time_ms_df407(100), 144u);
  EXPECT_EQ(lock_time_ms_df407(703), 66060288u);  // 1048576 i - 671088640
  EXPECT_EQ(lock_time_ms_df407(704), 67108864u);
}

TEST(Rtcm3Signals, TablesMatchRinexCodes) {
  EXPECT_EQ(msm_signal_code(Constellation::kGps, 2), "1C");
  EXPECT_EQ(msm_signal_code(Constellation::kGps, 16), "2L");
  EXPECT_EQ(msm_signal_code(Constellation::kGlonass, 8), "2C");
  EXPECT_EQ(msm_signal_code(Constellation::kGalileo, 15), "7Q");
  EXPECT_EQ(msm_signal_code(Constellation::kBeidou, 2), "2I");  // B1I
  EXPECT_EQ(msm_signal_code(Constellation::kQzss, 16), "2L");
  EXPECT_EQ(msm_signal_code(Constellation::kGps, 1), "");
  EXPECT_EQ(msm_satellite(Constellation::kQzss, 3)->prn, 3);    // id 3 = PRN 195 = J03
  EXPECT_EQ(msm_satellite(Constellation::kSbas, 18)->prn, 37);  // PRN 137 = S37
  EXPECT_DOUBLE_EQ(carrier_frequency_hz(Constellation::kGlonass, 1, -7), 1598.0625e6);
}

// One MSM7 built from RTCM 10403.3 table 3.5-78: GPS sat 5 with signals 2 (1C) and 16 (2L),
// the second cell carrying the "invalid" markers.
std::vector<std::uint8_t> gps_msm7(bool multiple_message, std::uint32_t tow_ms = 180054006,
                                   unsigned lock_indicator = 100) {
  BitWriter w;
  w.put(1077, 12);
  w.put(2003, 12);    // DF003
  w.put(tow_ms, 30);  // DF004 GPS epoch time, ms
  w.put(multiple_message ? 1 : 0, 1);
  w.put(0, 3);                                      // IODS
  w.put(0, 7);                                      // reserved
  w.put(0, 2);                                      // clock steering
  w.put(0, 2);                                      // external clock
  w.put(0, 1);                                      // smoothing
  w.put(0, 3);                                      // smoothing interval
  w.put(std::uint64_t{1} << (64 - 5), 64);          // satellite mask: sat 5
  w.put((1u << (32 - 2)) | (1u << (32 - 16)), 32);  // signal mask: 2, 16
  w.put(0b11, 2);                                   // cell mask
  w.put(70, 8);                                     // DF397 rough range, ms
  w.put(0, 4);                                      // extended info
  w.put(512, 10);                                   // DF398, 1/1024 ms
  w.put_signed(-500, 14);                           // DF399 rough phase-range rate, m/s
  w.put_signed(1000, 20);                           // DF405 fine pseudorange, 2^-29 ms
  w.put_signed(-524288, 20);
  w.put_signed(-2000, 24);  // DF406 fine phase range, 2^-31 ms
  w.put_signed(-8388608, 24);
  w.put(lock_indicator, 10);  // DF407 lock time indicator (100: 144 ms)
  w.put(704, 10);
  w.put(1, 1);  // DF420 half-cycle ambiguity
  w.put(0, 1);
  w.put(700, 10);  // DF408 CNR, 2^-4 dB-Hz
  w.put(0, 10);
  w.put_signed(1234, 15);  // DF404 fine phase-range rate, 0.0001 m/s
  w.put_signed(-16384, 15);
  return w.frame();
}

TEST(Rtcm3Msm, Msm7FieldsAndObsEpoch) {
  Collector c;
  Parser p(&c);
  p.set_approx_time(GnssTime::from_week_tow(2384, 172800.0));
  p.feed(as_bytes(gps_msm7(false)));
  ASSERT_EQ(c.msm.size(), 1u);
  const MsmMessage& m = c.msm[0];
  EXPECT_EQ(m.header.station_id, 2003);
  EXPECT_EQ(m.header.epoch_time_ms, 180054006u);
  ASSERT_EQ(m.n_sats, 1);
  ASSERT_EQ(m.n_cells, 2);
  const double rough_ms = 70.0 + 512.0 / 1024.0;
  EXPECT_DOUBLE_EQ(m.cells[0].pseudorange_m,
                   (rough_ms + 1000.0 * std::ldexp(1.0, -29)) * kC * 1e-3);
  EXPECT_DOUBLE_EQ(m.cells[0].phase_range_m,
                   (rough_ms - 2000.0 * std::ldexp(1.0, -31)) * kC * 1e-3);
  EXPECT_DOUBLE_EQ(m.cells[0].phase_range_rate_m_s, -500.0 + 0.1234);
  EXPECT_EQ(m.cells[0].lock_time_ms, 144u);
  EXPECT_TRUE(m.cells[0].half_cycle_ambiguity);
  EXPECT_DOUBLE_EQ(m.cells[0].cnr_dbhz, 43.75);
  EXPECT_TRUE(std::isnan(m.cells[1].pseudorange_m));
  EXPECT_TRUE(std::isnan(m.cells[1].phase_range_m));
  EXPECT_TRUE(std::isnan(m.cells[1].phase_range_rate_m_s));
  EXPECT_EQ(m.cells[1].lock_time_ms, 67108864u);

  ASSERT_EQ(c.epochs.size(), 1u);
  const ObsEpoch& e = c.epochs[0];
  EXPECT_EQ(e.t, GnssTime::from_week_tow(2384, 180054.006));
  ASSERT_EQ(e.sats.size(), 1u);
  EXPECT_EQ(e.sats[0].sat.to_string(), "G05");
  ASSERT_EQ(e.sats[0].n_signals, 2);
  const SignalObs& l1 = e.sats[0].signals[0];
  EXPECT_EQ(l1.code_view(), "1C");
  const double lambda_l1 = kC / 1575.42e6;
  EXPECT_DOUBLE_EQ(l1.carrier_cycles, m.cells[0].phase_range_m / lambda_l1);
  EXPECT_NEAR(l1.doppler_hz, (500.0 - 0.1234) / lambda_l1, 1e-9);
  EXPECT_EQ(l1.lli, 3);  // new signal (slip) + half-cycle ambiguity
  EXPECT_EQ(e.sats[0].signals[1].code_view(), "2L");
  EXPECT_TRUE(std::isnan(e.sats[0].signals[1].pseudorange_m));
}

// GLONASS MSM7 for the same instant: slot 3 with channel +5 in the extended info.
std::vector<std::uint8_t> glonass_msm7() {
  BitWriter w;
  w.put(1087, 12);
  w.put(2003, 12);
  w.put(2, 3);          // DF416 day of week (Tuesday)
  w.put(18036006, 27);  // DF034 05:00:36.006 GLONASST
  w.put(0, 1);          // last MSM of the epoch
  w.put(0, 3 + 7 + 2 + 2 + 1 + 3);
  w.put(std::uint64_t{1} << (64 - 3), 64);
  w.put(1u << (32 - 2), 32);  // 1C
  w.put(1, 1);
  w.put(68, 8);
  w.put(5 + 7, 4);  // DF419: channel + 7
  w.put(0, 10);
  w.put_signed(100, 14);
  w.put_signed(0, 20);
  w.put_signed(0, 24);
  w.put(500, 10);
  w.put(0, 1);
  w.put(640, 10);
  w.put_signed(0, 15);
  return w.frame();
}

TEST(Rtcm3Msm, MultipleMessageBitAccumulatesOneEpoch) {
  Collector c;
  Parser p(&c);
  p.set_approx_time(GnssTime::from_week_tow(2384, 172800.0));
  p.feed(as_bytes(gps_msm7(true)));
  EXPECT_TRUE(c.epochs.empty());  // more MSMs of this epoch follow
  p.feed(as_bytes(glonass_msm7()));
  ASSERT_EQ(c.epochs.size(), 1u);
  const ObsEpoch& e = c.epochs[0];
  ASSERT_EQ(e.sats.size(), 2u);
  EXPECT_EQ(e.sats[1].sat.to_string(), "R03");
  const double f_hz = 1602.0e6 + 5 * 0.5625e6;
  EXPECT_DOUBLE_EQ(e.sats[1].signals[0].carrier_cycles, 68.0 * kC * 1e-3 / (kC / f_hz));
  EXPECT_NEAR(e.sats[1].signals[0].doppler_hz, -100.0 * f_hz / kC, 1e-9);
  EXPECT_EQ(p.obs_stats().incomplete_epochs, 0u);
}

TEST(Rtcm3Msm, NoApproximateTimeNoEpoch) {
  Collector c;
  Parser p(&c);
  p.feed(as_bytes(gps_msm7(false)));
  ASSERT_EQ(c.msm.size(), 1u);
  EXPECT_FALSE(c.msm[0].header.time_resolved);
  EXPECT_TRUE(c.epochs.empty());
  EXPECT_EQ(p.obs_stats().unresolved_time, 1u);
}

TEST(Rtcm3Msm, LockTimeDecreaseFlagsSlip) {
  Collector c;
  Parser p(&c);
  p.set_approx_time(GnssTime::from_week_tow(2384, 172800.0));
  p.feed(as_bytes(gps_msm7(false, 180054006, 100)));  // 144 ms: new signal, slip
  p.feed(as_bytes(gps_msm7(false, 180055006, 160)));  // 512 ms: continuous
  p.feed(as_bytes(gps_msm7(false, 180056006, 120)));  // 224 ms < 512 ms: restarted
  ASSERT_EQ(c.epochs.size(), 3u);
  EXPECT_EQ(c.epochs[0].sats[0].signals[0].lli, 3);
  EXPECT_EQ(c.epochs[1].sats[0].signals[0].lli, 2);  // only the half-cycle flag
  EXPECT_EQ(c.epochs[2].sats[0].signals[0].lli, 3);
}

TEST(Rtcm3Biases, Decodes1230) {
  BitWriter w;
  w.put(1230, 12);
  w.put(77, 12);
  w.put(1, 1);
  w.put(0, 3);
  w.put(0b1010, 4);  // L1 C/A and L2 C/A
  w.put_signed(-150, 16);
  w.put_signed(321, 16);
  Collector c;
  Parser p(&c);
  p.feed(as_bytes(w.frame()));
  ASSERT_EQ(c.biases.size(), 1u);
  EXPECT_EQ(c.biases[0].station_id, 77);
  EXPECT_TRUE(c.biases[0].aligned);
  EXPECT_DOUBLE_EQ(c.biases[0].bias_m[0], -3.0);
  EXPECT_TRUE(std::isnan(c.biases[0].bias_m[1]));
  EXPECT_DOUBLE_EQ(c.biases[0].bias_m[2], 6.42);
}

TEST(Rtcm3Chunked, DecodesRfcExampleByteByByte) {
  const std::string in = "4\r\nWiki\r\n5;name=v\r\npedia\r\nE\r\n in\r\n\r\nchunks.\r\n0\r\n\r\n";
  ChunkedDecoder d;
  std::string out;
  for (char ch : in) {
    std::byte b{static_cast<unsigned char>(ch)};
    std::byte o[4];
    const std::size_t n = d.decode(std::span<const std::byte>(&b, 1), o);
    out.append(reinterpret_cast<const char*>(o), n);
  }
  EXPECT_EQ(out, "Wikipedia in\r\n\r\nchunks.");
  EXPECT_TRUE(d.finished());
  EXPECT_FALSE(d.failed());
}

TEST(Rtcm3Chunked, RejectsMalformedSize) {
  ChunkedDecoder d;
  const std::string in = "zz\r\n";
  std::byte out[16];
  d.decode(std::as_bytes(std::span<const char>(in.data(), in.size())), out);
  EXPECT_TRUE(d.failed());
}

TEST(Rtcm3Ntrip, Base64OfRfc7617Example) {
  EXPECT_EQ(base64_encode("Aladdin:open sesame"), "QWxhZGRpbjpvcGVuIHNlc2FtZQ==");
  EXPECT_EQ(base64_encode("a"), "YQ==");
  EXPECT_EQ(base64_encode("ab"), "YWI=");
}

}  // namespace
}  // namespace canyon::rtcm3
