// Sky-camera NLOS evidence, its margin and the fusion rule with the LiDAR map's evidence.
#include "core/nlos/camera_nlos.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/nlos/nlos_options.h"

namespace canyon {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
}  // namespace

std::string_view to_string(NlosSensorMode m) {
  switch (m) {
    case NlosSensorMode::kCamera:
      return "camera";
    case NlosSensorMode::kFused:
      return "fused";
    case NlosSensorMode::kLidar:
      break;
  }
  return "lidar";
}

std::optional<NlosSensorMode> nlos_sensor_mode_from_string(std::string_view s) {
  if (s == "lidar") return NlosSensorMode::kLidar;
  if (s == "camera") return NlosSensorMode::kCamera;
  if (s == "fused") return NlosSensorMode::kFused;
  return std::nullopt;
}

std::string_view to_string(NlosSensor s) {
  switch (s) {
    case NlosSensor::kLidar:
      return "lidar";
    case NlosSensor::kCamera:
      return "camera";
    case NlosSensor::kBoth:
      return "both";
    case NlosSensor::kNone:
      break;
  }
  return "";
}

PathEvidence camera_evidence(vision::SkyClass c) {
  switch (c) {
    case vision::SkyClass::kSky:
      return PathEvidence::kClear;
    case vision::SkyClass::kNonSky:
      return PathEvidence::kBlocked;
    case vision::SkyClass::kUnknown:
      break;
  }
  return PathEvidence::kNone;
}

NlosDecision decide_nlos(NlosSensorMode mode, PathEvidence lidar, PathEvidence camera) {
  switch (mode) {
    case NlosSensorMode::kLidar:
      return {lidar, lidar == PathEvidence::kNone ? NlosSensor::kNone : NlosSensor::kLidar};
    case NlosSensorMode::kCamera:
      return {camera, camera == PathEvidence::kNone ? NlosSensor::kNone : NlosSensor::kCamera};
    case NlosSensorMode::kFused:
      break;
  }
  for (const PathEvidence e : {PathEvidence::kBlocked, PathEvidence::kClear}) {
    const bool l = lidar == e, c = camera == e;
    if (l && c) return {e, NlosSensor::kBoth};
    if (l) return {e, NlosSensor::kLidar};
    if (c) return {e, NlosSensor::kCamera};
  }
  return {};
}

namespace {
const ParamSpec<CameraNlosOptions> kCameraParams[] = {
    {"mask_margin_px", "px", 0.0, 50.0, &CameraNlosOptions::mask_margin_px, false,
     "disc radius for the mask-edge error"},
    {"heading_sigma_deg", "deg", 0.0, 30.0, &CameraNlosOptions::heading_sigma_deg, false,
     "1-sigma heading error of the projection's attitude"},
    {"heading_margin_sigmas", "1", 0.0, 5.0, &CameraNlosOptions::heading_margin_sigmas, false,
     "sigmas of heading and tilt error grown into the margin"},
    {"tilt_sigma_deg", "deg", 0.0, 10.0, &CameraNlosOptions::tilt_sigma_deg, false,
     "1-sigma roll/pitch error"},
    {"min_class_fraction", "1", 0.5, 1.0, &CameraNlosOptions::min_class_fraction, false,
     "share of the disc that must be one class"},
    {"reflection_check_range_m", "m", 0.0, 500.0, &CameraNlosOptions::reflection_check_range_m,
     false, "the camera rejects map reflectors whose reflected ray is blocked this near (0 = off)"},
};
}  // namespace

std::span<const ParamSpec<CameraNlosOptions>> camera_nlos_params() { return kCameraParams; }

bool CameraNlosOptions::is_valid(std::string* error) const {
  return check_params(*this, camera_nlos_params(), error);
}

