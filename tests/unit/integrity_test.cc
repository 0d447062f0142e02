// Protection levels: solution separation against a dense brute-force reference, the ARAIM
// equation at the returned VPL, and single-satellite faults injected into synthetic epochs.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/solution.h"
#include "core/integrity/protection_level.h"
#include "tests/unit/text_util.h"

namespace canyon {
namespace {

struct Sat {
  Constellation sys;
  double el_deg, az_deg, sigma_m;
  LosClass cls = LosClass::kUnknown;
  double delay_m = NAN;
};

int clock_of(Constellation c) { return c == Constellation::kGps ? 0 : 1; }

// Dense LS of the satellites in `keep` (ENU position + one clock per present constellation).
struct DenseFit {
  Eigen::MatrixXd s;  // 3 x n position rows of the estimator (0 for dropped satellites)
};
DenseFit dense_fit(const std::vector<Sat>& sats, const std::vector<bool>& keep,
                   const std::vector<double>& w) {
  const int n = static_cast<int>(sats.size());
  bool clk[2] = {false, false};
  for (int i = 0; i < n; ++i) {
    if (keep[i]) clk[clock_of(sats[i].sys)] = true;
  }
  int col[2] = {-1, -1};
  int m = 3;
  for (int c = 0; c < 2; ++c) {
    if (clk[c]) col[c] = m++;
  }
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(n, m);
  Eigen::VectorXd wd = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) {
    const double el = sats[i].el_deg * M_PI / 180.0, az = sats[i].az_deg * M_PI / 180.0;
    g(i, 0) = -std::cos(el) * std::sin(az);
    g(i, 1) = -std::cos(el) * std::cos(az);
    g(i, 2) = -std::sin(el);
    if (keep[i]) {
      g(i, col[clock_of(sats[i].sys)]) = 1.0;
      wd[i] = w[i];
    }
  }
  const Eigen::MatrixXd nmat = g.transpose() * wd.asDiagonal() * g;
  const Eigen::MatrixXd sfull = nmat.inverse() * g.transpose() * wd.asDiagonal();
  return {sfull.topRows(3)};
}

std::vector<Sat> geometry() {
  return {
      {Constellation::kGps, 75, 10, 1.0, LosClass::kLos},
      {Constellation::kGps, 50, 80, 1.5, LosClass::kLos},
      {Constellation::kGps, 35, 160, 2.0, LosClass::kUnknown},
      {Constellation::kGps, 20, 230, 3.0, LosClass::kUnknown},
      {Constellation::kGps, 15, 300, 4.0, LosClass::kNlos},
      {Constellation::kGps, 40, 340, 1.8, LosClass::kCnlos, 12.0},
      {Constellation::kGalileo, 65, 120, 1.1, LosClass::kLos},
      {Constellation::kGalileo, 30, 200, 2.2, LosClass::kUnknown},
      {Constellation::kGalileo, 25, 20, 2.5, LosClass::kCnlos, 30.0},
      {Constellation::kGalileo, 55, 270, 1.3, LosClass::kLos},
      {Constellation::kGalileo, 12, 95, 5.0, LosClass::kUnknown},
  };
}

// A synthetic epoch: solution at the LS fix of y (truth at the origin), residuals, reports.
PositionSolution make_solution(const std::vector<Sat>& sats, const std::vector<double>& y,
                               const IntegrityOptions& o, Eigen::Vector3d* error_m) {
  const int n = static_cast<int>(sats.size());
  std::vector<double> w(n), var(n);
  for (int i = 0; i < n; ++i) {
    w[i] = 1.0 / (sats[i].sigma_m * sats[i].sigma_m);
    var[i] = 1.0 / w[i];
    if (sats[i].cls == LosClass::kCnlos) {
      const double sc = std::max(o.cnlos_sigma_m, o.cnlos_sigma_fraction * sats[i].delay_m);
      var[i] += sc * sc;
    }
  }
  // Full fit with a clock per present constellation, for the residuals.
  bool clk[2] = {false, false};
  for (int i = 0; i < n; ++i) clk[clock_of(sats[i].sys)] = true;
  int col[2] = {-1, -1};
  int m = 3;
  for (int c = 0; c < 2; ++c) {
    if (clk[c]) col[c] = m++;
  }
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(n, m);
  for (int i = 0; i < n; ++i) {
    const double el = sats[i].el_deg * M_PI / 180.0, az = sats[i].az_deg * M_PI / 180.0;
    g(i, 0) = -std::cos(el) * std::sin(az);
    g(i, 1) = -std::cos(el) * std::cos(az);
    g(i, 2) = -std::sin(el);
    g(i, col[clock_of(sats[i].sys)]) = 1.0;
  }
  const Eigen::VectorXd wd = Eigen::Map<const Eigen::VectorXd>(w.data(), n);
  const Eigen::VectorXd yv = Eigen::Map<const Eigen::VectorXd>(y.data(), n);
  const Eigen::MatrixXd sfull =
      (g.transpose() * wd.asDiagonal() * g).inverse() * g.transpose() * wd.asDiagonal();
  const Eigen::VectorXd x = sfull * yv;
  const Eigen::VectorXd r = yv - g * x;
  *error_m = x.head<3>();
  PositionSolution sol;
  sol.status = SolutionStatus::kOk;
  sol.quality = NavQuality::kSingle;
  const Eigen::MatrixXd s3 = sfull.topRows(3);
  Eigen::VectorXd vv = Eigen::Map<const Eigen::VectorXd>(var.data(), n);
  sol.cov_enu_m2 = s3 * vv.asDiagonal() * s3.transpose();
  for (int i = 0; i < n; ++i) {
    SatReport rep;
    rep.sat = SatId{sats[i].sys, static_cast<std::uint8_t>(i + 1)};
    rep.el_rad = sats[i].el_deg * M_PI / 180.0;
    rep.az_rad = sats[i].az_deg * M_PI / 180.0;
    rep.cn0_dbhz = 45.0;
    rep.weight = w[i];
    rep.residual_m = r[i];
    rep.used = true;
    rep.los_class = sats[i].cls;
    rep.nlos_delay_m = sats[i].delay_m;
    sol.sats.push_back(rep);
  }
  return sol;
}

TEST(Integrity, NormalTailInverseRoundTrips) {
  for (double p : {0.4, 0.1, 0.02, 1e-3, 1e-5, 1e-7, 1e-9, 1e-12}) {
    const double x = normal_tail_inverse(p);
    EXPECT_NEAR(normal_tail(x) / p, 1.0, 1e-9) << p;
  }
  EXPECT_NEAR(normal_tail_inverse(0.5), 0.0, 1e-12);
  EXPECT_NEAR(normal_tail_inverse(0.975), -1.959963985, 1e-8);
}

TEST(Integrity, OptionsValidatedWithKeyAndRange) {
  IntegrityOptions o;
  std::string error;
  EXPECT_TRUE(o.is_valid(&error)) << error;
  o.integrity_risk = 0.5;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "integrity_risk: 0.5 outside [1e-12, 0.1] 1");
  o = IntegrityOptions{};
  o.max_pair_satellites = 3.5;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_EQ(error, "max_pair_satellites: 3.5 is not a whole number");
}

