// Fast-search NLOS detection (seed Eq. 3-5) and the map's elevation mask per azimuth.
#include "core/nlos/detect.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>

namespace canyon {

namespace {
int last_index(double limit_m, double step_m) {
  // floor() without the libm call (x86-64's baseline SSE2 has no rounding instruction).
  const double v = limit_m / step_m + 1e-9;
  const auto i = static_cast<int>(v);
  return i - (static_cast<double>(i) > v ? 1 : 0);
}
}  // namespace

RayMarcher::RayMarcher(const OccupancyQuery* map, const NlosOptions& options)
    : map_(map), options_(options) {
  threshold_ = static_cast<int>(std::lround(options.neighbour_threshold));
  const double free_m = (kSkipFactor - 1.0) * options.search_radius_m;
  skip_samples_ = std::max(0, static_cast<int>(std::floor(free_m / options.step_m + 1e-9)));
  k_full_ = last_index(options.max_distance_m, options.step_m);
}

bool RayMarcher::blocked_at(const Eigen::Vector3d& p_m) const {
  return map_->count_within(p_m, options_.search_radius_m, threshold_ + 1) > threshold_;
}

RayResult RayMarcher::march_plain(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir,
                                  double max_m) const {
  RayResult r;
  if (map_ == nullptr) return r;
  const double dd = options_.step_m;
  const int k_max = last_index(max_m > 0.0 ? max_m : options_.max_distance_m, dd);
  for (int k = 1; k <= k_max; ++k) {
    ++r.queries;
    if (blocked_at(origin_m + (k * dd) * dir)) {
      r.blocked = true;
      r.distance_m = k * dd;
      return r;
    }
  }
  return r;
}

namespace {
// Parameter interval [t0, t1] of the ray origin + t dir inside the box [lo, hi]; false if none.
bool ray_box(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, const Eigen::Vector3d& lo,
             const Eigen::Vector3d& hi, double* t0, double* t1) {
  double a = -INFINITY, b = INFINITY;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(dir[i]) < 1e-12) {
      if (origin[i] < lo[i] || origin[i] > hi[i]) return false;
      continue;
    }
    const double u = (lo[i] - origin[i]) / dir[i];
    const double v = (hi[i] - origin[i]) / dir[i];
    a = std::max(a, std::min(u, v));
    b = std::min(b, std::max(u, v));
  }
  *t0 = a;
  *t1 = b;
  return a <= b;
}
}  // namespace

void RayMarcher::advance_to(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir, int k_max,
                            int k_horizon, State* st) const {
  const double dd = options_.step_m;
  const double skip_radius_m = kSkipFactor * options_.search_radius_m;
  if (!st->prepared) {
    // Search points whose neighbourhood cannot reach the map's box have N = 0: the march only
    // visits the stretch of the ray within a search radius of the box (same k as the plain
    // march, fewer queries; the margin covers the float -> double rounding of the box).
    st->prepared = true;
    st->k_reach = k_horizon;
    Eigen::Vector3d lo, hi;
    if (map_->bounds(&lo, &hi)) {
      const Eigen::Vector3d pad = Eigen::Vector3d::Constant(options_.search_radius_m + 1e-3);
      double t0 = 0.0, t1 = 0.0;
      if (!ray_box(origin_m, dir, lo - pad, hi + pad, &t0, &t1)) {
        st->k_reach = 0;
      } else {
        const int k_first = static_cast<int>(std::ceil(std::max(t0, 0.0) / dd));
        if (st->k < k_first) {
          st->k = k_first;
          st->fine_left = 0;
        }
        const double k_t1 = std::floor(t1 / dd);
        st->k_reach = k_t1 < 0.0 ? 0 : static_cast<int>(std::min<double>(k_horizon, k_t1));
      }
    }
  }
  const int k_last = std::min(k_max, st->k_reach);
  // A map with an index names the few search points of each window that can hold a point
  // within the search radius; only those are counted, in order (the plain march's k).
  bool indexed = true;
  while (st->k <= k_last) {
    if (st->k >= st->window_k + st->window_n) {
      const int n = std::min(kRayWindow, st->k_reach - st->k + 1);
      if (!map_->ray_candidates(origin_m, dir, dd, st->k, n, options_.search_radius_m,
                                &st->window)) {
        indexed = false;
        break;
      }
      st->window_k = st->k;
      st->window_n = n;
      ++st->queries;
    }
    const int end = std::min(k_last, st->window_k + st->window_n - 1);
    const int span = end - st->k + 1;  // 1..64
    std::uint64_t candidates = st->window >> (st->k - st->window_k);
    if (span < 64) candidates &= (std::uint64_t{1} << span) - 1;
    for (; candidates != 0; candidates &= candidates - 1) {
      const int k = st->k + std::countr_zero(candidates);
      ++st->queries;
      if (blocked_at(origin_m + (k * dd) * dir)) {
        st->k = k;
        st->blocked = true;
        st->done = true;
        return;
      }
    }
    st->k = end + 1;
  }
  while (!indexed && st->k <= k_last) {
    const Eigen::Vector3d p = origin_m + (st->k * dd) * dir;
    if (st->fine_left == 0 && skip_samples_ > 0) {
      ++st->queries;
      if (!map_->maybe_occupied(p, skip_radius_m)) {
        st->k += skip_samples_ + 1;
        continue;
      }
      // Near a surface a skip would fail again and double the cost: query one by one for
      // the span the failed sphere covered.
      st->fine_left = skip_samples_ + 1;
    }
    ++st->queries;
    if (blocked_at(p)) {
      st->blocked = true;
      st->done = true;
      return;
    }
    if (st->fine_left > 0) --st->fine_left;
    ++st->k;
  }
  // Nothing up to k_max (the rest of the ray is outside the box's reach).
  st->k = std::max(st->k, k_max + 1);
}

