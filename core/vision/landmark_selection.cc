// Seed B's low-lying landmark selection (see the header).
#include "core/vision/landmark_selection.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <bitset>
#include <cmath>
#include <numbers>

#include "core/gnss/rtk/sd_front_end.h"

namespace canyon::vision {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr int kGaussNewtonIterations = 5;
constexpr int kMaxViews = kLandmarkMaxViews;

Eigen::Vector3d ray_world(const TrackView& v) {
  return (v.camera_to_world * Eigen::Vector3d(v.xy.x(), v.xy.y(), 1.0)).normalized();
}

}  // namespace

namespace {
const ParamSpec<LandmarkSelectionOptions> kLandmarkParams[] = {
    {"min_views", "1", 3.0, 1000.0, &LandmarkSelectionOptions::min_views, true,
     "observations a track needs"},
    {"min_parallax_deg", "deg", 0.0, 45.0, &LandmarkSelectionOptions::min_parallax_deg, false,
     "ray angle between the first and a later view"},
    {"sigma_px", "px", 1e-3, 100.0, &LandmarkSelectionOptions::sigma_px, false,
     "reprojection sigma (pixel noise and pose error)"},
    {"focal_px", "px", 1.0, 1e5, &LandmarkSelectionOptions::focal_px, false,
     "the camera's focal length"},
    {"false_alarm", "1", 1e-9, 0.5, &LandmarkSelectionOptions::false_alarm, false,
     "of the stationarity chi-square"},
    {"outlier_sigma", "1", 2.0, 100.0, &LandmarkSelectionOptions::outlier_sigma, false,
     "residual beyond which a view is dropped as a mismatch"},
    {"max_outlier_fraction", "1", 0.0, 0.3, &LandmarkSelectionOptions::max_outlier_fraction, false,
     "views that may be dropped"},
    {"max_elevation_deg", "deg", 1e-3, 90.0, &LandmarkSelectionOptions::max_elevation_deg, false,
     "highest ray elevation of a low-lying landmark"},
    {"min_depth_m", "m", 1e-3, 1e4, &LandmarkSelectionOptions::min_depth_m, false,
     "nearest depth in every view"},
    {"max_depth_m", "m", 1e-3, 1e4, &LandmarkSelectionOptions::max_depth_m, false,
     "farthest depth in every view"},
};
}  // namespace

std::span<const ParamSpec<LandmarkSelectionOptions>> landmark_selection_params() {
  return kLandmarkParams;
}

bool LandmarkSelectionOptions::is_valid(std::string* error) const {
  if (!check_params(*this, landmark_selection_params(), error)) return false;
  if (!(min_depth_m < max_depth_m)) {
    if (error != nullptr) *error = "min_depth_m: must be below max_depth_m";
    return false;
  }
  return true;
}

const char* to_string(LandmarkVerdict v) {
  switch (v) {
    case LandmarkVerdict::kSelected:
      return "selected";
    case LandmarkVerdict::kTooFewViews:
      return "too_few_views";
    case LandmarkVerdict::kNoParallax:
      return "no_parallax";
    case LandmarkVerdict::kBadDepth:
      return "bad_depth";
    case LandmarkVerdict::kMoving:
      return "moving";
    case LandmarkVerdict::kHigh:
      return "high";
  }
  return "?";
}

LandmarkAssessment assess_landmark(std::span<const TrackView> views,
                                   const LandmarkSelectionOptions& o) {
  LandmarkAssessment a;
  a.views = static_cast<int>(views.size());
  if (a.views < o.min_views) return a;
  // Elevation and parallax from the rays alone.
  const Eigen::Vector3d d0 = ray_world(views.front());
  double max_el = -90.0, max_angle = 0.0;
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const TrackView& v : views) {
    const Eigen::Vector3d d = ray_world(v);
    max_el = std::max(max_el, std::asin(std::clamp(d.z(), -1.0, 1.0)) / kDeg);
    max_angle = std::max(max_angle, std::acos(std::clamp(d.dot(d0), -1.0, 1.0)) / kDeg);
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * v.camera_position_m;
  }
  a.max_elevation_deg = max_el;
  a.parallax_deg = max_angle;
  if (max_angle < o.min_parallax_deg) {
    a.verdict = LandmarkVerdict::kNoParallax;
    return a;
  }
  // Midpoint least squares (the point nearest every ray), then Gauss-Newton on the reprojection;
  // an observation whose residual exceeds outlier_sigma is dropped (a KLT mismatch), up to
  // max_outlier_fraction of the views, and the point solved again without it.
  Eigen::Vector3d X = A.ldlt().solve(b);
  const double w = o.focal_px / o.sigma_px;  // whitening of normalized-plane residuals
  const int n = std::min(a.views, kMaxViews);
  const std::span<const TrackView> used = views.last(static_cast<std::size_t>(n));
  std::bitset<kMaxViews> dropped;
  const int max_drops = static_cast<int>(o.max_outlier_fraction * n);
  double chi2 = 0.0;
  for (int drops = 0;; ++drops) {
    int worst = -1;
    double worst_e2 = 0.0;
    for (int it = 0; it <= kGaussNewtonIterations; ++it) {
      Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      chi2 = 0.0;
      worst = -1;
      worst_e2 = 0.0;
      for (int i = 0; i < n; ++i) {
        if (dropped[static_cast<std::size_t>(i)]) continue;
        const TrackView& v = used[static_cast<std::size_t>(i)];
        const Eigen::Matrix3d Rt = v.camera_to_world.transpose();
        const Eigen::Vector3d pc = Rt * (X - v.camera_position_m);
        if (!(pc.z() > o.min_depth_m && pc.z() < o.max_depth_m)) {
          a.verdict = LandmarkVerdict::kBadDepth;
          a.point_m = X;
          return a;
        }
        const double iz = 1.0 / pc.z();
        const Eigen::Vector2d e(w * (pc.x() * iz - v.xy.x()), w * (pc.y() * iz - v.xy.y()));
        chi2 += e.squaredNorm();
        if (e.squaredNorm() > worst_e2) {
          worst_e2 = e.squaredNorm();
          worst = i;
        }
        Eigen::Matrix<double, 2, 3> J;
        J << iz, 0.0, -pc.x() * iz * iz, 0.0, iz, -pc.y() * iz * iz;
        const Eigen::Matrix<double, 2, 3> Jw = w * J * Rt;
        H += Jw.transpose() * Jw;
        g += Jw.transpose() * e;
      }
      if (it == kGaussNewtonIterations) break;
      X -= H.ldlt().solve(g);
    }
    if (drops >= max_drops || worst < 0 || worst_e2 <= o.outlier_sigma * o.outlier_sigma) break;
    dropped[static_cast<std::size_t>(worst)] = true;
  }
  a.views_dropped = static_cast<int>(dropped.count());
  a.views = n;
  a.point_m = X;
  a.chi2 = chi2;
  a.chi2_threshold = rtk::chi2_upper_quantile(2 * (n - a.views_dropped) - 3, o.false_alarm);
  if (chi2 > a.chi2_threshold) {
    a.verdict = LandmarkVerdict::kMoving;
  } else if (max_el > o.max_elevation_deg) {
    a.verdict = LandmarkVerdict::kHigh;
  } else {
    a.verdict = LandmarkVerdict::kSelected;
  }
  return a;
}

}  // namespace canyon::vision
