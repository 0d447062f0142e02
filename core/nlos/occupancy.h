// What NLOS detection needs from a map: occupancy counts near a point. The LiDAR sliding-window
// map implements it; tests implement it over analytic point sets.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace canyon {

// Frame: ENU axes in metres with the origin at the newest LiDAR centre (the seed's Eq. 2 SWM
// frame after the body -> ENU rotation). Ground points are not in the map.
class OccupancyQuery {
 public:
  virtual ~OccupancyQuery() = default;
  // Number of map points within radius_m of p_m, counting stops at stop_after (the caller only
  // needs to know whether N_k > N_thres).
  virtual int count_within(const Eigen::Vector3d& p_m, double radius_m, int stop_after) const = 0;
  virtual std::size_t size() const = 0;
  // Conservative emptiness test for empty-space skipping: false only when no map point is
  // within radius_m of p_m (true may be answered for a sphere that is in fact empty).
  virtual bool maybe_occupied(const Eigen::Vector3d& p_m, double radius_m) const {
    return count_within(p_m, radius_m, 1) > 0;
  }
  // Empty-space skipping along a ray, for a map that can answer it from its index: of the
  // search points x_k = origin_m + (k * step_m) * dir, k = k_first .. k_first + count - 1
  // (count <= 64), sets bit k - k_first of *candidates for every x_k whose neighbourhood of
  // radius_m may hold a map point; every other x_k has none (N_k = 0). False when the map
  // cannot (the marcher then probes the empty space with maybe_occupied()).
  virtual bool ray_candidates(const Eigen::Vector3d& /*origin_m*/, const Eigen::Vector3d& /*dir*/,
                              double /*step_m*/, int /*k_first*/, int /*count*/,
                              double /*radius_m*/, std::uint64_t* /*candidates*/) const {
    return false;
  }
  // A box (query frame) holding every map point, so rays are only marched where they are
  // within a search radius of it; false when the map has no such bound (march everywhere).
  virtual bool bounds(Eigen::Vector3d* /*lo_m*/, Eigen::Vector3d* /*hi_m*/) const { return false; }
};

}  // namespace canyon
