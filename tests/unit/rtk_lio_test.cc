// RTK-LIO (core/fusion/rtk_lio.h): the landmark rows' block update against a map with a
// georeferencing error, and what the map may take back from an RTK epoch.
//
// The landmark test builds a filter state around a known true position, a prior error drawn from
// its own covariance, and landmark planes whose map is shifted by a known error; the truth is the
// position the rows were generated from, never a value the code produced before.
#include "core/fusion/rtk_lio.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/rtk/rtk_stage.h"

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

}  // namespace
}  // namespace canyon
