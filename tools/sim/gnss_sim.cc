// GNSS observation simulation: geometry, ray-traced propagation class, errors and lock state.
#include "tools/sim/gnss_sim.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <limits>
#include <numbers>
#include <set>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "tools/sim/rng.h"

namespace canyon::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kRateStep_s = 0.5;  // central difference for the range rate
constexpr std::int64_t kMaxAmbiguity = 100000;
constexpr double kMaxRelativeAmplitude = 0.98;  // a reflection weaker than the direct path

double db_to_ratio(double db) { return std::pow(10.0, db / 10.0); }

std::array<char, 3> signal_code(Constellation sys) {
  return sys == Constellation::kBeidou ? std::array<char, 3>{'2', 'I', 0}
                                       : std::array<char, 3>{'1', 'C', 0};
}
int signal_band(Constellation sys) { return sys == Constellation::kBeidou ? 2 : 1; }

// The tracked propagation path of a lock: direct (wall -1 and not nlos) or one reflector.
struct PathKey {
  bool nlos = false;
  int wall = 0;
  int wall2 = -1;  // the second wall of a two-bounce path, or kDiffractedPath
  bool operator==(const PathKey&) const = default;
};
constexpr int kDiffractedPath = -2;  // PathKey::wall2 of a path over `wall`'s roof edge
constexpr int kScatteredPath = -3;   // PathKey::wall2 of a diffusely scattered path

// The propagation effects the building model lacks (ReceiverModel's fade, blocker and diffuse
// scattering keys), per satellite; drawn from ReceiverState::fx only when their keys are on.
struct SatEffects {
  bool fade_valid = false;
  double fade_db = 0.0;
  double blocker_left_s = 0.0;  // > 0: a blocker is on the direct path
  bool scatter_valid = false;   // the satellite is on a scattered path with this excess
  double scatter_excess_m = 0.0;
};

struct Lock {
  bool tracking = false;
  std::int64_t ambiguity = 0;
  PathKey path;
};

struct ReceiverState {
  Rng rng;
  double bias_s = 0.0;
  double drift_s_s = 0.0;
  std::array<Lock, kMaxSatIndex> locks{};
  // A stream of its own for the effects, so that with them off (the presets) `rng` draws exactly
  // what it drew before they existed.
  Rng fx;
  std::array<SatEffects, kMaxSatIndex> effects{};
  explicit ReceiverState(std::uint64_t seed) : rng(seed), fx(seed ^ 0xD1B54A32D192ED03ULL) {}
};

// What reaches the antenna from one satellite.
struct Link {
  bool tracked_path = false;  // something arrives (direct or reflection)
  LinkClass cls = LinkClass::kLos;
  double cn0_dbhz = 0.0;  // true C/N0 of the tracked signal (before the measurement noise)
  double code_err_m = 0.0;
  double phase_err_m = 0.0;
  double rate_err_m_s = 0.0;  // d(path)/dt
  double excess_m = 0.0;
  PathKey path;
  PathMechanism mechanism = PathMechanism::kBlocked;
  bool scattered = false;  // the tracked path is the diffusely scattered one
};

std::vector<SatId> candidate_sats(const Scenario& sc) {
  std::vector<SatId> out;
  auto add = [&](Constellation sys, int max_prn) {
    for (int prn = 1; prn <= max_prn; ++prn)
      out.push_back(SatId{sys, static_cast<std::uint8_t>(prn)});
  };
  if (sc.use_gps) add(Constellation::kGps, 32);
  if (sc.use_galileo) add(Constellation::kGalileo, 36);
  if (sc.use_beidou) add(Constellation::kBeidou, 63);
  if (sc.use_qzss) add(Constellation::kQzss, 10);
  // RINEX order (G, E, C, J as SatId sorts by system then PRN) keeps the files tidy.
  std::sort(out.begin(), out.end());
  return out;
}

double iono_delay_m(const EphemerisStore& eph, SatId sat, GnssTime t, double lat, double lon,
                    double az, double el) {
  // Same choice of model as the solver (core/gnss/spp.cc): BDS coefficients for BDS when
  // broadcast, else GPS Klobuchar scaled to the signal's frequency.
  const double f_hz = sat.sys == Constellation::kBeidou ? kFreqB1I_hz : kFreqL1_hz;
  if (sat.sys == Constellation::kBeidou && eph.bds_iono().valid) {
    return kSpeedOfLight_m_s * klobuchar_bds_delay_s(eph.bds_iono(), t, lat, lon, az, el) *
           iono_frequency_scale(kFreqB1I_hz, f_hz);
  }
  if (eph.gps_iono().valid) {
    return kSpeedOfLight_m_s * klobuchar_gps_delay_s(eph.gps_iono(), t, lat, lon, az, el) *
           iono_frequency_scale(kFreqL1_hz, f_hz);
  }
  return 0.0;
}

