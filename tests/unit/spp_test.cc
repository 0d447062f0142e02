// WLS stage on observations simulated from real HKSC broadcast ephemerides at a known position.
#include "core/gnss/spp.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr const char* kGpsNav = "urbannav_hk_20190428_tst/hksc1180.19n";
constexpr const char* kBdsNav = "urbannav_hk_20190428_tst/hksc1180.19b";

EphemerisStore load_store() {
  NavData nav;
  for (const char* rel : {kGpsNav, kBdsNav}) {
    const std::string path = testing::shared_data(rel);
    Result<std::string> text = read_file(path);
    EXPECT_TRUE(text.ok()) << path;
    if (!text.ok()) continue;
    Result<NavData> parsed = parse_rinex_nav(*text, path);
    EXPECT_TRUE(parsed.ok()) << (parsed.ok() ? "" : parsed.error().message);
    if (parsed.ok()) merge_nav(&nav, *parsed);
  }
  return EphemerisStore(std::move(nav));
}

struct SimSat {
  SatId sat;
  double el_rad = 0.0;
  double az_rad = 0.0;
  double cn0_dbhz = 0.0;
  double sigma_m = 0.0;
  double bias_m = 0.0;
};

// Simulates one epoch: true receiver at truth_m, receiver clock clock_m (m) and drift (m/s),
// moving at vel_m_s. Pseudoranges follow the full model (light time, Sagnac, satellite clock,
// TGD, Klobuchar, Saastamoinen) plus Gaussian noise of the Eq. 12 sigma and per-satellite bias.
class Simulator {
 public:
  Simulator(const EphemerisStore* store, Eigen::Vector3d truth_m, GnssTime t_true)
      : store_(store), truth_m_(truth_m), t_true_(t_true) {}

  // The GPS and BDS satellites above 10 deg at the truth.
  std::vector<SimSat> visible(const WeightingOptions& w) const {
    std::vector<SimSat> out;
    for (Constellation sys : {Constellation::kGps, Constellation::kBeidou}) {
      for (int prn = 1; prn <= (sys == Constellation::kGps ? 32 : 37); ++prn) {
        const SatId sat{sys, static_cast<std::uint8_t>(prn)};
        const auto st = store_->compute(sat, t_true_.plus_s(-0.075));
        if (!st || !st->healthy) continue;
        const geo::AzEl ae = geo::azimuth_elevation(truth_m_, st->pos_m);
        if (ae.el_rad < 10.0 * kDeg) continue;
        SimSat s;
        s.sat = sat;
        s.el_rad = ae.el_rad;
        s.az_rad = ae.az_rad;
        s.cn0_dbhz = 30.0 + 18.0 * std::sin(ae.el_rad);
        s.sigma_m = std::sqrt(pseudorange_variance_m2(w, ae.el_rad, s.cn0_dbhz));
        out.push_back(s);
      }
    }
    return out;
  }

