// Seed B's low-lying visual landmarks ([0140]-[0142], claim 2): a feature tracked over the
// forward camera's images is a low-lying landmark when its track shows it spatially stationary
// and seen at a low elevation angle. Those are the landmarks that complement the high-elevation
// satellites left after NLOS exclusion (trees, poles, the road, the lower floors); points high
// on towers add little to that geometry and moving ones (buses) would pull the window.
//
// The test, per track (its views: the camera pose at each observation and the undistorted
// normalized image point, PinholeCamera::normalized):
//  1. enough views and parallax (the ray angle between the first view and any later one);
//  2. the point triangulated from all views (midpoint least squares, then Gauss-Newton on the
//     normalized-plane reprojection error), in front of every view within the depth range;
//  3. up to max_outlier_fraction of the views dropped when their residual exceeds outlier_sigma
//     (a tracker's mismatch), then stationary: the reprojection chi-square (sigma_px / focal_px per
//     axis, 2N - 3 degrees of freedom) below its false-alarm quantile: a point on a bus moving
//     across the camera's motion cannot be one static point, and a mismatched observation fails the
//     same way;
//  4. low: the largest elevation of its observation rays above the horizontal over the track
//     (from the images and the attitude alone, no depth) at most max_elevation_deg.
// Pure and allocation-free.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string>

#include "core/common/param_spec.h"

namespace canyon::vision {

// A longer track is judged on its newest views.
inline constexpr int kLandmarkMaxViews = 512;

struct TrackView {
  Eigen::Vector3d camera_position_m = Eigen::Vector3d::Zero();    // world (level) frame
  Eigen::Matrix3d camera_to_world = Eigen::Matrix3d::Identity();  // OpenCV camera axes
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();                   // normalized x = X/Z, y = Y/Z
};

struct LandmarkSelectionOptions {
  double min_views = 5;  // whole
  double min_parallax_deg = 1.0;
  // Reprojection sigma: the pixel noise and what the poses' error adds.
  double sigma_px = 1.5;
  double focal_px = 1086.16;  // UrbanNav's fx
  double false_alarm = 1e-3;  // of the stationarity test
  // Mismatched observations dropped before the test: residual above outlier_sigma, at most
  // this fraction of the views.
  double outlier_sigma = 5.0;
  double max_outlier_fraction = 0.05;
  double max_elevation_deg = 20.0;
  double min_depth_m = 0.5;
  double max_depth_m = 200.0;
  bool is_valid(std::string* error) const;
};

enum class LandmarkVerdict : std::uint8_t {
  kSelected,
  kTooFewViews,
  kNoParallax,
  kBadDepth,  // behind a view or beyond the depth range
  kMoving,    // fails the stationarity test
  kHigh,      // seen above max_elevation_deg
};
const char* to_string(LandmarkVerdict v);

struct LandmarkAssessment {
  LandmarkVerdict verdict = LandmarkVerdict::kTooFewViews;
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();  // triangulated, world frame
  int views = 0;          // used (the newest kLandmarkMaxViews of a longer track)
  int views_dropped = 0;  // as mismatches
  double parallax_deg = 0.0;
  double max_elevation_deg = 0.0;
  double chi2 = 0.0, chi2_threshold = 0.0;
};

// The options' keys, units and ranges (is_valid checks them).
std::span<const ParamSpec<LandmarkSelectionOptions>> landmark_selection_params();

LandmarkAssessment assess_landmark(std::span<const TrackView> views,
                                   const LandmarkSelectionOptions& options);

}  // namespace canyon::vision
