// Scan-to-map point-to-plane ICP: a hash grid of the target, k-NN PCA normals, Gauss-Newton on
// SE(3) with an AHRS attitude prior, Huber kernel, fitness and degeneracy (Zhang et al. 2016)
// report.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/common/param_spec.h"

namespace canyon {

struct IcpOptions {
  double max_iterations = 15;         // integer
  double max_source_points = 4000;    // integer: larger sources are subsampled by stride
  double max_correspondence_m = 1.0;  // farther nearest neighbours are not matched
  double knn = 6;                     // integer: neighbours for the plane fit
  double max_plane_rms_m = 0.05;      // k-NN sets rougher than this are not planes
  double huber_m = 0.10;              // robust kernel threshold on the point-to-plane residual
  double point_sigma_m = 0.05;        // residual one-sigma: weighs data against the prior
  double inlier_m = 0.20;             // |residual| counted as an inlier for the fitness
  double converged_translation_m = 1e-4;
  double converged_rotation_deg = 1e-3;
  // AHRS prior sigmas: roll/pitch from gravity are good, yaw from a magnetometer/gyro is not.
  // 0 disables that prior. The translation prior is the motion model's prediction.
  double tilt_prior_sigma_deg = 0.2;
  double yaw_prior_sigma_deg = 3.0;
  double translation_prior_sigma_m = 0.0;
  // Acceptance: below these the registration is rejected and the prediction used (flagged).
  double min_correspondences = 50;  // integer
  double min_inlier_ratio = 0.6;    // of the matched points
  double max_rmse_m = 0.15;
  // Degeneracy. Zhang, Kaess & Singh (ICRA 2016) look at the eigenvalues of the data Hessian;
  // its translation block, divided by the number of matches, is the share of unit-normal energy
  // along each eigenvector (reported as translation_eigen). A threshold on that share alone
  // cannot tell a street whose few cross-street faces (parked cars, a bus) pin the along-street
  // position from a corridor whose only "constraint" is normal noise: both sit near 1e-3. So a
  // direction v counts as constrained when at least min_translation_support matched points
  // have a normal within 60 deg of it (|n . v| >= 0.5). Along unconstrained directions the
  // prediction is kept (Zhang's solution remapping) and the result is flagged degenerate.
  double min_translation_support = 25;  // integer
  double min_rotation_eigen_m2 = 0.5;

  bool is_valid(std::string* error) const;
};
std::span<const ParamSpec<IcpOptions>> icp_params();

// The map side: a hash grid over target points (exact nearest and k-nearest searches) with
// lazily computed, cached plane normals. build() reuses its buffers (they grow, never shrink).
class IcpTarget {
 public:
  IcpTarget();
  ~IcpTarget();
  IcpTarget(const IcpTarget&) = delete;
  IcpTarget& operator=(const IcpTarget&) = delete;

  void build(std::span<const Eigen::Vector3f> points_world);
  std::size_t size() const { return points_.size(); }

  // The plane at the target point nearest to q (k-NN PCA around that point, cached per point):
  // normal . x + offset_m = 0. False when the target is empty, the nearest point is farther than
  // max_correspondence_m or its neighbourhood is not planar.
  bool match(const Eigen::Vector3f& q, const IcpOptions& options, Eigen::Vector3d* normal,
             double* offset_m);

 private:
  struct Index;
  std::vector<Eigen::Vector3f> points_;
  std::vector<Eigen::Vector3f> normals_;
  std::vector<float> offsets_;
  std::vector<std::uint8_t> normal_state_;  // 0 unknown, 1 planar, 2 not planar
  std::unique_ptr<Index> index_;
};

enum class IcpStatus : std::uint8_t {
  kConverged,   // accepted
  kDegenerate,  // accepted; directions listed in degenerate_axes kept the prediction
  kRejected,    // poor fit or too few matches: the prediction is returned
};

struct IcpResult {
  Eigen::Isometry3d world_T_sensor = Eigen::Isometry3d::Identity();
  IcpStatus status = IcpStatus::kRejected;
  int iterations = 0;
  int correspondences = 0;     // matched source points at the last iteration
  int source_points = 0;       // used (after subsampling)
  double matched_ratio = 0.0;  // correspondences / source_points (vegetation, moving objects
                               // and new structure have no plane to match)
  double inlier_ratio = 0.0;   // |residual| < inlier_m over correspondences
  double rmse_m = 0.0;         // over inliers
  // Smallest eigenvalues of the normalised data Hessian blocks (see IcpOptions).
  double translation_eigen = 0.0;
  double rotation_eigen_m2 = 0.0;
  Eigen::Vector3d weakest_translation_axis = Eigen::Vector3d::Zero();  // world frame, unit
  int weakest_axis_support = 0;  // matched points with |n . weakest axis| >= 0.5
  int degenerate_translation_dims = 0;
};

// The prediction the motion model and AHRS give: initial guess, translation prior and the
// attitude prior (world_R_sensor from the AHRS times the extrinsic rotation).
struct IcpPrior {
  Eigen::Isometry3d world_T_sensor = Eigen::Isometry3d::Identity();
  bool has_attitude = false;
};

// Registers `source` (sensor frame) onto `target` (world frame) starting from prior.
// Deterministic. Scratch buffers are in the IcpSolver so repeated calls do not allocate.
class IcpSolver {
 public:
  explicit IcpSolver(const IcpOptions& options = {}) : options_(options) {}
  IcpResult align(std::span<const Eigen::Vector3f> source, IcpTarget* target,
                  const IcpPrior& prior);
  const IcpOptions& options() const { return options_; }

 private:
  IcpOptions options_;
  std::vector<Eigen::Vector3f> src_;
  std::vector<Eigen::Vector3f> matched_normals_;
};

}  // namespace canyon
