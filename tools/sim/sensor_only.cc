// Sensor-only simulation: truth spline trajectory, road-following scene, phase-locked LiDAR
// segments, continuous AHRS stream, and the model's true sky mask per GNSS epoch.
#include "tools/sim/sensor_only.h"

#include <GeographicLib/LocalCartesian.hpp>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <optional>
#include <thread>

#include "core/geo/geodesy.h"
#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "tools/sim/building_import.h"
#include "tools/sim/fisheye_sim.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/imu_sim.h"
#include "tools/sim/lidar_sim.h"
#include "tools/sim/pcap_writer.h"
#include "tools/sim/xbus_writer.h"

namespace canyon::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kRadToDeg = 180.0 / kPi;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kYawGridS = 0.1;           // heading samples for the smoothing
constexpr double kRoadTableS = 0.01;        // road height lookup step (the car climbs < 1 cm in it)
constexpr float kRoadReflectivity = 0.15F;  // asphalt, as the scene's own ground
constexpr double kGroundNodeM = 2.0;        // TruthGround: track sampling
constexpr double kGroundToleranceM = 1e-4;  // ray-ground crossing, vertical
constexpr int kGroundNewtonIterations = 8;
constexpr float kGroundPassS = 30.0F;  // TruthGround: track this far apart in time, another pass
constexpr double kGroundBlendM = 5.0;  // TruthGround: the passes' blend
// The revolution boundary sits this far before the earliest epoch phase: the last firing of a
// revolution must be strictly before the epoch it serves.
constexpr std::int64_t kWrapMarginNs = 500'000;
// A truth fix this close outside the span is still usable (held): receiver time tags sit a few
// ms off the GT's whole seconds.
constexpr double kTruthHoldS = 0.05;

std::string tow_text(GnssTime t) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3f", t.tow_s());
  return buf;
}

std::int64_t floor_div(std::int64_t a, std::int64_t b) {
  std::int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}

std::int64_t floor_mod(std::int64_t a, std::int64_t b) { return a - floor_div(a, b) * b; }

}  // namespace

// ---- trajectory -------------------------------------------------------------------------------

