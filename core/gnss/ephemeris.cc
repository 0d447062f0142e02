// Broadcast ephemeris selection and orbit/clock evaluation (GPS, GAL, BDS, QZSS, GLONASS ICDs).
#include "core/gnss/ephemeris.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <tuple>
#include <utility>

#include "core/gnss/constants.h"

namespace canyon {
namespace {

// Sign conventions used throughout this file:
//  * clock_bias_s is the satellite clock offset dt_sv (satellite time minus GPST) so that
//    GPST = t_sv - dt_sv. It is af0 + af1 dt + af2 dt^2 + F e sqrt(A) sin(E) for Kepler orbits
//    and -TauN + GammaN (t - toe) for GLONASS. It does NOT contain TGD/BGD.
//  * group_delay_s(band) is the delay to ADD to the modelled pseudorange (times c) after the
//    clock term, i.e. predicted P = rho - c * clock_bias_s + c * group_delay_s + ..., which is the
//    ICD rule dt_sv(L1) = dt_sv - TGD written for the pseudorange.

constexpr double kKeplerTolerance_rad = 1e-13;  // as RTKLIB, so the oracle converges identically
constexpr int kKeplerMaxIterations = 30;
constexpr double kGloStepMax_s = 60.0;  // RK4 step; RTKLIB's TSTEP, error well below 1 cm
constexpr double kGloSigma_m = 5.0;     // no URA in the GLONASS RINEX record: RTKLIB's ERREPH_GLO
constexpr double kGalNapaSigma_m = 500.0;  // SISA "no accuracy prediction available"
constexpr double kGalSisaMax_m = 6.0;      // largest SISA the ICD encodes (index 125)

// URA index -> nominal URA (IS-GPS-200 20.3.3.3.1.1, upper bound of each bin); also used for
// QZSS and the BDS URAI, which share the table.
constexpr std::array<double, 15> kUraTable_m = {2.4,   3.4,   4.85,   6.85,   9.65,
                                                13.65, 24.0,  48.0,   96.0,   192.0,
                                                384.0, 768.0, 1536.0, 3072.0, 6144.0};

// BDS GEO orbits are broadcast in a frame inclined by -5 deg (BDS ICD 5.2.4.12).
constexpr double kBdsGeoTilt_rad = -5.0 * std::numbers::pi / 180.0;

// Validity half-windows around toe (header contract).
constexpr double kGpsWindow_s = 7200.0;
constexpr double kGalWindow_s = 14400.0;
constexpr double kBdsWindow_s = 3600.0;
constexpr double kGloWindow_s = 1800.0;

struct OrbitConstants {
  double gm_m3_s2;
  double omega_e_rad_s;
};

OrbitConstants orbit_constants(Constellation sys) {
  switch (sys) {
    case Constellation::kGalileo:
      return {kGmGal_m3_s2, kOmegaEarth_rad_s};
    case Constellation::kBeidou:
      return {kGmBds_m3_s2, kOmegaEarthBds_rad_s};
    default:  // GPS, QZSS, IRNSS use the IS-GPS-200 values
      return {kGmGps_m3_s2, kOmegaEarth_rad_s};
  }
}

bool is_bds_geo(SatId sat) {
  return sat.sys == Constellation::kBeidou && (sat.prn <= 5 || sat.prn >= 59);
}

bool valid_index(SatId sat) {
  const int i = sat.index();
  return sat.prn > 0 && i >= 0 && i < kMaxSatIndex;
}

// Galileo RINEX "data sources": bit 8 = clock for E5a,E1 (F/NAV), bit 9 = E5b,E1 (I/NAV).
// Files that leave bits 8/9 empty still mark F/NAV alone by bit 1 (E5a-I).
bool is_gal_fnav(const KeplerEphemeris& eph) {
  const auto bits = static_cast<unsigned>(eph.codes_on_l2);
  if (bits & 0x100u) return true;
  if (bits & 0x200u) return false;
  return (bits & 0x7u) == 0x2u;
}

double kepler_variance_m2(const KeplerEphemeris& eph) {
  const double ura_m = eph.sv_accuracy_m;
  if (eph.sat.sys == Constellation::kGalileo) {
    // SISA is a metre value already; a negative or out-of-range value is NAPA.
    if (!(ura_m > 0.0) || ura_m > kGalSisaMax_m) return kGalNapaSigma_m * kGalNapaSigma_m;
    return ura_m * ura_m;
  }
  // RINEX carries the URA in metres; map it back to the bin bound like the receiver's URA index,
  // so a file writing 2.0 m and one writing 2.4 m give the same weight.
  for (double bound_m : kUraTable_m) {
    if (bound_m >= ura_m) return bound_m * bound_m;
  }
  return kUraTable_m.back() * kUraTable_m.back();
}

double validity_window_s(const KeplerEphemeris& eph) {
  switch (eph.sat.sys) {
    case Constellation::kGalileo:
      return kGalWindow_s;
    case Constellation::kBeidou:
      return kBdsWindow_s;
    default:
      // A longer curve-fit interval (hours, IS-GPS-200 20.3.4.4) extends the window; QZSS writes a
      // 0/1 flag there, which the max() ignores.
      return std::max(kGpsWindow_s, eph.fit_interval_h * 3600.0 / 2.0);
  }
}

// GLONASS tb index (15-min interval of the MSK day), the issue of data RTKLIB and RTCM use.
// Leap seconds are far below half an interval, so rounding GPST+3h gives the MSK index.
double glonass_iode(const GlonassEphemeris& eph) {
  constexpr std::int64_t kNsPerDay = 86'400 * kNsPerSecond;
  const std::int64_t msk_ns = eph.toe.ns + 10'800 * kNsPerSecond;
  const std::int64_t sod_ns = ((msk_ns % kNsPerDay) + kNsPerDay) % kNsPerDay;
  const double index = std::round(static_cast<double>(sod_ns) * 1e-9 / 900.0);
  return std::fmod(index, 96.0);
}

// GLONASS ICD 5.1 4.4: tb is a whole number of 15-min intervals of the UTC(SU)+3h day. Merged IGS
// files carry copies re-tagged a leap-second count later (e.g. 12:15:17); selecting one would
// place the satellite 17 s x 3.9 km/s away, so such records are not indexed.
bool glonass_toe_on_grid(const GlonassEphemeris& eph) {
  constexpr std::int64_t kTbStep_ns = 900 * kNsPerSecond;
  const std::int64_t utc_ns = eph.toe.ns - gpst_minus_utc_s(eph.toe) * kNsPerSecond;
  return ((utc_ns % kTbStep_ns) + kTbStep_ns) % kTbStep_ns == 0;
}

using GloState = std::array<double, 6>;  // x, y, z (m), vx, vy, vz (m/s) in PZ-90 ECEF

// GLONASS ICD 5.1 A.3.1.2 equations of motion in the rotating frame: central term, J2, centrifugal
// and Coriolis terms, plus the broadcast lunisolar acceleration held constant.
GloState glonass_derivative(const GloState& s, const std::array<double, 3>& acc_m_s2) {
  const double r2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
  const double r = std::sqrt(r2);
  const double r3 = r2 * r;
  const double w2 = kOmegaEarthGlo_rad_s * kOmegaEarthGlo_rad_s;
  const double j2_term = 1.5 * kGloJ2 * kGmGlo_m3_s2 * kGloAe_m * kGloAe_m / (r3 * r2);
  const double z2_r2 = 5.0 * s[2] * s[2] / r2;
  const double common = -kGmGlo_m3_s2 / r3 - j2_term * (1.0 - z2_r2);
  return {s[3],
          s[4],
          s[5],
          (common + w2) * s[0] + 2.0 * kOmegaEarthGlo_rad_s * s[4] + acc_m_s2[0],
          (common + w2) * s[1] - 2.0 * kOmegaEarthGlo_rad_s * s[3] + acc_m_s2[1],
          (common - 2.0 * j2_term) * s[2] + acc_m_s2[2]};
}

void rk4_step(GloState* s, double h_s, const std::array<double, 3>& acc_m_s2) {
  auto advance = [&](const GloState& k, double f) {
    GloState w;
    for (int i = 0; i < 6; ++i) w[i] = (*s)[i] + k[i] * h_s * f;
    return w;
  };
  const GloState k1 = glonass_derivative(*s, acc_m_s2);
  const GloState k2 = glonass_derivative(advance(k1, 0.5), acc_m_s2);
  const GloState k3 = glonass_derivative(advance(k2, 0.5), acc_m_s2);
  const GloState k4 = glonass_derivative(advance(k3, 1.0), acc_m_s2);
  for (int i = 0; i < 6; ++i) (*s)[i] += (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) * h_s / 6.0;
}

}  // namespace

bool kepler_healthy(const KeplerEphemeris& eph) {
  // QZSS: the LSB of the LNAV health is the health of another signal (LEX/L6), set on satellites
  // whose L1 C/A is fine; RTKLIB masks it the same way (satexclude: "mask QZSS LEX health").
  if (eph.sat.sys == Constellation::kQzss) return (static_cast<int>(eph.health) & 0xFE) == 0;
  return eph.health == 0.0;
}

SatState kepler_state(const KeplerEphemeris& eph, GnssTime t_tx) {
  SatState out;
  out.iode = eph.iode;
  out.healthy = kepler_healthy(eph);
  out.variance_m2 = kepler_variance_m2(eph);
  if (!(eph.sqrt_a > 0.0)) {
    // A corrupt record has no orbit; flag it rather than return a plausible-looking zero.
    out.healthy = false;
    out.variance_m2 = std::numeric_limits<double>::infinity();
    return out;
  }
  const OrbitConstants k = orbit_constants(eph.sat.sys);
  const double a_m = eph.sqrt_a * eph.sqrt_a;
  const double n_rad_s = std::sqrt(k.gm_m3_s2 / (a_m * a_m * a_m)) + eph.delta_n_rad_s;
  // GnssTime differences are continuous across week boundaries: no +-302400 s fix-up needed.
  const double tk_s = t_tx - eph.toe;

  const double mean_anomaly_rad = eph.m0_rad + n_rad_s * tk_s;
  double ecc_anomaly_rad = mean_anomaly_rad;
  for (int iter = 0; iter < kKeplerMaxIterations; ++iter) {
    const double step = (ecc_anomaly_rad - eph.e * std::sin(ecc_anomaly_rad) - mean_anomaly_rad) /
                        (1.0 - eph.e * std::cos(ecc_anomaly_rad));
    ecc_anomaly_rad -= step;
    if (std::fabs(step) <= kKeplerTolerance_rad) break;
  }
  const double sin_e = std::sin(ecc_anomaly_rad);
  const double cos_e = std::cos(ecc_anomaly_rad);
  const double one_minus_ecos = 1.0 - eph.e * cos_e;
  const double e_dot_rad_s = n_rad_s / one_minus_ecos;

  // Argument of latitude, radius and inclination with the second-harmonic corrections.
  const double sqrt_1me2 = std::sqrt(1.0 - eph.e * eph.e);
  const double phi_rad = std::atan2(sqrt_1me2 * sin_e, cos_e - eph.e) + eph.omega_rad;
  const double phi_dot_rad_s = sqrt_1me2 * e_dot_rad_s / one_minus_ecos;
  const double sin2p = std::sin(2.0 * phi_rad);
  const double cos2p = std::cos(2.0 * phi_rad);
  const double u_rad = phi_rad + eph.cus_rad * sin2p + eph.cuc_rad * cos2p;
  const double r_m = a_m * one_minus_ecos + eph.crs_m * sin2p + eph.crc_m * cos2p;
  const double i_rad =
      eph.i0_rad + eph.idot_rad_s * tk_s + eph.cis_rad * sin2p + eph.cic_rad * cos2p;
  const double u_dot = phi_dot_rad_s * (1.0 + 2.0 * (eph.cus_rad * cos2p - eph.cuc_rad * sin2p));
  const double r_dot = a_m * eph.e * sin_e * e_dot_rad_s +
                       2.0 * phi_dot_rad_s * (eph.crs_m * cos2p - eph.crc_m * sin2p);
  const double i_dot =
      eph.idot_rad_s + 2.0 * phi_dot_rad_s * (eph.cis_rad * cos2p - eph.cic_rad * sin2p);

  // Position and velocity in the orbital plane.
  const double cos_u = std::cos(u_rad);
  const double sin_u = std::sin(u_rad);
  const double xp = r_m * cos_u;
  const double yp = r_m * sin_u;
  const double xp_dot = r_dot * cos_u - r_m * u_dot * sin_u;
  const double yp_dot = r_dot * sin_u + r_m * u_dot * cos_u;

  // BDS GEO: the node is propagated inertially (no -omega_e tk term), then the frame is tilted and
  // rotated into CGCS2000 (BDS ICD 5.2.4.12). Others: the node already includes Earth rotation.
  const bool geo = is_bds_geo(eph.sat);
  const double node_rate_rad_s = geo ? eph.omega_dot_rad_s : eph.omega_dot_rad_s - k.omega_e_rad_s;
  const double node_rad = eph.omega0_rad + node_rate_rad_s * tk_s - k.omega_e_rad_s * eph.toe_s;
  const double cos_o = std::cos(node_rad);
  const double sin_o = std::sin(node_rad);
  const double cos_i = std::cos(i_rad);
  const double sin_i = std::sin(i_rad);

  const Eigen::Vector3d p(xp * cos_o - yp * cos_i * sin_o, xp * sin_o + yp * cos_i * cos_o,
                          yp * sin_i);
  const Eigen::Vector3d v(xp_dot * cos_o - yp_dot * cos_i * sin_o + yp * sin_i * sin_o * i_dot -
                              node_rate_rad_s * p.y(),
                          xp_dot * sin_o + yp_dot * cos_i * cos_o - yp * sin_i * cos_o * i_dot +
                              node_rate_rad_s * p.x(),
                          yp_dot * sin_i + yp * cos_i * i_dot);

  if (geo) {
    // Rz(omega_e tk) * Rx(-5 deg), with Rz(a) = [c s 0; -s c 0; 0 0 1], Rx(a) = [1 0 0; 0 c s; 0 -s
    // c].
    const double ct = std::cos(kBdsGeoTilt_rad);
    const double st = std::sin(kBdsGeoTilt_rad);
    const double angle = k.omega_e_rad_s * tk_s;
    const double cz = std::cos(angle);
    const double sz = std::sin(angle);
    Eigen::Matrix3d rx;
    rx << 1.0, 0.0, 0.0, 0.0, ct, st, 0.0, -st, ct;
    Eigen::Matrix3d rz;
    rz << cz, sz, 0.0, -sz, cz, 0.0, 0.0, 0.0, 1.0;
    Eigen::Matrix3d rz_dot;  // d/dt Rz(omega_e tk)
    rz_dot << -sz, cz, 0.0, -cz, -sz, 0.0, 0.0, 0.0, 0.0;
    rz_dot *= k.omega_e_rad_s;
    const Eigen::Vector3d pt = rx * p;
    out.pos_m = rz * pt;
    out.vel_m_s = rz * (rx * v) + rz_dot * pt;
  } else {
    out.pos_m = p;
    out.vel_m_s = v;
  }

  // Clock polynomial about toc, plus the eccentricity relativistic term with the system's GM
  // (F = -2 sqrt(GM) / c^2), which is what each ICD defines.
  const double tc_s = t_tx - eph.toc;
  const double f_s_sqrtm = -2.0 * std::sqrt(k.gm_m3_s2) / (kSpeedOfLight_m_s * kSpeedOfLight_m_s);
  const double rel_s = f_s_sqrtm * eph.e * eph.sqrt_a * sin_e;
  out.clock_bias_s = eph.af0_s + eph.af1 * tc_s + eph.af2_per_s * tc_s * tc_s + rel_s;
  out.clock_drift_s_s =
      eph.af1 + 2.0 * eph.af2_per_s * tc_s + f_s_sqrtm * eph.e * eph.sqrt_a * cos_e * e_dot_rad_s;
  return out;
}

SatState glonass_state(const GlonassEphemeris& eph, GnssTime t_tx) {
  SatState out;
  out.iode = glonass_iode(eph);
  out.healthy = eph.health == 0;
  out.variance_m2 = kGloSigma_m * kGloSigma_m;
  const double dt_s = t_tx - eph.toe;
  // tau_n_s already holds -TauN (the RINEX "SV clock bias"), so no sign flip here.
  out.clock_bias_s = eph.tau_n_s + eph.gamma_n * dt_s;
  out.clock_drift_s_s = eph.gamma_n;

  GloState s = {eph.pos_m[0],   eph.pos_m[1],   eph.pos_m[2],
                eph.vel_m_s[0], eph.vel_m_s[1], eph.vel_m_s[2]};
  if (!(s[0] * s[0] + s[1] * s[1] + s[2] * s[2] > 0.0)) {
    out.healthy = false;
    out.variance_m2 = std::numeric_limits<double>::infinity();
    return out;
  }
  // Fixed 60 s steps towards t with a shorter final step, as RTKLIB, so results agree bit-for-bit
  // in structure with the oracle; the step sign follows the direction of integration.
  double remaining_s = dt_s;
  const double step_s = remaining_s < 0.0 ? -kGloStepMax_s : kGloStepMax_s;
  while (std::fabs(remaining_s) > 1e-9) {
    const double h_s = std::fabs(remaining_s) < kGloStepMax_s ? remaining_s : step_s;
    rk4_step(&s, h_s, eph.acc_m_s2);
    remaining_s -= h_s;
  }
  out.pos_m = Eigen::Vector3d(s[0], s[1], s[2]);
  out.vel_m_s = Eigen::Vector3d(s[3], s[4], s[5]);
  return out;
}

EphemerisStore::EphemerisStore(NavData nav) : nav_(std::move(nav)) { index(); }

void EphemerisStore::index() {
  kepler_by_sat_.assign(kMaxSatIndex, {});
  glonass_by_sat_.assign(kMaxSatIndex, {});
  for (int i = 0; i < static_cast<int>(nav_.kepler.size()); ++i) {
    const SatId sat = nav_.kepler[i].sat;
    if (valid_index(sat)) kepler_by_sat_[sat.index()].push_back(i);
  }
  for (int i = 0; i < static_cast<int>(nav_.glonass.size()); ++i) {
    const SatId sat = nav_.glonass[i].sat;
    if (valid_index(sat) && glonass_toe_on_grid(nav_.glonass[i])) {
      glonass_by_sat_[sat.index()].push_back(i);
    }
  }
  for (auto& list : kepler_by_sat_) {
    std::stable_sort(list.begin(), list.end(),
                     [&](int a, int b) { return nav_.kepler[a].toe < nav_.kepler[b].toe; });
  }
  for (auto& list : glonass_by_sat_) {
    std::stable_sort(list.begin(), list.end(),
                     [&](int a, int b) { return nav_.glonass[a].toe < nav_.glonass[b].toe; });
  }
}

void EphemerisStore::add(const NavData& nav) {
  if (kepler_by_sat_.empty()) index();
  // Same satellite, toe, toc and issue of data (and Galileo data source) is the same message
  // seen twice, e.g. from overlapping nav files.
  auto same_kepler = [](const KeplerEphemeris& a, const KeplerEphemeris& b) {
    return a.sat == b.sat && a.toe == b.toe && a.toc == b.toc && a.iode == b.iode &&
           (a.sat.sys != Constellation::kGalileo || a.codes_on_l2 == b.codes_on_l2);
  };
  for (const KeplerEphemeris& eph : nav.kepler) {
    if (!valid_index(eph.sat)) continue;
    auto& list = kepler_by_sat_[eph.sat.index()];
    const bool dup = std::any_of(list.begin(), list.end(),
                                 [&](int i) { return same_kepler(nav_.kepler[i], eph); });
    if (dup) continue;
    list.push_back(static_cast<int>(nav_.kepler.size()));
    nav_.kepler.push_back(eph);
  }
  for (const GlonassEphemeris& eph : nav.glonass) {
    if (!valid_index(eph.sat) || !glonass_toe_on_grid(eph)) continue;
    auto& list = glonass_by_sat_[eph.sat.index()];
    const bool dup = std::any_of(list.begin(), list.end(),
                                 [&](int i) { return nav_.glonass[i].toe == eph.toe; });
    if (dup) continue;
    list.push_back(static_cast<int>(nav_.glonass.size()));
    nav_.glonass.push_back(eph);
  }
  if (!nav_.gps_iono.valid && nav.gps_iono.valid) nav_.gps_iono = nav.gps_iono;
  if (!nav_.bds_iono.valid && nav.bds_iono.valid) nav_.bds_iono = nav.bds_iono;
  if (!nav_.qzss_iono.valid && nav.qzss_iono.valid) nav_.qzss_iono = nav.qzss_iono;
  if (nav_.leap_seconds < 0) nav_.leap_seconds = nav.leap_seconds;
  index();
}

void EphemerisStore::update_iono(const KlobucharParams& gps, const KlobucharParams& bds,
                                 const KlobucharParams& qzss) {
  if (gps.valid) nav_.gps_iono = gps;
  if (bds.valid) nav_.bds_iono = bds;
  if (qzss.valid) nav_.qzss_iono = qzss;
}

const KeplerEphemeris* EphemerisStore::select_kepler(SatId sat, GnssTime t, double iode) const {
  if (!valid_index(sat) || sat.sys == Constellation::kGlonass || kepler_by_sat_.empty()) {
    return nullptr;
  }
  const KeplerEphemeris* best = nullptr;
  // Ranking: healthy before unhealthy, then nearest toe, then (Galileo) I/NAV before F/NAV since
  // the I/NAV clock serves the common E1 single-frequency user; the first in toe order wins ties.
  auto rank = [](const KeplerEphemeris& e, double dt_s) {
    const bool fnav = e.sat.sys == Constellation::kGalileo && is_gal_fnav(e);
    return std::tuple<bool, double, bool>(!kepler_healthy(e), dt_s, fnav);
  };
  std::tuple<bool, double, bool> best_rank;
  for (int i : kepler_by_sat_[sat.index()]) {
    const KeplerEphemeris& e = nav_.kepler[i];
    if (iode >= 0.0 && e.iode != iode) continue;
    const double dt_s = std::fabs(t - e.toe);
    if (dt_s > validity_window_s(e)) continue;
    const auto r = rank(e, dt_s);
    if (best == nullptr || r < best_rank) {
      best = &e;
      best_rank = r;
    }
  }
  return best;
}

const GlonassEphemeris* EphemerisStore::select_glonass(SatId sat, GnssTime t) const {
  if (!valid_index(sat) || sat.sys != Constellation::kGlonass || glonass_by_sat_.empty()) {
    return nullptr;
  }
  const GlonassEphemeris* best = nullptr;
  std::pair<bool, double> best_rank;
  for (int i : glonass_by_sat_[sat.index()]) {
    const GlonassEphemeris& e = nav_.glonass[i];
    const double dt_s = std::fabs(t - e.toe);
    if (dt_s > kGloWindow_s) continue;
    const std::pair<bool, double> r(e.health != 0, dt_s);
    if (best == nullptr || r < best_rank) {
      best = &e;
      best_rank = r;
    }
  }
  return best;
}

std::optional<SatState> EphemerisStore::compute(SatId sat, GnssTime t_tx, double iode) const {
  if (sat.sys == Constellation::kGlonass) {
    const GlonassEphemeris* eph = select_glonass(sat, t_tx);
    if (eph == nullptr) return std::nullopt;
    if (iode >= 0.0 && glonass_iode(*eph) != iode) {
      // The requested issue may be a neighbour of the nearest one: search for it explicitly.
      eph = nullptr;
      for (int i : glonass_by_sat_[sat.index()]) {
        const GlonassEphemeris& e = nav_.glonass[i];
        if (glonass_iode(e) == iode && std::fabs(t_tx - e.toe) <= kGloWindow_s) eph = &e;
      }
      if (eph == nullptr) return std::nullopt;
    }
    const SatState s = glonass_state(*eph, t_tx);
    if (!std::isfinite(s.variance_m2)) return std::nullopt;
    return s;
  }
  if (sat.sys == Constellation::kSbas) return std::nullopt;  // SBAS orbits are not Keplerian
  const KeplerEphemeris* eph = select_kepler(sat, t_tx, iode);
  if (eph == nullptr) return std::nullopt;
  const SatState s = kepler_state(*eph, t_tx);
  if (!std::isfinite(s.variance_m2)) return std::nullopt;
  return s;
}

// NaN when there is no ephemeris or the broadcast message has no delay for that band (e.g. BDS
// B1C/B2a need CNAV ISCs, Galileo E6), so a caller cannot silently use a wrong zero.
double EphemerisStore::group_delay_s(SatId sat, GnssTime t, int band) const {
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  if (sat.sys == Constellation::kGlonass) {
    // tau_n refers to L1; the L2-L1 delay (delta tau_n) is not in RINEX nav, and is absorbed by
    // the receiver's inter-frequency bias, as in RTKLIB.
    if (select_glonass(sat, t) == nullptr) return kNan;
    return (band == 1 || band == 2) ? 0.0 : kNan;
  }
  const KeplerEphemeris* eph = select_kepler(sat, t);
  if (eph == nullptr) return kNan;
  auto ratio2 = [](double f_hz) { return (kFreqL1_hz / f_hz) * (kFreqL1_hz / f_hz); };
  switch (sat.sys) {
    case Constellation::kGps:
    case Constellation::kQzss:
      // IS-GPS-200 20.3.3.3.3.2: TGD refers to L1; L2 sees gamma = (f1/f2)^2 times it.
      if (band == 1) return eph->tgd_s[0];
      if (band == 2) return ratio2(kFreqL2_hz) * eph->tgd_s[0];
      if (band == 5) return ratio2(kFreqL5_hz) * eph->tgd_s[0];
      return kNan;
    case Constellation::kGalileo: {
      // Galileo OS SIS ICD 5.1.5: the F/NAV clock is the E1/E5a iono-free clock (BGD E1-E5a), the
      // I/NAV clock the E1/E5b one (BGD E1-E5b). For the clock's own signals this is
      // E1: BGD, E5x: (f1/f5x)^2 BGD; the other E5 signal adds (gamma - 1) times its own BGD.
      const double bgd_a = eph->tgd_s[0];
      const double bgd_b = eph->tgd_s[1];
      const double bgd_clock = is_gal_fnav(*eph) ? bgd_a : bgd_b;
      if (band == 1) return bgd_clock;
      if (band == 5) return bgd_clock + (ratio2(kFreqL5_hz) - 1.0) * bgd_a;
      if (band == 7) return bgd_clock + (ratio2(kFreqE5b_hz) - 1.0) * bgd_b;
      return kNan;
    }
    case Constellation::kBeidou:
      // BDS ICD B1I 5.2.4.10: the D1/D2 clock refers to B3I; B1I adds TGD1, B2I adds TGD2.
      if (band == 2) return eph->tgd_s[0];
      if (band == 7) return eph->tgd_s[1];
      if (band == 6) return 0.0;
      return kNan;
    default:
      return kNan;
  }
}

}  // namespace canyon
