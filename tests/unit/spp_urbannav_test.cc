// WLS stage on recorded urban data (UrbanNav-HK TST 2019, smartLoc Berlin, HK static F9P 2020)
// against ground truth, and against RTKLIB's rnx2rtkp on the same epochs when it is installed.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/LU>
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
#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/spp.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Dataset {
  RinexObsFile obs;
  EphemerisStore store;
  std::string obs_text;
};

bool load(const std::string& obs_rel, const std::vector<std::string>& nav_rels, Dataset* run) {
  const std::string obs_path = testing::shared_data(obs_rel);
  Result<std::string> text = read_file(obs_path);
  if (!text.ok()) {
    ADD_FAILURE() << text.error().message;
    return false;
  }
  run->obs_text = *text;
  Result<RinexObsFile> obs = parse_rinex_obs(run->obs_text, obs_path);
  if (!obs.ok()) {
    ADD_FAILURE() << obs.error().message;
    return false;
  }
  run->obs = std::move(*obs);
  NavData nav;
  for (const std::string& rel : nav_rels) {
    const std::string path = testing::shared_data(rel);
    Result<std::string> nav_text = read_file(path);
    if (!nav_text.ok()) {
      ADD_FAILURE() << nav_text.error().message;
      return false;
    }
    Result<NavData> parsed = parse_rinex_nav(*nav_text, path);
    if (!parsed.ok()) {
      ADD_FAILURE() << parsed.error().message;
      return false;
    }
    merge_nav(&nav, *parsed);
  }
  run->store = EphemerisStore(std::move(nav));
  return true;
}

// Fixes keyed by a time key (the caller's rounding of GPST), in ECEF.
using Fixes = std::map<long long, Eigen::Vector3d>;

struct Stats {
  int truth_epochs = 0;
  int solved = 0;
  double mean_2d_m = 0.0;
  double p95_2d_m = 0.0;
  double max_2d_m = 0.0;
  double mean_3d_m = 0.0;
  double availability() const { return truth_epochs > 0 ? double(solved) / truth_epochs : 0.0; }
};

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i =
      std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(p * v.size())) - 1);
  return v[i];
}

// Errors of `fixes` at the truth keys; `only` (when non-null) restricts to keys present in it.
Stats evaluate(const Fixes& truth, const Fixes& fixes, const Fixes* only = nullptr) {
  Stats s;
  std::vector<double> e2;
  double sum3 = 0.0;
  for (const auto& [key, t] : truth) {
    if (only != nullptr && only->count(key) == 0) continue;
    ++s.truth_epochs;
    const auto it = fixes.find(key);
    if (it == fixes.end()) continue;
    ++s.solved;
    const Eigen::Vector3d enu = geo::ecef_to_enu(it->second, t);
    e2.push_back(std::hypot(enu.x(), enu.y()));
    sum3 += enu.norm();
  }
  if (!e2.empty()) {
    double sum = 0.0;
    for (double e : e2) sum += e;
    s.mean_2d_m = sum / e2.size();
    s.mean_3d_m = sum3 / e2.size();
    s.p95_2d_m = percentile(e2, 0.95);
    s.max_2d_m = *std::max_element(e2.begin(), e2.end());
  }
  return s;
}

void print(const char* label, const Stats& s) {
  std::printf(
      "%-34s availability %5.1f %% (%d/%d)  2D mean %6.2f m  p95 %6.2f m  max %6.2f m"
      "  3D mean %6.2f m\n",
      label, 100.0 * s.availability(), s.solved, s.truth_epochs, s.mean_2d_m, s.p95_2d_m,
      s.max_2d_m, s.mean_3d_m);
}

// Per-run counters and covariances from solve_all.
struct RunInfo {
  int downweighted = 0, excluded = 0, height_aided = 0;
  int prior_used = 0, prior_rejected = 0;
  std::map<long long, Eigen::Matrix3d> cov_enu_m2;  // reported ENU covariance per key
};

