// Reach ceiling of `canyon nlos-eval --reach`: facade entry heights and reach decisions derived by
// hand in a one-street scene, the scoring of hand-made labels/sat log/truth, and a short canyon1
// sim run whose labelled NLOS rays must all find the blocker the simulator labelled them by.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

#include "core/geo/geodesy.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/lib/nlos_eval.h"
#include "tools/lib/truth.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kSky = std::numeric_limits<double>::infinity();

// One east-west street 20 m wide: a 40 m block north of it (facade y = 10), a 6 m block south of
// it (facade y = -10), both from x = 0 to 100; one bus eastbound along y = -3 at 10 m/s, its
// centre at x = 10 t (2.5 m wide: sides y = -1.75 and -4.25, 11 m long, 4.4 m high).
sim::Scenario street() {
  sim::Scenario sc;
  sc.lat0_rad = 22.3 * kDeg;
  sc.lon0_rad = 114.17 * kDeg;
  sc.h0_m = 4.0;
  sc.start = GnssTime::from_week_tow(2051, 45900.0);
  sim::Building north;
  north.footprint_m = {{0, 10}, {100, 10}, {100, 30}, {0, 30}};
  north.height_m = 40.0;
  sim::Building south;
  south.footprint_m = {{0, -30}, {100, -30}, {100, -10}, {0, -10}};
  south.height_m = 6.0;
  sc.buildings = {north, south};
  sim::BusLane lane;
  lane.from_m = {0, -3};
  lane.to_m = {1000, -3};
  lane.speed_m_s = 10.0;
  lane.count = 1;
  lane.offset_m = 0.0;
  sc.bus_lanes = {lane};
  // UrbanNav body_T_LiDAR: the LiDAR 0.28 m below the antenna; factory HDL-32E table, 100 m.
  sc.mount.lidar_to_body.translation() = Eigen::Vector3d(0, 0, -0.28);
  sc.lidar.max_range_m = 100.0;
  return sc;
}

Eigen::Vector3d sky(double az_deg, double el_deg) {
  return Eigen::Vector3d(std::cos(el_deg * kDeg) * std::sin(az_deg * kDeg),
                         std::cos(el_deg * kDeg) * std::cos(az_deg * kDeg),
                         std::sin(el_deg * kDeg));
}

const Eigen::Vector3d kAntenna(50.0, 0.0, 1.9);

ReachOptions hdl32e() {
  auto o = reach_options_from_scenario(street(), ReachOptions{});
  EXPECT_TRUE(o) << o.error().message;
  return o ? *o : ReachOptions{};
}

TEST(SimReachBound, OptionsComeFromTheScenarioLidar) {
  const ReachOptions o = hdl32e();
  // HDL-32E User's Manual: vertical angles -30.67 .. +10.67 deg.
  EXPECT_DOUBLE_EQ(o.top_beam_deg, 10.67);
  EXPECT_DOUBLE_EQ(o.range_m, 100.0);
  EXPECT_DOUBLE_EQ(o.lidar_below_antenna_m, 0.28);
  EXPECT_DOUBLE_EQ(o.window_m, 80.0);
  EXPECT_EQ(validate_reach_options(o), "");
  ReachOptions bad = o;
  bad.range_m = -1.0;
  EXPECT_EQ(validate_reach_options(bad), "range_m: -1 outside [0.1, 1000] m");
}

