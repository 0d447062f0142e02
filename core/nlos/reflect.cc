// Reflector search in the LiDAR map and the excess path of the reflected NLOS signal.
#include "core/nlos/reflect.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace canyon {

double reflection_excess_m(double wall_distance_m, const Eigen::Vector3d& normal,
                           const Eigen::Vector3d& sat_dir) {
  const double ns = normal.dot(sat_dir);
  if (!(ns > 0.0)) return NAN;
  return 2.0 * wall_distance_m * ns;
}

ReflectorSearch::ReflectorSearch(const RayMarcher* marcher) : marcher_(marcher) {
  const double alpha_deg = marcher->options().azimuth_resolution_deg;
  n_az_ = std::max(4, static_cast<int>(std::lround(360.0 / alpha_deg)));
  alpha_rad_ = 2.0 * std::numbers::pi / n_az_;
  rays_.resize(static_cast<std::size_t>(n_az_));
  round_hits_.reserve(static_cast<std::size_t>(n_az_));
}

void ReflectorSearch::refine(int i) {
  Ray& ray = rays_[static_cast<std::size_t>(i)];
  if (ray.refined) return;
  const double dd = marcher_->options().step_m;
  double hi = ray.state.k * dd;
  double lo = hi - dd;
  for (int it = 0; it < kRefineIterations; ++it) {
    const double mid = 0.5 * (lo + hi);
    ++out_->queries;
    if (marcher_->blocked_at(antenna_m_ + mid * ray.dir)) {
      hi = mid;
    } else {
      lo = mid;
    }
  }
  ray.hit_m = hi;
  ray.hit_point = antenna_m_ + hi * ray.dir;
  ray.refined = true;
}

bool ReflectorSearch::blocked_within(int i, double limit_m) {
  Ray& ray = rays_[static_cast<std::size_t>(i)];
  if (!ray.state.done) marcher_->advance(antenna_m_, ray.dir, limit_m, &ray.state);
  if (!ray.state.blocked) return false;
  if (ray.state.k * marcher_->options().step_m > limit_m) return false;
  refine(i);
  return true;
}

bool ReflectorSearch::facade_normal(int i, Eigen::Vector3d* normal) {
  const Ray& ray = rays_[static_cast<std::size_t>(i)];
  const NlosOptions& o = marcher_->options();
  const double t = ray.hit_m;
  const int m = std::clamp(static_cast<int>(std::ceil(kNormalBaselineM / (t * alpha_rad_))), 1,
                           kMaxNormalHalfWindow);
  // Same-surface test: a neighbour's hit may differ by the sampling (step + radius) plus what
  // an oblique facade adds per ray (up to ~80 deg incidence, tan = 5.7).
  double sx = 0.0, sy = 0.0, sxx = 0.0, syy = 0.0, sxy = 0.0;
  int n = 0;
  for (int j = -m; j <= m; ++j) {
    const int idx = wrap(i + j);
    const double cont_m = 2.0 * (o.step_m + o.search_radius_m) + 5.7 * t * std::abs(j) * alpha_rad_;
    if (j != 0 && !blocked_within(idx, t + cont_m)) continue;
    const Ray& nb = rays_[static_cast<std::size_t>(idx)];
    if (std::abs(nb.hit_m - t) > cont_m) continue;
    const double x = nb.hit_point.x(), y = nb.hit_point.y();
    sx += x;
    sy += y;
    sxx += x * x;
    syy += y * y;
    sxy += x * y;
    ++n;
  }
  Eigen::Vector3d nrm;
  const Eigen::Vector3d to_antenna = antenna_m_ - ray.hit_point;
  if (n >= 3) {
    const double mx = sx / n, my = sy / n;
    const double cxx = sxx / n - mx * mx, cyy = syy / n - my * my, cxy = sxy / n - mx * my;
    // Principal direction of the horizontal hit trace = the facade line; normal across it.
    const double theta = 0.5 * std::atan2(2.0 * cxy, cxx - cyy);
    nrm = Eigen::Vector3d(-std::sin(theta), std::cos(theta), 0.0);
  } else {
    nrm = Eigen::Vector3d(to_antenna.x(), to_antenna.y(), 0.0);
    const double h = nrm.norm();
    if (h < 1e-9) return false;
    nrm /= h;
  }
  if (nrm.dot(to_antenna) < 0.0) nrm = -nrm;
  *normal = nrm;
  return true;
}

