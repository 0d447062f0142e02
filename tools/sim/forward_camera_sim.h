// Forward camera at the feature level: what a KLT front end (Shi-Tomasi corners + pyramidal
// Lucas-Kanade) would output along the drive, with the truth a landmark selector and the visual
// factors are measured against. No image is rendered.
//
// Landmarks, generated deterministically from the scene and the seed (ids = their index):
//   facade  a grid (facade_spacing_m, jittered) on every building facade from 0.3 m above the
//           ground to 0.3 m below the roof, so tall towers carry high points;
//   pole    lamp posts (camera-only objects, not in Scene: thin, they occlude nothing) 1.5 m in
//           front of the facades every pole_spacing_m, points at 0.8, 2.5, 4.5 and 7 m;
//   trunk   on each tree's trunk axis, 0.5 m up to just below the crown;
//   crown   on each crown's surface (seen from the side it faces);
//   road    lane-marking points (z = 0) at 1.75 and 5.25 m either side of the drive, every
//           road_spacing_m along it;
//   bus     on the four sides of every bus, moving with it (Scene::buses_at).
// Observation per frame at t = k / rate_hz: the camera pose is the true vehicle pose x the
// mount; a landmark is visible when it projects into the image (PinholeCamera), lies within
// [min_range_m, max_range_m], faces the camera (surface landmarks: the angle to the normal
// below 84 deg) and the segment camera -> landmark, stopped 5 cm short, meets no building or bus
// (Scene::blocked; tree crowns are see-through for the camera, trunks and poles too thin).
// Tracking: a live track goes on while its landmark stays visible, unless it drops out
// (dropout_probability per frame; its landmark is not re-detected for 2 frames); the tracks are
// kept longest-tracked first at min_distance_px from each other (VINS-Mono's mask), the rest end;
// then new tracks start on visible landmarks without one, strongest corner first (a fixed
// per-landmark strength), up to max_features. A re-detected landmark gets a new track id, as
// with KLT. Each observation is the true pixel + N(0, pixel_sigma_px^2) per axis; with
// mismatch_probability it is instead another visible landmark's pixel (or, with none, a point
// 10-50 px away), and mismatches.csv lists it.
//
// Files (folder `camera/` of a run):
//   features.csv    t_ns,track_id,u_px,v_px: t_ns = exposure, Unix UTC ns (the clock of
//                   fisheye/images.csv and lidar.pcap's records); rows in frame order
//   tracks.csv      track_id,landmark_id,class,e_m,n_m,u_m,moving,height_m,elevation_deg,
//                   first_t_ns,length,max_elevation_deg: the truth per track (landmark position
//                   in scene ENU and its elevation seen from the camera at first sight; moving =
//                   on a bus; height_m above the ground; length = frames observed; the largest
//                   elevation over the track)
//   mismatches.csv  t_ns,track_id,true_u_px,true_v_px,source_landmark (-1: no landmark)
//   camera.yaml     the intrinsics (UrbanNav / cv::FileStorage layout) + body_T_cam (camera ->
//                   body, x forward, y left, z up, origin the antenna) + rate and pixel sigma
//   poses.csv       t_ns,week,tow,e_m,n_m,u_m,qw,qx,qy,qz: the camera's true position and
//                   camera -> ENU rotation at each frame
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/vision/feature_frame.h"
#include "core/vision/pinhole_camera.h"
#include "tools/sim/rng.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim_interfaces.h"