TEST(Integrity, SolutionSeparationMatchesBruteForce) {
  const std::vector<Sat> sats = geometry();
  const int n = static_cast<int>(sats.size());
  IntegrityOptions o;
  IntegrityMonitor mon(o);
  std::mt19937 rng(7);
  std::normal_distribution<double> z;
  std::vector<double> y(n);
  for (int i = 0; i < n; ++i) y[i] = sats[i].sigma_m * z(rng);
  Eigen::Vector3d err;
  PositionSolution sol = make_solution(sats, y, o, &err);
  IntegrityInfo sol_int;
  mon.compute(sol, true, &sol_int);
  ASSERT_EQ(sol_int.method, IntegrityMethod::kSolutionSeparation);
  ASSERT_GT(sol_int.hpl_m, 0.0) << sol_int.text.view() << " p_nm " << sol_int.p_unmonitored;

  std::vector<double> w(n), var(n);
  for (int i = 0; i < n; ++i) {
    w[i] = sol.sats[i].weight;
    var[i] = 1.0 / w[i];
    if (sats[i].cls == LosClass::kCnlos) {
      const double sc = std::max(o.cnlos_sigma_m, o.cnlos_sigma_fraction * sats[i].delay_m);
      var[i] += sc * sc;
    }
  }
  const Eigen::VectorXd vv = Eigen::Map<const Eigen::VectorXd>(var.data(), n);
  const Eigen::VectorXd yv = Eigen::Map<const Eigen::VectorXd>(y.data(), n);
  const DenseFit all = dense_fit(sats, std::vector<bool>(n, true), w);
  const Eigen::Vector3d x0 = all.s * yv;
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(mon.sigma0_m()[a], std::sqrt((all.s * vv.asDiagonal() * all.s.transpose())(a, a)),
                1e-9);
  }
  int singles = 0, pairs = 0, constellations = 0;
  for (const auto& h : mon.hypotheses()) {
    std::vector<bool> keep(n, true);
    if (h.constellation >= 0) {
      ++constellations;
      for (int i = 0; i < n; ++i) {
        if (clock_of(sats[i].sys) == (h.constellation == 0 ? 0 : 1)) keep[i] = false;
      }
    } else {
      keep[mon.used_reports()[h.sats[0]]] = false;
      if (h.sats[1] >= 0) {
        keep[mon.used_reports()[h.sats[1]]] = false;
        ++pairs;
      } else {
        ++singles;
      }
    }
    ASSERT_TRUE(h.solvable);
    const DenseFit sub = dense_fit(sats, keep, w);
    const Eigen::Vector3d xk = sub.s * yv;
    const Eigen::Matrix3d pk = sub.s * vv.asDiagonal() * sub.s.transpose();
    const Eigen::MatrixXd d = sub.s - all.s;
    const Eigen::Matrix3d pss = d * vv.asDiagonal() * d.transpose();
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(h.separation_m[a], xk[a] - x0[a], 1e-9);
      EXPECT_NEAR(h.sigma_m[a], std::sqrt(pk(a, a)), 1e-9);
      EXPECT_NEAR(h.sigma_ss_m[a], std::sqrt(pss(a, a)), 1e-9);
    }
  }
  EXPECT_EQ(singles, n);
  int risky = 0;
  for (int i = 0; i < n; ++i) risky += mon.fault_prior(sol.sats[i]) >= o.pair_threshold ? 1 : 0;
  EXPECT_GE(risky, 3);
  EXPECT_EQ(pairs, risky * (risky - 1) / 2);
  EXPECT_EQ(constellations, 2);

  // The vertical axis solves 2 Q(VPL / s0) + sum P_k Q((VPL - T_k) / s_k) = PHMI_V (1 - P_nm / IR)
  // to the search's 1 mm.
  const double phmi_v = o.integrity_risk * (1.0 - o.horizontal_share) *
                        (1.0 - sol_int.p_unmonitored / o.integrity_risk);
  auto risk_at = [&](double pl) {
    double v = 2.0 * normal_tail(pl / mon.sigma0_m()[2]);
    for (const auto& h : mon.hypotheses()) {
      v += h.prior * normal_tail((pl - h.threshold_m[2]) / h.sigma_m[2]);
    }
    return v;
  };
  EXPECT_LE(risk_at(sol_int.vpl_m), phmi_v * 1.0001);
  EXPECT_GT(risk_at(sol_int.vpl_m - 0.002), phmi_v);
}

