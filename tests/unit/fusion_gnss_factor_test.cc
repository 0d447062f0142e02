// The fusion window's GNSS factors (core/fusion/dd_factor.h, doppler_factor.h): their automatic
// Jacobians against Richardson-extrapolated central differences (the pose on its manifold), and
// at the simulator's true states (open sky, IMU preintegrated from a keyframe half a second
// before each epoch, lever arm, true receiver clock drift) their whitened residuals are standard
// normal: the DD code and Doppler directly, the DD carrier once its integer ambiguities are
// read off the residual (the fractional parts must vanish).
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "core/fusion/dd_factor.h"
#include "core/fusion/doppler_factor.h"
#include "core/fusion/sliding_window.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "tests/unit/cost_jacobian_check.h"
#include "tests/unit/test_data.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/imu_sim.h"
#include "tools/sim/sim.h"
#include "tools/sim/trajectory.h"

namespace canyon::fusion {
namespace {

// Automatic Jacobians (tangent space for the pose) against Richardson-extrapolated central
// differences with a step per block (h[b]); the largest |difference| over the block's largest
// |entry| (at least 1) is returned per block.
std::vector<double> jacobian_errors(const ceres::CostFunction& cost,
                                    std::vector<std::vector<double>> params,
                                    const std::vector<double>& h) {
  testing::JacobianCheck check;
  check.is_pose = [](std::size_t b, int) { return b == 0; };
  check.step = [&h](std::size_t b, int k, bool pose) {
    return pose && k >= 3 ? 1e-2 : (b == 1 ? (k < 6 ? 1.0 : 0.05) : h[b]);
  };
  check.floor = 1.0;
  return testing::jacobian_errors(cost, std::move(params), check);
}

// A keyframe 0.4 s before the epoch, the IMU turning and accelerating in between, a lever arm, a
// yawed and shifted link, biases away from the preintegration's linearisation point.
struct FactorState {
  EpochLink link;
  std::vector<double> pose, motion, link_state;
};
FactorState synthetic_setup() {
  FactorState s;
  s.link.anchor = EnuAnchor::at(geo::llh_to_ecef(Eigen::Vector3d(0.6132, 2.3906, 60.0)));
  s.link.lever_arm_m = Eigen::Vector3d(0.4, -0.3, 1.1);
  s.link.gyro_rad_s = Eigen::Vector3d(0.02, -0.03, 0.35);
  s.link.pre = ImuPreintegration(Eigen::Vector3d(0.02, -0.01, 0.03), Eigen::Vector3d(1e-3, 0, 0));
  for (int i = 0; i < 40; ++i) {
    const double t = 0.01 * i;
    const Eigen::Vector3d a(1.0 + 0.5 * t, 0.3, 9.81), g(0.01, -0.02, 0.3 + 0.1 * t);
    s.link.pre.integrate(a, g, a + Eigen::Vector3d(0.005, 0, 0), g, 0.01);
  }
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.1, -0.2, 1).normalized()));
  s.pose = {35.0, -12.0, 1.5, q.x(), q.y(), q.z(), q.w()};
  s.motion = {4.0, 2.5, 0.1, 0.05, -0.02, 0.04, 2e-3, -1e-3, 5e-4};
  s.link_state = {0.3, 5.0, -3.0, 0.7};
  return s;
}

DdSignal sat_signal(int prn, const Eigen::Vector3d& dir_enu, const EnuAnchor& a, double sigma) {
  DdSignal d;
  d.sat = SatId{Constellation::kGps, static_cast<std::uint8_t>(prn)};
  d.sat_pos_ecef_m = a.origin_ecef_m + a.enu_to_ecef * (2.2e7 * dir_enu.normalized());
  d.rest_m = 1234.5 + prn;
  d.observed_m = 2.2e7 + 0.3 * prn;
  d.wavelength_m = kSpeedOfLight_m_s / kFreqL1_hz;
  d.sigma_m = sigma;
  return d;
}