TruthTrajectory::Spline TruthTrajectory::make_spline(const std::vector<double>& x,
                                                     const std::vector<double>& y) {
  // Natural cubic spline (m_0 = m_n = 0), tridiagonal system by the Thomas algorithm.
  const std::size_t n = x.size();
  Spline s;
  s.y = y;
  s.m.assign(n, 0.0);
  if (n < 3) return s;
  std::vector<double> c(n, 0.0), d(n, 0.0);
  for (std::size_t i = 1; i + 1 < n; ++i) {
    const double h0 = x[i] - x[i - 1], h1 = x[i + 1] - x[i];
    const double a = h0 / 6.0, b = (h0 + h1) / 3.0, cc = h1 / 6.0;
    const double r = (y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0;
    const double denom = b - a * c[i - 1];
    c[i] = cc / denom;
    d[i] = (r - a * d[i - 1]) / denom;
  }
  for (std::size_t i = n - 2; i >= 1; --i) {
    s.m[i] = d[i] - c[i] * s.m[i + 1];
    if (i == 1) break;
  }
  return s;
}

void TruthTrajectory::eval_on(const std::vector<double>& x, const Spline& s, double t, double* y,
                              double* dy, double* ddy) const {
  const std::size_t n = x.size();
  if (t <= x.front() || t >= x.back() || n < 2) {
    // Held outside the span: position of the end, no motion.
    const std::size_t i = t <= x.front() ? 0 : n - 1;
    *y = s.y[i];
    if (dy != nullptr) *dy = 0.0;
    if (ddy != nullptr) *ddy = 0.0;
    return;
  }
  const std::size_t i1 =
      static_cast<std::size_t>(std::upper_bound(x.begin(), x.end(), t) - x.begin());
  const std::size_t i0 = i1 - 1;
  const double h = x[i1] - x[i0];
  const double a = (x[i1] - t) / h, b = (t - x[i0]) / h;
  const double m0 = s.m[i0], m1 = s.m[i1];
  *y = a * s.y[i0] + b * s.y[i1] + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
  if (dy != nullptr) {
    *dy = (s.y[i1] - s.y[i0]) / h - (3.0 * a * a - 1.0) / 6.0 * h * m0 +
          (3.0 * b * b - 1.0) / 6.0 * h * m1;
  }
  if (ddy != nullptr) *ddy = a * m0 + b * m1;
}

void TruthTrajectory::eval(const Spline& s, double t, double* y, double* dy, double* ddy) const {
  eval_on(knots_s_, s, t, y, dy, ddy);
}

Result<TruthTrajectory> TruthTrajectory::build(const std::vector<TruthFix>& fixes,
                                               const Eigen::Vector3d& origin_llh, GnssTime t0,
                                               double duration_s,
                                               const TruthTrajectoryOptions& options) {
  if (fixes.size() < 2) return Error{"truth: fewer than 2 fixes"};
  if (!(duration_s > 0.0)) return Error{"truth: empty time span"};
  if (!(options.stopped_speed_m_s >= 0.0 && options.stopped_speed_m_s <= 5.0)) {
    return Error{"stopped_speed_m_s: " + std::to_string(options.stopped_speed_m_s) +
                 " outside [0, 5] m/s"};
  }
  if (!(options.heading_smoothing_s >= 0.0 && options.heading_smoothing_s <= 10.0)) {
    return Error{"heading_smoothing_s: " + std::to_string(options.heading_smoothing_s) +
                 " outside [0, 10] s"};
  }
  if (!(options.pitch_smoothing_m >= 0.0 && options.pitch_smoothing_m <= 100.0)) {
    return Error{"pitch_smoothing_m: " + std::to_string(options.pitch_smoothing_m) +
                 " outside [0, 100] m"};
  }
  TruthTrajectory tr;
  tr.t0_ = t0;
  tr.duration_s_ = duration_s;
  const GeographicLib::LocalCartesian enu(origin_llh.x() * kRadToDeg, origin_llh.y() * kRadToDeg,
                                          origin_llh.z(), GeographicLib::Geocentric::WGS84());
  std::vector<double> e, n, u;
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    const double ts = fixes[i].t - t0;
    if (!tr.knots_s_.empty() && !(ts > tr.knots_s_.back())) {
      return Error{"truth: fixes not strictly increasing in time at TOW " + tow_text(fixes[i].t)};
    }
    const Eigen::Vector3d llh = geo::ecef_to_llh(fixes[i].ecef_m);
    double ex = 0, ny = 0, uz = 0;
    enu.Forward(llh.x() * kRadToDeg, llh.y() * kRadToDeg, llh.z(), ex, ny, uz);
    tr.knots_s_.push_back(ts);
    e.push_back(ex);
    n.push_back(ny);
    u.push_back(uz);
  }
  tr.e_ = make_spline(tr.knots_s_, e);
  tr.n_ = make_spline(tr.knots_s_, n);
  tr.u_ = make_spline(tr.knots_s_, u);

  // Heading from the direction of motion on a fine grid, held while stopped.
  const double t_a = tr.knots_s_.front(), t_b = tr.knots_s_.back();
  const auto samples = static_cast<std::size_t>(std::floor((t_b - t_a) / kYawGridS)) + 1;
  std::vector<double> grid(samples), yaw(samples, 0.0);
  std::vector<bool> known(samples, false);
  double prev = 0.0;
  bool have_prev = false;
  for (std::size_t k = 0; k < samples; ++k) {
    grid[k] = t_a + static_cast<double>(k) * kYawGridS;
    double ve = 0, vn = 0, dummy = 0;
    tr.eval(tr.e_, grid[k], &dummy, &ve, nullptr);
    tr.eval(tr.n_, grid[k], &dummy, &vn, nullptr);
    if (std::hypot(ve, vn) >= options.stopped_speed_m_s && std::hypot(ve, vn) > 0.0) {
      double a = std::atan2(vn, ve);  // yaw: body x from east, counter-clockwise
      if (have_prev) a = prev + std::remainder(a - prev, 2.0 * kPi);  // unwrap
      yaw[k] = a;
      known[k] = true;
      prev = a;
      have_prev = true;
    } else if (have_prev) {
      yaw[k] = prev;
      known[k] = true;
    }
  }
  if (!have_prev) return Error{"truth: the vehicle never moves, no heading from the trajectory"};
  // A drive that starts standing takes its first moving heading.
  const std::size_t first_known =
      static_cast<std::size_t>(std::find(known.begin(), known.end(), true) - known.begin());
  for (std::size_t k = 0; k < first_known; ++k) yaw[k] = yaw[first_known];
  std::vector<double> smooth = yaw;
  if (options.heading_smoothing_s > 0.0) {
    const double sigma = options.heading_smoothing_s;
    const int half = static_cast<int>(std::ceil(3.0 * sigma / kYawGridS));
    std::vector<double> w(static_cast<std::size_t>(2 * half + 1));
    for (std::size_t m = 0; m < w.size(); ++m) {
      const double dt = static_cast<double>(static_cast<int>(m) - half) * kYawGridS;
      w[m] = std::exp(-0.5 * dt * dt / (sigma * sigma));
    }
    for (std::size_t k = 0; k < samples; ++k) {
      double sum = 0.0, wsum = 0.0;
      for (std::size_t m = 0; m < w.size(); ++m) {
        const long long idx = static_cast<long long>(k) + static_cast<long long>(m) - half;
        if (idx < 0 || idx >= static_cast<long long>(samples)) continue;
        sum += w[m] * yaw[static_cast<std::size_t>(idx)];
        wsum += w[m];
      }
      smooth[k] = sum / wsum;
    }
  }
  tr.yaw_knots_s_ = grid;
  tr.yaw_ = make_spline(grid, smooth);

  // Pitch: the grade along the track, a line z(s) fitted over the distance s travelled with
  // Gaussian weights of sigma pitch_smoothing_m, each grid sample weighted by the distance it
  // stands for (a stop adds nothing; its pitch is that of the road where it stands).
  std::vector<double> pitch(samples, 0.0), road(samples, 0.0);
  if (options.pitch_smoothing_m > 0.0) {
    std::vector<double> dist(samples, 0.0), z(samples, 0.0), ds(samples, 0.0);
    double vh_prev = 0.0;
    for (std::size_t k = 0; k < samples; ++k) {
      double ve = 0, vn = 0, dummy = 0;
      tr.eval(tr.e_, grid[k], &dummy, &ve, nullptr);
      tr.eval(tr.n_, grid[k], &dummy, &vn, nullptr);
      tr.eval(tr.u_, grid[k], &z[k], nullptr, nullptr);
      const double vh = std::hypot(ve, vn);
      if (k > 0) dist[k] = dist[k - 1] + 0.5 * (vh_prev + vh) * kYawGridS;
      vh_prev = vh;
    }
    for (std::size_t k = 0; k < samples; ++k) {
      const double a = k > 0 ? dist[k - 1] : dist[k];
      const double b = k + 1 < samples ? dist[k + 1] : dist[k];
      ds[k] = 0.5 * (b - a);
    }
    const double sigma = options.pitch_smoothing_m, reach = 3.0 * sigma;
    std::size_t lo = 0, hi = 0;
    for (std::size_t k = 0; k < samples; ++k) {
      while (dist[lo] < dist[k] - reach) ++lo;
      while (hi + 1 < samples && dist[hi + 1] <= dist[k] + reach) ++hi;
      double sw = 0.0, ss = 0.0, sz = 0.0;
      for (std::size_t j = lo; j <= hi; ++j) {
        const double d = (dist[j] - dist[k]) / sigma;
        const double w = ds[j] * std::exp(-0.5 * d * d);
        sw += w;
        ss += w * dist[j];
        sz += w * z[j];
      }
      if (!(sw > 0.0)) {
        road[k] = z[k];
        continue;
      }
      const double s_mean = ss / sw, z_mean = sz / sw;
      double sxx = 0.0, sxz = 0.0;
      for (std::size_t j = lo; j <= hi; ++j) {
        const double d = (dist[j] - dist[k]) / sigma;
        const double w = ds[j] * std::exp(-0.5 * d * d);
        sxx += w * (dist[j] - s_mean) * (dist[j] - s_mean);
        sxz += w * (dist[j] - s_mean) * (z[j] - z_mean);
      }
      // Less than a few centimetres of track in the window: no grade to fit.
      const double slope = sxx > 1e-4 * sw ? sxz / sxx : 0.0;
      pitch[k] = std::atan(slope);
      road[k] = z_mean + slope * (dist[k] - s_mean);
    }
    tr.level_ = false;
  } else {
    for (std::size_t k = 0; k < samples; ++k) tr.eval(tr.u_, grid[k], &road[k], nullptr, nullptr);
  }
  tr.pitch_ = make_spline(grid, pitch);
  tr.road_ = make_spline(grid, road);
  return tr;
}