TEST(Integrity, FaultPriorRisesAtLowElevationAndCn0) {
  IntegrityOptions o;
  o.p_los = 1e-4;
  IntegrityMonitor mon(o);
  SatReport r;
  r.used = true;
  r.weight = 1.0;
  r.el_rad = 60.0 * M_PI / 180.0;
  r.cn0_dbhz = 45.0;
  const double high = mon.fault_prior(r);
  EXPECT_DOUBLE_EQ(high, mon.options().p_unknown);
  r.el_rad = 5.0 * M_PI / 180.0;
  const double low_el = mon.fault_prior(r);
  r.cn0_dbhz = 28.0;
  const double low_both = mon.fault_prior(r);
  EXPECT_GT(low_el, 5.0 * high);
  EXPECT_GT(low_both, low_el);
  r.los_class = LosClass::kLos;
  EXPECT_LT(mon.fault_prior(r), low_both);
  r.used = false;
  EXPECT_EQ(mon.fault_prior(r), 0.0);
}

// One satellite carries a bias of 0-80 m in every trial (a certain fault): the protection level
// bounds the horizontal error or the separation test raises the alert. The faulted satellite's
// prior is what its class says, so the conditional missed-detection risk is at most IR / 0.2.
TEST(Integrity, InjectedSingleFaultIsBoundedOrAlerted) {
  std::vector<Sat> sats = geometry();
  for (auto& s : sats) s.cls = LosClass::kLos;
  const int n = static_cast<int>(sats.size());
  IntegrityOptions o;
  o.p_los = 1e-5;
  o.risk_elevation_decades = 0.0;
  o.p_unknown = 0.2;
  o.horizontal_alert_limit_m = 1000.0;
  std::mt19937 rng(11);
  std::normal_distribution<double> z;
  std::uniform_real_distribution<double> bias(0.0, 80.0);
  std::uniform_int_distribution<int> pick(0, n - 1);
  IntegrityMonitor mon(o);
  int mi = 0, alerts = 0, bounded = 0, trials = 0;
  for (int t = 0; t < 2000; ++t) {
    const int f = pick(rng);
    std::vector<Sat> s = sats;
    s[f].cls = LosClass::kUnknown;  // the satellite at risk (e.g. no map there)
    std::vector<double> y(n);
    for (int i = 0; i < n; ++i) y[i] = s[i].sigma_m * z(rng);
    y[f] += bias(rng);
    Eigen::Vector3d err;
    PositionSolution sol = make_solution(s, y, o, &err);
    IntegrityInfo sol_int;
    mon.compute(sol, true, &sol_int);
    ASSERT_NE(sol_int.status, IntegrityStatus::kUnavailable) << sol_int.text.view();
    ++trials;
    const double eh = std::hypot(err.x(), err.y());
    if (sol_int.status == IntegrityStatus::kAlert) {
      ++alerts;
    } else if (eh > sol_int.hpl_m) {
      ++mi;
    } else {
      ++bounded;
    }
  }
  EXPECT_EQ(mi, 0) << "of " << trials;
  // Most biases (uniform in 0-80 m) are far beyond the thresholds (a few metres): detected; the
  // small ones pass undetected and are bounded.
  EXPECT_GT(alerts, trials / 2);
  EXPECT_GT(bounded, trials / 10) << alerts << " alerts";
}

