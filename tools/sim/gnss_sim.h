// GNSS half of the simulator: per satellite and epoch, exact broadcast-ephemeris geometry, ray
// traced LOS / NLOS / multipath against the scene, C/N0, code and carrier errors, clocks.
//
// Measurement model (receiver tag T = true GPST receive time + receiver clock bias b):
//   P = rho + c (b - dts) + c TGD + I (1 + e_i) + T_tropo (1 + e_t) + path + n_code
//   L = (rho + c (b - dts) - I (1 + e_i) + T_tropo (1 + e_t) + path_phase) / lambda + N + n_phase
//   D = -(d rho/dt + c (db/dt - d dts/dt) + d path/dt) / lambda + n_doppler
// rho is the geometric range from the satellite position at its transmit time (iterated) to the
// receiver, in the ECEF frame of the receive time (Sagnac by rotating the satellite); dts is the
// broadcast clock with the relativistic term, TGD the broadcast group delay of the band
// (EphemerisStore::group_delay_s), I Klobuchar (GPS L1, or BDS B1I with the BDS coefficients),
// T_tropo Saastamoinen, both at the true receiver position and e_i, e_t the scenario's model
// errors. "path" is 0 for LOS, the true excess path for NLOS (direct blocked, reflection
// tracked) and the DLL multipath error for MULTIPATH (direct and a reflection). A blocked signal
// with no one-bounce path may still arrive by two bounces between facades (2 x reflection loss),
// the dominant NLOS mechanism in narrow canyons; it is labelled NLOS with its excess path. A
// blocked signal may also be diffracted over the roof edge of the facade that blocks it
// (knife-edge loss J(nu), roof_edge_diffraction below); the stronger of that and the best
// reflection is tracked, labelled NLOS with the diffracted path's (centimetre) excess.
//
// DLL multipath model: coherent early-minus-late discriminator with spacing d chips on the ideal
// triangular correlation of a BPSK code (infinite front-end bandwidth). With the reflection at
// delay delta, relative amplitude alpha and carrier phase theta (reflection adds pi), a = alpha
// cos(theta), half spacing s = d Tc / 2, the tracking error is the zero of E - L:
//   a delta / (1 + a)           for delta <= s + tau  (reflection peak between the correlators)
//   a s                         while both correlators sit on the reflection's rising edge
//   a (Tc + s - delta) / (2 - a) while only the late correlator still sees it
//   0                           for delta >= Tc + s (beyond a chip: no code multipath)
// The carrier follows the composite phase atan2(alpha sin theta, 1 + alpha cos theta) and the
// C/N0 the composite amplitude |1 + alpha e^(i theta)|.
//
// Lock: a signal is acquired at acquisition_threshold_dbhz, kept to tracking_threshold_dbhz;
// each new lock (first, after a loss, or when the tracked path changes between direct and a
// reflector) draws a new integer ambiguity and sets the LLI slip bit on that epoch.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/types.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim_interfaces.h"

