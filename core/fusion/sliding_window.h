// The fusion core's sliding window: keyframes (pose p, q body-to-world; motion v, b_a, b_g) tied by
// IMU factors (imu_factor.h), with position factors from GNSS (position_factor.h), solved by Ceres
// under an iteration and time budget. When the window is full the oldest keyframe is
// marginalized: every factor on it is linearized at the current estimate, the Schur complement
// of its 15 tangent dimensions becomes a prior on the next keyframe (a linear factor with a
// fixed linearization point, first-estimate style), and the information it held is kept.
// LiDAR (seed A's LIO) and visual / double-differenced GNSS factors (seed B) are further cost
// functors on the same keyframe blocks.
//
// World frame: a local level frame (ENU at the caller's origin) with gravity (0, 0, -g).
// Pure: no threads, clocks or I/O. Ceres allocates inside solve(); the window itself keeps its
// keyframes in a deque (stable addresses for the parameter blocks).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <deque>
#include <vector>

#include "core/fusion/imu_preintegration.h"
#include "core/fusion/lidar_factor.h"
#include "core/fusion/vehicle_factor.h"

namespace canyon::fusion {

struct KeyframeState {
  double t_s = 0.0;
  std::array<double, 7> pose{0, 0, 0, 0, 0, 0, 1};  // p (3), q (x y z w)
  std::array<double, 9> motion{};                   // v (3), b_a (3), b_g (3)

  Eigen::Vector3d position() const { return {pose[0], pose[1], pose[2]}; }
  Eigen::Quaterniond attitude() const { return {pose[6], pose[3], pose[4], pose[5]}; }
  Eigen::Vector3d velocity() const { return {motion[0], motion[1], motion[2]}; }
  Eigen::Vector3d accel_bias() const { return {motion[3], motion[4], motion[5]}; }
  Eigen::Vector3d gyro_bias() const { return {motion[6], motion[7], motion[8]}; }
};

// Initial uncertainty of the first keyframe (1 sigma per axis).
struct KeyframePrior {
  double position_m = 1.0;
  double attitude_rad = 0.1;
  double velocity_m_s = 0.5;
  double accel_bias_m_s2 = 0.1;
  double gyro_bias_rad_s = 0.002;
};

// A solver time budget that never binds: offline solves and --fast replays stay deterministic
// (a wall-clock budget stops a solve at another iteration whenever the machine is loaded).
inline constexpr double kNoSolverBudget_s = 1e9;

struct WindowOptions {
  int max_keyframes = 10;  // keyframes kept; the oldest beyond is marginalized (0 = keep all)
  int max_iterations = 10;
  double max_solver_time_s = 0.03;  // wall clock; kNoSolverBudget_s: the iterations alone
  double gravity_m_s2 = 9.80665;
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();  // GNSS antenna in the body frame
  bool newest_covariance = false;  // solve() also computes the newest position's covariance
  // A keyframe whose bias estimate has moved this far from its IMU factor's linearisation point
  // has the interval integrated again at the estimate before the solve (the bias Jacobians
  // are first order: at 2e-3 rad/s over 1 s the rotation's second-order term is ~1e-6 rad).
  double reintegrate_gyro_bias_rad_s = 2e-3;
  double reintegrate_accel_bias_m_s2 = 0.05;
};

struct SolveReport {
  bool usable = false;
  int iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double solver_time_s = 0.0;
  int reintegrated = 0;  // IMU intervals integrated again at moved biases before the solve
};

class SlidingWindow {
 public:
  explicit SlidingWindow(const WindowOptions& options = WindowOptions{});

  // The first keyframe and its prior.
  void start(const KeyframeState& first, const KeyframePrior& prior);
  // A keyframe after the newest, with the IMU preintegrated between them (linearized at the newest
  // keyframe's biases); its initial estimate is the newest state propagated by `pre`.
  void add_keyframe(double t_s, const ImuPreintegration& pre);
  // A GNSS antenna position of the newest keyframe (world frame, covariance in m^2).
  void add_position(const Eigen::Vector3d& position_m, const Eigen::Matrix3d& cov_m2);
  // An AHRS attitude of the newest keyframe: its tilt (roll, pitch) enters, not its heading.
  void add_tilt(const Eigen::Quaterniond& body_to_world, double sigma_rad);
  // A vehicle motion constraint (no lateral / vertical velocity, vehicle_factor.h) on the
  // newest keyframe, replacing the one it had.
  void set_vehicle_constraint(const VehicleConstraint& c);
  // Keyframe i's LiDAR factor (its scan's plane matches), replacing the one it had: a LIO
  // associates again after each solve, as an ICP between iterations.
  void set_lidar(int i, const LidarScanCost& cost);
  // Moves every keyframe, the marginalization prior and the LiDAR factors' map by delta (world
  // frame): the map and its window re-anchored (seed A's claim 4). GNSS position and tilt
  // factors stay where they are.
  void translate(const Eigen::Vector3d& delta_m);
  // Solves the window, then (kYes) marginalizes down to max_keyframes. max_iterations > 0
  // replaces options.max_iterations for this solve (the time budget still applies).
  enum class Marginalize : std::uint8_t { kNo, kYes };
  SolveReport solve(Marginalize marginalize = Marginalize::kYes, int max_iterations = 0);

  bool started() const { return !keyframes_.empty(); }
  int size() const { return static_cast<int>(keyframes_.size()); }
  const KeyframeState& newest() const { return keyframes_.back().state; }
  const KeyframeState& keyframe(int i) const {
    return keyframes_[static_cast<std::size_t>(i)].state;
  }
  // The newest state moved to t_s by an IMU preintegration from it (prediction, dead reckoning).
  KeyframeState propagate(const ImuPreintegration& pre) const;
  const Eigen::Vector3d& gravity() const { return gravity_; }
  // The newest keyframe's position covariance (world frame, m^2) of the last solve() with
  // Marginalize::kYes and newest_covariance on, marginalized over the window
  // (ceres::Covariance); zero otherwise.
  const Eigen::Matrix3d& newest_position_cov() const { return newest_cov_; }
  const WindowOptions& options() const { return options_; }

 private:
  struct Keyframe {
    KeyframeState state;
    std::vector<ImuPreintegration> imu_to_next;  // 0 or 1 (the newest has none)
    std::vector<std::pair<Eigen::Vector3d, Eigen::Matrix3d>> positions;
    std::vector<std::pair<Eigen::Quaterniond, double>> tilts;
    std::vector<LidarScanCost> lidar;        // 0 or 1
    std::vector<VehicleConstraint> vehicle;  // 0 or 1
  };
  // Linear prior on the oldest keyframe: r = S (x [-] x0) + e.
  struct Prior {
    KeyframeState x0;
    Eigen::Matrix<double, 15, 15> sqrt_h = Eigen::Matrix<double, 15, 15>::Zero();
    Eigen::Matrix<double, 15, 1> e = Eigen::Matrix<double, 15, 1>::Zero();
  };
  void marginalize_oldest();

  WindowOptions options_;
  Eigen::Vector3d gravity_;
  std::deque<Keyframe> keyframes_;
  Prior prior_;
  Eigen::Matrix3d newest_cov_ = Eigen::Matrix3d::Zero();
};

}  // namespace canyon::fusion
