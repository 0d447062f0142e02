// RTCM 3 framer resync cost: adversarial preamble floods are scanned in work linear in the input
// (counted, not timed; tools/bench/bench_rtcm3 times them) and a frame after them still decodes.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "drivers/rtcm3/rtcm3_bits.h"
#include "drivers/rtcm3/rtcm3_framer.h"
#include "drivers/rtcm3/rtcm3_parser.h"

namespace canyon::rtcm3 {
namespace {

// The 1005 example of RTCM 10403.3 (station 2003, ARP 1114104.5999, -4850729.7108,
// 3975521.4643 m), complete with its CRC-24Q 0x360B98.
const std::vector<std::uint8_t> kExample1005 = {
    0xD3, 0x00, 0x13, 0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98, 0x0E, 0xDE, 0xEF, 0x34,
    0xB4, 0xBD, 0x62, 0xAC, 0x09, 0x41, 0x98, 0x6F, 0x33, 0x36, 0x0B, 0x98};

constexpr std::size_t kFloodBytes = std::size_t{9} << 20;

struct Stations : Sink {
  std::vector<StationArp> arp;
  void on_station(const StationArp& s) override { arp.push_back(s); }
};

void expect_standard_1005(const StationArp& s) {
  EXPECT_EQ(s.station_id, 2003);
  EXPECT_NEAR(s.ecef_m[0], 1114104.5999, 1e-6);
  EXPECT_NEAR(s.ecef_m[1], -4850729.7108, 1e-6);
  EXPECT_NEAR(s.ecef_m[2], 3975521.4643, 1e-6);
}

void feed_in_pieces(Parser* p, const std::vector<std::uint8_t>& in, std::size_t piece) {
  for (std::size_t pos = 0; pos < in.size(); pos += piece) {
    p->feed(std::as_bytes(
        std::span<const std::uint8_t>(in.data() + pos, std::min(piece, in.size() - pos))));
  }
}

TEST(Rtcm3FramerResync, SpanCrcFromRunningStatesEqualsDirectCrc) {
  std::mt19937 rng(21);
  std::vector<std::uint8_t> data(4 * kMaxFrame);
  for (auto& b : data) b = static_cast<std::uint8_t>(rng());
  std::vector<std::uint32_t> running(data.size() + 1, 0);
  for (std::size_t i = 0; i < data.size(); ++i) running[i + 1] = crc24q_step(running[i], data[i]);
  for (int k = 0; k < 2000; ++k) {
    const std::size_t m = rng() % (kMaxFrame + 1);
    const std::size_t i = rng() % (data.size() - m + 1);
    ASSERT_EQ(crc24q_of_span(running[i], running[i + m], m),
              crc24q(std::span<const std::uint8_t>(data.data() + i, m)))
        << "offset " << i << " length " << m;
  }
}

TEST(Rtcm3FramerResync, PreambleFloodThenFrame) {
  std::vector<std::uint8_t> in(kFloodBytes, kPreamble);
  in.insert(in.end(), kExample1005.begin(), kExample1005.end());
  Stations c;
  Parser p(&c);
  feed_in_pieces(&p, in, 65536);
  ASSERT_EQ(c.arp.size(), 1u);
  expect_standard_1005(c.arp[0]);
  EXPECT_EQ(p.stats().frames, 1u);
  EXPECT_EQ(p.stats().skipped_bytes, kFloodBytes);
  EXPECT_EQ(p.stats().bad_checksum, 0u);  // no header has zero reserved bits: nothing to check
  EXPECT_EQ(p.pending_bytes(), 0u);
  // Linear work: each byte through the CRC table once, at most one header look per byte.
  EXPECT_EQ(p.framer_work().crc_bytes, in.size());
  EXPECT_LE(p.framer_work().candidates, in.size());
  EXPECT_EQ(p.framer_work().crc_checks, 1u);
}

// Headers with plausible lengths: every candidate is complete and CRC-checked, so a framer that
// recomputes each candidate's CRC passes len+3 bytes per candidate (~330 per input byte for the
// 979-byte pattern) instead of one.
struct FloodCase {
  std::vector<std::uint8_t> pattern;
  std::size_t period_candidates;  // complete headers per pattern period
};

class Rtcm3FramerFlood : public ::testing::TestWithParam<FloodCase> {};

std::string pattern_name(const ::testing::TestParamInfo<FloodCase>& info) {
  static const char* kHex = "0123456789ABCDEF";
  std::string name;
  for (std::uint8_t b : info.param.pattern) {
    name += kHex[b >> 4];
    name += kHex[b & 15];
  }
  return name;
}

TEST_P(Rtcm3FramerFlood, LinearWorkAndEmbeddedFrameDecodesBitExact) {
  const FloodCase& fc = GetParam();
  std::vector<std::uint8_t> in(kFloodBytes);
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = fc.pattern[i % fc.pattern.size()];
  // The frame sits inside the declared span of the garbage headers before it: only a resync
  // that tries every preamble after a rejected one finds it. The garbage after it completes
  // those headers' spans, so that their CRCs can be checked and rejected.
  const std::size_t at = in.size() - 3 * kMaxFrame;
  in.insert(in.begin() + static_cast<std::ptrdiff_t>(at), kExample1005.begin(), kExample1005.end());
  for (std::size_t piece : {std::size_t{65536}, std::size_t{1000}, std::size_t{7}}) {
    Stations c;
    Parser p(&c);
    feed_in_pieces(&p, in, piece);
    ASSERT_EQ(c.arp.size(), 1u) << "piece " << piece;
    expect_standard_1005(c.arp[0]);
    EXPECT_EQ(p.stats().frames, 1u);
    const FramerWork& w = p.framer_work();
    EXPECT_EQ(w.crc_bytes, in.size());
    EXPECT_LE(w.candidates, in.size());
    // Every complete plausible header is checked once, and only once.
    const std::size_t periods = in.size() / fc.pattern.size() + 1;
    EXPECT_GE(w.crc_checks, (periods - 2 * kMaxFrame) * fc.period_candidates);
    EXPECT_LE(w.crc_checks, periods * fc.period_candidates + 1);
    EXPECT_EQ(p.stats().bad_checksum + 1, w.crc_checks);
    EXPECT_EQ(p.stats().bytes, in.size());
  }
}

// Framing the same bytes with the frame alone gives the same payload: compare the framer's
// output byte for byte.
TEST(Rtcm3FramerResync, EmbeddedFramePayloadIsBitExact) {
  std::vector<std::uint8_t> in(1 << 20);
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = (i % 3 == 1) ? 0x03 : kPreamble;
  const std::size_t at = in.size() - 3 * kMaxFrame;
  in.insert(in.begin() + static_cast<std::ptrdiff_t>(at), kExample1005.begin(), kExample1005.end());
  Framer f;
  std::vector<std::vector<std::uint8_t>> frames;
  f.feed(std::as_bytes(std::span<const std::uint8_t>(in)),
         [&](std::span<const std::uint8_t> pl) { frames.emplace_back(pl.begin(), pl.end()); });
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0], std::vector<std::uint8_t>(kExample1005.begin() + 3, kExample1005.end() - 3));
  // The undecided tail: the garbage headers within 1029 bytes of the end wait for more bytes.
  EXPECT_GT(f.pending(), 0u);
  EXPECT_LE(f.pending(), kMaxFrame);
}

INSTANTIATE_TEST_SUITE_P(
    Patterns, Rtcm3FramerFlood,
    ::testing::Values(FloodCase{{0xD3, 0x03, 0xD3}, 1},   // len 979 at every third byte
                      FloodCase{{0xD3, 0x00}, 1},         // len 211 at every other byte
                      FloodCase{{0xD3, 0x03, 0xFF}, 1},   // len 1023, the maximum
                      FloodCase{{0xD3, 0x00, 0x00}, 1}),  // len 0: keep-alive-sized headers
    pattern_name);

}  // namespace
}  // namespace canyon::rtcm3