// A blocked signal's diffusely scattered path (ReceiverModel::diffuse_scattering) replaces the
// model's specular or diffracted one (or nothing) when it is stronger. The model's mechanism
// (sat_classes.csv) stays the geometric one; the excess path is the lock's (apply_effects).
Link scatter(const ReceiverModel& m, double cn0_el, Link link) {
  if (!m.diffuse_scattering) return link;
  const double cn0 = cn0_el - m.scatter_loss_db;
  if (link.tracked_path && link.cn0_dbhz >= cn0) return link;
  link.tracked_path = true;
  link.scattered = true;
  link.cls = LinkClass::kNlos;
  link.cn0_dbhz = cn0;
  link.code_err_m = link.phase_err_m = link.excess_m = 0.0;
  link.rate_err_m_s = 0.0;
  link.path = PathKey{true, -1, kScatteredPath};
  return link;
}

// Class, power and path errors of one satellite at a receiver in the scene (scene == null: open
// sky, direct path only).
Link propagate(const Scenario& sc, const Scene* scene, const Eigen::Vector3d& p_enu,
               const Eigen::Vector3d& v_enu, const Eigen::Vector3d& u_enu, double el_rad,
               double t_scene_s, Constellation sys) {
  const ReceiverModel& m = sc.receiver;
  Link link;
  const double cn0_el = cn0_direct_dbhz(m, el_rad);
  if (scene == nullptr) {
    link.tracked_path = true;
    link.cn0_dbhz = cn0_el;
    link.mechanism = PathMechanism::kDirect;
    return link;
  }
  constexpr double kSky_m = std::numeric_limits<double>::infinity();
  const bool blocked = scene->blocked(p_enu, u_enu, kSky_m, t_scene_s);
  const double foliage_direct_db = blocked ? 0.0 : scene->foliage_loss_db(p_enu, u_enu, kSky_m);
  std::vector<Reflection> refl;
  scene->reflections(p_enu, u_enu, t_scene_s, m.max_reflection_distance_m, m.bus_reflections,
                     &refl);
  // Strongest reflection (least foliage), ties to the shortest excess path.
  const Reflection* best = nullptr;
  for (const Reflection& r : refl) {
    if (best == nullptr || r.foliage_db < best->foliage_db - 1e-9 ||
        (std::fabs(r.foliage_db - best->foliage_db) <= 1e-9 && r.excess_m < best->excess_m)) {
      best = &r;
    }
  }
  if (!blocked) {
    link.tracked_path = true;
    link.cn0_dbhz = cn0_el - foliage_direct_db;
    if (best == nullptr) {
      link.cls = LinkClass::kLos;
      link.mechanism = PathMechanism::kDirect;
      return link;
    }
    link.cls = LinkClass::kMultipath;
    link.mechanism = PathMechanism::kMultipath;
    link.excess_m = best->excess_m;
    const double rel_db = m.reflection_loss_db + best->foliage_db - foliage_direct_db;
    const double alpha = std::min(kMaxRelativeAmplitude, std::pow(10.0, -rel_db / 20.0));
    const double lambda = carrier_wavelength_m(sys);
    const double theta = 2.0 * kPi * best->excess_m / lambda + kPi;
    const std::complex<double> composite = 1.0 + std::polar(alpha, theta);
    link.code_err_m = multipath_code_error_m(best->excess_m, alpha * std::cos(theta),
                                             chip_length_m(sys), m.correlator_spacing_chips);
    link.phase_err_m = lambda * std::arg(composite) / (2.0 * kPi);
    link.cn0_dbhz += 20.0 * std::log10(std::abs(composite));
    return link;
  }
  double loss_db = m.reflection_loss_db;
  std::vector<Reflection> twice;
  if (best == nullptr && m.two_bounce_distance_m > 0.0) {
    scene->double_reflections(p_enu, u_enu, t_scene_s, m.two_bounce_distance_m, &twice);
    for (const Reflection& r : twice) {
      if (best == nullptr || r.foliage_db < best->foliage_db - 1e-9 ||
          (std::fabs(r.foliage_db - best->foliage_db) <= 1e-9 && r.excess_m < best->excess_m)) {
        best = &r;
      }
    }
    loss_db = 2.0 * m.reflection_loss_db;
  }
  // Over the roof edge of the facade the direct ray enters (both legs clear of everything else:
  // one edge; paths over two edges lose far more and are not modelled).
  const double lambda = carrier_wavelength_m(sys);
  Diffraction diff;
  double diff_loss_db = INFINITY, diff_foliage_db = 0.0;
  FacadeHit entry;
  if (m.edge_diffraction && scene->first_facade_hit(p_enu, u_enu, kSky_m, &entry)) {
    const Wall& w = scene->walls()[static_cast<std::size_t>(entry.wall_id)];
    if (roof_edge_diffraction(w, p_enu, u_enu, lambda, &diff)) {
      const Eigen::Vector3d leg = diff.edge_point_m - p_enu;
      const double leg_m = leg.norm();
      const Eigen::Vector3d leg_dir = leg / leg_m;
      // The edge itself is the building's: stop the legs a centimetre short of it.
      constexpr double kEdgeClear_m = 0.01;
      const Eigen::Vector3d above_edge =
          diff.edge_point_m + Eigen::Vector3d(0.0, 0.0, kEdgeClear_m);
      if (!scene->blocked(p_enu, leg_dir, leg_m - kEdgeClear_m, t_scene_s) &&
          !scene->blocked(above_edge, u_enu, kSky_m, t_scene_s)) {
        diff_loss_db = knife_edge_loss_db(diff.nu) + m.diffraction_loss_db;
        diff_foliage_db = scene->foliage_loss_db(p_enu, leg_dir, leg_m);
      }
    }
  }
  const bool diffracted =
      std::isfinite(diff_loss_db) &&
      (best == nullptr || diff_loss_db + diff_foliage_db < loss_db + best->foliage_db);
  if (diffracted) {
    link.tracked_path = true;
    link.cls = LinkClass::kNlos;
    link.mechanism = PathMechanism::kDiffracted;
    link.excess_m = diff.excess_m;
    link.code_err_m = diff.excess_m;
    link.phase_err_m = diff.excess_m;
    link.cn0_dbhz = cn0_el - diff_loss_db - diff_foliage_db;
    link.path = PathKey{true, entry.wall_id, kDiffractedPath};
    // d Delta / dt at a fixed edge point (Q is stationary in Delta, so its own motion along the
    // edge does not enter to first order): (u - w_hat) . v.
    const Eigen::Vector3d w_hat = (diff.edge_point_m - p_enu).normalized();
    link.rate_err_m_s = (u_enu - w_hat).dot(v_enu);
    return scatter(m, cn0_el, link);
  }
  if (best == nullptr) return scatter(m, cn0_el, link);  // nothing reflected or diffracted
  link.tracked_path = true;
  link.cls = LinkClass::kNlos;
  link.mechanism = best->wall_id2 >= 0 ? PathMechanism::kTwoBounce : PathMechanism::kReflected;
  link.excess_m = best->excess_m;
  link.code_err_m = best->excess_m;
  link.phase_err_m = best->excess_m;
  link.cn0_dbhz = cn0_el - loss_db - best->foliage_db;
  link.path = PathKey{true, best->wall_id, best->wall_id2};
  // excess = (p - p') . u with p' the receiver's image (the mirror maps M of the walls applied to
  // p), so d excess / dt = ((I - L) v) . u with L the product of the mirrors' linear parts.
  // Satellite motion (~1e-4 rad/s) and bus motion are left out: both well below the Doppler
  // noise for reflectors metres away.
  auto reflect = [](const Eigen::Vector3d& n, const Eigen::Vector3d& v) {
    return Eigen::Vector3d(v - 2.0 * v.dot(n) * n);
  };
  Eigen::Vector3d image_v = reflect(best->normal, v_enu);
  if (best->wall_id2 >= 0) {
    const Wall& b = scene->walls()[static_cast<std::size_t>(best->wall_id)];
    image_v = reflect(Eigen::Vector3d(b.normal.x(), b.normal.y(), 0.0), image_v);
  }
  link.rate_err_m_s = (v_enu - image_v).dot(u_enu);
  return scatter(m, cn0_el, link);
}

