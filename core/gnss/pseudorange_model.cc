// The satellite side of the single-point pseudorange model, and pseudorange errors at a known
// receiver position.
#include "core/gnss/pseudorange_model.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>

#include "core/geo/geodesy.h"
#include "core/gnss/constants.h"

namespace canyon {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// Median of v[0, n) (reorders it); NaN when n == 0.
double median_of(double* v, int n) {
  if (n <= 0) return kNan;
  std::nth_element(v, v + n / 2, v + n);
  const double hi = v[n / 2];
  if (n % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v, v + n / 2));
}

}  // namespace

int receiver_clock_index(Constellation c) {
  switch (c) {
    case Constellation::kGps:
    case Constellation::kQzss:
      return 0;
    case Constellation::kGlonass:
      return 1;
    case Constellation::kGalileo:
      return 2;
    case Constellation::kBeidou:
      return 3;
    default:
      return -1;
  }
}

std::span<const int> single_point_bands(Constellation c) {
  static constexpr std::array<int, 3> kGpsQzss = {1, 5, 2};
  static constexpr std::array<int, 4> kGalileo = {1, 5, 7, 6};
  static constexpr std::array<int, 5> kBeidou = {2, 6, 7, 1, 5};
  static constexpr std::array<int, 1> kOther = {1};
  switch (c) {
    case Constellation::kGps:
    case Constellation::kQzss:
      return kGpsQzss;
    case Constellation::kGalileo:
      return kGalileo;
    case Constellation::kBeidou:
      return kBeidou;
    default:
      return kOther;
  }
}

const SignalObs* primary_signal(const SatObs& s) {
  for (const int band : single_point_bands(s.sat.sys)) {
    for (int i = 0; i < s.n_signals && i < kMaxSignalsPerSat; ++i) {
      const SignalObs& sig = s.signals[i];
      if (sig.band == band && std::isfinite(sig.pseudorange_m) && sig.pseudorange_m > 0.0) {
        return &sig;
      }
    }
  }
  return nullptr;
}

SatReason satellite_at_transmit(const EphemerisStore& eph, SatId sat, const SignalObs& sig,
                                GnssTime t_rx, SatAtTransmit* out) {
  // Transmission time: the receiver clock error cancels between tag and pseudorange.
  GnssTime t_tx = t_rx.plus_s(-sig.pseudorange_m / kSpeedOfLight_m_s);
  std::optional<SatState> st = eph.compute(sat, t_tx);
  if (!st) return SatReason::kNoEphemeris;
  // Moved to the transmission time on the satellite clock to first order instead of a second
  // evaluation: over the clock offset (a few ms at most) the orbit's curvature leaves micrometres
  // (1.6 um worst over the UrbanNav TST ephemerides) and the clock's < 1e-18 s
  // (spp_speed_paths_test).
  const double dt_s = -st->clock_bias_s;
  t_tx = t_tx.plus_s(dt_s);
  st->pos_m += st->vel_m_s * dt_s;
  st->clock_bias_s += st->clock_drift_s_s * dt_s;
  if (!st->healthy) return SatReason::kUnhealthy;
  if (!st->pos_m.allFinite() || !std::isfinite(st->clock_bias_s) || st->pos_m.norm() < 1.0e7) {
    return SatReason::kBadClock;
  }
  out->st = *st;
  out->t_tx = t_tx;
  if (sat.sys == Constellation::kGlonass) {
    const GlonassEphemeris* g = eph.select_glonass(sat, t_tx);
    const int k = g != nullptr ? g->freq_channel : 0;
    out->freq_hz = kFreqGloG1_hz + k * kFreqGloG1Step_hz;
  } else {
    out->freq_hz = carrier_frequency_hz(sat.sys, sig.band);
  }
  const double tgd_s = eph.group_delay_s(sat, t_tx, sig.band);
  // A band without a broadcast group delay is left uncorrected (RTKLIB does the same).
  out->tgd_m = std::isfinite(tgd_s) ? kSpeedOfLight_m_s * tgd_s : 0.0;
  return SatReason::kUsed;
}

double broadcast_iono_delay_m(const BroadcastIono& iono, Constellation sys, GnssTime t,
                              double lat_rad, double lon_rad, double az_rad, double el_rad,
                              double freq_hz) {
  if (sys == Constellation::kBeidou && iono.bds != nullptr) {
    return kSpeedOfLight_m_s *
           klobuchar_bds_delay_s(*iono.bds, t, lat_rad, lon_rad, az_rad, el_rad) *
           iono_frequency_scale(kFreqB1I_hz, freq_hz);
  }
  if (iono.gps_model == nullptr) return 0.0;
  return kSpeedOfLight_m_s *
         klobuchar_gps_delay_s(*iono.gps_model, t, lat_rad, lon_rad, az_rad, el_rad) *
         iono_frequency_scale(kFreqL1_hz, freq_hz);
}

