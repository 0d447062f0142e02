// Analytic scenes for the LiDAR tests and benchmarks (the simulator's closed-form street): a
// street (ground, two facades, a box) ray cast with an HDL-32E-like beam pattern from a moving
// sensor, with the truth label of every return.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <utility>
#include <vector>

#include "core/lidar/deskew.h"
#include "core/lidar/point_cloud.h"

namespace canyon::testing {

enum class Surface : std::uint8_t { kGround, kFacade, kBox };

struct StreetScene {
  double half_width_m = 11.0;  // facades at y = +-half_width_m
  double facade_height_m = 35.0;
  double facade_bottom_m = -1.0;  // below the road (relative to it): walls have foundations
  bool facades = true;
  double ground_grade = 0.0;  // ground z = grade * x
  bool ground = true;
  std::vector<Eigen::AlignedBox3d> boxes;  // e.g. a parked bus

  // Nearest hit along o + s d (d unit) within max_range_m.
  std::optional<std::pair<double, Surface>> cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                                 double max_range_m) const {
    double best = max_range_m;
    std::optional<Surface> label;
    if (ground) {
      // n . p = 0 with n = (-grade, 0, 1).
      const Eigen::Vector3d n(-ground_grade, 0.0, 1.0);
      const double den = n.dot(d);
      if (std::abs(den) > 1e-12) {
        const double s = -n.dot(o) / den;
        if (s > 1e-6 && s < best) {
          best = s;
          label = Surface::kGround;
        }
      }
    }
    if (facades) {
      for (const double y : {half_width_m, -half_width_m}) {
        if (std::abs(d.y()) < 1e-12) continue;
        const double s = (y - o.y()) / d.y();
        if (s <= 1e-6 || s >= best) continue;
        const Eigen::Vector3d p = o + s * d;
        if (p.z() > ground_grade * p.x() + facade_bottom_m && p.z() < facade_height_m) {
          best = s;
          label = Surface::kFacade;
        }
      }
    }
    for (const Eigen::AlignedBox3d& b : boxes) {
      double t0 = 0.0;
      double t1 = best;
      bool hit = true;
      for (int k = 0; k < 3 && hit; ++k) {
        if (std::abs(d(k)) < 1e-12) {
          hit = o(k) >= b.min()(k) && o(k) <= b.max()(k);
          continue;
        }
        double a = (b.min()(k) - o(k)) / d(k);
        double c = (b.max()(k) - o(k)) / d(k);
        if (a > c) std::swap(a, c);
        t0 = std::max(t0, a);
        t1 = std::min(t1, c);
        hit = t0 <= t1;
      }
      if (hit && t0 > 1e-6 && t0 < best) {
        best = t0;
        label = Surface::kBox;
      }
    }
    if (!label) return std::nullopt;
    return std::make_pair(best, *label);
  }
};

// Sensor trajectory: constant velocity and yaw rate, level, starting at pose0.
struct Trajectory {
  Eigen::Vector3d p0_m = Eigen::Vector3d(0, 0, 1.9);
  double yaw0_rad = 0.0;
  Eigen::Vector3d v_m_s = Eigen::Vector3d::Zero();
  double yaw_rate_rad_s = 0.0;
  double pitch_rad = 0.0;  // constant, e.g. following a graded road

  Eigen::Isometry3d pose(double t_s) const {
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.linear() = (Eigen::AngleAxisd(yaw0_rad + yaw_rate_rad_s * t_s, Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitY()))
                     .toRotationMatrix();
    p.translation() = p0_m + v_m_s * t_s;
    return p;
  }
};

struct SyntheticScan {
  PointCloud cloud;                    // sensor frame at each point's time
  std::vector<Surface> labels;         // per point
  std::vector<Eigen::Vector3d> world;  // exact hit points (before range noise)
};

// HDL-32E vertical angles (-30.67 .. +10.67 deg in 1.33 deg steps), `azimuths` firings per
// revolution over period_ns, ring 0 = lowest beam. Range noise is a deterministic uniform
// +-noise_m (LCG) so tests are repeatable.
template <typename Traj>  // anything with Eigen::Isometry3d pose(double t_s): the LiDAR's pose
SyntheticScan cast_scan(const StreetScene& scene, const Traj& traj, std::int64_t t_start_ns,
                        int azimuths = 1800, std::int64_t period_ns = 100'000'000,
                        double noise_m = 0.0, double max_range_m = 100.0, std::uint32_t seed = 1) {
  SyntheticScan out;
  out.cloud.t_start_mono_ns = t_start_ns;
  out.cloud.rings = 32;
  std::uint32_t lcg = seed;
  const double deg = std::numbers::pi / 180.0;
  for (int a = 0; a < azimuths; ++a) {
    const auto dt_ns = static_cast<std::int32_t>(period_ns * a / azimuths);
    const double t_s = static_cast<double>(t_start_ns + dt_ns) * 1e-9;
    const Eigen::Isometry3d pose = traj.pose(t_s);
    const double az = 2.0 * std::numbers::pi * a / azimuths;
    for (int ring = 0; ring < 32; ++ring) {
      const double el = (-30.67 + 1.33 * ring) * deg;
      const Eigen::Vector3d d_l(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                                std::sin(el));
      const Eigen::Vector3d d_w = pose.linear() * d_l;
      const auto hit = scene.cast(pose.translation(), d_w, max_range_m);
      if (!hit) continue;
      lcg = lcg * 1664525U + 1013904223U;
      const double u = (static_cast<double>(lcg >> 8) / 16777216.0) * 2.0 - 1.0;
      const double range = hit->first + noise_m * u;
      const Eigen::Vector3d x = d_l * range;
      LidarPoint p;
      p.x_m = static_cast<float>(x.x());
      p.y_m = static_cast<float>(x.y());
      p.z_m = static_cast<float>(x.z());
      p.dt_ns = dt_ns;
      p.ring = static_cast<std::uint16_t>(ring);
      out.cloud.points.push_back(p);
      out.labels.push_back(hit->second);
      out.world.push_back(pose.translation() + d_w * hit->first);
    }
  }
  return out;
}

// A LiDAR mounted on a body that follows `body` (lever arm and rotation from body_T_lidar).
struct MountedTrajectory {
  Trajectory body;
  Eigen::Isometry3d body_T_lidar = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d pose(double t_s) const { return body.pose(t_s) * body_T_lidar; }
};

// AHRS samples of the trajectory's attitude at rate_hz over [t0, t1] ns, plus an optional
// constant attitude error (applied in the world frame).
inline std::vector<AttitudeSample> attitude_samples(
    const Trajectory& traj, std::int64_t t0_ns, std::int64_t t1_ns, double rate_hz = 100.0,
    const Eigen::Matrix3d& error = Eigen::Matrix3d::Identity()) {
  std::vector<AttitudeSample> out;
  const auto step = static_cast<std::int64_t>(1e9 / rate_hz);
  for (std::int64_t t = t0_ns - step; t <= t1_ns + step; t += step) {
    AttitudeSample s;
    s.t_ns = t;
    s.q_enu_body = Eigen::Quaterniond(error * traj.pose(static_cast<double>(t) * 1e-9).linear());
    out.push_back(s);
  }
  return out;
}

inline std::vector<Eigen::Vector3f> xyz(const PointCloud& c) {
  std::vector<Eigen::Vector3f> v;
  v.reserve(c.points.size());
  for (const LidarPoint& p : c.points) v.emplace_back(p.x_m, p.y_m, p.z_m);
  return v;
}

}  // namespace canyon::testing
