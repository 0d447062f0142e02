// libFuzzer target: arbitrary bytes through the runtime's source glue (decoder adapters, receive
// time stamping, ephemeris buffering, slot pools, bounded channel) for each sensor protocol.
//
// The runtime lives in canyon_daemon, which the fuzz build does not link (it pulls DDS, systemd
// and the config loader); the three translation units under test are compiled in here instead.
#include <cstddef>
#include <cstdint>
#include <span>

#include "daemon/runtime/channel.cc"
#include "daemon/runtime/sources.cc"
#include "daemon/runtime/time_base.cc"

namespace {

using canyon::runtime::ChannelKind;
using canyon::runtime::ChannelOptions;
using canyon::runtime::Message;
using canyon::runtime::SourceChannel;

// Consumes everything queued and checks what the estimator relies on.
void drain(SourceChannel* ch, std::int64_t* last_rx) {
  Message m;
  while (ch->pop(&m)) {
    if (m.rx_mono_ns < *last_rx) __builtin_trap();  // receive times never go back
    *last_rx = m.rx_mono_ns;
    if (auto* e = std::get_if<canyon::runtime::EpochRef>(&m.body)) {
      if (e->slot >= ch->options().pool_slots) __builtin_trap();
      ch->release_epoch(e->slot);
    } else if (auto* c = std::get_if<canyon::runtime::CloudRef>(&m.body)) {
      if (c->slot >= ch->options().pool_slots) __builtin_trap();
      ch->release_cloud(c->slot);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  const int protocol = data[0] & 3;
  const bool message_time = (data[0] & 4) != 0;
  const std::size_t chunk = 1 + data[1];
  data += 2;
  size -= 2;

  std::atomic<bool> stop{false};
  canyon::runtime::ReplayClock clock(canyon::runtime::RunMode::kFast, 1.0, &stop);
  ChannelOptions co;
  co.name = "fuzz";
  co.queue_capacity = 4;  // small: drops and slot exhaustion are exercised too
  // Few, small slots: a pool is built per input, and the fuzzer's speed is in these numbers.
  co.pool_slots = 6;
  co.max_sats = 8;
  co.max_cloud_points = 64;
  co.kind = protocol == 2   ? ChannelKind::kLidar
            : protocol == 3 ? ChannelKind::kImu
                            : ChannelKind::kGnssRover;
  SourceChannel ch(co, nullptr, /*backpressure=*/false, &stop);
  canyon::runtime::SourceTiming timing;
  timing.policy = message_time ? canyon::runtime::StampPolicy::kMessageTime
                               : canyon::runtime::StampPolicy::kChunk;
  timing.chunk_clock = protocol == 2 ? canyon::runtime::ChunkClock::kUnixUtc
                                     : canyon::runtime::ChunkClock::kMonotonic;
  canyon::runtime::Stamper stamper(&ch, &clock, timing);
  std::unique_ptr<canyon::runtime::StreamDecoder> decoder;
  switch (protocol) {
    case 0:
      decoder = std::make_unique<canyon::runtime::UbxStreamDecoder>(&stamper);
      break;
    case 1:
      decoder = std::make_unique<canyon::runtime::Rtcm3StreamDecoder>(
          &stamper, canyon::GnssTime::from_week_tow(2300, 100000.0));
      break;
    case 2:
      decoder = std::make_unique<canyon::runtime::VelodyneStreamDecoder>(
          &stamper, canyon::VelodyneCalibration{}, true);
      break;
    default:
      decoder = std::make_unique<canyon::runtime::XsensStreamDecoder>(&stamper);
      break;
  }
  std::int64_t last_rx = std::numeric_limits<std::int64_t>::min();
  std::int64_t rx = 1'600'000'000'000'000'000;  // Unix ns in 2020
  for (std::size_t off = 0; off < size; off += chunk) {
    const std::size_t n = std::min(chunk, size - off);
    canyon::RxChunk c;
    c.rx_mono_ns = rx;
    c.size = n;
    // Receive times move forward mostly, with the odd step back (clock jumps are clamped).
    rx += (data[off] & 0x80) ? -5'000'000 : 1'000'000;
    stamper.set_chunk(stamper.chunk_timeline_ns(c.rx_mono_ns));
    decoder->feed(std::span<const std::byte>(reinterpret_cast<const std::byte*>(data + off), n), c);
    ch.set_parser_stats(decoder->stats(), decoder->out_of_order());
    drain(&ch, &last_rx);
  }
  decoder->finish();
  drain(&ch, &last_rx);
  return 0;
}
