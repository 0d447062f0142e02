// The seed-A parameter file (LiDAR odometry/map, NLOS detection, C/N0 weighting, extrinsics):
// shared by `canyon solve`/`canyon skyplot` and canyond's CR-WLS rung (estimator.seeda_config).
#pragma once

#include <Eigen/Geometry>
#include <span>
#include <string>
#include <string_view>

#include "config/forward_camera.h"
#include "core/common/param_spec.h"
#include "core/common/result.h"
#include "core/fusion/lio.h"
#include "core/fusion/rtk_ig_stage.h"
#include "core/fusion/rtk_lio.h"
#include "core/gnss/weighting.h"
#include "core/lidar/lidar_odometry.h"
#include "core/nlos/aided_wls.h"
#include "core/nlos/camera_nlos.h"
#include "core/nlos/nlos_options.h"

namespace canyon {

// The seed-A parameter file. Sections (every one optional, unknown keys rejected):
//   lidar:     odometry/deskew/voxel/ground_voxel/ground/icp/map sub-sections (core/lidar tables)
//   nlos:      nlos_params() (core/nlos/nlos_options.h)
//   weighting: cn0_weighting_params() (seed Eq. 12 T, a, A, F)
//   camera:    camera_nlos_params() (core/nlos/camera_nlos.h; --nlos camera|fused)
//   extrinsic: body_T_lidar: [16 numbers row-major], body_T_imu: [16 numbers row-major]
//   rtk_ig:    rtk_ig_params() and robust_loss: none | huber | cauchy (RTK-IG's robust window)
// The extrinsic default is UrbanNav-HK-Data20190428's extrinsic.yaml body_T_LiDAR (HDL-32E
// rotated +90 deg in yaw, 0.28 m below the body origin); the IMU defines the body frame.
// RTK-IG's robust code and Doppler (fusion::WindowOptions gnss_robust_loss,
// gnss_robust_threshold, gnss_gate_false_alarm, ar_code_variance_weighted;
// fusion::RtkIgOptions::exclude_wls_fde), the `rtk_ig:` section; `canyon solve`'s --rtk-ig-*
// flags override it.
struct RtkIgConfig {
  RobustLoss robust_loss = fusion::WindowOptions{}.gnss_robust_loss;
  double robust_threshold = fusion::WindowOptions{}.gnss_robust_threshold;
  double gate_false_alarm = fusion::WindowOptions{}.gnss_gate_false_alarm;
  double exclude_wls_fde = fusion::RtkIgOptions{}.exclude_wls_fde ? 1.0 : 0.0;
  double code_variance_weighted = fusion::WindowOptions{}.ar_code_variance_weighted ? 1.0 : 0.0;
};
std::span<const ParamSpec<RtkIgConfig>> rtk_ig_params();
// "none", "huber", "cauchy"; false for any other name.
bool parse_robust_loss(std::string_view name, RobustLoss* out);

struct SeedaConfig {
  LidarOdometryOptions lidar;
  NlosOptions nlos;
  CameraNlosOptions camera;
  WeightingOptions weighting;
  bool weighting_given = false;  // else the solver's --weighting choice stands
  Eigen::Isometry3d body_T_lidar = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d body_T_imu = Eigen::Isometry3d::Identity();
  RtkIgConfig rtk_ig;
};
SeedaConfig default_seeda_config();
// Errors read "origin:line:col: section.key: value outside [min, max] unit" or name the unknown
// key.
Result<SeedaConfig> parse_seeda_config(std::string_view yaml_text, std::string_view origin);
Result<SeedaConfig> load_seeda_config(const std::string& path);

// Seed A's LIO as canyond (estimator.lio) and `canyon solve --lio` both run it: gravity where the
// receiver is (approx_ecef_m, the RINEX header's; standard gravity when it is zero), the GNSS
// antenna (the body origin) as the lever arm, the newest position's covariance on, and the
// window's solver budget (fusion::kNoSolverBudget_s where the output must be deterministic).
fusion::LioOptions seeda_lio_options(const SeedaConfig& config,
                                     const Eigen::Vector3d& approx_ecef_m,
                                     double max_solver_time_s);
// The NLOS-aided WLS stage's options as canyond's CR-WLS rung and `canyon solve --mode
// wls|wls-ne|r-wls|cr-wls --lidar` both build them: the file's nlos and camera sections, its
// weighting (when given) under the solver's weighting model, and whose evidence classifies.
// An error names what is invalid.
Result<NlosStageOptions> seeda_stage_options(const SeedaConfig& config, NlosMode mode,
                                             const SppOptions& spp, NlosSensorMode sensor);

// Seed A's RTK-LIO loop (core/fusion/rtk_lio.h) as `canyon solve --mode rtk-lio` runs it around
// the LIO that seeda_lio_options() built: the antenna lever arm is the LIO's; landmarks (the
// PCM's auxiliary landmark satellites) on or off, and what the map takes without a fix.
fusion::RtkLioOptions seeda_rtk_lio_options(const fusion::LioOptions& lio, bool landmarks,
                                            fusion::FloatFeedback float_feedback);

// RTK-IG (core/fusion/rtk_ig_stage.h) as `canyon solve --mode rtk-ig` (and a canyond rung) build
// it: the RTK options, and the window of the LIO's builder (local gravity, the antenna lever arm
// from body_T_imu, the newest covariance, the solver budget) with ambiguity resolution on, and the
// file's rtk_ig section.
fusion::RtkIgOptions seeda_rtk_ig_options(const SeedaConfig& config, const rtk::RtkOptions& rtk,
                                          const Eigen::Vector3d& approx_ecef_m,
                                          double max_solver_time_s);

// RTK-IG's forward camera (RtkIgOptions::use_camera on): its intrinsics, the focal length the
// window whitens with (fx; the low-lying selection's too), and the mount in the window's body
// frame, the IMU's: camera.yaml's body_T_cam (camera -> vehicle body) composed with the IMU mount,
// imu_T_cam = body_T_imu^-1 * body_T_cam. Without a body_T_cam the camera looks along the body's x,
// level, at the IMU.
void seeda_rtk_ig_camera(const SeedaConfig& config, const CameraCalibration& camera,
                         fusion::RtkIgOptions* o);

// The LiDAR in the IMU frame (the LIO's extrinsic).
inline Eigen::Isometry3d seeda_imu_T_lidar(const SeedaConfig& config) {
  return config.body_T_imu.inverse() * config.body_T_lidar;
}

}  // namespace canyon