TEST(SimReachBound, FirstFacadeHitAtHandDerivedPoint) {
  const sim::Scene scene(street());
  sim::FacadeHit f;
  // North at 30 deg: the facade y = 10 is 10 m away horizontally, s = 10 / cos 30 along the ray,
  // z = 1.9 + 10 tan 30 = 7.6735 m; wall 0 is the north block's south edge (0,10) -> (100,10).
  ASSERT_TRUE(scene.first_facade_hit(kAntenna, sky(0, 30), kSky, &f));
  EXPECT_NEAR(f.range_m, 10.0 / std::cos(30 * kDeg), 1e-9);
  EXPECT_NEAR(f.point_m.z(), 1.9 + 10.0 * std::tan(30 * kDeg), 1e-9);
  EXPECT_NEAR(f.point_m.y(), 10.0, 1e-9);
  EXPECT_EQ(f.wall_id, 0);
  // North-east at 30 deg: y = 10 after 10 / cos 45 = 14.142 m horizontally, at x = 60.
  ASSERT_TRUE(scene.first_facade_hit(kAntenna, sky(45, 30), kSky, &f));
  EXPECT_NEAR(f.point_m.x(), 60.0, 1e-9);
  EXPECT_NEAR(f.point_m.z(), 1.9 + 10.0 * std::sqrt(2.0) * std::tan(30 * kDeg), 1e-9);
  // North at 76 deg: 1.9 + 10 tan 76 = 42.0 m > 40 m, over the roof.
  EXPECT_FALSE(scene.first_facade_hit(kAntenna, sky(0, 76), kSky, &f));
  // The bus does not hide the facade behind it (t is not even an argument): south at 20 deg
  // meets y = -10 at z = 1.9 + 10 tan 20 = 5.540 m < 6 m.
  ASSERT_TRUE(scene.first_facade_hit(kAntenna, sky(180, 20), kSky, &f));
  EXPECT_NEAR(f.point_m.z(), 1.9 + 10.0 * std::tan(20 * kDeg), 1e-9);
  EXPECT_EQ(f.wall_id, 6);  // south block's north edge (100,-10) -> (0,-10): its third wall
  // A facade beyond max_s is not returned.
  EXPECT_FALSE(scene.first_facade_hit(kAntenna, sky(0, 30), 11.0, &f));
}

TEST(SimReachBound, ReachDecisionsDerivedByHand) {
  const sim::Scene scene(street());
  const ReachOptions o = hdl32e();
  // z_lidar = 1.9 - 0.28 = 1.62 m; tan 10.67 deg = 0.188410. Any window: 1.62 + 100 x 0.188410
  // = 20.461 m. The 80 m window at d = 10 m: 1.62 + hypot(80, 10) x 0.188410 = 16.810 m.
  struct Case {
    double az_deg, el_deg, entry_z_m;
    bool any, window;
  };
  const Case cases[] = {
      {0, 30, 1.9 + 10 * std::tan(30 * kDeg), true, true},    // 7.674 m
      {0, 60, 1.9 + 10 * std::tan(60 * kDeg), true, false},   // 19.221 m: 16.810 < z < 20.461
      {0, 70, 1.9 + 10 * std::tan(70 * kDeg), false, false},  // 29.375 m
  };
  for (const Case& c : cases) {
    const ReachRay r = trace_reach_ray(scene, kAntenna, sky(c.az_deg, c.el_deg), 50.0);
    ASSERT_EQ(r.blocker, ReachBlocker::kFacade) << c.el_deg;
    EXPECT_NEAR(r.entry_height_m, c.entry_z_m, 1e-9);
    EXPECT_NEAR(r.entry_horizontal_m, 10.0, 1e-9);
    EXPECT_FALSE(r.bus_in_front);
    const ReachDecision d = decide_reach(r, kAntenna.z(), o);
    EXPECT_EQ(d.any_window, c.any) << c.el_deg;
    EXPECT_EQ(d.window, c.window) << c.el_deg;
  }
  // The boundary itself, 1 mm either side of 16.810 m and 20.461 m.
  const double tan_top = std::tan(10.67 * kDeg);
  const double z_win = 1.62 + std::hypot(80.0, 10.0) * tan_top, z_any = 1.62 + 100.0 * tan_top;
  EXPECT_NEAR(z_win, 16.810, 5e-4);
  EXPECT_NEAR(z_any, 20.461, 5e-4);
  ReachRay r{ReachBlocker::kFacade, 10.0, z_win - 1e-3, false};
  EXPECT_TRUE(decide_reach(r, 1.9, o).window);
  r.entry_height_m = z_win + 1e-3;
  EXPECT_FALSE(decide_reach(r, 1.9, o).window);
  EXPECT_TRUE(decide_reach(r, 1.9, o).any_window);
  r.entry_height_m = z_any + 1e-3;
  EXPECT_FALSE(decide_reach(r, 1.9, o).any_window);
  // 70 m away, hypot(80, 70) = 106.3 m is beyond the 100 m range: the window ceiling is the
  // range's, 20.461 m, not 1.62 + 106.3 x 0.188410 = 21.648 m.
  r = ReachRay{ReachBlocker::kFacade, 70.0, 21.0, false};
  EXPECT_FALSE(decide_reach(r, 1.9, o).window);
  EXPECT_FALSE(decide_reach(r, 1.9, o).any_window);
  // No facade: a bus or nothing, low enough for any scan.
  EXPECT_TRUE(decide_reach(ReachRay{ReachBlocker::kBus, 0, 0, false}, 1.9, o).window);
  EXPECT_TRUE(decide_reach(ReachRay{ReachBlocker::kNone, 0, 0, false}, 1.9, o).any_window);
}

