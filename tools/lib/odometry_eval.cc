#include "tools/lib/odometry_eval.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

namespace canyon {

OdometryDrift evaluate_odometry(std::span<const Eigen::Isometry3d> estimated,
                                std::span<const Eigen::Isometry3d> truth,
                                const OdometryEvalOptions& options) {
  OdometryDrift out;
  const std::size_t n = std::min(estimated.size(), truth.size());
  if (n < 2) return out;
  std::vector<double> dist(n, 0.0);
  for (std::size_t i = 1; i < n; ++i) {
    dist[i] = dist[i - 1] + (truth[i].translation() - truth[i - 1].translation()).norm();
  }
  out.distance_m = dist[n - 1];
  double sum_t = 0.0, sum_h = 0.0, sum_yaw = 0.0;
  const auto step = static_cast<std::size_t>(std::max(1, options.start_step));
  for (std::size_t i = 0; i < n; i += step) {
    for (const double len : options.segment_m) {
      const auto it = std::lower_bound(dist.begin() + static_cast<std::ptrdiff_t>(i), dist.end(),
                                       dist[i] + len);
      if (it == dist.end()) continue;
      const auto j = static_cast<std::size_t>(it - dist.begin());
      const Eigen::Isometry3d rel_t = truth[i].inverse() * truth[j];
      const Eigen::Isometry3d rel_e = estimated[i].inverse() * estimated[j];
      const Eigen::Isometry3d err = rel_t.inverse() * rel_e;
      const double t_pct = err.translation().norm() / len * 100.0;
      const double yaw = std::atan2(err.linear()(1, 0), err.linear()(0, 0));
      sum_t += t_pct;
      sum_h += err.translation().head<2>().norm() / len * 100.0;
      sum_yaw += std::abs(yaw) * 180.0 / std::numbers::pi / len * 100.0;
      out.max_translation_pct = std::max(out.max_translation_pct, t_pct);
      ++out.segments;
    }
  }
  if (out.segments > 0) {
    out.translation_pct = sum_t / out.segments;
    out.horizontal_pct = sum_h / out.segments;
    out.yaw_deg_per_100m = sum_yaw / out.segments;
  }
  return out;
}

std::string format_odometry_drift(const OdometryDrift& d, const std::string& label) {
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "%s: %d segments over %.0f m: translation drift %.3f %% (max %.3f %%, horizontal "
                "%.3f %%), yaw drift %.4f deg/100 m",
                label.c_str(), d.segments, d.distance_m, d.translation_pct, d.max_translation_pct,
                d.horizontal_pct, d.yaw_deg_per_100m);
  return buf;
}

}  // namespace canyon