Eigen::Vector3d TruthTrajectory::position_m(double t_s) const {
  Eigen::Vector3d p;
  eval(e_, t_s, &p.x(), nullptr, nullptr);
  eval(n_, t_s, &p.y(), nullptr, nullptr);
  eval(u_, t_s, &p.z(), nullptr, nullptr);
  return p;
}

VehicleState TruthTrajectory::at(double t_s) const {
  VehicleState s;
  eval(e_, t_s, &s.pos_m.x(), &s.vel_m_s.x(), &s.accel_m_s2.x());
  eval(n_, t_s, &s.pos_m.y(), &s.vel_m_s.y(), &s.accel_m_s2.y());
  eval(u_, t_s, &s.pos_m.z(), &s.vel_m_s.z(), &s.accel_m_s2.z());
  double yaw = 0.0, yaw_rate = 0.0;
  eval_on(yaw_knots_s_, yaw_, t_s, &yaw, &yaw_rate, nullptr);
  if (level_) {
    s.body_to_enu = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
    s.omega_body_rad_s = Eigen::Vector3d(0.0, 0.0, yaw_rate);
    return s;
  }
  // body_to_enu = Rz(yaw) Ry(-pitch) (nose up is a negative turn about body y, left); the
  // body rate is Ry(-pitch)^T (0, 0, yaw rate) + (0, -pitch rate, 0).
  double pitch = 0.0, pitch_rate = 0.0;
  eval_on(yaw_knots_s_, pitch_, t_s, &pitch, &pitch_rate, nullptr);
  s.body_to_enu = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                                     Eigen::AngleAxisd(-pitch, Eigen::Vector3d::UnitY()));
  s.omega_body_rad_s =
      Eigen::Vector3d(yaw_rate * std::sin(pitch), -pitch_rate, yaw_rate * std::cos(pitch));
  return s;
}

double TruthTrajectory::road_profile_m(double t_s) const {
  double z = 0.0;
  eval_on(yaw_knots_s_, road_, t_s, &z, nullptr, nullptr);
  return z;
}

// ---- ground -----------------------------------------------------------------------------------

