// Seed A's LiDAR-inertial odometry (core/fusion/lio.h) on the simulated canyon-1 drive: the
// simulator's HDL-32E pcap and Xsens stream (through the real drivers) into the LIO window,
// scored against the simulator's truth (tools/sim trajectory, independent of core/fusion):
// drift KITTI-style with no GNSS at all, and a 30 s GNSS outage after fixes fed back (claim 4).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include "core/fusion/lio.h"
#include "test_data.h"
#include "text_util.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/odometry_eval.h"
#include "tools/lib/truth.h"
#include "tools/sim/imu_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/sensor_only.h"
#include "tools/sim/trajectory.h"

namespace canyon::fusion {
namespace {

namespace fs = std::filesystem;

// The drive as the scenario has it (3.5 m/s, two stops; CANYON_LIO_DURATION_S shortens it for
// development), or the same streets at 10 m/s without the first stop (a 500 m straight).
enum class Drive { kCanyon1, kCanyon1Fast };

// A drive, simulated once per test binary into a temporary directory.
class Canyon1 {
 public:
  static Canyon1& get(Drive drive) {
    if (drive == Drive::kCanyon1) {
      static Canyon1 slow(Drive::kCanyon1);
      return slow;
    }
    static Canyon1 fast(Drive::kCanyon1Fast);
    return fast;
  }
  bool ok = false;
  fs::path dir;
  sim::Scenario scenario;
  std::unique_ptr<sim::WaypointTrajectory> trajectory;
  std::vector<ImuSample> imu;

  sim::ImuTruth truth(std::int64_t t_ns) const {
    return sim::imu_truth(*trajectory, scenario.mount,
                          static_cast<double>(t_ns - scenario.start.ns) * 1e-9);
  }
  Canyon1(const Canyon1&) = delete;
  Canyon1& operator=(const Canyon1&) = delete;

