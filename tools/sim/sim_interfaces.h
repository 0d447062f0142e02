// The contract between the simulator's scene/GNSS half and its sensor (LiDAR, IMU) half.
// The simulator is independent of core/lidar and core/nlos: it shares only file formats and
// basic math types with the pipeline it is used to measure.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>

#include "core/common/result.h"
#include "core/time/gnss_time.h"
#include "core/vision/fisheye_camera.h"
#include "core/vision/pinhole_camera.h"

namespace canyon::sim {

// Scene frame: local ENU (x east, y north, z up) in metres, origin on the ground at the
// scenario's origin (lat0, lon0, h0 ellipsoidal); the ground is the plane z = 0.
enum class Surface : std::uint8_t { kNone, kGround, kFacade, kRoof, kBus, kTree };

struct RayHit {
  double range_m = 0.0;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit, facing the ray origin
  Surface surface = Surface::kNone;
  float reflectivity = 0.0F;  // 0..1, drives the LiDAR intensity
};

// Ray casting against the scene at a time (buses move). Deterministic and thread-compatible.
class RayCaster {
 public:
  virtual ~RayCaster() = default;
  // First intersection of origin + s * dir_unit with 0 < s <= max_range_m at t_s seconds after
  // the scenario start. False when nothing is hit.
  virtual bool cast(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit,
                    double max_range_m, double t_s, RayHit* hit) const = 0;
};

// The vehicle's true state. Body frame: x forward, y left, z up; origin = the GNSS antenna
// phase centre (the receiver body frame of the seed).
struct VehicleState {
  Eigen::Vector3d pos_m = Eigen::Vector3d::Zero();       // scene ENU
  Eigen::Vector3d vel_m_s = Eigen::Vector3d::Zero();     // scene ENU
  Eigen::Vector3d accel_m_s2 = Eigen::Vector3d::Zero();  // scene ENU, kinematic (no gravity)
  Eigen::Quaterniond body_to_enu = Eigen::Quaterniond::Identity();
  Eigen::Vector3d omega_body_rad_s = Eigen::Vector3d::Zero();  // body angular rate
};

class Trajectory {
 public:
  virtual ~Trajectory() = default;
  virtual double duration_s() const = 0;
  // Smooth (C1 in position and heading) state at t_s in [0, duration_s()].
  virtual VehicleState at(double t_s) const = 0;
};

// Sensor mounting on the body, as in UrbanNav's extrinsic.yaml.
struct Mount {
  Eigen::Isometry3d lidar_to_body = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d imu_to_body = Eigen::Isometry3d::Identity();
};

struct LidarSimOptions {
  GnssTime t0;                  // GPST of scenario t = 0 (packet timestamps are UTC top-of-hour us)
  double range_noise_m = 0.02;  // 1-sigma range noise
  double max_range_m = 100.0;   // HDL-32E
  double rpm = 600.0;           // 10 Hz
  std::uint64_t seed = 1;
  std::string
      calibration_path;  // HDL-32E vertical angles (shared/data or bundled copy); "" built-in
  // Worker threads for the ray casting (0: one per core). The output does not depend on it:
  // every packet draws its noise from its own seeded stream.
  int threads = 0;
};

struct ImuSimOptions {
  GnssTime t0;
  double rate_hz = 100.0;
  double gyro_noise_rad_s = 1e-3;  // white noise per sample
  double accel_noise_m_s2 = 0.02;
  double gyro_bias_rad_s = 2e-4;  // constant turn-on bias (random sign per axis)
  double accel_bias_m_s2 = 0.02;
  double roll_pitch_sigma_rad = 0.0035;   // AHRS attitude error, ~0.2 deg
  double heading_drift_rad_per_s = 2e-4;  // AHRS yaw random-walk / drift
  std::uint64_t seed = 2;
  // Added by the sensor half (defaults keep the fields above meaning what they said):
  double roll_pitch_correlation_s = 60.0;  // roll/pitch error is Gauss-Markov with this tau
  double heading_random_walk_rad_per_sqrt_s = 5e-4;  // yaw error random walk on top of the drift
  double gravity_m_s2 = 9.7878;  // normal gravity (Somigliana) at Hong Kong, 22.3 N, h ~ 0
};

// A roof-mounted sky-pointing fisheye (tools/sim/fisheye_sim.h renders it). Off by default: a
// frame costs one ray cast per pixel.
struct FisheyeSimOptions {
  bool enabled = false;
  vision::FisheyeOptions camera;
  double rate_hz = 2.0;  // frames at scenario t = k / rate_hz
  // Camera (OpenCV axes: x right, y down, z optical axis) -> body. The default looks straight up
  // with the vehicle's forward at the top of the image (camera x = body y, camera y = -body x),
  // 10 cm above the antenna.
  Eigen::Isometry3d camera_to_body = default_camera_to_body();
  GnssTime t0;  // GPST of scenario t = 0
  std::uint64_t seed = 3;
  int threads = 1;  // render workers; the output does not depend on it