  ObsEpoch epoch(const std::vector<SimSat>& sats, double clock_m, double drift_m_s,
                 const Eigen::Vector3d& vel_m_s, std::mt19937_64* rng, double dop_sigma_m_s) const {
    ObsEpoch e;
    e.t = t_true_.plus_s(clock_m / kSpeedOfLight_m_s);  // receiver tag carries its clock error
    const Eigen::Vector3d llh = geo::ecef_to_llh(truth_m_);
    std::normal_distribution<double> unit(0.0, 1.0);
    for (const SimSat& s : sats) {
      // Light-time iteration for the transmission time.
      double tau_s = 0.075;
      SatState st;
      for (int i = 0; i < 5; ++i) {
        st = *store_->compute(s.sat, t_true_.plus_s(-tau_s));
        tau_s = geo::geometric_range_m(st.pos_m, truth_m_) / kSpeedOfLight_m_s;
      }
      const GnssTime t_tx = t_true_.plus_s(-tau_s);
      const bool bds = s.sat.sys == Constellation::kBeidou;
      const int band = bds ? 2 : 1;
      double iono_m = 0.0;
      if (bds && store_->bds_iono().valid) {
        iono_m = kSpeedOfLight_m_s * klobuchar_bds_delay_s(store_->bds_iono(), e.t, llh.x(),
                                                           llh.y(), s.az_rad, s.el_rad);
      } else {
        iono_m =
            kSpeedOfLight_m_s *
            klobuchar_gps_delay_s(store_->gps_iono(), e.t, llh.x(), llh.y(), s.az_rad, s.el_rad) *
            (bds ? iono_frequency_scale(kFreqL1_hz, kFreqB1I_hz) : 1.0);
      }
      const double tropo_m = saastamoinen_delay_m(llh.x(), llh.z(), s.el_rad);
      const double tgd_s = store_->group_delay_s(s.sat, t_tx, band);
      const double pr = tau_s * kSpeedOfLight_m_s + clock_m - kSpeedOfLight_m_s * st.clock_bias_s +
                        kSpeedOfLight_m_s * (std::isfinite(tgd_s) ? tgd_s : 0.0) + iono_m +
                        tropo_m + s.sigma_m * unit(*rng) + s.bias_m;
      // Range rate (RTKLIB resdop's model) for the Doppler.
      const Eigen::Vector3d los = (st.pos_m - truth_m_).normalized();
      const Eigen::Vector3d& vs = st.vel_m_s;
      const Eigen::Vector3d& rs = st.pos_m;
      const double rate =
          los.dot(vs - vel_m_s) + kOmegaEarth_rad_s / kSpeedOfLight_m_s *
                                      (vs.y() * truth_m_.x() + rs.y() * vel_m_s.x() -
                                       vs.x() * truth_m_.y() - rs.x() * vel_m_s.y());
      const double freq_hz = bds ? kFreqB1I_hz : kFreqL1_hz;
      const double range_rate =
          rate + drift_m_s - kSpeedOfLight_m_s * st.clock_drift_s_s + dop_sigma_m_s * unit(*rng);
      SatObs so;
      so.sat = s.sat;
      so.n_signals = 1;
      SignalObs& sig = so.signals[0];
      sig.code = bds ? std::array<char, 3>{'2', 'I', 0} : std::array<char, 3>{'1', 'C', 0};
      sig.band = static_cast<std::uint8_t>(band);
      sig.pseudorange_m = pr;
      sig.carrier_cycles = std::nan("");
      sig.doppler_hz = -range_rate * freq_hz / kSpeedOfLight_m_s;
      sig.cn0_dbhz = s.cn0_dbhz;
      e.sats.push_back(so);
    }
    return e;
  }

 private:
  const EphemerisStore* store_;
  Eigen::Vector3d truth_m_;
  GnssTime t_true_;
};

class SppSimTest : public ::testing::Test {
 protected:
  void SetUp() override {
    CANYON_REQUIRE_SHARED(kGpsNav);
    CANYON_REQUIRE_SHARED(kBdsNav);
    store_ = load_store();
    // UrbanNav TST ground-truth start (groundTruth_TST.csv, week 2051 TOW 46701).
    truth_m_ = geo::llh_to_ecef(Eigen::Vector3d(22.30115538 * kDeg, 114.17900033 * kDeg, 6.6));
    t_ = GnssTime::from_week_tow(2051, 46701.0);
  }

  double horizontal_error_m(const PositionSolution& s) const {
    const Eigen::Vector3d enu = geo::ecef_to_enu(s.ecef_m, truth_m_);
    return std::hypot(enu.x(), enu.y());
  }

  EphemerisStore store_;
  Eigen::Vector3d truth_m_;
  GnssTime t_;
};