// Runs the stage over every epoch; keys are round(GPST seconds * key_per_s).
Fixes solve_all(const Dataset& run, const SppOptions& options, double key_per_s,
                RunInfo* info = nullptr) {
  WlsStage stage(options);
  Fixes fixes;
  PositionSolution sol;
  for (const ObsEpoch& e : run.obs.epochs) {
    if (e.flag > 1) continue;
    EpochContext ctx;
    ctx.rover = &e;
    ctx.ephemerides = &run.store;
    stage.process(ctx, &sol);
    if (sol.status != SolutionStatus::kOk) continue;
    const long long key = std::llround(e.t.ns * 1e-9 * key_per_s);
    fixes[key] = sol.ecef_m;
    if (info == nullptr) continue;
    const WlsDiagnostics& d = stage.diagnostics();
    info->height_aided += d.height_aided ? 1 : 0;
    info->prior_used += d.motion_prior_used ? 1 : 0;
    info->prior_rejected += d.motion_prior_rejected ? 1 : 0;
    info->cov_enu_m2[key] = sol.cov_enu_m2;
    for (const SatReport& r : sol.sats) {
      info->downweighted += r.reason == SatReason::kDownweighted ? 1 : 0;
      info->excluded += r.reason == SatReason::kExcludedFde ? 1 : 0;
    }
  }
  return fixes;
}

// groundTruth_TST.csv: week,tow,lat,lon,h (deg, deg, m ellipsoidal).
Fixes read_week_tow_truth(const std::string& path) {
  Fixes truth;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream ss(line);
    int week = 0;
    double tow = 0, lat = 0, lon = 0, h = 0;
    if (!(ss >> week >> tow >> lat >> lon >> h)) continue;
    const GnssTime t = GnssTime::from_week_tow(week, tow);
    truth[std::llround(t.ns * 1e-9)] = geo::llh_to_ecef(Eigen::Vector3d(lat * kDeg, lon * kDeg, h));
  }
  return truth;
}

constexpr const char* kTstObs = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
constexpr const char* kTstGps = "urbannav_hk_20190428_tst/hksc1180.19n";
constexpr const char* kTstBds = "urbannav_hk_20190428_tst/hksc1180.19b";
constexpr const char* kTstTruth = "urbannav_hk_20190428_tst/groundTruth_TST.csv";

SppOptions gps_bds_options() {
  SppOptions o;
  o.use_glonass = false;
  o.use_galileo = false;
  o.use_qzss = false;
  return o;
}

// The method before the motion prior and the covariance terms (for before/after prints).
SppOptions without_motion_prior(SppOptions o) {
  o.motion_prior = false;
  o.honest_covariance = false;
  return o;
}

// Normalised horizontal errors: the 2-D Mahalanobis distance of each fix's error under its
// reported ENU covariance (for an honest Gaussian covariance sqrt(chi2(2)): median 1.18,
// P(> 2) = 13.5 %, P(> 3) = 1.1 %).
struct Honesty {
  double median = 0.0;
  double p95 = 0.0;
  double above_2 = 0.0;  // fractions
  double above_3 = 0.0;
};

Honesty honesty(const Fixes& truth, const Fixes& fixes, const RunInfo& info) {
  std::vector<double> m;
  for (const auto& [key, t] : truth) {
    const auto it = fixes.find(key);
    const auto c = info.cov_enu_m2.find(key);
    if (it == fixes.end() || c == info.cov_enu_m2.end()) continue;
    const Eigen::Vector2d e = geo::ecef_to_enu(it->second, t).head<2>();
    const Eigen::Matrix2d cov = c->second.topLeftCorner<2, 2>();
    m.push_back(std::sqrt(e.dot(cov.inverse() * e)));
  }
  Honesty h;
  if (m.empty()) return h;
  h.median = percentile(m, 0.5);
  h.p95 = percentile(m, 0.95);
  for (double v : m) {
    h.above_2 += v > 2.0 ? 1.0 : 0.0;
    h.above_3 += v > 3.0 ? 1.0 : 0.0;
  }
  h.above_2 /= m.size();
  h.above_3 /= m.size();
  return h;
}