int pseudorange_errors_at(const ObsEpoch& epoch, const EphemerisStore& eph,
                          const Eigen::Vector3d& receiver_ecef_m,
                          const PseudorangeErrorOptions& options,
                          std::span<const bool> clock_reference,
                          std::vector<PseudorangeError>* out) {
  out->clear();
  const Eigen::Vector3d llh = geo::ecef_to_llh(receiver_ecef_m);
  const Eigen::Matrix3d rot = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  const BroadcastIono iono = choose_broadcast_iono(eph.nav());
  const Eigen::Vector3d& p = receiver_ecef_m;
  // Pass 1: pseudorange minus the model without the receiver clock.
  for (const SatObs& so : epoch.sats) {
    const SignalObs* sig = primary_signal(so);
    if (sig == nullptr) continue;
    PseudorangeError e;
    e.sat = so.sat;
    e.band = sig->band;
    e.cn0_dbhz = sig->cn0_dbhz;
    e.error_m = kNan;
    e.el_rad = kNan;
    e.az_rad = kNan;
    SatAtTransmit s;
    e.reason = receiver_clock_index(so.sat.sys) < 0
                   ? SatReason::kSystemDisabled
                   : satellite_at_transmit(eph, so.sat, *sig, epoch.t, &s);
    if (e.reason == SatReason::kUsed) {
      const Eigen::Vector3d enu = rot * (s.st.pos_m - p);
      e.el_rad = std::atan2(enu.z(), std::hypot(enu.x(), enu.y()));
      e.az_rad = std::atan2(enu.x(), enu.y());
      if (e.az_rad < 0.0) e.az_rad += 2.0 * std::numbers::pi;
      const double range_m =
          (s.st.pos_m - p).norm() +
          kOmegaEarth_rad_s * (s.st.pos_m.x() * p.y() - s.st.pos_m.y() * p.x()) / kSpeedOfLight_m_s;
      const double iono_m = options.iono_correction
                                ? broadcast_iono_delay_m(iono, so.sat.sys, epoch.t, llh.x(),
                                                         llh.y(), e.az_rad, e.el_rad, s.freq_hz)
                                : 0.0;
      const double tropo_m =
          options.tropo_correction ? saastamoinen_delay_m(llh.x(), llh.z(), e.el_rad) : 0.0;
      e.error_m = sig->pseudorange_m -
                  (range_m - kSpeedOfLight_m_s * s.st.clock_bias_s + s.tgd_m + iono_m + tropo_m);
    }
    out->push_back(e);
  }
  // Pass 2: the clock of each group from its reference satellites.
  std::array<double, kReceiverClocks> clock_m{};
  std::vector<double> v;
  v.reserve(out->size());
  for (int g = 0; g < kReceiverClocks; ++g) {
    if (std::isfinite(options.known_clock_m)) {
      clock_m[g] = options.known_clock_m;
      continue;
    }
    const auto in_group = [&](const PseudorangeError& e) {
      return std::isfinite(e.error_m) && receiver_clock_index(e.sat.sys) == g;
    };
    const auto is_reference = [&](const PseudorangeError& e) {
      if (!clock_reference.empty()) {
        const int i = e.sat.index();
        return i >= 0 && static_cast<std::size_t>(i) < clock_reference.size() && clock_reference[i];
      }
      return e.el_rad >= options.clock_min_elevation_rad;
    };
    v.clear();
    for (PseudorangeError& e : *out) {
      if (in_group(e) && is_reference(e)) v.push_back(e.error_m);
    }
    const bool too_few = static_cast<int>(v.size()) < options.clock_min_satellites;
    const bool all = too_few && options.clock_fallback_to_all;
    if (too_few && !all) v.clear();  // no clock: the group's errors stay unknown
    if (all) {
      v.clear();
      for (const PseudorangeError& e : *out) {
        if (in_group(e)) v.push_back(e.error_m);
      }
    }
    for (PseudorangeError& e : *out) {
      if (in_group(e)) e.clock_reference = all || is_reference(e);
    }
    clock_m[g] = median_of(v.data(), static_cast<int>(v.size()));
  }
  int n = 0;
  for (PseudorangeError& e : *out) {
    if (!std::isfinite(e.error_m)) continue;
    e.error_m -= clock_m[receiver_clock_index(e.sat.sys)];
    if (std::isfinite(e.error_m)) ++n;
  }
  return n;
}

}  // namespace canyon
