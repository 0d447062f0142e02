// Sky-camera simulator: a roof-mounted fisheye ray-cast into the scene, with the true sky mask.
//
// Output (folder `fisheye/` of a run):
//   img_NNNNNN.png   8-bit BGR render of frame N (N = k of scenario time t = k / rate_hz)
//   mask_NNNNNN.png  8-bit true sky mask: 255 where the pixel's ray reaches the sky, 0 where a
//                    building, bus, tree trunk, the ground or dense foliage stops it, and outside
//                    the field of view
//   images.csv, masks.csv   "file,t_ns" sidecars for drivers/camera ImageSequenceSource; t_ns is
//                    the exposure time in Unix UTC ns, the clock of lidar.pcap's record times
//                    (both map onto the replay's GPST timeline the same way)
//   poses.csv        file,t_ns,week,tow,e_m,n_m,u_m,qw,qx,qy,qz: the camera's true position (scene
//                    ENU) and camera -> ENU rotation at the exposure
//
// What makes the images hard, all drawn from the seeded RNG (frame k's look from its own stream,
// so the bytes do not depend on the thread count): a sky gradient with random colours, fBm clouds
// of random cover, scale and drift, an overcast veil, a sun disc at a random position (in half the
// frames one open from the camera, so it is in view) with glare that bleeds over the building
// edges; facades with a per-wall style (colour, floor height, bay
// width, punched windows or curtain walls) whose glass reflects the sky (a second ray, so it shows
// the clouds and the opposite facade); partly see-through tree crowns (3-D noise foliage,
// composited front to back: the mask is sky only where the leaves let half the light through);
// bus liveries with window bands; exposure, lens vignetting and sensor noise.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/common/result.h"
#include "core/vision/fisheye_camera.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim_interfaces.h"

namespace canyon::sim {

struct FisheyeFrame {
  std::vector<std::uint8_t> bgr;   // height x width x 3, row-major
  std::vector<std::uint8_t> mask;  // height x width
  double sky_fraction = 0.0;       // of the pixels inside the field of view
};

class FisheyeRenderer {
 public:
  // solid: buildings, buses and the ground, without trees (Scene::cast's crowns are LiDAR
  // scatterers; the camera draws its own foliage from `trees`). bus_scene gives the bus poses
  // for their liveries (null: one livery). Both must outlive the renderer.
  static Result<FisheyeRenderer> create(const RayCaster& solid, const Scene* bus_scene,
                                        std::vector<Tree> trees, const FisheyeSimOptions& options);

  // Frame `index` at scenario time t_s with the vehicle in `state`.
  void render(std::int64_t index, double t_s, const VehicleState& state, FisheyeFrame* out) const;

  const vision::FisheyeCamera& camera() const { return camera_; }
  const FisheyeSimOptions& options() const { return options_; }

 private:
  explicit FisheyeRenderer(const vision::FisheyeCamera& camera) : camera_(camera) {}

  vision::FisheyeCamera camera_;
  FisheyeSimOptions options_;
  const RayCaster* solid_ = nullptr;
  const Scene* bus_scene_ = nullptr;
  std::vector<Tree> trees_;
  std::vector<Eigen::Vector3f> rays_;  // unit camera-frame ray per pixel (zero: outside the FOV)
  std::vector<float> theta_rad_;       // its angle from the optical axis
};

// Scenario-time interval [first_s, last_s] to render frames in.
struct FrameSpan {
  double first_s = 0.0, last_s = 0.0;
};

struct FisheyeReport {
  int frames = 0;
  double render_ms_per_frame = 0.0;  // ray casting and shading, without PNG encoding
  double mean_sky_fraction = 0.0;
};

// Renders every frame k with k / rate_hz inside one of the spans and writes the files above
// into dir (created).
Result<FisheyeReport> write_fisheye_frames(const FisheyeRenderer& renderer,
                                           const Trajectory& trajectory,
                                           const std::vector<FrameSpan>& spans,
                                           const std::string& dir);

// Unix UTC ns of scenario time t_ns (ns after t0, GPST): the pcap record clock.
std::int64_t scenario_unix_ns(GnssTime t0, std::int64_t t_ns);

}  // namespace canyon::sim