DdBlock synthetic_block(const EnuAnchor& a, bool phase) {
  const double sigma = phase ? 0.004 : 0.4;
  DdBlock b;
  b.phase = phase;
  b.ref = sat_signal(1, Eigen::Vector3d(0.1, 0.2, 1.0), a, sigma);
  b.sats = {sat_signal(3, Eigen::Vector3d(1.0, 0.3, 0.4), a, 1.5 * sigma),
            sat_signal(7, Eigen::Vector3d(-0.7, 0.6, 0.5), a, 1.2 * sigma),
            sat_signal(9, Eigen::Vector3d(0.2, -1.0, 0.3), a, 2.0 * sigma)};
  return b;
}

TEST(FusionGnssFactors, DdPseudorangeJacobiansMatchCentralDifferences) {
  const FactorState s = synthetic_setup();
  std::unique_ptr<ceres::CostFunction> c(
      DdPseudorangeFactor::create(s.link, synthetic_block(s.link.anchor, false)));
  ASSERT_EQ(c->num_residuals(), 3);
  const auto e = jacobian_errors(*c, {s.pose, s.motion, s.link_state}, {0.5, 1e-2, 1e-3});
  for (std::size_t b = 0; b < e.size(); ++b) EXPECT_LT(e[b], 1e-6) << "block " << b;
}

TEST(FusionGnssFactors, DdCarrierJacobiansMatchCentralDifferences) {
  const FactorState s = synthetic_setup();
  std::unique_ptr<ceres::CostFunction> c(
      DdCarrierFactor::create(s.link, synthetic_block(s.link.anchor, true)));
  ASSERT_EQ(c->parameter_block_sizes().size(), 3u + 4u);
  const auto e = jacobian_errors(*c, {s.pose, s.motion, s.link_state, {3.0}, {-7.0}, {12.0}, {1.0}},
                                 {0.5, 1e-2, 1e-3, 1.0, 1.0, 1.0, 1.0});
  for (std::size_t b = 0; b < e.size(); ++b) EXPECT_LT(e[b], 1e-6) << "block " << b;
}

TEST(FusionGnssFactors, DopplerJacobiansMatchCentralDifferences) {
  const FactorState s = synthetic_setup();
  DopplerObs o;
  o.sat_pos_ecef_m =
      s.link.anchor.origin_ecef_m + s.link.anchor.enu_to_ecef * Eigen::Vector3d(8e6, 1.2e7, 1.6e7);
  o.sat_vel_ecef_m_s = Eigen::Vector3d(1500.0, -2500.0, 900.0);
  o.sat_clock_drift_s_s = 1e-11;
  o.wavelength_m = kSpeedOfLight_m_s / kFreqL1_hz;
  o.doppler_hz = -1234.0;
  o.sigma_m_s = 0.05;
  DopplerObs o2 = o;
  o2.sat_pos_ecef_m =
      s.link.anchor.origin_ecef_m + s.link.anchor.enu_to_ecef * Eigen::Vector3d(-1.5e7, 4e6, 1.9e7);
  o2.sat_vel_ecef_m_s = Eigen::Vector3d(-800.0, 1200.0, 2900.0);
  o2.doppler_hz = 2500.0;
  std::unique_ptr<ceres::CostFunction> c(DopplerFactor::create(s.link, {o, o2}));
  ASSERT_EQ(c->num_residuals(), 2);
  const auto e =
      jacobian_errors(*c, {s.pose, s.motion, s.link_state, {120.0}}, {0.5, 1e-2, 1e-3, 1.0});
  for (std::size_t b = 0; b < e.size(); ++b) EXPECT_LT(e[b], 1e-6) << "block " << b;
}

// Open sky in Nagoya on the bundled nav file: a drive with a turn and a stop, a base 100 m
// away at the same height, the IMU mounted yawed and 1.3 m from the antenna, C/N0 without
// noise (the sigmas below are the simulator's own at the recorded C/N0).
constexpr const char* kOpenSkyYaml = R"(
name: opensky-dd
origin: {lat_deg: 35.13470, lon_deg: 136.97758, h_m: 103.0}
start_gpst: "2024-06-24T08:10:00"
duration_s: 40
systems: [gps, beidou]
seed: 5
trajectory:
  waypoints:
    - {xy_m: [0, 0], speed_m_s: 6}
    - {xy_m: [90, 0], speed_m_s: 6}
    - {xy_m: [90, 80], speed_m_s: 4, stop_s: 5}
