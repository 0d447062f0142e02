// IMU preintegration against the simulator's truth over the whole canyon-1 drive: the Xsens model
// of tools/sim (white noise, turn-on biases, 100 Hz) preintegrated over 1 s keyframe intervals at
// the true biases, checked against the vehicle trajectory's exact states at the IMU (mount lever
// arm and rotation included): the 9-dof whitened error is chi-square consistent.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/fusion/imu_preintegration.h"
#include "test_data.h"
#include "tools/sim/imu_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/trajectory.h"

namespace canyon::fusion {
namespace {

TEST(FusionSimImu, PreintegrationIsConsistentWithTheSimulatorsTruthOverCanyon1) {
  const std::string path = std::string(CANYON_TEST_DATA) + "/../../config/scenarios/canyon1.yaml";
  auto sc = sim::load_scenario(path, "/nonexistent-shared-data");
  ASSERT_TRUE(sc.ok()) << sc.error().message;
  auto traj = sim::WaypointTrajectory::build(sc->trajectory, sc->duration_s);
  ASSERT_TRUE(traj.ok()) << traj.error().message;
  auto imu = sim::ImuSimulator::create(*traj, sc->mount, sc->imu);
  ASSERT_TRUE(imu.ok()) << imu.error().message;
  const sim::ImuSimOptions& o = sc->imu;
  ImuNoise noise;
  noise.gyro_rad_s_sqrt_hz = o.gyro_noise_rad_s / std::sqrt(o.rate_hz);
  noise.accel_m_s2_sqrt_hz = o.accel_noise_m_s2 / std::sqrt(o.rate_hz);
  const Eigen::Vector3d g(0.0, 0.0, -o.gravity_m_s2);
  auto truth_at = [&](double t) { return sim::imu_truth(*traj, sc->mount, t); };

  std::vector<sim::ImuMeasurement> m;
  sim::ImuMeasurement x;
  while (imu->next(&x)) m.push_back(x);
  ASSERT_GT(m.size(), 30000u);
  const auto per_keyframe = static_cast<std::size_t>(std::lround(o.rate_hz));
  std::vector<double> nees;
  for (std::size_t i = 0; i + per_keyframe < m.size(); i += per_keyframe) {
    ImuPreintegration pre(imu->accel_bias_m_s2(), imu->gyro_bias_rad_s(), noise);
    for (std::size_t k = i; k < i + per_keyframe; ++k) {
      pre.integrate(m[k].accel_m_s2, m[k].gyro_rad_s, m[k + 1].accel_m_s2, m[k + 1].gyro_rad_s,
                    static_cast<double>(m[k + 1].t_ns - m[k].t_ns) * 1e-9);
    }
    const sim::ImuTruth a = truth_at(static_cast<double>(m[i].t_ns) * 1e-9);
    const sim::ImuTruth b = truth_at(static_cast<double>(m[i + per_keyframe].t_ns) * 1e-9);
    const double T = pre.dt_s();
    Eigen::Matrix<double, 9, 1> e;
    e.segment<3>(ImuPreintegration::kRot) =
        so3_log(pre.delta_r().transpose() * a.enu_from_sensor.transpose() * b.enu_from_sensor);
    e.segment<3>(ImuPreintegration::kVel) =
        a.enu_from_sensor.transpose() * (b.vel_m_s - a.vel_m_s - g * T) - pre.delta_v_m_s();
    e.segment<3>(ImuPreintegration::kPos) =
        a.enu_from_sensor.transpose() * (b.pos_m - a.pos_m - a.vel_m_s * T - 0.5 * g * T * T) -
        pre.delta_p_m();
    // The sign convention of the error does not matter for the quadratic form.
    nees.push_back(e.dot(pre.covariance().inverse() * e));
  }
  double mean = 0.0;
  for (double v : nees) mean += v;
  mean /= static_cast<double>(nees.size());
  std::vector<double> sorted = nees;
  std::sort(sorted.begin(), sorted.end());
  std::printf(
      "[ sim imu ] %zu keyframe intervals of canyon 1: mean NEES %.2f, median %.2f, "
      "p99 %.1f (dof 9)\n",
      nees.size(), mean, sorted[sorted.size() / 2], sorted[sorted.size() * 99 / 100]);
  EXPECT_GT(mean, 0.5 * 9);
  EXPECT_LT(mean, 2.0 * 9);
}

}  // namespace
}  // namespace canyon::fusion