TruthGround::TruthGround(const TruthTrajectory& trajectory, double antenna_height_m,
                         double reach_m) {
  // The track every kGroundNodeM of horizontal distance (and its end), with its time.
  struct Node {
    Eigen::Vector3d p;
    double t_s;
  };
  std::vector<Node> nodes;
  const double span = trajectory.duration_s();
  auto road_point = [&](double t) {
    Eigen::Vector3d p = trajectory.position_m(t);
    p.z() = trajectory.road_profile_m(t) - antenna_height_m;
    return Node{p, t};
  };
  nodes.push_back(road_point(0.0));
  Node last = nodes.back();
  for (double t = kYawGridS; t < span + kYawGridS; t += kYawGridS) {
    last = road_point(std::min(t, span));
    if ((last.p.head<2>() - nodes.back().p.head<2>()).norm() >= kGroundNodeM) nodes.push_back(last);
  }
  if (nodes.back().t_s != last.t_s) nodes.push_back(last);
  if (nodes.size() < 2) nodes.push_back(nodes.back());
  Eigen::Vector2d lo = nodes.front().p.head<2>(), hi = lo;
  double lowest = kInf;
  for (const Node& n : nodes) {
    lo = lo.cwiseMin(n.p.head<2>());
    hi = hi.cwiseMax(n.p.head<2>());
    lowest = std::min(lowest, n.p.z());
  }
  x0_m_ = std::floor(lo.x() - reach_m);
  y0_m_ = std::floor(lo.y() - reach_m);
  nx_ = static_cast<int>(std::ceil(hi.x() + reach_m - x0_m_)) + 2;
  ny_ = static_cast<int>(std::ceil(hi.y() + reach_m - y0_m_)) + 2;
  const auto cells = static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_);
  // Per cell the nearest piece of track and the nearest piece of another pass (more than
  // kGroundPassS apart in time): the same street driven twice has two GT heights (0.3-0.5 m
  // apart on TST), and the nearest alone would put a step between them along the street.
  struct Cell {
    float d2 = std::numeric_limits<float>::infinity(), z = 0.0F, t = 0.0F;
    float d2_other = std::numeric_limits<float>::infinity(), z_other = 0.0F;
  };
  std::vector<Cell> cell(cells);
  const int r = static_cast<int>(std::ceil(reach_m + kGroundNodeM));
  for (std::size_t i = 0; i + 1 < nodes.size(); ++i) {
    const Eigen::Vector3d& a = nodes[i].p;
    const Eigen::Vector3d& b = nodes[i + 1].p;
    const auto t = static_cast<float>(nodes[i].t_s);
    const Eigen::Vector2d ab = b.head<2>() - a.head<2>();
    const double len2 = ab.squaredNorm();
    const Eigen::Vector2d mid = 0.5 * (a.head<2>() + b.head<2>());
    const int cx = static_cast<int>(std::lround(mid.x() - x0_m_));
    const int cy = static_cast<int>(std::lround(mid.y() - y0_m_));
    for (int iy = std::max(0, cy - r); iy <= std::min(ny_ - 1, cy + r); ++iy) {
      for (int ix = std::max(0, cx - r); ix <= std::min(nx_ - 1, cx + r); ++ix) {
        const Eigen::Vector2d q(x0_m_ + ix, y0_m_ + iy);
        const double f = len2 > 0.0 ? std::clamp((q - a.head<2>()).dot(ab) / len2, 0.0, 1.0) : 0.0;
        const auto d2 = static_cast<float>((q - a.head<2>() - f * ab).squaredNorm());
        if (d2 > reach_m * reach_m) continue;
        Cell& c = cell[static_cast<std::size_t>(iy) * static_cast<std::size_t>(nx_) +
                       static_cast<std::size_t>(ix)];
        const auto z = static_cast<float>(a.z() + f * (b.z() - a.z()));
        const bool other = std::abs(t - c.t) > kGroundPassS;
        if (d2 < c.d2) {
          if (other && c.d2 < c.d2_other) {  // the old nearest is another pass now
            c.d2_other = c.d2;
            c.z_other = c.z;
          }
          c.d2 = d2;
          c.z = z;
          c.t = t;
        } else if (other && d2 < c.d2_other) {
          c.d2_other = d2;
          c.z_other = z;
        }
      }
    }
  }
  // Both passes' heights, weighted 1 / (d^2 + kGroundBlendM^2): a cell on one pass a metre
  // from the other takes about their mean, one 30 m from the other (a parallel street) its own.
  z_m_.assign(cells, static_cast<float>(lowest));
  constexpr double kC2 = kGroundBlendM * kGroundBlendM;
  for (std::size_t k = 0; k < cells; ++k) {
    const Cell& c = cell[k];
    if (!std::isfinite(c.d2)) continue;
    if (!std::isfinite(c.d2_other)) {
      z_m_[k] = c.z;
      continue;
    }
    const double w0 = 1.0 / (c.d2 + kC2), w1 = 1.0 / (c.d2_other + kC2);
    z_m_[k] = static_cast<float>((w0 * c.z + w1 * c.z_other) / (w0 + w1));
  }
}

double TruthGround::height_m(double x_m, double y_m, Eigen::Vector2d* gradient) const {
  const double fx = std::clamp(x_m - x0_m_, 0.0, static_cast<double>(nx_ - 1) - 1e-9);
  const double fy = std::clamp(y_m - y0_m_, 0.0, static_cast<double>(ny_ - 1) - 1e-9);
  const auto ix = static_cast<std::size_t>(fx), iy = static_cast<std::size_t>(fy);
  const double u = fx - static_cast<double>(ix), v = fy - static_cast<double>(iy);
  const std::size_t c = iy * static_cast<std::size_t>(nx_) + ix;
  const double z00 = z_m_[c], z10 = z_m_[c + 1];
  const double z01 = z_m_[c + static_cast<std::size_t>(nx_)];
  const double z11 = z_m_[c + static_cast<std::size_t>(nx_) + 1];
  if (gradient != nullptr) {
    *gradient = Eigen::Vector2d((1.0 - v) * (z10 - z00) + v * (z11 - z01),
                                (1.0 - u) * (z01 - z00) + u * (z11 - z10));
  }
  return (1.0 - v) * ((1.0 - u) * z00 + u * z10) + v * ((1.0 - u) * z01 + u * z11);
}

bool TruthGround::intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_range_m,
                            double* range_m, Eigen::Vector3d* normal) const {
  Eigen::Vector2d g;
  const double z0 = height_m(o.x(), o.y(), &g);
  if (!(o.z() > z0)) return false;
  // The tangent plane below the origin, then Newton on f(s) = o_z + s d_z - H(o + s d).
  const double denom = g.dot(d.head<2>()) - d.z();
  if (!(denom > 1e-9)) return false;
  double s = (o.z() - z0) / denom;
  for (int it = 0; it < kGroundNewtonIterations; ++it) {
    if (!(s >= 0.0) || s > 2.0 * max_range_m) return false;
    const double h = height_m(o.x() + s * d.x(), o.y() + s * d.y(), &g);
    const double f = o.z() + s * d.z() - h;
    if (std::abs(f) < kGroundToleranceM) {
      if (s > max_range_m) return false;
      *range_m = s;
      *normal = Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
      return true;
    }
    const double fp = d.z() - g.dot(d.head<2>());
    if (!(fp < -1e-9)) return false;
    s -= f / fp;
  }
  return false;
}