void print(const char* label, const Honesty& h) {
  std::printf(
      "%-34s normalised 2D error: median %.2f  p95 %.2f  > 2 sigma %5.1f %%  > 3 sigma %5.1f %%\n",
      label, h.median, h.p95, 100.0 * h.above_2, 100.0 * h.above_3);
}

TEST(SppUrbanNavTest, Tst2019GpsBdsMeetsAcceptance) {
  CANYON_REQUIRE_SHARED(kTstObs);
  Dataset run;
  ASSERT_TRUE(load(kTstObs, {kTstGps, kTstBds}, &run));
  const Fixes truth = read_week_tow_truth(testing::shared_data(kTstTruth));
  ASSERT_EQ(truth.size(), 485u);
  RunInfo info;
  const Fixes ours = solve_all(run, gps_bds_options(), 1.0, &info);
  const Stats s = evaluate(truth, ours);
  print("canyon wls (G+C, robust+FDE)", s);
  std::printf(
      "  satellite reports: %d downweighted, %d excluded by FDE; %d height-aided fixes, motion "
      "prior used %d / rejected %d, over %zu epochs\n",
      info.downweighted, info.excluded, info.height_aided, info.prior_used, info.prior_rejected,
      run.obs.epochs.size());
  const Stats before =
      evaluate(truth, solve_all(run, without_motion_prior(gps_bds_options()), 1.0));
  print("before: without the motion prior", before);
  SppOptions unaided = gps_bds_options();
  unaided.height_aiding = false;
  print("canyon wls without height aiding", evaluate(truth, solve_all(run, unaided, 1.0)));
  SppOptions plain = gps_bds_options();
  plain.robust_loss = RobustLoss::kNone;
  plain.fde = false;
  print("canyon plain WLS (reference)", evaluate(truth, solve_all(run, plain, 1.0)));
  EXPECT_GE(s.availability(), 0.99);
  EXPECT_LE(s.mean_2d_m, 10.0);
  EXPECT_LE(s.p95_2d_m, 30.0);
  // The motion prior's gain (9.09 -> 7.05 m mean, 29.96 -> 22.97 m p95, max 109 -> 37 m), kept
  // with a margin: the p95 must no longer sit on its limit.
  EXPECT_LE(s.mean_2d_m, 8.0);
  EXPECT_LE(s.p95_2d_m, 26.0);
  EXPECT_LE(s.max_2d_m, 60.0);
  EXPECT_LT(s.mean_2d_m, before.mean_2d_m);
}

// A navigation file without ionosphere coefficients (as RTKLIB's convbin often writes them) on
// the real TST drive: RTKLIB's default Klobuchar set, the fallback, is far better than no
// ionosphere at all (measured: 2D mean 6.92 vs 8.13 m, broadcast set 7.03 m) and close to the
// broadcast set of the day.
TEST(SppUrbanNavTest, Tst2019WithoutBroadcastIonosphereTheDefaultSetBeatsNone) {
  CANYON_REQUIRE_SHARED(kTstObs);
  Dataset run;
  ASSERT_TRUE(load(kTstObs, {kTstGps, kTstBds}, &run));
  const Fixes truth = read_week_tow_truth(testing::shared_data(kTstTruth));
  const Stats broadcast = evaluate(truth, solve_all(run, gps_bds_options(), 1.0));
  NavData stripped = run.store.nav();
  stripped.gps_iono = stripped.bds_iono = stripped.qzss_iono = KlobucharParams{};
  ASSERT_EQ(choose_broadcast_iono(stripped).source, IonoSource::kDefault);
  run.store = EphemerisStore(std::move(stripped));
  const Stats fallback = evaluate(truth, solve_all(run, gps_bds_options(), 1.0));
  SppOptions off = gps_bds_options();
  off.iono_correction = false;
  const Stats none = evaluate(truth, solve_all(run, off, 1.0));
  print("canyon wls, broadcast ionosphere", broadcast);
  print("canyon wls, RTKLIB's default set", fallback);
  print("canyon wls, no ionosphere", none);
  EXPECT_LT(fallback.mean_2d_m, 0.92 * none.mean_2d_m);
  EXPECT_LT(fallback.mean_3d_m, 0.92 * none.mean_3d_m);
  EXPECT_LT(fallback.mean_2d_m, 1.1 * broadcast.mean_2d_m);
}

