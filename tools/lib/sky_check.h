// The real static sky-camera check (issue 18): one still image of the sky above a known point,
// a real receiver's satellites there and, optionally, a building model of the place. Every
// tracked satellite is projected into the (segmented) image and classified camera-LOS / NLOS;
// the mean C/N0 of the two groups is compared, and the model's ray cast is set beside the
// camera's class.
//
// The data it was built for is shared/data ge_fisheye_static_tokyo (taroz/ge-gnss-visibility's
// static example): a Google Earth render of the zenith view (a pinhole image, horizontal field of
// view 160 deg, camera angles in ge_fov160.kml), the fisheye model the example maps it to
// (fishcam.xml: equidistant, r = 0 at el 90 deg, r = 300 px at el 0) and an F9P's RINEX; the
// PLATEAU LOD1 mesh 53394603 is the model.
#pragma once

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/types.h"
#include "core/nlos/camera_nlos.h"
#include "core/vision/fisheye_camera.h"
#include "tools/lib/sky_mask_source.h"

namespace canyon {

// The <Camera> of a Google Earth tour KML: where it is and where it looks. Google Earth's angles:
// heading of the view (deg from north, clockwise), tilt 0 looking straight down, 90 at the
// horizon, 180 straight up; roll about the view axis.
struct GeCameraView {
  double lat_deg = 0.0, lon_deg = 0.0, alt_m = 0.0;
  double heading_deg = 0.0, tilt_deg = 0.0, roll_deg = 0.0;
  double horiz_fov_deg = 60.0;  // gx:horizFov
};
// The first <Camera> of the text; errors name the file and the missing or bad element.
Result<GeCameraView> parse_ge_camera_kml(std::string_view text, const std::string& name);

// Camera frame (x right, y down in the image, z the optical axis) -> ENU for Google Earth's view
// angles: at tilt 0 the camera looks down with the heading direction at the top of the image;
// tilt turns it about its x axis towards the heading; roll must be 0 (an error otherwise).
Result<Eigen::Matrix3d> ge_camera_to_enu(const GeCameraView& view);

// taroz/ge-gnss-visibility's fishcam.xml: image size, centre and the (r, el) pairs of a
// polynomial r(el). Only degree 1 (equidistant) is a model FisheyeCamera has; the centre is
// MATLAB's 1-based pixel grid (xc 300 is 0-based 299). The field of view reaches the lowest
// elevation of the pairs (el 0: 180 deg); what a resampled render covers is a mask of its own.
Result<vision::FisheyeOptions> parse_fishcam_xml(std::string_view text, const std::string& name);

// The pinhole image of a camera looking along the same axes (square pixels, principal point at
// the image centre, horizontal field of view horiz_fov_deg) resampled (bilinear) into the
// fisheye camera's image; pixels the pinhole does not see are black. *covered (optional) gets
// 255 where the pinhole sees.
cv::Mat pinhole_to_fisheye(const cv::Mat& pinhole_bgr, double horiz_fov_deg,
                           const vision::FisheyeCamera& fisheye, cv::Mat* covered = nullptr);

struct SkyCheckOptions {
  std::string obs_path;
  std::vector<std::string> nav_paths;
  std::string image_path;    // the pinhole render
  std::string kml_path;      // its Google Earth camera
  std::string fishcam_path;  // the fisheye model to resample it into
  // Scale fishcam.xml's lens (same size, centre and equidistant model) so that the render's
  // horizontal field of view just fills the inscribed image circle: otherwise (its own r(el),
  // el 0 at the circle) the render leaves a black ring beyond el 10 deg inside the lens circle,
  // which the segmenters (the Otsu threshold, the U-net's Otsu plane) take as the dark class.
  bool fill_circle = true;
  // Building model (.kml or .obj, .gz ok; "" = none) and, for OBJ, its CRS and geoid offset.
  std::string scene_path;
  int epsg = 0;
  double geoid_offset_m = 36.7;
  // Antenna above the ground of the model (the ground = the median base of the model's
  // buildings within ground_radius_m of the point; the model has no terrain of its own here).
  double antenna_height_m = 1.5;
  double ground_radius_m = 60.0;
  double min_el_deg = 0.0;  // satellites below are ignored
  // Per-satellite disc rule of `canyon solve --nlos camera` (camera_nlos.h). The still image
  // has no attitude error of its own; heading_sigma_deg is the render's (Google Earth's heading
  // is exact to the KML) and stays small.
  CameraNlosOptions camera;
};

struct SkyCheckSat {
  SatId sat;
  int epochs = 0;                                             // epochs with an L1 C/N0
  double mean_cn0_dbhz = 0.0;                                 // over those epochs
  double az_deg = 0.0, el_deg = 0.0;                          // at its middle epoch
  int camera_sky = 0, camera_nonsky = 0, camera_unknown = 0;  // epochs
  int model_clear = 0, model_blocked = 0, model_unknown = 0;  // epochs (no model: all unknown)
  double u_px = 0.0, v_px = 0.0;                              // its pixel at the middle epoch
  bool in_image = false;
  // The satellite's class: the majority over its epochs (a tie or an unknown majority: unknown).
  vision::SkyClass camera_class() const;
  // +1 clear, -1 blocked, 0 unknown (majority as above).
  int model_class() const;
};

struct CnoGroup {
  int sats = 0;
  double mean_cn0_dbhz = 0.0;  // mean of the satellites' means (NaN when empty)
  int obs = 0;
  double obs_mean_cn0_dbhz = 0.0;  // mean over every (satellite, epoch) of the group
};

struct SkyCheckResult {
  std::string segmenter;
  std::vector<SkyCheckSat> sats;
  int epochs = 0;
  CnoGroup camera_los, camera_nlos, camera_unknown;
  CnoGroup model_los, model_nlos;
  // Satellites both decided: the same class / a different one.
  int agree = 0, disagree = 0;
  // Pixels of the fisheye the pinhole covers: share the segmenter calls sky.
  double sky_fraction = 0.0;
  double ground_h_m = 0.0;  // ellipsoidal, the model's ground under the point
  int buildings = 0;
  cv::Mat fisheye_bgr, mask, covered;  // the resampled image, the segmenter's mask, coverage
};

// Reads everything, segments the resampled image with the factory's segmenter and classifies.
Result<SkyCheckResult> run_sky_check(const SkyCheckOptions& options,
                                     const SkySegmenterFactory& factory);

// The fisheye with the mask's sky tinted and every satellite drawn at its middle epoch (green
// camera-LOS, red camera-NLOS, yellow unknown), labelled.
cv::Mat sky_check_overlay(const SkyCheckResult& result);

}  // namespace canyon