// ---- scene ------------------------------------------------------------------------------------

RoadFollowingScene::RoadFollowingScene(const Scene& scene, const TruthTrajectory& trajectory,
                                       double antenna_height_m, const TruthGround* ground)
    : scene_(&scene), ground_(ground) {
  // Tabulated: a spline lookup per ray would cost more than the ray cast itself.
  const auto n = static_cast<std::size_t>(std::ceil(trajectory.duration_s() / kRoadTableS)) + 2;
  road_z_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    road_z_[i] = trajectory.position_m(static_cast<double>(i) * kRoadTableS).z() - antenna_height_m;
  }
}

double RoadFollowingScene::road_z_m(double t_s) const {
  const double x = std::clamp(t_s / kRoadTableS, 0.0, static_cast<double>(road_z_.size() - 2));
  const auto i = static_cast<std::size_t>(x);
  const double f = x - static_cast<double>(i);
  return road_z_[i] + f * (road_z_[i + 1] - road_z_[i]);
}

bool RoadFollowingScene::cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                              double max_range_m, double t_s, RayHit* hit) const {
  if (ground_ != nullptr) {
    double s_ground = kInf;
    Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
    const bool ground_hit = ground_->intersect(o, d, max_range_m, &s_ground, &n);
    if (scene_->cast(o, d, ground_hit ? s_ground : max_range_m, t_s, hit)) return true;
    if (!ground_hit) return false;
    hit->range_m = s_ground;
    hit->normal = n;
    hit->surface = Surface::kGround;
    hit->reflectivity = kRoadReflectivity;
    return true;
  }
  const double road_z = road_z_m(t_s);
  double limit = max_range_m;
  double s_road = kInf;
  if (d.z() < 0.0 && o.z() > road_z) {
    s_road = (road_z - o.z()) / d.z();
    limit = std::min(limit, s_road);
  }
  if (scene_->cast(o, d, limit, t_s, hit)) return true;
  if (s_road > max_range_m) return false;
  hit->range_m = s_road;
  hit->normal = Eigen::Vector3d::UnitZ();
  hit->surface = Surface::kGround;
  hit->reflectivity = kRoadReflectivity;
  return true;
}

void model_elevation_mask(const std::vector<Building>& buildings, const Eigen::Vector3d& p_m,
                          std::span<double, 360> mask_deg, std::span<double, 360> nearest_m) {
  std::fill(mask_deg.begin(), mask_deg.end(), 0.0);
  std::fill(nearest_m.begin(), nearest_m.end(), kInf);
  for (const Building& b : buildings) {
    const double rise = b.height_m - p_m.z();
    const std::size_t nv = b.footprint_m.size();
    for (std::size_t j = 0; j < nv; ++j) {
      const Eigen::Vector2d a = b.footprint_m[j] - p_m.head<2>();
      const Eigen::Vector2d e = b.footprint_m[(j + 1) % nv] - b.footprint_m[j];
      const double az_a = std::atan2(a.x(), a.y()) * kRadToDeg;
      const Eigen::Vector2d bb = a + e;
      const double az_b = std::atan2(bb.x(), bb.y()) * kRadToDeg;
      const double delta = std::remainder(az_b - az_a, 360.0);
      const double lo = delta >= 0.0 ? az_a : az_b;
      const double span = std::fabs(delta);
      const auto k0 = static_cast<long long>(std::ceil(lo - 0.5));
      const auto k1 = static_cast<long long>(std::floor(lo + span - 0.5));
      for (long long k = k0; k <= k1; ++k) {
        const double c = (static_cast<double>(k) + 0.5) / kRadToDeg;
        const Eigen::Vector2d dir(std::sin(c), std::cos(c));
        // p + s dir = a + u e  (2-D, p at the origin): Cramer's rule.
        const double det = dir.x() * (-e.y()) - dir.y() * (-e.x());
        if (std::fabs(det) < 1e-12) continue;
        const double s = (a.x() * (-e.y()) - a.y() * (-e.x())) / det;
        const double u = (dir.x() * a.y() - dir.y() * a.x()) / det;
        if (!(s > 0.0) || u < -1e-9 || u > 1.0 + 1e-9) continue;
        const auto i = static_cast<std::size_t>(((k % 360) + 360) % 360);
        nearest_m[i] = std::min(nearest_m[i], s);
        if (rise > 0.0) mask_deg[i] = std::max(mask_deg[i], std::atan2(rise, s) * kRadToDeg);
      }
    }
  }
}

Result<std::vector<TowRange>> parse_tow_ranges(const std::string& text) {
  std::vector<TowRange> out;
  std::size_t pos = 0;
  auto number = [](std::string_view s, double* v) {
    while (!s.empty() && s.front() == ' ') s.remove_prefix(1);
    while (!s.empty() && s.back() == ' ') s.remove_suffix(1);
    const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
    return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size() && *v >= 0.0 &&
           *v < 604800.0;
  };
  const std::string_view all = text;
  while (pos <= text.size()) {
    std::size_t comma = text.find(',', pos);
    if (comma == std::string::npos) comma = text.size();
    const std::string_view piece = all.substr(pos, comma - pos);
    TowRange r;
    const std::size_t dash = piece.find('-');
    const bool ok = dash == std::string_view::npos
                        ? number(piece, &r.first_s) && (r.last_s = r.first_s, true)
                        : number(piece.substr(0, dash), &r.first_s) &&
                              number(piece.substr(dash + 1), &r.last_s);
    if (!ok || r.last_s < r.first_s) {
      return Error{"--tow-ranges: '" + std::string(piece) +
                   "' is not FIRST-LAST (GPS seconds of week, FIRST <= LAST, in [0, 604800))"};
    }
    out.push_back(r);
    pos = comma + 1;
  }
  return out;
}