 private:
  explicit Canyon1(Drive drive) {
    const bool fast = drive == Drive::kCanyon1Fast;
    dir = fs::temp_directory_path() /
          ("fusion_lio_" + std::string(fast ? "fast_" : "") + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    const std::string src = std::string(CANYON_TEST_DATA) + "/../..";
    std::string yaml = testing::slurp(src + "/config/scenarios/canyon1.yaml");
    double duration = 331.0;
    if (fast) {
      yaml = std::regex_replace(yaml, std::regex("speed_m_s: 3\\.5"), "speed_m_s: 10");
      yaml = std::regex_replace(yaml, std::regex(", stop_s: 40"), "");
      duration = 120.0;
    } else if (const char* e = std::getenv("CANYON_LIO_DURATION_S")) {
      duration = std::atof(e);
    }
    {
      std::ofstream f(dir / "drive.yaml");
      f << yaml;
    }
    const std::string cmd = std::string(CANYON_BIN_DIR) + "/canyon sim --scenario " +
                            (dir / "drive.yaml").string() + " --nav " +
                            testing::test_data("nagoya_static/base.nav") +
                            " --start 2024-06-24T08:10:00 --duration " + std::to_string(duration) +
                            " --out " + (dir / "sim").string() + " >/dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) return;
    dir /= "sim";
    auto sc = sim::load_scenario((dir / "scenario.yaml").string(), "/nonexistent-shared-data");
    if (!sc) return;
    scenario = *sc;
    auto traj = sim::WaypointTrajectory::build(scenario.trajectory, scenario.duration_s);
    if (!traj) return;
    trajectory = std::make_unique<sim::WaypointTrajectory>(std::move(*traj));
    auto samples = load_xsens_imu((dir / "imu.xbus").string());
    if (!samples) return;
    imu = std::move(*samples);
    ok = true;
  }
  ~Canyon1() { fs::remove_all(dir.parent_path()); }
};

LioOptions lio_options(const sim::Scenario& sc) {
  LioOptions o;
  o.window.gravity_m_s2 = sc.imu.gravity_m_s2;
  o.window.max_solver_time_s = kNoSolverBudget_s;  // deterministic, loaded or not
  o.noise.gyro_rad_s_sqrt_hz = sc.imu.gyro_noise_rad_s / std::sqrt(sc.imu.rate_hz);
  o.noise.accel_m_s2_sqrt_hz = sc.imu.accel_noise_m_s2 / std::sqrt(sc.imu.rate_hz);
  o.vehicle.imu_T_vehicle = sc.mount.imu_to_body.inverse();  // the simulator's body: the vehicle
  return o;
}

struct LioRun {
  std::vector<std::int64_t> t_ns;
  std::vector<Eigen::Isometry3d> estimated, truth;
  std::vector<Eigen::Matrix3d> cov_m2;
  std::vector<LioScanReport> reports;
  double max_update_ms = 0.0, mean_update_ms = 0.0;
  // The point cloud map at the end of the drive against the scene: every point of the map's
  // slots as placed (estimated LiDAR pose) and where the scene has it (true LiDAR pose; the
  // simulator's points are ray-cast hits on the scene plus 2 cm range noise).
  double pcm_rms_m = 0.0;
  std::size_t pcm_points = 0;
  int segments = 0;
  std::vector<int> segment;  // per scan
};

Eigen::Isometry3d truth_pose(const sim::ImuTruth& t) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.linear() = t.enu_from_sensor;
  p.translation() = t.pos_m;
  return p;
}

// What a run reads: the pcap, the IMU samples, the truth and the extrinsics.
struct DriveData {
  fs::path pcap;
  const std::vector<ImuSample>* imu = nullptr;
  std::function<sim::ImuTruth(std::int64_t)> truth;
  Eigen::Isometry3d imu_T_lidar = Eigen::Isometry3d::Identity();
};

DriveData data_of(const Canyon1& c) {
  return DriveData{c.dir / "lidar.pcap", &c.imu, [&c](std::int64_t t) { return c.truth(t); },
                   c.scenario.mount.imu_to_body.inverse() * c.scenario.mount.lidar_to_body};
}

// Runs the LIO over the drive, started from the truth's state at the first scan's first point;
// a gap of more than 0.5 s in the scans starts a new segment (a new LIO from the truth there).
// feed(t_ns, lio) is called before each scan (GNSS positions).
template <class Feed>
LioRun run_lio(const DriveData& d, const LioOptions& options, Feed feed) {
  LioRun run;
  auto reader = VelodyneScanReader::open(d.pcap.string());
  EXPECT_TRUE(reader) << reader.error().message;
  if (!reader) return run;
  std::unique_ptr<LioEstimator> lio;
  std::int64_t last_end = 0;
  auto start = [&](std::int64_t t0) {
    const sim::ImuTruth s0 = d.truth(t0);
    KeyframeState first;
    for (int i = 0; i < 3; ++i) {
      first.pose[i] = s0.pos_m(i);
      first.motion[i] = s0.vel_m_s(i);
    }
    const Eigen::Quaterniond q0(s0.enu_from_sensor);
    first.pose[3] = q0.x();
    first.pose[4] = q0.y();
    first.pose[5] = q0.z();
    first.pose[6] = q0.w();
    KeyframePrior prior;
    prior.position_m = 0.01;
    prior.attitude_rad = 0.002;
    prior.velocity_m_s = 0.01;
    lio = std::make_unique<LioEstimator>(options, d.imu_T_lidar);
    lio->start(t0, first, prior);
    ++run.segments;
  };
  const std::vector<ImuSample>& imu = *d.imu;
  std::size_t next_imu = 0;
  PointCloud cloud;
  struct Slot {
    Eigen::Isometry3d estimated, truth;
    std::vector<Eigen::Vector3f> points;
  };
  std::deque<Slot> slots;
  double total_ms = 0.0;
  for (;;) {
    auto more = (*reader)->next(&cloud);
    EXPECT_TRUE(more) << more.error().message;
    if (!more || !*more) break;
    const std::int64_t t_end = scan_end_ns(cloud);
    if (cloud.t_start_mono_ns < imu.front().gnss_time_ns) continue;
    if (!lio || cloud.t_start_mono_ns - last_end > 500'000'000) {
      start(cloud.t_start_mono_ns);
      slots.clear();
      while (next_imu < imu.size() && imu[next_imu].gnss_time_ns < cloud.t_start_mono_ns) {
        ++next_imu;
      }
      if (next_imu > 0) --next_imu;  // the sample before the start, for the interpolation
    }
    last_end = t_end;
    lio->add_imu_through(imu, &next_imu, t_end);
    feed(t_end, lio.get());
    const Eigen::Vector3d shift_before = lio->map_shift_total_m();
    const auto w0 = std::chrono::steady_clock::now();
    const LioScanReport rep = lio->add_scan(cloud);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0).count();
    total_ms += ms;
    run.max_update_ms = std::max(run.max_update_ms, ms);
    run.reports.push_back(rep);
    run.segment.push_back(run.segments - 1);
    run.t_ns.push_back(lio->newest_t_ns());
    run.estimated.push_back(lio->world_T_imu());
    run.truth.push_back(truth_pose(d.truth(lio->newest_t_ns())));
    run.cov_m2.push_back(lio->position_cov_m2());
    // A feedback moved the map's slots (the newest scan went in after it).
    const Eigen::Vector3d shift = lio->map_shift_total_m() - shift_before;
    for (Slot& sl : slots) sl.estimated.translation() += shift;
    if (rep.new_map_slot) {
      Eigen::Isometry3d placed = run.estimated.back();
      placed.translation() -= lio->map_offset_m();  // the map frame
      slots.push_back(
          Slot{placed * d.imu_T_lidar, run.truth.back() * d.imu_T_lidar,
               std::vector<Eigen::Vector3f>(lio->last_points().begin(), lio->last_points().end())});
    }
    while (slots.size() > static_cast<std::size_t>(options.map.window_scans)) slots.pop_front();
  }
  if (!lio) return run;
  double sum = 0.0;
  for (const Slot& sl : slots) {
    for (const Eigen::Vector3f& x : sl.points) {
      // Placed in the world: the map frame plus the offset not yet fed back.
      const Eigen::Vector3d placed = sl.estimated * x.cast<double>() + lio->map_offset_m();
      sum += (placed - sl.truth * x.cast<double>()).squaredNorm();
      ++run.pcm_points;
    }
  }
  if (run.pcm_points > 0) run.pcm_rms_m = std::sqrt(sum / static_cast<double>(run.pcm_points));
  if (!run.reports.empty()) run.mean_update_ms = total_ms / static_cast<double>(run.reports.size());
  return run;
}

TEST(FusionLio, DriftWithoutGnssOverCanyon1) {
  Canyon1& c = Canyon1::get(Drive::kCanyon1);
  ASSERT_TRUE(c.ok) << "canyon sim failed in " << c.dir;
  const LioRun run =
      run_lio(data_of(c), lio_options(c.scenario), [](std::int64_t, LioEstimator*) {});
  ASSERT_GT(run.reports.size(), 100u);
  std::size_t matched = 0;
  for (const LioScanReport& r : run.reports) matched += r.matches > 100 ? 1 : 0;
  const OdometryDrift d = evaluate_odometry(run.estimated, run.truth);
  const double end_err =
      (run.estimated.back().translation() - run.truth.back().translation()).norm();
  std::printf(
      "[ lio ] %s; end error %.2f m; %zu/%zu scans with >100 matches; %.1f ms mean, %.1f ms "
      "max per scan; PCM at the end: %.3f m RMS over %zu points\n",
      format_odometry_drift(d, "canyon 1, no GNSS").c_str(), end_err, matched, run.reports.size(),
      run.mean_update_ms, run.max_update_ms, run.pcm_rms_m, run.pcm_points);
  EXPECT_GT(d.segments, 10);
  EXPECT_LE(d.translation_pct, 0.5);
  EXPECT_LE(d.yaw_deg_per_100m, 0.2);
}

// RTK fixes fed back (claim 4) on the fast drive: 1 Hz antenna positions at the simulator's
// truth with 2 cm horizontal / 4 cm vertical noise (what a fixed RTK solution gives), none for
// the 30 s in which the vehicle covers the most ground (the 500 m straight at 10 m/s: a
// tunnel). The LIO dead-reckons through it with the window's covariance plus the map drift
// model; at the end of the drive the PCM is scored against the scene, with and without feedback.
TEST(FusionLio, RtkFeedbackAndA30sOutageAt10MetresPerSecond) {
  Canyon1& c = Canyon1::get(Drive::kCanyon1Fast);
  ASSERT_TRUE(c.ok) << "canyon sim failed in " << c.dir;
  const double outage_s = 30.0;
  double outage_start_s = 0.0, best_m = 0.0;
  for (double t = 2.0; t + outage_s < c.scenario.duration_s - 5.0; t += 1.0) {
    double d = 0.0;
    for (double u = t; u < t + outage_s; u += 0.1) {
      d += (c.trajectory->at(u + 0.1).pos_m - c.trajectory->at(u).pos_m).norm();
    }
    if (d > best_m) {
      best_m = d;
      outage_start_s = t;
    }
  }
  ASSERT_GT(best_m, 280.0) << "no 30 s near 10 m/s in the fast drive";
  LioOptions o = lio_options(c.scenario);
  o.window.newest_covariance = true;
  const double sigma_h = 0.02, sigma_v = 0.04;
  const Eigen::Matrix3d cov =
      Eigen::Vector3d(sigma_h * sigma_h, sigma_h * sigma_h, sigma_v * sigma_v).asDiagonal();
  auto in_outage = [&](std::int64_t t_ns) {
    const double t = static_cast<double>(t_ns - c.scenario.start.ns) * 1e-9;
    return t >= outage_start_s && t < outage_start_s + outage_s;
  };
  auto fixes = [&](bool outage) {
    auto rng = std::make_shared<std::mt19937>(11);
    auto next_ns = std::make_shared<std::int64_t>(c.scenario.start.ns + 1'000'000'000);
    return [&, rng, next_ns, outage](std::int64_t t_end, LioEstimator* lio) {
      std::normal_distribution<double> n(0.0, 1.0);
      for (; *next_ns <= t_end; *next_ns += 1'000'000'000) {
        if (outage && in_outage(*next_ns)) continue;
        // Body = antenna = IMU in canyon 1's mount (lever arm zero).
        const Eigen::Vector3d z =
            c.truth(*next_ns).pos_m +
            Eigen::Vector3d(sigma_h * n(*rng), sigma_h * n(*rng), sigma_v * n(*rng));
        lio->add_position(*next_ns, z, cov);
      }
    };
  };
  const LioRun run = run_lio(data_of(c), o, fixes(true));
  ASSERT_GT(run.reports.size(), 100u);
  int epochs = 0, inside = 0;
  double end_err = 0.0, end_sigma = 0.0, worst_norm = 0.0;
  for (std::size_t i = 0; i < run.t_ns.size(); ++i) {
    if (!in_outage(run.t_ns[i])) continue;
    const Eigen::Vector2d e =
        (run.estimated[i].translation() - run.truth[i].translation()).head<2>();
    const Eigen::Matrix2d cv = run.cov_m2[i].topLeftCorner<2, 2>();
    const double norm = std::sqrt(e.dot(cv.inverse() * e));
    worst_norm = std::max(worst_norm, norm);
    ++epochs;
    inside += norm <= 3.0 ? 1 : 0;
    end_err = e.norm();
    end_sigma = std::sqrt(cv.trace());
  }
  const double contained = 100.0 * inside / std::max(1, epochs);
  std::size_t used = 0, rejected = 0, shifts = 0;
  for (const LioScanReport& r : run.reports) {
    used += static_cast<std::size_t>(r.positions);
    rejected += static_cast<std::size_t>(r.positions_rejected);
    shifts += r.map_shifted ? 1 : 0;
  }
  const LioRun open_loop =
      run_lio(data_of(c), lio_options(c.scenario), [](std::int64_t, LioEstimator*) {});
  std::printf(
      "[ lio outage ] %.0f s without GNSS from %.0f s, %.0f m driven: 2-D error at the end "
      "%.3f m (published 2-D sigma %.2f m); within 3 sigma %.1f %% of %d epochs (worst "
      "%.2f sigma)\n",
      outage_s, outage_start_s, best_m, end_err, end_sigma, contained, epochs, worst_norm);
  std::printf(
      "[ lio feedback ] %zu fixes used, %zu rejected, %zu map shifts; PCM at the end of the "
      "drive %.3f m RMS over %zu points (without feedback %.3f m)\n",
      used, rejected, shifts, run.pcm_rms_m, run.pcm_points, open_loop.pcm_rms_m);
  EXPECT_GT(epochs, 250);
  EXPECT_LE(end_err, 1.5);
  EXPECT_GE(contained, 99.0);
  EXPECT_EQ(rejected, 0u);
  EXPECT_LE(run.pcm_rms_m, 0.3);
  EXPECT_LT(run.pcm_rms_m, open_loop.pcm_rms_m);
}

// The real UrbanNav 2019 TST drive through the PolyU TST model (`canyon sim --scene`, the
// sensor-only mode): the scene's HDL-32E and Xsens along the real ground truth, both segments the
// model covers, each a LIO run from the truth at its start, without GNSS: issue 17's acceptance
// (translation drift <= 0.5 % over 100 m segments, yaw <= 0.2 deg/100 m) on both.
TEST(FusionLio, DriftWithoutGnssOnTheRealTstSceneBothSegments) {
  constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
  constexpr char kTruth[] = "urbannav_hk_20190428_tst/groundTruth_TST.csv";
  constexpr char kObs[] = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  CANYON_REQUIRE_SHARED(kKml);
  CANYON_REQUIRE_SHARED(kTruth);
  CANYON_REQUIRE_SHARED(kObs);
  sim::SensorOnlyOptions o;
  o.scene_path = testing::shared_data(kKml);
  auto epochs = sim::read_obs_epoch_times(testing::shared_data(kObs));
  ASSERT_TRUE(epochs) << epochs.error().message;
  o.epochs = *epochs;
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  ASSERT_TRUE(truth) << truth.error().message;
  for (const TruthEpoch& e : truth->epochs) o.truth.push_back(sim::TruthFix{e.t, e.ecef_m});
  o.tow_ranges = *sim::parse_tow_ranges("46701-46848,47041-47185");
  const fs::path dir = fs::temp_directory_path() / ("fusion_lio_tst_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto rep = sim::run_sensor_only(o, dir.string());
  ASSERT_TRUE(rep) << rep.error().message;
  auto traj =
      sim::TruthTrajectory::build(o.truth, rep->origin_llh, rep->t0, rep->duration_s, o.trajectory);
  ASSERT_TRUE(traj) << traj.error().message;
  auto imu = load_xsens_imu((dir / "imu.xbus").string());
  ASSERT_TRUE(imu) << imu.error().message;
  const GnssTime t0 = rep->t0;
  const DriveData d{dir / "lidar.pcap", &*imu,
                    [&](std::int64_t t) {
                      return sim::imu_truth(*traj, o.mount, static_cast<double>(t - t0.ns) * 1e-9);
                    },
                    o.mount.imu_to_body.inverse() * o.mount.lidar_to_body};
  LioOptions lo;
  lo.window.max_solver_time_s = kNoSolverBudget_s;
  lo.window.gravity_m_s2 = o.imu.gravity_m_s2;
  lo.noise.gyro_rad_s_sqrt_hz = o.imu.gyro_noise_rad_s / std::sqrt(o.imu.rate_hz);
  lo.noise.accel_m_s2_sqrt_hz = o.imu.accel_noise_m_s2 / std::sqrt(o.imu.rate_hz);
  lo.vehicle.imu_T_vehicle = o.mount.imu_to_body.inverse();
  const LioRun run = run_lio(d, lo, [](std::int64_t, LioEstimator*) {});
  fs::remove_all(dir);
  ASSERT_EQ(run.segments, 2);
  for (int seg = 0; seg < run.segments; ++seg) {
    std::vector<Eigen::Isometry3d> est, tru;
    for (std::size_t i = 0; i < run.segment.size(); ++i) {
      if (run.segment[i] != seg) continue;
      est.push_back(run.estimated[i]);
      tru.push_back(run.truth[i]);
    }
    const OdometryDrift dr = evaluate_odometry(est, tru);
    const double end_err = (est.back().translation() - tru.back().translation()).norm();
    std::printf("[ lio tst ] %s; end error %.2f m over %zu scans\n",
                format_odometry_drift(dr, "TST segment " + std::to_string(seg + 1)).c_str(),
                end_err, est.size());
    EXPECT_GT(dr.segments, 5) << "segment " << seg + 1;
    // The acceptance in 3-D: the scene's vehicle pitches with the road (TruthTrajectory) and
    // its road is one static ground through the truth's heights (TruthGround). With the level
    // road moving with the car and a level vehicle (before session 32) the same ground sat at
    // another height in every scan: 3-D 0.50 % / 1.06 % (horizontal 0.020 % / 0.308 %).
    // Segment 2 crosses open stretches where the model has no buildings (0-40 wall matches a
    // scan for ~20 s): there the vehicle's non-holonomic constraint keeps the IMU's velocity on
    // its heading (without it 10.8 %, 1.51 deg/100 m).
    EXPECT_LE(dr.translation_pct, 0.5) << "segment " << seg + 1;
    EXPECT_LE(dr.horizontal_pct, 0.5) << "segment " << seg + 1;
    EXPECT_LE(dr.yaw_deg_per_100m, 0.2) << "segment " << seg + 1;
  }
}

}  // namespace
}  // namespace canyon::fusion