namespace canyon::sim {

enum class LinkClass : std::uint8_t { kLos, kNlos, kMultipath };
std::string_view to_string(LinkClass c);

// How the model's signal of a satellite reaches the antenna (finer than LinkClass, and defined
// for the satellites that are not tracked too): the direct path alone, the direct path and a
// reflection (MULTIPATH), a one-bounce or a two-bounce reflection with the direct path blocked,
// a roof-edge diffraction, or nothing at all.
enum class PathMechanism : std::uint8_t {
  kDirect,
  kMultipath,
  kReflected,
  kTwoBounce,
  kDiffracted,
  kBlocked
};
// "LOS", "MULTIPATH", "NLOS_REFLECTED", "NLOS_TWO_BOUNCE", "DIFFRACTED", "BLOCKED". The class
// is the building model's geometry: a signal tracked by diffuse scattering
// (ReceiverModel::diffuse_scattering) keeps it, so a BLOCKED satellite may then be tracked.
std::string_view to_string(PathMechanism m);

// The model's class of one satellite above the elevation mask (with a healthy ephemeris) at one
// rover epoch, tracked or not (sat_classes.csv).
struct SatClassRow {
  GnssTime t;  // receiver epoch tag
  SatId sat;
  double az_rad = 0.0, el_rad = 0.0;
  PathMechanism mechanism = PathMechanism::kBlocked;
  double excess_m = 0.0;  // the arriving path's excess length (0 for LOS and BLOCKED)
  double cn0_dbhz = 0.0;  // the model's C/N0 before noise (NaN when BLOCKED)
  bool tracked = false;   // above the lock thresholds: in rover.obs
};

struct SignalLabel {
  GnssTime t;  // receiver epoch tag
  SatId sat;
  LinkClass cls = LinkClass::kLos;
  double excess_m = 0.0;  // NLOS / MULTIPATH: the reflected path's excess length; LOS 0
};

struct ClockTruth {
  GnssTime t;  // receiver epoch tag
  double bias_s = 0.0;
  double drift_s_s = 0.0;
};

// Scene ENU <-> ECEF at the scenario origin.
struct SceneFrame {
  Eigen::Vector3d origin_ecef_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d ecef_to_enu = Eigen::Matrix3d::Identity();
  explicit SceneFrame(const Scenario& sc);
  Eigen::Vector3d to_ecef(const Eigen::Vector3d& enu_m) const {
    return origin_ecef_m + ecef_to_enu.transpose() * enu_m;
  }
  Eigen::Vector3d to_enu(const Eigen::Vector3d& ecef_m) const {
    return ecef_to_enu * (ecef_m - origin_ecef_m);
  }
};

// Pure pieces of the receiver model (exposed for tests).
double cn0_direct_dbhz(const ReceiverModel& m, double el_rad);
// DLL thermal noise (Kaplan & Hegarty 2006, eq. 5.71, non-coherent early-minus-late power):
// Tc sqrt(B d / (2 c/n0) (1 + 2 / (T c/n0 (2 - d)))) metres, c/n0 = 10^(C/N0 / 10).
double code_sigma_m(const ReceiverModel& m, double cn0_dbhz, double chip_m);
double phase_sigma_cycles(const ReceiverModel& m, double cn0_dbhz);
double doppler_sigma_hz(const ReceiverModel& m, double cn0_dbhz);
// DLL tracking error (metres) for a reflection at delay_m >= 0 with a = alpha cos(theta),
// |a| < 1, chip length chip_m and correlator spacing spacing_chips (see the header comment).
double multipath_code_error_m(double delay_m, double a, double chip_m, double spacing_chips);
// Carrier wavelength and code chip length of the simulated signal of a system.
double carrier_wavelength_m(Constellation sys);

// Fresnel-Kirchhoff knife-edge loss J(nu) in dB (ITU-R P.526-15 Eq. 31, for nu > -0.78, else 0;
// 6.0 dB at the shadow boundary nu = 0).
double knife_edge_loss_db(double nu);

// Diffraction of a plane wave from direction u (unit, towards the satellite) over the horizontal
// top edge of `wall` into the receiver at p. The diffracted ray leaves the edge at the point Q
// of least path (Keller's cone: equal angles to the edge on both sides), so with e the unit
// edge direction, w0 = A - p from the receiver to the edge's start and c = e.u, the distance tau
// of Q along the edge solves (w0 + tau e).e / |w0 + tau e| = c:
//   tau = c r / sqrt(1 - c^2) - w0.e,   r = |w0 - (w0.e) e|,
// clamped to the edge. The excess over the direct path is Delta = |Q - p| - (Q - p).u, and for
// a far source the knife-edge parameter nu = h sqrt(2 / (lambda d1)) with Delta = h^2 / (2 d1)
// is nu = 2 sqrt(Delta / lambda) (positive: the receiver is in the edge's shadow). The caller
// checks that the direct ray is blocked and both legs are clear.
struct Diffraction {
  Eigen::Vector3d edge_point_m = Eigen::Vector3d::Zero();
  double excess_m = 0.0;
  double nu = 0.0;
};
bool roof_edge_diffraction(const Wall& wall, const Eigen::Vector3d& p, const Eigen::Vector3d& u,
                           double lambda_m, Diffraction* out);

double chip_length_m(Constellation sys);

// Geometry of one satellite seen from a receiver at rx_ecef_m at GPST receive time t_rx.
struct SatGeometry {
  GnssTime t_tx;
  SatState state;                                            // at t_tx, ECEF of t_tx
  Eigen::Vector3d pos_rx_frame_m = Eigen::Vector3d::Zero();  // rotated into ECEF of t_rx
  double range_m = 0.0;                                      // |pos_rx_frame - rx|
  int kepler_index = -1;                                     // ephemeris used (nav().kepler)
};
bool sat_geometry(const EphemerisStore& eph, SatId sat, GnssTime t_rx,
                  const Eigen::Vector3d& rx_ecef_m, SatGeometry* out);

struct GnssSimOutput {
  std::vector<ObsEpoch> rover, base;
  std::vector<SignalLabel> labels;
  std::vector<ClockTruth> rover_clock, base_clock;
  std::vector<GnssTime> truth_t;           // rover epoch tags
  std::vector<Eigen::Vector3d> truth_llh;  // antenna (lat_rad, lon_rad, h_m) at those tags
  std::vector<int> used_kepler;            // indices into EphemerisStore::nav().kepler, sorted
  std::vector<SatClassRow> sat_classes;    // rover, every satellite above the mask, every epoch
  Eigen::Vector3d rover_approx_ecef_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d base_ecef_m = Eigen::Vector3d::Zero();
  std::int64_t n_los = 0, n_nlos = 0, n_multipath = 0, n_blocked = 0;
};

// Runs the rover (in the scene, on the trajectory) and, when the scenario has one, the base, at
// the epochs sc.start + k sc.interval_s, k = 0 .. duration_s / interval_s.
Result<GnssSimOutput> simulate_gnss(const Scenario& sc, const EphemerisStore& eph,
                                    const Scene& scene, const Trajectory& trajectory);

// The same receiver and propagation at given receiver epoch tags (sorted, e.g. a real receiver's
// epochs): scenario time t_s = t_rx - t0 places the trajectory and the buses. The clock steps by
// the tags' differences; across a gap of more than 5 x sc.interval_s (epochs not simulated) every
// lock is dropped, so the first epoch after it re-acquires at the acquisition threshold.
// sc.start and sc.duration_s are not used.
Result<GnssSimOutput> simulate_gnss_at(const Scenario& sc, const EphemerisStore& eph,
                                       const Scene& scene, const Trajectory& trajectory,
                                       const std::vector<GnssTime>& tags, GnssTime t0);

}  // namespace canyon::sim
