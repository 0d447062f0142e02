// RTK-LIO (core/fusion/rtk_lio.h): the landmark rows' block update against a map with a
// georeferencing error, and what the map may take back from an RTK epoch.
//
// The landmark test builds a filter state around a known true position, a prior error drawn from
// its own covariance, and landmark planes whose map is shifted by a known error; the truth is the
// position the rows were generated from, never a value the code produced before.
//
// The odometry tests run the RTK stage on an open-sky drive of the simulator (in process, code
// only: every carrier phase is flagged as slipped at every epoch, so that the position has no other
// memory than the motion model) with the simulator's true antenna displacement as the odometry,
// against the same drive with the constant-velocity model; the truth is the simulator's antenna.
#include "core/fusion/rtk_lio.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "tests/unit/test_data.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/sim.h"
#include "tools/sim/trajectory.h"

namespace canyon {
namespace {

constexpr int kStates = 8;  // position, velocity and two ambiguities, as the stage's layout
constexpr double kChi2_3dof_999 = 16.27;

struct Scene {
  Eigen::Vector3d truth_ecef;
  Eigen::Matrix3d enu_to_ecef;
};

Scene scene() {
  Scene s;
  s.truth_ecef =
      geo::llh_to_ecef(Eigen::Vector3d(22.30 * M_PI / 180.0, 114.17 * M_PI / 180.0, 5.0));
  const Eigen::Vector3d llh = geo::ecef_to_llh(s.truth_ecef);
  s.enu_to_ecef = geo::ecef_to_enu_rotation(llh.x(), llh.y()).transpose();
  return s;
}

// Eight facades around the receiver (horizontal normals every 45 deg), measured with 5 cm noise
// from a map shifted by map_error_enu; the rows state the map's uncertainty map_cov_enu once.
void make_rows(const Scene& s, const Eigen::Vector3d& map_error_enu,
               const Eigen::Matrix3d& map_cov_enu, std::mt19937* rng,
               std::vector<LandmarkRange>* rows, LandmarkInput* in) {
  std::normal_distribution<double> g(0.0, 1.0);
  rows->clear();
  for (int k = 0; k < 8; ++k) {
    const double az = k * M_PI / 4.0;
    const Eigen::Vector3d n_enu(std::sin(az), std::cos(az), 0.0);
    LandmarkRange r;
    r.u_ecef = s.enu_to_ecef * n_enu;
    r.var_m2 = 0.05 * 0.05;
    // A plane of the shifted map: n . x = d + n . error, so the row reads the truth + the error.
    r.value_m = r.u_ecef.dot(s.truth_ecef) + n_enu.dot(map_error_enu) + 0.05 * g(*rng);
    rows->push_back(r);
  }
  in->ranges = *rows;
  in->map_cov_ecef_m2 = s.enu_to_ecef * map_cov_enu * s.enu_to_ecef.transpose();
}

// A prior (x, P) of the filter: position error drawn from its covariance (0.5 m per axis, ENU),
// correlated with two ambiguity states.
void make_prior(const Scene& s, std::mt19937* rng, Eigen::VectorXd* x, Eigen::MatrixXd* p) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(kStates, kStates);
  for (int i = 0; i < kStates; ++i) a(i, i) = 1.0;
  a(6, 0) = 0.4;  // ambiguities that move with the position
  a(7, 1) = -0.3;
  Eigen::MatrixXd cov = 0.25 * a * a.transpose();
  cov.topLeftCorner<3, 3>() = s.enu_to_ecef * cov.topLeftCorner<3, 3>() * s.enu_to_ecef.transpose();
  *p = Eigen::MatrixXd::Zero(rtk::RtkStage::kMaxStates, rtk::RtkStage::kMaxStates);
  p->topLeftCorner(kStates, kStates) = cov;
  *x = Eigen::VectorXd::Zero(rtk::RtkStage::kMaxStates);
  const Eigen::LLT<Eigen::MatrixXd> llt(cov);
  Eigen::VectorXd e(kStates);
  for (int i = 0; i < kStates; ++i) e(i) = g(*rng);
  x->head(kStates) = llt.matrixL() * e;
  x->head<3>() += s.truth_ecef;
}

double nees(const Eigen::VectorXd& x, const Eigen::MatrixXd& p, const Eigen::Vector3d& truth) {
  const Eigen::Vector3d e = x.head<3>() - truth;
  return e.dot(p.topLeftCorner<3, 3>().ldlt().solve(e));
}

TEST(RtkLioLandmarks, MetreMapErrorStaysWithinTheStatedCovariance) {
  const Scene s = scene();
  std::mt19937 rng(23);
  std::vector<LandmarkRange> rows;
  LandmarkInput in;
  rtk::LandmarkWork work;
  // The map is 1 m off (east) and says so (1 m sigma per horizontal axis).
  const Eigen::Vector3d error(1.0, 0.0, 0.0);
  const Eigen::Matrix3d map_cov = Eigen::Vector3d(1.0, 1.0, 0.01).asDiagonal();
  // Over many priors: the solution after the rows is within its stated covariance (99.9 %
  // chi-square bound each time, and on average near its 3 degrees of freedom); the same rows
  // with the map's variance added to each row alone (the map error counted 8 times) are not.
  double sum_nees = 0.0, sum_naive = 0.0, var_h = 0.0, var_h_naive = 0.0;
  int over = 0, over_naive = 0;
  constexpr int kTrials = 400;
  for (int trial = 0; trial < kTrials; ++trial) {
    Eigen::VectorXd x;
    Eigen::MatrixXd p;
    make_prior(s, &rng, &x, &p);
    make_rows(s, error, map_cov, &rng, &rows, &in);
    Eigen::VectorXd xn = x;
    Eigen::MatrixXd pn = p;
    ASSERT_EQ(rtk::landmark_update(in, 1e9, kStates, &x, &p, &work), 8);
    const double q = nees(x, p, s.truth_ecef);
    const Eigen::Matrix3d pe = s.enu_to_ecef.transpose() * p.topLeftCorner<3, 3>() * s.enu_to_ecef;
    var_h += pe(0, 0) + pe(1, 1);
    sum_nees += q;
    over += q > kChi2_3dof_999;
    // Naive: every row independent, each with the map's variance along its normal.
    std::vector<LandmarkRange> naive = rows;
    for (LandmarkRange& r : naive) r.var_m2 += r.u_ecef.dot(in.map_cov_ecef_m2 * r.u_ecef);
    LandmarkInput nin;
    nin.ranges = naive;
    ASSERT_EQ(rtk::landmark_update(nin, 1e9, kStates, &xn, &pn, &work), 8);
    const double qn = nees(xn, pn, s.truth_ecef);
    const Eigen::Matrix3d pne =
        s.enu_to_ecef.transpose() * pn.topLeftCorner<3, 3>() * s.enu_to_ecef;
    var_h_naive += pne(0, 0) + pne(1, 1);
    sum_naive += qn;
    over_naive += qn > kChi2_3dof_999;
    // The ambiguities' covariance stays symmetric positive definite.
    const Eigen::LLT<Eigen::MatrixXd> llt(p.topLeftCorner(kStates, kStates));
    ASSERT_EQ(llt.info(), Eigen::Success);
  }
  const double mean = sum_nees / kTrials, mean_naive = sum_naive / kTrials;
  std::printf(
      "1 m map error: mean NEES %.2f (%d of %d over the 99.9 %% bound), horizontal "
      "sigma %.3f m; rows as if independent: %.2f (%d over), sigma %.3f m\n",
      mean, over, kTrials, std::sqrt(var_h / kTrials), mean_naive, over_naive,
      std::sqrt(var_h_naive / kTrials));
  // The shift is 1 sigma of the stated map covariance, so the posterior error is inside it.
  EXPECT_LE(over, kTrials / 100);
  EXPECT_LT(mean, 3.0 * 1.5);
  // Counting the map once: the stated horizontal variance stays well above the naive one,
  // which claims information the map does not have (and is further from its truth).
  EXPECT_GT(var_h, 1.5 * var_h_naive);
  EXPECT_GT(mean_naive, mean);
}

TEST(RtkLioLandmarks, ConsistentWhenTheMapErrorIsDrawnFromItsCovariance) {
  const Scene s = scene();
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<LandmarkRange> rows;
  LandmarkInput in;
  rtk::LandmarkWork work;
  const Eigen::Matrix3d map_cov = Eigen::Vector3d(0.3 * 0.3, 0.6 * 0.6, 0.01).asDiagonal();
  double sum = 0.0;
  constexpr int kTrials = 400;
  for (int trial = 0; trial < kTrials; ++trial) {
    Eigen::VectorXd x;
    Eigen::MatrixXd p;
    make_prior(s, &rng, &x, &p);
    const Eigen::Vector3d error(0.3 * g(rng), 0.6 * g(rng), 0.1 * g(rng));
    make_rows(s, error, map_cov, &rng, &rows, &in);
    const Eigen::Matrix3d p0 = p.topLeftCorner<3, 3>();
    rtk::landmark_update(in, 1e9, kStates, &x, &p, &work);
    // The rows help (horizontal variance down), and the result is consistent: NEES ~ 3.
    const double trace_after = p.topLeftCorner<3, 3>().trace();
    EXPECT_LT(trace_after, p0.trace());
    sum += nees(x, p, s.truth_ecef);
  }
  const double mean = sum / kTrials;
  std::printf("map error from its covariance: mean NEES %.2f (3 expected)\n", mean);
  EXPECT_GT(mean, 2.4);
  EXPECT_LT(mean, 3.6);
}

TEST(RtkLioLandmarks, GateDropsAPlaneOfTheWrongFacade) {
  const Scene s = scene();
  std::mt19937 rng(9);
  std::vector<LandmarkRange> rows;
  LandmarkInput in;
  rtk::LandmarkWork work;
  Eigen::VectorXd x;
  Eigen::MatrixXd p;
  make_prior(s, &rng, &x, &p);
  make_rows(s, Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity() * 0.01, &rng, &rows, &in);
  rows[3].value_m += 12.0;  // measured on the building behind
  in.ranges = rows;
  EXPECT_EQ(rtk::landmark_update(in, 4.0, kStates, &x, &p, &work), 7);
  // The facades fix the horizontal position to the map's 0.1 m (the height stays the prior's).
  const Eigen::Vector3d e_enu = s.enu_to_ecef.transpose() * (x.head<3>() - s.truth_ecef);
  EXPECT_LT(e_enu.head<2>().norm(), 0.4);
}

// What the map may take back from one epoch: a validated fix; never an epoch whose fix the
// wrong-fix protection rejected, whatever the float mode.
TEST(RtkLioFeedback, RejectedFixIsNeverFedBack) {
  const Scene s = scene();
  PositionSolution sol;
  sol.status = SolutionStatus::kOk;
  sol.quality = NavQuality::kRtkFixed;
  sol.ecef_m = s.truth_ecef + Eigen::Vector3d(0.01, 0.0, 0.0);
  sol.cov_ecef_m2 = Eigen::Matrix3d::Identity() * 1e-4;
  rtk::RtkInfo info;
  info.quality = rtk::RtkQuality::kFixed;
  const Eigen::Vector3d gnss_float = s.truth_ecef + Eigen::Vector3d(2.0, 1.0, 0.0);
  const Eigen::Matrix3d float_cov = Eigen::Matrix3d::Identity() * 0.04;
  PositionSolution snapshot = sol;
  snapshot.quality = NavQuality::kSingle;
  snapshot.ecef_m = s.truth_ecef + Eigen::Vector3d(3.0, 0.0, 0.0);
  snapshot.cov_ecef_m2 = Eigen::Matrix3d::Identity() * 9.0;
  using fusion::FloatFeedback;
  const FloatFeedback modes[] = {FloatFeedback::kNone, FloatFeedback::kFloat,
                                 FloatFeedback::kFloatSnapshotCov, FloatFeedback::kSnapshot};
  for (FloatFeedback mode : modes) {
    // The validated fix goes as it is.
    const auto ok = fusion::rtk_feedback(sol, info, gnss_float, float_cov, &snapshot, mode);
    EXPECT_EQ(ok.kind, fusion::RtkFeedback::kFixed);
    EXPECT_EQ(ok.ecef_m, sol.ecef_m);
    EXPECT_EQ(ok.cov_ecef_m2, sol.cov_ecef_m2);
    // A wrong fix, forced: 1.9 m off (a wrong integer set), rejected by the residual test, so
    // the stage reports the float; nothing goes to the map that epoch.
    PositionSolution wrong = sol;
    wrong.ecef_m = s.truth_ecef + Eigen::Vector3d(1.9, 0.0, 0.0);
    wrong.quality = NavQuality::kRtkFloat;
    rtk::RtkInfo rejected = info;
    rejected.quality = rtk::RtkQuality::kFloat;
    rejected.fix_rejected = true;
    EXPECT_EQ(fusion::rtk_feedback(wrong, rejected, gnss_float, float_cov, &snapshot, mode).kind,
              fusion::RtkFeedback::kNone);
    // A fixed quality with the stage's own info saying float (a solution that did not come
    // from a validated fix this epoch) is not taken as a fix either.
    PositionSolution claimed = wrong;
    claimed.quality = NavQuality::kRtkFixed;
    rtk::RtkInfo float_info = info;
    float_info.quality = rtk::RtkQuality::kFloat;
    const auto d =
        fusion::rtk_feedback(claimed, float_info, gnss_float, float_cov, &snapshot, mode);
    EXPECT_NE(d.kind, fusion::RtkFeedback::kFixed);
    if (d.kind == fusion::RtkFeedback::kFloat) {
      EXPECT_NE(d.ecef_m, claimed.ecef_m);
    }
  }
  // The float modes: the GNSS-only float with the code variance factor, or the snapshot's
  // (larger) covariance, or the snapshot itself.
  rtk::RtkInfo fl;
  fl.quality = rtk::RtkQuality::kFloat;
  fl.code_variance_factor = 4.0;
  PositionSolution fsol = sol;
  fsol.quality = NavQuality::kRtkFloat;
  auto f = fusion::rtk_feedback(fsol, fl, gnss_float, float_cov, &snapshot, FloatFeedback::kFloat);
  EXPECT_EQ(f.ecef_m, gnss_float);
  EXPECT_NEAR(f.cov_ecef_m2(0, 0), 0.16, 1e-12);
  f = fusion::rtk_feedback(fsol, fl, gnss_float, float_cov, &snapshot,
                           FloatFeedback::kFloatSnapshotCov);
  EXPECT_EQ(f.ecef_m, gnss_float);
  EXPECT_NEAR(f.cov_ecef_m2(0, 0), 9.0, 1e-12);
  f = fusion::rtk_feedback(fsol, fl, gnss_float, float_cov, &snapshot, FloatFeedback::kSnapshot);
  EXPECT_EQ(f.ecef_m, snapshot.ecef_m);
  EXPECT_EQ(fusion::rtk_feedback(fsol, fl, gnss_float, float_cov, nullptr,
                                 FloatFeedback::kFloatSnapshotCov)
                .kind,
            fusion::RtkFeedback::kNone);
}

// An open-sky drive (no NLOS, no multipath): 90 s at 1 Hz, straight, a turn, a stop.
constexpr const char* kOpenSkyYaml = R"(
name: opensky-odometry
origin: {lat_deg: 35.13470, lon_deg: 136.97758, h_m: 103.0}
start_gpst: "2024-06-24T08:10:00"
duration_s: 90
systems: [gps, beidou]
seed: 7
trajectory:
  waypoints:
    - {xy_m: [0, 0], speed_m_s: 6}
    - {xy_m: [250, 0], speed_m_s: 6}
    - {xy_m: [250, 200], speed_m_s: 4, stop_s: 10}
receiver: {cn0_noise_db: 0}
base: {lat_deg: 35.13560, lon_deg: 136.97758, h_m: 104.9}
)";