// The effects the building model lacks, on one satellite's link at one epoch, dt_s after the
// previous epoch (0: none before, every state starts afresh). Draws from fx only for the keys
// that are on, in a fixed order, so the same seed gives the same bytes.
void apply_effects(const ReceiverModel& m, double el_rad, double dt_s, Rng& fx, SatEffects* e,
                   Link* link) {
  const double gap_s = 5.0 * std::max(m.cn0_fade_tau_s, 1.0);
  if (!(dt_s > 0.0) || dt_s > gap_s) *e = SatEffects{};
  if (m.cn0_fade_sigma_db > 0.0) {
    if (!e->fade_valid) {
      e->fade_db = m.cn0_fade_sigma_db * fx.normal();
      e->fade_valid = true;
    } else {
      const double phi = std::exp(-dt_s / m.cn0_fade_tau_s);
      e->fade_db =
          phi * e->fade_db + std::sqrt(1.0 - phi * phi) * m.cn0_fade_sigma_db * fx.normal();
    }
    link->cn0_dbhz += e->fade_db;
  }
  if (m.blocker_rate_hz > 0.0) {
    const bool direct =
        link->mechanism == PathMechanism::kDirect || link->mechanism == PathMechanism::kMultipath;
    e->blocker_left_s = std::max(0.0, e->blocker_left_s - dt_s);
    if (direct && !(e->blocker_left_s > 0.0)) {
      const double el_deg = el_rad * 180.0 / kPi;
      const double rate_hz =
          m.blocker_rate_hz * std::max(0.0, 1.0 - el_deg / m.blocker_max_elevation_deg);
      // A satellite first seen is blocked with the stationary probability rate d / (1 + rate d).
      const double p =
          dt_s > 0.0 ? 1.0 - std::exp(-rate_hz * dt_s)
                     : rate_hz * m.blocker_duration_s / (1.0 + rate_hz * m.blocker_duration_s);
      if (fx.uniform() < p) {
        double u = fx.uniform();
        while (u <= 0.0) u = fx.uniform();
        e->blocker_left_s = -m.blocker_duration_s * std::log(u);
      }
    }
    if (direct && e->blocker_left_s > 0.0) link->cn0_dbhz -= m.blocker_loss_db;
  }
  if (link->scattered) {
    if (!e->scatter_valid) {
      double u = fx.uniform();
      while (u <= 0.0) u = fx.uniform();
      e->scatter_excess_m = m.scatter_excess_min_m - m.scatter_excess_mean_m * std::log(u);
      e->scatter_valid = true;
    }
    link->excess_m = e->scatter_excess_m;
    link->code_err_m = e->scatter_excess_m;
    link->phase_err_m = e->scatter_excess_m;
  } else {
    e->scatter_valid = false;
  }
}

}  // namespace

