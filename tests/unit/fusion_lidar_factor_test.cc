// The LiDAR factor's compression (lidar_factor.h): its 13 residuals hold a scan's point-to-plane
// cost exactly, and its Jacobian (automatic) agrees with central differences of the explicit
// per-point sum.
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "core/fusion/lidar_factor.h"

namespace canyon::fusion {
namespace {

// A street-like scan: ground, two facades and a cross wall, points in the body frame.
std::vector<PlaneMatch> street_matches(const Eigen::Isometry3d& world_T_body, std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-20.0, 20.0);
  std::normal_distribution<double> noise(0.0, 0.03);
  const Eigen::Vector3d normals[] = {Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitY(),
                                     -Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitX()};
  const double offsets[] = {1.8, -11.0, -11.0, -30.0};  // n . y + d = 0
  std::vector<PlaneMatch> out;
  for (int plane = 0; plane < 4; ++plane) {
    for (int i = 0; i < 150; ++i) {
      const Eigen::Vector3d n = normals[plane];
      Eigen::Vector3d y(u(*rng), u(*rng), u(*rng) * 0.3 + 5.0);
      y += n * (-offsets[plane] - n.dot(y) + noise(*rng));  // onto the plane, noisy
      out.push_back(PlaneMatch{world_T_body.inverse() * y, n, offsets[plane],
                               1.0 / 0.05 * (i % 3 == 0 ? 0.7 : 1.0)});
    }
  }
  return out;
}

double explicit_cost(const std::vector<PlaneMatch>& m, const double* pose) {
  const Eigen::Vector3d p(pose[0], pose[1], pose[2]);
  const Eigen::Quaterniond q(pose[6], pose[3], pose[4], pose[5]);
  double c = 0.0;
  for (const PlaneMatch& k : m) {
    const double r = k.weight * (k.normal_world.dot(q * k.point_body_m + p) + k.offset_m);
    c += r * r;
  }
  return c;
}

TEST(LidarScanCost, HoldsTheScansCostExactlyAndItsGradient) {
  std::mt19937 rng(7);
  Eigen::Isometry3d truth = Eigen::Isometry3d::Identity();
  truth.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  truth.translation() = Eigen::Vector3d(812.0, -341.0, 6.5);  // far from the world origin
  const std::vector<PlaneMatch> m = street_matches(truth, &rng);
  const LidarScanCost cost(m, truth.translation() + Eigen::Vector3d(0.3, -0.2, 0.1));
  EXPECT_EQ(cost.matches(), 600);
  std::normal_distribution<double> d(0.0, 1.0);
  using PoseManifold =
      ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;
  const PoseManifold manifold;
  std::unique_ptr<ceres::CostFunction> f(cost.create());
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Quaterniond q =
        Eigen::Quaterniond(truth.linear()) *
        Eigen::Quaterniond(
            Eigen::AngleAxisd(0.05 * d(rng), Eigen::Vector3d(d(rng), d(rng), d(rng)).normalized()));
    const Eigen::Vector3d p = truth.translation() + 0.5 * Eigen::Vector3d(d(rng), d(rng), d(rng));
    double pose[7] = {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
    const double exact = explicit_cost(m, pose);
    EXPECT_NEAR(cost.cost(pose), exact, 1e-9 * exact + 1e-9);

    // Gradient in the tangent space: 2 S^T r through the manifold against central differences.
    double r[13];
    double jac[13 * 7];
    const double* params[] = {pose};
    double* jacs[] = {jac};
    ASSERT_TRUE(f->Evaluate(params, r, jacs));
    double plus[7 * 6];
    manifold.PlusJacobian(pose, plus);
    const Eigen::Map<const Eigen::Matrix<double, 13, 7, Eigen::RowMajor>> j(jac);
    const Eigen::Map<const Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> pj(plus);
    const Eigen::Matrix<double, 6, 1> grad =
        2.0 * (j * pj).transpose() * Eigen::Map<const Eigen::Matrix<double, 13, 1>>(r);
    for (int k = 0; k < 6; ++k) {
      const double h = 1e-6;
      double delta[6] = {0, 0, 0, 0, 0, 0};
      double xp[7], xm[7];
      delta[k] = h;
      manifold.Plus(pose, delta, xp);
      delta[k] = -h;
      manifold.Plus(pose, delta, xm);
      const double numeric = (explicit_cost(m, xp) - explicit_cost(m, xm)) / (2.0 * h);
      EXPECT_NEAR(grad(k), numeric, 1e-6 * std::max(1.0, std::abs(numeric)))
          << "tangent " << k << " trial " << trial;
    }
  }
}

}  // namespace
}  // namespace canyon::fusion