struct OpenSky {
  EphemerisStore eph;
  sim::GnssSimOutput gnss;
  std::vector<Eigen::Vector3d> truth_ecef;
};

void make_open_sky(OpenSky* d, bool phases = false) {
  std::string yaml = kOpenSkyYaml;
  yaml.insert(yaml.find("systems:"),
              "nav: [\"" + testing::test_data("nagoya_static/base.nav") + "\"]\n");
  auto sc = sim::parse_scenario(yaml, sim::ScenarioPaths{});
  ASSERT_TRUE(sc.ok()) << sc.error().message;
  auto eph = sim::load_nav(*sc);
  ASSERT_TRUE(eph.ok()) << eph.error().message;
  d->eph = *eph;
  auto traj = sim::WaypointTrajectory::build(sc->trajectory, sc->duration_s);
  ASSERT_TRUE(traj.ok());
  const sim::Scene scene(*sc);
  auto gnss = sim::simulate_gnss(*sc, d->eph, scene, *traj);
  ASSERT_TRUE(gnss.ok()) << gnss.error().message;
  d->gnss = *gnss;
  ASSERT_EQ(d->gnss.n_nlos + d->gnss.n_multipath, 0);
  ASSERT_EQ(d->gnss.base.size(), d->gnss.rover.size());
  ASSERT_EQ(d->gnss.truth_llh.size(), d->gnss.rover.size());
  // Code only: a slip flagged on every signal at every epoch restarts every ambiguity (and keeps
  // it out of AR), so the phases carry nothing from one epoch to the next and the float's
  // position remembers earlier epochs only through the motion model.
  for (auto* epochs : {&d->gnss.rover, &d->gnss.base}) {
    if (phases) break;
    for (ObsEpoch& e : *epochs) {
      for (SatObs& o : e.sats) {
        for (int k = 0; k < o.n_signals; ++k) o.signals[static_cast<std::size_t>(k)].lli |= 1;
      }
    }
  }
  for (const Eigen::Vector3d& llh : d->gnss.truth_llh)
    d->truth_ecef.push_back(geo::llh_to_ecef(llh));
}