// Open sky at canyon priors: 40 satellites at 3e-4 each leave ~7e-5 of double faults beyond any
// 16 monitored ones; fault groups (every pair of 8 azimuth groups) monitor them all, leaving only
// faults in three or more groups, whose prior the test computes independently.
TEST(Integrity, FaultGroupsMonitorEveryDoubleFault) {
  std::vector<Sat> sats;
  sats.reserve(40);
  for (int i = 0; i < 40; ++i) {
    sats.push_back({i % 2 == 0 ? Constellation::kGps : Constellation::kGalileo,
                    35.0 + 50.0 * ((i * 7) % 40) / 40.0, 9.0 * i + 3.0, 1.0 + 0.05 * (i % 5)});
  }
  const int n = static_cast<int>(sats.size());
  IntegrityOptions o;
  o.p_unknown = 3e-4;  // above 30 deg and 40 dB-Hz: the class prior itself
  std::mt19937 rng(3);
  std::normal_distribution<double> z;
  std::vector<double> y(n);
  for (int i = 0; i < n; ++i) y[i] = sats[i].sigma_m * z(rng);
  Eigen::Vector3d err;
  const PositionSolution sol = make_solution(sats, y, o, &err);
  IntegrityOptions no_groups = o;
  no_groups.fault_groups = 0;
  IntegrityMonitor pairs(no_groups), grouped(o);
  IntegrityInfo a, b;
  pairs.compute(sol, true, &a);
  grouped.compute(sol, true, &b);
  EXPECT_EQ(a.status, IntegrityStatus::kUnavailable) << a.text.view();
  ASSERT_GT(b.hpl_m, 0.0) << b.text.view();
  EXPECT_EQ(b.n_hypotheses, 40 + 28 + 2);  // singles, group pairs, constellations
  // Independently: groups round-robin by azimuth (here the satellites' own order), P(>= 3 faulty
  // groups) by a Poisson-binomial over the groups, plus the constellations' priors are monitored.
  std::vector<double> q(8, 1.0);
  for (int i = 0; i < n; ++i) q[i % 8] *= 1.0 - grouped.fault_prior(sol.sats[i]);
  std::vector<double> k_faulty(9, 0.0);  // P(exactly k groups faulty)
  k_faulty[0] = 1.0;
  for (int g = 0; g < 8; ++g) {
    for (int k = 8; k >= 0; --k) {
      k_faulty[k] = k_faulty[k] * q[g] + (k > 0 ? k_faulty[k - 1] * (1.0 - q[g]) : 0.0);
    }
  }
  const double p_three = 1.0 - k_faulty[0] - k_faulty[1] - k_faulty[2];
  EXPECT_NEAR(b.p_unmonitored, p_three, 1e-9 * p_three + 1e-15);
  EXPECT_LT(b.p_unmonitored, 0.5 * o.integrity_risk);
  // Every group-pair hypothesis leaves out exactly its two groups' 10 satellites, and their
  // priors carry every multiple fault within at most two groups.
  double mass = 0.0;
  for (const auto& h : grouped.hypotheses()) {
    if (h.groups[0] < 0) continue;
    mass += h.prior;
    EXPECT_TRUE(h.solvable);
  }
  double p_one_fault = 0.0, p_none = 1.0;
  for (int i = 0; i < n; ++i) p_none *= 1.0 - grouped.fault_prior(sol.sats[i]);
  for (int i = 0; i < n; ++i) {
    const double p = grouped.fault_prior(sol.sats[i]);
    p_one_fault += p_none * p / (1.0 - p);
  }
  EXPECT_NEAR(mass, k_faulty[1] + k_faulty[2] - p_one_fault, 1e-12);
  // Two faulty satellites in different groups: bounded by the level or alerted, never misleading.
  int mi = 0, alerts = 0;
  std::uniform_real_distribution<double> bias(0.0, 40.0);
  std::uniform_int_distribution<int> pick(0, n - 1);
  IntegrityOptions wide = o;
  wide.horizontal_alert_limit_m = 1000.0;
  IntegrityMonitor mon(wide);
  for (int t = 0; t < 300; ++t) {
    for (int i = 0; i < n; ++i) y[i] = sats[i].sigma_m * z(rng);
    const int f1 = pick(rng);
    const int f2 = (f1 + 1 + pick(rng) % (n - 1)) % n;
    y[f1] += bias(rng);
    y[f2] += bias(rng);
    Eigen::Vector3d e;
    const PositionSolution faulty = make_solution(sats, y, o, &e);
    IntegrityInfo info;
    mon.compute(faulty, true, &info);
    ASSERT_GT(info.hpl_m, 0.0) << info.text.view();
    if (info.status == IntegrityStatus::kAlert) {
      ++alerts;
    } else if (std::hypot(e.x(), e.y()) > info.hpl_m) {
      ++mi;
    }
  }
  EXPECT_EQ(mi, 0);
  EXPECT_GT(alerts, 30);
}

// A table as `canyon pr-errors --overbound-out` writes it, with comments, CRLF, extra columns and
// the columns in another order; a gap (40-45 deg) in the LOS rows.
constexpr char kTable[] =
    "# fitted somewhere\r\n"
    "n,class,sigma_ob_m,el_min_deg,el_max_deg,mean_m\r\n"
    "10,all,6.0,15,30,0.1\r\n"
    "10,all,4.0,30,45,0.1\n"
    "10,ALL,2.0,45,90,0.1\n"
    "\n"
    "10,LOS,1.5,10,40,0\n"
    "10,los,0.8,45,90,0\n"
    "10,NLOS,25,0,90,9\n"
    "1,FNLOS,,60,90,9\n";  // a bin with one sample: no sigma, skipped

TEST(Integrity, OverboundTableParsedAndLookedUpByClassAndElevation) {
  OverboundTable t;
  std::string error;
  ASSERT_TRUE(parse_overbound_table(kTable, &t, &error)) << error;
  EXPECT_EQ(t.n_rows, 6);
  EXPECT_EQ(t.sigma_m(OverboundClass::kAll, 20.0), 6.0);
  EXPECT_EQ(t.sigma_m(OverboundClass::kAll, 30.0), 4.0);  // a bin includes its lower edge
  EXPECT_EQ(t.sigma_m(OverboundClass::kAll, 5.0), 6.0);   // below the table: its lowest bin
  EXPECT_EQ(t.sigma_m(OverboundClass::kAll, 90.0), 2.0);  // the zenith: the highest
  EXPECT_EQ(t.sigma_m(OverboundClass::kLos, 42.0), 1.5);  // in the gap: the larger neighbour
  EXPECT_EQ(t.sigma_m(OverboundClass::kLos, 60.0), 0.8);
  EXPECT_EQ(t.sigma_m(OverboundClass::kNlos, 60.0), 25.0);
  EXPECT_EQ(t.sigma_m(OverboundClass::kMultipath, 60.0), 2.0);  // no rows of its own: "all"
  EXPECT_FALSE(t.has(OverboundClass::kFnlos));
  // The shipped tables parse.
  for (const char* name : {"nagoya_static_open_sky", "urbannav_tst_2019", "sim_canyon1"}) {
    const std::string text = testing::slurp(std::string(CANYON_TEST_DATA) +
                                            "/../../config/integrity/overbound_" + name + ".csv");
    OverboundTable shipped;
    EXPECT_TRUE(parse_overbound_table(text, &shipped, &error)) << name << ": " << error;
    EXPECT_GE(shipped.n_rows, 4) << name;
  }
  // Errors name the line and the value; nothing is half-parsed into the output.
  const std::pair<std::string, std::string> bad[] = {
      {"", "no header line"},
      {"class,el_min_deg,el_max_deg\n", "line 1: the header has no column 'sigma_ob_m'"},
      {"class,el_min_deg,el_max_deg,sigma_ob_m\n", "no rows"},
      {"class,el_min_deg,el_max_deg,sigma_ob_m\nLOS,0,90\n", "line 2: no value for sigma_ob_m"},
      {"class,el_min_deg,el_max_deg,sigma_ob_m\nBLOCKED,0,90,1\n",
       "line 2: class 'BLOCKED' is not one of all, LOS, MULTIPATH, NLOS, CNLOS, FNLOS, UNKNOWN"},
      {"class,el_min_deg,el_max_deg,sigma_ob_m\n# x\nLOS,45,30,1\n",
       "line 3: el_min_deg '45', el_max_deg '30': need 0 <= el_min_deg < el_max_deg <= 90"},
      {"class,el_min_deg,el_max_deg,sigma_ob_m\nLOS,0,90,nan\n",
       "line 2: sigma_ob_m 'nan' is not a number > 0"},
      {"class,el_min_deg,el_max_deg,sigma_ob_m\nLOS,0,90,-1\n",
       "line 2: sigma_ob_m '-1' is not a number > 0"},
  };
  for (const auto& [text, message] : bad) {
    OverboundTable out = t;
    EXPECT_FALSE(parse_overbound_table(text, &out, &error)) << text;
    EXPECT_EQ(error, message) << text;
    EXPECT_EQ(out, t) << text;
  }
}