TEST(SppOptionsTest, ValidationReportsKeyAndRange) {
  SppOptions o;
  std::string error;
  EXPECT_TRUE(o.is_valid(&error)) << error;
  o.elevation_mask_rad = 2.0;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "elevation_mask_rad: 2 outside [0, 1.4] rad");
  o = SppOptions{};
  o.weighting.cn0_slope_db = 0.0;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "weighting.cn0_slope_db: 0 outside [1, 100] dB");
  o = SppOptions{};
  o.use_gps = o.use_glonass = o.use_galileo = o.use_beidou = o.use_qzss = false;
  EXPECT_FALSE(o.is_valid(&error));
  o = SppOptions{};
  o.negative_threshold_ratio = 0.5;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "negative_threshold_ratio: 0.5 outside [1, 10] ");
  o = SppOptions{};
  o.height_rate_sigma_m_s = 0.0;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "height_rate_sigma_m_s: 0 outside [0.01, 100] m/s");
  o = SppOptions{};
  o.motion_accel_sigma_m_s2 = 0.0;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "motion_accel_sigma_m_s2: 0 outside [0.01, 100] m/s^2");
}

// A vehicle driving east at 10 m/s, 1 Hz. The motion prior is used from the second epoch (the
// first with a previous fix, velocity and covariance); in clean data it is never rejected and
// the covariance stays honest: the chain must not shrink it by re-counting old information.
// (With white simulated noise the bound over any correlation is pessimistic; urban errors are
// correlated, which is what it is for.)
// Then the vehicle "teleports" 300 m (what a wrong previous fix looks like to the prior): the
// prior is rejected, the fix follows the data, and the next epoch's prior (from that fix) is
// consistent again.
TEST_F(SppSimTest, MotionPriorUsedHonestAndRejectedWhenWrong) {
  SppOptions o;
  o.use_model_variances = false;  // the simulated noise is exactly the weighting model's
  const Eigen::Vector3d llh = geo::ecef_to_llh(truth_m_);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x(), llh.y());
  const Eigen::Vector3d vel = r.transpose() * Eigen::Vector3d(10.0, 0.0, 0.0);
  const Eigen::Vector3d jump = r.transpose() * Eigen::Vector3d(0.0, 300.0, 0.0);
  constexpr int kRuns = 10;
  constexpr int kEpochs = 25;
  constexpr int kJump = 20;
  double nees_sum = 0.0;
  int nees_n = 0;
  double sigma_first = 0.0, sigma_last = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    WlsStage stage(o);
    std::mt19937_64 rng(100 + run);
    PositionSolution sol;
    for (int k = 0; k < kEpochs; ++k) {
      const Eigen::Vector3d truth =
          truth_m_ + vel * k + (k >= kJump ? jump : Eigen::Vector3d::Zero());
      Simulator sim(&store_, truth, t_.plus_s(k));
      const std::vector<SimSat> sats = sim.visible(o.weighting);
      const ObsEpoch e = sim.epoch(sats, 30.0, 0.0, vel, &rng, 0.02);
      EpochContext ctx;
      ctx.rover = &e;
      ctx.ephemerides = &store_;
      stage.process(ctx, &sol);
      ASSERT_EQ(sol.status, SolutionStatus::kOk) << "epoch " << k;
      const WlsDiagnostics& d = stage.diagnostics();
      EXPECT_EQ(d.motion_prior_available, k > 0) << "epoch " << k;
      EXPECT_LT((sol.ecef_m - truth).norm(), 10.0) << "run " << run << " epoch " << k;
      if (k == kJump) {
        EXPECT_TRUE(d.motion_prior_rejected) << "run " << run;
        EXPECT_FALSE(d.motion_prior_used) << "run " << run;
        EXPECT_GT(d.motion_prior_mahalanobis, 10.0);
        continue;
      }
      EXPECT_FALSE(d.motion_prior_rejected) << "run " << run << " epoch " << k;
      EXPECT_EQ(d.motion_prior_used, k > 0) << "run " << run << " epoch " << k;
      const Eigen::Vector3d enu = geo::ecef_to_enu(sol.ecef_m, truth);
      const Eigen::Matrix2d c = sol.cov_enu_m2.topLeftCorner<2, 2>();
      nees_sum += enu.head<2>().dot(c.inverse() * enu.head<2>());
      ++nees_n;
      if (k == 0) sigma_first += std::sqrt(c.trace()) / kRuns;
      if (k == kJump - 1) sigma_last += std::sqrt(c.trace()) / kRuns;
    }
  }
  // 2 dof: an honest covariance gives a mean NEES of 2. The prior's covariance is a bound over
  // any correlation, so it may be pessimistic (below 2) but never optimistic by much.
  const double mean_nees = nees_sum / nees_n;
  std::printf(
      "motion prior: horizontal mean NEES %.3f; 2D sigma first epoch %.2f m, after %d "
      "epochs %.2f m\n",
      mean_nees, sigma_first, kJump - 1, sigma_last);
  EXPECT_LT(mean_nees, 2.6);
  EXPECT_GT(mean_nees, 0.3);
  // The chain neither shrinks the sigma epoch after epoch (as a Kalman filter that took
  // correlated errors as independent would) nor lets it run away: with 1 m^2 of acceleration
  // noise per epoch against ~1.5 m of data sigma it settles a little above the data's own.
  EXPECT_GT(sigma_last, 0.9 * sigma_first);
  EXPECT_LT(sigma_last, 1.5 * sigma_first);
}

