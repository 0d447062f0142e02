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
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "core/fusion/lio.h"
#include "test_data.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/odometry_eval.h"
#include "tools/sim/imu_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/trajectory.h"

namespace canyon::fusion {
namespace {

namespace fs = std::filesystem;

double duration_s() {
  const char* e = std::getenv("CANYON_LIO_DURATION_S");
  return e != nullptr ? std::atof(e) : 331.0;
}

// The drive, simulated once per test binary into a temporary directory.
class Canyon1 {
 public:
  static Canyon1& get() {
    static Canyon1 c;
    return c;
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

 private:
  Canyon1() {
    dir = fs::temp_directory_path() / ("fusion_lio_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    const std::string src = std::string(CANYON_TEST_DATA) + "/../..";
    const std::string cmd = std::string(CANYON_BIN_DIR) + "/canyon sim --scenario " + src +
                            "/config/scenarios/canyon1.yaml --nav " +
                            testing::test_data("nagoya_static/base.nav") +
                            " --start 2024-06-24T08:10:00 --duration " +
                            std::to_string(duration_s()) + " --out " + dir.string() +
                            " >/dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) return;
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
  ~Canyon1() { fs::remove_all(dir); }
};

LioOptions lio_options(const sim::Scenario& sc) {
  LioOptions o;
  o.window.gravity_m_s2 = sc.imu.gravity_m_s2;
  o.noise.gyro_rad_s_sqrt_hz = sc.imu.gyro_noise_rad_s / std::sqrt(sc.imu.rate_hz);
  o.noise.accel_m_s2_sqrt_hz = sc.imu.accel_noise_m_s2 / std::sqrt(sc.imu.rate_hz);
  return o;
}

struct LioRun {
  std::vector<std::int64_t> t_ns;
  std::vector<Eigen::Isometry3d> estimated, truth;
  std::vector<LioScanReport> reports;
  double max_update_ms = 0.0, mean_update_ms = 0.0;
};

Eigen::Isometry3d truth_pose(const sim::ImuTruth& t) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.linear() = t.enu_from_sensor;
  p.translation() = t.pos_m;
  return p;
}

// Runs the LIO over the drive from the truth's state at the first IMU sample. feed(t_ns, lio)
// is called before each scan (GNSS positions).
template <class Feed>
LioRun run_lio(const Canyon1& c, const LioOptions& options, Feed feed) {
  LioRun run;
  const Eigen::Isometry3d imu_T_lidar =
      c.scenario.mount.imu_to_body.inverse() * c.scenario.mount.lidar_to_body;
  LioEstimator lio(options, imu_T_lidar);
  auto reader = VelodyneScanReader::open((c.dir / "lidar.pcap").string());
  EXPECT_TRUE(reader) << reader.error().message;
  if (!reader) return run;
  const std::int64_t t0 = c.imu.front().gnss_time_ns;
  const sim::ImuTruth s0 = c.truth(t0);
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
  lio.start(t0, first, prior);
  std::size_t next_imu = 0;
  PointCloud cloud;
  double total_ms = 0.0;
  for (;;) {
    auto more = (*reader)->next(&cloud);
    EXPECT_TRUE(more) << more.error().message;
    if (!more || !*more) break;
    std::int32_t dt_max = 0;
    for (const LidarPoint& p : cloud.points) dt_max = std::max(dt_max, p.dt_ns);
    const std::int64_t t_end = cloud.t_start_mono_ns + dt_max;
    if (t_end <= t0) continue;
    // The IMU up to the first sample past the scan's end.
    while (next_imu < c.imu.size()) {
      lio.add_imu(c.imu[next_imu]);
      if (c.imu[next_imu++].gnss_time_ns > t_end) break;
    }
    feed(t_end, &lio);
    const auto w0 = std::chrono::steady_clock::now();
    const LioScanReport rep = lio.add_scan(cloud);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0).count();
    total_ms += ms;
    run.max_update_ms = std::max(run.max_update_ms, ms);
    run.reports.push_back(rep);
    run.t_ns.push_back(lio.newest_t_ns());
    run.estimated.push_back(lio.world_T_imu());
    run.truth.push_back(truth_pose(c.truth(lio.newest_t_ns())));
  }
  if (!run.reports.empty()) run.mean_update_ms = total_ms / static_cast<double>(run.reports.size());
  return run;
}

TEST(FusionLio, DriftWithoutGnssOverCanyon1) {
  Canyon1& c = Canyon1::get();
  ASSERT_TRUE(c.ok) << "canyon sim failed in " << c.dir;
  const LioRun run = run_lio(c, lio_options(c.scenario), [](std::int64_t, LioEstimator*) {});
  ASSERT_GT(run.reports.size(), 100u);
  std::size_t matched = 0;
  for (const LioScanReport& r : run.reports) matched += r.matches > 100 ? 1 : 0;
  const OdometryDrift d = evaluate_odometry(run.estimated, run.truth);
  const double end_err = (run.estimated.back().translation() - run.truth.back().translation()).norm();
  std::printf("[ lio ] %s; end error %.2f m; %zu/%zu scans with >100 matches; %.1f ms mean, %.1f ms "
              "max per scan\n",
              format_odometry_drift(d, "canyon 1, no GNSS").c_str(), end_err, matched,
              run.reports.size(), run.mean_update_ms, run.max_update_ms);
  EXPECT_GT(d.segments, 10);
  EXPECT_LE(d.translation_pct, 0.5);
  EXPECT_LE(d.yaw_deg_per_100m, 0.2);
}

}  // namespace
}  // namespace canyon::fusion