struct OdometryRun {
  std::vector<double> error_m;  // 3-D, per epoch
  std::vector<double> nees;     // e^T P^-1 e of the position, per epoch
  std::vector<double> sigma_m;  // sqrt(trace P_pos), per epoch
  int odometry_epochs = 0;
};

// The RTK stage over the drive; with odometry, each epoch carries the true antenna displacement
// since the previous one (cov odometry_sigma_m^2 I).
OdometryRun run_open_sky(const OpenSky& d, bool odometry, double odometry_sigma_m) {
  rtk::RtkOptions o;
  o.min_fix_ambiguities = rtk::kMaxAmbiguities;  // no AR: the float alone
  rtk::RtkStage stage(o);
  BaseStation station;
  station.ecef_m = d.gnss.base_ecef_m;
  stage.set_initial_position(d.gnss.rover_approx_ecef_m);
  OdometryRun run;
  PositionSolution sol;
  OdometryInput odo;
  for (std::size_t k = 0; k < d.gnss.rover.size(); ++k) {
    EpochContext ctx;
    ctx.rover = &d.gnss.rover[k];
    ctx.base = &d.gnss.base[k];
    ctx.base_station = &station;
    ctx.ephemerides = &d.eph;
    if (odometry && k > 0) {
      odo.t_from = d.gnss.rover[k - 1].t;
      odo.t_to = d.gnss.rover[k].t;
      odo.displacement_ecef_m = d.truth_ecef[k] - d.truth_ecef[k - 1];
      odo.cov_ecef_m2 = Eigen::Matrix3d::Identity() * odometry_sigma_m * odometry_sigma_m;
      ctx.odometry = &odo;
    }
    stage.process(ctx, &sol);
    run.odometry_epochs += stage.info().odometry ? 1 : 0;
    if (sol.status != SolutionStatus::kOk) {
      run.error_m.push_back(std::numeric_limits<double>::quiet_NaN());
      run.nees.push_back(std::numeric_limits<double>::quiet_NaN());
      run.sigma_m.push_back(std::numeric_limits<double>::quiet_NaN());
      continue;
    }
    const Eigen::Vector3d e = sol.ecef_m - d.truth_ecef[k];
    run.error_m.push_back(e.norm());
    run.nees.push_back(e.dot(sol.cov_ecef_m2.ldlt().solve(e)));
    run.sigma_m.push_back(std::sqrt(sol.cov_ecef_m2.trace()));
  }
  return run;
}