// The reported covariance on real urban data: with the motion prior and the covariance terms,
// the fraction of fixes outside 3 sigma (2-D) must stay below 6 %. An honest Gaussian
// covariance gives 1.1 %; urban errors are heavy-tailed (NLOS subsets that fit among
// themselves), so 5x that is allowed, against 12.8 % before. The median must stay above 0.5
// (Gaussian 1.18): a covariance inflated until nothing is outside it would pass the tail bound
// and be useless, so typical epochs may be at most ~2.4x pessimistic in sigma.
TEST(SppUrbanNavTest, Tst2019CovarianceIsHonest) {
  CANYON_REQUIRE_SHARED(kTstObs);
  Dataset run;
  ASSERT_TRUE(load(kTstObs, {kTstGps, kTstBds}, &run));
  const Fixes truth = read_week_tow_truth(testing::shared_data(kTstTruth));
  RunInfo info, info_before;
  const Fixes ours = solve_all(run, gps_bds_options(), 1.0, &info);
  const Fixes before = solve_all(run, without_motion_prior(gps_bds_options()), 1.0, &info_before);
  const Honesty h = honesty(truth, ours, info);
  const Honesty hb = honesty(truth, before, info_before);
  print("tst before (no prior/cov terms)", hb);
  print("tst canyon wls", h);
  EXPECT_LE(h.above_3, 0.06);
  EXPECT_GE(h.median, 0.5);
  EXPECT_LT(h.above_3, hb.above_3);
}

// Parses an rnx2rtkp .pos (time as "week tow" or "yyyy/mm/dd hh:mm:ss.sss" GPST, then lat lon h),
// keyed by round(GPST seconds * key_per_s).
Fixes read_rtklib_pos(const std::string& path, double key_per_s = 1.0) {
  Fixes out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '%') continue;
    GnssTime t;
    double lat = 0, lon = 0, h = 0;
    std::istringstream ss(line);
    if (line.find('/') != std::string::npos) {
      CalendarTime c;
      char sep1, sep2, sep3, sep4;
      if (!(ss >> c.year >> sep1 >> c.month >> sep2 >> c.day >> c.hour >> sep3 >> c.minute >>
            sep4 >> c.second)) {
        continue;
      }
      t = from_calendar(c, TimeSystem::kGpst);
    } else {
      int week = 0;
      double tow = 0;
      if (!(ss >> week >> tow)) continue;
      t = GnssTime::from_week_tow(week, tow);
    }
    if (!(ss >> lat >> lon >> h)) continue;
    out[std::llround(t.ns * 1e-9 * key_per_s)] =
        geo::llh_to_ecef(Eigen::Vector3d(lat * kDeg, lon * kDeg, h));
  }
  return out;
}

// Runs rnx2rtkp (single point, the given systems) on the loaded observation text; empty when
// it fails.
Fixes run_rtklib(const Dataset& run, const std::string& sys, const std::vector<std::string>& navs,
                 double key_per_s) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("canyon_spp_rtklib_" + std::to_string(::getpid()) + sys);
  std::filesystem::create_directories(dir);
  const std::string obs_path = (dir / "rover.obs").string();
  const std::string pos_path = (dir / "rtklib.pos").string();
  {
    std::ofstream f(obs_path, std::ios::binary);
    f << run.obs_text;
  }
  std::string cmd = "/usr/bin/rnx2rtkp -p 0 -sys " + sys + " -o " + pos_path + " " + obs_path;
  for (const std::string& n : navs) cmd += " " + testing::shared_data(n);
  cmd += " > /dev/null 2>&1";
  Fixes out;
  if (std::system(cmd.c_str()) == 0) out = read_rtklib_pos(pos_path, key_per_s);
  std::filesystem::remove_all(dir);
  return out;
}

