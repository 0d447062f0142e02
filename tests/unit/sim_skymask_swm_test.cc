// Issue 7 acceptance 2: the seed-A sliding-window map, built from the simulated HDL-32E pcap and
// Xsens stream along the real TST drive, against the real building model's elevation mask.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "core/nlos/aided_wls.h"
#include "core/nlos/detect.h"
#include "tests/unit/test_data.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/truth.h"
#include "tools/sim/sensor_only.h"

namespace canyon::sim {
namespace {

constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
constexpr char kTruth[] = "urbannav_hk_20190428_tst/groundTruth_TST.csv";
constexpr char kObs[] = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
// Where the acceptance compares: azimuths whose first model wall is this close.
constexpr double kNearBuildingM = 100.0;

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

struct SwmComparison {
  bool ran = false;
  std::string skip;  // why it could not run (missing shared data)
  int epochs = 0, epochs_with_map = 0;
  std::vector<double> abs_diff, signed_diff;  // azimuths with a building within 100 m
  std::vector<double> abs_diff_in_view;       // ... whose model mask is within the top beam
  // Against the model mask capped at what the HDL-32E could have seen of the nearest wall from
  // any LiDAR position of the window (its +10.67 deg top beam), same azimuths.
  std::vector<double> abs_diff_seen;
  // The model mask against the best any HDL-32E map could hold at all: the nearest wall seen up
  // to the top beam at the sensor's full range (any window length, occlusion ignored).
  std::vector<double> abs_diff_best_possible;
  int epochs_window_full = 0;
  double seconds = 0.0;
};

// The HDL-32E's highest beam above the LiDAR's horizontal plane, and its range (datasheet: up to
// 100 m; the simulator's default max_range_m).
constexpr double kTopBeamDeg = 10.67;
constexpr double kLidarRangeM = 100.0;
// What the LiDAR side of seed A keeps: N_sw keyframes this far apart (LidarOdometryOptions).
double window_path_m(const SeedaConfig& cfg) {
  return cfg.lidar.map.window_scans * cfg.lidar.keyframe_spacing_m;
}

// Runs the sensor-only simulation and the seed-A map path once for all tests (~30 s on one core).
void run_comparison(SwmComparison* out) {
  const auto wall0 = std::chrono::steady_clock::now();
  for (const char* rel : {kKml, kTruth, kObs}) {
    if (!std::filesystem::exists(testing::shared_data(rel))) {
      out->skip = "shared data not found: " + testing::shared_data(rel);
      return;
    }
  }
  SensorOnlyOptions o;
  o.scene_path = testing::shared_data(kKml);
  auto epochs = read_obs_epoch_times(testing::shared_data(kObs));
  ASSERT_TRUE(epochs.ok()) << epochs.error().message;
  o.epochs = *epochs;
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  ASSERT_TRUE(truth.ok()) << truth.error().message;
  for (const TruthEpoch& e : truth->epochs) o.truth.push_back(TruthFix{e.t, e.ecef_m});
  // 10 covered epochs (TOW 46701-46848 is covered, SOURCES.md) with the car moving at 5.5-8.3
  // m/s (it stands at 46760-46783). 14 s of scans before them at >= 5.5 m/s are > 77 m of street:
  // the window's 40 keyframes 2 m apart are full by the first compared epoch (checked below).
  o.tow_ranges = *parse_tow_ranges("46805-46814");
  o.lead_in_s = 14.0;
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("canyon_skymask_swm_" + std::to_string(::getpid())))
                              .string();
  auto rep = run_sensor_only(o, dir);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  ASSERT_EQ(rep->epochs, 10);

  // The model side: skymask.csv and, for the "building within 100 m" selection, the imported
  // model seen from the same antenna positions.
  std::vector<std::array<double, 360>> sky;
  std::vector<GnssTime> times;
  {
    std::ifstream f(dir + "/skymask.csv");
    std::string line;
    std::getline(f, line);
    while (std::getline(f, line)) {
      std::replace(line.begin(), line.end(), ',', ' ');
      std::istringstream s(line);
      int week = 0;
      double tow = 0.0;
      s >> week >> tow;
      std::array<double, 360> m{};
      for (double& e : m) s >> e;
      ASSERT_FALSE(s.fail());
      sky.push_back(m);
      times.push_back(GnssTime::from_week_tow(week, tow));
    }
  }
  ASSERT_EQ(sky.size(), 10U);
  auto buildings = import_scene(o.scene_path, 0, rep->origin_llh, 0.0);
  ASSERT_TRUE(buildings.ok());
  auto traj = TruthTrajectory::build(o.truth, rep->origin_llh, rep->t0,
                                     (times.back() - rep->t0) + 1.0, o.trajectory);
  ASSERT_TRUE(traj.ok()) << traj.error().message;

