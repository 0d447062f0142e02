// MSM -> ObsEpoch: accumulates the MSMs of one receiver epoch across constellations.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "core/gnss/types.h"
#include "drivers/rtcm3/rtcm3_messages.h"

namespace canyon::rtcm3 {

// Counters of what the conversion could not carry into an ObsEpoch.
struct ObsBuilderStats {
  std::uint64_t epochs = 0;              // epochs emitted
  std::uint64_t incomplete_epochs = 0;   // emitted because the next epoch began (last MSM lost)
  std::uint64_t unresolved_time = 0;     // MSMs dropped: no approximate time to place them
  std::uint64_t unknown_signals = 0;     // cells with a reserved signal id
  std::uint64_t dropped_signals = 0;     // cells beyond kMaxSignalsPerSat
  std::uint64_t no_glonass_channel = 0;  // GLONASS cells whose phase/Doppler lacked a channel
};

// Carrier phase is (rough + fine phase range) / wavelength, Doppler -phase-range-rate /
// wavelength (RTCM 10403.3 3.5.16.6), so both need the carrier: GLONASS from the MSM5/7
// extended satellite info or a 1020 ephemeris (set_glonass_channel). LLI: bit 0 when the lock
// time went backwards or the signal is new, bit 1 for DF420 (half-cycle ambiguity).
class ObsBuilder {
 public:
  ObsBuilder();

  // GLONASS frequency channel k (-7..6) of slot `prn`, e.g. from a 1020 message.
  void set_glonass_channel(int prn, int channel);
  std::optional<int> glonass_channel(int prn) const;

  // Adds one MSM (its header time must be resolved) and calls on_epoch(const ObsEpoch&) for
  // each epoch completed: the one this MSM closes (multiple-message bit clear) and, first, a
  // pending one that never saw its last MSM when this MSM belongs to a later epoch.
  template <typename OnEpoch>
  void add(const MsmMessage& msm, OnEpoch&& on_epoch) {
    if (!msm.header.time_resolved) {
      ++stats_.unresolved_time;
      return;
    }
    if (has_pending_ && pending_.t != msm.header.time) {
      ++stats_.incomplete_epochs;
      if (flush()) on_epoch(ready_);
    }
    begin(msm.header.time);
    append(msm);
    if (!msm.header.multiple_message && flush()) on_epoch(ready_);
  }
  // Moves a pending epoch into epoch() (end of stream). Returns true when there was one.
  bool flush();

  const ObsEpoch& epoch() const { return ready_; }
  const ObsBuilderStats& stats() const { return stats_; }

 private:
  void begin(GnssTime t);
  void append(const MsmMessage& msm);
  SatObs* sat_slot(SatId sat);

  struct LockState {
    std::uint32_t lock_ms = 0;
    bool seen = false;
  };
  // Per satellite index x 32 RTCM signal ids.
  std::array<std::array<LockState, 32>, kMaxSatIndex> lock_{};
  std::array<std::int8_t, kMaxPrnPerSystem> glo_channel_{};  // k + 8, 0 = unknown
  ObsEpoch pending_;
  bool has_pending_ = false;
  ObsEpoch ready_;
  ObsBuilderStats stats_;
};

}  // namespace canyon::rtcm3