// With a table the nominal variance of each used signal is max(1 / w, sigma_ob^2) of its class's
// rows (LOS and corrected NLOS: LOS; blocked: NLOS; unclassified: all), plus the correction's own
// uncertainty for CNLOS: the all-in-view sigma is S diag(var) S^T of that model.
TEST(Integrity, OverboundTableFloorsTheNominalVarianceOfEachSignal) {
  const std::vector<Sat> sats = geometry();
  const int n = static_cast<int>(sats.size());
  IntegrityOptions o;
  std::string error;
  ASSERT_TRUE(parse_overbound_table(kTable, &o.nominal, &error)) << error;
  std::mt19937 rng(11);
  std::normal_distribution<double> z;
  std::vector<double> y(n);
  for (int i = 0; i < n; ++i) y[i] = sats[i].sigma_m * z(rng);
  Eigen::Vector3d err;
  const PositionSolution sol = make_solution(sats, y, o, &err);
  IntegrityMonitor with(o), without{IntegrityOptions{}};
  IntegrityInfo a, b;
  with.compute(sol, true, &a);
  without.compute(sol, true, &b);
  ASSERT_EQ(a.method, IntegrityMethod::kSolutionSeparation) << a.text.view();
  ASSERT_GT(b.hpl_m, 0.0) << b.text.view();
  // The table's sigma per satellite of geometry(), read off kTable by hand, at the elevation
  // its report carries (30 deg through radians and back is 29.999... deg: the 15-30 bin).
  const auto table_sigma = [](LosClass cls, double el_deg) {
    switch (cls) {
      case LosClass::kLos:
      case LosClass::kCnlos:
        return el_deg < 40.0 ? 1.5 : el_deg < 45.0 ? 1.5 : 0.8;
      case LosClass::kNlos:
        return 25.0;
      default:
        return el_deg < 30.0 ? 6.0 : el_deg < 45.0 ? 4.0 : 2.0;
    }
  };
  std::vector<double> w(n), var(n);
  for (int i = 0; i < n; ++i) {
    w[i] = sol.sats[i].weight;
    const double s_ob = table_sigma(sats[i].cls, sol.sats[i].el_rad * 180.0 / M_PI);
    var[i] = std::max(1.0 / w[i], s_ob * s_ob);
    if (sats[i].cls == LosClass::kCnlos) {
      const double sc = std::max(o.cnlos_sigma_m, o.cnlos_sigma_fraction * sats[i].delay_m);
      var[i] += sc * sc;
    }
  }
  const Eigen::VectorXd vv = Eigen::Map<const Eigen::VectorXd>(var.data(), n);
  const DenseFit all = dense_fit(sats, std::vector<bool>(n, true), w);
  const Eigen::Matrix3d p0 = all.s * vv.asDiagonal() * all.s.transpose();
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(with.sigma0_m()[k], std::sqrt(p0(k, k)), 1e-9) << k;
  // Larger nominal errors: larger protection levels.
  EXPECT_GT(a.hpl_m, 1.5 * b.hpl_m);
  EXPECT_GT(a.vpl_m, b.vpl_m);

  // inflate_covariance: the published covariance is scaled up to the model's, the horizontal
  // block by one factor (its shape kept), the vertical by its own; the ECEF matrix follows.
  PositionSolution pub = sol;
  const Eigen::Vector3d llh(22.3 * M_PI / 180.0, 114.2 * M_PI / 180.0, 10.0);
  pub.ecef_m = geo::llh_to_ecef(llh);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh[0], llh[1]);
  pub.cov_ecef_m2 = r.transpose() * pub.cov_enu_m2 * r;
  PositionSolution same = pub;
  with.inflate_covariance(&same);  // the option is off: nothing changes
  EXPECT_EQ(same.cov_enu_m2, pub.cov_enu_m2);
  IntegrityOptions oi = o;
  oi.inflate_covariance = true;
  IntegrityMonitor inflating(oi);
  IntegrityInfo c;
  inflating.compute(pub, true, &c);
  PositionSolution out = pub;
  inflating.inflate_covariance(&out);
  const Eigen::Matrix3d& q = out.cov_enu_m2;
  ASSERT_GT(p0(0, 0) + p0(1, 1), pub.cov_enu_m2(0, 0) + pub.cov_enu_m2(1, 1));
  EXPECT_NEAR(q(0, 0) + q(1, 1), p0(0, 0) + p0(1, 1), 1e-9);
  EXPECT_NEAR(q(0, 0) / q(1, 1), pub.cov_enu_m2(0, 0) / pub.cov_enu_m2(1, 1), 1e-12);
  EXPECT_NEAR(q(2, 2), std::max(p0(2, 2), pub.cov_enu_m2(2, 2)), 1e-9);
  EXPECT_LT((r * out.cov_ecef_m2 * r.transpose() - q).norm(), 1e-9);
  // The protection levels are those of the uninflated solution (the monitor ran first).
  EXPECT_EQ(c.hpl_m, a.hpl_m);
}

