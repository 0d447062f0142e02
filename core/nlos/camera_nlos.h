// Sky-camera evidence for the NLOS classification and its fusion with the LiDAR map's: which
// sensor may decide (--nlos lidar|camera|fused), the per-satellite pixel margin, and the rule.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "core/common/param_spec.h"
#include "core/gnss/solution.h"
#include "core/lidar/deskew.h"
#include "core/nlos/detect.h"
#include "core/nlos/reflect.h"
#include "core/vision/fisheye_camera.h"
#include "core/vision/sky_classify.h"

namespace canyon {

// Which sensor's evidence classifies a satellite. The reflector search of cr-wls always runs on
// the LiDAR map when there is one: the camera says whether a signal is blocked, only the map
// says where the reflector is.
enum class NlosSensorMode : std::uint8_t {
  kLidar,   // "lidar": the map's ray cast alone (seed A; the default)
  kCamera,  // "camera": the sky mask alone (seed B)
  kFused,   // "fused": NLOS when either says blocked; LOS when neither does and one says clear
};
std::string_view to_string(NlosSensorMode m);
std::optional<NlosSensorMode> nlos_sensor_mode_from_string(std::string_view s);

// NlosSensor (which sensor's evidence made a satellite's class) is in core/gnss/solution.h: the
// satellite reports carry it.
std::string_view to_string(NlosSensor s);  // "", "lidar", "camera", "both"

// What one sensor says about one satellite's direct path.
enum class PathEvidence : std::uint8_t {
  kNone,     // no opinion: no map / mask, or the mask is ambiguous there (kUnknown)
  kClear,    // LiDAR ray clear to D_thres, or every mask pixel within the margin is sky
  kBlocked,  // N_k > N_thres somewhere on the ray, or every pixel within the margin is non-sky
};
PathEvidence camera_evidence(vision::SkyClass c);

struct NlosDecision {
  PathEvidence path = PathEvidence::kNone;  // kNone: the satellite stays unclassified
  NlosSensor by = NlosSensor::kNone;
};

// The fusion rule. A sensor's blocked or clear is already "with enough confidence" (the LiDAR's
// N_thres neighbours, the camera's one-class margin disc); the camera's kUnknown (mask edge,
// heading margin, outside the image) defers to the LiDAR.
//   lidar / camera: that sensor's evidence alone.
//   fused: blocked if either is blocked (by both when both are); otherwise clear if either is
//          clear (by both when both are); otherwise no decision.
NlosDecision decide_nlos(NlosSensorMode mode, PathEvidence lidar, PathEvidence camera);

struct CameraNlosOptions {
  // Radius (px) of the disc for the mask-edge error alone: the true mask is exact to its pixel;
  // a segmenter's edge is a pixel or two off (raise it for one).
  double mask_margin_px = 1.0;
  // 1-sigma heading error of the attitude used for the projection (the AHRS's; the simulated
  // Xsens drifts ~1 deg over a 90 s drive), grown into the margin below.
  double heading_sigma_deg = 1.0;
  // The margin adds the pixel displacement of a heading error of this many sigmas at the
  // satellite's pixel (r(theta) * dpsi for a zenith-pointing lens: nothing at the zenith, most at
  // the horizon). Measured on canyon 1 (90 s, true masks) with min_class_fraction 0.75: 2 sigmas
  // and a 2 px mask margin leave 34 % of the satellites unknown to the camera (recall of all
  // NLOS 0.79), 1 sigma and 1 px 12 % (0.95) at precision 0.995.
  double heading_margin_sigmas = 1.0;
  // Roll/pitch error (1 sigma) is added the same way, as a tilt about the body's x and y axes.
  double tilt_sigma_deg = 0.2;
  // The camera is confident when at least this share of the disc's pixels is one class (1: all
  // of them, vision::classify_direction's rule); below it in both directions the satellite is
  // kUnknown and the LiDAR decides.
  // 0.75 keeps a satellite whose disc only grazes the edge (a quarter of it across) decided.
  double min_class_fraction = 0.75;
  // cr-wls with a mask: a reflector of the map whose reflected ray the camera's skyline shows
  // blocked within this horizontal distance of the antenna (SkylineModel) is not used, the
  // signal is FNLOS; 0 = off.
  double reflection_check_range_m = 100.0;
  bool is_valid(std::string* error) const;
};
// Config table: section "camera" of the seed-A parameter file.
std::span<const ParamSpec<CameraNlosOptions>> camera_nlos_params();

// The camera's input for one epoch: the newest sky mask not later than the epoch (within the
// age limit), the camera model and mount, and the body attitude at the epoch. Not owned.
struct SkyMaskInput {
  vision::SkyMaskView mask;
  const vision::FisheyeCamera* camera = nullptr;
  Eigen::Matrix3d camera_to_body = Eigen::Matrix3d::Identity();
  Eigen::Quaterniond body_to_enu = Eigen::Quaterniond::Identity();
  double age_s = 0.0;  // epoch time minus the mask's exposure time (>= 0)
};

// Which mask an epoch gets: the newest not later than it (the caller keeps that one), if it is at
// most max_age_ns old and the attitude is known within kMaxAttitudeGapNs of the epoch. The one
// rule of `canyon solve --nlos camera|fused` and canyond's camera channel.
enum class SkyMaskUse : std::uint8_t {
  kUsed,        // *out points at the mask
  kNoMask,      // no mask yet: LiDAR only
  kTooOld,      // the newest is older than the limit: LiDAR only
  kNoAttitude,  // no attitude sample within kMaxAttitudeGapNs: LiDAR only
};
inline constexpr std::int64_t kMaxAttitudeGapNs = 500'000'000;
inline constexpr std::int64_t kDefaultMaxMaskAgeNs = 600'000'000;
struct SkyMaskForEpoch {
  vision::SkyMaskView mask;  // data null: no mask yet
  std::int64_t mask_t_ns = 0;
  std::int64_t epoch_ns = 0;
  std::int64_t max_age_ns = kDefaultMaxMaskAgeNs;
  const vision::FisheyeCamera* camera = nullptr;
  Eigen::Matrix3d camera_to_body = Eigen::Matrix3d::Identity();
};
// Fills *out (its mask null unless kUsed).
SkyMaskUse sky_mask_for_epoch(const SkyMaskForEpoch& in, std::span<const AttitudeSample> attitude,
                              SkyMaskInput* out);

// The margin (px) around the satellite's pixel for this epoch: mask_margin_px plus the pixel
// displacement of heading_margin_sigmas heading (and tilt) errors, found by projecting the
// satellite through the perturbed attitudes (exact for any mount and lens model). A direction
// that leaves the image under a perturbation gets the mask margin plus the displacement of those
// that stay in it.
double sky_margin_px(const SkyMaskInput& in, const vision::SatDirection& sat,
                     const CameraNlosOptions& options);

// The camera's class of one satellite with sky_margin_px's margin (*margin_px when given) and
// the min_class_fraction rule over the disc.
vision::SkyClass classify_sky(const SkyMaskInput& in, const vision::SatDirection& sat,
                              const CameraNlosOptions& options, double* margin_px = nullptr);

// The camera's check of a one-bounce path that the LiDAR map proposes (cr-wls with a mask).
// The map holds a street's facades only up to a few metres (the HDL-32E's +10.7 deg top beam), so
// the reflector search cannot see whether the reflected ray, from the reflection point on one
// facade to the satellite, clears the upper floors of the buildings across the street; when it
// does not, the signal the receiver tracks came another way (two bounces: measured on simulated
// canyon 1, a third of the corrected NLOS, each corrected ~19 m short). The camera sees those
// buildings' roof edges. The model: buildings are vertical prisms; in each azimuth bin the
// nearest facade's horizontal distance is the map's (a ray at kFacadeElevationDeg), its height
// the sky mask's first sky pixel above it (the roof edge) at that distance. A point of the
// reflected ray behind that facade and below that height is inside the building, and the
// search goes on to its next candidate. A bus or a tree in front of a facade shortens the
// distance, so heights come out low: the check errs towards keeping the reflector.
// begin_epoch() once per epoch (bins are measured on first use); allocation-free.
class SkylineModel final : public ReflectedRayCheck {
 public:
  static constexpr int kBins = 360;
  static constexpr double kFacadeElevationDeg = 3.0;
  static constexpr double kStepM = 1.0;       // along the reflected ray
  static constexpr double kClearanceM = 1.0;  // off the reflecting facade before testing
  static constexpr double kMaxHeightM = 300.0;
  // The epoch's mask, map and antenna (map frame, ENU axes, as the marcher's); points of the
  // reflected ray farther than max_range_m from the antenna (horizontally) are not tested.
  // Not owned; valid until the next begin_epoch().
  void begin_epoch(const SkyMaskInput* sky, const RayMarcher* marcher,
                   const Eigen::Vector3d& antenna_m, double max_range_m);
  bool blocked(const Eigen::Vector3d& point_m, const Eigen::Vector3d& normal,
               const Eigen::Vector3d& sat_dir, int* queries) override;

 private:
  struct Bin {
    double facade_m = INFINITY;  // horizontal distance of the nearest facade
    double roof_up_m = 0.0;      // its height above the antenna (0: sky above the horizon)
  };
  const Bin& bin(int i, int* queries);
  const SkyMaskInput* sky_ = nullptr;
  const RayMarcher* marcher_ = nullptr;
  Eigen::Vector3d antenna_m_ = Eigen::Vector3d::Zero();
  double max_range_m_ = 0.0;
  std::array<Bin, kBins> bins_{};
  std::array<bool, kBins> measured_{};
};

}  // namespace canyon