double rms_tail(const std::vector<double>& v, std::size_t n) {
  double s = 0.0;
  std::size_t m = 0;
  for (std::size_t i = v.size() - n; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) continue;
    s += v[i] * v[i];
    ++m;
  }
  return m == 0 ? std::numeric_limits<double>::quiet_NaN() : std::sqrt(s / m);
}

double mean_tail(const std::vector<double>& v, std::size_t n) {
  double s = 0.0;
  std::size_t m = 0;
  for (std::size_t i = v.size() - n; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) continue;
    s += v[i];
    ++m;
  }
  return m == 0 ? std::numeric_limits<double>::quiet_NaN() : s / m;
}

TEST(RtkLioOdometry, ExactOdometryAccumulatesTheCodeLikeAStaticReceiver) {
  OpenSky d;
  ASSERT_NO_FATAL_FAILURE(make_open_sky(&d));
  const std::size_t n = d.gnss.rover.size();
  ASSERT_GE(n, 80u);
  const OdometryRun cv = run_open_sky(d, false, 0.0);
  const OdometryRun odo = run_open_sky(d, true, 0.01);
  EXPECT_EQ(cv.odometry_epochs, 0);
  EXPECT_EQ(odo.odometry_epochs, static_cast<int>(n) - 1);
  // One epoch's code alone: the constant-velocity filter's error settles at about that level,
  // the first epoch's (the filter's start) is it.
  const double first_sigma = odo.sigma_m[0];
  const double cv_rms = rms_tail(cv.error_m, 20);
  const double odo_rms = rms_tail(odo.error_m, 20);
  std::printf(
      "code-only float, 3-D RMS of the last 20 of %zu epochs: constant velocity %.3f m, "
      "odometry %.3f m; sigma at epoch 0 %.3f m, at the end cv %.3f / odometry %.3f m; "
      "mean NEES (last 20) cv %.2f, odometry %.2f\n",
      n, cv_rms, odo_rms, first_sigma, cv.sigma_m.back(), odo.sigma_m.back(),
      mean_tail(cv.nees, 20), mean_tail(odo.nees, 20));
  // The static case: N epochs of independent code shrink the sigma like 1 / sqrt(N) (N = 90
  // here: ~0.1 x; 0.25 leaves room for the geometry changing over the drive).
  EXPECT_LT(odo.sigma_m.back(), 0.25 * first_sigma);
  // The constant-velocity model forgets: its sigma stays within a factor of 2 of one epoch's.
  EXPECT_GT(cv.sigma_m.back(), 0.5 * first_sigma);
  EXPECT_LT(odo_rms, 0.5 * cv_rms);
  // Consistent, not overconfident: the mean of 20 NEES (3 dof) of a consistent filter is 3
  // with a standard error of ~0.55 (independent epochs; these correlate, so 2x more room).
  EXPECT_LT(mean_tail(odo.nees, 20), 3.0 + 4.0 * 0.55);
}