// A static receiver: clean epochs build the height track; then an epoch whose low satellites
// all carry a common NLOS-like delay (which lifts an unaided fix, height and clock being nearly
// collinear) is held near the road by the aid, and the diagnostics say so.
TEST_F(SppSimTest, HeightAidingHoldsHeightInABiasedEpoch) {
  double up_error_m[2] = {0.0, 0.0};
  for (int aided = 0; aided < 2; ++aided) {
    SppOptions o;
    o.height_aiding = aided == 1;
    WlsStage stage(o);
    std::mt19937_64 rng(7);
    PositionSolution sol;
    for (int k = 0; k <= 30; ++k) {
      Simulator sim(&store_, truth_m_, t_.plus_s(k));
      std::vector<SimSat> sats = sim.visible(o.weighting);
      ASSERT_GE(sats.size(), 12u);
      if (k == 30) {
        for (SimSat& s : sats) {
          if (s.el_rad < 45.0 * kDeg) s.bias_m = 30.0;
        }
      }
      const ObsEpoch e = sim.epoch(sats, 100.0, 0.0, Eigen::Vector3d::Zero(), &rng, 0.02);
      EpochContext ctx;
      ctx.rover = &e;
      ctx.ephemerides = &store_;
      stage.process(ctx, &sol);
      ASSERT_EQ(sol.status, SolutionStatus::kOk) << "epoch " << k;
      const WlsDiagnostics& d = stage.diagnostics();
      if (k == 0 || !o.height_aiding) {
        EXPECT_FALSE(d.height_aided) << "epoch " << k;
      } else {
        EXPECT_TRUE(d.height_aided) << "epoch " << k;
        EXPECT_GT(d.height_prior_sigma_m, 0.0);
      }
      if (o.height_aiding && k < 30) {
        EXPECT_TRUE(d.height_track_updated) << "epoch " << k;
        EXPECT_TRUE(std::isfinite(d.unaided_height_m));
      }
    }
    up_error_m[aided] = std::fabs(geo::ecef_to_enu(sol.ecef_m, truth_m_).z());
  }
  EXPECT_GT(up_error_m[0], 10.0) << "the bias should lift the unaided fix";
  EXPECT_LT(up_error_m[1], 0.5 * up_error_m[0]);
}

