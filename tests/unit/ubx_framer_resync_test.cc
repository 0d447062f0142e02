// UBX stream framer resync cost: adversarial UBX sync / RTCM3 preamble floods are scanned in work
// linear in the input (counted, not timed; tools/bench/bench_ubx_resync times them) and a UBX and
// an RTCM3 frame after them still come out bit-exact.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "drivers/ubx/ubx_parser.h"

namespace canyon {
namespace {

constexpr std::size_t kFloodBytes = std::size_t{9} << 20;

// RTCM 10403.3 example of message 1005, CRC-24Q 0x360B98 as published.
const std::vector<std::uint8_t> kRtcm1005 = {0xD3, 0x00, 0x13, 0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98,
                                             0x0E, 0xDE, 0xEF, 0x34, 0xB4, 0xBD, 0x62, 0xAC, 0x09,
                                             0x41, 0x98, 0x6F, 0x33, 0x36, 0x0B, 0x98};
// u-blox manual: ACK-ACK for CFG-VALSET, checksum 0x98 0xC1 as published.
const std::vector<std::uint8_t> kAckValset = {0xB5, 0x62, 0x05, 0x01, 0x02,
                                              0x00, 0x06, 0x8A, 0x98, 0xC1};

// Fletcher-8 as the u-blox manual defines it, one pass over the bytes.
UbxFletcher direct_fletcher(const std::uint8_t* p, std::size_t n) {
  UbxFletcher f;
  for (std::size_t i = 0; i < n; ++i) {
    f.ck_a = static_cast<std::uint8_t>(f.ck_a + p[i]);
    f.ck_b = static_cast<std::uint8_t>(f.ck_b + f.ck_a);
  }
  return f;
}

struct Frames : UbxFrameHandler {
  std::vector<std::pair<UbxFrameKind, std::vector<std::uint8_t>>> got;
  void on_frame(UbxFrameKind kind, std::span<const std::byte> frame) override {
    const auto* p = reinterpret_cast<const std::uint8_t*>(frame.data());
    got.emplace_back(kind, std::vector<std::uint8_t>(p, p + frame.size()));
  }
};

void feed_in_pieces(UbxFramer* f, const std::vector<std::uint8_t>& in, std::size_t piece) {
  for (std::size_t pos = 0; pos < in.size(); pos += piece) {
    f->feed(std::as_bytes(
        std::span<const std::uint8_t>(in.data() + pos, std::min(piece, in.size() - pos))));
  }
  f->finish();
}

TEST(UbxFramerResync, SpanFletcherFromRunningSumsEqualsDirectFletcher) {
  std::mt19937 rng(21);
  std::vector<std::uint8_t> data(3 * UbxFramer::kMaxFrameBytes);
  for (auto& b : data) b = static_cast<std::uint8_t>(rng());
  // Running sums from the start of the data: s1 = CK_A, s2 = CK_B of the first i bytes.
  std::vector<std::uint8_t> s1(data.size() + 1, 0), s2(data.size() + 1, 0);
  for (std::size_t i = 0; i < data.size(); ++i) {
    s1[i + 1] = static_cast<std::uint8_t>(s1[i] + data[i]);
    s2[i + 1] = static_cast<std::uint8_t>(s2[i] + s1[i + 1]);
  }
  for (int k = 0; k < 5000; ++k) {
    // Lengths up to the longest checksummed span, including multiples of 256 and 0.
    const std::size_t m = k < 4 ? std::size_t{256} * k : rng() % (kUbxMaxPayload + 5);
    const std::size_t i = rng() % (data.size() - m + 1);
    const UbxFletcher want = direct_fletcher(data.data() + i, m);
    const UbxFletcher got = ubx_fletcher_of_span(s1[i], s2[i], s1[i + m], s2[i + m], m);
    ASSERT_EQ(got.ck_a, want.ck_a) << "offset " << i << " length " << m;
    ASSERT_EQ(got.ck_b, want.ck_b) << "offset " << i << " length " << m;
  }
  // The published ACK-ACK checksum from the same formula.
  const UbxFletcher ack = direct_fletcher(kAckValset.data() + 2, kAckValset.size() - 4);
  EXPECT_EQ(ack.ck_a, 0x98);
  EXPECT_EQ(ack.ck_b, 0xC1);
}

struct FloodCase {
  std::string name;
  std::vector<std::uint8_t> pattern;
};

class UbxFramerFlood : public ::testing::TestWithParam<FloodCase> {};

// Complete candidates the framer must check, derived from the bytes alone: every UBX sync pair
// with a length <= kUbxMaxPayload and every RTCM3 preamble with zero reserved bits whose whole
// declared frame is in the input, outside the bytes of the accepted frames [a, b).
std::size_t complete_headers(const std::vector<std::uint8_t>& in, std::size_t a, std::size_t b) {
  std::size_t n = 0;
  for (std::size_t i = 0; i + 2 < in.size(); ++i) {
    if (i >= a && i < b) continue;
    if (in[i] == 0xB5 && in[i + 1] == 0x62 && i + 6 <= in.size()) {
      const std::size_t len = in[i + 4] | (static_cast<std::size_t>(in[i + 5]) << 8);
      if (len <= kUbxMaxPayload && i + len + 8 <= in.size()) ++n;
    } else if (in[i] == 0xD3 && (in[i + 1] & 0xFC) == 0) {
      const std::size_t len = (static_cast<std::size_t>(in[i + 1] & 3) << 8) | in[i + 2];
      if (i + len + 6 <= in.size()) ++n;
    }
  }
  return n;
}

TEST_P(UbxFramerFlood, LinearWorkAndFramesAfterTheFloodAreBitExact) {
  const FloodCase& fc = GetParam();
  std::vector<std::uint8_t> in(kFloodBytes);
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = fc.pattern[i % fc.pattern.size()];
  // The frames sit inside the declared spans of the garbage headers before them: only a resync
  // that tries every sync byte after a rejected candidate finds them. The garbage after them
  // completes those spans, so that the headers are checked and rejected.
  const std::size_t at = in.size() - 2 * UbxFramer::kMaxFrameBytes;
  std::vector<std::uint8_t> frames = kAckValset;
  frames.insert(frames.end(), kRtcm1005.begin(), kRtcm1005.end());
  in.insert(in.begin() + static_cast<std::ptrdiff_t>(at), frames.begin(), frames.end());
  const std::size_t checks = complete_headers(in, at, at + frames.size());
  for (std::size_t piece : {std::size_t{65536}, std::size_t{1000}, std::size_t{7}}) {
    SCOPED_TRACE("piece " + std::to_string(piece));
    Frames h;
    UbxFramer f(&h);
    feed_in_pieces(&f, in, piece);
    ASSERT_EQ(h.got.size(), 2u);
    EXPECT_EQ(h.got[0].first, UbxFrameKind::kUbx);
    EXPECT_EQ(h.got[0].second, kAckValset);
    EXPECT_EQ(h.got[1].first, UbxFrameKind::kRtcm3);
    EXPECT_EQ(h.got[1].second, kRtcm1005);
    EXPECT_EQ(f.stats().frames, 2u);
    EXPECT_EQ(f.stats().bytes, in.size());
    EXPECT_EQ(f.stats().skipped_bytes, in.size() - frames.size());
    // Linear work: each byte summed directly, into the running sums and through the running
    // CRC at most once each, one decision per byte at most, each complete plausible header
    // checked exactly once. A framer that recomputes each candidate's checksum passes up to
    // 8200 bytes per candidate instead.
    const UbxFramerWork& w = f.work();
    EXPECT_LE(w.direct_bytes, in.size());
    EXPECT_LE(w.sum_bytes, in.size());
    EXPECT_LE(w.crc_bytes, in.size());
    EXPECT_LE(w.text_bytes, in.size());
    EXPECT_LE(w.candidates, in.size());
    EXPECT_EQ(w.ubx_checks + w.rtcm3_checks, checks + 2);
    // NMEA-looking lines ("$G*00") fail their XOR checksum: counted apart.
    EXPECT_EQ(f.stats().bad_checksum - f.counters().nmea_bad_checksum, checks);
    EXPECT_EQ(f.counters().nmea_sentences, 0u);
    EXPECT_EQ(f.pending(), 0u);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Patterns, UbxFramerFlood,
    ::testing::Values(FloodCase{"UbxSync", {0xB5, 0x62}},  // every length 0x62B5: oversize
                      FloodCase{"UbxLen8192", {0xB5, 0x62, 0x01, 0x07, 0x00, 0x20}},
                      FloodCase{"UbxLen4096", {0xB5, 0x62, 0x02, 0x15, 0x00, 0x10}},
                      FloodCase{"UbxLen256", {0xB5, 0x62, 0x00, 0x01, 0x00, 0x01}},
                      FloodCase{"UbxLen0", {0xB5, 0x62, 0x01, 0x07, 0x00, 0x00}},
                      FloodCase{"Rtcm3Preamble", {0xD3}},
                      FloodCase{"Rtcm3Len979", {0xD3, 0x03, 0xD3}},
                      FloodCase{"Rtcm3Len1023", {0xD3, 0x03, 0xFF}},
                      FloodCase{"Mixed", {0xB5, 0x62, 0x05, 0x01, 0x00, 0x02, 0xD3, 0x01, 0x00}},
                      FloodCase{"NmeaDollar", {'$'}},
                      FloodCase{"NmeaDollarLines", {'$', 'G', '*', '0', '0', '\r', '\n', '$'}}),
    [](const ::testing::TestParamInfo<FloodCase>& info) { return info.param.name; });

// A stream of real frames with random garbage between them gives the same frames whatever the
// chunking, and the work stays linear (garbage bytes that look like headers included).
TEST(UbxFramerResync, RandomGarbageBetweenFramesAnyChunking) {
  std::mt19937 rng(2021);
  std::vector<std::uint8_t> in;
  std::vector<std::vector<std::uint8_t>> want;
  for (int k = 0; k < 400; ++k) {
    const std::size_t g = rng() % 3000;
    for (std::size_t i = 0; i < g; ++i) {
      // Sync-rich garbage: a third of it sync bytes.
      const std::uint32_t r = rng();
      in.push_back(r % 3 == 0 ? (r & 8 ? 0xB5 : 0xD3) : (r % 3 == 1 ? 0x62 : (r >> 8) & 0xFF));
    }
    // A UBX frame with a random payload, checksum computed directly.
    const std::size_t len = rng() % 2000;
    std::vector<std::uint8_t> f = {0xB5,
                                   0x62,
                                   0x0A,
                                   0x04,
                                   static_cast<std::uint8_t>(len & 0xFF),
                                   static_cast<std::uint8_t>(len >> 8)};
    for (std::size_t i = 0; i < len; ++i) f.push_back(static_cast<std::uint8_t>(rng()));
    const UbxFletcher ck = direct_fletcher(f.data() + 2, f.size() - 2);
    f.push_back(ck.ck_a);
    f.push_back(ck.ck_b);
    in.insert(in.end(), f.begin(), f.end());
    want.push_back(f);
    if (k % 5 == 0) {
      in.insert(in.end(), kRtcm1005.begin(), kRtcm1005.end());
      want.push_back(kRtcm1005);
    }
  }
  std::vector<std::vector<std::uint8_t>> first;
  for (std::size_t piece : {in.size(), std::size_t{4096}, std::size_t{13}, std::size_t{1}}) {
    SCOPED_TRACE("piece " + std::to_string(piece));
    Frames h;
    UbxFramer f(&h);
    feed_in_pieces(&f, in, piece);
    std::vector<std::vector<std::uint8_t>> got;
    for (const auto& [kind, bytes] : h.got) got.push_back(bytes);
    // Garbage may by chance hold a valid frame; the real ones must all be there, in order.
    std::size_t j = 0;
    for (const auto& g : got) {
      if (j < want.size() && g == want[j]) ++j;
    }
    EXPECT_EQ(j, want.size());
    if (first.empty()) {
      first = got;
    } else {
      EXPECT_EQ(got, first);
    }
    EXPECT_LE(f.work().direct_bytes, in.size());
    EXPECT_LE(f.work().sum_bytes, in.size());
    EXPECT_LE(f.work().crc_bytes, in.size());
  }
}

}  // namespace
}  // namespace canyon
