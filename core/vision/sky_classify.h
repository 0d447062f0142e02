// Per-satellite sky / non-sky from a sky mask: project each satellite through the camera model
// and the attitude, and read the mask around its pixel.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "core/vision/fisheye_camera.h"

namespace canyon::vision {

// An 8-bit mask (values >= 128 are sky, as the simulator's 255 / 0 and a segmenter's
// thresholded output), row-major with `stride` bytes per row. Not owned.
struct SkyMaskView {
  const std::uint8_t* data = nullptr;
  int width = 0, height = 0;
  std::size_t stride = 0;
  bool sky(int u, int v) const { return data[static_cast<std::size_t>(v) * stride + u] >= 128; }
};

enum class SkyClass : std::uint8_t {
  kSky,      // every mask pixel within the margin is sky
  kNonSky,   // every one is not
  kUnknown,  // both (the satellite is near the mask edge), or it projects outside the image
};
std::string_view to_string(SkyClass c);

struct SkyClassifyOptions {
  // Radius (px) of the disc around the satellite's pixel that must be one class: covers the
  // mask-edge error and the attitude uncertainty (f_px * heading sigma in rad at the horizon).
  double margin_px = 3.0;
  bool is_valid(std::string* error) const;
};

struct SatDirection {
  double az_rad = 0.0;  // clockwise from north
  double el_rad = 0.0;
};

// One satellite. The mask must have the camera's size.
SkyClass classify_direction(const SkyMaskView& mask, const FisheyeCamera& camera,
                            const SatDirection& sat, const Eigen::Quaterniond& body_to_enu,
                            const Eigen::Matrix3d& camera_to_body,
                            const SkyClassifyOptions& options);

// Every satellite of `sats` into `out` (same length).
void classify_satellites(const SkyMaskView& mask, const FisheyeCamera& camera,
                         std::span<const SatDirection> sats, const Eigen::Quaterniond& body_to_enu,
                         const Eigen::Matrix3d& camera_to_body, const SkyClassifyOptions& options,
                         std::span<SkyClass> out);

}  // namespace canyon::vision