TEST(SppUrbanNavTest, Tst2019BeatsRtklibOnItsOwnEpochs) {
  CANYON_REQUIRE_SHARED(kTstObs);
  const char* rnx2rtkp = "/usr/bin/rnx2rtkp";
  if (!std::filesystem::exists(rnx2rtkp)) GTEST_SKIP() << "rnx2rtkp not installed";
  Dataset run;
  ASSERT_TRUE(load(kTstObs, {kTstGps, kTstBds}, &run));
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("canyon_spp_rtklib_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string obs_path = (dir / "rover.obs").string();
  const std::string pos_path = (dir / "rtklib.pos").string();
  {
    std::ofstream f(obs_path, std::ios::binary);
    f << run.obs_text;
  }
  const std::string cmd = std::string(rnx2rtkp) + " -p 0 -sys G,C -o " + pos_path + " " + obs_path +
                          " " + testing::shared_data(kTstGps) + " " +
                          testing::shared_data(kTstBds) + " > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const Fixes rtklib = read_rtklib_pos(pos_path);
  std::filesystem::remove_all(dir);
  ASSERT_FALSE(rtklib.empty());
  const Fixes truth = read_week_tow_truth(testing::shared_data(kTstTruth));
  const Fixes ours = solve_all(run, gps_bds_options(), 1.0);
  const Stats r = evaluate(truth, rtklib);
  const Stats o = evaluate(truth, ours, &rtklib);
  const Stats ob =
      evaluate(truth, solve_all(run, without_motion_prior(gps_bds_options()), 1.0), &rtklib);
  print("rtklib rnx2rtkp -p 0 -sys G,C", r);
  print("before: canyon on rtklib's epochs", ob);
  print("canyon on rtklib's epochs", o);
  std::printf("  ratio canyon/rtklib 2D mean: %.3f (before %.3f)\n", o.mean_2d_m / r.mean_2d_m,
              ob.mean_2d_m / r.mean_2d_m);
  EXPECT_EQ(o.solved, o.truth_epochs);
  EXPECT_LE(o.mean_2d_m, 0.8 * r.mean_2d_m);
}

TEST(SppUrbanNavTest, BerlinPotsdamerPlatzGpsGlonass) {
  constexpr const char* kObs = "smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz.obs.gz";
  constexpr const char* kGt = "smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz_GT.txt.gz";
  CANYON_REQUIRE_SHARED(kObs);
  Dataset run;
  ASSERT_TRUE(load(kObs,
                   {"smartloc_berlin_potsdamer_platz/brdc1580.16n",
                    "smartloc_berlin_potsdamer_platz/brdc1580.16g"},
                   &run));
  ASSERT_FALSE(run.obs.epochs.empty());
  // smartLoc GT: "point3 t x y z ..." with t in seconds from the first observation epoch; keys
  // are tenths of a second (the receiver runs at ~5 Hz on .0/.2/.4/.7 s tags).
  Result<std::string> gt_text = read_file(testing::shared_data(kGt));
  ASSERT_TRUE(gt_text.ok());
  const double t0_s = run.obs.epochs.front().t.ns * 1e-9;
  Fixes truth;
  std::istringstream in(*gt_text);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    std::string tag;
    double t = 0, x = 0, y = 0, z = 0;
    if (!(ss >> tag >> t >> x >> y >> z) || tag != "point3") continue;
    truth[std::llround((t0_s + t) * 10.0)] = Eigen::Vector3d(x, y, z);
  }
  ASSERT_GT(truth.size(), 1000u);
  // The time base was checked against the dataset's own Input file: its pseudorange3 satellite
  // positions at t = 0 match the broadcast G12 position at the first RINEX epoch to ~1 m (0.4 ms
  // of satellite motion), while +-0.5 s is 1.4 km off; so t = 0 is the first observation epoch.
  SppOptions o;  // GPS + GLONASS (the file has nothing else usable; SBAS is not ranged)
  RunInfo info, info_before;
  const Fixes ours = solve_all(run, o, 10.0, &info);
  const Stats s = evaluate(truth, ours);
  const Fixes before = solve_all(run, without_motion_prior(o), 10.0, &info_before);
  print("berlin before (no motion prior)", evaluate(truth, before));
  print("berlin canyon wls (G+R)", s);
  print("berlin before (no prior/cov terms)", honesty(truth, before, info_before));
  print("berlin canyon wls", honesty(truth, ours, info));
  SppOptions plain = o;
  plain.robust_loss = RobustLoss::kNone;
  plain.fde = false;
  print("berlin canyon plain WLS (reference)", evaluate(truth, solve_all(run, plain, 10.0)));
  EXPECT_GE(s.availability(), 0.99);
  if (!std::filesystem::exists("/usr/bin/rnx2rtkp")) GTEST_SKIP() << "rnx2rtkp not installed";
  const Fixes rtklib = run_rtklib(run, "G,R",
                                  {"smartloc_berlin_potsdamer_platz/brdc1580.16n",
                                   "smartloc_berlin_potsdamer_platz/brdc1580.16g"},
                                  10.0);
  ASSERT_FALSE(rtklib.empty());
  const Stats r = evaluate(truth, rtklib);
  const Stats on = evaluate(truth, ours, &rtklib);
  print("berlin rtklib rnx2rtkp -p 0 -sys G,R", r);
  print("berlin canyon on rtklib's epochs", on);
  const Stats on_before = evaluate(truth, before, &rtklib);
  std::printf("  ratio canyon/rtklib 2D mean: %.3f (before %.3f)\n", on.mean_2d_m / r.mean_2d_m,
              on_before.mean_2d_m / r.mean_2d_m);
  EXPECT_EQ(on.solved, on.truth_epochs);
  EXPECT_LE(on.mean_2d_m, r.mean_2d_m);
}

