// Per-satellite sky / non-sky from a sky mask with a pixel margin.
#include "core/vision/sky_classify.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace canyon::vision {

std::string_view to_string(SkyClass c) {
  switch (c) {
    case SkyClass::kSky:
      return "sky";
    case SkyClass::kNonSky:
      return "non-sky";
    case SkyClass::kUnknown:
      break;
  }
  return "unknown";
}

bool SkyClassifyOptions::is_valid(std::string* error) const {
  if (std::isfinite(margin_px) && margin_px >= 0.0 && margin_px <= 50.0) return true;
  if (error != nullptr) *error = "margin_px: " + std::to_string(margin_px) + " outside [0, 50] px";
  return false;
}

SkyClass classify_direction(const SkyMaskView& mask, const FisheyeCamera& camera,
                            const SatDirection& sat, const Eigen::Quaterniond& body_to_enu,
                            const Eigen::Matrix3d& camera_to_body,
                            const SkyClassifyOptions& options) {
  assert(mask.width == camera.width() && mask.height == camera.height());
  const Pixel p = project_az_el(camera, sat.az_rad, sat.el_rad, body_to_enu, camera_to_body);
  if (!p.in_image) return SkyClass::kUnknown;
  const double r = options.margin_px;
  const int u0 = std::max(0, static_cast<int>(std::floor(p.u_px - r)));
  const int u1 = std::min(mask.width - 1, static_cast<int>(std::ceil(p.u_px + r)));
  const int v0 = std::max(0, static_cast<int>(std::floor(p.v_px - r)));
  const int v1 = std::min(mask.height - 1, static_cast<int>(std::ceil(p.v_px + r)));
  bool any_sky = false, any_other = false;
  // The pixel holding the satellite always counts, whatever the margin.
  const int uc = std::clamp(static_cast<int>(std::lround(p.u_px)), 0, mask.width - 1);
  const int vc = std::clamp(static_cast<int>(std::lround(p.v_px)), 0, mask.height - 1);
  (mask.sky(uc, vc) ? any_sky : any_other) = true;
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      if (std::hypot(u - p.u_px, v - p.v_px) > r) continue;
      (mask.sky(u, v) ? any_sky : any_other) = true;
    }
    if (any_sky && any_other) return SkyClass::kUnknown;
  }
  return any_sky ? SkyClass::kSky : SkyClass::kNonSky;
}

void classify_satellites(const SkyMaskView& mask, const FisheyeCamera& camera,
                         std::span<const SatDirection> sats, const Eigen::Quaterniond& body_to_enu,
                         const Eigen::Matrix3d& camera_to_body, const SkyClassifyOptions& options,
                         std::span<SkyClass> out) {
  assert(out.size() == sats.size());
  for (std::size_t i = 0; i < sats.size(); ++i) {
    out[i] = classify_direction(mask, camera, sats[i], body_to_enu, camera_to_body, options);
  }
}

}  // namespace canyon::vision