double knife_edge_loss_db(double nu) {
  if (nu <= -0.78) return 0.0;
  const double a = nu - 0.1;
  return 6.9 + 20.0 * std::log10(std::sqrt(a * a + 1.0) + a);
}

bool roof_edge_diffraction(const Wall& wall, const Eigen::Vector3d& p, const Eigen::Vector3d& u,
                           double lambda_m, Diffraction* out) {
  const Eigen::Vector3d a(wall.a_m.x(), wall.a_m.y(), wall.height_m);
  const Eigen::Vector3d b(wall.b_m.x(), wall.b_m.y(), wall.height_m);
  const double len = (b - a).norm();
  if (!(len > 1e-9)) return false;
  const Eigen::Vector3d e = (b - a) / len;
  const Eigen::Vector3d w0 = a - p;
  const double c = e.dot(u);
  const double r = (w0 - w0.dot(e) * e).norm();
  const double tau =
      std::clamp(c * r / std::sqrt(std::max(1e-12, 1.0 - c * c)) - w0.dot(e), 0.0, len);
  const Eigen::Vector3d w = w0 + tau * e;
  const double excess = w.norm() - w.dot(u);
  if (!(excess >= 0.0)) return false;
  out->edge_point_m = a + tau * e;
  out->excess_m = excess;
  out->nu = 2.0 * std::sqrt(excess / lambda_m);
  return true;
}

std::string_view to_string(LinkClass c) {
  switch (c) {
    case LinkClass::kLos:
      return "LOS";
    case LinkClass::kNlos:
      return "NLOS";
    case LinkClass::kMultipath:
      return "MULTIPATH";
  }
  return "LOS";
}

std::string_view to_string(PathMechanism m) {
  switch (m) {
    case PathMechanism::kDirect:
      return "LOS";
    case PathMechanism::kMultipath:
      return "MULTIPATH";
    case PathMechanism::kReflected:
      return "NLOS_REFLECTED";
    case PathMechanism::kTwoBounce:
      return "NLOS_TWO_BOUNCE";
    case PathMechanism::kDiffracted:
      return "DIFFRACTED";
    case PathMechanism::kBlocked:
      return "BLOCKED";
  }
  return "BLOCKED";
}

