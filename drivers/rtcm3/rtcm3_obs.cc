// MSM cells -> RINEX-coded SignalObs, merged per satellite into one ObsEpoch.
#include "drivers/rtcm3/rtcm3_obs.h"

#include <cmath>
#include <limits>
#include <utility>

#include "core/gnss/constants.h"
#include "drivers/rtcm3/rtcm3_signals.h"

namespace canyon::rtcm3 {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::size_t kReservedSats = 128;
}  // namespace

ObsBuilder::ObsBuilder() {
  // Sized once so that steady-state epochs never allocate.
  pending_.sats.reserve(kReservedSats);
  ready_.sats.reserve(kReservedSats);
}

void ObsBuilder::set_glonass_channel(int prn, int channel) {
  if (prn < 1 || prn >= kMaxPrnPerSystem || channel < -7 || channel > 13) return;
  glo_channel_[static_cast<std::size_t>(prn)] = static_cast<std::int8_t>(channel + 8);
}

std::optional<int> ObsBuilder::glonass_channel(int prn) const {
  if (prn < 1 || prn >= kMaxPrnPerSystem) return std::nullopt;
  const int v = glo_channel_[static_cast<std::size_t>(prn)];
  if (v == 0) return std::nullopt;
  return v - 8;
}

SatObs* ObsBuilder::sat_slot(SatId sat) {
  for (SatObs& s : pending_.sats) {
    if (s.sat == sat) return &s;
  }
  pending_.sats.push_back(SatObs{});
  pending_.sats.back().sat = sat;
  return &pending_.sats.back();
}

void ObsBuilder::begin(GnssTime t) {
  if (has_pending_) return;
  pending_.t = t;
  pending_.flag = 0;
  pending_.sats.clear();
  has_pending_ = true;
}

bool ObsBuilder::flush() {
  if (!has_pending_) return false;
  std::swap(ready_, pending_);
  pending_.sats.clear();
  has_pending_ = false;
  ++stats_.epochs;
  return true;
}

void ObsBuilder::append(const MsmMessage& msm) {
  const Constellation sys = msm.header.sys;
  // The extended info of MSM5/7 carries the GLONASS channel for each satellite.
  if (sys == Constellation::kGlonass && (msm.header.msm_level == 5 || msm.header.msm_level == 7)) {
    for (int s = 0; s < msm.n_sats; ++s) {
      const MsmSatellite& ms = msm.sats[static_cast<std::size_t>(s)];
      if (ms.extended_info <= 13) set_glonass_channel(ms.id, ms.extended_info - 7);
    }
  }
  for (int c = 0; c < msm.n_cells; ++c) {
    const MsmCell& cell = msm.cells[static_cast<std::size_t>(c)];
    const MsmSatellite& ms = msm.sats[cell.sat_slot];
    const auto sat = msm_satellite(sys, ms.id);
    const std::string_view code = msm_signal_code(sys, cell.signal_id);
    if (!sat || code.size() != 2) {
      ++stats_.unknown_signals;
      continue;
    }
    SatObs* so = sat_slot(*sat);
    SignalObs* sig = nullptr;
    for (int k = 0; k < so->n_signals; ++k) {
      SignalObs& existing = so->signals[static_cast<std::size_t>(k)];
      if (existing.code[0] == code[0] && existing.code[1] == code[1]) sig = &existing;
    }
    if (sig == nullptr) {
      if (so->n_signals >= kMaxSignalsPerSat) {
        ++stats_.dropped_signals;
        continue;
      }
      sig = &so->signals[so->n_signals++];
    }
    *sig = SignalObs{};
    sig->code = {code[0], code[1], '\0'};
    sig->band = static_cast<std::uint8_t>(code[0] - '0');
    std::optional<int> channel;
    if (sys == Constellation::kGlonass) channel = glonass_channel(sat->prn);
    const double f_hz = carrier_frequency_hz(sys, sig->band, channel);
    const double wavelength_m = f_hz > 0.0 ? kSpeedOfLight_m_s / f_hz : 0.0;
    if (wavelength_m == 0.0 && sys == Constellation::kGlonass &&
        (std::isfinite(cell.phase_range_m) || std::isfinite(cell.phase_range_rate_m_s))) {
      ++stats_.no_glonass_channel;
    }
    sig->pseudorange_m = cell.pseudorange_m;
    sig->carrier_cycles = wavelength_m > 0.0 ? cell.phase_range_m / wavelength_m : kNaN;
    sig->doppler_hz = wavelength_m > 0.0 ? -cell.phase_range_rate_m_s / wavelength_m : kNaN;
    sig->cn0_dbhz = cell.cnr_dbhz;
    LockState& lock = lock_[static_cast<std::size_t>(sat->index())][cell.signal_id - 1];
    // The indicator is a minimum lock time: only a decrease proves the loop restarted.
    const bool slip = !lock.seen || cell.lock_time_ms < lock.lock_ms;
    if (std::isfinite(sig->carrier_cycles)) {
      if (slip) sig->lli |= 1;
      if (cell.half_cycle_ambiguity) sig->lli |= 2;
      lock.lock_ms = cell.lock_time_ms;
      lock.seen = true;
    }
  }
}

}  // namespace canyon::rtcm3
