// Seed B's GNSS-VI initialization (core/fusion/gnss_vi_init.h): the alignment's closed form on
// exact samples, and the acceptance on the simulator: over 20 start times of simulated
// canyon 1 (GNSS only, from a fresh clone: the bundled MIT nav file), the yaw of the link from
// the position set (DD code + ambiguity-free DD carrier) and the Doppler velocities is within
// 2 deg and at most half the conventional WLS-alignment's error.
//
// The local trajectory the alignment takes is what the visual-inertial initialization delivers
// (seed B D.1): the antenna's positions and velocities in a gravity-aligned frame of unknown yaw
// and origin. canyon's window has no visual-inertial initialization yet, so the test draws that
// trajectory from the simulator's truth in a frame rotated by a random yaw and shifted, with a
// VIO's errors: a position random walk of 1 % of the distance travelled per step and 3 cm/s
// velocity noise. The GNSS side is the simulator's RINEX through canyon's WLS, SD front end and
// DD formation, as RTK-IG forms them.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "core/fusion/gnss_vi_init.h"
#include "core/fusion/rtk_ig_stage.h"
#include "core/geo/geodesy.h"
#include "core/gnss/spp.h"
#include "tests/unit/rtk_test_support.h"
#include "tests/unit/test_data.h"
#include "tools/lib/truth.h"

