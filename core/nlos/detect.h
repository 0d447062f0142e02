// Fast-search NLOS detection (seed Eq. 3-5, claim 9) and the map's elevation mask per azimuth.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>

#include "core/nlos/nlos_options.h"
#include "core/nlos/occupancy.h"

namespace canyon {

// Unit vector towards azimuth az (from north, clockwise) and elevation el in ENU.
inline Eigen::Vector3d enu_direction(double az_rad, double el_rad) {
  const double c = std::cos(el_rad);
  return {c * std::sin(az_rad), c * std::cos(az_rad), std::sin(el_rad)};
}

// Where a ray stopped. distance_m is k * step_m of the first blocked search point, +inf when
// the ray is clear up to max_distance_m.
struct RayResult {
  bool blocked = false;
  double distance_m = INFINITY;
  int queries = 0;  // map queries spent (count_within, maybe_occupied, ray_candidates)
};

// Marches search points x_k = x_0 + k * step_m * dir (Eq. 3-5, k = 1, 2, ...) and counts map
// neighbours within search_radius_m; blocked at the first k with N_k > N_thres, clear once
// k * step_m > max_distance_m. Stateless apart from the options: one instance may serve every
// satellite of an epoch.
//
// Empty-space skipping keeps the result exactly the plain march's (same k), only cheaper:
// - a map with an index (OccupancyQuery::ray_candidates, the sliding-window map) names, for a
//   window of kRayWindow search points at a time, the few whose neighbourhood may hold a point
//   (the ray passes through a block's box grown by the radius); only those are counted, in
//   order, and a resumed march keeps its window;
// - otherwise, when a sphere of radius R = kSkipFactor * search_radius_m around x_k holds no
//   point at all, every search point x_{k..k+m} with m * step_m <= R - search_radius_m has its
//   whole neighbourhood inside that sphere, so all of them have N = 0 and are skipped with one
//   query.
class RayMarcher {
 public:
  RayMarcher(const OccupancyQuery* map, const NlosOptions& options);

  // A march that can be resumed: the reflector search advances all its rays in lockstep.
  // A State belongs to one ray (origin and direction fixed across advance() calls).
  struct State {
    int k = 1;          // next search point index
    int fine_left = 0;  // points to query one by one before the next skip attempt
    bool blocked = false;
    bool done = false;  // blocked, or clear up to the limit
    int queries = 0;
    // Set on the first advance: the last index whose neighbourhood can reach the map's box.
    bool prepared = false;
    int k_reach = 0;
    // The map's candidate search points (OccupancyQuery::ray_candidates) for indices
    // window_k .. window_k + window_n - 1; a later round reuses them.
    int window_k = 0;
    int window_n = 0;
    std::uint64_t window = 0;
  };
  // Advances until the search point k would pass min(limit_m, max_distance_m) or a block is
  // found (state->k is then the blocked index). done is set when blocked or when limit_m
  // reached max_distance_m.
  void advance(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir, double limit_m,
               State* state) const;

  // dir must be a unit vector. max_m <= 0 means options.max_distance_m.
  RayResult march(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir,
                  double max_m = 0.0) const;
  // The same without empty-space skipping (Eq. 3-5 literally): the reference for tests.
  RayResult march_plain(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir,
                        double max_m = 0.0) const;
  // N_k > N_thres at p.
  bool blocked_at(const Eigen::Vector3d& p_m) const;

  const NlosOptions& options() const { return options_; }
  const OccupancyQuery* map() const { return map_; }

  static constexpr double kSkipFactor = 4.0;
  // Search points per OccupancyQuery::ray_candidates() call (a resumed march reuses a window).
  static constexpr int kRayWindow = 16;

 private:
  // k_horizon: the index the march will go to at most (its windows of candidates stop there).
  void advance_to(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir, int k_max,
                  int k_horizon, State* st) const;

  const OccupancyQuery* map_;
  NlosOptions options_;
  int threshold_ = 3;
  int skip_samples_ = 0;  // search points covered by one empty skip sphere
  int k_full_ = 0;        // the last search point index of a whole march (max_distance_m)
};

// The antenna phase centre in the map frame: the LiDAR centre (origin) plus the lever arm
// rotated by the LiDAR attitude (enu_from_lidar: LiDAR body -> ENU, from the AHRS).
Eigen::Vector3d antenna_in_map(const NlosOptions& options, const Eigen::Matrix3d& enu_from_lidar);

// Elevation mask of the map seen from origin_m: for each 1-deg azimuth bin i (evaluated at
// azimuth i + 0.5 deg) the elevation above which every ray is clear, found by marching down
// from 89 deg in kMaskCoarseStepDeg steps to the first blocked ray and bisecting the last
// clear/blocked pair to kMaskResolutionDeg. 0 where nothing blocks down to the horizon. A gap
// below the highest obstacle (under a tree crown, between buses) does not lower the mask:
// it answers "from which elevation up is this azimuth open sky".
inline constexpr int kMaskBins = 360;
inline constexpr double kMaskCoarseStepDeg = 1.0;
inline constexpr double kMaskResolutionDeg = 0.05;
inline constexpr double kMaskTopDeg = 89.0;
void elevation_mask_deg(const RayMarcher& marcher, const Eigen::Vector3d& origin_m,
                        std::span<double, kMaskBins> out_deg);

}  // namespace canyon