double sky_margin_px(const SkyMaskInput& in, const vision::SatDirection& sat,
                     const CameraNlosOptions& options) {
  const vision::Pixel p0 =
      vision::project_az_el(*in.camera, sat.az_rad, sat.el_rad, in.body_to_enu, in.camera_to_body);
  if (!p0.in_fov) return options.mask_margin_px;
  // Largest displacement over the +-k sigma perturbations about one axis.
  auto spread = [&](const Eigen::Vector3d& axis, bool world, double angle_rad) {
    double d = 0.0;
    for (const double s : {-1.0, 1.0}) {
      const Eigen::Quaterniond r(Eigen::AngleAxisd(s * angle_rad, axis));
      const Eigen::Quaterniond q = world ? r * in.body_to_enu : in.body_to_enu * r;
      const vision::Pixel p =
          vision::project_az_el(*in.camera, sat.az_rad, sat.el_rad, q, in.camera_to_body);
      if (p.in_fov) d = std::max(d, std::hypot(p.u_px - p0.u_px, p.v_px - p0.v_px));
    }
    return d;
  };
  const double k = options.heading_margin_sigmas;
  const double heading =
      spread(Eigen::Vector3d::UnitZ(), true, k * options.heading_sigma_deg * kDegToRad);
  const double tilt_rad = k * options.tilt_sigma_deg * kDegToRad;
  const double tilt = std::max(spread(Eigen::Vector3d::UnitX(), false, tilt_rad),
                               spread(Eigen::Vector3d::UnitY(), false, tilt_rad));
  return options.mask_margin_px + heading + tilt;
}

vision::SkyClass classify_sky(const SkyMaskInput& in, const vision::SatDirection& sat,
                              const CameraNlosOptions& options, double* margin_px) {
  vision::SkyClassifyOptions so;
  so.margin_px = std::min(50.0, sky_margin_px(in, sat, options));
  if (margin_px != nullptr) *margin_px = so.margin_px;
  if (options.min_class_fraction >= 1.0) {
    return vision::classify_direction(in.mask, *in.camera, sat, in.body_to_enu, in.camera_to_body,
                                      so);
  }
  const vision::Pixel p =
      vision::project_az_el(*in.camera, sat.az_rad, sat.el_rad, in.body_to_enu, in.camera_to_body);
  if (!p.in_image) return vision::SkyClass::kUnknown;
  const vision::SkyMaskView& m = in.mask;
  const double r = so.margin_px;
  const int u0 = std::max(0, static_cast<int>(std::floor(p.u_px - r)));
  const int u1 = std::min(m.width - 1, static_cast<int>(std::ceil(p.u_px + r)));
  const int v0 = std::max(0, static_cast<int>(std::floor(p.v_px - r)));
  const int v1 = std::min(m.height - 1, static_cast<int>(std::ceil(p.v_px + r)));
  int sky = 0, total = 0;
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      if (std::hypot(u - p.u_px, v - p.v_px) > r) continue;
      ++total;
      sky += m.sky(u, v) ? 1 : 0;
    }
  }
  if (total == 0) {  // a disc smaller than a pixel: the satellite's own pixel
    const int uc = std::clamp(static_cast<int>(std::lround(p.u_px)), 0, m.width - 1);
    const int vc = std::clamp(static_cast<int>(std::lround(p.v_px)), 0, m.height - 1);
    return m.sky(uc, vc) ? vision::SkyClass::kSky : vision::SkyClass::kNonSky;
  }
  const double need = options.min_class_fraction * total;
  if (sky >= need) return vision::SkyClass::kSky;
  if (total - sky >= need) return vision::SkyClass::kNonSky;
  return vision::SkyClass::kUnknown;
}

