// UBX parser throughput over the recorded u-blox logs (target: >= 200 MB/s on one core).
//
// BM_UbxFraming: framing + typed decoding with a sink that ignores everything (the per-byte
// cost). BM_UbxToEpochs: the same plus RXM-RAWX -> ObsEpoch conversion. BM_UbxFullDecode: plus
// RXM-SFRBX -> ephemerides (what `canyon solve --ubx` and the daemon do). All report bytes/s
// over the concatenated, inflated logs; the run exits non-zero when the parser (BM_UbxFraming)
// or the full decode is below --min-mb-s (default 200, issue 3).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"
#include "drivers/ubx/sfrbx.h"
#include "drivers/ubx/ubx_epochs.h"
#include "drivers/ubx/ubx_parser.h"

namespace {

const std::string& corpus() {
  static const std::string bytes = [] {
    const std::string root = CANYON_SHARED_DATA;
    std::string all;
    // Oldest first, so that the concatenation's RAWX epochs stay in time order.
    for (const char* rel :
         {"/ubx_small_fixtures/gpsd_ublox-zed-f9p_hpg1.11.log.gz",
          "/ubx_f9p_hk_polyu_2024/COM18___9600_240925_072456.ubx",
          "/ubx_x20p_rtklibexplorer_walk/gnss_1730.ubx.gz",
          "/ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.ubx.gz"}) {
      const auto b = canyon::read_file(root + rel);
      if (b.ok()) all += b.value();
    }
    return all;
  }();
  return bytes;
}

class NullSink : public canyon::UbxSink {};

class EpochSink : public canyon::UbxSink {
 public:
  void on_rawx(const canyon::UbxRxmRawx& m) override {
    if (converter_.convert(m, &epoch_)) ++epochs;
  }
  std::size_t epochs = 0;

 private:
  canyon::RawxEpochConverter converter_;
  canyon::ObsEpoch epoch_;
};

// RAWX -> epochs and SFRBX -> ephemerides, the SFRBX time-tagged by the latest RAWX epoch.
class FullSink : public canyon::UbxSink {
 public:
  void on_rawx(const canyon::UbxRxmRawx& m) override {
    if (converter_.convert(m, &epoch_)) {
      ++epochs;
      have_time_ = true;
    }
  }
  void on_sfrbx(const canyon::UbxSfrbx& m) override {
    if (have_time_) sfrbx_.decode(m.payload, epoch_.t);
  }
  std::size_t epochs = 0;
  std::size_t ephemerides() const {
    return sfrbx_.nav().kepler.size() + sfrbx_.nav().glonass.size();
  }

 private:
  canyon::RawxEpochConverter converter_;
  canyon::ObsEpoch epoch_;
  canyon::SfrbxDecoder sfrbx_;
  bool have_time_ = false;
};

std::span<const std::byte> as_span(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

void BM_UbxFraming(benchmark::State& state) {
  const std::string& bytes = corpus();
  if (bytes.empty()) {
    state.SkipWithError("no UBX logs under CANYON_SHARED_DATA");
    return;
  }
  std::uint64_t frames = 0;
  for (auto _ : state) {
    NullSink sink;
    canyon::UbxParser parser(&sink);
    parser.feed(as_span(bytes));
    parser.finish();
    frames = parser.stats().frames;
    benchmark::DoNotOptimize(frames);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes.size()));
  state.counters["frames"] = static_cast<double>(frames);
}
BENCHMARK(BM_UbxFraming)->Unit(benchmark::kMillisecond);

// Same bytes delivered in 4 KiB reads, as a serial/file source hands them over.
void BM_UbxFramingChunked(benchmark::State& state) {
  const std::string& bytes = corpus();
  if (bytes.empty()) {
    state.SkipWithError("no UBX logs under CANYON_SHARED_DATA");
    return;
  }
  const auto span = as_span(bytes);
  for (auto _ : state) {
    NullSink sink;
    canyon::UbxParser parser(&sink);
    for (std::size_t i = 0; i < span.size(); i += 4096) {
      parser.feed(span.subspan(i, std::min<std::size_t>(4096, span.size() - i)));
    }
    parser.finish();
    benchmark::DoNotOptimize(parser.stats().frames);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes.size()));
}
BENCHMARK(BM_UbxFramingChunked)->Unit(benchmark::kMillisecond);

void BM_UbxToEpochs(benchmark::State& state) {
  const std::string& bytes = corpus();
  if (bytes.empty()) {
    state.SkipWithError("no UBX logs under CANYON_SHARED_DATA");
    return;
  }
  std::size_t epochs = 0;
  for (auto _ : state) {
    EpochSink sink;
    canyon::UbxParser parser(&sink);
    parser.feed(as_span(bytes));
    parser.finish();
    epochs = sink.epochs;
    benchmark::DoNotOptimize(epochs);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes.size()));
  state.counters["epochs"] = static_cast<double>(epochs);
}
BENCHMARK(BM_UbxToEpochs)->Unit(benchmark::kMillisecond);

void BM_UbxFullDecode(benchmark::State& state) {
  const std::string& bytes = corpus();
  if (bytes.empty()) {
    state.SkipWithError("no UBX logs under CANYON_SHARED_DATA");
    return;
  }
  std::size_t epochs = 0, ephemerides = 0;
  for (auto _ : state) {
    FullSink sink;
    canyon::UbxParser parser(&sink);
    parser.feed(as_span(bytes));
    parser.finish();
    epochs = sink.epochs;
    ephemerides = sink.ephemerides();
    benchmark::DoNotOptimize(epochs);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes.size()));
  state.counters["epochs"] = static_cast<double>(epochs);
  state.counters["ephemerides"] = static_cast<double>(ephemerides);
}
BENCHMARK(BM_UbxFullDecode)->Unit(benchmark::kMillisecond);

// Keeps each run's bytes/s for the target check.
class RateReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      const auto it = r.counters.find("bytes_per_second");
      if (!r.error_occurred && it != r.counters.end()) {
        mb_s_[r.run_name.function_name] = it->second.value / 1e6;
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }
  std::map<std::string, double> mb_s_;
};

}  // namespace

int main(int argc, char** argv) {
  double min_mb_s = 200.0;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strncmp(argv[i], "--min-mb-s=", 11) == 0) {
      min_mb_s = std::atof(argv[i] + 11);
    } else {
      args.push_back(argv[i]);
    }
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  RateReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  int rc = 0;
  for (const char* name : {"BM_UbxFraming", "BM_UbxFullDecode"}) {
    const auto it = reporter.mb_s_.find(name);
    if (it == reporter.mb_s_.end()) continue;  // filtered out or skipped
    const bool ok = it->second >= min_mb_s;
    std::printf("%-18s %8.1f MB/s (target >= %.0f MB/s) %s\n", name, it->second, min_mb_s,
                ok ? "OK" : "BELOW TARGET");
    if (!ok) rc = 1;
  }
  return rc;
}