TEST(SimReachBound, BusesAtTheirEpochPosition) {
  const sim::Scene scene(street());
  // t = 5 s: the bus centre at x = 50, right beside the antenna. South at 20 deg: the bus side
  // y = -1.75 at z = 1.9 + 1.75 tan 20 = 2.54 m < 4.4 m, then the 6 m facade at 5.54 m.
  ReachRay r = trace_reach_ray(scene, kAntenna, sky(180, 20), 5.0);
  EXPECT_EQ(r.blocker, ReachBlocker::kFacade);
  EXPECT_TRUE(r.bus_in_front);
  r = trace_reach_ray(scene, kAntenna, sky(180, 20), 50.0);  // bus at x = 500
  EXPECT_EQ(r.blocker, ReachBlocker::kFacade);
  EXPECT_FALSE(r.bus_in_front);
  // South at 30 deg: over the 6 m block (1.9 + 10 tan 30 = 7.67 m) but into the bus at
  // 1.9 + 1.75 tan 30 = 2.91 m when it is there.
  EXPECT_EQ(trace_reach_ray(scene, kAntenna, sky(180, 30), 5.0).blocker, ReachBlocker::kBus);
  EXPECT_EQ(trace_reach_ray(scene, kAntenna, sky(180, 30), 50.0).blocker, ReachBlocker::kNone);
}

Truth truth_at(const sim::Scenario& sc, const std::vector<double>& t_s) {
  const Eigen::Vector3d origin =
      geo::llh_to_ecef(Eigen::Vector3d(sc.lat0_rad, sc.lon0_rad, sc.h0_m));
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(sc.lat0_rad, sc.lon0_rad);
  Truth truth;
  for (double t : t_s)
    truth.epochs.push_back({sc.start.plus_s(t), origin + r.transpose() * kAntenna});
  return truth;
}

TEST(SimReachBound, ScoresLabelledNlosRows) {
  const sim::Scenario sc = street();
  const sim::Scene scene(sc);
  const std::vector<ScenePoint> truth = truth_in_scene(truth_at(sc, {5.0, 50.0}), sc);
  ASSERT_EQ(truth.size(), 2u);
  EXPECT_NEAR((truth[0].enu_m - kAntenna).norm(), 0.0, 1e-6);
  const std::string labels =
      "week,tow,sat,class,excess_m\n"
      "2051,45905,G01,NLOS,10\n2051,45905,G02,NLOS,10\n2051,45905,G03,NLOS,10\n"
      "2051,45905,G04,NLOS,3\n2051,45905,G05,LOS,\n2051,45905,G06,NLOS,5\n"
      "2051,45950,G04,NLOS,3\n2051,45907,G07,NLOS,3\n";
  // Columns in another order than the solver writes them: found by name.
  const std::string sat_log =
      "week,tow,sat,class,el_deg,az_deg,delay_m\n"
      "2051,45905.000,G01,CNLOS,30,0,9\n"   // facade 7.67 m: both ceilings, detected
      "2051,45905.000,G02,LOS,60,0,\n"      // facade 19.22 m: any window only
      "2051,45905.000,G03,UNKNOWN,70,0,\n"  // facade 29.37 m: neither
      "2051,45905.000,G04,NLOS,30,180,\n"   // the bus only: both, detected
      "2051,45905.000,G05,NLOS,30,0,\n"     // labelled LOS: not counted
      "2051,45905.000,G06,LOS,,,\n"         // no az/el
      "2051,45950.000,G04,LOS,30,180,\n"    // bus gone, nothing: both
      "2051,45907.000,G07,NLOS,30,0,\n";    // no truth epoch
  auto r = evaluate_reach(labels, sat_log, truth, sc, scene, hdl32e());
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->labelled_nlos, 5u);
  EXPECT_EQ(r->detected, 2u);
  EXPECT_EQ(r->reach_any, 4u);
  EXPECT_EQ(r->reach_window, 3u);
  EXPECT_EQ(r->facade, 3u);
  EXPECT_EQ(r->facade_bus_in_front, 0u);
  EXPECT_EQ(r->bus_only, 1u);
  EXPECT_EQ(r->no_blocker, 1u);
  EXPECT_EQ(r->no_direction, 1u);
  EXPECT_EQ(r->no_truth, 1u);
  EXPECT_DOUBLE_EQ(r->recall, 0.4);
  EXPECT_DOUBLE_EQ(r->ceiling_window, 0.6);
  EXPECT_DOUBLE_EQ(r->ceiling_any, 0.8);
  const std::string text = format_reach(*r, hdl32e(), "x");
  EXPECT_NE(text.find("labelled NLOS 5: detected 2 (recall 0.400); ceiling with a 80 m window "
                      "0.600 (3); ceiling with any window 0.800 (4)"),
            std::string::npos)
      << text;
  // A sat log without az/el columns is an error naming the column.
  auto bad = evaluate_reach(labels, "week,tow,sat,class\n", truth, sc, scene, hdl32e());
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("az_deg"), std::string::npos);
}