Mount SensorOnlyOptions::urbannav_mount() {
  Mount m;
  Eigen::Matrix4d t;
  t << 2.67949e-08, -1, 0, 0, 1, 2.67949e-08, 0, 0, 0, 0, 1, -0.28, 0, 0, 0, 1;
  // The published rotation is rounded (cos 90 deg = 2.7e-8): re-orthonormalise it.
  const Eigen::Matrix3d r = t.topLeftCorner<3, 3>();
  m.lidar_to_body.linear() = Eigen::Quaterniond(r).normalized().toRotationMatrix();
  m.lidar_to_body.translation() = t.topRightCorner<3, 1>();
  m.imu_to_body = Eigen::Isometry3d::Identity();
  return m;
}

Result<std::vector<GnssTime>> read_obs_epoch_times(const std::string& path) {
  Result<std::string> text = read_file(path);
  if (!text) return Error{path + ": " + text.error().message};
  Result<RinexObsFile> obs = parse_rinex_obs(*text, path);
  if (!obs) return obs.error();
  std::vector<GnssTime> t;
  t.reserve(obs->epochs.size());
  for (const ObsEpoch& e : obs->epochs) {
    if (e.flag <= 1) t.push_back(e.t);  // event records (flags > 1) carry no observation epoch
  }
  std::sort(t.begin(), t.end());
  t.erase(std::unique(t.begin(), t.end()), t.end());
  if (t.empty()) return Error{path + ": no observation epochs"};
  return t;
}

Result<std::vector<Building>> import_scene(const std::string& path, int epsg,
                                           const Eigen::Vector3d& origin_llh,
                                           double geoid_offset_m) {
  std::string lower = path;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower.size() > 3 && lower.ends_with(".gz")) lower.resize(lower.size() - 3);
  if (lower.ends_with(".kml")) return import_kml(path, origin_llh);
  if (lower.ends_with(".obj")) {
    if (epsg == 0) return Error{path + ": an OBJ scene needs --epsg (its projected CRS)"};
    return import_obj(path, epsg, origin_llh, geoid_offset_m);
  }
  return Error{path + ": unknown scene format (.kml, .obj, optionally .gz)"};
}

// ---- the run ----------------------------------------------------------------------------------

namespace {

Result<bool> write_text(const std::filesystem::path& path, const std::string& text) {
  std::FILE* f = std::fopen(path.string().c_str(), "wb");
  if (f == nullptr) return Error{path.string() + ": cannot create"};
  const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  if (std::fclose(f) != 0 || !ok) return Error{path.string() + ": write failed"};
  return true;
}

// The GNSS half of the run (see the header): a scenario that carries the receiver, the systems,
// the frame and the nav files; the scene is the run's own.
Result<SimReport> simulate_scene_gnss(const SensorOnlyOptions::Gnss& go,
                                      const Eigen::Vector3d& origin_llh, const Scene& scene,
                                      const TruthTrajectory& traj, const std::vector<GnssTime>& sel,
                                      const std::string& out_dir) {
  if (go.nav_paths.empty()) return Error{"--nav: the GNSS half needs the broadcast nav file(s)"};
  Scenario gsc;
  gsc.name = "scene";
  gsc.lat0_rad = origin_llh.x();
  gsc.lon0_rad = origin_llh.y();
  gsc.h0_m = origin_llh.z();
  gsc.start = traj.t0();
  gsc.duration_s = traj.duration_s();
  // The epoch interval: the median step between consecutive selected epochs (a receiver's
  // rate); it scales the gap that drops the locks and heads rover.obs.
  std::vector<double> steps;
  for (std::size_t i = 1; i < sel.size(); ++i) steps.push_back(sel[i] - sel[i - 1]);
  if (!steps.empty()) {
    std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2),
                     steps.end());
    gsc.interval_s = std::clamp(std::round(steps[steps.size() / 2] * 100.0) / 100.0, 0.05, 60.0);
  }
  gsc.nav_paths = go.nav_paths;
  gsc.use_gps = go.use_gps;
  gsc.use_beidou = go.use_beidou;
  gsc.seed = go.seed;
  gsc.receiver = go.receiver;
  gsc.atmosphere = go.atmosphere;
  Result<EphemerisStore> eph = load_nav(gsc);
  if (!eph) return eph.error();
  Result<GnssSimOutput> g = simulate_gnss_at(gsc, *eph, scene, traj, sel, traj.t0());
  if (!g) return g.error();
  return write_gnss_files(gsc, *eph, *g, "", out_dir);
}

struct Segment {
  std::size_t first = 0, last = 0;  // selected epoch indices, inclusive
  GnssTime start, end;              // sensor time written to the pcap
};

}  // namespace

