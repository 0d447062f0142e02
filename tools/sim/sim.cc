// Full `canyon sim` run: the GNSS outputs, then the LiDAR pcap and Xsens stream of the sensor half.
#include "tools/sim/sim.h"

#include <cstdio>
#include <filesystem>
#include <string>

#include "core/geo/geodesy.h"
#include "tools/sim/fisheye_sim.h"
#include "tools/sim/forward_camera_sim.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim_interfaces.h"
#include "tools/sim/trajectory.h"

namespace canyon::sim {

Result<SimReport> run_simulation(const Scenario& sc, const std::string& scenario_copy,
                                 const std::string& out_dir, const SimOptions& options) {
  Result<SimReport> rep = write_gnss_outputs(sc, scenario_copy, out_dir);
  if (!rep) return rep;
  const bool fisheye = options.fisheye && sc.fisheye.enabled;
  const bool camera = options.camera && sc.camera.enabled;
  if (!options.lidar && !options.imu && !fisheye && !camera) return rep;
  const Scene scene(sc);
  Result<WaypointTrajectory> traj = WaypointTrajectory::build(sc.trajectory, sc.duration_s);
  if (!traj) return traj.error();
  const std::filesystem::path dir(out_dir);
  if (options.lidar) {
    Result<std::int64_t> n =
        write_lidar_pcap(scene, *traj, sc.mount, sc.lidar, (dir / "lidar.pcap").string());
    if (!n) return Error{"lidar.pcap: " + n.error().message};
    rep->lidar_packets = *n;
  }
  if (options.imu) {
    Result<std::int64_t> n = write_imu_xbus(*traj, sc.mount, sc.imu, (dir / "imu.xbus").string());
    if (!n) return Error{"imu.xbus: " + n.error().message};
    rep->imu_messages = *n;
    // The vehicle's true pose at every IMU sample (the reference point of truth.csv).
    const SceneFrame frame(sc);
    std::FILE* f = std::fopen((dir / "truth_pose.csv").string().c_str(), "w");
    if (f == nullptr) return Error{"truth_pose.csv: cannot write in " + out_dir};
    std::fprintf(f,
                 "week,tow_s,lat_deg,lon_deg,h_m,ve_m_s,vn_m_s,vu_m_s,qw,qx,qy,qz  "
                 "(body to ENU)\n");
    const auto count = static_cast<std::int64_t>(std::floor(traj->duration_s() * sc.imu.rate_hz));
    for (std::int64_t k = 0; k <= count; ++k) {
      const double t = static_cast<double>(k) / sc.imu.rate_hz;
      const VehicleState s = traj->at(std::min(t, traj->duration_s()));
      const Eigen::Vector3d llh = geo::ecef_to_llh(frame.to_ecef(s.pos_m));
      const GnssTime gt = sc.start.plus_s(t);
      const Eigen::Quaterniond& q = s.body_to_enu;
      std::fprintf(f, "%d,%.3f,%.9f,%.9f,%.4f,%.4f,%.4f,%.4f,%.9f,%.9f,%.9f,%.9f\n", gt.week(),
                   gt.tow_s(), llh.x() * 180.0 / M_PI, llh.y() * 180.0 / M_PI, llh.z(),
                   s.vel_m_s.x(), s.vel_m_s.y(), s.vel_m_s.z(), q.w(), q.x(), q.y(), q.z());
    }
    if (std::fclose(f) != 0) return Error{"truth_pose.csv: write failed in " + out_dir};
  }
  if (fisheye) {
    // The camera draws its own see-through foliage: its solid scene has no trees.
    Scenario solid_sc = sc;
    solid_sc.trees.clear();
    const Scene solid(solid_sc);
    FisheyeSimOptions fo = sc.fisheye;
    fo.threads = options.threads;
    Result<FisheyeRenderer> renderer = FisheyeRenderer::create(solid, &solid, sc.trees, fo);
    if (!renderer) return renderer.error();
    Result<FisheyeReport> f = write_fisheye_frames(
        *renderer, *traj, {FrameSpan{0.0, traj->duration_s()}}, (dir / "fisheye").string());
    if (!f) return Error{"fisheye: " + f.error().message};
    rep->fisheye_frames = f->frames;
    rep->fisheye_ms_per_frame = f->render_ms_per_frame;
    rep->fisheye_sky_fraction = f->mean_sky_fraction;
  }
  if (camera) {
    Result<ForwardCameraReport> c =
        write_forward_camera(sc, scene, *traj, sc.camera, (dir / "camera").string());
    if (!c) return Error{"camera: " + c.error().message};
    rep->camera_frames = c->frames;
    rep->camera_features_per_frame = c->features_per_frame;
    rep->camera_tracks = c->tracks;
    rep->camera_landmarks = c->landmarks;
    rep->camera_ms = c->tracking_ms;
  }
  return rep;
}

}  // namespace canyon::sim