int run(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// canyon1 for 40 s, CR-WLS with the LiDAR and a sat log, then the command. The simulator labels
// a signal NLOS exactly when Scene::blocked() says a building or a bus cuts its direct ray from
// the true antenna; the solver's az/el are within a fraction of a degree of the true ones, so
// nearly every labelled NLOS ray must find a facade or a bus here (a wrong frame, az/el swap or
// bus time would lose them), the detected count must be the precision/recall scoring's TP, and
// the command must print what the library computes. ~15 s of sim, ~30 s of solve.
TEST(SimReachBound, Canyon1SimRaysFindTheirBlockers) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19n");
  const std::string bin = std::string(CANYON_BIN_DIR) + "/canyon";
  const fs::path dir = fs::temp_directory_path() / ("sim_reach_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const std::string quiet = " >/dev/null 2>&1";
  ASSERT_EQ(run(bin + " sim --preset canyon1 --duration 40 --out " + dir.string() + quiet), 0);
  const std::string sats = (dir / "crwls_sats.csv").string();
  ASSERT_EQ(run(bin + " solve --mode cr-wls --quiet --obs " + (dir / "rover.obs").string() +
                " --nav " + (dir / "nav.rnx").string() + " --lidar " +
                (dir / "lidar.pcap").string() + " --imu " + (dir / "imu.xbus").string() +
                " --out " + (dir / "crwls.pos").string() + " --sat-log " + sats + quiet),
            0);
  const std::string out = (dir / "reach.txt").string();
  ASSERT_EQ(run(bin + " nlos-eval --preset canyon1 --labels " + (dir / "labels.csv").string() +
                " --sat-log " + sats + " > " + out),
            0);

  auto sc = sim::load_scenario((dir / "scenario.yaml").string(), CANYON_SHARED_DATA);
  ASSERT_TRUE(sc) << sc.error().message;
  const sim::Scene scene(*sc);
  auto truth = read_truth_file((dir / "truth.csv").string(), TruthOptions{});
  ASSERT_TRUE(truth) << truth.error().message;
  auto labels = read_file((dir / "labels.csv").string());
  auto log = read_file(sats);
  ASSERT_TRUE(labels && log);
  auto opts = reach_options_from_scenario(*sc, ReachOptions{});
  ASSERT_TRUE(opts);
  auto r = evaluate_reach(*labels, *log, truth_in_scene(*truth, *sc), *sc, scene, *opts);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_GT(r->labelled_nlos, 50u) << format_reach(*r, *opts, "canyon1");
  EXPECT_EQ(r->no_truth, 0u);
  EXPECT_LE(r->no_blocker * 50, r->labelled_nlos) << format_reach(*r, *opts, "canyon1");
  EXPECT_EQ(r->no_direction, 0u);  // CR-WLS has a fix at every epoch of this drive
  auto nl = evaluate_nlos(*labels, *log);
  ASSERT_TRUE(nl) << nl.error().message;
  EXPECT_GT(nl->tp, 0u);
  EXPECT_EQ(r->detected, nl->tp);
  EXPECT_LE(r->reach_window, r->reach_any);
  EXPECT_LT(r->reach_any, r->labelled_nlos);  // the 35 m facades: some entries above 20 m

  std::ifstream in(out);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_NE(text.str().find(format_reach(*r, *opts, sats)), std::string::npos) << text.str();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
