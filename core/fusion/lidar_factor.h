// The LiDAR factor of the fusion window: one scan's point-to-plane matches against the map (seed
// A's LIO, claim 1), as one cost block on the scan's keyframe pose.
//
// A match i is a scan point x_i in the body frame (deskewed to the keyframe's time) and a map
// plane n_i . y + d_i = 0 in the world frame; its whitened residual is
//   r_i = w_i (n_i . (R x_i + p) + d_i),    w_i = sqrt(robust weight) / sigma.
// For fixed matches and weights r_i is linear in the 13-vector y = [vec(R) (row major), p - a, 1]
// (a: an anchor near the keyframe, so no entry is large): r_i = c_i . y with
// c_i = w_i [n_i (x) x_i, n_i, d_i + n_i . a]. The scan's cost sum r_i^2 = y^T M y with
// M = sum c_i c_i^T is therefore held exactly by the 13 x 13 square root S (S^T S = M), and the
// factor's residual is S y: 13 residuals whatever the number of matches, so a window of ten
// scans with 500 matches each solves as fast as one with ten GNSS fixes. The matches (and the
// robust weights) are found again between solves (LioEstimator's association rounds), as an
// ICP's are between its iterations.
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <span>

namespace canyon::fusion {

struct PlaneMatch {
  Eigen::Vector3d point_body_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_world = Eigen::Vector3d::UnitZ();  // unit
  double offset_m = 0.0;                                    // n . y + offset = 0 on the plane
  double weight = 1.0;                                      // w_i, 1/m
};

// The compressed point-to-plane cost of one scan (see above).
class LidarScanCost {
 public:
  static constexpr int kResiduals = 13;
  using Matrix13 = Eigen::Matrix<double, 13, 13>;

  LidarScanCost() = default;
  LidarScanCost(std::span<const PlaneMatch> matches, const Eigen::Vector3d& anchor_m)
      : anchor_(anchor_m), matches_(static_cast<int>(matches.size())) {
    Matrix13 m = Matrix13::Zero();
    Eigen::Matrix<double, 13, 1> c;
    for (const PlaneMatch& k : matches) {
      for (int r = 0; r < 3; ++r) {
        for (int col = 0; col < 3; ++col) c(3 * r + col) = k.normal_world(r) * k.point_body_m(col);
      }
      c.segment<3>(9) = k.normal_world;
      c(12) = k.offset_m + k.normal_world.dot(anchor_m);
      c *= k.weight;
      m.selfadjointView<Eigen::Lower>().rankUpdate(c);
    }
    m.triangularView<Eigen::StrictlyUpper>() = m.transpose();
    const Eigen::SelfAdjointEigenSolver<Matrix13> es(m);
    const Eigen::Matrix<double, 13, 1> l = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
    sqrt_m_ = l.asDiagonal() * es.eigenvectors().transpose();
  }

  // The scan's whitened cost sum r_i^2 at pose [p, q] (tests, diagnostics).
  double cost(const double* pose) const {
    Eigen::Matrix<double, 13, 1> r;
    (*this)(pose, r.data());
    return r.squaredNorm();
  }
  int matches() const { return matches_; }
  // The same cost after the keyframe and its map planes both moved by delta (world frame).
  void translate(const Eigen::Vector3d& delta_m) { anchor_ += delta_m; }
  const Eigen::Vector3d& anchor() const { return anchor_; }

  template <typename T>
  bool operator()(const T* pose, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Matrix<T, 3, 3> rot = q.toRotationMatrix();
    Eigen::Matrix<T, 13, 1> y;
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 3; ++col) y(3 * r + col) = rot(r, col);
      y(9 + r) = pose[r] - static_cast<T>(anchor_(r));
    }
    y(12) = static_cast<T>(1.0);
    Eigen::Map<Eigen::Matrix<T, 13, 1>> out(residual);
    out = sqrt_m_.cast<T>() * y;
    return true;
  }

  ceres::CostFunction* create() const {
    return new ceres::AutoDiffCostFunction<LidarScanCost, kResiduals, 7>(new LidarScanCost(*this));
  }

 private:
  Matrix13 sqrt_m_ = Matrix13::Zero();
  Eigen::Vector3d anchor_ = Eigen::Vector3d::Zero();
  int matches_ = 0;
};

}  // namespace canyon::fusion