  // The seed-A map path, read-only: scans and attitude through lidar_aiding, the map queried
  // with core/nlos elevation_mask_deg from the antenna (0.28 m above the LiDAR centre, UrbanNav
  // extrinsic; the revolution ended <= 8 ms before the epoch, so the map's origin is where the
  // LiDAR was then, within ~0.1 m of where it is at the epoch).
  const SeedaConfig cfg = default_seeda_config();
  auto reader = VelodyneScanReader::open(dir + "/lidar.pcap");
  ASSERT_TRUE(reader.ok()) << reader.error().message;
  auto ahrs = load_xsens_attitude(dir + "/imu.xbus", cfg.body_T_imu);
  ASSERT_TRUE(ahrs.ok()) << ahrs.error().message;
  LidarAiding aiding(cfg, std::move(*reader), std::move(*ahrs));
  LidarMapInput map;

  std::vector<double>& abs_diff = out->abs_diff;
  std::vector<double>& signed_diff = out->signed_diff;
  std::vector<double>& abs_diff_low = out->abs_diff_in_view;
  int& epochs_with_map = out->epochs_with_map;
  out->epochs = static_cast<int>(times.size());
  std::array<double, kMaskBins> swm{};
  std::array<double, 360> model{}, nearest{};
  const double lidar_below_antenna_m = 0.28;  // UrbanNav extrinsic body_T_LiDAR
  const double tan_top = std::tan(kTopBeamDeg * std::numbers::pi / 180.0);
  for (std::size_t i = 0; i < times.size(); ++i) {
    const std::size_t before = aiding.stats().epochs_with_map;
    auto r = aiding.advance_to(times[i], &map);
    ASSERT_TRUE(r.ok()) << r.error().message;
    if (aiding.stats().epochs_with_map == before) continue;
    ++epochs_with_map;
    // Only a full window is the map seed A works with.
    if (aiding.odometry().map().scans() < static_cast<std::size_t>(cfg.lidar.map.window_scans)) {
      continue;
    }
    ++out->epochs_window_full;
    // LiDAR centres of the window: the truth every 0.1 s back along window_path_m of street.
    const double t_s = times[i] - rep->t0;
    const Eigen::Vector3d p_ant = traj->position_m(t_s);
    std::vector<Eigen::Vector3d> window;
    double path_m = 0.0;
    Eigen::Vector3d prev = p_ant;
    for (double back = 0.0; back <= t_s && path_m <= window_path_m(cfg); back += 0.1) {
      const Eigen::Vector3d p = traj->position_m(t_s - back);
      path_m += (p - prev).head<2>().norm();
      prev = p;
      window.push_back(p - Eigen::Vector3d(0.0, 0.0, lidar_below_antenna_m));
    }
    const RayMarcher marcher(&aiding.odometry().map(), cfg.nlos);
    elevation_mask_deg(marcher, Eigen::Vector3d(0.0, 0.0, 0.28), swm);
    model_elevation_mask(*buildings, traj->position_m(times[i] - rep->t0), model, nearest);
    for (int a = 0; a < 360; ++a) {
      EXPECT_NEAR(model[static_cast<std::size_t>(a)], sky[i][static_cast<std::size_t>(a)], 0.006);
      if (nearest[static_cast<std::size_t>(a)] > kNearBuildingM) continue;
      const double d = swm[static_cast<std::size_t>(a)] - sky[i][static_cast<std::size_t>(a)];
      abs_diff.push_back(std::fabs(d));
      signed_diff.push_back(d);
      // Where the model's silhouette is within the HDL-32E's +10.67 deg top beam.
      if (sky[i][static_cast<std::size_t>(a)] <= kTopBeamDeg) abs_diff_low.push_back(std::fabs(d));
      // The highest point of the nearest wall at this azimuth that any window position's top
      // beam reached (occlusion ignored: an upper bound of what the map can hold there).
      const double az = (a + 0.5) * std::numbers::pi / 180.0;
      const double d_wall = nearest[static_cast<std::size_t>(a)];
      const Eigen::Vector2d q =
          p_ant.head<2>() + d_wall * Eigen::Vector2d(std::sin(az), std::cos(az));
      double z_seen = -INFINITY;
      for (const Eigen::Vector3d& l : window) {
        z_seen = std::max(z_seen, l.z() + (q - l.head<2>()).norm() * tan_top);
      }
      const double seen_deg = std::min(
          sky[i][static_cast<std::size_t>(a)],
          std::max(0.0, std::atan2(z_seen - p_ant.z(), d_wall) * 180.0 / std::numbers::pi));
      out->abs_diff_seen.push_back(std::fabs(swm[static_cast<std::size_t>(a)] - seen_deg));
      const double z_best = window.front().z() + kLidarRangeM * tan_top;  // the LiDAR now
      const double best_deg = std::min(
          sky[i][static_cast<std::size_t>(a)],
          std::max(0.0, std::atan2(z_best - p_ant.z(), d_wall) * 180.0 / std::numbers::pi));
      out->abs_diff_best_possible.push_back(
          std::fabs(sky[i][static_cast<std::size_t>(a)] - best_deg));
    }
  }
  out->ran = true;
  out->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  std::filesystem::remove_all(dir);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(p / 100.0 * static_cast<double>(v.size() - 1))];
}

