// Seed B's visual landmark factor (section C.3, Eq. 10-13), inverse depth anchored in a keyframe
// (VINS-Mono, Civera's anchored inverse depth): a landmark is held in its anchor keyframe's
// camera as l = (x, y, rho), the normalized image coordinates of its ray and its inverse depth,
// and each later keyframe that observes it contributes a reprojection residual on its normalized
// image plane:
//
//   P_ca = (x, y, 1) / rho                             (anchor camera)
//   P_w  = R_a (R_bc P_ca + t_bc) + p_a                (world, through the anchor's pose)
//   P_cj = R_bc^T (R_j^T (P_w - p_j) - t_bc)           (observing camera)
//   r    = (P_cj.x / P_cj.z - x_j, P_cj.y / P_cj.z - y_j) / sigma
//
// and the anchor's own observation r = ((x, y) - (x_a, y_a)) / sigma (AnchorFactor). VINS-Mono
// holds (x, y) at the anchor's observation (one state per landmark); measured on a forward
// drive that is wrong: a landmark first seen 60 m ahead and observed again at 10 m has its
// anchor's 1 px error magnified six times, and at the true state the reprojection chi-square
// per degree of freedom is 10 instead of 1 (tests/unit/fusion_visual_factor_test.cc). With the
// ray in the state, every observation, the anchor's too, weighs as its own noise.
//
// body_T_camera (R_bc, t_bc) is the fixed camera-to-body extrinsic, the keyframe poses body to
// world (p, q as the window holds them), and sigma = pixel sigma / focal length (the normalized
// plane's unit is a focal length). Image coordinates are undistorted and normalized (x = X / Z,
// y = Y / Z in the camera frame: x right, y down, z forward, OpenCV). Automatic Jacobians
// (the test holds them to central differences on the pose manifold).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

namespace canyon::fusion {

// One feature seen by a keyframe: its track (persistent while the front end follows it) and its
// undistorted normalized image coordinates.
struct VisualObservation {
  std::uint64_t track_id = 0;
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
};

// The camera's mount: a camera-frame point p_c is R p_c + t in the body frame.
struct CameraExtrinsic {
  Eigen::Quaterniond camera_to_body = Eigen::Quaterniond::Identity();
  Eigen::Vector3d camera_in_body_m = Eigen::Vector3d::Zero();
};

class VisualFactor {
 public:
  VisualFactor(const Eigen::Vector2d& observed_xy, const CameraExtrinsic& extrinsic,
               double sigma_normalized)
      : observed_(observed_xy),
        q_bc_(extrinsic.camera_to_body.normalized()),
        t_bc_(extrinsic.camera_in_body_m),
        inv_sigma_(1.0 / sigma_normalized) {}

  // The landmark in the observing camera's frame.
  template <typename T>
  static Eigen::Matrix<T, 3, 1> in_observer(const T* anchor_pose, const T* observer_pose,
                                            const T* landmark, const Eigen::Quaterniond& q_bc,
                                            const Eigen::Vector3d& t_bc) {
    using V3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const V3> pa(anchor_pose), pj(observer_pose);
    const Eigen::Map<const Eigen::Quaternion<T>> qa(anchor_pose + 3), qj(observer_pose + 3);
    const Eigen::Quaternion<T> qbc = q_bc.cast<T>();
    const V3 tbc = t_bc.cast<T>();
    const V3 p_ca = V3(landmark[0], landmark[1], T(1.0)) / landmark[2];
    const V3 p_w = qa * (qbc * p_ca + tbc) + pa;
    return qbc.conjugate() * (qj.conjugate() * (p_w - pj) - tbc);
  }

  template <typename T>
  bool operator()(const T* anchor_pose, const T* observer_pose, const T* landmark,
                  T* residual) const {
    const Eigen::Matrix<T, 3, 1> p =
        in_observer(anchor_pose, observer_pose, landmark, q_bc_, t_bc_);
    residual[0] = (p.x() / p.z() - T(observed_.x())) * T(inv_sigma_);
    residual[1] = (p.y() / p.z() - T(observed_.y())) * T(inv_sigma_);
    return true;
  }

  static ceres::CostFunction* create(const Eigen::Vector2d& observed_xy,
                                     const CameraExtrinsic& extrinsic, double sigma_normalized) {
    return new ceres::AutoDiffCostFunction<VisualFactor, 2, 7, 7, 3>(
        new VisualFactor(observed_xy, extrinsic, sigma_normalized));
  }

 private:
  Eigen::Vector2d observed_;
  Eigen::Quaterniond q_bc_;
  Eigen::Vector3d t_bc_;
  double inv_sigma_;
};

// The anchor keyframe's own observation of its landmark: ((x, y) - (x_a, y_a)) / sigma.
class AnchorFactor {
 public:
  AnchorFactor(const Eigen::Vector2d& anchor_xy, double sigma_normalized)
      : xy_(anchor_xy), inv_sigma_(1.0 / sigma_normalized) {}
  template <typename T>
  bool operator()(const T* landmark, T* residual) const {
    residual[0] = (landmark[0] - T(xy_.x())) * T(inv_sigma_);
    residual[1] = (landmark[1] - T(xy_.y())) * T(inv_sigma_);
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector2d& anchor_xy, double sigma_normalized) {
    return new ceres::AutoDiffCostFunction<AnchorFactor, 2, 3>(
        new AnchorFactor(anchor_xy, sigma_normalized));
  }

 private:
  Eigen::Vector2d xy_;
  double inv_sigma_;
};

}  // namespace canyon::fusion