Result<SensorOnlyReport> run_sensor_only(const SensorOnlyOptions& o, const std::string& out_dir) {
  if (o.truth.size() < 2) return Error{"--trajectory: fewer than 2 truth fixes"};
  if (!(o.antenna_height_m >= 0.0 && o.antenna_height_m <= 10.0)) {
    return Error{"--antenna-height: " + std::to_string(o.antenna_height_m) + " outside [0, 10] m"};
  }
  if (!(o.lead_in_s >= 0.0 && o.lead_in_s <= 60.0)) {
    return Error{"--lead-in: " + std::to_string(o.lead_in_s) + " outside [0, 60] s"};
  }
  if (o.threads < 1 || o.threads > 256) {
    return Error{"--threads: " + std::to_string(o.threads) + " outside [1, 256]"};
  }
  const GnssTime truth_first = o.truth.front().t, truth_last = o.truth.back().t;

  // Epochs: inside the truth span (a few ms of hold allowed) and the selected TOW ranges.
  std::vector<GnssTime> sel;
  for (GnssTime t : o.epochs) {
    if (t - truth_first < -kTruthHoldS || t - truth_last > kTruthHoldS) continue;
    if (!o.tow_ranges.empty()) {
      const double tow = t.tow_s();
      bool in = false;
      for (const TowRange& r : o.tow_ranges) {
        // Receiver time tags sit a few ms off the second they belong to.
        in = in || (tow >= r.first_s - 0.5 && tow < r.last_s + 0.5);
      }
      if (!in) continue;
    }
    sel.push_back(t);
  }
  if (sel.empty()) {
    return Error{"no GNSS epoch of --obs inside the truth span" +
                 std::string(o.tow_ranges.empty() ? "" : " and --tow-ranges")};
  }

  // Scene origin: the first truth fix; z = 0 on its road, or on the lowest road of the drive
  // when that is lower, so that walls reach down to the road everywhere.
  SensorOnlyReport rep;
  const Eigen::Vector3d llh0 = geo::ecef_to_llh(o.truth.front().ecef_m);
  double ground_h = llh0.z() - o.antenna_height_m;
  // Over the whole truth, not the selection: the same epoch gets the same scene in every run.
  for (const TruthFix& f : o.truth) {
    ground_h = std::min(ground_h, geo::ecef_to_llh(f.ecef_m).z() - o.antenna_height_m);
  }
  rep.origin_llh = Eigen::Vector3d(llh0.x(), llh0.y(), ground_h);
  rep.ground_h_m = ground_h;
  Result<std::vector<Building>> buildings =
      import_scene(o.scene_path, o.epsg, rep.origin_llh, o.geoid_offset_m);
  if (!buildings) return buildings.error();
  rep.buildings = static_cast<int>(buildings->size());

  // Revolution phase: the largest circular gap between the epochs' phases modulo the
  // revolution period ends at the earliest "cluster" phase; the boundary goes just before it.
  const double rpm = o.lidar.rpm;
  if (!(rpm >= 300.0 && rpm <= 1200.0)) {
    return Error{"lidar rpm " + std::to_string(rpm) + " outside [300, 1200] rpm"};
  }
  const auto rev_ns = static_cast<std::int64_t>(std::llround(60.0e9 / rpm));
  std::vector<std::int64_t> phases;
  phases.reserve(sel.size());
  for (GnssTime t : sel) phases.push_back(floor_mod(t.ns, rev_ns));
  std::sort(phases.begin(), phases.end());
  std::int64_t best_gap = -1, cluster_start = phases.front();
  for (std::size_t i = 0; i < phases.size(); ++i) {
    const std::int64_t next = i + 1 < phases.size() ? phases[i + 1] : phases.front() + rev_ns;
    if (next - phases[i] > best_gap) {
      best_gap = next - phases[i];
      cluster_start = floor_mod(next, rev_ns);
    }
  }
  const std::int64_t wrap_phase = floor_mod(cluster_start - kWrapMarginNs, rev_ns);
  // t0: the first revolution boundary at or after the first truth fix.
  const std::int64_t t0_ns =
      truth_first.ns + floor_mod(wrap_phase - floor_mod(truth_first.ns, rev_ns), rev_ns);
  const GnssTime t0{t0_ns};
  rep.t0 = t0;

  // Segments of consecutive selected epochs, each with its lead-in.
  std::vector<Segment> segs;
  for (std::size_t i = 0; i < sel.size(); ++i) {
    if (segs.empty() || sel[i] - sel[segs.back().last] > o.lead_in_s + 2.0) {
      segs.push_back(Segment{i, i, {}, {}});
    } else {
      segs.back().last = i;
    }
  }
  const GnssTime span_end = std::min(sel.back(), truth_last.plus_s(kTruthHoldS)).plus_s(0.002);
  const double duration_s = span_end - t0;
  if (!(duration_s > 0.0)) return Error{"the selected epochs end before the first LiDAR turn"};
  rep.duration_s = duration_s;
  for (Segment& s : segs) {
    const std::int64_t want = sel[s.first].ns - static_cast<std::int64_t>(o.lead_in_s * 1e9);
    const std::int64_t k = std::max<std::int64_t>(0, floor_div(want - t0_ns, rev_ns));
    s.start = GnssTime{t0_ns + k * rev_ns};
    s.end = std::min(sel[s.last], span_end);
  }
  rep.segments = static_cast<int>(segs.size());

  Result<TruthTrajectory> traj =
      TruthTrajectory::build(o.truth, rep.origin_llh, t0, duration_s, o.trajectory);
  if (!traj) return traj.error();

  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return Error{out_dir + ": " + ec.message()};
  const std::filesystem::path dir(out_dir);

  // Sky mask per epoch, and the lag to the revolution completed before it.
  std::string csv = "week,tow";
  for (int i = 0; i < 360; ++i) csv += ",az" + std::to_string(i);
  csv += '\n';
  std::array<double, 360> mask{}, nearest{};
  double mask_sum = 0.0;
  char buf[32];
  for (const Segment& s : segs) {
    // Complete revolutions start at boundaries after the segment's first packet.
    const std::int64_t first_complete_start = s.start.ns + rev_ns;
    for (std::size_t i = s.first; i <= s.last; ++i) {
      const GnssTime t = sel[i];
      const Eigen::Vector3d p = traj->position_m(t - t0);
      model_elevation_mask(*buildings, p, mask, nearest);
      csv += std::to_string(t.week()) + "," + tow_text(t);
      for (double m : mask) {
        std::snprintf(buf, sizeof(buf), ",%.2f", m);
        csv += buf;
        mask_sum += m;
      }
      csv += '\n';
      const std::int64_t boundary = t0_ns + floor_div(t.ns - t0_ns, rev_ns) * rev_ns;
      if (boundary - rev_ns < first_complete_start) {
        ++rep.epochs_without_scan;
      } else {
        rep.max_scan_lag_s = std::max(rep.max_scan_lag_s, (t.ns - boundary) * 1e-9);
      }
      ++rep.epochs;
    }
  }
  rep.mean_mask_deg = mask_sum / (360.0 * rep.epochs);
  if (auto r = write_text(dir / "skymask.csv", csv); !r) return r.error();

  Scenario sc;
  sc.buildings = *buildings;
  const Scene scene(sc);
  std::optional<TruthGround> ground;
  if (o.static_ground) ground.emplace(*traj, o.antenna_height_m, o.lidar.max_range_m + 5.0);
  const RoadFollowingScene road_scene(scene, *traj, o.antenna_height_m,
                                      ground ? &*ground : nullptr);

  if (o.gnss.enabled) {
    Result<SimReport> g = simulate_scene_gnss(o.gnss, rep.origin_llh, scene, *traj, sel, out_dir);
    if (!g) return Error{"gnss: " + g.error().message};
    rep.gnss = *g;
  }

  if (o.write_lidar) {
    LidarSimOptions lo = o.lidar;
    lo.t0 = t0;
    Result<LidarSimulator> sim = LidarSimulator::create(road_scene, *traj, o.mount, lo);
    if (!sim) return Error{"lidar: " + sim.error().message};
    PcapWriter writer;
    const std::string path = (dir / "lidar.pcap").string();
    if (auto r = writer.open(path); !r) return r.error();
    constexpr std::int64_t kBatch = 256;
    std::vector<std::byte> bytes(static_cast<std::size_t>(kBatch * o.threads) * kHdl32ePacketBytes);
    for (const Segment& s : segs) {
      const std::int64_t k_first =
          std::max<std::int64_t>(0, -floor_div(-(s.start.ns - t0_ns), kHdl32ePacketNs));
      const std::int64_t k_end =
          std::min(sim->packet_count(), floor_div(s.end.ns - t0_ns, kHdl32ePacketNs) + 1);
      rep.lidar_seconds += static_cast<double>(std::max<std::int64_t>(0, k_end - k_first)) *
                           static_cast<double>(kHdl32ePacketNs) * 1e-9;
      for (std::int64_t r0 = k_first; r0 < k_end; r0 += kBatch * o.threads) {
        const std::int64_t r1 = std::min(k_end, r0 + kBatch * o.threads);
        auto work = [&](std::int64_t a, std::int64_t b) {
          Hdl32ePacket packet;
          for (std::int64_t k = a; k < b; ++k) {
            sim->simulate_packet(k, &packet);
            encode_hdl32e_packet(
                packet, std::span<std::byte, kHdl32ePacketBytes>(
                            bytes.data() + static_cast<std::size_t>(k - r0) * kHdl32ePacketBytes,
                            kHdl32ePacketBytes));
          }
        };
        std::vector<std::thread> workers;
        for (int w = 1; w < o.threads; ++w) {
          const std::int64_t a = r0 + w * kBatch;
          if (a >= r1) break;
          workers.emplace_back(work, a, std::min(r1, a + kBatch));
        }
        work(r0, std::min(r1, r0 + kBatch));
        for (std::thread& th : workers) th.join();
        for (std::int64_t k = r0; k < r1; ++k) {
          auto r = writer.write_udp(
              sim->packet_unix_ns(k),
              std::span<const std::byte>(
                  bytes.data() + static_cast<std::size_t>(k - r0) * kHdl32ePacketBytes,
                  kHdl32ePacketBytes));
          if (!r) return r.error();
        }
        rep.lidar_packets += r1 - r0;
      }
    }
    if (auto r = writer.close(); !r) return r.error();
  }
  if (o.write_imu) {
    ImuSimOptions io = o.imu;
    io.t0 = t0;
    Result<std::int64_t> n = write_imu_xbus(*traj, o.mount, io, (dir / "imu.xbus").string());
    if (!n) return Error{"imu.xbus: " + n.error().message};
    rep.imu_messages = *n;
  }
  if (o.fisheye.enabled) {
    FisheyeSimOptions fo = o.fisheye;
    fo.t0 = t0;
    fo.threads = o.threads;
    Result<FisheyeRenderer> renderer = FisheyeRenderer::create(road_scene, &scene, {}, fo);
    if (!renderer) return renderer.error();
    std::vector<FrameSpan> spans;
    spans.reserve(segs.size());
    for (const Segment& s : segs) spans.push_back(FrameSpan{s.start - t0, s.end - t0});
    Result<FisheyeReport> f =
        write_fisheye_frames(*renderer, *traj, spans, (dir / "fisheye").string());
    if (!f) return Error{"fisheye: " + f.error().message};
    rep.fisheye_frames = f->frames;
    rep.fisheye_ms_per_frame = f->render_ms_per_frame;
    rep.fisheye_sky_fraction = f->mean_sky_fraction;
  }
  return rep;
}

}  // namespace canyon::sim