// One table for every rung: an unclassified signal takes the UNKNOWN rows only in an NLOS-aided
// fix (what its classifier left undecided); in a fix without aiding every signal is
// unclassified, the population of the "all" rows, and those are what it takes.
TEST(Integrity, UnknownRowsServeOnlyAidedFixes) {
  const std::vector<Sat> sats = geometry();
  const int n = static_cast<int>(sats.size());
  IntegrityOptions plain, with_unknown;
  std::string error;
  ASSERT_TRUE(parse_overbound_table(kTable, &plain.nominal, &error)) << error;
  ASSERT_TRUE(parse_overbound_table(std::string(kTable) + "10,UNKNOWN,30,0,90,5\n",
                                    &with_unknown.nominal, &error))
      << error;
  std::vector<double> y(n, 0.5);
  Eigen::Vector3d err;
  PositionSolution sol = make_solution(sats, y, plain, &err);
  IntegrityMonitor a(plain), b(with_unknown);
  IntegrityInfo ia, ib;
  ASSERT_EQ(sol.quality, NavQuality::kSingle);
  a.compute(sol, true, &ia);
  b.compute(sol, true, &ib);
  ASSERT_GT(ia.hpl_m, 0.0) << ia.text.view();
  EXPECT_EQ(a.sigma0_m(), b.sigma0_m());
  EXPECT_EQ(ia.hpl_m, ib.hpl_m);
  sol.quality = NavQuality::kSingleAided;
  a.compute(sol, true, &ia);
  b.compute(sol, true, &ib);
  ASSERT_GT(ia.hpl_m, 0.0) << ia.text.view();
  // The four unclassified satellites at 30 m instead of the "all" rows' 2-6 m.
  for (int k = 0; k < 3; ++k) EXPECT_GT(b.sigma0_m()[k], a.sigma0_m()[k]) << k;
  EXPECT_GT(ib.hpl_m, ia.hpl_m);
}