  static Eigen::Isometry3d default_camera_to_body() {
    Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
    m.linear() = Eigen::AngleAxisd(0.5 * 3.14159265358979323846, Eigen::Vector3d::UnitZ())
                     .toRotationMatrix();
    m.translation() = Eigen::Vector3d(0.0, 0.0, 0.1);
    return m;
  }
};

// A forward-looking pinhole camera that outputs feature tracks (tools/sim/forward_camera_sim.h:
// what a KLT front end gives, with the landmark truth). Off by default.
struct ForwardCameraOptions {
  bool enabled = false;
  vision::PinholeIntrinsics intrinsics;  // the UrbanNav calibration by default
  double rate_hz = 10.0;                 // frames at scenario t = k / rate_hz
  // Camera (OpenCV axes: x right, y down, z optical axis) -> body (x forward, y left, z up,
  // origin = antenna). The default looks straight ahead, level, with UrbanNav's body_T_cam lever
  // arm (0.172 m ahead, 0.017 m left, 0.045 m below the reference point).
  Eigen::Isometry3d camera_to_body = default_camera_to_body();
  double max_range_m = 60.0;           // landmarks farther from the camera are not seen
  double min_range_m = 1.0;            // nor nearer ones
  double pixel_sigma_px = 1.0;         // white pixel noise per axis
  double dropout_probability = 0.02;   // per track and frame: the tracker loses it
  double mismatch_probability = 0.01;  // per observation: the pixel of a wrong point
  int max_features = 150;              // per frame, the longest-tracked first
  double min_distance_px = 20.0;       // between the features of a frame
  // Landmark generation (deterministic from the scene and the seed).
  double facade_spacing_m = 4.0;  // grid on every building facade, ground to roof
  double road_spacing_m = 3.0;    // lane-marking points along the drive
  double pole_spacing_m = 25.0;   // lamp posts in front of the facades (camera-only objects)
  int bus_points_per_side = 12;   // on each bus side, front and back
  GnssTime t0;                    // GPST of scenario t = 0
  std::uint64_t seed = 4;

  static Eigen::Isometry3d default_camera_to_body() {
    Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
    Eigen::Matrix3d r;
    r.col(0) = Eigen::Vector3d(0.0, -1.0, 0.0);  // image right = body right (-y)
    r.col(1) = Eigen::Vector3d(0.0, 0.0, -1.0);  // image down = body down (-z)
    r.col(2) = Eigen::Vector3d(1.0, 0.0, 0.0);   // optical axis = body forward (x)
    m.linear() = r;
    m.translation() = Eigen::Vector3d(0.172, 0.017, -0.045);
    return m;
  }
};

// Writes HDL-32E data packets (UDP 2368, 1206-byte payloads, strongest return) for the whole
// trajectory into a pcap (Ethernet/IPv4/UDP, packet times = sensor times) readable by
// drivers/velodyne and Wireshark.
Result<std::int64_t> write_lidar_pcap(const RayCaster& scene, const Trajectory& trajectory,
                                      const Mount& mount, const LidarSimOptions& options,
                                      const std::string& path);

// Writes an Xsens MTData2 (Xbus) stream at rate_hz: PacketCounter, SampleTimeFine, UtcTime,
// Quaternion (ENU), Acceleration, RateOfTurn, as the MTi-30/MTi-G-710 in UrbanNav; readable
// by drivers/xsens. Returns the number of messages.
Result<std::int64_t> write_imu_xbus(const Trajectory& trajectory, const Mount& mount,
                                    const ImuSimOptions& options, const std::string& path);

}  // namespace canyon::sim