SceneFrame::SceneFrame(const Scenario& sc)
    : origin_ecef_m(geo::llh_to_ecef(Eigen::Vector3d(sc.lat0_rad, sc.lon0_rad, sc.h0_m))),
      ecef_to_enu(geo::ecef_to_enu_rotation(sc.lat0_rad, sc.lon0_rad)) {}

double cn0_direct_dbhz(const ReceiverModel& m, double el_rad) {
  const double s = std::max(0.0, std::sin(el_rad));
  return m.cn0_horizon_dbhz + (m.cn0_zenith_dbhz - m.cn0_horizon_dbhz) * std::sqrt(s);
}

double code_sigma_m(const ReceiverModel& m, double cn0_dbhz, double chip_m) {
  const double cn0 = db_to_ratio(cn0_dbhz);
  const double d = m.correlator_spacing_chips;
  return chip_m * std::sqrt(m.dll_bandwidth_hz * d / (2.0 * cn0) *
                            (1.0 + 2.0 / (m.integration_time_s * cn0 * (2.0 - d))));
}

double phase_sigma_cycles(const ReceiverModel& m, double cn0_dbhz) {
  const double cn0 = db_to_ratio(cn0_dbhz);
  return std::sqrt(m.pll_bandwidth_hz / cn0 * (1.0 + 1.0 / (2.0 * m.integration_time_s * cn0))) /
         (2.0 * kPi);
}

double doppler_sigma_hz(const ReceiverModel& m, double cn0_dbhz) {
  return m.doppler_noise_hz * std::pow(10.0, (45.0 - cn0_dbhz) / 20.0);
}

double multipath_code_error_m(double delay_m, double a, double chip_m, double spacing_chips) {
  if (!(delay_m > 0.0) || a == 0.0) return 0.0;
  const double s = 0.5 * spacing_chips * chip_m;
  auto tri = [chip_m](double x) { return std::max(0.0, 1.0 - std::fabs(x) / chip_m); };
  // E - L of the composite correlation at replica offset tau; increasing in [-s, s] for |a| < 1
  // (the direct part has slope 2 / Tc, the reflected part at most 2 |a| / Tc), so bisection
  // finds its single zero there.
  auto disc = [&](double tau) {
    return tri(tau - s) - tri(tau + s) + a * (tri(tau - s - delay_m) - tri(tau + s - delay_m));
  };
  double lo = -s, hi = s;
  for (int i = 0; i < 80; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (disc(mid) > 0.0) {
      hi = mid;
    } else {
      lo = mid;
    }
  }
  return 0.5 * (lo + hi);
}

double carrier_wavelength_m(Constellation sys) {
  return kSpeedOfLight_m_s / (sys == Constellation::kBeidou ? kFreqB1I_hz : kFreqL1_hz);
}

double chip_length_m(Constellation sys) {
  // GPS/QZSS L1 C/A and Galileo E1 at 1.023 Mcps (E1's BOC(1,1) taken as BPSK), BDS B1I 2.046.
  return kSpeedOfLight_m_s / (sys == Constellation::kBeidou ? 2.046e6 : 1.023e6);
}

bool sat_geometry(const EphemerisStore& eph, SatId sat, GnssTime t_rx,
                  const Eigen::Vector3d& rx_ecef_m, SatGeometry* out) {
  double tau_s = 0.075;
  for (int iter = 0; iter < 5; ++iter) {
    const GnssTime t_tx = t_rx.plus_s(-tau_s);
    const std::optional<SatState> st = eph.compute(sat, t_tx);
    if (!st || !st->pos_m.allFinite()) return false;
    // The satellite position in the ECEF frame of the receive time: the Earth turned by
    // omega tau while the signal travelled (the exact form of the Sagnac correction).
    const double th = kOmegaEarth_rad_s * tau_s;
    const double c = std::cos(th), s = std::sin(th);
    const Eigen::Vector3d p(c * st->pos_m.x() + s * st->pos_m.y(),
                            -s * st->pos_m.x() + c * st->pos_m.y(), st->pos_m.z());
    out->t_tx = t_tx;
    out->state = *st;
    out->pos_rx_frame_m = p;
    out->range_m = (p - rx_ecef_m).norm();
    tau_s = out->range_m / kSpeedOfLight_m_s;
  }
  const KeplerEphemeris* k = eph.select_kepler(sat, out->t_tx);
  out->kepler_index = k == nullptr ? -1 : static_cast<int>(k - eph.nav().kepler.data());
  return true;
}