TEST(SppUrbanNavTest, HkStaticF9pMultiGnss) {
  constexpr const char* kObs = "hk_20200603_tst_static_f9p/2020_06_03_TST_03.obs.gz";
  CANYON_REQUIRE_SHARED(kObs);
  std::vector<std::string> navs;
  for (const char* hour : {"c", "d"}) {
    for (const char* ext : {"20n", "20g", "20l", "20b"}) {
      navs.push_back(std::string("hk_20200603_tst_static_f9p/hksc155") + hour + "." + ext);
    }
  }
  Dataset run;
  ASSERT_TRUE(load(kObs, navs, &run));
  // groundTruth_TST.csv rows are "tow,tow,lat,lon,h" with one static point.
  const Eigen::Vector3d point =
      geo::llh_to_ecef(Eigen::Vector3d(22.299915404 * kDeg, 114.177707462 * kDeg, 4.89));
  Fixes truth;
  for (const ObsEpoch& e : run.obs.epochs) truth[std::llround(e.t.ns * 1e-9)] = point;
  SppOptions o;
  RunInfo info;
  const Fixes ours = solve_all(run, o, 1.0, &info);
  const Stats s = evaluate(truth, ours);
  print("hk static f9p before (no motion prior)",
        evaluate(truth, solve_all(run, without_motion_prior(o), 1.0)));
  print("hk static f9p canyon wls (G+R+E+C)", s);
  print("hk static f9p canyon wls", honesty(truth, ours, info));
  SppOptions plain = o;
  plain.robust_loss = RobustLoss::kNone;
  plain.fde = false;
  print("hk static f9p plain WLS (reference)", evaluate(truth, solve_all(run, plain, 1.0)));
  EXPECT_GE(s.availability(), 0.99);
  EXPECT_LE(s.mean_2d_m, 15.0);
  EXPECT_LE(s.mean_2d_m, 2.5);  // 1.79 m: the prior must not drag a static receiver around
}

}  // namespace
}  // namespace canyon