namespace canyon::sim {

enum class LandmarkClass : std::uint8_t { kFacade, kPole, kTrunk, kCrown, kRoad, kBus };
std::string_view to_string(LandmarkClass c);

struct Landmark {
  LandmarkClass cls = LandmarkClass::kFacade;
  // Scene ENU; bus landmarks: in the bus frame (x along its heading from the centre, y left, z up).
  Eigen::Vector3d pos_m = Eigen::Vector3d::Zero();
  // Outward unit normal of its surface (same frame); zero: seen from every side (axes of thin
  // objects: trunks, poles).
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  int bus = -1;           // index in Scene::buses_at for bus landmarks
  double strength = 0.0;  // corner strength in [0, 1): detection order
};

// The landmarks of the scenario (see above); the road's follow the trajectory.
std::vector<Landmark> generate_landmarks(const Scenario& sc, const Scene& scene,
                                         const Trajectory& trajectory,
                                         const ForwardCameraOptions& o);

struct TrackTruth {
  std::uint64_t track_id = 0;
  std::uint32_t landmark_id = 0;
  LandmarkClass cls = LandmarkClass::kFacade;
  Eigen::Vector3d first_pos_m = Eigen::Vector3d::Zero();  // scene ENU at first sight
  bool moving = false;
  double height_m = 0.0;           // above the ground
  double elevation_deg = 0.0;      // seen from the camera at first sight
  double max_elevation_deg = 0.0;  // the largest over the track (it grows as the car nears)
  std::int64_t first_t_ns = 0;
  int length = 0;  // frames observed
};

struct Mismatch {
  std::int64_t t_ns = 0;
  std::uint64_t track_id = 0;
  double true_u_px = 0.0, true_v_px = 0.0;
  std::int64_t source_landmark = -1;
};

class ForwardCameraSim {
 public:
  // scene must outlive the simulator.
  static Result<ForwardCameraSim> create(const Scene& scene, std::vector<Landmark> landmarks,
                                         const ForwardCameraOptions& options);

  // The next frame (call in time order) at scenario time t_s with the vehicle in state; out->t_ns
  // is set to t_ns. Mismatched observations are appended to *mismatches.
  void step(std::int64_t t_ns, double t_s, const VehicleState& state, vision::FeatureFrame* out,
            std::vector<Mismatch>* mismatches);

  // Camera -> scene ENU at the vehicle state.
  Eigen::Isometry3d camera_to_enu(const VehicleState& state) const;
  // Landmark id's position (scene ENU) at t_s.
  Eigen::Vector3d landmark_position(std::uint32_t id, double t_s) const;

  const std::vector<TrackTruth>& tracks() const { return tracks_; }
  const std::vector<Landmark>& landmarks() const { return landmarks_; }
  const vision::PinholeCamera& camera() const { return camera_; }
  const ForwardCameraOptions& options() const { return o_; }

 private:
  ForwardCameraSim(const Scene& scene, const vision::PinholeCamera& camera,
                   const ForwardCameraOptions& o)
      : scene_(&scene), camera_(camera), o_(o), rng_(o.seed) {}
  Eigen::Vector3d world(const Landmark& l, const std::vector<Scene::BusPose>& buses) const;
  Eigen::Vector3d world_normal(const Landmark& l, const std::vector<Scene::BusPose>& buses) const;

  const Scene* scene_;
  vision::PinholeCamera camera_;
  ForwardCameraOptions o_;
  Rng rng_;
  std::vector<Landmark> landmarks_;
  std::vector<std::int64_t> live_track_;      // per landmark: index in tracks_ or -1
  std::vector<std::int64_t> cooldown_until_;  // per landmark: first frame it may be re-detected
  std::vector<TrackTruth> tracks_;
  std::int64_t frame_ = 0;
};

struct ForwardCameraReport {
  int frames = 0;
  double features_per_frame = 0.0;
  std::int64_t tracks = 0;
  std::int64_t landmarks = 0;
  std::int64_t mismatches = 0;
  double tracking_ms = 0.0;  // landmark generation + all frames, without writing the files
};

// Frames k with k / rate_hz in [0, trajectory duration]; the files above into dir (created).
Result<ForwardCameraReport> write_forward_camera(const Scenario& sc, const Scene& scene,
                                                 const Trajectory& trajectory,
                                                 const ForwardCameraOptions& o,
                                                 const std::string& dir);

// camera.yaml: the calibration a solver needs (config/forward_camera.h reads it).
std::string camera_yaml_text(const ForwardCameraOptions& o);

}  // namespace canyon::sim
