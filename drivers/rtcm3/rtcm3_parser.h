// RTCM 3 stream parser: framer + decoders + MSM epoch assembly, delivering typed messages.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "core/gnss/types.h"
#include "drivers/common/parser_stats.h"
#include "drivers/rtcm3/rtcm3_decode.h"
#include "drivers/rtcm3/rtcm3_framer.h"
#include "drivers/rtcm3/rtcm3_messages.h"
#include "drivers/rtcm3/rtcm3_obs.h"

namespace canyon::rtcm3 {

// Receives what the parser decodes; every reference is valid during the call only.
class Sink {
 public:
  virtual ~Sink() = default;
  virtual void on_msm(const MsmMessage& /*msg*/) {}
  // One receiver epoch assembled from the MSMs of all constellations (GPST time tag).
  virtual void on_epoch(const ObsEpoch& /*epoch*/) {}
  virtual void on_station(const StationArp& /*msg*/) {}
  virtual void on_descriptor(const Descriptor& /*msg*/) {}
  virtual void on_kepler(const KeplerMessage& /*msg*/) {}
  virtual void on_glonass(const GlonassMessage& /*msg*/) {}
  virtual void on_glonass_biases(const GlonassBiases& /*msg*/) {}
  // A valid frame of a message number not decoded here (1001-1004, SSR, MSM1-3 ...).
  virtual void on_other(int /*message_number*/, std::span<const std::uint8_t> /*payload*/) {}
};

// Pure: feed() bytes in, typed messages out; no I/O, no clock. Week and day numbers of the
// time tags are resolved against an approximate GPST that the caller gives (set_approx_time)
// or that a Galileo/BeiDou ephemeris (unambiguous week) provides; the reference then follows the
// decoded epochs. Until it is known, MSMs are still delivered (time_resolved = false) but no
// ObsEpoch is built.
class Parser {
 public:
  explicit Parser(Sink* sink) : sink_(sink) {}

  void set_approx_time(GnssTime t_gpst) { ref_ = TimeReference{t_gpst, true}; }
  const TimeReference& time_reference() const { return ref_; }

  void feed(std::span<const std::byte> data);
  // End of input: emits an epoch still waiting for its last MSM.
  void finish();

  // Framing and decoding counters (ParserStats) and the ObsEpoch conversion's.
  const ParserStats& stats() const { return framer_.stats(); }
  // The framer's scan cost (bytes through the CRC, CRC comparisons, headers examined).
  const FramerWork& framer_work() const { return framer_.work(); }
  const ObsBuilderStats& obs_stats() const { return obs_.stats(); }
  // Bytes of an unfinished frame held at the end of the input so far.
  std::size_t pending_bytes() const { return framer_.pending(); }
  ObsBuilder& obs_builder() { return obs_; }

 private:
  void on_frame(std::span<const std::uint8_t> payload);
  void count(DecodeStatus status);

  Sink* sink_;
  Framer framer_;
  ObsBuilder obs_;
  TimeReference ref_;
  // Reused for every message so that decoding allocates nothing after start-up.
  MsmMessage msm_;
  Descriptor descriptor_;
  KeplerMessage kepler_;
  GlonassMessage glonass_;
};

}  // namespace canyon::rtcm3
