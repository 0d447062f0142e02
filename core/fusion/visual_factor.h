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
#include <ceres/sized_cost_function.h>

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

  // The factor with the analytic Jacobians below (VisualCost); create_autodiff: with automatic
  // ones (the test holds the two to each other).
  static ceres::CostFunction* create(const Eigen::Vector2d& observed_xy,
                                     const CameraExtrinsic& extrinsic, double sigma_normalized);
  static ceres::CostFunction* create_autodiff(const Eigen::Vector2d& observed_xy,
                                              const CameraExtrinsic& extrinsic,
                                              double sigma_normalized) {
    return new ceres::AutoDiffCostFunction<VisualFactor, 2, 7, 7, 3>(
        new VisualFactor(observed_xy, extrinsic, sigma_normalized));
  }

  const Eigen::Vector2d& observed() const { return observed_; }
  const Eigen::Quaterniond& q_bc() const { return q_bc_; }
  const Eigen::Vector3d& t_bc() const { return t_bc_; }
  double inv_sigma() const { return inv_sigma_; }

 private:
  Eigen::Vector2d observed_;
  Eigen::Quaterniond q_bc_;
  Eigen::Vector3d t_bc_;
  double inv_sigma_;
};

// VisualFactor with analytic Jacobians in the ambient coordinates (p, q x y z w) the automatic
// ones take, so the pose manifold maps both alike. The rotations are Eigen's q * v = v + 2 w
// (u x v) + 2 u x (u x v) (q = (u, w)) differentiated as written, which the automatic
// Jacobians differentiate too: d/dw = 2 u x v, d/du = -2 w [v]x + 2 ((u.v) I + u v^T - 2 v u^T),
// d/dv = I + 2 w [u]x + 2 [u]x^2 (the conjugate: u -> -u, d/du negated in its first term).
// The automatic ones cost a third of a window solve with 150 landmarks (bench_gvio, perf).
class VisualCost final : public ceres::SizedCostFunction<2, 7, 7, 3> {
 public:
  explicit VisualCost(const VisualFactor& f) : f_(f), r_bc_(f.q_bc().toRotationMatrix()) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    using M3 = Eigen::Matrix3d;
    using V3 = Eigen::Vector3d;
    const double* pose_a = parameters[0];
    const double* pose_j = parameters[1];
    const double* lm = parameters[2];
    const V3 pa(pose_a[0], pose_a[1], pose_a[2]), pj(pose_j[0], pose_j[1], pose_j[2]);
    const V3 ua(pose_a[3], pose_a[4], pose_a[5]), uj(pose_j[3], pose_j[4], pose_j[5]);
    const double wa = pose_a[6], wj = pose_j[6];
    const double rho = lm[2];
    const V3 p_ca = V3(lm[0], lm[1], 1.0) / rho;
    const V3 a = r_bc_ * p_ca + f_.t_bc();
    const V3 p_w = rotate(ua, wa, a) + pa;
    const V3 d = p_w - pj;
    const V3 b = rotate(-uj, wj, d);
    const V3 p = r_bc_.transpose() * (b - f_.t_bc());
    const double s = f_.inv_sigma();
    residuals[0] = (p.x() / p.z() - f_.observed().x()) * s;
    residuals[1] = (p.y() / p.z() - f_.observed().y()) * s;
    if (jacobians == nullptr) return true;
    Eigen::Matrix<double, 2, 3> dr_dp;
    const double iz = 1.0 / p.z();
    dr_dp << s * iz, 0.0, -s * p.x() * iz * iz, 0.0, s * iz, -s * p.y() * iz * iz;
    const Eigen::Matrix<double, 2, 3> dr_db = dr_dp * r_bc_.transpose();
    const M3 m_j = rotate_dv(-uj, wj);
    const Eigen::Matrix<double, 2, 3> dr_dpw = dr_db * m_j;
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 2, 7, Eigen::RowMajor>> j(jacobians[0]);
      j.leftCols<3>() = dr_dpw;
      j.rightCols<4>() = dr_dpw * rotate_dq(ua, wa, a, false);
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 2, 7, Eigen::RowMajor>> j(jacobians[1]);
      j.leftCols<3>() = -dr_dpw;
      j.rightCols<4>() = dr_db * rotate_dq(uj, wj, d, true);
    }
    if (jacobians[2] != nullptr) {
      M3 dpc;
      dpc << 1.0 / rho, 0.0, -lm[0] / (rho * rho), 0.0, 1.0 / rho, -lm[1] / (rho * rho), 0.0, 0.0,
          -1.0 / (rho * rho);
      Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> j(jacobians[2]);
      j = dr_dpw * rotate_dv(ua, wa) * r_bc_ * dpc;
    }
    return true;
  }

 private:
  // Eigen's q * v for q = (u, w): v + 2 w (u x v) + 2 u x (u x v).
  static Eigen::Vector3d rotate(const Eigen::Vector3d& u, double w, const Eigen::Vector3d& v) {
    const Eigen::Vector3d uv = 2.0 * u.cross(v);
    return v + w * uv + u.cross(uv);
  }
  static Eigen::Matrix3d rotate_dv(const Eigen::Vector3d& u, double w) {
    const Eigen::Matrix3d k = cross_matrix(u);
    return Eigen::Matrix3d::Identity() + 2.0 * w * k + 2.0 * k * k;
  }
  // d rotate / d (u x, u y, u z, w); conjugate: the rotation is by (-u, w), the columns still
  // with respect to u.
  static Eigen::Matrix<double, 3, 4> rotate_dq(const Eigen::Vector3d& u, double w,
                                               const Eigen::Vector3d& v, bool conjugate) {
    const Eigen::Vector3d uu = conjugate ? Eigen::Vector3d(-u) : u;
    Eigen::Matrix<double, 3, 4> out;
    const Eigen::Matrix3d du =
        -2.0 * w * cross_matrix(v) + 2.0 * (uu.dot(v) * Eigen::Matrix3d::Identity() +
                                            uu * v.transpose() - 2.0 * v * uu.transpose());
    out.leftCols<3>() = conjugate ? Eigen::Matrix3d(-du) : du;
    out.col(3) = 2.0 * uu.cross(v);
    return out;
  }
  static Eigen::Matrix3d cross_matrix(const Eigen::Vector3d& v) {
    Eigen::Matrix3d k;
    k << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
    return k;
  }

  VisualFactor f_;
  Eigen::Matrix3d r_bc_;
};

inline ceres::CostFunction* VisualFactor::create(const Eigen::Vector2d& observed_xy,
                                                 const CameraExtrinsic& extrinsic,
                                                 double sigma_normalized) {
  return new VisualCost(VisualFactor(observed_xy, extrinsic, sigma_normalized));
}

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