TEST_F(SppSimTest, ConvergesFromEarthCentreWithCleanData) {
  SppOptions o;
  Simulator sim(&store_, truth_m_, t_);
  const std::vector<SimSat> sats = sim.visible(o.weighting);
  ASSERT_GE(sats.size(), 12u) << "too few satellites in the simulated sky";
  std::mt19937_64 rng(1);
  const Eigen::Vector3d vel(3.0, -4.0, 0.5);
  const ObsEpoch e = sim.epoch(sats, 12345.0, 2.5, vel, &rng, 0.02);
  WlsStage stage(o);
  EXPECT_EQ(stage.name(), "wls");
  PositionSolution sol;
  EpochContext ctx;
  ctx.rover = &e;
  ctx.ephemerides = &store_;
  stage.process(ctx, &sol);
  ASSERT_EQ(sol.status, SolutionStatus::kOk) << to_string(sol.status);
  EXPECT_LT((sol.ecef_m - truth_m_).norm(), 5.0);
  EXPECT_LT(sol.iterations, 40);
  EXPECT_EQ(sol.n_used, static_cast<int>(sats.size()));
  EXPECT_NEAR(sol.clock_bias_m[static_cast<int>(Constellation::kGps)], 12345.0, 5.0);
  EXPECT_TRUE(std::isfinite(sol.clock_bias_m[static_cast<int>(Constellation::kBeidou)]));
  EXPECT_TRUE(std::isnan(sol.clock_bias_m[static_cast<int>(Constellation::kGalileo)]));
  EXPECT_GT(sol.pdop, 0.5);
  EXPECT_LT(sol.pdop, 4.0);
  EXPECT_NEAR(sol.pdop * sol.pdop, sol.hdop * sol.hdop + sol.vdop * sol.vdop, 1e-9);
  EXPECT_GT(sol.gdop, sol.pdop);
  // Receiver time tag corrected by the clock lands on the true time.
  EXPECT_NEAR(sol.t - t_, 0.0, 1e-7);
  ASSERT_TRUE(sol.has_velocity);
  EXPECT_LT((sol.vel_ecef_m_s - vel).norm(), 0.1);
  EXPECT_NEAR(sol.clock_drift_m_s, 2.5, 0.05);
  for (const SatReport& r : sol.sats) {
    EXPECT_TRUE(r.used) << r.sat.to_string() << " " << to_string(r.reason);
    EXPECT_GT(r.weight, 0.0);
    EXPECT_TRUE(std::isfinite(r.residual_m));
  }
}

TEST_F(SppSimTest, CovarianceConsistentOverMonteCarlo) {
  SppOptions o;
  o.use_model_variances = false;  // the simulated noise is exactly the weighting model's
  Simulator sim(&store_, truth_m_, t_);
  const std::vector<SimSat> sats = sim.visible(o.weighting);
  std::mt19937_64 rng(7);
  double nees_sum = 0.0;
  double enu_nees_sum = 0.0;
  constexpr int kTrials = 300;
  for (int i = 0; i < kTrials; ++i) {
    const ObsEpoch e = sim.epoch(sats, 50.0, 0.0, Eigen::Vector3d::Zero(), &rng, 0.02);
    WlsStage stage(o);
    PositionSolution sol;
    EpochContext ctx;
    ctx.rover = &e;
    ctx.ephemerides = &store_;
    stage.process(ctx, &sol);
    ASSERT_EQ(sol.status, SolutionStatus::kOk);
    const Eigen::Vector3d d = sol.ecef_m - truth_m_;
    nees_sum += d.dot(sol.cov_ecef_m2.inverse() * d);
    const Eigen::Vector3d enu = geo::ecef_to_enu(sol.ecef_m, truth_m_);
    enu_nees_sum += enu.dot(sol.cov_enu_m2.inverse() * enu);
  }
  // 3 degrees of freedom: the mean NEES of an honest covariance is 3; the a-posteriori factor
  // only ever inflates, and the robust loss trims a few inliers, so allow [2, 4].
  const double mean_nees = nees_sum / kTrials;
  std::printf("mean NEES over %d trials: %.3f (ENU %.3f)\n", kTrials, mean_nees,
              enu_nees_sum / kTrials);
  EXPECT_GT(mean_nees, 2.0);
  EXPECT_LT(mean_nees, 4.0);
  EXPECT_NEAR(enu_nees_sum / kTrials, mean_nees, 1e-6 * mean_nees);
}