receiver: {cn0_noise_db: 0}
mount: {imu_to_body: {translation_m: [0.6, -0.3, -1.1], rpy_deg: [0, 0, 90]}}
base: {lat_deg: 35.13560, lon_deg: 136.97758, h_m: 104.9}
)";

// The keyframe this long before each epoch (1.2 m of driving, through the turns): the IMU's own
// noise over the interval is not in the factors' sigmas, and it stays small against the DD phase
// sigma here (measured: phase residual variance 1.06 at the true antenna, 1.10 propagated over
// 0.2 s, 1.22 over 0.5 s).
constexpr double kKeyframeLead_s = 0.2;

struct Stats {
  double sum = 0.0, sum2 = 0.0;
  int n = 0;
  void add(double z) {
    sum += z;
    sum2 += z * z;
    ++n;
  }
  double mean() const { return sum / n; }
  double var() const { return sum2 / n - mean() * mean(); }
};

// The simulated drive: GNSS (rover and base) and the IMU.
struct Drive {
  sim::Scenario sc;
  EphemerisStore eph;
  std::optional<sim::WaypointTrajectory> traj;
  sim::GnssSimOutput gnss;
  std::vector<sim::ImuMeasurement> m;
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero(), gyro_bias = Eigen::Vector3d::Zero();

  // The first IMU sample at or after t_s (scenario time).
  std::size_t sample_at(double t_s) const {
    return static_cast<std::size_t>(std::lower_bound(m.begin(), m.end(), t_s,
                                                     [](const sim::ImuMeasurement& x, double v) {
                                                       return static_cast<double>(x.t_ns) * 1e-9 <
                                                              v;
                                                     }) -
                                    m.begin());
  }
  double t_of(std::size_t i) const { return static_cast<double>(m[i].t_ns) * 1e-9; }
  // The IMU from sample i0 to t1_s into *pre (the last step to t1 on interpolated samples);
  // the gyro rate at t1 into *gyro.
  void preintegrate(std::size_t i0, double t1_s, ImuPreintegration* pre,
                    Eigen::Vector3d* gyro) const {
    std::size_t j = i0;
    for (; t_of(j + 1) <= t1_s; ++j)
      pre->integrate(m[j].accel_m_s2, m[j].gyro_rad_s, m[j + 1].accel_m_s2, m[j + 1].gyro_rad_s,
                     t_of(j + 1) - t_of(j));
    const double u = (t1_s - t_of(j)) / (t_of(j + 1) - t_of(j));
    const Eigen::Vector3d a = (1 - u) * m[j].accel_m_s2 + u * m[j + 1].accel_m_s2;
    *gyro = (1 - u) * m[j].gyro_rad_s + u * m[j + 1].gyro_rad_s;
    pre->integrate(m[j].accel_m_s2, m[j].gyro_rad_s, a, *gyro, t1_s - t_of(j));
  }
  // Receive time of rover epoch k (scenario time).
  double t_rx(std::size_t k) const {
    return (gnss.rover[k].t - sc.start) - gnss.rover_clock[k].bias_s;
  }
  Eigen::Vector3d lever_arm() const {
    return -sc.mount.imu_to_body.rotation().transpose() * sc.mount.imu_to_body.translation();
  }
};

void make_drive(Drive* d) {
  const std::string nav = testing::test_data("nagoya_static/base.nav");
  std::string yaml = kOpenSkyYaml;
  yaml.insert(yaml.find("systems:"), "nav: [\"" + nav + "\"]\n");
  auto sc = sim::parse_scenario(yaml, sim::ScenarioPaths{});
  ASSERT_TRUE(sc.ok()) << sc.error().message;
  d->sc = *sc;
  auto eph = sim::load_nav(d->sc);
  ASSERT_TRUE(eph.ok()) << eph.error().message;
  d->eph = *eph;
  auto traj = sim::WaypointTrajectory::build(d->sc.trajectory, d->sc.duration_s);
  ASSERT_TRUE(traj.ok());
  d->traj.emplace(*traj);
  const sim::Scene scene(d->sc);
  auto gnss = sim::simulate_gnss(d->sc, d->eph, scene, *d->traj);
  ASSERT_TRUE(gnss.ok()) << gnss.error().message;
  d->gnss = *gnss;
  ASSERT_EQ(d->gnss.n_nlos + d->gnss.n_multipath, 0);
  ASSERT_EQ(d->gnss.base.size(), d->gnss.rover.size());
  auto imu = sim::ImuSimulator::create(*d->traj, d->sc.mount, d->sc.imu);
  ASSERT_TRUE(imu.ok());
  for (sim::ImuMeasurement x; imu->next(&x);) d->m.push_back(x);
  ASSERT_GT(d->m.size(), 1000u);
  d->accel_bias = imu->accel_bias_m_s2();
  d->gyro_bias = imu->gyro_bias_rad_s();
}