Reflection ReflectorSearch::search(const Eigen::Vector3d& antenna_m, double sat_az_rad,
                                   double sat_el_rad, ReflectedRayCheck* check) {
  Reflection result;
  out_ = &result;
  antenna_m_ = antenna_m;
  const NlosOptions& o = marcher_->options();
  const double cos_el = std::cos(sat_el_rad);
  // A vertical facade cannot mirror a near-zenith signal into a ray of the same elevation
  // with a usable azimuth (and the arrival rays degenerate to one).
  if (marcher_->map() == nullptr || !(cos_el > 1e-3)) return result;
  const Eigen::Vector3d s = enu_direction(sat_az_rad, sat_el_rad);
  // A vertical facade mirroring s into an arrival azimuth Delta away from the satellite's has
  // s . n = cos(el) sin(|Delta| / 2); below kMinLeaveRate the candidate would be rejected as
  // grazing anyway, so those arrival azimuths are not marched at all (done from the start).
  const double min_half = std::min(1.0, kMinLeaveRate / cos_el);
  const double min_delta_rad = 2.0 * std::asin(min_half);
  for (int i = 0; i < n_az_; ++i) {
    Ray& ray = rays_[static_cast<std::size_t>(i)];
    ray = Ray{};
    ray.dir = enu_direction(i * alpha_rad_, sat_el_rad);
    const double delta =
        std::abs(std::remainder(i * alpha_rad_ - sat_az_rad, 2.0 * std::numbers::pi));
    if (delta < min_delta_rad) ray.state.done = true;
  }
  const double dd = o.step_m;
  const double r = o.search_radius_m;
  const double cos_tol = std::cos(o.specular_tolerance_deg * std::numbers::pi / 180.0);
  int best = -1;
  double t_round = 0.0;
  while (best < 0 && t_round < o.max_distance_m) {
    const double t_prev = t_round;
    t_round = std::min(t_round + kRoundM, o.max_distance_m);
    round_hits_.clear();
    for (int i = 0; i < n_az_; ++i) {
      Ray& ray = rays_[static_cast<std::size_t>(i)];
      marcher_->advance(antenna_m, ray.dir, t_round, &ray.state);
      // Also rays blocked ahead of the round by a neighbour's normal fit, once due.
      if (ray.state.blocked && ray.state.k * dd <= t_round && ray.state.k * dd > t_prev) {
        round_hits_.push_back(i);
      }
    }
    std::sort(round_hits_.begin(), round_hits_.end(), [this](int a, int b) {
      const int ka = rays_[static_cast<std::size_t>(a)].state.k;
      const int kb = rays_[static_cast<std::size_t>(b)].state.k;
      return ka != kb ? ka < kb : a < b;
    });
    for (int i : round_hits_) {
      Ray& ray = rays_[static_cast<std::size_t>(i)];
      // Candidates of the same round further than the best by more than a step cannot win.
      if (result.found && ray.state.k * dd > result.path_m + dd) {
        break;
      }
      ++result.candidates;
      // Cheap test first: from the last clear search point, a reflector whose satellite lies
      // behind its own surface is blocked within a couple of radii.
      const Eigen::Vector3d p_clear = antenna_m + ((ray.state.k - 1) * dd) * ray.dir;
      RayResult near = marcher_->march(p_clear, s, 2.0 * r + dd);
      result.queries += near.queries;
      if (near.blocked) {
        ++result.rejected_blocked;
        continue;
      }
      refine(i);
      Eigen::Vector3d n;
      if (!facade_normal(i, &n)) {
        ++result.rejected_specular;
        continue;
      }
      // Specular test: the facade mirrors s into u = s - 2 (s.n) n, which must be (within the
      // tolerance) the arrival ray; and the satellite must be in front of the facade.
      const double sn = s.dot(n);
      const Eigen::Vector3d mirrored = s - 2.0 * sn * n;
      if (!(sn > 0.0) || mirrored.dot(ray.dir) < cos_tol) {
        ++result.rejected_specular;
        continue;
      }
      // The candidate ray is within the tolerance of the specular direction; the reflection
      // itself travels the exact mirror ray m. It must meet this facade (surface plane
      // n.x = n.hit - r, see the class comment) where the map has it, unoccluded: its own
      // march must block about r / |n.m| before the plane (a dense surface) and no earlier
      // than a step before that (something else in front), nor pass it (beyond the facade's
      // edge the mirror ray finds no wall).
      const double plane_c = n.dot(ray.hit_point) - r;
      const double nm = n.dot(mirrored);
      const double t_spec = (plane_c - n.dot(antenna_m)) / nm;
      if (!(nm < -1e-6) || !(t_spec > 0.0)) {
        ++result.rejected_specular;
        continue;
      }
      const double early_m = r / -nm;
      RayResult spec = marcher_->march(antenna_m, mirrored, t_spec + dd);
      result.queries += spec.queries;
      if (!spec.blocked || spec.distance_m < t_spec - early_m - dd - 1e-9) {
        ++result.rejected_specular;
        continue;
      }
      const Eigen::Vector3d p_spec = antenna_m + t_spec * mirrored;
      // The reflection point must see the satellite. Its path leaves the facade at the rate
      // s.n per metre, so the facade's own points fill the search sphere for the first
      // r / (s.n) metres: start there. Below s.n = kMinLeaveRate (incidence beyond ~78 deg)
      // the map cannot tell a grazing reflection from the facade itself.
      if (sn < kMinLeaveRate) {
        ++result.rejected_specular;
        continue;
      }
      const Eigen::Vector3d start = p_spec + ((r + 0.5 * dd) / sn) * s;
      RayResult clear = marcher_->march(start, s);
      result.queries += clear.queries;
      if (clear.blocked) {
        ++result.rejected_blocked;
        continue;
      }
      if (result.found && t_spec >= result.path_m) continue;
      if (check != nullptr && check->blocked(p_spec, n, s, &result.queries)) {
        ++result.rejected_by_check;
        continue;
      }
      best = i;
      result.found = true;
      result.path_m = t_spec;
      result.point_m = p_spec;
      result.normal = n;
      result.arrival_az_rad = std::atan2(mirrored.x(), mirrored.y());
      if (result.arrival_az_rad < 0.0) result.arrival_az_rad += 2.0 * std::numbers::pi;
      // Perpendicular distance antenna -> surface plane.
      result.wall_distance_m = n.dot(antenna_m) - plane_c;
      result.excess_m = reflection_excess_m(result.wall_distance_m, n, s);
    }
  }
  for (const Ray& ray : rays_) result.ring_queries += ray.state.queries;
  result.queries += result.ring_queries;
  out_ = nullptr;
  return result;
}

}  // namespace canyon