SkyMaskUse sky_mask_for_epoch(const SkyMaskForEpoch& in, std::span<const AttitudeSample> attitude,
                              SkyMaskInput* out) {
  out->mask = vision::SkyMaskView{};
  out->camera = nullptr;
  if (in.mask.data == nullptr || in.camera == nullptr) return SkyMaskUse::kNoMask;
  const std::int64_t age_ns = in.epoch_ns - in.mask_t_ns;
  if (age_ns > in.max_age_ns) return SkyMaskUse::kTooOld;
  Eigen::Quaterniond q;
  std::int64_t gap_ns = 0;
  if (!interpolate_attitude(attitude, in.epoch_ns, &q, &gap_ns) || gap_ns > kMaxAttitudeGapNs) {
    return SkyMaskUse::kNoAttitude;
  }
  out->mask = in.mask;
  out->camera = in.camera;
  out->camera_to_body = in.camera_to_body;
  out->body_to_enu = q;
  out->age_s = static_cast<double>(age_ns) * 1e-9;
  return SkyMaskUse::kUsed;
}

void SkylineModel::begin_epoch(const SkyMaskInput* sky, const RayMarcher* marcher,
                               const Eigen::Vector3d& antenna_m, double max_range_m) {
  sky_ = sky;
  marcher_ = marcher;
  antenna_m_ = antenna_m;
  max_range_m_ = max_range_m;
  measured_.fill(false);
}

const SkylineModel::Bin& SkylineModel::bin(int i, int* queries) {
  Bin& b = bins_[static_cast<std::size_t>(i)];
  if (measured_[static_cast<std::size_t>(i)]) return b;
  measured_[static_cast<std::size_t>(i)] = true;
  b = Bin{};
  const double az_rad = (i + 0.5) * (2.0 * kPi / kBins);
  const double el0_rad = kFacadeElevationDeg * kDegToRad;
  const RayResult ray = marcher_->march(antenna_m_, enu_direction(az_rad, el0_rad), max_range_m_);
  if (queries != nullptr) *queries += ray.queries;
  if (!ray.blocked) return b;
  b.facade_m = ray.distance_m * std::cos(el0_rad);
  // The roof edge: the first sky pixel going up from the facade's foot (1 deg steps, no margin:
  // at street distances a pixel moves the height by decimetres).
  vision::SkyClassifyOptions so;
  so.margin_px = 0.0;
  double edge_deg = 90.0;
  for (int el_deg = static_cast<int>(kFacadeElevationDeg); el_deg < 90; ++el_deg) {
    const vision::SkyClass c = vision::classify_direction(
        sky_->mask, *sky_->camera, vision::SatDirection{az_rad, el_deg * kDegToRad},
        sky_->body_to_enu, sky_->camera_to_body, so);
    if (c == vision::SkyClass::kSky) {
      edge_deg = el_deg;
      break;
    }
  }
  b.roof_up_m = edge_deg >= 89.5 ? kMaxHeightM : b.facade_m * std::tan(edge_deg * kDegToRad);
  return b;
}

bool SkylineModel::blocked(const Eigen::Vector3d& point_m, const Eigen::Vector3d& normal,
                           const Eigen::Vector3d& sat_dir, int* queries) {
  if (sky_ == nullptr || sky_->camera == nullptr || sky_->mask.data == nullptr ||
      marcher_ == nullptr || !(max_range_m_ > 0.0)) {
    return false;
  }
  for (double t = kStepM;; t += kStepM) {
    const Eigen::Vector3d x = point_m + t * sat_dir;
    const Eigen::Vector3d rel = x - antenna_m_;
    const double r_m = std::hypot(rel.x(), rel.y());
    if (r_m > max_range_m_ || rel.z() > kMaxHeightM) return false;
    if ((x - point_m).dot(normal) < kClearanceM) continue;
    double az = std::atan2(rel.x(), rel.y());
    if (az < 0.0) az += 2.0 * kPi;
    const int i = std::min(kBins - 1, static_cast<int>(az / (2.0 * kPi) * kBins));
    const Bin& b = bin(i, queries);
    if (r_m > b.facade_m && rel.z() < b.roof_up_m) return true;
  }
}

}  // namespace canyon