// A position that is not its epoch's snapshot fix (an RTK float, the LIO's): the snapshot's
// solution-separation levels moved out by the known distance per axis, never below the
// position's own covariance level; its covariance inflated to the model's plus d d^T.
TEST(Integrity, AnchoredSeparationBoundsAPositionMovedFromItsSnapshotFix) {
  const std::vector<Sat> sats = geometry();
  const int n = static_cast<int>(sats.size());
  const Eigen::Vector3d llh(22.3 * M_PI / 180.0, 114.2 * M_PI / 180.0, 10.0);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh[0], llh[1]);
  const auto place = [&](PositionSolution* s, const Eigen::Vector3d& enu_m) {
    s->ecef_m = geo::llh_to_ecef(llh) + r.transpose() * enu_m;
    s->cov_ecef_m2 = r.transpose() * s->cov_enu_m2 * r;
  };
  IntegrityOptions o;
  // Small priors: the unmonitored multiple faults stay inside the budget (a level at every epoch).
  o.p_los = o.p_cnlos = o.p_nlos = o.p_unknown = 1e-4;
  Eigen::Vector3d err;
  PositionSolution snap = make_solution(sats, std::vector<double>(n, 0.0), o, &err);
  place(&snap, Eigen::Vector3d::Zero());
  IntegrityMonitor mon(o);
  IntegrityInfo s0;
  mon.compute(snap, true, &s0);
  ASSERT_EQ(s0.status, IntegrityStatus::kAlert) << s0.text.view();  // levels above 10 m
  const auto anchored = [&](const Eigen::Vector3d& d_enu_m, double sigma_m) {
    PositionSolution f = snap;
    f.quality = NavQuality::kRtkFloat;
    f.sats.clear();  // an RTK stage's reports carry no snapshot residuals
    f.cov_enu_m2 = Eigen::Matrix3d::Identity() * sigma_m * sigma_m;
    place(&f, d_enu_m);
    IntegrityInfo info;
    mon.compute(f, false, &snap, &info);
    EXPECT_EQ(info.method, IntegrityMethod::kAnchoredSeparation);
    return info;
  };
  // Zero residuals: the snapshot's levels are pe, pn per axis with no offset, so moving the
  // position 6 m east gives hypot(pe + 6, pn), 6 m north hypot(pe, pn + 6), 4 m up VPL + 4.
  const double d = 6.0;
  const IntegrityInfo east = anchored(Eigen::Vector3d(d, 0, 0), 0.05);
  const IntegrityInfo north = anchored(Eigen::Vector3d(0, d, 0), 0.05);
  const IntegrityInfo up = anchored(Eigen::Vector3d(0, 0, 4.0), 0.05);
  const double h2 = s0.hpl_m * s0.hpl_m;
  const double pe = (east.hpl_m * east.hpl_m - h2 - d * d) / (2.0 * d);
  const double pn = (north.hpl_m * north.hpl_m - h2 - d * d) / (2.0 * d);
  EXPECT_GT(pe, 0.0);
  EXPECT_GT(pn, 0.0);
  EXPECT_NEAR(std::hypot(pe, pn), s0.hpl_m, 1e-6 * s0.hpl_m);
  EXPECT_NEAR(up.vpl_m, s0.vpl_m + 4.0, 1e-6);
  EXPECT_NEAR(up.hpl_m, s0.hpl_m, 1e-6);
  EXPECT_EQ(east.status, IntegrityStatus::kAlert);
  // A position whose own covariance level is larger keeps that one.
  PositionSolution wide = snap;
  wide.quality = NavQuality::kRtkFloat;
  wide.cov_enu_m2 = Eigen::Matrix3d::Identity() * 1e4;
  place(&wide, Eigen::Vector3d(d, 0, 0));
  IntegrityInfo cov_level, wide_info;
  mon.covariance_based(wide, &cov_level);
  mon.compute(wide, false, &snap, &wide_info);
  EXPECT_GT(cov_level.hpl_m, east.hpl_m);
  EXPECT_DOUBLE_EQ(wide_info.hpl_m, cov_level.hpl_m);
  // A validated fix keeps the covariance method (its wrong-fix probability in the budget).
  PositionSolution fixed = wide;
  fixed.quality = NavQuality::kRtkFixed;
  fixed.rtk.valid = true;
  fixed.rtk.success_rate = 1.0 - 1e-7;
  IntegrityInfo fixed_info;
  mon.compute(fixed, false, &snap, &fixed_info);
  EXPECT_EQ(fixed_info.method, IntegrityMethod::kCovariance);

  // inflate_covariance: the snapshot's model covariance (here its own) plus d d^T.
  IntegrityOptions oi = o;
  oi.inflate_covariance = true;
  IntegrityMonitor inflating(oi);
  PositionSolution f = snap;
  f.quality = NavQuality::kRtkFloat;
  f.cov_enu_m2 = Eigen::Vector3d(0.02, 0.01, 0.03).asDiagonal();
  place(&f, Eigen::Vector3d(d, 0, 2.0));
  IntegrityInfo fi;
  inflating.compute(f, false, &snap, &fi);
  inflating.inflate_covariance(&f);
  const Eigen::Matrix3d& p = snap.cov_enu_m2;
  // (d goes through ECEF: nm)
  EXPECT_NEAR(f.cov_enu_m2(0, 0) + f.cov_enu_m2(1, 1), p(0, 0) + p(1, 1) + d * d, 1e-6);
  EXPECT_NEAR(f.cov_enu_m2(0, 0) / f.cov_enu_m2(1, 1), 2.0, 1e-12);  // its shape kept
  EXPECT_NEAR(f.cov_enu_m2(2, 2), p(2, 2) + 4.0, 1e-6);

  // Nominal snapshot errors and a float metres away with a decimetre sigma: the covariance level
  // misses nearly every epoch, the anchored one none.
  std::mt19937 rng(5);
  std::normal_distribution<double> z;
  std::uniform_real_distribution<double> dist(3.0, 12.0), angle(0.0, 2.0 * M_PI);
  int missed_by_covariance = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<double> y(n);
    for (int i = 0; i < n; ++i) y[i] = sats[i].sigma_m * z(rng);
    Eigen::Vector3d e;
    PositionSolution sn = make_solution(sats, y, o, &e);
    place(&sn, e);
    const double a = angle(rng), m = dist(rng);
    const Eigen::Vector3d moved(m * std::cos(a), m * std::sin(a), 0.0);
    PositionSolution fl = sn;
    fl.quality = NavQuality::kRtkFloat;
    fl.cov_enu_m2 = Eigen::Matrix3d::Identity() * 0.01;
    place(&fl, e + moved);
    IntegrityInfo ai, ci;
    mon.compute(fl, false, &sn, &ai);
    mon.compute(fl, false, &ci);
    const double err_h = (e + moved).head<2>().norm();
    ASSERT_GT(ai.hpl_m, 0.0) << ai.text.view();
    EXPECT_LE(err_h, ai.hpl_m) << trial;
    if (err_h > ci.hpl_m) ++missed_by_covariance;
  }
  EXPECT_GT(missed_by_covariance, 190);
}

