// The ladder's last resort between fixes: the last fix moved forward with its velocity, turned by
// the IMU heading change when an attitude is known (dead reckoning), else straight on (hold).
// Pure and allocation-free once the solution's satellite list has its capacity.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

#include "core/gnss/solution.h"
#include "core/imu/imu_types.h"

namespace canyon {

struct MotionHoldOptions {
  double max_age_s = 5.0;         // the last fix is propagated this long, then nothing
  double accel_sigma_m_s2 = 2.0;  // unmodelled acceleration in the propagated covariance
};

class MotionHold {
 public:
  explicit MotionHold(const MotionHoldOptions& options = MotionHoldOptions{}) : options_(options) {
    last_fix_.sats.reserve(kMaxSatIndex);  // on_fix() copies into it without allocating
  }

  // A new fix measured at meas_ns (the receive-clock time of its epoch) with the IMU sample of
  // that time (null: none), whose heading the later propagations turn from.
  void on_fix(const PositionSolution& fix, std::int64_t meas_ns, const ImuSample* imu);
  void reset() { have_fix_ = false; }

  // The last fix at meas time t_ns into *out (satellites cleared, n_used 0, quality hold or
  // dead_reckoning): position along the constant-turn chord, velocity turned by the heading
  // change, covariance grown by the velocity's and the unmodelled acceleration's. False when
  // there is no fix, t_ns is before it or more than max_age_s after it, or the result is not
  // finite. *dt_s: the propagation interval; *used_imu: an IMU heading turned it.
  bool predict(std::int64_t t_ns, const ImuSample* imu, PositionSolution* out, double* dt_s,
               bool* used_imu) const;

  bool has_fix() const { return have_fix_; }
  std::int64_t fix_meas_ns() const { return fix_meas_ns_; }
  const PositionSolution& last_fix() const { return last_fix_; }

 private:
  MotionHoldOptions options_;
  PositionSolution last_fix_;
  bool have_fix_ = false;
  std::int64_t fix_meas_ns_ = 0;
  Eigen::Matrix3d enu_from_ecef_ = Eigen::Matrix3d::Identity();
  bool has_yaw_ = false;
  double yaw_rad_ = 0.0;
};

// Heading of the body x axis in ENU, counter-clockwise from east.
double yaw_enu_rad(const Eigen::Quaterniond& body_to_enu);

}  // namespace canyon
