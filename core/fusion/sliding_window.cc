#include "core/fusion/sliding_window.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "core/fusion/imu_factor.h"
#include "core/fusion/position_factor.h"

namespace canyon::fusion {
namespace {

using PoseManifold =
    ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;
using Matrix15 = Eigen::Matrix<double, 15, 15>;
using Vector15 = Eigen::Matrix<double, 15, 1>;

// The marginalization prior: r = S (x [-] x0) + e, where [-] is the pose manifold's Minus
// (Ceres' EigenQuaternionManifold: delta = atan2(|u|, w) / |u| u of u = q q0^-1) and a
// difference for the Euclidean parts, so the tangent is the one the Jacobians were taken in.
class PriorFactor {
 public:
  PriorFactor(const KeyframeState& x0, const Matrix15& sqrt_h, const Vector15& e)
      : x0_(x0), s_(sqrt_h), e_(e) {}

  template <typename T>
  bool operator()(const T* pose, const T* motion, T* residual) const {
    Eigen::Matrix<T, 15, 1> dx;
    for (int i = 0; i < 3; ++i) dx(i) = pose[i] - static_cast<T>(x0_.pose[i]);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Quaternion<T> q0(static_cast<T>(x0_.pose[6]), static_cast<T>(x0_.pose[3]),
                                  static_cast<T>(x0_.pose[4]), static_cast<T>(x0_.pose[5]));
    const Eigen::Quaternion<T> u = q * q0.conjugate();
    const Eigen::Matrix<T, 3, 1> v = u.vec();
    const T n2 = v.squaredNorm();
    if (n2 < static_cast<T>(1e-20)) {
      dx.template segment<3>(3) = v / u.w();
    } else {
      const T n = sqrt(n2);
      dx.template segment<3>(3) = atan2(n, u.w()) / n * v;
    }
    for (int i = 0; i < 9; ++i) dx(6 + i) = motion[i] - static_cast<T>(x0_.motion[i]);
    Eigen::Map<Eigen::Matrix<T, 15, 1>> out(residual);
    out = s_.cast<T>() * dx + e_.cast<T>();
    return true;
  }