TEST(FusionGnssFactors, ResidualsAtTheSimulatorsTruthMatchTheirNoise) {
  Drive d;
  ASSERT_NO_FATAL_FAILURE(make_drive(&d));
  const sim::Scenario* sc = &d.sc;
  const EphemerisStore* eph = &d.eph;
  const sim::GnssSimOutput* gnss = &d.gnss;
  EpochLink link;
  link.anchor = EnuAnchor::at(sim::SceneFrame(*sc).origin_ecef_m);
  link.gravity_m_s2 = Eigen::Vector3d(0.0, 0.0, -sc->imu.gravity_m_s2);
  link.lever_arm_m = d.lever_arm();
  const std::vector<double> link_state = {0.0, 0.0, 0.0, 0.0};
  std::map<int, double> base_cn0;  // sat index -> base C/N0 of the epoch

  rtk::RtkOptions ro;
  ro.frequencies = 1;
  rtk::RtkStage stage(ro);
  BaseStation station;
  station.ecef_m = gnss->base_ecef_m;
  const sim::ReceiverModel& rx = sc->receiver;
  Stats code, carrier, doppler;
  double worst_frac = 0.0;
  PositionSolution sol;
  for (std::size_t k = 0; k < gnss->rover.size(); ++k) {
    const ObsEpoch& e = gnss->rover[k];
    EpochContext ctx;
    ctx.rover = &e;
    ctx.base = &gnss->base[k];
    ctx.base_station = &station;
    ctx.ephemerides = &*eph;
    stage.process(ctx, &sol);
    const double t_rx = d.t_rx(k);
    if (t_rx < 1.0) continue;
    // The keyframe before (an IMU sample), the IMU preintegrated from it to the epoch.
    const std::size_t i0 = d.sample_at(t_rx - kKeyframeLead_s);
    const sim::ImuTruth kf = sim::imu_truth(*d.traj, sc->mount, d.t_of(i0));
    link.pre = ImuPreintegration(d.accel_bias, d.gyro_bias);
    d.preintegrate(i0, t_rx, &link.pre, &link.gyro_rad_s);
    const Eigen::Quaterniond q(kf.enu_from_sensor);
    const std::vector<double> pose = {kf.pos_m.x(), kf.pos_m.y(), kf.pos_m.z(), q.x(),
                                      q.y(),        q.z(),        q.w()};
    std::vector<double> motion = {kf.vel_m_s.x(), kf.vel_m_s.y(), kf.vel_m_s.z()};
    for (int i = 0; i < 3; ++i) motion.push_back(d.accel_bias(i));
    for (int i = 0; i < 3; ++i) motion.push_back(d.gyro_bias(i));

    base_cn0.clear();
    for (const SatObs& b : gnss->base[k].sats) base_cn0[b.sat.index()] = b.signals[0].cn0_dbhz;
    std::map<int, const SatObs*> rover_obs;
    for (const SatObs& r : e.sats) rover_obs[r.sat.index()] = &r;
    // The simulator's own sigmas for the SDs (code: the DLL's thermal noise at each end).
    std::vector<rtk::SingleDifference> sd(stage.single_differences().begin(),
                                          stage.single_differences().end());
    for (rtk::SingleDifference& s : sd) {
      const SatObs* r = rover_obs[s.sat.index()];
      const double chip = sim::chip_length_m(s.sat.sys);
      const double a = sim::code_sigma_m(rx, r->signals[0].cn0_dbhz, chip);
      const double b = sim::code_sigma_m(rx, base_cn0[s.sat.index()], chip);
      s.var_code_m2 = a * a + b * b;
      const double pa = sim::phase_sigma_cycles(rx, r->signals[0].cn0_dbhz) * s.wavelength_m;
      const double pb = sim::phase_sigma_cycles(rx, base_cn0[s.sat.index()]) * s.wavelength_m;
      s.var_phase_m2 = pa * pa + pb * pb;
    }
    for (const DdBlock& b : dd_blocks(sd, 0.0)) {
      const DdBlockCost cost(link, b);
      const int n = cost.rows();
      Eigen::VectorXd z(n);
      const double zero = 0.0;
      std::vector<double> amb(static_cast<std::size_t>(n), 0.0);
      std::vector<const double*> amb_ptr(static_cast<std::size_t>(n));
      for (int i = 0; i < n; ++i)
        amb_ptr[static_cast<std::size_t>(i)] = &amb[static_cast<std::size_t>(i)];
      cost.residuals<double>(pose.data(), motion.data(), link_state.data(),
                             b.phase ? &zero : nullptr, b.phase ? amb_ptr.data() : nullptr,
                             z.data());
      if (b.phase) {
        // Unwhitened residual at zero ambiguities: -lambda N_dd + noise.
        const Eigen::VectorXd r = cost.sqrt_information().triangularView<Eigen::Lower>().solve(z);
        for (int i = 0; i < n; ++i) {
          const double cycles = -r(i) / b.sats[static_cast<std::size_t>(i)].wavelength_m;
          amb[static_cast<std::size_t>(i)] = std::round(cycles);
          worst_frac = std::max(worst_frac, std::fabs(cycles - std::round(cycles)));
        }
        cost.residuals<double>(pose.data(), motion.data(), link_state.data(), &zero, amb_ptr.data(),
                               z.data());
      }
      for (int i = 0; i < n; ++i) (b.phase ? carrier : code).add(z(i));
    }
    std::vector<DopplerObs> obs;
    for (const rtk::SingleDifference& s : sd) {
      const SatObs* r = rover_obs[s.sat.index()];
      DopplerObs& o = obs.emplace_back();
      o.sat = s.sat;
      o.sat_pos_ecef_m = Eigen::Vector3d(s.sat_pos_m[0], s.sat_pos_m[1], s.sat_pos_m[2]);
      o.sat_vel_ecef_m_s = Eigen::Vector3d(s.sat_vel_m_s[0], s.sat_vel_m_s[1], s.sat_vel_m_s[2]);
      o.sat_clock_drift_s_s = s.sat_clock_drift_s_s;
      o.wavelength_m = s.wavelength_m;
      o.doppler_hz = s.rover_doppler_hz;
      o.sigma_m_s = sim::doppler_sigma_hz(rx, r->signals[0].cn0_dbhz) * s.wavelength_m;
    }
    const DopplerFactor f(link, obs);
    const double drift = kSpeedOfLight_m_s * gnss->rover_clock[k].drift_s_s;
    const double* x[] = {pose.data(), motion.data(), link_state.data(), &drift};
    std::vector<double> z(obs.size());
    f(x, z.data());
    for (double v : z) doppler.add(v);
  }
  std::printf(
      "[ truth ] code n %d mean %.3f var %.3f | carrier n %d mean %.3f var %.3f worst "
      "fraction %.3f cycles | doppler n %d mean %.3f var %.3f\n",
      code.n, code.mean(), code.var(), carrier.n, carrier.mean(), carrier.var(), worst_frac,
      doppler.n, doppler.mean(), doppler.var());
  ASSERT_GT(code.n, 300);
  ASSERT_GT(carrier.n, 300);
  ASSERT_GT(doppler.n, 300);
  for (const Stats* st : {&code, &carrier, &doppler}) {
    EXPECT_LT(std::fabs(st->mean()), 4.0 / std::sqrt(st->n));
    EXPECT_NEAR(st->var(), 1.0, 4.0 * std::sqrt(2.0 / st->n));
  }
  EXPECT_LT(worst_frac, 0.1);
}