TEST(RtkLioOdometry, StageIgnoresOdometryOfAnotherInterval) {
  OpenSky d;
  ASSERT_NO_FATAL_FAILURE(make_open_sky(&d));
  rtk::RtkStage stage;
  BaseStation station;
  station.ecef_m = d.gnss.base_ecef_m;
  PositionSolution sol;
  OdometryInput odo;
  for (std::size_t k = 0; k < 3; ++k) {
    EpochContext ctx;
    ctx.rover = &d.gnss.rover[k];
    ctx.base = &d.gnss.base[k];
    ctx.base_station = &station;
    ctx.ephemerides = &d.eph;
    // From two epochs back: not the filter's interval.
    odo.t_from = d.gnss.rover[k].t;
    odo.t_from.ns -= 2'000'000'000;
    odo.t_to = d.gnss.rover[k].t;
    ctx.odometry = &odo;
    stage.process(ctx, &sol);
    EXPECT_FALSE(stage.info().odometry) << k;
  }
}

// A link whose LIO is corrected by the feedback between epochs: world_T_imu jumps, the odometry
// (odometry_T_imu) moves by the vehicle's motion only.
class FakeLink final : public fusion::RtkLioLink {
 public:
  bool latest(fusion::LioSnapshot* out) const override {
    *out = snap;
    return true;
  }
  void add_fix(const fusion::LioGnssFix& fix) override { fixes.push_back(fix); }
  bool landmarks(fusion::LandmarkScan* out) override {
    out->n = 0;
    return false;
  }
  fusion::LioSnapshot snap;
  std::vector<fusion::LioGnssFix> fixes;
};

