// libFuzzer target: arbitrary bytes through the RTCM 3 parser (raw, and as CRC-valid frames so
// that the message decoders see arbitrary payloads) and through the HTTP chunked decoder.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "drivers/rtcm3/http_chunked.h"
#include "drivers/rtcm3/rtcm3_bits.h"
#include "drivers/rtcm3/rtcm3_parser.h"

namespace {

// Checks what reaches the sink for invariants the decoders promise.
struct CheckingSink : canyon::rtcm3::Sink {
  void on_msm(const canyon::rtcm3::MsmMessage& m) override {
    if (m.n_sats > canyon::rtcm3::kMaxMsmSatellites) __builtin_trap();
    if (m.n_cells > canyon::rtcm3::kMaxMsmCells) __builtin_trap();
    for (int c = 0; c < m.n_cells; ++c) {
      if (m.cells[static_cast<std::size_t>(c)].sat_slot >= m.n_sats) __builtin_trap();
      const std::uint8_t sig = m.cells[static_cast<std::size_t>(c)].signal_id;
      if (sig < 1 || sig > 32) __builtin_trap();
    }
  }
  void on_epoch(const canyon::ObsEpoch& e) override {
    for (const canyon::SatObs& s : e.sats) {
      if (s.n_signals == 0 || s.n_signals > canyon::kMaxSignalsPerSat) __builtin_trap();
    }
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  CheckingSink sink;
  canyon::rtcm3::Parser parser(&sink);
  if (data[0] & 1) parser.set_approx_time(canyon::GnssTime::from_week_tow(2384, 180000.0));
  const std::span<const std::uint8_t> in(data + 1, size - 1);
  if (data[0] & 2) {
    // Length-prefixed payloads, each wrapped into a frame with a correct CRC.
    std::size_t pos = 0;
    std::vector<std::uint8_t> frame;
    while (pos + 2 <= in.size()) {
      std::size_t len = ((in[pos] << 8) | in[pos + 1]) & 0x3FF;
      pos += 2;
      if (len > in.size() - pos) len = in.size() - pos;
      frame.assign({0xD3, static_cast<std::uint8_t>(len >> 8), static_cast<std::uint8_t>(len)});
      frame.insert(frame.end(), in.begin() + static_cast<std::ptrdiff_t>(pos),
                   in.begin() + static_cast<std::ptrdiff_t>(pos + len));
      const std::uint32_t crc = canyon::rtcm3::crc24q(frame);
      frame.push_back(static_cast<std::uint8_t>(crc >> 16));
      frame.push_back(static_cast<std::uint8_t>(crc >> 8));
      frame.push_back(static_cast<std::uint8_t>(crc));
      parser.feed(std::as_bytes(std::span<const std::uint8_t>(frame)));
      pos += len;
    }
  } else {
    // Raw stream in pieces whose sizes come from the first byte.
    const std::size_t piece = 1 + (data[0] >> 2);
    for (std::size_t pos = 0; pos < in.size(); pos += piece) {
      parser.feed(std::as_bytes(in.subspan(pos, std::min(piece, in.size() - pos))));
    }
  }
  parser.finish();
  const canyon::ParserStats& s = parser.stats();
  if (s.bytes < s.skipped_bytes) __builtin_trap();
  if (s.decoded + s.short_payload + s.unknown > s.frames) __builtin_trap();

  canyon::rtcm3::ChunkedDecoder chunked;
  std::vector<std::byte> out(in.size());
  const std::size_t n = chunked.decode(std::as_bytes(in), out);
  if (n > in.size()) __builtin_trap();
  return 0;
}