// The window with GNSS and its IMU: keyframes every 2 s on IMU samples, each epoch hung off the
// keyframe before it (0-2 s of IMU propagation), 5 keyframes kept (the ambiguities outlive a
// dozen marginalizations), started 0.5 m, 0.3 m/s and 1 deg off the truth. A slip of 7 cycles
// (LLI set) on one satellite half way: canyon's slip detection restarts its ambiguity in the
// window. Ambiguity resolution on the window's information (LAMBDA, ratio and success-rate
// gates) holds the fixed DDs. Checked against the simulator: the antenna position over the last
// 10 s, and every active DD ambiguity against the integer read off the factors at the true
// antenna.
TEST(FusionGnssWindow, FixesAmbiguitiesThatSurviveMarginalizationAndSlipsRestartThem) {
  Drive d;
  ASSERT_NO_FATAL_FAILURE(make_drive(&d));
  const sim::SceneFrame frame(d.sc);
  // The slip: satellite slip_sat's rover carrier +7 cycles from epoch 20 on, LLI at 20.
  const SatId slip_sat = d.gnss.rover[20].sats[2].sat;
  for (std::size_t k = 20; k < d.gnss.rover.size(); ++k)
    for (SatObs& so : d.gnss.rover[k].sats)
      if (so.sat == slip_sat) {
        so.signals[0].carrier_cycles += 7.0;
        if (k == 20) so.signals[0].lli = 1;
      }
  WindowOptions wo;
  wo.max_keyframes = 5;
  wo.max_solver_time_s = kNoSolverBudget_s;
  wo.gravity_m_s2 = d.sc.imu.gravity_m_s2;
  wo.lever_arm_m = d.lever_arm();
  wo.resolve_ambiguities = true;
  SlidingWindow w(wo);
  w.set_enu_anchor(frame.origin_ecef_m);
  ImuNoise noise;
  noise.gyro_rad_s_sqrt_hz = d.sc.imu.gyro_noise_rad_s / std::sqrt(d.sc.imu.rate_hz);
  noise.accel_m_s2_sqrt_hz = d.sc.imu.accel_noise_m_s2 / std::sqrt(d.sc.imu.rate_hz);
  rtk::RtkOptions ro;
  ro.frequencies = 1;
  rtk::RtkStage stage(ro);
  BaseStation station;
  station.ecef_m = d.gnss.base_ecef_m;
  PositionSolution sol;
  std::size_t kf_sample = 0;
  double worst_late_m = 0.0;
  int solves = 0, restarts_seen = 0, fixed = 0;
  double adop_sum = 0.0;
  std::vector<rtk::SingleDifference> last_sd;
  std::size_t last_k = 0;
  for (std::size_t k = 0; k < d.gnss.rover.size(); ++k) {
    EpochContext ctx;
    ctx.rover = &d.gnss.rover[k];
    ctx.base = &d.gnss.base[k];
    ctx.base_station = &station;
    ctx.ephemerides = &d.eph;
    stage.process(ctx, &sol);
    const double t = d.t_rx(k);
    // The trajectory ends at duration_s; the epoch's keyframe sample must lie inside it.
    if (t < 1.0 || t > d.sc.duration_s - 0.5 || stage.single_differences().empty()) continue;
    if (!w.started()) {
      kf_sample = d.sample_at(t);
      const sim::ImuTruth x = sim::imu_truth(*d.traj, d.sc.mount, d.t_of(kf_sample));
      KeyframeState s;
      s.t_s = d.t_of(kf_sample);
      const Eigen::Vector3d p = x.pos_m + Eigen::Vector3d(0.4, -0.3, 0.1);
      const Eigen::Quaterniond q(Eigen::AngleAxisd(0.0175, Eigen::Vector3d::UnitZ()) *
                                 Eigen::Quaterniond(x.enu_from_sensor));
      s.pose = {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
      const Eigen::Vector3d v = x.vel_m_s + Eigen::Vector3d(0.3, 0.0, 0.0);
      s.motion = {v.x(), v.y(), v.z(), 0, 0, 0, 0, 0, 0};
      w.start(s, KeyframePrior{});
      continue;
    }
    for (const rtk::SingleDifference& sd : stage.single_differences())
      if (sd.restarted && sd.sat == slip_sat) ++restarts_seen;
    const KeyframeState& kf = w.newest();
    ImuPreintegration pre(kf.accel_bias(), kf.gyro_bias(), noise);
    Eigen::Vector3d gyro;
    d.preintegrate(kf_sample, t, &pre, &gyro);
    w.add_gnss_epoch(pre, gyro, stage.single_differences());
    last_sd.assign(stage.single_differences().begin(), stage.single_differences().end());
    last_k = k;
    if (k % 2 != 0) continue;
    const std::size_t next = d.sample_at(t);
    ImuPreintegration full(kf.accel_bias(), kf.gyro_bias(), noise);
    d.preintegrate(kf_sample, d.t_of(next), &full, &gyro);
    w.add_keyframe(d.t_of(next), full);
    kf_sample = next;
    const SolveReport rep = w.solve();
    ASSERT_TRUE(rep.usable);
    ++solves;
    fixed += rep.fixed ? 1 : 0;
    adop_sum += rep.adop_cycles;
    // The newest keyframe's antenna against the truth.
    EpochLink at;
    at.anchor = w.anchor();
    at.lever_arm_m = wo.lever_arm_m;
    Eigen::Vector3d ant;
    antenna_ecef<double>(at, w.newest().pose.data(), w.newest().motion.data(), w.link().data(),
                         &ant, nullptr);
    const Eigen::Vector3d err = frame.to_enu(ant) - d.traj->at(d.t_of(next)).pos_m;
    if (d.t_of(next) > d.sc.duration_s - 10.0) worst_late_m = std::max(worst_late_m, err.norm());
  }
  EXPECT_GE(solves, 15);
  EXPECT_EQ(restarts_seen, 1);
  // DD ambiguities at the last epoch: the window's floats against the integers at the truth.
  const double t = d.t_rx(last_k);
  EpochLink truth;
  truth.anchor = w.anchor();
  const Eigen::Vector3d pa = d.traj->at(t).pos_m;
  const std::vector<double> pose = {pa.x(), pa.y(), pa.z(), 0, 0, 0, 1};
  const std::vector<double> motion(9, 0.0), link(4, 0.0);
  int n_checked = 0;
  double worst_cycles = 0.0;
  for (const DdBlock& b : dd_blocks(last_sd, 0.0)) {
    if (!b.phase) continue;
    const DdBlockCost cost(truth, b);
    const int n = cost.rows();
    const double zero = 0.0;
    const std::vector<double> amb(static_cast<std::size_t>(n), 0.0);
    std::vector<const double*> amb_ptr;
    for (const double& a : amb) amb_ptr.push_back(&a);
    Eigen::VectorXd z(n);
    cost.residuals<double>(pose.data(), motion.data(), link.data(), &zero, amb_ptr.data(),
                           z.data());
    const Eigen::VectorXd r = cost.sqrt_information().triangularView<Eigen::Lower>().solve(z);
    double n_ref = 0.0;
    ASSERT_TRUE(w.ambiguity(b.ref.sat, b.ref.slot, &n_ref));
    for (int i = 0; i < n; ++i) {
      const DdSignal& s = b.sats[static_cast<std::size_t>(i)];
      double n_sat = 0.0;
      ASSERT_TRUE(w.ambiguity(s.sat, s.slot, &n_sat));
      const double truth_dd = std::round(-r(i) / s.wavelength_m);
      worst_cycles = std::max(worst_cycles, std::fabs((n_sat - n_ref) - truth_dd));
      ++n_checked;
    }
  }
  std::printf(
      "[ window ] %d solves, %d fixed, mean ADOP %.3f cycles, antenna worst %.3f m over "
      "the last 10 s, %d DD ambiguities worst %.3f cycles from the truth, %d ambiguities "
      "in use\n",
      solves, fixed, adop_sum / solves, worst_late_m, n_checked, worst_cycles,
      w.ambiguities_in_use());
  EXPECT_GE(n_checked, 10);
  // Held integers: exactly the truth's; the antenna at the fixed solution's millimetres (the float
  // alone was 0.16 m off after 40 s, measured with resolve_ambiguities off).
  EXPECT_GE(fixed, solves - 2);
  EXPECT_LT(worst_cycles, 0.01);
  EXPECT_LT(worst_late_m, 0.02);
  // The slipped satellite's old ambiguity left with its last keyframe: one state per signal.
  EXPECT_LE(w.ambiguities_in_use(), static_cast<int>(last_sd.size()) + 1);
}

}  // namespace
}  // namespace canyon::fusion