TEST(RtkLioOdometry, LoopTakesTheLiosRelativeMotionNotItsCorrectedPoses) {
  OpenSky d;
  ASSERT_NO_FATAL_FAILURE(make_open_sky(&d, true));
  FakeLink link;
  fusion::RtkLioOptions o;
  o.use_landmarks = false;
  o.use_odometry = true;  // off by default (rtk_lio.h says why)
  o.float_feedback = fusion::FloatFeedback::kFloat;
  o.lever_arm_m = Eigen::Vector3d(0.0, 0.0, 1.0);
  o.odometry_floor_sigma_m = 0.02;
  o.odometry_sigma_fraction = 0.001;
  o.odometry_vertical_sigma_fraction = 0.004;
  o.odometry_velocity_sigma_m_s = 0.1;
  fusion::RtkLioLoop loop(o, &link);
  rtk::RtkStage stage;
  BaseStation station;
  station.ecef_m = d.gnss.base_ecef_m;
  PositionSolution sol;
  EpochContext ctx;
  ctx.rover = &d.gnss.rover[0];
  ctx.base = &d.gnss.base[0];
  ctx.base_station = &station;
  ctx.ephemerides = &d.eph;
  const GnssTime t0 = d.gnss.rover[0].t;
  link.snap.placed = true;
  link.snap.t_ns = t0.ns - 100'000'000;
  // Before the first feedback the loop has no world frame: no odometry.
  EXPECT_EQ(loop.odometry_for(t0), nullptr);
  stage.process(ctx, &sol);
  ASSERT_EQ(sol.status, SolutionStatus::kOk);
  ASSERT_TRUE(stage.info().quality == rtk::RtkQuality::kFloat ||
              stage.info().quality == rtk::RtkQuality::kFixed);
  loop.after_epoch(t0, stage, stage.snapshot_fix(), &sol);
  ASSERT_EQ(link.fixes.size(), 1u);  // fed back: the loop's world frame is ENU at sol
  const Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
  const Eigen::Matrix3d enu_to_ecef = geo::ecef_to_enu_rotation(llh.x(), llh.y()).transpose();

  // Epoch 1: the LIO's keyframe 80 ms before it; its first odometry position.
  const GnssTime t1 = GnssTime::from_ns(t0.ns + 1'000'000'000);
  link.snap.t_ns = t1.ns - 80'000'000;
  link.snap.velocity_m_s = Eigen::Vector3d(5.0, 1.0, 0.0);
  link.snap.odometry_T_imu.translation() = Eigen::Vector3d(10.0, 2.0, 0.5);
  link.snap.world_T_imu.translation() = Eigen::Vector3d(10.0, 2.0, 0.5);
  EXPECT_EQ(loop.odometry_for(t1), nullptr);  // no previous epoch yet
  // Epoch 2: the feedback moved the LIO's world pose by (3, -2, 0) on top of the motion; the
  // odometry moved by the motion only. Keyframe 30 ms before the epoch.
  const GnssTime t2 = GnssTime::from_ns(t1.ns + 1'000'000'000);
  link.snap.t_ns = t2.ns - 30'000'000;
  link.snap.velocity_m_s = Eigen::Vector3d(4.0, 2.0, 0.0);
  link.snap.odometry_T_imu.translation() = Eigen::Vector3d(14.8, 3.9, 0.5);
  link.snap.world_T_imu.translation() = Eigen::Vector3d(17.8, 1.9, 0.5);
  const OdometryInput* odo = loop.odometry_for(t2);
  ASSERT_NE(odo, nullptr);
  EXPECT_EQ(odo->t_from.ns, t1.ns);
  EXPECT_EQ(odo->t_to.ns, t2.ns);
  // The antenna at each epoch: keyframe + lever arm (identity attitude) + velocity x age.
  const Eigen::Vector3d a1 =
      Eigen::Vector3d(10.0, 2.0, 1.5) + 0.08 * Eigen::Vector3d(5.0, 1.0, 0.0);
  const Eigen::Vector3d a2 =
      Eigen::Vector3d(14.8, 3.9, 1.5) + 0.03 * Eigen::Vector3d(4.0, 2.0, 0.0);
  EXPECT_LT((odo->displacement_ecef_m - enu_to_ecef * (a2 - a1)).norm(), 1e-6);
  const double h = 0.001 * (a2 - a1).norm(), v = 0.004 * (a2 - a1).norm();
  const double common = 0.02 * 0.02 + 0.008 * 0.008 + 0.003 * 0.003;
  const Eigen::Matrix3d cov_enu =
      Eigen::Vector3d(h * h + common, h * h + common, v * v + common).asDiagonal();
  EXPECT_LT((odo->cov_ecef_m2 - enu_to_ecef * cov_enu * enu_to_ecef.transpose()).norm(), 1e-9);
  // A LIO restart between two epochs: its frame changed, no displacement.
  const GnssTime t3 = GnssTime::from_ns(t2.ns + 1'000'000'000);
  link.snap.t_ns = t3.ns;
  link.snap.starts = 2;
  EXPECT_EQ(loop.odometry_for(t3), nullptr);
  // A keyframe too old for the epoch: none, and none for the next epoch either.
  const GnssTime t4 = GnssTime::from_ns(t3.ns + 1'000'000'000);
  EXPECT_EQ(loop.odometry_for(t4), nullptr);
  link.snap.t_ns = t4.ns + 1'000'000'000;
  const GnssTime t5 = GnssTime::from_ns(t4.ns + 1'000'000'000);
  EXPECT_EQ(loop.odometry_for(t5), nullptr);
  EXPECT_EQ(loop.stats().epochs_with_odometry, 1u);
}

}  // namespace
}  // namespace canyon
