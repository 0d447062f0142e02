// RTK-IG with the forward camera (RtkIgOptions::use_camera, `canyon solve --mode rtk-ig --camera`)
// on a short canyon-1 slice from `canyon sim` (forward camera on in the preset, no LiDAR):
//  * the camera's mount as RTK-IG's window holds it (seeda_rtk_ig_camera: camera.yaml's body_T_cam
//    composed with the IMU mount) and the features' time mapping (Unix UTC -> GPST,
//    load_forward_camera_dir) put the simulator's true landmark, seen from the true IMU pose,
//    on the recorded pixel within the camera's pixel noise (camera.yaml's pixel_sigma_px);
//  * the window's VisualFactor at the true poses gives residuals of that noise;
//  * through an 8 s GNSS outage (every rover satellite taken out) the window runs on the IMU
//    and, with the camera, on the landmarks too: the antenna's displacement over the outage
//    (the window's newest keyframe through its link) drifts less from the truth's with the
//    camera than on the IMU alone (without the wiring the two runs are the same).
#include <gtest/gtest.h>
#include <sys/types.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "config/seeda_config.h"
#include "core/fusion/rtk_ig_stage.h"
#include "core/fusion/visual_factor.h"
#include "core/geo/geodesy.h"
#include "core/vision/feature_frame.h"
#include "core/vision/pinhole_camera.h"
#include "tests/unit/rtk_test_support.h"
#include "tests/unit/test_data.h"
#include "tools/lib/forward_camera_input.h"
#include "tools/lib/lidar_aiding.h"

namespace canyon::fusion {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<std::string>> csv_rows(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#' ||
        !(std::isdigit(static_cast<unsigned char>(line[0])) || line[0] == '-')) {
      continue;  // comments and headers
    }
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    rows.push_back(f);
  }
  return rows;
}

// A rigid pose (body or camera to the scene's ENU).
struct Pose {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
};

