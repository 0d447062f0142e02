// Fusion window update time: the simulated canyon-1 drive's Xsens stream (tools/sim, 100 Hz,
// noise and biases) preintegrated into 1 s keyframes with a 1 m GNSS position on each, solved
// by core/fusion's sliding window (10 keyframes, oldest marginalized) after every keyframe on one
// core; prints the per-update solve time p50 / p99 / max and the position error.
//
//   bench_fusion [max_keyframes=10] [scenario=config/scenarios/canyon1.yaml]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "core/fusion/sliding_window.h"
#include "tools/sim/imu_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/trajectory.h"

// NOLINTNEXTLINE(bugprone-exception-escape): a benchmark; std::bad_alloc may end it.
int main(int argc, char** argv) {
  using namespace canyon;
  if (argc > 1 && std::string(argv[1]) == "--help") {
    std::printf(
        "usage: bench_fusion [max_keyframes=10] [scenario=config/scenarios/canyon1.yaml]\n");
    return 0;
  }
  const int max_keyframes = argc > 1 ? std::atoi(argv[1]) : 10;
  const std::string path =
      argc > 2 ? argv[2] : std::string(CANYON_SOURCE_DIR) + "/config/scenarios/canyon1.yaml";
  auto sc = sim::load_scenario(path, "/nonexistent-shared-data");
  if (!sc) {
    std::fprintf(stderr, "bench_fusion: %s\n", sc.error().message.c_str());
    return 2;
  }
  auto traj = sim::WaypointTrajectory::build(sc->trajectory, sc->duration_s);
  if (!traj) {
    std::fprintf(stderr, "bench_fusion: %s\n", traj.error().message.c_str());
    return 2;
  }
  auto imu = sim::ImuSimulator::create(*traj, sc->mount, sc->imu);
  if (!imu) {
    std::fprintf(stderr, "bench_fusion: %s\n", imu.error().message.c_str());
    return 2;
  }
  std::vector<sim::ImuMeasurement> m;
  for (sim::ImuMeasurement x; imu->next(&x);) m.push_back(x);
  const sim::ImuSimOptions& o = sc->imu;
  fusion::ImuNoise noise;
  noise.gyro_rad_s_sqrt_hz = o.gyro_noise_rad_s / std::sqrt(o.rate_hz);
  noise.accel_m_s2_sqrt_hz = o.accel_noise_m_s2 / std::sqrt(o.rate_hz);
  auto imu_position = [&](double t) { return sim::imu_truth(*traj, sc->mount, t).pos_m; };

  fusion::WindowOptions wo;
  wo.max_keyframes = max_keyframes;
  wo.gravity_m_s2 = o.gravity_m_s2;
  fusion::SlidingWindow w(wo);
  const sim::VehicleState s0 = traj->at(0.0);
  fusion::KeyframeState first;
  const Eigen::Vector3d p0 = imu_position(0.0);
  const Eigen::Quaterniond q0(sim::imu_truth(*traj, sc->mount, 0.0).enu_from_sensor);
  for (int i = 0; i < 3; ++i) {
    first.pose[i] = p0(i);
    first.motion[i] = s0.vel_m_s(i);
  }
  first.pose[3] = q0.x();
  first.pose[4] = q0.y();
  first.pose[5] = q0.z();
  first.pose[6] = q0.w();
  w.start(first, fusion::KeyframePrior{});
  std::mt19937 rng(3);
  std::normal_distribution<double> unit(0.0, 1.0);
  const auto per = static_cast<std::size_t>(std::lround(o.rate_hz));
  std::vector<double> solve_ms, err_m;
  for (std::size_t i = 0; i + per < m.size(); i += per) {
    fusion::ImuPreintegration pre(w.newest().accel_bias(), w.newest().gyro_bias(), noise);
    for (std::size_t k = i; k < i + per; ++k) {
      pre.integrate(m[k].accel_m_s2, m[k].gyro_rad_s, m[k + 1].accel_m_s2, m[k + 1].gyro_rad_s,
                    static_cast<double>(m[k + 1].t_ns - m[k].t_ns) * 1e-9);
    }
    const double t = static_cast<double>(m[i + per].t_ns) * 1e-9;
    w.add_keyframe(t, pre);
    Eigen::Vector3d z = imu_position(t);
    for (int c = 0; c < 3; ++c) z(c) += unit(rng);
    w.add_position(z, Eigen::Matrix3d::Identity());
    const auto a = std::chrono::steady_clock::now();
    const fusion::SolveReport rep = w.solve();
    const auto b = std::chrono::steady_clock::now();
    if (!rep.usable) {
      std::fprintf(stderr, "bench_fusion: solve failed at t = %.1f s\n", t);
      return 1;
    }
    solve_ms.push_back(std::chrono::duration<double, std::milli>(b - a).count());
    err_m.push_back((w.newest().position() - imu_position(t)).norm());
  }
  auto q = [](std::vector<double> v, double f) {
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(f * static_cast<double>(v.size() - 1))];
  };
  std::printf(
      "bench_fusion: %zu window updates (%d keyframes, IMU + GNSS position factors, "
      "marginalization): solve p50 %.2f ms, p99 %.2f ms, max %.2f ms (target p50 <= 30 ms, "
      "p99 <= 60 ms: %s); newest position error p50 %.2f m (GNSS 1 m per axis)\n",
      solve_ms.size(), max_keyframes, q(solve_ms, 0.5), q(solve_ms, 0.99), q(solve_ms, 1.0),
      q(solve_ms, 0.5) <= 30.0 && q(solve_ms, 0.99) <= 60.0 ? "met" : "NOT met", q(err_m, 0.5));
  return 0;
}
