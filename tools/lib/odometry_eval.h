// Odometry drift the KITTI way (Geiger et al. 2012): for every start pose along the drive and
// every segment length, the relative motion over the segment as estimated against the truth;
// translation drift is the norm of the relative error over the segment length (percent of the
// distance travelled), yaw drift the heading of the relative error's rotation per 100 m.
#pragma once

#include <Eigen/Geometry>
#include <span>
#include <string>
#include <vector>

namespace canyon {

struct OdometryEvalOptions {
  std::vector<double> segment_m{100.0};  // KITTI uses 100, 200, ..., 800 m
  int start_step = 10;                   // every start_step-th pose starts segments
};

struct OdometryDrift {
  int segments = 0;
  double translation_pct = 0.0;   // mean over segments of |t_err| / length
  double horizontal_pct = 0.0;    // the same for t_err's x, y in the start pose's frame
  double yaw_deg_per_100m = 0.0;  // mean over segments of |yaw_err| / length * 100 m
  double max_translation_pct = 0.0;
  double distance_m = 0.0;  // travelled by the truth over the poses
};

// estimated[i] and truth[i] are the poses (body to world, any two fixed frames) at the same
// instant, in time order.
OdometryDrift evaluate_odometry(std::span<const Eigen::Isometry3d> estimated,
                                std::span<const Eigen::Isometry3d> truth,
                                const OdometryEvalOptions& options = {});

std::string format_odometry_drift(const OdometryDrift& d, const std::string& label);

}  // namespace canyon
