// GNSS simulator physics: DLL multipath envelope and noise by hand, pseudorange statistics
// against an independent geometry, Doppler vs carrier, NLOS excess, WLS and RTKLIB on the files,
// nav round trip and determinism.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "core/gnss/rinex.h"
#include "core/gnss/spp.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/lib/truth.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/sim.h"
#include "tools/sim/trajectory.h"

namespace canyon::sim {
namespace {

using testing::test_data;

constexpr double kC = kSpeedOfLight_m_s;
constexpr double kChipCa_m = 299792458.0 / 1.023e6;  // 293.05 m

std::string presets_dir() {
  return (std::filesystem::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "scenarios").string();
}

std::string temp_dir(const std::string& name) {
  const auto p = std::filesystem::temp_directory_path() /
                 ("canyon_sim_gnss_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Open sky in Nagoya on the bundled MIT nav file: a 300 m drive with a turn, no scene objects.
std::string open_sky_yaml(double cn0_noise_db, int seed) {
  return R"(
name: opensky
origin: {lat_deg: 35.13470, lon_deg: 136.97758, h_m: 103.0}
start_gpst: "2024-06-24T08:10:00"
duration_s: 120
nav: [")" +
         test_data("nagoya_static/base.nav") + R"("]
systems: [gps, beidou]
seed: )" +
         std::to_string(seed) + R"(
trajectory:
  waypoints:
    - {xy_m: [0, 0], speed_m_s: 5}
    - {xy_m: [200, 0], speed_m_s: 5}
    - {xy_m: [200, 150], speed_m_s: 5}
receiver: {cn0_noise_db: )" +
         std::to_string(cn0_noise_db) + R"(}
base: {lat_deg: 35.19770, lon_deg: 136.97758, h_m: 120.0}
)";
}

Scenario parse_or_die(const std::string& yaml) {
  Result<Scenario> sc = parse_scenario(yaml, ScenarioPaths{});
  EXPECT_TRUE(sc.ok()) << (sc.ok() ? "" : sc.error().message);
  return sc.ok() ? *sc : Scenario{};
}

TEST(SimGnss, MultipathEnvelopeMatchesHandDerivation) {
  // Coherent E-L with half spacing s = d Tc / 2 on triangles R(x) = 1 - |x| / Tc. Direct part of
  // E - L at offset tau (|tau| < s): 2 tau / Tc. Reflection (a, delta):
  //  delta < s + tau: a (|tau + s - delta| - |tau - s - delta|) / Tc = 2 a (tau - delta) / Tc
  //    -> zero at tau = a delta / (1 + a);
  //  s + tau < delta < Tc - s + tau: both samples on its rising edge, -2 a s / Tc -> tau = a s;
  //  Tc - s + tau < delta < Tc + s + tau: only the late sample, -a (1 - (delta - tau - s) / Tc)
  //    -> tau = a (Tc + s - delta) / (2 - a);
  //  beyond: 0.
  const double d = 0.5, tc = kChipCa_m, s = 0.5 * d * tc;
  for (double a : {0.4, -0.4, 0.8}) {
    const double delta1 = 20.0;
    EXPECT_NEAR(multipath_code_error_m(delta1, a, tc, d), a * delta1 / (1.0 + a), 1e-6);
    const double delta2 = 150.0;  // > s + a s, < Tc - s
    EXPECT_NEAR(multipath_code_error_m(delta2, a, tc, d), a * s, 1e-6);
    const double delta3 = tc + s - 20.0;  // early sample off the reflection: tau = 20 a / (2 - a)
    EXPECT_NEAR(multipath_code_error_m(delta3, a, tc, d), a * (tc + s - delta3) / (2.0 - a), 1e-6);
    EXPECT_NEAR(multipath_code_error_m(tc + s + 1.0, a, tc, d), 0.0, 1e-9);
  }
  EXPECT_EQ(multipath_code_error_m(0.0, 0.5, tc, d), 0.0);
}

TEST(SimGnss, CodeNoiseIsKaplanDllThermalNoise) {
  ReceiverModel m;
  m.dll_bandwidth_hz = 1.0;
  m.correlator_spacing_chips = 0.5;
  m.integration_time_s = 0.02;
  // 45 dB-Hz: c/n0 = 31623; B d / (2 c/n0) = 7.906e-6; squaring loss 1 + 2 / (0.02 * 31623 * 1.5)
  // = 1.00211; sqrt(7.923e-6) = 2.8147e-3 chips = 0.8249 m on the 293.05 m C/A chip.
  EXPECT_NEAR(code_sigma_m(m, 45.0, kChipCa_m), 0.8249, 5e-4);
  // 10 dB less: sqrt(10) times, and the squaring loss grows to 1 + 2 / (0.02 * 3162 * 1.5) =
  // 1.02108: sqrt(10 * 1.02108 / 1.00211) = 3.1920.
  EXPECT_NEAR(code_sigma_m(m, 35.0, kChipCa_m) / code_sigma_m(m, 45.0, kChipCa_m), 3.1920, 1e-3);
}

struct OpenSkyRun {
  Scenario sc;
  EphemerisStore eph;
  GnssSimOutput out;
};

OpenSkyRun run_open_sky(double cn0_noise_db, int seed) {
  OpenSkyRun r;
  r.sc = parse_or_die(open_sky_yaml(cn0_noise_db, seed));
  Result<EphemerisStore> eph = load_nav(r.sc);
  EXPECT_TRUE(eph.ok()) << (eph.ok() ? "" : eph.error().message);
  if (!eph.ok()) return r;
  r.eph = *eph;
  const Scene scene(r.sc);
  Result<WaypointTrajectory> tr = WaypointTrajectory::build(r.sc.trajectory, r.sc.duration_s);
  EXPECT_TRUE(tr.ok());
  Result<GnssSimOutput> out = simulate_gnss(r.sc, r.eph, scene, *tr);
  EXPECT_TRUE(out.ok()) << (out.ok() ? "" : out.error().message);
  if (out.ok()) r.out = *out;
  return r;
}

// Geometric range by the textbook route, independent of the simulator's: transmit time from the
// receive time by fixed-point iteration, Sagnac as the first-order correction term.
double reference_range(const EphemerisStore& eph, SatId sat, GnssTime t_rx,
                       const Eigen::Vector3d& rx, SatState* st_out, GnssTime* t_tx_out) {
  double tau = 0.07;
  SatState st;
  GnssTime t_tx;
  for (int i = 0; i < 6; ++i) {
    t_tx = t_rx.plus_s(-tau);
    st = *eph.compute(sat, t_tx);
    tau = geo::geometric_range_m(st.pos_m, rx) / kC;
  }
  *st_out = st;
  *t_tx_out = t_tx;
  return geo::geometric_range_m(st.pos_m, rx);
}

TEST(SimGnss, OpenSkyPseudorangeResidualsHaveTheConfiguredNoise) {
  OpenSkyRun r = run_open_sky(0.0, 11);
  ASSERT_FALSE(r.out.rover.empty());
  const SceneFrame frame(r.sc);
  Result<WaypointTrajectory> tr = WaypointTrajectory::build(r.sc.trajectory, r.sc.duration_s);
  ASSERT_TRUE(tr.ok());
  double sum = 0.0, sum2 = 0.0;
  int n = 0;
  for (std::size_t k = 0; k < r.out.rover.size(); ++k) {
    const ObsEpoch& e = r.out.rover[k];
    const double bias_s = r.out.rover_clock[k].bias_s;
    const GnssTime t_rx = e.t.plus_s(-bias_s);
    const Eigen::Vector3d rx = frame.to_ecef(tr->at(t_rx - r.sc.start).pos_m);
    const Eigen::Vector3d llh = geo::ecef_to_llh(rx);
    for (const SatObs& so : e.sats) {
      const SignalObs& sig = so.signals[0];
      SatState st;
      GnssTime t_tx;
      const double rho = reference_range(r.eph, so.sat, t_rx, rx, &st, &t_tx);
      const geo::AzEl ae = geo::azimuth_elevation(rx, st.pos_m);
      const bool bds = so.sat.sys == Constellation::kBeidou;
      const double f = bds ? kFreqB1I_hz : kFreqL1_hz;
      // The nav file has GPS Klobuchar only: BDS gets it scaled to B1I, as the solvers do.
      const double iono =
          kC *
          klobuchar_gps_delay_s(r.eph.gps_iono(), t_rx, llh.x(), llh.y(), ae.az_rad, ae.el_rad) *
          iono_frequency_scale(kFreqL1_hz, f) * 1.2;
      const double tropo = saastamoinen_delay_m(llh.x(), llh.z(), ae.el_rad) * 1.05;
      const double tgd = kC * r.eph.group_delay_s(so.sat, t_tx, sig.band);
      const double model = rho + kC * (bias_s - st.clock_bias_s) + tgd + iono + tropo;
      // Kaplan DLL thermal noise at the signal's C/N0 (cn0_noise_db = 0: S1C is the truth).
      const double chip = kC / (bds ? 2.046e6 : 1.023e6);
      const double cn0 = std::pow(10.0, sig.cn0_dbhz / 10.0);
      const double sigma = chip * std::sqrt(1.0 * 0.5 / (2 * cn0) * (1 + 2 / (0.02 * cn0 * 1.5)));
      const double z = (sig.pseudorange_m - model) / sigma;
      sum += z;
      sum2 += z * z;
      ++n;
    }
  }
  ASSERT_GT(n, 1000);
  const double mean = sum / n, var = sum2 / n - mean * mean;
  // Standard normal: mean within 4 / sqrt(n), variance within 4 sqrt(2 / n).
  EXPECT_LT(std::fabs(mean), 4.0 / std::sqrt(n)) << "n " << n;
  EXPECT_NEAR(var, 1.0, 4.0 * std::sqrt(2.0 / n)) << "n " << n;
  // Open sky: everything is LOS.
  EXPECT_EQ(r.out.n_nlos + r.out.n_multipath, 0);
  EXPECT_GT(r.out.n_los, 1000);
}

TEST(SimGnss, DopplerAgreesWithCarrierPhaseRate) {
  OpenSkyRun r = run_open_sky(1.0, 12);
  ASSERT_GT(r.out.rover.size(), 10u);
  // Between consecutive epochs without a slip, -(L(k+1) - L(k)) / dt is the mean Doppler over the
  // interval, (D(k) + D(k+1)) / 2 to second order; phase noise is mm, Doppler 0.05 Hz.
  // The receiver clock's random walk enters the phase of every satellite alike: differences
  // between satellites (here: minus the epoch's median) cancel it.
  std::map<int, std::pair<double, double>> prev;  // sat index -> (L, D)
  int n = 0;
  double worst_hz = 0.0;
  for (const ObsEpoch& e : r.out.rover) {
    std::map<int, std::pair<double, double>> cur;
    std::vector<double> res;
    for (const SatObs& so : e.sats) {
      const SignalObs& s = so.signals[0];
      cur[so.sat.index()] = {s.carrier_cycles, s.doppler_hz};
      auto it = prev.find(so.sat.index());
      if (it == prev.end() || s.lli != 0) continue;
      // Wavelength-weighted (cycles of different systems): compare in m/s.
      const double lambda = carrier_wavelength_m(so.sat.sys);
      const double from_phase = -(s.carrier_cycles - it->second.first) * lambda;
      const double mean_dop = 0.5 * (s.doppler_hz + it->second.second) * lambda;
      res.push_back(from_phase - mean_dop);
    }
    if (res.size() >= 3) {
      std::vector<double> sorted = res;
      std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
      const double med = sorted[sorted.size() / 2];
      for (double v : res) {
        worst_hz = std::max(worst_hz, std::fabs(v - med) / 0.19);
        ++n;
      }
    }
    prev = cur;
  }
  ASSERT_GT(n, 500);
  // Doppler noise 0.05 Hz at 45 dB-Hz (0.2 Hz at 33 dB-Hz), halved by the two-epoch mean; the
  // trapezoid's error where the vehicle's acceleration steps is a_step dt / 8 <= 0.2 m/s: 1 Hz.
  EXPECT_LT(worst_hz, 1.5);
}

TEST(SimGnss, WlsOnWrittenFilesIsAccurateInOpenSky) {
  Scenario sc = parse_or_die(open_sky_yaml(1.0, 13));
  const std::string dir = temp_dir("wls");
  Result<SimReport> rep = write_gnss_outputs(sc, sc.text, dir);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  Result<std::string> obs_text = read_file(dir + "/rover.obs");
  Result<std::string> nav_text = read_file(dir + "/nav.rnx");
  ASSERT_TRUE(obs_text.ok() && nav_text.ok());
  Result<RinexObsFile> obs = parse_rinex_obs(*obs_text, "rover.obs");
  ASSERT_TRUE(obs.ok()) << obs.error().message;
  EXPECT_TRUE(obs->warnings.empty());
  Result<NavData> nav = parse_rinex_nav(*nav_text, "nav.rnx");
  ASSERT_TRUE(nav.ok()) << nav.error().message;
  const EphemerisStore eph(*nav);
  Result<Truth> truth = read_truth_file(dir + "/truth.csv", TruthOptions{});
  ASSERT_TRUE(truth.ok()) << truth.error().message;
  EXPECT_EQ(truth->format, TruthFormat::kGraphGnssCsv);
  ASSERT_EQ(truth->epochs.size(), obs->epochs.size());
  WlsStage wls;
  double sum_2d = 0.0;
  int n = 0;
  for (std::size_t k = 0; k < obs->epochs.size(); ++k) {
    EpochContext ctx;
    ctx.rover = &obs->epochs[k];
    ctx.ephemerides = &eph;
    PositionSolution sol;
    wls.process(ctx, &sol);
    if (sol.status != SolutionStatus::kOk) continue;
    ASSERT_EQ(truth->epochs[k].t, obs->epochs[k].t);
    const Eigen::Vector3d enu = geo::ecef_to_enu(sol.ecef_m, truth->epochs[k].ecef_m);
    sum_2d += std::hypot(enu.x(), enu.y());
    ++n;
  }
  EXPECT_EQ(n, static_cast<int>(obs->epochs.size()));
  ASSERT_GT(n, 0);
  const double mean_2d = sum_2d / n;
  EXPECT_LT(mean_2d, 3.0);
  std::printf("open-sky WLS 2D mean %.2f m over %d epochs\n", mean_2d, n);
}

TEST(SimGnss, RtklibReadsTheFilesAndSolves) {
  if (std::system("command -v rnx2rtkp >/dev/null 2>&1") != 0) GTEST_SKIP() << "no rnx2rtkp";
  Scenario sc = parse_or_die(open_sky_yaml(1.0, 14));
  const std::string dir = temp_dir("rtklib");
  Result<SimReport> rep = write_gnss_outputs(sc, sc.text, dir);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  // Single point positioning, GPS + BDS, broadcast iono/tropo, 10 deg mask.
  const std::string cmd = "rnx2rtkp -p 0 -sys G,C -m 10 -o " + dir + "/rtk.pos " + dir +
                          "/rover.obs " + dir + "/nav.rnx > " + dir + "/rtk.log 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << slurp(dir + "/rtk.log");
  Result<Truth> sol = read_truth_file(dir + "/rtk.pos", TruthOptions{});
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  Result<Truth> truth = read_truth_file(dir + "/truth.csv", TruthOptions{});
  ASSERT_TRUE(truth.ok());
  EXPECT_GE(sol->epochs.size(), truth->epochs.size() - 2);
  std::map<std::int64_t, Eigen::Vector3d> ref;
  for (const TruthEpoch& e : truth->epochs) ref[e.t.ns] = e.ecef_m;
  double sum = 0.0;
  int n = 0;
  for (const TruthEpoch& e : sol->epochs) {
    auto it = ref.find(e.t.ns);
    if (it == ref.end()) continue;
    const Eigen::Vector3d enu = geo::ecef_to_enu(e.ecef_m, it->second);
    sum += std::hypot(enu.x(), enu.y());
    ++n;
  }
  ASSERT_GT(n, 100);
  EXPECT_LT(sum / n, 4.0);
  std::printf("RTKLIB rnx2rtkp single: %d epochs, 2D mean %.2f m\n", n, sum / n);
  // The base file is a valid RINEX obs too.
  const std::string cmd_base = "rnx2rtkp -p 0 -sys G,C -o " + dir + "/base.pos " + dir +
                               "/base.obs " + dir + "/nav.rnx > " + dir + "/base.log 2>&1";
  ASSERT_EQ(std::system(cmd_base.c_str()), 0);
  Result<Truth> base = read_truth_file(dir + "/base.pos", TruthOptions{});
  ASSERT_TRUE(base.ok());
  EXPECT_GT(base->epochs.size(), 100u);
}

TEST(SimGnss, NavFileRoundTripsTheEphemeridesExactly) {
  Scenario sc = parse_or_die(open_sky_yaml(1.0, 15));
  const std::string dir = temp_dir("nav");
  ASSERT_TRUE(write_gnss_outputs(sc, sc.text, dir).ok());
  Result<EphemerisStore> orig = load_nav(sc);
  ASSERT_TRUE(orig.ok());
  Result<NavData> back = parse_rinex_nav(*read_file(dir + "/nav.rnx"), "nav.rnx");
  ASSERT_TRUE(back.ok()) << back.error().message;
  ASSERT_FALSE(back->kepler.empty());
  EXPECT_TRUE(back->gps_iono.valid);
  EXPECT_EQ(back->gps_iono.alpha, orig->gps_iono().alpha);
  EXPECT_EQ(back->gps_iono.beta, orig->gps_iono().beta);
  int bds = 0;
  for (const KeplerEphemeris& b : back->kepler) {
    const KeplerEphemeris* o = nullptr;
    for (const KeplerEphemeris& k : orig->nav().kepler) {
      if (k.sat == b.sat && k.toe == b.toe && k.iode == b.iode) o = &k;
    }
    ASSERT_NE(o, nullptr) << b.sat.to_string();
    EXPECT_EQ(b.toc, o->toc) << b.sat.to_string();
    EXPECT_EQ(b.week, o->week);
    EXPECT_EQ(b.toe_s, o->toe_s);
    EXPECT_EQ(b.af0_s, o->af0_s);
    EXPECT_EQ(b.m0_rad, o->m0_rad);
    EXPECT_EQ(b.sqrt_a, o->sqrt_a);
    EXPECT_EQ(b.omega0_rad, o->omega0_rad);
    EXPECT_EQ(b.idot_rad_s, o->idot_rad_s);
    EXPECT_EQ(b.tgd_s, o->tgd_s);
    EXPECT_EQ(b.health, o->health);
    EXPECT_EQ(b.iodc, o->iodc);
    bds += b.sat.sys == Constellation::kBeidou;
  }
  EXPECT_GT(bds, 5);
}

TEST(SimGnss, SameSeedSameBytesOtherSeedOtherNoise) {
  Scenario sc = parse_or_die(open_sky_yaml(1.0, 21));
  const std::string a = temp_dir("det_a"), b = temp_dir("det_b"), c = temp_dir("det_c");
  ASSERT_TRUE(write_gnss_outputs(sc, sc.text, a).ok());
  ASSERT_TRUE(write_gnss_outputs(sc, sc.text, b).ok());
  Scenario other = parse_or_die(open_sky_yaml(1.0, 22));
  ASSERT_TRUE(write_gnss_outputs(other, other.text, c).ok());
  for (const char* f : {"rover.obs", "base.obs", "nav.rnx", "truth.csv", "labels.csv",
                        "rover_clock.csv", "scenario.yaml", "sat_classes.csv"}) {
    const std::string fa = slurp(a + "/" + f);
    EXPECT_FALSE(fa.empty()) << f;
    EXPECT_EQ(fa, slurp(b + "/" + f)) << f;
  }
  EXPECT_NE(slurp(a + "/rover.obs"), slurp(c + "/rover.obs"));
  EXPECT_EQ(slurp(a + "/truth.csv"), slurp(c + "/truth.csv"));  // the seed moves noise only
}

TEST(SimGnss, Canyon2NlosPseudorangesCarryTheirExcessPath) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  Result<Scenario> loaded =
      load_scenario(presets_dir() + "/canyon2.yaml", std::string(CANYON_SHARED_DATA));
  ASSERT_TRUE(loaded.ok()) << loaded.error().message;
  Scenario sc = *loaded;
  sc.duration_s = 90.0;
  sc.receiver.cn0_noise_db = 0.0;
  Result<EphemerisStore> eph = load_nav(sc);
  ASSERT_TRUE(eph.ok()) << eph.error().message;
  const Scene scene(sc);
  Result<WaypointTrajectory> tr = WaypointTrajectory::build(sc.trajectory, 330.0);
  ASSERT_TRUE(tr.ok());
  Result<GnssSimOutput> out = simulate_gnss(sc, *eph, scene, *tr);
  ASSERT_TRUE(out.ok()) << out.error().message;
  EXPECT_GT(out->n_nlos, 50);
  EXPECT_GT(out->n_multipath, 50);
  EXPECT_GT(out->n_blocked, 100);
  const SceneFrame frame(sc);
  // Labels come in the same order as the rover's signals.
  std::size_t li = 0;
  int nlos = 0;
  double worst_z = 0.0;
  for (std::size_t k = 0; k < out->rover.size(); ++k) {
    const ObsEpoch& e = out->rover[k];
    const double bias_s = out->rover_clock[k].bias_s;
    const GnssTime t_rx = e.t.plus_s(-bias_s);
    const Eigen::Vector3d rx = frame.to_ecef(tr->at(t_rx - sc.start).pos_m);
    const Eigen::Vector3d llh = geo::ecef_to_llh(rx);
    for (const SatObs& so : e.sats) {
      ASSERT_LT(li, out->labels.size());
      const SignalLabel& lab = out->labels[li++];
      ASSERT_EQ(lab.sat, so.sat);
      ASSERT_EQ(lab.t, e.t);
      if (lab.cls != LinkClass::kNlos) continue;
      EXPECT_GT(lab.excess_m, 0.0);
      const SignalObs& sig = so.signals[0];
      SatState st;
      GnssTime t_tx;
      const double rho = reference_range(*eph, so.sat, t_rx, rx, &st, &t_tx);
      const geo::AzEl ae = geo::azimuth_elevation(rx, st.pos_m);
      const bool bds = so.sat.sys == Constellation::kBeidou;
      const double iono_s =
          bds ? klobuchar_bds_delay_s(eph->bds_iono(), t_rx, llh.x(), llh.y(), ae.az_rad, ae.el_rad)
              : klobuchar_gps_delay_s(eph->gps_iono(), t_rx, llh.x(), llh.y(), ae.az_rad,
                                      ae.el_rad);
      const double model = rho + kC * (bias_s - st.clock_bias_s) +
                           kC * eph->group_delay_s(so.sat, t_tx, sig.band) + kC * iono_s * 1.2 +
                           saastamoinen_delay_m(llh.x(), llh.z(), ae.el_rad) * 1.05;
      const double chip = kC / (bds ? 2.046e6 : 1.023e6);
      const double cn0 = std::pow(10.0, sig.cn0_dbhz / 10.0);
      const double sigma = chip * std::sqrt(0.5 / (2 * cn0) * (1 + 2 / (0.02 * cn0 * 1.5)));
      worst_z = std::max(worst_z, std::fabs(sig.pseudorange_m - model - lab.excess_m) / sigma);
      // A reflected signal is weaker than the direct one at that elevation by the reflection
      // loss, a diffracted one by at least J(0) = 6 dB (within the C/N0 noise).
      const double min_loss_db = std::min(sc.receiver.reflection_loss_db, knife_edge_loss_db(0.0));
      EXPECT_LE(sig.cn0_dbhz, cn0_direct_dbhz(sc.receiver, ae.el_rad) - min_loss_db +
                                  5.0 * sc.receiver.cn0_noise_db);
      ++nlos;
    }
  }
  EXPECT_EQ(li, out->labels.size());
  ASSERT_GT(nlos, 50);
  EXPECT_LT(worst_z, 5.0);
}

// Knife-edge loss against the exact Fresnel-Kirchhoff expression (ITU-R P.526 Eq. 26-27):
//   J(nu) = -20 log10( sqrt((1 - C - S)^2 + (C - S)^2) / 2 ),  C, S = Fresnel integrals at nu,
// with C and S integrated here by Simpson's rule: the ITU approximation is within 0.13 dB of it
// from nu = -0.7 to 8.
TEST(SimGnss, KnifeEdgeLossFollowsTheFresnelIntegrals) {
  auto fresnel = [](double nu, double* c, double* s) {
    const int n = 20000;  // even
    const double h = nu / n;
    double sc = 0.0, ss = 0.0;
    for (int i = 0; i <= n; ++i) {
      const double t = i * h;
      const double w = (i == 0 || i == n) ? 1.0 : (i % 2 == 1 ? 4.0 : 2.0);
      sc += w * std::cos(std::numbers::pi * t * t / 2.0);
      ss += w * std::sin(std::numbers::pi * t * t / 2.0);
    }
    *c = sc * h / 3.0;
    *s = ss * h / 3.0;
  };
  for (double nu : {-0.7, -0.3, 0.0, 0.5, 1.0, 1.5, 2.4, 4.0, 8.0}) {
    double c = 0.0, s = 0.0;
    fresnel(nu, &c, &s);
    const double exact_db =
        -20.0 * std::log10(std::sqrt((1.0 - c - s) * (1.0 - c - s) + (c - s) * (c - s)) / 2.0);
    EXPECT_NEAR(knife_edge_loss_db(nu), exact_db, 0.2) << "nu " << nu;
  }
  EXPECT_NEAR(knife_edge_loss_db(0.0), 6.02, 0.05);  // half the field: -6 dB at the boundary
  EXPECT_EQ(knife_edge_loss_db(-1.0), 0.0);          // well clear of the edge
}

// Roof-edge diffraction: the closed-form Keller point against a brute-force search of the least
// path over the edge, and the broadside case by hand: for an edge at horizontal distance d and
// height dz above the antenna, seen at elevation theta = atan(dz / d) with R = hypot(d, dz), a
// satellite at elevation el < theta in the plane normal to the edge diffracts with
// Delta = R (1 - cos(theta - el)).
TEST(SimGnss, RoofEdgeDiffractionTakesTheLeastPathOverTheEdge) {
  Wall wall;
  wall.a_m = {-60.0, 10.0};
  wall.b_m = {80.0, 10.0};
  wall.height_m = 30.0;
  const Eigen::Vector3d p(3.0, 0.0, 2.0);
  const double lambda = 0.1903;
  constexpr double kDeg = std::numbers::pi / 180.0;
  // Broadside (azimuth north = +y, normal to the edge).
  {
    const double d = 10.0, dz = 28.0;
    const double theta = std::atan2(dz, d), el = theta - 3.0 * kDeg;
    const Eigen::Vector3d u(0.0, std::cos(el), std::sin(el));
    Diffraction diff;
    ASSERT_TRUE(roof_edge_diffraction(wall, p, u, lambda, &diff));
    const double expected = std::hypot(d, dz) * (1.0 - std::cos(theta - el));
    EXPECT_NEAR(diff.excess_m, expected, 1e-9);
    EXPECT_NEAR(diff.edge_point_m.x(), 3.0, 1e-9);
    EXPECT_NEAR(diff.nu, 2.0 * std::sqrt(expected / lambda), 1e-12);
  }
  // Oblique: azimuth 35 deg, so Q slides along the edge.
  for (double el_deg : {50.0, 60.0, 68.0}) {
    const double az = 35.0 * kDeg, el = el_deg * kDeg;
    const Eigen::Vector3d u(std::cos(el) * std::sin(az), std::cos(el) * std::cos(az), std::sin(el));
    Diffraction diff;
    ASSERT_TRUE(roof_edge_diffraction(wall, p, u, lambda, &diff));
    double best = INFINITY, best_x = 0.0;
    for (double x = -60.0; x <= 80.0; x += 1e-4) {
      const Eigen::Vector3d w = Eigen::Vector3d(x, 10.0, 30.0) - p;
      const double excess = w.norm() - w.dot(u);
      if (excess < best) {
        best = excess;
        best_x = x;
      }
    }
    EXPECT_NEAR(diff.excess_m, best, 1e-7) << el_deg;
    EXPECT_NEAR(diff.edge_point_m.x(), best_x, 2e-4) << el_deg;
    EXPECT_NEAR(diff.edge_point_m.y(), 10.0, 1e-12);
    EXPECT_NEAR(diff.edge_point_m.z(), 30.0, 1e-12);
  }
}

}  // namespace
}  // namespace canyon::sim