namespace canyon::fusion {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = std::numbers::pi / 180.0;

double wrap(double a) { return std::remainder(a, 2.0 * std::numbers::pi); }

Eigen::Vector3d rot_z(double yaw, const Eigen::Vector3d& v) {
  return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * v;
}

TEST(GnssViAlignment, ExactSamplesGiveTheYawAndTranslation) {
  const double yaw = 1.234;
  const Eigen::Vector3d t(12.0, -7.0, 3.0);
  std::vector<AlignmentSample> s;
  for (int k = 0; k < 8; ++k) {
    AlignmentSample a;
    a.local_m = Eigen::Vector3d(3.0 * k, 0.4 * k * k, 0.1 * k);
    a.local_vel_m_s = Eigen::Vector3d(3.0, 0.8 * k, 0.1);
    a.gnss_enu_m = rot_z(yaw, a.local_m) + t;
    a.gnss_vel_enu_m_s = rot_z(yaw, a.local_vel_m_s);
    a.position_sigma_m = 1.0;
    a.velocity_sigma_m_s = 0.1;
    s.push_back(a);
  }
  const GnssViInitOptions o;
  Result<LinkAlignment> r = align_yaw_translation(s, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_NEAR(wrap(r->yaw_rad - yaw), 0.0, 1e-12);
  EXPECT_LT((r->translation_m - t).norm(), 1e-9);
  EXPECT_LT(r->position_rms_m, 1e-9);
  // Velocities alone carry the yaw (the translation is then unobserved).
  for (AlignmentSample& a : s) a.position_sigma_m = 0.0;
  r = align_yaw_translation(s, o);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(wrap(r->yaw_rad - yaw), 0.0, 1e-12);
  // One gross outlier among the positions: the Cauchy passes keep the yaw.
  for (AlignmentSample& a : s) a.position_sigma_m = 1.0;
  s[3].gnss_enu_m += Eigen::Vector3d(40.0, -30.0, 0.0);
  r = align_yaw_translation(s, o);
  ASSERT_TRUE(r.ok());
  EXPECT_LT(std::fabs(wrap(r->yaw_rad - yaw)), 0.5 * kDeg);
}

TEST(GnssViAlignment, StandingStillIsRefused) {
  std::vector<AlignmentSample> s(5);
  for (AlignmentSample& a : s) a.position_sigma_m = 1.0;  // all at the origin, no velocity
  const Result<LinkAlignment> r = align_yaw_translation(s, GnssViInitOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("standing"), std::string::npos) << r.error().message;
}

TEST(GnssViInit, OptionsNameTheKeyAndRange) {
  GnssViInitOptions o;
  o.max_iterations = 2.5;
  std::string err;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_NE(err.find("max_iterations"), std::string::npos) << err;
  o = GnssViInitOptions{};
  o.cauchy_c = 0.0;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_NE(err.find("cauchy_c: 0 outside [0.5, 100]"), std::string::npos) << err;
}

// The simulated drive's per-epoch GNSS: code WLS (position, Doppler velocity) and DD blocks.
struct SimEpoch {
  GnssTime t;
  PositionSolution spp;
  GnssInitEpoch init;
};

// Simulated canyon 1 and seed B's street (the m8t receiver, heavy scattered NLOS), 200 s of
// GNSS each, made by the test.
class GnssViInitSim : public ::testing::TestWithParam<const char*> {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           (std::string("canyon_gnssvi_") + GetParam() + "_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    std::string cmd = CANYON_BIN_DIR;
    cmd += "/canyon sim --preset ";
    cmd += GetParam();
    cmd += " --start 2024-06-24T08:10:00 --duration 200";
    cmd += " --no-lidar --no-imu --no-fisheye --no-forward-camera --nav ";
    cmd += testing::test_data("nagoya_static/base.nav");
    cmd += " --out ";
    cmd += dir_.string();
    cmd += " >/dev/null 2>&1";
    sim_ok_ = std::system(cmd.c_str()) == 0;
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  bool sim_ok_ = false;
};

TEST_P(GnssViInitSim, YawOverTwentyStartsBeatsTheWlsAlignment) {
  ASSERT_TRUE(sim_ok_) << "canyon sim failed";
  const RinexObsFile rover = rtk::testing::load_obs((dir_ / "rover.obs").string());
  const RinexObsFile base = rtk::testing::load_obs((dir_ / "base.obs").string());
  const EphemerisStore eph(rtk::testing::load_nav((dir_ / "nav.rnx").string()));
  Result<Truth> truth = read_truth_file((dir_ / "truth.csv").string(), TruthOptions{});
  ASSERT_TRUE(truth.ok()) << truth.error().message;
  ASSERT_GT(base.header.approx_pos_m.norm(), 6e6);
  BaseStation station;
  station.ecef_m = base.header.approx_pos_m;

  // canyon's RTK-IG front end, as RtkIgFront runs it: the WLS, then the SDs at its fix.
  const RtkIgOptions rig = RtkIgOptions::defaults();
  WlsStage wls(rig.rtk.spp);
  rtk::SdFrontEnd front(rtk::sd_front_end_options(rig.rtk));
  std::vector<SimEpoch> epochs;
  std::size_t bi = 0;
  for (const ObsEpoch& e : rover.epochs) {
    EpochContext ctx;
    ctx.rover = &e;
    ctx.base = rtk::testing::nearest_base_epoch(base, e.t, &bi);
    ctx.base_station = &station;
    ctx.ephemerides = &eph;
    SimEpoch s;
    s.t = e.t;
    wls.process(ctx, &s.spp);
    if (s.spp.status != SolutionStatus::kOk || !s.spp.has_velocity) continue;
    if (!front.form(ctx, station.ecef_m, s.spp.ecef_m)) continue;
    front.track(e.t, ctx.base->t);
    s.init.t_ns = e.t.ns;
    s.init.lin_ecef_m = s.spp.ecef_m;
    s.init.blocks = dd_blocks(front.single_differences(), rig.window.phase_sigma_ratio);
    epochs.push_back(std::move(s));
  }
  ASSERT_GE(epochs.size(), 190u);
  // The truth at each epoch (1 Hz, on the epochs) and its velocity by central differences.
  auto truth_at = [&](GnssTime t) {
    for (const TruthEpoch& te : truth->epochs)
      if (std::fabs(te.t - t) < 1e-3) return te.ecef_m;
    ADD_FAILURE() << "no truth at " << t.ns;
    return Eigen::Vector3d(Eigen::Vector3d::Zero());
  };

  constexpr int kWindow = 10;
  constexpr int kStarts = 20;
  std::mt19937_64 rng(2026);
  std::uniform_real_distribution<double> yaw_u(-std::numbers::pi, std::numbers::pi);
  std::normal_distribution<double> unit(0.0, 1.0);
  const GnssViInitOptions options;
  GnssViInitOptions code_only = options;
  code_only.use_carrier = false;
  double sum_new = 0.0, sum_wls = 0.0, sum_code = 0.0, max_new = 0.0, max_wls = 0.0;
  int n = 0, moving_starts = 0;
  for (int i = 0; moving_starts < kStarts && i + kWindow + 1 < static_cast<int>(epochs.size());
       i += 5) {
    // The drive stands still for ~40 s (the yaw is not observable there from any trajectory).
    const Eigen::Vector3d a = truth_at(epochs[static_cast<std::size_t>(i)].t);
    const Eigen::Vector3d b = truth_at(epochs[static_cast<std::size_t>(i + kWindow - 1)].t);
    if ((b - a).norm() < 20.0) continue;
    ++moving_starts;
    const std::span<const SimEpoch> win(epochs.data() + i, kWindow);
    const Eigen::Vector3d anchor = win[0].spp.ecef_m;
    const Eigen::Matrix3d r_enu =
        geo::ecef_to_enu_rotation(geo::ecef_to_llh(anchor).x(), geo::ecef_to_llh(anchor).y());
    // The VIO's local frame: truth rotated by -yaw_true about up, shifted, with drift.
    const double yaw_true = yaw_u(rng);
    const Eigen::Vector3d shift(100.0 * unit(rng), 100.0 * unit(rng), 2.0 * unit(rng));
    std::vector<Eigen::Vector3d> local_p, local_v;
    Eigen::Vector3d drift = Eigen::Vector3d::Zero();
    for (int k = 0; k < kWindow; ++k) {
      const auto e = static_cast<std::size_t>(i) + static_cast<std::size_t>(k);
      const Eigen::Vector3d p = geo::ecef_to_enu(truth_at(epochs[e].t), anchor);
      const Eigen::Vector3d v =
          r_enu * (truth_at(epochs[e + 1].t) - truth_at(epochs[e - (e > 0 ? 1 : 0)].t)) /
          (epochs[e + 1].t - epochs[e - (e > 0 ? 1 : 0)].t);
      if (k > 0) {
        const double step = (truth_at(epochs[e].t) - truth_at(epochs[e - 1].t)).norm();
        drift += 0.01 * step * Eigen::Vector3d(unit(rng), unit(rng), unit(rng));
      }
      local_p.push_back(rot_z(-yaw_true, p) + shift + drift);
      local_v.push_back(rot_z(-yaw_true, v) +
                        0.03 * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)));
    }
    // Proposed: the position set and the Doppler velocities.
    std::vector<GnssInitEpoch> init;
    for (const SimEpoch& s : win) init.push_back(s.init);
    auto align_set = [&](const GnssViInitOptions& o) {
      Result<PositionSet> set = estimate_position_set(init, o);
      EXPECT_TRUE(set.ok()) << (set ? "" : set.error().message);
      if (!set) return 1e9;
      std::vector<AlignmentSample> samples;
      for (int k = 0; k < kWindow; ++k) {
        const SimEpoch& s = win[static_cast<std::size_t>(k)];
        AlignmentSample a;
        a.gnss_enu_m = geo::ecef_to_enu(set->ecef_m[static_cast<std::size_t>(k)], anchor);
        const Eigen::Matrix3d c =
            r_enu * set->cov_ecef_m2[static_cast<std::size_t>(k)] * r_enu.transpose();
        a.position_sigma_m = std::sqrt(0.5 * (c(0, 0) + c(1, 1)) + 0.05 * 0.05);
        a.local_m = local_p[static_cast<std::size_t>(k)];
        a.gnss_vel_enu_m_s = r_enu * s.spp.vel_ecef_m_s;
        const Eigen::Matrix3d cv = r_enu * s.spp.vel_cov_ecef_m2_s2 * r_enu.transpose();
        a.velocity_sigma_m_s = std::sqrt(0.5 * (cv(0, 0) + cv(1, 1)) + 0.03 * 0.03);
        a.local_vel_m_s = local_v[static_cast<std::size_t>(k)];
        samples.push_back(a);
      }
      Result<LinkAlignment> al = align_yaw_translation(samples, o);
      EXPECT_TRUE(al.ok()) << (al ? "" : al.error().message);
      return al ? std::fabs(wrap(al->yaw_rad - yaw_true)) : 1e9;
    };
    const double e_new = align_set(options);
    const double e_code = align_set(code_only);
    // Conventional: the WLS positions alone.
    std::vector<AlignmentSample> samples;
    for (int k = 0; k < kWindow; ++k) {
      const SimEpoch& s = win[static_cast<std::size_t>(k)];
      AlignmentSample a;
      a.gnss_enu_m = geo::ecef_to_enu(s.spp.ecef_m, anchor);
      a.position_sigma_m =
          std::sqrt(0.5 * (s.spp.cov_enu_m2(0, 0) + s.spp.cov_enu_m2(1, 1)) + 0.05 * 0.05);
      a.local_m = local_p[static_cast<std::size_t>(k)];
      samples.push_back(a);
    }
    Result<LinkAlignment> al = align_yaw_translation(samples, options);
    ASSERT_TRUE(al.ok()) << al.error().message;
    const double e_wls = std::fabs(wrap(al->yaw_rad - yaw_true));
    std::printf(
        "[ gnss-vi init %s ] epoch %3d: yaw error %.2f deg (code + Doppler %.2f), WLS %.2f\n",
        GetParam(), i, e_new / kDeg, e_code / kDeg, e_wls / kDeg);
    sum_new += e_new;
    sum_code += e_code;
    sum_wls += e_wls;
    max_new = std::max(max_new, e_new);
    max_wls = std::max(max_wls, e_wls);
    ++n;
  }
  ASSERT_EQ(n, kStarts);
  const double mean_new = sum_new / n / kDeg, mean_wls = sum_wls / n / kDeg;
  std::printf(
      "[ gnss-vi init %s ] %d starts: mean yaw error %.2f deg (max %.2f), code + Doppler %.2f, WLS "
      "alignment %.2f (max %.2f)\n",
      GetParam(), n, mean_new, max_new / kDeg, sum_code / n / kDeg, mean_wls, max_wls / kDeg);
  EXPECT_LE(mean_new, 2.0);
  EXPECT_LE(mean_new, 0.5 * mean_wls);
}

INSTANTIATE_TEST_SUITE_P(Presets, GnssViInitSim, ::testing::Values("canyon1", "seedb1"));

}  // namespace
}  // namespace canyon::fusion
