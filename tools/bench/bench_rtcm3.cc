// RTCM 3 framer scan time over adversarial input: 9 MiB of preamble bytes, plain and followed by
// plausible length bytes (issue 21: the resync must stay linear; target < 0.5 s per 9 MiB).
//
// Each benchmark feeds 9 MiB of one garbage pattern in 64 KiB pieces (as `canyon decode` and the
// sources hand bytes over) to rtcm3::Parser, then one valid frame that must still decode. The run
// exits non-zero when any pattern takes longer than --max-s (default 0.5) per 9 MiB.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "drivers/rtcm3/rtcm3_parser.h"
#include "tools/bench/time_target.h"

namespace {

constexpr std::size_t kGarbageBytes = std::size_t{9} << 20;

// The 1005 example of RTCM 10403.3 with its CRC: decodes to station 2003.
const std::vector<std::uint8_t> kExample1005 = {
    0xD3, 0x00, 0x13, 0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98, 0x0E, 0xDE, 0xEF, 0x34,
    0xB4, 0xBD, 0x62, 0xAC, 0x09, 0x41, 0x98, 0x6F, 0x33, 0x36, 0x0B, 0x98};

// 9 MiB of `pattern` repeated, then the example frame and zero bytes past the longest frame, so
// that every garbage header whose declared span covers the frame is decided (and rejected).
std::vector<std::uint8_t> garbage_then_frame(const std::vector<std::uint8_t>& pattern) {
  std::vector<std::uint8_t> v(kGarbageBytes);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = pattern[i % pattern.size()];
  v.insert(v.end(), kExample1005.begin(), kExample1005.end());
  v.insert(v.end(), canyon::rtcm3::kMaxFrame, 0x00);
  return v;
}

struct StationCount : canyon::rtcm3::Sink {
  void on_station(const canyon::rtcm3::StationArp& s) override {
    if (s.station_id == 2003) ++stations;
  }
  int stations = 0;
};

void run(benchmark::State& state, const std::vector<std::uint8_t>& pattern) {
  const std::vector<std::uint8_t> in = garbage_then_frame(pattern);
  const auto all = std::as_bytes(std::span<const std::uint8_t>(in));
  canyon::ParserStats stats;
  canyon::rtcm3::FramerWork work;
  int stations = 0;
  for (auto _ : state) {
    StationCount sink;
    canyon::rtcm3::Parser parser(&sink);
    for (std::size_t i = 0; i < all.size(); i += 65536) {
      parser.feed(all.subspan(i, std::min<std::size_t>(65536, all.size() - i)));
    }
    stats = parser.stats();
    work = parser.framer_work();
    stations = sink.stations;  // read after the loop: kept (DoNotOptimize on it miscompiles with
                               // GCC 12 + benchmark 1.7)
  }
  if (stations != 1) state.SkipWithError("the frame after the garbage was not decoded");
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * in.size()));
  state.counters["bad_crc"] = static_cast<double>(stats.bad_checksum);
  state.counters["skipped"] = static_cast<double>(stats.skipped_bytes);
  state.counters["crc_checks"] = static_cast<double>(work.crc_checks);
  state.counters["crc_bytes_per_byte"] =
      static_cast<double>(work.crc_bytes) / static_cast<double>(in.size());
}

// D3 D3 D3 ...: every byte a preamble, every header's reserved bits set.
void BM_Rtcm3PreambleFlood(benchmark::State& state) { run(state, {0xD3}); }
BENCHMARK(BM_Rtcm3PreambleFlood)->Unit(benchmark::kMillisecond);

// D3 03 D3 ...: every third byte starts a header declaring 979 bytes, complete and CRC-checked.
void BM_Rtcm3PreambleLength979(benchmark::State& state) { run(state, {0xD3, 0x03, 0xD3}); }
BENCHMARK(BM_Rtcm3PreambleLength979)->Unit(benchmark::kMillisecond);

// D3 00 ...: every other byte a header declaring 211 bytes.
void BM_Rtcm3PreambleLength211(benchmark::State& state) { run(state, {0xD3, 0x00}); }
BENCHMARK(BM_Rtcm3PreambleLength211)->Unit(benchmark::kMillisecond);

// D3 03 FF: every third byte a header declaring the maximum, 1023 bytes.
void BM_Rtcm3PreambleLength1023(benchmark::State& state) { run(state, {0xD3, 0x03, 0xFF}); }
BENCHMARK(BM_Rtcm3PreambleLength1023)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  return canyon::bench::run_with_time_target(argc, argv, "per 9 MiB");
}
