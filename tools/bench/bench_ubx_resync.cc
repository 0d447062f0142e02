// UBX stream framer scan time over adversarial input: 9 MiB of UBX sync pairs with plausible
// lengths and of RTCM3 preambles inside a UBX stream (issue 21: resync linear; < 0.5 s per 9 MiB).
//
// Each benchmark feeds 9 MiB of one garbage pattern in 64 KiB pieces (as `canyon decode` and the
// sources hand bytes over) to UbxParser, then one valid UBX frame and one valid RTCM3 frame that
// must come out bit-exact. The run exits non-zero when any pattern takes longer than --max-s
// (default 0.5) per 9 MiB or a frame after the garbage is lost.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "drivers/ubx/ubx_parser.h"
#include "tools/bench/time_target.h"

namespace {

constexpr std::size_t kGarbageBytes = std::size_t{9} << 20;

// The 1005 example of RTCM 10403.3 with its CRC-24Q 0x360B98.
const std::vector<std::uint8_t> kExample1005 = {
    0xD3, 0x00, 0x13, 0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98, 0x0E, 0xDE, 0xEF, 0x34,
    0xB4, 0xBD, 0x62, 0xAC, 0x09, 0x41, 0x98, 0x6F, 0x33, 0x36, 0x0B, 0x98};

// A UBX frame of a class canyon passes through (0x0A 0x04, MON-VER's ids, 40 bytes of payload),
// its Fletcher-8 checksum computed here directly from the u-blox definition.
std::vector<std::uint8_t> ubx_frame() {
  std::vector<std::uint8_t> f = {0xB5, 0x62, 0x0A, 0x04, 40, 0};
  for (int i = 0; i < 40; ++i) f.push_back(static_cast<std::uint8_t>(0x30 + i));
  std::uint8_t a = 0, b = 0;
  for (std::size_t i = 2; i < f.size(); ++i) {
    a = static_cast<std::uint8_t>(a + f[i]);
    b = static_cast<std::uint8_t>(b + a);
  }
  f.push_back(a);
  f.push_back(b);
  return f;
}

// 9 MiB of `pattern`, the two frames, then zero bytes past the longest UBX frame, so that every
// garbage header whose declared span covers the frames is decided (and rejected).
std::vector<std::uint8_t> garbage_then_frames(const std::vector<std::uint8_t>& pattern) {
  std::vector<std::uint8_t> v(kGarbageBytes);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = pattern[i % pattern.size()];
  const std::vector<std::uint8_t> u = ubx_frame();
  v.insert(v.end(), u.begin(), u.end());
  v.insert(v.end(), kExample1005.begin(), kExample1005.end());
  v.insert(v.end(), canyon::UbxFramer::kMaxFrameBytes, 0x00);
  return v;
}

struct FrameCheck : canyon::UbxSink {
  void on_other_ubx(std::uint8_t c, std::uint8_t i, std::span<const std::byte> p) override {
    const std::vector<std::uint8_t> u = ubx_frame();
    if (c == 0x0A && i == 0x04 && p.size() + 8 == u.size() &&
        std::memcmp(p.data(), u.data() + 6, p.size()) == 0) {
      ++ubx;
    }
  }
  void on_rtcm3(std::span<const std::byte> f) override {
    if (f.size() == kExample1005.size() &&
        std::memcmp(f.data(), kExample1005.data(), f.size()) == 0) {
      ++rtcm3;
    }
  }
  int ubx = 0;
  int rtcm3 = 0;
};

void run(benchmark::State& state, const std::vector<std::uint8_t>& pattern) {
  const std::vector<std::uint8_t> in = garbage_then_frames(pattern);
  const auto all = std::as_bytes(std::span<const std::uint8_t>(in));
  canyon::ParserStats stats;
  int ubx = 0, rtcm3 = 0;
  for (auto _ : state) {
    FrameCheck sink;
    canyon::UbxParser parser(&sink);
    for (std::size_t i = 0; i < all.size(); i += 65536) {
      parser.feed(all.subspan(i, std::min<std::size_t>(65536, all.size() - i)));
    }
    parser.finish();
    stats = parser.stats();
    ubx = sink.ubx;
    rtcm3 = sink.rtcm3;
    benchmark::DoNotOptimize(ubx);
  }
  if (ubx != 1 || rtcm3 != 1) state.SkipWithError("a frame after the garbage was not decoded");
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * in.size()));
  state.counters["bad_checksum"] = static_cast<double>(stats.bad_checksum);
  state.counters["skipped"] = static_cast<double>(stats.skipped_bytes);
}

// B5 62 B5 62 ...: every other byte a sync pair, every length (0x62B5) oversize.
void BM_UbxSyncFlood(benchmark::State& state) { run(state, {0xB5, 0x62}); }
BENCHMARK(BM_UbxSyncFlood)->Unit(benchmark::kMillisecond);

// B5 62 01 07 00 20: every sixth byte a header declaring the maximum payload, 8192 bytes.
void BM_UbxSyncLength8192(benchmark::State& state) {
  run(state, {0xB5, 0x62, 0x01, 0x07, 0x00, 0x20});
}
BENCHMARK(BM_UbxSyncLength8192)->Unit(benchmark::kMillisecond);

// B5 62 02 15 00 10: every sixth byte an RXM-RAWX-like header declaring 4096 bytes.
void BM_UbxSyncLength4096(benchmark::State& state) {
  run(state, {0xB5, 0x62, 0x02, 0x15, 0x00, 0x10});
}
BENCHMARK(BM_UbxSyncLength4096)->Unit(benchmark::kMillisecond);

// B5 62 00 01 00 01: every sixth byte a header declaring 256 bytes.
void BM_UbxSyncLength256(benchmark::State& state) {
  run(state, {0xB5, 0x62, 0x00, 0x01, 0x00, 0x01});
}
BENCHMARK(BM_UbxSyncLength256)->Unit(benchmark::kMillisecond);

// D3 D3 D3 ...: every byte an RTCM3 preamble, every header's reserved bits set.
void BM_UbxRtcm3PreambleFlood(benchmark::State& state) { run(state, {0xD3}); }
BENCHMARK(BM_UbxRtcm3PreambleFlood)->Unit(benchmark::kMillisecond);

// D3 03 D3: every third byte an RTCM3 header declaring 979 bytes, complete and CRC-checked.
void BM_UbxRtcm3Length979(benchmark::State& state) { run(state, {0xD3, 0x03, 0xD3}); }
BENCHMARK(BM_UbxRtcm3Length979)->Unit(benchmark::kMillisecond);

// D3 03 FF: every third byte an RTCM3 header declaring the maximum, 1023 bytes.
void BM_UbxRtcm3Length1023(benchmark::State& state) { run(state, {0xD3, 0x03, 0xFF}); }
BENCHMARK(BM_UbxRtcm3Length1023)->Unit(benchmark::kMillisecond);

// B5 62 05 01 00 02 D3 01 00: UBX (512-byte) and RTCM3 (256-byte) headers interleaved.
void BM_UbxMixedSyncs(benchmark::State& state) {
  run(state, {0xB5, 0x62, 0x05, 0x01, 0x00, 0x02, 0xD3, 0x01, 0x00});
}
BENCHMARK(BM_UbxMixedSyncs)->Unit(benchmark::kMillisecond);

// $$$$...: every byte an NMEA sentence start, printable, no line end.
void BM_UbxNmeaDollarFlood(benchmark::State& state) { run(state, {'$'}); }
BENCHMARK(BM_UbxNmeaDollarFlood)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  return canyon::bench::run_with_time_target(argc, argv, "per 9 MiB");
}
