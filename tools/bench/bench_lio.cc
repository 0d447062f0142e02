// LIO update time: the simulated canyon-1 drive (`canyon sim`: HDL-32E pcap and Xsens stream,
// through the real drivers) into seed A's LIO (core/fusion/lio.h: 10 keyframes, IMU + LiDAR
// factors, two association rounds, marginalization, map insert) on one core; prints the time
// per scan (deskew, ground split, downsampling, target grid, matching, both solves, map)
// p50 / p99 / max, the window solves alone, and the drift against the simulator's truth; with
// --plot, an SVG of the LIO's position error against the distance travelled
// (tools/results/lio_canyon1.svg: `bench_lio 331 --plot tools/results/lio_canyon1.svg`).
//
//   bench_lio [seconds=120] [scenario=config/scenarios/canyon1.yaml] [--plot FILE.svg]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/fusion/lio.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/odometry_eval.h"
#include "tools/lib/svg_plot.h"
#include "tools/sim/imu_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/trajectory.h"

namespace {

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size())))];
}

}  // namespace

// NOLINTNEXTLINE(bugprone-exception-escape): a benchmark; std::bad_alloc may end it.
int main(int argc, char** argv) {
  using namespace canyon;
  namespace fs = std::filesystem;
  std::vector<std::string> args;
  std::string plot;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help") {
      std::printf(
          "usage: bench_lio [seconds=120] [scenario=config/scenarios/canyon1.yaml] "
          "[--plot FILE.svg]\n");
      return 0;
    }
    if (a == "--plot" && i + 1 < argc) {
      plot = argv[++i];
    } else {
      args.push_back(a);
    }
  }
  const double seconds = !args.empty() ? std::atof(args[0].c_str()) : 120.0;
  const std::string scenario =
      args.size() > 1 ? args[1] : std::string(CANYON_SOURCE_DIR) + "/config/scenarios/canyon1.yaml";
  const fs::path dir = fs::temp_directory_path() / "bench_lio";
  fs::remove_all(dir);
  const std::string cmd = std::string(CANYON_BIN_DIR) + "/canyon sim --scenario " + scenario +
                          " --nav " + CANYON_SOURCE_DIR + "/tests/data/nagoya_static/base.nav" +
                          " --start 2024-06-24T08:10:00 --duration " + std::to_string(seconds) +
                          " --out " + dir.string() + " >/dev/null 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    std::fprintf(stderr, "bench_lio: %s failed\n", cmd.c_str());
    return 2;
  }
  auto sc = sim::load_scenario((dir / "scenario.yaml").string(), "/nonexistent-shared-data");
  if (!sc) {
    std::fprintf(stderr, "bench_lio: %s\n", sc.error().message.c_str());
    return 2;
  }
  auto traj = sim::WaypointTrajectory::build(sc->trajectory, sc->duration_s);
  auto imu = load_xsens_imu((dir / "imu.xbus").string());
  auto reader = VelodyneScanReader::open((dir / "lidar.pcap").string());
  if (!traj || !imu || !reader) {
    std::fprintf(stderr, "bench_lio: cannot read the simulated drive in %s\n", dir.c_str());
    return 2;
  }
  fusion::LioOptions o;
  o.window.gravity_m_s2 = sc->imu.gravity_m_s2;
  // As canyond and `canyon solve --lio` run it: the newest position's covariance every scan.
  o.window.newest_covariance = true;
  o.noise.gyro_rad_s_sqrt_hz = sc->imu.gyro_noise_rad_s / std::sqrt(sc->imu.rate_hz);
  o.noise.accel_m_s2_sqrt_hz = sc->imu.accel_noise_m_s2 / std::sqrt(sc->imu.rate_hz);
  o.vehicle.imu_T_vehicle = sc->mount.imu_to_body.inverse();
  const Eigen::Isometry3d imu_T_lidar = sc->mount.imu_to_body.inverse() * sc->mount.lidar_to_body;
  fusion::LioEstimator lio(o, imu_T_lidar);
  auto truth = [&](std::int64_t t_ns) {
    const sim::ImuTruth t =
        sim::imu_truth(*traj, sc->mount, static_cast<double>(t_ns - sc->start.ns) * 1e-9);
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.linear() = t.enu_from_sensor;
    p.translation() = t.pos_m;
    return p;
  };
  const std::int64_t t0 = imu->front().gnss_time_ns;
  {
    const Eigen::Isometry3d p0 = truth(t0);
    const sim::ImuTruth s0 =
        sim::imu_truth(*traj, sc->mount, static_cast<double>(t0 - sc->start.ns) * 1e-9);
    fusion::KeyframeState first;
    const Eigen::Quaterniond q(p0.linear());
    for (int i = 0; i < 3; ++i) {
      first.pose[i] = p0.translation()(i);
      first.motion[i] = s0.vel_m_s(i);
    }
    first.pose[3] = q.x();
    first.pose[4] = q.y();
    first.pose[5] = q.z();
    first.pose[6] = q.w();
    fusion::KeyframePrior prior;
    prior.position_m = 0.01;
    prior.attitude_rad = 0.002;
    prior.velocity_m_s = 0.01;
    lio.start(t0, first, prior);
  }
  std::vector<double> update_ms, solve_ms;
  std::vector<Eigen::Isometry3d> est, tru;
  std::size_t next = 0;
  PointCloud cloud;
  for (;;) {
    auto more = (*reader)->next(&cloud);
    if (!more || !*more) break;
    const std::int64_t t_end = scan_end_ns(cloud);
    if (t_end <= t0) continue;
    lio.add_imu_through(*imu, &next, t_end);
    const auto w0 = std::chrono::steady_clock::now();
    const fusion::LioScanReport rep = lio.add_scan(cloud);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0).count();
    if (lio.window().size() >= o.window.max_keyframes) {
      update_ms.push_back(ms);
      solve_ms.push_back(rep.solve.solver_time_s * 1e3);
    }
    est.push_back(lio.world_T_imu());
    tru.push_back(truth(lio.newest_t_ns()));
  }
  fs::remove_all(dir);
  const OdometryDrift d = evaluate_odometry(est, tru);
  std::printf(
      "bench_lio: %zu scans with a full window (%d keyframes, IMU + LiDAR factors, %d rounds): "
      "update p50 %.1f ms, p99 %.1f ms, max %.1f ms (target p50 <= 30 ms, p99 <= 60 ms: %s); "
      "the window solve alone (last round) p50 %.2f ms\n",
      update_ms.size(), o.window.max_keyframes, o.association_rounds, percentile(update_ms, 0.5),
      percentile(update_ms, 0.99), percentile(update_ms, 1.0),
      percentile(update_ms, 0.5) <= 30.0 && percentile(update_ms, 0.99) <= 60.0 ? "met" : "NOT met",
      percentile(solve_ms, 0.5));
  std::printf("bench_lio: %s\n", format_odometry_drift(d, "drift without GNSS").c_str());
  if (!plot.empty() && !est.empty()) {
    // Error against the distance the truth travelled, with the acceptance's 0.5 % of it.
    LineSeries err3{"LIO position error, 3-D", {}, {}},
        err2{"LIO position error, horizontal", {}, {}};
    LineSeries bound{"0.5 % of the distance travelled", {}, {}, true};
    double dist = 0.0;
    for (std::size_t i = 0; i < est.size(); ++i) {
      if (i > 0) dist += (tru[i].translation() - tru[i - 1].translation()).norm();
      // One point per metre driven (and the last): the plot, not every scan.
      if (!err3.x.empty() && dist - err3.x.back() < 1.0 && i + 1 < est.size()) continue;
      const Eigen::Vector3d e = est[i].translation() - tru[i].translation();
      for (LineSeries* l : {&err3, &err2, &bound}) l->x.push_back(dist);
      err3.y.push_back(e.norm());
      err2.y.push_back(e.head<2>().norm());
      bound.y.push_back(0.005 * dist);
    }
    char title[160];
    std::snprintf(
        title, sizeof(title),
        "LIO without GNSS, simulated canyon 1 (%.0f s): drift %.3f %%, yaw %.4f deg/100 m", seconds,
        d.translation_pct, d.yaw_deg_per_100m);
    LinePlotOptions po;
    po.title = title;
    po.x_label = "distance travelled (m)";
    po.y_label = "position error (m)";
    std::ofstream f(plot);
    f << render_lines_svg({err3, err2, bound}, po);
    if (!f) {
      std::fprintf(stderr, "bench_lio: cannot write %s\n", plot.c_str());
      return 1;
    }
    std::printf("bench_lio: wrote %s\n", plot.c_str());
  }
  return 0;
}