 private:
  KeyframeState x0_;
  Matrix15 s_;
  Vector15 e_;
};

ceres::CostFunction* prior_cost(const KeyframeState& x0, const Matrix15& s, const Vector15& e) {
  return new ceres::AutoDiffCostFunction<PriorFactor, 15, 7, 9>(new PriorFactor(x0, s, e));
}

// One residual block's whitened residual and its Jacobians in the tangent layout
// [pose0 (6), motion0 (9), pose1 (6), motion1 (9)] (columns of blocks absent stay zero).
struct Linearized {
  Eigen::MatrixXd j;
  Eigen::VectorXd r;
};

Linearized linearize(const ceres::CostFunction& cost, const std::vector<double*>& params,
                     const std::vector<int>& tangent_offset, const std::vector<bool>& is_pose) {
  const int rows = cost.num_residuals();
  Linearized out;
  out.r.resize(rows);
  out.j = Eigen::MatrixXd::Zero(rows, 30);
  const auto& sizes = cost.parameter_block_sizes();
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> jac(
      params.size());
  std::vector<double*> jac_ptr(params.size());
  for (std::size_t b = 0; b < params.size(); ++b) {
    jac[b].resize(rows, sizes[b]);
    jac_ptr[b] = jac[b].data();
  }
  cost.Evaluate(params.data(), out.r.data(), jac_ptr.data());
  const PoseManifold pose_manifold;
  for (std::size_t b = 0; b < params.size(); ++b) {
    if (is_pose[b]) {
      Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus;
      pose_manifold.PlusJacobian(params[b], plus.data());
      out.j.block(0, tangent_offset[b], rows, 6) = jac[b] * plus;
    } else {
      out.j.block(0, tangent_offset[b], rows, 9) = jac[b];
    }
  }
  return out;
}

// Square roots of a symmetric positive semi-definite A = V L V^T: s = L^1/2 V^T (s^T s = A) and
// w = L^-1/2 V^T on the eigenvalues above the numerical floor (w^T w = A's pseudo-inverse).
struct PsdRoot {
  Matrix15 s, w;
};
PsdRoot psd_root(const Matrix15& a) {
  const Eigen::SelfAdjointEigenSolver<Matrix15> es(0.5 * (a + a.transpose()));
  const double eps = 1e-10 * std::max(1.0, es.eigenvalues().maxCoeff());
  Vector15 sq, isq;
  for (int i = 0; i < 15; ++i) {
    const double l = es.eigenvalues()(i);
    sq(i) = l > eps ? std::sqrt(l) : 0.0;
    isq(i) = l > eps ? 1.0 / std::sqrt(l) : 0.0;
  }
  return {sq.asDiagonal() * es.eigenvectors().transpose(),
          isq.asDiagonal() * es.eigenvectors().transpose()};
}

// The position block of the marginal covariance of `pose` over the whole problem: the
// Gauss-Newton information H = J^T J at the solution (tangent space, every parameter block),
// inverted for the three position columns by a dense LDL^T of H. A direction the window does not
// observe gets the huge variance it deserves (a relative regularization of 1e-12 keeps H
// factorable), where ceres::Covariance's DENSE_SVD pseudo-inverse would report it as certain,
// and costs 2 ms instead of 20 on a ten-keyframe window (measured, bench_lio).
void newest_position_covariance(ceres::Problem* problem, const double* pose, Eigen::Matrix3d* out) {
  ceres::Problem::EvaluateOptions eo;
  problem->GetParameterBlocks(&eo.parameter_blocks);
  eo.num_threads = 1;
  ceres::CRSMatrix j;
  if (!problem->Evaluate(eo, nullptr, nullptr, nullptr, &j)) return;
  int col = -1, n = 0;
  for (double* b : eo.parameter_blocks) {
    if (b == pose) col = n;
    n += problem->ParameterBlockTangentSize(b);
  }
  if (col < 0 || n != j.num_cols) return;
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(n, n);
  for (int r = 0; r < j.num_rows; ++r) {
    const int b = j.rows[static_cast<std::size_t>(r)];
    const int e = j.rows[static_cast<std::size_t>(r) + 1];
    for (int a = b; a < e; ++a) {
      const int ca = j.cols[static_cast<std::size_t>(a)];
      const double va = j.values[static_cast<std::size_t>(a)];
      for (int c = a; c < e; ++c) {
        const int cc = j.cols[static_cast<std::size_t>(c)];
        h(std::min(ca, cc), std::max(ca, cc)) += va * j.values[static_cast<std::size_t>(c)];
      }
    }
  }
  const double scale = std::max(h.diagonal().maxCoeff(), 1e-300);
  for (int i = 0; i < n; ++i) h(i, i) += 1e-12 * scale + (h(i, i) == 0.0 ? 1.0 : 0.0);
  const Eigen::LDLT<Eigen::MatrixXd, Eigen::Upper> ldlt(h);  // reads the upper triangle
  if (ldlt.info() != Eigen::Success) return;
  const Eigen::MatrixXd cols = ldlt.solve(Eigen::MatrixXd::Identity(n, n).middleCols(col, 3));
  const Eigen::Matrix3d c = cols.middleRows(col, 3);
  if (c.allFinite()) *out = 0.5 * (c + c.transpose());
}

}  // namespace

SlidingWindow::SlidingWindow(const WindowOptions& options)
    : options_(options), gravity_(0.0, 0.0, -options.gravity_m_s2) {}

void SlidingWindow::start(const KeyframeState& first, const KeyframePrior& p) {
  keyframes_.clear();
  keyframes_.push_back(Keyframe{first, {}, {}, {}, {}, {}});
  prior_.x0 = first;
  Vector15 sigma;
  sigma << Eigen::Vector3d::Constant(p.position_m), Eigen::Vector3d::Constant(0.5 * p.attitude_rad),
      Eigen::Vector3d::Constant(p.velocity_m_s), Eigen::Vector3d::Constant(p.accel_bias_m_s2),
      Eigen::Vector3d::Constant(p.gyro_bias_rad_s);
  // The quaternion tangent is half the rotation angle (Ceres' EigenQuaternionManifold).
  prior_.sqrt_h = sigma.cwiseInverse().asDiagonal();
  prior_.e.setZero();
}

KeyframeState SlidingWindow::propagate(const ImuPreintegration& pre) const {
  const KeyframeState& s = keyframes_.back().state;
  KeyframeState out = s;
  out.t_s = s.t_s + pre.dt_s();
  const Eigen::Quaterniond qi = s.attitude();
  const double dt = pre.dt_s();
  const Eigen::Vector3d ba = s.accel_bias(), bg = s.gyro_bias();
  const Eigen::Vector3d p = s.position() + s.velocity() * dt + 0.5 * gravity_ * dt * dt +
                            qi * pre.corrected_delta_p(ba, bg);
  const Eigen::Vector3d v = s.velocity() + gravity_ * dt + qi * pre.corrected_delta_v(ba, bg);
  const Eigen::Quaterniond q = (qi * Eigen::Quaterniond(pre.corrected_delta_r(bg))).normalized();
  for (int i = 0; i < 3; ++i) {
    out.pose[i] = p(i);
    out.motion[i] = v(i);
  }
  out.pose[3] = q.x();
  out.pose[4] = q.y();
  out.pose[5] = q.z();
  out.pose[6] = q.w();
  return out;
}

void SlidingWindow::add_keyframe(double t_s, const ImuPreintegration& pre) {
  KeyframeState next = propagate(pre);
  next.t_s = t_s;
  keyframes_.back().imu_to_next.assign(1, pre);
  keyframes_.push_back(Keyframe{next, {}, {}, {}, {}, {}});
}

void SlidingWindow::add_position(const Eigen::Vector3d& position_m, const Eigen::Matrix3d& cov_m2) {
  keyframes_.back().positions.emplace_back(position_m, cov_m2);
}

void SlidingWindow::add_tilt(const Eigen::Quaterniond& body_to_world, double sigma_rad) {
  keyframes_.back().tilts.emplace_back(body_to_world, sigma_rad);
}

void SlidingWindow::set_vehicle_constraint(const VehicleConstraint& c) {
  keyframes_.back().vehicle.assign(1, c);
}

void SlidingWindow::set_lidar(int i, const LidarScanCost& cost) {
  keyframes_[static_cast<std::size_t>(i)].lidar.assign(1, cost);
}

void SlidingWindow::translate(const Eigen::Vector3d& delta_m) {
  for (Keyframe& k : keyframes_) {
    for (int i = 0; i < 3; ++i) k.state.pose[i] += delta_m(i);
    for (LidarScanCost& l : k.lidar) l.translate(delta_m);
  }
  for (int i = 0; i < 3; ++i) prior_.x0.pose[i] += delta_m(i);
}

SolveReport SlidingWindow::solve(Marginalize marginalize, int max_iterations) {
  SolveReport report;
  if (keyframes_.empty()) return report;
  for (Keyframe& k : keyframes_) {
    if (k.imu_to_next.empty()) continue;
    ImuPreintegration& pre = k.imu_to_next[0];
    if ((k.state.gyro_bias() - pre.gyro_bias_rad_s()).norm() >
            options_.reintegrate_gyro_bias_rad_s ||
        (k.state.accel_bias() - pre.accel_bias_m_s2()).norm() >
            options_.reintegrate_accel_bias_m_s2) {
      pre.reintegrate(k.state.accel_bias(), k.state.gyro_bias());
      ++report.reintegrated;
    }
  }
  ceres::Problem problem;
  for (Keyframe& k : keyframes_) {
    problem.AddParameterBlock(k.state.pose.data(), 7, new PoseManifold());
    problem.AddParameterBlock(k.state.motion.data(), 9);
  }
  Keyframe& first = keyframes_.front();
  problem.AddResidualBlock(prior_cost(prior_.x0, prior_.sqrt_h, prior_.e), nullptr,
                           first.state.pose.data(), first.state.motion.data());
  for (std::size_t i = 0; i < keyframes_.size(); ++i) {
    Keyframe& k = keyframes_[i];
    for (const auto& [z, cov] : k.positions) {
      problem.AddResidualBlock(PositionFactor::create(z, cov, options_.lever_arm_m), nullptr,
                               k.state.pose.data());
    }
    for (const auto& [q, sigma] : k.tilts) {
      problem.AddResidualBlock(TiltFactor::create(q, sigma), nullptr, k.state.pose.data());
    }
    for (const LidarScanCost& l : k.lidar) {
      problem.AddResidualBlock(l.create(), nullptr, k.state.pose.data());
    }
    for (const VehicleConstraint& c : k.vehicle) {
      problem.AddResidualBlock(VehicleVelocityFactor::create(c), nullptr, k.state.pose.data(),
                               k.state.motion.data());
    }
    if (!k.imu_to_next.empty() && i + 1 < keyframes_.size()) {
      Keyframe& n = keyframes_[i + 1];
      problem.AddResidualBlock(ImuFactor::create(k.imu_to_next[0], gravity_), nullptr,
                               k.state.pose.data(), k.state.motion.data(), n.state.pose.data(),
                               n.state.motion.data());
    }
  }
  ceres::Solver::Options o;
  // The window's normal equations are block-banded (each factor touches one or two keyframes):
  // sparse Cholesky beats dense QR 1.7x on ten LIO keyframes (measured on canyon 1).
  o.linear_solver_type = ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)
                             ? ceres::SPARSE_NORMAL_CHOLESKY
                             : ceres::DENSE_NORMAL_CHOLESKY;
  o.max_num_iterations = max_iterations > 0 ? max_iterations : options_.max_iterations;
  o.max_solver_time_in_seconds = options_.max_solver_time_s;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(o, &problem, &summary);
  report.usable = summary.IsSolutionUsable();
  report.iterations = static_cast<int>(summary.iterations.size());
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  report.solver_time_s = summary.total_time_in_seconds;
  // Only the solve whose result stays (it marginalizes; the association rounds before it are
  // re-solved): the dense covariance costs more than the solve.
  if (marginalize == Marginalize::kYes) newest_cov_.setZero();
  if (options_.newest_covariance && report.usable && marginalize == Marginalize::kYes) {
    newest_position_covariance(&problem, keyframes_.back().state.pose.data(), &newest_cov_);
  }
  for (Keyframe& k : keyframes_) {
    Eigen::Map<Eigen::Quaterniond> q(k.state.pose.data() + 3);
    q.normalize();
  }
  if (marginalize == Marginalize::kYes) {
    while (options_.max_keyframes > 0 && size() > options_.max_keyframes) marginalize_oldest();
  }
  return report;
}

