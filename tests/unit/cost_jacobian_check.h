// A cost function's Jacobians against numeric differences, for the fusion factors' tests: pose
// blocks (p, q x y z w) through the pose manifold's Plus Jacobian in its 6-D tangent, the others
// as they are; Richardson-extrapolated central differences (steps s and s / 2).
#pragma once

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <functional>
#include <vector>

namespace canyon::testing {

using CostPoseManifold =
    ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;

struct JacobianCheck {
  std::function<bool(std::size_t block, int size)> is_pose;
  // The difference step of tangent direction k of a block.
  std::function<double(std::size_t block, int k, bool pose)> step;
  // The error is max |analytic - numeric| over max(floor, max |analytic|), per block.
  double floor = 1.0;
};

inline std::vector<double> jacobian_errors(const ceres::CostFunction& cost,
                                           std::vector<std::vector<double>> params,
                                           const JacobianCheck& check) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int rows = cost.num_residuals();
  const auto& sizes = cost.parameter_block_sizes();
  const std::size_t nb = sizes.size();
  std::vector<const double*> ptr(nb);
  for (std::size_t b = 0; b < nb; ++b) ptr[b] = params[b].data();
  std::vector<RowMajor> jac(nb);
  std::vector<double*> jptr(nb);
  for (std::size_t b = 0; b < nb; ++b) {
    jac[b].resize(rows, sizes[b]);
    jptr[b] = jac[b].data();
  }
  Eigen::VectorXd r(rows);
  EXPECT_TRUE(cost.Evaluate(ptr.data(), r.data(), jptr.data()));
  const CostPoseManifold manifold;
  std::vector<double> out;
  for (std::size_t b = 0; b < nb; ++b) {
    const bool pose = check.is_pose(b, sizes[b]);
    const int tangent = pose ? 6 : sizes[b];
    Eigen::MatrixXd analytic = jac[b];
    if (pose) {
      Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus;
      manifold.PlusJacobian(params[b].data(), plus.data());
      analytic = jac[b] * plus;
    }
    const std::vector<double> x0 = params[b];
    auto eval = [&](int k, double step) {
      std::vector<double> x = x0;
      if (pose) {
        Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
        d(k) = step;
        manifold.Plus(x0.data(), d.data(), x.data());
      } else {
        x[static_cast<std::size_t>(k)] += step;
      }
      params[b] = x;
      ptr[b] = params[b].data();
      Eigen::VectorXd rr(rows);
      cost.Evaluate(ptr.data(), rr.data(), nullptr);
      params[b] = x0;
      ptr[b] = params[b].data();
      return rr;
    };
    Eigen::MatrixXd numeric(rows, tangent);
    for (int k = 0; k < tangent; ++k) {
      const double s = check.step(b, k, pose);
      const Eigen::VectorXd d1 = (eval(k, s) - eval(k, -s)) / (2.0 * s);
      const Eigen::VectorXd d2 = (eval(k, 0.5 * s) - eval(k, -0.5 * s)) / s;
      numeric.col(k) = (4.0 * d2 - d1) / 3.0;
    }
    out.push_back((analytic - numeric).cwiseAbs().maxCoeff() /
                  std::max(check.floor, analytic.cwiseAbs().maxCoeff()));
  }
  return out;
}

}  // namespace canyon::testing