// An RTK float's time-correlated errors: float_variance_factor() is the variance of the mean of n
// samples of a first-order Gauss-Markov error over sigma^2 / n, checked against the direct sum
// and against the sample variance of simulated AR(1) means; the float's covariance level scales
// by its square root and the published covariance by the factor; a fixed solution and a float
// without its filter span keep theirs.
TEST(Integrity, FloatCovarianceCarriesTheCorrelatedErrorsVarianceFactor) {
  IntegrityOptions o;
  o.float_correlation_s = 20.0;
  IntegrityOptions o_off = o;
  o_off.float_correlation_s = 0.0;
  IntegrityMonitor mon(o), off(o_off);
  PositionSolution f;
  f.status = SolutionStatus::kOk;
  f.quality = NavQuality::kRtkFloat;
  const Eigen::Vector3d llh(35.1 * M_PI / 180.0, 136.9 * M_PI / 180.0, 50.0);
  f.ecef_m = geo::llh_to_ecef(llh);
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh[0], llh[1]);
  f.cov_enu_m2 = Eigen::Vector3d(1e-4, 2e-4, 4e-4).asDiagonal();
  f.cov_ecef_m2 = r.transpose() * f.cov_enu_m2 * r;
  f.rtk.valid = true;
  f.rtk.epoch_interval_s = 1.0;
  f.rtk.filter_span_s = 299.0;  // n = 300 epochs
  const int n = 300;
  const double rho = std::exp(-1.0 / 20.0);
  double direct = 1.0;
  for (int k = 1; k < n; ++k) direct += 2.0 * (1.0 - static_cast<double>(k) / n) * std::pow(rho, k);
  const double fac = mon.float_variance_factor(f);
  EXPECT_NEAR(fac, direct, 1e-9 * direct);
  EXPECT_GT(fac, 30.0);  // ~ 2 tau / dt: the white-noise sigma is 6 times too small
  // Simulated: 4000 means of 300 unit-variance AR(1) samples (relative sampling error 2.2 %).
  std::mt19937 rng(3);
  std::normal_distribution<double> z;
  double sum2 = 0.0;
  const int runs = 4000;
  for (int run = 0; run < runs; ++run) {
    double x = z(rng), mean = x;
    for (int i = 1; i < n; ++i) {
      x = rho * x + std::sqrt(1.0 - rho * rho) * z(rng);
      mean += x;
    }
    mean /= n;
    sum2 += mean * mean;
  }
  EXPECT_NEAR(sum2 / runs * n / fac, 1.0, 0.1);
  // One epoch: nothing averaged yet. A long span: the asymptote (1 + rho) / (1 - rho).
  PositionSolution g = f;
  g.rtk.filter_span_s = 0.0;
  EXPECT_DOUBLE_EQ(mon.float_variance_factor(g), 1.0);
  g.rtk.epoch_interval_s = 30.0;
  g.rtk.filter_span_s = 1e6;
  const double r30 = std::exp(-30.0 / 20.0);
  EXPECT_NEAR(mon.float_variance_factor(g), (1.0 + r30) / (1.0 - r30), 1e-3);
  g.rtk.valid = false;
  EXPECT_DOUBLE_EQ(mon.float_variance_factor(g), 1.0);
  EXPECT_DOUBLE_EQ(off.float_variance_factor(f), 1.0);

  // The covariance level (no snapshot fix) and the published covariance.
  IntegrityInfo with, without;
  mon.compute(f, false, &with);
  off.compute(f, false, &without);
  ASSERT_EQ(with.method, IntegrityMethod::kCovariance);
  ASSERT_GT(without.hpl_m, 0.0) << without.text.view();
  EXPECT_NEAR(with.hpl_m, std::sqrt(fac) * without.hpl_m, 1e-9);
  EXPECT_NEAR(with.vpl_m, std::sqrt(fac) * without.vpl_m, 1e-9);
  PositionSolution pub = f;
  mon.inflate_covariance(&pub);
  EXPECT_LT((pub.cov_enu_m2 - fac * f.cov_enu_m2).norm(), 1e-12);
  EXPECT_LT((pub.cov_ecef_m2 - fac * f.cov_ecef_m2).norm(), 1e-12);
  PositionSolution same = f;
  off.compute(f, false, &without);
  off.inflate_covariance(&same);
  EXPECT_EQ(same.cov_enu_m2, f.cov_enu_m2);

  // A fixed solution keeps its covariance and its level.
  PositionSolution fx = f;
  fx.quality = NavQuality::kRtkFixed;
  fx.rtk.success_rate = 1.0 - 1e-7;
  IntegrityInfo a, b;
  mon.compute(fx, false, &a);
  off.compute(fx, false, &b);
  EXPECT_EQ(a.hpl_m, b.hpl_m);
  PositionSolution fx_pub = fx;
  mon.inflate_covariance(&fx_pub);
  EXPECT_EQ(fx_pub.cov_enu_m2, fx.cov_enu_m2);
}

TEST(Integrity, TooFewSatellitesIsUnavailable) {
  std::vector<Sat> sats = geometry();
  sats.resize(4);
  std::vector<double> y(sats.size(), 0.0);
  Eigen::Vector3d err;
  IntegrityMonitor mon;
  PositionSolution sol = make_solution(sats, y, IntegrityOptions{}, &err);
  IntegrityInfo sol_int;
  mon.compute(sol, true, &sol_int);
  EXPECT_EQ(sol_int.status, IntegrityStatus::kUnavailable);
  EXPECT_EQ(sol_int.text.view(), "unavailable: 4 satellites for 4 unknowns");
}

TEST(Integrity, CovarianceMethodForRtkWithWrongFixBudget) {
  PositionSolution sol;
  IntegrityInfo sol_int;
  sol.status = SolutionStatus::kOk;
  sol.quality = NavQuality::kRtkFixed;
  sol.cov_enu_m2 = Eigen::Vector3d(0.04, 0.01, 0.09).asDiagonal();
  sol.rtk.valid = true;
  sol.rtk.success_rate = 1.0 - 1e-6;
  IntegrityMonitor mon;
  mon.compute(sol, true, &sol_int);
  EXPECT_EQ(sol_int.method, IntegrityMethod::kCovariance);
  EXPECT_EQ(sol_int.status, IntegrityStatus::kOk);
  const double phmi_h = 1e-4 * 0.5 * (1.0 - 1e-6 / 1e-4);
  EXPECT_NEAR(sol_int.hpl_m, std::sqrt(-2.0 * std::log(phmi_h)) * 0.2, 1e-9);
  sol.rtk.success_rate = 0.999;
  mon.compute(sol, true, &sol_int);
  EXPECT_EQ(sol_int.status, IntegrityStatus::kUnavailable);
  EXPECT_EQ(sol_int.text.view(), "unavailable: wrong-fix probability 1.0e-03 > 5.0e-05");
}

}  // namespace
}  // namespace canyon