void RayMarcher::advance(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir,
                         double limit_m, State* st) const {
  if (st->done) return;
  if (map_ == nullptr) {
    st->done = true;
    return;
  }
  advance_to(origin_m, dir, last_index(std::min(limit_m, options_.max_distance_m), options_.step_m),
             k_full_, st);
  if (limit_m >= options_.max_distance_m) st->done = true;
}

RayResult RayMarcher::march(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir,
                            double max_m) const {
  RayResult r;
  if (map_ == nullptr) return r;
  const double limit = max_m > 0.0 ? max_m : options_.max_distance_m;
  State st;
  const int k_max = last_index(limit, options_.step_m);
  advance_to(origin_m, dir, k_max, k_max, &st);
  r.queries = st.queries;
  if (st.blocked) {
    r.blocked = true;
    r.distance_m = st.k * options_.step_m;
  }
  return r;
}

Eigen::Vector3d antenna_in_map(const NlosOptions& o, const Eigen::Matrix3d& enu_from_lidar) {
  return enu_from_lidar * Eigen::Vector3d(o.antenna_x_m, o.antenna_y_m, o.antenna_z_m);
}

void elevation_mask_deg(const RayMarcher& marcher, const Eigen::Vector3d& origin_m,
                        std::span<double, kMaskBins> out_deg) {
  constexpr double kDeg = std::numbers::pi / 180.0;
  for (int i = 0; i < kMaskBins; ++i) {
    const double az = (i + 0.5) * kDeg;
    double clear_deg = kMaskTopDeg + kMaskCoarseStepDeg;  // above the top: taken as clear
    double blocked_deg = -1.0;
    for (double el = kMaskTopDeg; el >= 0.0; el -= kMaskCoarseStepDeg) {
      if (marcher.march(origin_m, enu_direction(az, el * kDeg)).blocked) {
        blocked_deg = el;
        break;
      }
      clear_deg = el;
    }
    if (blocked_deg < 0.0) {
      out_deg[i] = 0.0;
      continue;
    }
    while (clear_deg - blocked_deg > kMaskResolutionDeg) {
      const double mid = 0.5 * (clear_deg + blocked_deg);
      if (marcher.march(origin_m, enu_direction(az, mid * kDeg)).blocked) {
        blocked_deg = mid;
      } else {
        clear_deg = mid;
      }
    }
    out_deg[i] = std::min(clear_deg, 90.0);
  }
}

}  // namespace canyon