TEST_F(SppSimTest, RobustSolverResistsNlosBiases) {
  SppOptions robust;
  SppOptions plain = robust;
  plain.robust_loss = RobustLoss::kNone;
  plain.fde = false;
  Simulator sim(&store_, truth_m_, t_);
  std::vector<SimSat> sats = sim.visible(robust.weighting);
  ASSERT_GE(sats.size(), 14u);
  // NLOS-like delays on four mid-elevation satellites to the east: a street blocks the direct
  // signal and a building across it reflects them, all from one side, so plain WLS is pulled.
  std::vector<SatId> biased;
  const double biases_m[] = {30.0, 45.0, 60.0, 40.0};
  for (SimSat& s : sats) {
    if (biased.size() < 4 && s.az_rad > 0.0 && s.az_rad < std::numbers::pi &&
        s.el_rad > 20 * kDeg && s.el_rad < 60 * kDeg) {
      s.bias_m = biases_m[biased.size()];
      biased.push_back(s.sat);
    }
  }
  ASSERT_EQ(biased.size(), 4u);
  std::vector<SimSat> clean_sats = sats;
  for (SimSat& s : clean_sats) s.bias_m = 0.0;
  std::mt19937_64 rng(3);
  std::mt19937_64 clean_rng(3);  // same noise draws without the biases
  double plain_sum = 0.0, robust_sum = 0.0, clean_sum = 0.0;
  int flagged = 0;
  constexpr int kTrials = 20;
  for (int i = 0; i < kTrials; ++i) {
    const ObsEpoch e = sim.epoch(sats, -80.0, 0.0, Eigen::Vector3d::Zero(), &rng, 0.02);
    EpochContext ctx;
    ctx.rover = &e;
    ctx.ephemerides = &store_;
    PositionSolution ps, rs;
    WlsStage plain_stage(plain), robust_stage(robust);
    plain_stage.process(ctx, &ps);
    robust_stage.process(ctx, &rs);
    const ObsEpoch clean =
        sim.epoch(clean_sats, -80.0, 0.0, Eigen::Vector3d::Zero(), &clean_rng, 0.02);
    EpochContext clean_ctx = ctx;
    clean_ctx.rover = &clean;
    PositionSolution cs;
    WlsStage clean_stage(plain);
    clean_stage.process(clean_ctx, &cs);
    ASSERT_EQ(ps.status, SolutionStatus::kOk);
    ASSERT_EQ(rs.status, SolutionStatus::kOk);
    ASSERT_EQ(cs.status, SolutionStatus::kOk);
    plain_sum += (ps.ecef_m - truth_m_).norm();
    robust_sum += (rs.ecef_m - truth_m_).norm();
    clean_sum += (cs.ecef_m - truth_m_).norm();
    EXPECT_LT((rs.ecef_m - truth_m_).norm(), 10.0) << "trial " << i;
    for (const SatReport& r : rs.sats) {
      const bool is_biased = std::find(biased.begin(), biased.end(), r.sat) != biased.end();
      const bool rejected =
          r.reason == SatReason::kDownweighted || r.reason == SatReason::kExcludedFde;
      if (is_biased && rejected) ++flagged;
      if (!is_biased) {
        EXPECT_FALSE(r.reason == SatReason::kExcludedFde) << r.sat.to_string() << " trial " << i;
      }
    }
    // Inflated covariance: the robust fix's covariance must not claim better than its error.
    const Eigen::Vector3d d = rs.ecef_m - truth_m_;
    EXPECT_LT(d.dot(rs.cov_ecef_m2.inverse() * d), 16.3) << "trial " << i;  // chi2(3) 99.9 %
  }
  std::printf(
      "mean 3D error: plain WLS %.2f m, robust %.2f m, plain WLS without the biases %.2f m; "
      "biased sats flagged %d/%d\n",
      plain_sum / kTrials, robust_sum / kTrials, clean_sum / kTrials, flagged, 4 * kTrials);
  EXPECT_GT(plain_sum / kTrials, 8.0);
  // Within a few metres: the robust fix loses the biased satellites' geometry, nothing more.
  EXPECT_LT(robust_sum / kTrials, 5.0);
  EXPECT_LT(robust_sum / kTrials, clean_sum / kTrials + 2.0);
  EXPECT_GE(flagged, 4 * kTrials * 9 / 10);
}