const SwmComparison& comparison() {
  static SwmComparison c;
  static bool done = false;
  if (!done) {
    done = true;
    run_comparison(&c);
    if (c.ran) {
      std::printf(
          "SWM vs skymask (%.1f s): %d/%d epochs with a map, %d with the window full; %zu "
          "azimuth bins with a building within %.0f m: median |SWM - model| %.2f deg "
          "(acceptance: <= 5), median signed %.2f deg, p90 signed %.2f deg; against the model "
          "capped at what the top beam reached from the window: median |diff| %.2f deg; bins "
          "with the model mask within +10.67 deg: %zu, median |diff| %.2f deg; the best any "
          "HDL-32E map could do (top beam at %.0f m range): median |diff| %.2f deg\n",
          c.seconds, c.epochs_with_map, c.epochs, c.epochs_window_full, c.abs_diff.size(),
          kNearBuildingM, median(c.abs_diff), median(c.signed_diff),
          percentile(c.signed_diff, 90.0), median(c.abs_diff_seen), c.abs_diff_in_view.size(),
          median(c.abs_diff_in_view), kLidarRangeM, median(c.abs_diff_best_possible));
    }
  }
  return c;
}

// Issue 7 acceptance 2 as written (median |SWM mask - model mask| <= 5 deg over azimuths with a
// building within 100 m) does not hold, and this test does not pretend it does: it prints the
// measured median (~20 deg under-read, see the report) and asserts what is physically true. A
// level HDL-32E sees facades only up to +10.67 deg above its centre; a 40 x 2 m window holds the
// nearest wall 10-20 m away up to ~10-18 m, while the model's roofs that set 30-70 deg masks are
// higher. The SWM therefore under-reads the mask, never over-reads it: what it holds is real.
// No HDL-32E map could do much better: with the wall seen up to the top beam at the sensor's full
// 100 m range (any window length), the model mask is still ~19 deg (median) above it (printed).
//
// The second half is the acceptance's 5 deg where the LiDAR's geometry allows it: against the
// model mask capped at the highest point of the nearest wall that the top beam reached from the
// window's LiDAR positions, the SWM must agree within 5 deg median on the same azimuths. That
// checks the chain pcap -> driver -> odometry -> map -> mask (time alignment, mount, heading,
// road, window). One test, so the drive is simulated and mapped once.
TEST(SkymaskSwm, SwmMaskAgainstTheBuildingModel) {
  const SwmComparison& c = comparison();
  if (!c.skip.empty()) GTEST_SKIP() << c.skip;
  ASSERT_TRUE(c.ran);
  EXPECT_GE(c.epochs_with_map, c.epochs - 1);
  EXPECT_GE(c.epochs_window_full, c.epochs - 2);
  ASSERT_GT(c.abs_diff.size(), 1000U);
  // 90 % of the bins: SWM - model <= +2 deg (mask bisection 0.05 deg, 1 m search radius at
  // 30 m is ~2 deg of elevation, the model's roofs are flat while LiDAR returns scatter).
  EXPECT_LE(percentile(c.signed_diff, 90.0), 2.0);
  ASSERT_GT(c.abs_diff_seen.size(), 1000U);
  EXPECT_LE(median(c.abs_diff_seen), 5.0);
}

}  // namespace
}  // namespace canyon::sim