class RtkIgCamera : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("canyon_rtkig_cam_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // From a fresh clone: the bundled MIT multi-GNSS nav file and its day (as canyon1.yaml's
    // other tests); 21 s of the drive, the forward camera on (the preset's).
    const std::string nav = testing::test_data("nagoya_static/base.nav");
    const std::string cmd = std::string(CANYON_BIN_DIR) + "/canyon sim --preset canyon1 --nav " +
                            nav + " --start 2024-06-24T08:10:00 --duration 21 --no-lidar " +
                            "--no-fisheye --out " + (dir_ / "sim").string() + " >/dev/null 2>&1";
    sim_ok_ = std::system(cmd.c_str()) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override {
    ASSERT_TRUE(sim_ok_) << "canyon sim failed";
    ASSERT_TRUE(fs::exists(dir_ / "sim" / "camera" / "features.csv"));
    ASSERT_TRUE(fs::exists(dir_ / "sim" / "imu.xbus"));
  }
  static fs::path sim() { return dir_ / "sim"; }

  // The true body (vehicle) poses of truth_pose.csv in the scene's ENU, by GPST ns.
  static std::map<std::int64_t, Pose> true_body_poses() {
    const YAML::Node sc = YAML::LoadFile((sim() / "scenario.yaml").string());
    const double d2r = M_PI / 180.0;
    const Eigen::Vector3d origin = geo::llh_to_ecef(Eigen::Vector3d(
        sc["origin"]["lat_deg"].as<double>() * d2r, sc["origin"]["lon_deg"].as<double>() * d2r,
        sc["origin"]["h_m"].as<double>()));
    std::map<std::int64_t, Pose> out;
    for (const auto& f : csv_rows((sim() / "truth_pose.csv").string())) {
      if (f.size() < 12) continue;
      const GnssTime t = GnssTime::from_week_tow(std::stoi(f[0]), std::stod(f[1]));
      Pose b;
      b.p = geo::ecef_to_enu(geo::llh_to_ecef(Eigen::Vector3d(
                                 std::stod(f[2]) * d2r, std::stod(f[3]) * d2r, std::stod(f[4]))),
                             origin);
      b.r = Eigen::Quaterniond(std::stod(f[8]), std::stod(f[9]), std::stod(f[10]), std::stod(f[11]))
                .normalized()
                .toRotationMatrix();
      out[(t.ns + 500'000) / 1'000'000] = b;  // ms
    }
    return out;
  }

  static inline fs::path dir_;
  static inline bool sim_ok_ = false;
};

TEST_F(RtkIgCamera, WindowMountPutsTheTrueLandmarkOnTheRecordedPixel) {
  Result<ForwardCameraInput> cam = load_forward_camera_dir((sim() / "camera").string());
  ASSERT_TRUE(cam.ok()) << cam.error().message;
  EXPECT_EQ(cam->bad_lines, 0);
  ASSERT_TRUE(cam->calibration.has_body_T_cam);
  const double sigma_px = cam->calibration.pixel_sigma_px;
  ASSERT_GT(sigma_px, 0.0);
  const SeedaConfig cfg = default_seeda_config();
  RtkIgOptions o = RtkIgOptions::defaults();
  seeda_rtk_ig_camera(cfg, cam->calibration, &o);
  ASSERT_TRUE(o.use_camera);
  EXPECT_EQ(o.window.camera_focal_px, cam->calibration.intrinsics.fx);
  Result<vision::PinholeCamera> pinhole = vision::PinholeCamera::create(o.camera);
  ASSERT_TRUE(pinhole.ok());
  const CameraExtrinsic& mount = o.window.camera;  // camera -> IMU (the window's body)

  // Landmark truth (static ones: a bus landmark's first position is not its later one) and the
  // simulator's mismatches (another point's pixel by design).
  std::map<std::uint64_t, Eigen::Vector3d> landmark;
  for (const auto& f : csv_rows((sim() / "camera" / "tracks.csv").string())) {
    if (f.size() < 7 || f[6] != "0") continue;
    landmark[std::stoull(f[0])] =
        Eigen::Vector3d(std::stod(f[3]), std::stod(f[4]), std::stod(f[5]));
  }
  std::set<std::pair<std::int64_t, std::uint64_t>> mismatch;
  for (const auto& f : csv_rows((sim() / "camera" / "mismatches.csv").string())) {
    mismatch.insert({unix_utc_to_gpst_ns(std::stoll(f[0])), std::stoull(f[1])});
  }
  const std::map<std::int64_t, Pose> body = true_body_poses();
  ASSERT_GT(body.size(), 1000u);

  // The IMU pose = body pose x body_T_imu; the camera = the IMU pose x the window's mount.
  const Eigen::Matrix3d r_ic = mount.camera_to_body.normalized().toRotationMatrix();
  double sum2 = 0.0, worst = 0.0;
  int n = 0, n_frames = 0;
  // Per track, its first view (the anchor) for the window's VisualFactor below.
  struct View {
    std::array<double, 7> pose;  // the IMU's, as the window holds it
    Eigen::Vector2d xy;
  };
  std::map<std::uint64_t, View> anchor;
  double chi2 = 0.0;
  int n_res = 0;
  const double sigma_n = sigma_px / o.window.camera_focal_px;
  for (const vision::FeatureFrame& fr : cam->frames) {
    const auto it = body.find((fr.t_ns + 500'000) / 1'000'000);
    ASSERT_NE(it, body.end()) << "no true pose at the frame's GPST " << fr.t_ns;
    ++n_frames;
    const Pose& b = it->second;
    const Eigen::Matrix3d r_wi = b.r * cfg.body_T_imu.rotation();
    const Eigen::Vector3d p_wi = b.p + b.r * cfg.body_T_imu.translation();
    const Eigen::Matrix3d r_wc = r_wi * r_ic;
    const Eigen::Vector3d c_w = p_wi + r_wi * mount.camera_in_body_m;
    const Eigen::Quaterniond q_wi(r_wi);
    const std::array<double, 7> pose{p_wi.x(), p_wi.y(), p_wi.z(), q_wi.x(),
                                     q_wi.y(), q_wi.z(), q_wi.w()};
    for (const vision::FeatureObservation& f : fr.features) {
      const auto lm = landmark.find(f.track_id);
      if (lm == landmark.end() || mismatch.count({fr.t_ns, f.track_id}) > 0) continue;
      Eigen::Vector2d px;
      ASSERT_TRUE(pinhole->project(r_wc.transpose() * (lm->second - c_w), &px));
      const double e = (px - Eigen::Vector2d(f.u_px, f.v_px)).norm();
      sum2 += e * e;
      worst = std::max(worst, e);
      ++n;
      // The window's factor at the true poses, the landmark in its anchor's camera at its true
      // position (so the residual is the observation's noise alone).
      const Eigen::Vector2d xy = pinhole->normalized(Eigen::Vector2d(f.u_px, f.v_px));
      const auto a = anchor.find(f.track_id);
      if (a == anchor.end()) {
        anchor[f.track_id] = {pose, xy};
        continue;
      }
      const Eigen::Vector3d p_i0 =
          Eigen::Quaterniond(a->second.pose[6], a->second.pose[3], a->second.pose[4],
                             a->second.pose[5])
              .conjugate() *
          (lm->second - Eigen::Vector3d(a->second.pose[0], a->second.pose[1], a->second.pose[2]));
      const Eigen::Vector3d p_c0 = r_ic.transpose() * (p_i0 - mount.camera_in_body_m);
      const std::array<double, 3> inv_depth{p_c0.x() / p_c0.z(), p_c0.y() / p_c0.z(),
                                            1.0 / p_c0.z()};
      const VisualFactor factor(xy, mount, sigma_n);
      Eigen::Vector2d r;
      ASSERT_TRUE(factor(a->second.pose.data(), pose.data(), inv_depth.data(), r.data()));
      // The residual is on the normalized plane: near the image's edge the distortion stretches
      // a pixel; only the central part is compared with the pixel sigma.
      if (xy.norm() < 0.3) {
        chi2 += r.squaredNorm();
        n_res += 2;
      }
    }
  }
  std::printf(
      "%d frames, %d observations: rms %.3f px per axis, worst %.2f px; VisualFactor "
      "chi2 %.3f per residual (%d)\n",
      n_frames, n, std::sqrt(sum2 / (2.0 * n)), worst, chi2 / std::max(n_res, 1), n_res);
  EXPECT_GT(n_frames, 200);
  ASSERT_GT(n, 10'000);
  // Per axis the pixel noise (sigma 1 px: rms of the norm sqrt(2) sigma); nothing beyond 6
  // sigma (a wrong mount or a second's shift in time puts metres of motion into the pixels).
  const double rms_axis = std::sqrt(sum2 / (2.0 * n));
  EXPECT_NEAR(rms_axis, sigma_px, 0.1 * sigma_px) << n << " observations";
  EXPECT_LT(worst, 6.0 * sigma_px * std::sqrt(2.0));
  ASSERT_GT(n_res, 1000);
  EXPECT_NEAR(chi2 / n_res, 1.0, 0.2) << n_res << " residuals";
}

// The antenna's ECEF from the window's newest keyframe through its link (as RtkIgWindow does).
Eigen::Vector3d window_antenna(const SlidingWindow& w) {
  EpochLink at;
  at.anchor = w.anchor();
  at.lever_arm_m = w.options().lever_arm_m;
  Eigen::Vector3d ecef;
  antenna_ecef<double>(at, w.newest().pose.data(), w.newest().motion.data(), w.link().data(), &ecef,
                       nullptr);
  return ecef;
}

struct OutageRun {
  double drift_2d_m = 0.0;  // |displacement over the outage - the truth's|, horizontal
  int landmarks = 0;        // in the window at the outage's end
  bool ok = false;
};

OutageRun run_outage(const fs::path& sim, bool use_camera, int first_out, int n_out) {
  OutageRun r;
  const RinexObsFile rover = rtk::testing::load_obs((sim / "rover.obs").string());
  const RinexObsFile base = rtk::testing::load_obs((sim / "base.obs").string());
  const EphemerisStore eph(rtk::testing::load_nav((sim / "nav.rnx").string()));
  Result<std::vector<ImuSample>> imu = load_xsens_imu((sim / "imu.xbus").string());
  EXPECT_TRUE(imu.ok());
  if (!imu.ok() || rover.epochs.size() < static_cast<std::size_t>(first_out + n_out + 1)) return r;
  // truth.csv: week,tow,lat,lon,h of the antenna at each epoch.
  std::map<std::int64_t, Eigen::Vector3d> truth;
  for (const auto& f : csv_rows((sim / "truth.csv").string())) {
    const double d2r = M_PI / 180.0;
    truth[GnssTime::from_week_tow(std::stoi(f[0]), std::stod(f[1])).ns] = geo::llh_to_ecef(
        Eigen::Vector3d(std::stod(f[2]) * d2r, std::stod(f[3]) * d2r, std::stod(f[4])));
  }
  RtkIgOptions o = seeda_rtk_ig_options(default_seeda_config(), rtk::RtkOptions{},
                                        rover.header.approx_pos_m, kNoSolverBudget_s);
  ForwardCameraInput cam;
  if (use_camera) {
    Result<ForwardCameraInput> c = load_forward_camera_dir((sim / "camera").string());
    EXPECT_TRUE(c.ok());
    if (!c.ok()) return r;
    cam = std::move(*c);
    seeda_rtk_ig_camera(default_seeda_config(), cam.calibration, &o);
  }
  RtkIgStage stage(o);
  if (rover.header.approx_pos_m.norm() > 6.0e6)
    stage.set_initial_position(rover.header.approx_pos_m);
  BaseStation station;
  station.ecef_m = base.header.approx_pos_m;
  std::size_t bi = 0, ii = 0, ci = 0;
  PositionSolution sol;
  Eigen::Vector3d start_ecef = Eigen::Vector3d::Zero(), start_truth = start_ecef;
  ObsEpoch empty;
  for (int k = 0; k < first_out + n_out; ++k) {
    const ObsEpoch& e = rover.epochs[static_cast<std::size_t>(k)];
    const bool out = k >= first_out;
    empty.t = e.t;
    EpochContext ctx;
    ctx.rover = out ? &empty : &e;
    ctx.base = rtk::testing::nearest_base_epoch(base, e.t, &bi);
    ctx.base_station = &station;
    ctx.ephemerides = &eph;
    const std::size_t i0 = ii;
    while (ii < imu->size() && (*imu)[ii].gnss_time_ns <= e.t.ns) ++ii;
    ctx.imu_samples = std::span<const ImuSample>(imu->data() + i0, ii - i0);
    ci = nearest_frame(cam.frames, ci, e.t.ns);
    ctx.camera_features = ci < cam.frames.size() ? &cam.frames[ci] : nullptr;
    stage.process(ctx, &sol);
    if (k == first_out - 1) {
      EXPECT_TRUE(stage.info().window_epoch);
      if (!stage.info().window_epoch || truth.count(e.t.ns) == 0) return r;
      start_ecef = window_antenna(stage.window());
      start_truth = truth[e.t.ns];
    }
  }
  const GnssTime t_end = rover.epochs[static_cast<std::size_t>(first_out + n_out - 1)].t;
  if (truth.count(t_end.ns) == 0 || !stage.window().started()) return r;
  const Eigen::Vector3d d = window_antenna(stage.window()) - start_ecef;
  const Eigen::Vector3d d_true = truth[t_end.ns] - start_truth;
  const Eigen::Vector3d err = geo::ecef_to_enu(start_ecef + (d - d_true), start_ecef);
  r.drift_2d_m = std::hypot(err.x(), err.y());
  r.landmarks = stage.window().landmarks();
  r.ok = true;
  return r;
}

TEST_F(RtkIgCamera, LandmarksHoldTheDisplacementThroughAGnssOutage) {
  constexpr int kFirstOut = 12, kOut = 8;  // epochs 12-19 without a satellite
  const OutageRun imu_only = run_outage(sim(), false, kFirstOut, kOut);
  const OutageRun camera = run_outage(sim(), true, kFirstOut, kOut);
  ASSERT_TRUE(imu_only.ok && camera.ok);
  std::printf(
      "[ rtk-ig outage ] %d s: displacement error %.3f m with the camera (%d landmarks), "
      "%.3f m on the IMU alone\n",
      kOut, camera.drift_2d_m, camera.landmarks, imu_only.drift_2d_m);
  EXPECT_EQ(imu_only.landmarks, 0);
  EXPECT_GT(camera.landmarks, 20);
  // Measured (REPORT-h22-camrtk): 4.20 m against 8.41 m. Both are large: on this street the
  // window's NLOS-ridden GNSS leaves it with a heading error (13 deg in its velocity) and a gyro
  // bias of up to 0.05 rad/s that the outage carries on; the landmarks halve the drift but do
  // not hold the heading (they see relative motion only). The test asks only that they help.
  EXPECT_LT(camera.drift_2d_m, imu_only.drift_2d_m);
}

}  // namespace
}  // namespace canyon::fusion