TEST_F(SppSimTest, ReportsReasonsAndHonoursAiding) {
  SppOptions o;
  o.use_galileo = false;
  Simulator sim(&store_, truth_m_, t_);
  const std::vector<SimSat> sats = sim.visible(o.weighting);
  std::mt19937_64 rng(5);
  ObsEpoch e = sim.epoch(sats, 0.0, 0.0, Eigen::Vector3d::Zero(), &rng, 0.02);
  // A Galileo satellite (disabled), a GPS one without ephemeris (PRN 63 does not exist) and one
  // with a blank pseudorange.
  SatObs gal = e.sats[0];
  gal.sat = SatId{Constellation::kGalileo, 11};
  SatObs ghost = e.sats[0];
  ghost.sat = SatId{Constellation::kGps, 63};
  e.sats[1].signals[0].pseudorange_m = std::nan("");
  e.sats.push_back(gal);
  e.sats.push_back(ghost);
  std::vector<double> scale(kMaxSatIndex, 1.0);
  const SatId nlos = e.sats[2].sat;
  const SatId deweighted = e.sats[3].sat;
  scale[nlos.index()] = 0.0;
  scale[deweighted.index()] = 0.1;
  SppAiding aiding;
  aiding.weight_scale = scale;
  EpochContext ctx;
  ctx.rover = &e;
  ctx.ephemerides = &store_;
  ctx.aiding = &aiding;
  WlsStage stage(o);
  PositionSolution sol;
  stage.process(ctx, &sol);
  ASSERT_EQ(sol.status, SolutionStatus::kOk);
  ASSERT_EQ(sol.sats.size(), e.sats.size());
  EXPECT_EQ(sol.sats[1].reason, SatReason::kNoPseudorange);
  EXPECT_EQ(sol.sats[2].reason, SatReason::kNlosExcluded);
  EXPECT_FALSE(sol.sats[2].used);
  EXPECT_EQ(sol.sats[e.sats.size() - 2].reason, SatReason::kSystemDisabled);
  EXPECT_EQ(sol.sats[e.sats.size() - 1].reason, SatReason::kNoEphemeris);
  EXPECT_EQ(sol.n_used, static_cast<int>(sats.size()) - 2);
  // The aiding scale reaches the weight: compare with the same epoch without aiding.
  EpochContext plain_ctx = ctx;
  plain_ctx.aiding = nullptr;
  WlsStage plain_stage(o);
  PositionSolution plain;
  plain_stage.process(plain_ctx, &plain);
  ASSERT_EQ(plain.status, SolutionStatus::kOk);
  EXPECT_NEAR(sol.sats[3].weight / plain.sats[3].weight, 0.1, 0.02);
}

TEST_F(SppSimTest, TooFewSignalsGivesStatusNotFix) {
  SppOptions o;
  Simulator sim(&store_, truth_m_, t_);
  std::vector<SimSat> sats = sim.visible(o.weighting);
  // Four GPS + one BDS: five unknowns, five signals -> solvable, no redundancy.
  std::vector<SimSat> few;
  for (const SimSat& s : sats) {
    if (s.sat.sys == Constellation::kGps && few.size() < 4) few.push_back(s);
  }
  for (const SimSat& s : sats) {
    if (s.sat.sys == Constellation::kBeidou) {
      few.push_back(s);
      break;
    }
  }
  std::mt19937_64 rng(9);
  ObsEpoch e = sim.epoch(few, 0.0, 0.0, Eigen::Vector3d::Zero(), &rng, 0.02);
  EpochContext ctx;
  ctx.rover = &e;
  ctx.ephemerides = &store_;
  WlsStage stage(o);
  PositionSolution sol;
  stage.process(ctx, &sol);
  ASSERT_EQ(sol.status, SolutionStatus::kOk);
  EXPECT_LT((sol.ecef_m - truth_m_).norm(), 30.0);
  e.sats.pop_back();
  e.sats.pop_back();  // three GPS: fewer signals than unknowns
  WlsStage stage2(o);
  stage2.process(ctx, &sol);
  EXPECT_EQ(sol.status, SolutionStatus::kTooFewSignals);
  for (const SatReport& r : sol.sats) EXPECT_FALSE(r.used);
  ObsEpoch empty;
  empty.t = t_;
  ctx.rover = &empty;
  stage2.process(ctx, &sol);
  EXPECT_EQ(sol.status, SolutionStatus::kNoObservations);
}

}  // namespace
}  // namespace canyon