namespace {

// Both entry points: the epochs `tags`, scenario time from t0; uniform_interval_s > 0 steps the
// clocks by it (the preset schedule, bit for bit as before), else by the tags' differences.
Result<GnssSimOutput> simulate_epochs(const Scenario& sc, const EphemerisStore& eph,
                                      const Scene& scene, const Trajectory& trajectory,
                                      const std::vector<GnssTime>& tags, GnssTime t0,
                                      double uniform_interval_s) {
  GnssSimOutput out;
  const SceneFrame frame(sc);
  const std::vector<SatId> sats = candidate_sats(sc);
  const ReceiverModel& m = sc.receiver;
  const int n_epochs = static_cast<int>(tags.size());
  if (n_epochs == 0) return Error{"no GNSS epoch to simulate"};
  std::set<int> used;
  std::uint64_t seed_state = sc.seed;
  ReceiverState rover(Rng::splitmix(&seed_state));
  ReceiverState base(Rng::splitmix(&seed_state));
  for (ReceiverState* r : {&rover, &base}) {
    r->bias_s = m.clock_bias_s;
    r->drift_s_s = m.clock_drift_s_s;
  }
  // The base's clock starts elsewhere: a different receiver.
  base.bias_s = -0.5 * m.clock_bias_s;
  const double mask_rad = m.elevation_mask_deg * kPi / 180.0;
  const Eigen::Vector3d base_ecef =
      geo::llh_to_ecef(Eigen::Vector3d(sc.base_lat_rad, sc.base_lon_rad, sc.base_h_m));
  out.base_ecef_m = base_ecef;
  out.rover_approx_ecef_m = frame.to_ecef(trajectory.at(0.0).pos_m);

  auto run_epoch = [&](ReceiverState& rs, bool is_rover, int k, ObsEpoch* epoch) {
    const GnssTime tag = tags[static_cast<std::size_t>(k)];
    // Time since the previous epoch (0 at the first: the effects start afresh).
    const double dt_prev_s = k > 0 ? tag - tags[static_cast<std::size_t>(k) - 1] : 0.0;
    epoch->t = tag;
    epoch->flag = 0;
    epoch->sats.clear();
    const GnssTime t_rx = tag.plus_s(-rs.bias_s);
    const double t_scene_s = t_rx - t0;
    Eigen::Vector3d p_enu = Eigen::Vector3d::Zero(), v_enu = Eigen::Vector3d::Zero();
    Eigen::Vector3d p_ecef = base_ecef, v_ecef = Eigen::Vector3d::Zero();
    if (is_rover) {
      const VehicleState vs = trajectory.at(std::clamp(t_scene_s, 0.0, trajectory.duration_s()));
      p_enu = vs.pos_m;
      v_enu = vs.vel_m_s;
      p_ecef = frame.to_ecef(p_enu);
      v_ecef = frame.ecef_to_enu.transpose() * v_enu;
    }
    const Eigen::Vector3d llh = geo::ecef_to_llh(p_ecef);
    // In a GNSS outage (a tunnel) the rover tracks nothing and loses every lock.
    const bool outage = is_rover && sc.in_gnss_outage(t_scene_s);
    for (SatId sat : sats) {
      Lock& lock = rs.locks[static_cast<std::size_t>(sat.index())];
      if (outage) {
        lock.tracking = false;
        continue;
      }
      SatGeometry g;
      if (!sat_geometry(eph, sat, t_rx, p_ecef, &g) || !g.state.healthy) {
        lock.tracking = false;
        continue;
      }
      const geo::AzEl ae = geo::azimuth_elevation(p_ecef, g.pos_rx_frame_m);
      if (ae.el_rad <= 0.0 || ae.el_rad < mask_rad) {
        lock.tracking = false;
        rs.effects[static_cast<std::size_t>(sat.index())] = SatEffects{};
        continue;
      }
      const Eigen::Vector3d u_ecef = (g.pos_rx_frame_m - p_ecef) / g.range_m;
      const Eigen::Vector3d u_enu = frame.ecef_to_enu * u_ecef;
      Link link = propagate(sc, is_rover ? &scene : nullptr, p_enu, v_enu, u_enu, ae.el_rad,
                            t_scene_s, sat.sys);
      apply_effects(m, ae.el_rad, dt_prev_s, rs.fx,
                    &rs.effects[static_cast<std::size_t>(sat.index())], &link);
      if (is_rover && !link.tracked_path) ++out.n_blocked;
      const double threshold =
          lock.tracking ? m.tracking_threshold_dbhz : m.acquisition_threshold_dbhz;
      const bool tracked = link.tracked_path && link.cn0_dbhz >= threshold;
      if (is_rover) {
        out.sat_classes.push_back(SatClassRow{
            tag, sat, ae.az_rad, ae.el_rad, link.mechanism, link.excess_m,
            link.tracked_path ? link.cn0_dbhz : std::numeric_limits<double>::quiet_NaN(), tracked});
      }
      if (!tracked) {
        lock.tracking = false;
        continue;
      }
      std::uint8_t lli = 0;
      if (!lock.tracking || !(lock.path == link.path)) {
        lock.tracking = true;
        lock.path = link.path;
        lock.ambiguity = rs.rng.integer(-kMaxAmbiguity, kMaxAmbiguity);
        lli = 1;
      }
      if (g.kepler_index >= 0) used.insert(g.kepler_index);
      // Range rate by central difference, the receiver moving on its velocity.
      SatGeometry g0, g1;
      const bool rate_ok =
          sat_geometry(eph, sat, t_rx.plus_s(-kRateStep_s), p_ecef - v_ecef * kRateStep_s, &g0) &&
          sat_geometry(eph, sat, t_rx.plus_s(kRateStep_s), p_ecef + v_ecef * kRateStep_s, &g1);
      // The carrier's atmosphere T - I at t_rx + dt (the receiver's height and latitude are
      // constant to the centimetre over a second): its rate belongs in the Doppler, and near the
      // horizon the slant tropospheric delay changes by metres per second.
      auto carrier_atmosphere_m = [&](const SatGeometry& gg, const Eigen::Vector3d& rx, GnssTime t,
                                      double* iono_out, double* tropo_out) {
        const geo::AzEl a = geo::azimuth_elevation(rx, gg.pos_rx_frame_m);
        const double iono = iono_delay_m(eph, sat, t, llh.x(), llh.y(), a.az_rad, a.el_rad) *
                            (1.0 + sc.atmosphere.iono_model_error);
        const double tropo = saastamoinen_delay_m(llh.x(), llh.z(), a.el_rad) *
                             (1.0 + sc.atmosphere.tropo_model_error);
        if (iono_out != nullptr) *iono_out = iono;
        if (tropo_out != nullptr) *tropo_out = tropo;
        return tropo - iono;
      };
      double range_rate_m_s = 0.0;
      if (rate_ok) {
        const double atm0 = carrier_atmosphere_m(g0, p_ecef - v_ecef * kRateStep_s,
                                                 t_rx.plus_s(-kRateStep_s), nullptr, nullptr);
        const double atm1 = carrier_atmosphere_m(g1, p_ecef + v_ecef * kRateStep_s,
                                                 t_rx.plus_s(kRateStep_s), nullptr, nullptr);
        range_rate_m_s = (g1.range_m - g0.range_m + atm1 - atm0) / (2.0 * kRateStep_s);
      }
      double iono_m = 0.0, tropo_m = 0.0;
      carrier_atmosphere_m(g, p_ecef, t_rx, &iono_m, &tropo_m);
      const int band = signal_band(sat.sys);
      const double tgd_s = eph.group_delay_s(sat, g.t_tx, band);
      const double tgd_m = std::isfinite(tgd_s) ? kSpeedOfLight_m_s * tgd_s : 0.0;
      const double lambda = carrier_wavelength_m(sat.sys);
      const double clock_m = kSpeedOfLight_m_s * (rs.bias_s - g.state.clock_bias_s);

      const double sigma_code = code_sigma_m(m, link.cn0_dbhz, chip_length_m(sat.sys));
      const double sigma_phase = phase_sigma_cycles(m, link.cn0_dbhz);
      const double sigma_dop = doppler_sigma_hz(m, link.cn0_dbhz);
      const double n_code = rs.rng.normal(), n_phase = rs.rng.normal(), n_dop = rs.rng.normal();
      const double n_cn0 = rs.rng.normal();

      SatObs so;
      so.sat = sat;
      so.n_signals = 1;
      SignalObs& sig = so.signals[0];
      sig.code = signal_code(sat.sys);
      sig.band = static_cast<std::uint8_t>(band);
      sig.pseudorange_m =
          g.range_m + clock_m + tgd_m + iono_m + tropo_m + link.code_err_m + sigma_code * n_code;
      sig.carrier_cycles = (g.range_m + clock_m - iono_m + tropo_m + link.phase_err_m) / lambda +
                           static_cast<double>(lock.ambiguity) + sigma_phase * n_phase;
      sig.doppler_hz =
          -(range_rate_m_s + kSpeedOfLight_m_s * (rs.drift_s_s - g.state.clock_drift_s_s) +
            link.rate_err_m_s) /
              lambda +
          sigma_dop * n_dop;
      sig.cn0_dbhz = std::max(1.0, link.cn0_dbhz + m.cn0_noise_db * n_cn0);
      sig.lli = lli;
      epoch->sats.push_back(so);
      if (is_rover) {
        out.labels.push_back(SignalLabel{tag, sat, link.cls, link.excess_m});
        switch (link.cls) {
          case LinkClass::kLos:
            ++out.n_los;
            break;
          case LinkClass::kNlos:
            ++out.n_nlos;
            break;
          case LinkClass::kMultipath:
            ++out.n_multipath;
            break;
        }
      }
    }
    (is_rover ? out.rover_clock : out.base_clock).push_back({tag, rs.bias_s, rs.drift_s_s});
    // Clock for the next epoch: integrated drift plus random walks.
    double dt = uniform_interval_s;
    if (!(dt > 0.0)) {
      dt = k + 1 < n_epochs ? tags[static_cast<std::size_t>(k) + 1] - tag : sc.interval_s;
    }
    rs.bias_s += rs.drift_s_s * dt + m.clock_bias_rw_s * std::sqrt(dt) * rs.rng.normal();
    rs.drift_s_s += m.clock_drift_rw_s_s * std::sqrt(dt) * rs.rng.normal();
  };

  out.rover.resize(static_cast<std::size_t>(n_epochs));
  if (sc.has_base) out.base.resize(static_cast<std::size_t>(n_epochs));
  const double max_gap_s = 5.0 * sc.interval_s;
  for (int k = 0; k < n_epochs; ++k) {
    const GnssTime tag = tags[static_cast<std::size_t>(k)];
    if (k > 0 && tag - tags[static_cast<std::size_t>(k) - 1] > max_gap_s) {
      for (ReceiverState* r : {&rover, &base}) {
        for (Lock& l : r->locks) l.tracking = false;
        for (SatEffects& e : r->effects) e = SatEffects{};
      }
    }
    run_epoch(rover, true, k, &out.rover[static_cast<std::size_t>(k)]);
    if (sc.has_base) run_epoch(base, false, k, &out.base[static_cast<std::size_t>(k)]);
    const double t = std::clamp(tag - t0, 0.0, trajectory.duration_s());
    out.truth_t.push_back(tag);
    out.truth_llh.push_back(geo::ecef_to_llh(frame.to_ecef(trajectory.at(t).pos_m)));
  }
  out.used_kepler.assign(used.begin(), used.end());
  if (out.used_kepler.empty()) {
    return Error{"no satellite of the enabled systems has a valid ephemeris between " +
                 to_iso_string(tags.front(), TimeSystem::kGpst, 0) + " and " +
                 to_iso_string(tags.back(), TimeSystem::kGpst, 0) +
                 " GPST in the nav file(s): pick a start_gpst inside their validity (--start)"};
  }
  return out;
}

}  // namespace

Result<GnssSimOutput> simulate_gnss(const Scenario& sc, const EphemerisStore& eph,
                                    const Scene& scene, const Trajectory& trajectory) {
  const int n_epochs = static_cast<int>(std::floor(sc.duration_s / sc.interval_s + 1e-9)) + 1;
  std::vector<GnssTime> tags;
  tags.reserve(static_cast<std::size_t>(n_epochs));
  for (int k = 0; k < n_epochs; ++k) tags.push_back(sc.start.plus_s(k * sc.interval_s));
  return simulate_epochs(sc, eph, scene, trajectory, tags, sc.start, sc.interval_s);
}

Result<GnssSimOutput> simulate_gnss_at(const Scenario& sc, const EphemerisStore& eph,
                                       const Scene& scene, const Trajectory& trajectory,
                                       const std::vector<GnssTime>& tags, GnssTime t0) {
  if (!std::is_sorted(tags.begin(), tags.end())) return Error{"GNSS epochs not sorted"};
  return simulate_epochs(sc, eph, scene, trajectory, tags, t0, 0.0);
}

}  // namespace canyon::sim