void SlidingWindow::marginalize_oldest() {
  Keyframe& k0 = keyframes_[0];
  Keyframe& k1 = keyframes_[1];
  Eigen::Matrix<double, 30, 30> h = Eigen::Matrix<double, 30, 30>::Zero();
  Eigen::Matrix<double, 30, 1> b = Eigen::Matrix<double, 30, 1>::Zero();
  auto add = [&](const Linearized& l) {
    h += l.j.transpose() * l.j;
    b += l.j.transpose() * l.r;
  };
  {
    std::unique_ptr<ceres::CostFunction> c(prior_cost(prior_.x0, prior_.sqrt_h, prior_.e));
    add(linearize(*c, {k0.state.pose.data(), k0.state.motion.data()}, {0, 6}, {true, false}));
  }
  for (const auto& [z, cov] : k0.positions) {
    std::unique_ptr<ceres::CostFunction> c(PositionFactor::create(z, cov, options_.lever_arm_m));
    add(linearize(*c, {k0.state.pose.data()}, {0}, {true}));
  }
  for (const auto& [q, sigma] : k0.tilts) {
    std::unique_ptr<ceres::CostFunction> c(TiltFactor::create(q, sigma));
    add(linearize(*c, {k0.state.pose.data()}, {0}, {true}));
  }
  for (const LidarScanCost& l : k0.lidar) {
    std::unique_ptr<ceres::CostFunction> c(l.create());
    add(linearize(*c, {k0.state.pose.data()}, {0}, {true}));
  }
  for (const VehicleConstraint& v : k0.vehicle) {
    std::unique_ptr<ceres::CostFunction> c(VehicleVelocityFactor::create(v));
    add(linearize(*c, {k0.state.pose.data(), k0.state.motion.data()}, {0, 6}, {true, false}));
  }
  if (!k0.imu_to_next.empty()) {
    std::unique_ptr<ceres::CostFunction> c(ImuFactor::create(k0.imu_to_next[0], gravity_));
    add(linearize(*c,
                  {k0.state.pose.data(), k0.state.motion.data(), k1.state.pose.data(),
                   k1.state.motion.data()},
                  {0, 6, 15, 21}, {true, false, true, false}));
  }
  // Schur complement onto keyframe 1.
  const PsdRoot r00 = psd_root(h.topLeftCorner<15, 15>());
  const Matrix15 h00_inv = r00.w.transpose() * r00.w;
  const Matrix15 h_star = h.bottomRightCorner<15, 15>() -
                          h.bottomLeftCorner<15, 15>() * h00_inv * h.topRightCorner<15, 15>();
  const Vector15 b_star = b.tail<15>() - h.bottomLeftCorner<15, 15>() * h00_inv * b.head<15>();
  // H* = S^T S, S^T e = b*.
  const PsdRoot root = psd_root(h_star);
  prior_.x0 = k1.state;
  prior_.sqrt_h = root.s;
  prior_.e = root.w * b_star;
  keyframes_.pop_front();
}

}  // namespace canyon::fusion
