// Seed B's tightly coupled GNSS-RTK / visual / inertial window update time (issue 22, "Speed
// (bench_gvio)"): a simulated canyon-1 slice (`canyon sim --preset canyon1`, GPS + BeiDou on the
// bundled Nagoya nav, the Xsens stream, the forward camera's feature tracks) through RTK-IG's
// front half (core/fusion/rtk_ig_stage.h RtkIgFront: code WLS, SDs, slips, the IMU preintegrated
// between 1 Hz keyframes) into core/fusion's SlidingWindow, which gets what RtkIgWindow::process
// gives it (keyframe, AHRS tilt, the epoch's DD code, DD carrier and Doppler factors) plus the
// camera frame nearest the epoch through SlidingWindow::add_visual (anchored inverse depth,
// Cauchy). Each update (the adds, reweighting, triangulation, the Ceres solve, LAMBDA on the
// window's information with its re-solve, the newest covariance, the outlier test and the
// marginalization of the oldest keyframe) is timed on one core once the window is full; prints
// p50 / p99 / max against the targets (p50 <= 25 ms, p99 <= 50 ms), what the window held
// (keyframes, landmarks, residual and parameter blocks, iterations), and RTKLIB's time per epoch
// (rnx2rtkp -p 2, kinematic, GPS + BeiDou) on the same rover / base / nav files in the same run.
//
//   bench_gvio [--dir SIMDIR] [--seconds 60] [--keyframes 10] [--landmarks 150] [--iterations N]
//              [--no-rtklib] [--no-fail]
//
// --landmarks: WindowOptions::max_landmarks (the window's default is 200; the window
// holds ~150); --iterations: WindowOptions::max_iterations (default 10, per Ceres solve).
//
// Without --dir a canyon-1 slice of --seconds is simulated into a folder under the working
// directory (removed at the end). Exit status 1 when a target is missed (--no-fail: 0), 2 when
// the inputs cannot be made or read.
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "config/forward_camera.h"
#include "config/seeda_config.h"
#include "core/fusion/rtk_ig_stage.h"
#include "core/gnss/ephemeris.h"
#include "core/vision/pinhole_camera.h"
#include "drivers/camera/feature_csv.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tools/bench/vs_rtklib.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/obs_input.h"
#include "tools/lib/truth.h"
#include "tools/sim/forward_camera_sim.h"
#include "tools/sim/scenario.h"

namespace {

using namespace canyon;
namespace fs = std::filesystem;

// Unix time of the GPS epoch (1980-01-06 00:00:00 UTC).
constexpr std::int64_t kUnixAtGpsEpochNs = 315'964'800LL * kNsPerSecond;

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size())))];
}

double cpu_s() {
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec) + 1e-6 * static_cast<double>(ru.ru_utime.tv_usec) +
         static_cast<double>(ru.ru_stime.tv_sec) + 1e-6 * static_cast<double>(ru.ru_stime.tv_usec);
}

std::string gpst_arg(GnssTime t, bool date) {
  const CalendarTime c = to_calendar(t, TimeSystem::kGpst);
  char buf[40];
  if (date) {
    std::snprintf(buf, sizeof(buf), "%04d/%02d/%02d", c.year, c.month, c.day);
  } else {
    std::snprintf(buf, sizeof(buf), "%02d:%02d:%06.3f", c.hour, c.minute, c.second);
  }
  return buf;
}

// What RtkIgWindow::process does with a keyframe, with the camera frame's observations added to
// the window after the keyframe (RtkIgWindow takes no camera yet), and the solution the front
// half needs back.
void window_update(const fusion::RtkIgOptions& o, const fusion::RtkIgKeyframe& k,
                   std::span<const fusion::VisualObservation> visual, fusion::SlidingWindow* w,
                   fusion::RtkIgSolution* out) {
  out->window_id = k.window_id;
  out->seq = k.seq;
  out->t_ns = k.t_ns;
  out->usable = false;
  out->n_sds = k.n_sds;
  out->n_slips = k.n_slips;
  if (k.start) {
    *w = fusion::SlidingWindow(o.window);
    w->set_enu_anchor(k.anchor_ecef_m);
    w->start(k.first, k.prior);
  } else {
    w->add_keyframe(k.t_s, k.pre);
  }
  if (k.has_tilt) w->add_tilt(k.tilt, o.ahrs_tilt_sigma_rad);
  if (k.has_gnss) {
    const fusion::ImuPreintegration none(w->newest().accel_bias(), w->newest().gyro_bias());
    w->add_gnss_epoch(
        none, k.gyro_rad_s,
        std::span<const rtk::SingleDifference>(k.sds.data(), static_cast<std::size_t>(k.n_sds)));
  }
  w->add_visual(visual);
  out->report = w->solve();
  if (!out->report.usable || k.n_sds == 0) {
    if (k.start) *w = fusion::SlidingWindow(o.window);
  } else {
    out->usable = true;
  }
  out->started = w->started();
  if (out->started) {
    out->newest = w->newest();
    out->link = w->link();
    out->anchor = w->anchor();
    out->gravity_m_s2 = w->gravity();
  }
}

struct Inputs {
  ObsInput rover, base;
  NavData nav;
  std::vector<ImuSample> imu;
  std::vector<vision::FeatureFrame> frames;
  CameraCalibration cal;
  Truth truth;
  Eigen::Isometry3d imu_to_body = Eigen::Isometry3d::Identity();
};

bool load(const fs::path& dir, Inputs* in) {
  auto fail = [](const std::string& what) {
    std::fprintf(stderr, "bench_gvio: %s\n", what.c_str());
    return false;
  };
  auto rover = load_obs_input((dir / "rover.obs").string());
  auto base = load_obs_input((dir / "base.obs").string());
  auto nav = load_nav_files({(dir / "nav.rnx").string()});
  auto imu = load_xsens_imu((dir / "imu.xbus").string());
  auto sc = sim::load_scenario((dir / "scenario.yaml").string(), "/nonexistent-shared-data");
  auto feats = read_file((dir / "camera" / "features.csv").string());
  auto yaml = read_file((dir / "camera" / "camera.yaml").string());
  auto truth = read_truth_file((dir / "truth.csv").string(), TruthOptions{});
  if (!rover) return fail(rover.error().message);
  if (!base) return fail(base.error().message);
  if (!nav) return fail(nav.error().message);
  if (!imu) return fail(imu.error().message);
  if (!sc) return fail(sc.error().message);
  if (!feats) return fail(feats.error().message);
  if (!yaml) return fail(yaml.error().message);
  if (!truth) return fail(truth.error().message);
  auto cal = parse_camera_yaml(*yaml, "camera.yaml");
  if (!cal) return fail(cal.error().message);
  if (!cal->has_body_T_cam) return fail("camera.yaml has no body_T_cam");
  FeatureCsvParser parser;
  parser.feed(*feats, &in->frames);
  parser.finish(&in->frames);
  if (in->frames.empty()) return fail("camera/features.csv holds no frame");
  if (base->approx_pos_m.norm() < 6.0e6) return fail("base.obs has no APPROX POSITION XYZ");
  in->rover = std::move(rover).value();
  in->base = std::move(base).value();
  in->nav = std::move(nav).value();
  in->imu = std::move(imu).value();
  in->cal = *cal;
  in->truth = std::move(truth).value();
  in->imu_to_body = sc->mount.imu_to_body;
  return true;
}

}  // namespace

// NOLINTNEXTLINE(bugprone-exception-escape): a benchmark; std::bad_alloc may end it.
int main(int argc, char** argv) {
  std::string dir_arg;
  double seconds = 60.0;
  int max_keyframes = 10, max_landmarks = 150, max_iterations = 0;
  bool rtklib = true, no_fail = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help") {
      std::printf(
          "usage: bench_gvio [--dir SIMDIR] [--seconds 60] [--keyframes 10] [--landmarks 150] "
          "[--iterations N] [--no-rtklib] [--no-fail]\n");
      return 0;
    }
    if (a == "--dir" && i + 1 < argc) {
      dir_arg = argv[++i];
    } else if (a == "--seconds" && i + 1 < argc) {
      seconds = std::atof(argv[++i]);
    } else if (a == "--keyframes" && i + 1 < argc) {
      max_keyframes = std::atoi(argv[++i]);
    } else if (a == "--landmarks" && i + 1 < argc) {
      max_landmarks = std::atoi(argv[++i]);
    } else if (a == "--iterations" && i + 1 < argc) {
      max_iterations = std::atoi(argv[++i]);
    } else if (a == "--no-rtklib") {
      rtklib = false;
    } else if (a == "--no-fail") {
      no_fail = true;
    } else {
      std::fprintf(stderr, "bench_gvio: unknown argument '%s' (--help)\n", a.c_str());
      return 2;
    }
  }
  if (!(seconds >= 5.0 && seconds <= 330.0) || max_keyframes < 2 || max_keyframes > 50 ||
      max_landmarks < 0 || max_landmarks > 1000) {
    std::fprintf(stderr,
                 "bench_gvio: --seconds in [5, 330], --keyframes in [2, 50], --landmarks in [0, "
                 "1000]\n");
    return 2;
  }
  fs::path dir = dir_arg;
  fs::path made;
  if (dir.empty()) {
    made = fs::current_path() / ("bench_gvio_" + std::to_string(getpid()));
    fs::remove_all(made);
    dir = made;
    char dur[32];
    std::snprintf(dur, sizeof(dur), "%.0f", seconds);
    const std::string cmd =
        std::string(CANYON_BIN_DIR) + "/canyon sim --preset canyon1 --nav " + CANYON_SOURCE_DIR +
        "/tests/data/nagoya_static/base.nav" + " --start 2024-06-24T08:10:00 --duration " + dur +
        " --no-lidar --no-fisheye --forward-camera --out " + dir.string() + " >/dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) {
      std::fprintf(stderr, "bench_gvio: %s failed\n", cmd.c_str());
      return 2;
    }
  }
  Inputs in;
  if (!load(dir, &in)) {
    if (!made.empty()) fs::remove_all(made);
    return 2;
  }
  auto camera = vision::PinholeCamera::create(in.cal.intrinsics);
  if (!camera) {
    std::fprintf(stderr, "bench_gvio: %s\n", camera.error().message.c_str());
    return 2;
  }
  const EphemerisStore eph(std::move(in.nav));

  // RTK-IG as `canyon solve --mode rtk-ig --systems GC` builds it, without a solver time budget
  // (the iterations alone bound the solve: the time measured is the solve's own), the antenna
  // lever arm and the camera from the simulated mount (the window's body is the IMU's).
  rtk::RtkOptions ro;
  ro.use_gps = ro.use_beidou = true;
  ro.use_galileo = ro.use_qzss = false;
  ro.spp.use_gps = ro.spp.use_beidou = true;
  ro.spp.use_glonass = ro.spp.use_galileo = ro.spp.use_qzss = false;
  fusion::RtkIgOptions igo = seeda_rtk_ig_options(default_seeda_config(), ro, in.rover.approx_pos_m,
                                                  fusion::kNoSolverBudget_s);
  igo.window.max_keyframes = max_keyframes;
  igo.window.max_landmarks = max_landmarks;
  if (max_iterations > 0) igo.window.max_iterations = max_iterations;
  const Eigen::Isometry3d body_to_imu = in.imu_to_body.inverse();
  igo.window.lever_arm_m = body_to_imu.translation();
  const Eigen::Isometry3d cam_to_imu = body_to_imu * in.cal.camera_to_body;
  igo.window.camera.camera_to_body = Eigen::Quaterniond(cam_to_imu.linear());
  igo.window.camera.camera_in_body_m = cam_to_imu.translation();
  igo.window.camera_focal_px = in.cal.intrinsics.fx;
  if (in.cal.pixel_sigma_px > 0.0) igo.window.visual_sigma_px = 1.5 * in.cal.pixel_sigma_px;

  fusion::RtkIgFront front(igo);
  if (in.rover.approx_pos_m.norm() > 6.0e6) front.set_initial_position(in.rover.approx_pos_m);
  fusion::SlidingWindow window(igo.window);
  fusion::RtkIgKeyframe key;
  fusion::RtkIgSolution sol;
  BaseStation station;
  station.ecef_m = in.base.approx_pos_m;
  std::vector<fusion::VisualObservation> visual;
  visual.reserve(1024);

  std::vector<double> update_ms, update_cpu_ms, solver_ms;
  std::vector<double> landmarks, vis_res, res_blocks, par_blocks, eff_params, residuals,
      gnss_blocks, iterations, ambiguities, sds, cost_ratio, err_2d_m;
  int updates = 0, fixed = 0, no_frame = 0;
  std::size_t imu_i = 0, bi = 0, fi = 0, ti = 0;
  for (const ObsEpoch& e : in.rover.epochs) {
    while (bi + 1 < in.base.epochs.size() &&
           std::fabs(in.base.epochs[bi + 1].t - e.t) <= std::fabs(in.base.epochs[bi].t - e.t))
      ++bi;
    EpochContext ctx;
    ctx.rover = &e;
    ctx.ephemerides = &eph;
    ctx.base = in.base.epochs.empty() ? nullptr : &in.base.epochs[bi];
    ctx.base_station = &station;
    const std::size_t i0 = imu_i;
    while (imu_i < in.imu.size() && in.imu[imu_i].gnss_time_ns <= e.t.ns) ++imu_i;
    ctx.imu_samples = std::span<const ImuSample>(in.imu.data() + i0, imu_i - i0);
    if (!front.measure(ctx, true, &key)) continue;
    // The camera frame nearest the epoch (within 50 ms), its pixels undistorted.
    const std::int64_t t_unix_ns = gpst_to_utc_ns(e.t) + kUnixAtGpsEpochNs;
    while (fi + 1 < in.frames.size() && std::llabs(in.frames[fi + 1].t_ns - t_unix_ns) <=
                                            std::llabs(in.frames[fi].t_ns - t_unix_ns))
      ++fi;
    visual.clear();
    if (std::llabs(in.frames[fi].t_ns - t_unix_ns) <= 50'000'000) {
      for (const vision::FeatureObservation& f : in.frames[fi].features) {
        visual.push_back({f.track_id, camera->normalized(Eigen::Vector2d(f.u_px, f.v_px))});
      }
    } else {
      ++no_frame;
    }
    const bool full = window.started() && window.size() >= max_keyframes && !key.start;
    const double c0 = cpu_s();
    const auto w0 = std::chrono::steady_clock::now();
    window_update(igo, key, visual, &window, &sol);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0).count();
    const double cpu_ms = (cpu_s() - c0) * 1e3;
    front.on_solution(sol);
    if (!full || !sol.usable) continue;
    // A full window: this update added the newest keyframe and marginalized the oldest.
    ++updates;
    const fusion::SolveReport& r = sol.report;
    fixed += r.fixed ? 1 : 0;
    update_ms.push_back(ms);
    update_cpu_ms.push_back(cpu_ms);
    solver_ms.push_back(r.solver_time_s * 1e3);
    landmarks.push_back(r.n_landmarks);
    vis_res.push_back(r.n_visual_residuals);
    res_blocks.push_back(r.n_residual_blocks);
    par_blocks.push_back(r.n_parameter_blocks);
    eff_params.push_back(r.n_effective_parameters);
    residuals.push_back(r.n_residuals);
    gnss_blocks.push_back(r.n_gnss_residual_blocks);
    iterations.push_back(r.iterations);
    cost_ratio.push_back(r.initial_cost > 0.0 ? r.final_cost / r.initial_cost : 1.0);
    // The newest antenna against the simulator's truth at the epoch (horizontal, ENU).
    while (ti + 1 < in.truth.epochs.size() && in.truth.epochs[ti].t < e.t) ++ti;
    if (ti < in.truth.epochs.size() && in.truth.epochs[ti].t == e.t) {
      fusion::EpochLink at;
      at.anchor = window.anchor();
      at.lever_arm_m = igo.window.lever_arm_m;
      Eigen::Vector3d ecef = Eigen::Vector3d::Zero();
      fusion::antenna_ecef<double>(at, window.newest().pose.data(), window.newest().motion.data(),
                                   window.link().data(), &ecef, nullptr);
      const Eigen::Vector3d d =
          at.anchor.enu_to_ecef.transpose() * (ecef - in.truth.epochs[ti].ecef_m);
      err_2d_m.push_back(d.head<2>().norm());
    }
    ambiguities.push_back(window.ambiguities_in_use());
    sds.push_back(key.n_sds);
  }
  const std::size_t n_epochs = in.rover.epochs.size();
  if (updates == 0) {
    std::fprintf(stderr, "bench_gvio: no full-window update in %zu epochs\n", n_epochs);
    if (!made.empty()) fs::remove_all(made);
    return 2;
  }
  const double p50 = percentile(update_ms, 0.5), p99 = percentile(update_ms, 0.99),
               pmax = percentile(update_ms, 1.0);
  const bool pass = p50 <= 25.0 && p99 <= 50.0;
  std::printf(
      "bench_gvio: %d window updates with a full window of %d keyframes, at most %d landmarks (%zu "
      "epochs, 1 Hz; GPS + "
      "BeiDou DD code + DD carrier + Doppler, IMU, AHRS tilt, forward camera; %d fixed; %d "
      "epochs without a camera frame)\n",
      updates, max_keyframes, max_landmarks, n_epochs, fixed, no_frame);
  std::printf(
      "bench_gvio: per update (p50 [min-max]): landmarks %.0f [%.0f-%.0f], visual residuals %.0f, "
      "SDs of the new epoch %.0f, ambiguities in the window %.0f, residual blocks %.0f (GNSS "
      "%.0f), "
      "parameter blocks %.0f (%.0f tangent parameters, %.0f residuals), iterations %.0f "
      "[%.0f-%.0f] (final / initial cost %.3f)\n",
      percentile(landmarks, 0.5), percentile(landmarks, 0.0), percentile(landmarks, 1.0),
      percentile(vis_res, 0.5), percentile(sds, 0.5), percentile(ambiguities, 0.5),
      percentile(res_blocks, 0.5), percentile(gnss_blocks, 0.5), percentile(par_blocks, 0.5),
      percentile(eff_params, 0.5), percentile(residuals, 0.5), percentile(iterations, 0.5),
      percentile(iterations, 0.0), percentile(iterations, 1.0), percentile(cost_ratio, 0.5));
  std::printf(
      "bench_gvio: window update p50 %.2f ms, p99 %.2f ms, max %.2f ms on one core (CPU p50 %.2f "
      "ms; the Ceres solves alone p50 %.2f ms) (target p50 <= 25 ms, p99 <= 50 ms: %s)\n",
      p50, p99, pmax, percentile(update_cpu_ms, 0.5), percentile(solver_ms, 0.5),
      pass ? "PASS" : "FAIL");
  double err_mean = 0.0;
  for (const double x : err_2d_m) err_mean += x / static_cast<double>(err_2d_m.size());
  std::printf(
      "bench_gvio: newest antenna 2D error against the truth over these updates: mean %.2f m, "
      "max %.2f m (%zu epochs)\n",
      err_mean, percentile(err_2d_m, 1.0), err_2d_m.size());
  int rc = pass || no_fail ? 0 : 1;

  if (rtklib) {
    // rnx2rtkp -p 2 on the same files (decoded RINEX, no gzip): the whole run per epoch, and the
    // processing alone per epoch (the whole run minus a run over the first epoch only, which reads
    // the same files).
    const std::string pos = (fs::path(dir) / "bench_gvio_rtklib.pos").string();
    const Eigen::Vector3d& b = in.base.approx_pos_m;
    auto args = [&](bool first_only) {
      std::vector<std::string> a = {"rnx2rtkp",
                                    "-p",
                                    "2",
                                    "-f",
                                    "2",
                                    "-m",
                                    "15",
                                    "-sys",
                                    "G,C",
                                    "-r",
                                    std::to_string(b.x()),
                                    std::to_string(b.y()),
                                    std::to_string(b.z()),
                                    "-o",
                                    pos};
      if (first_only) {
        const GnssTime t0 = in.rover.epochs.front().t;
        a.insert(a.end(), {"-ts", gpst_arg(t0, true), gpst_arg(t0, false), "-te",
                           gpst_arg(t0, true), gpst_arg(t0, false)});
      }
      a.insert(a.end(), {(dir / "rover.obs").string(), (dir / "base.obs").string(),
                         (dir / "nav.rnx").string()});
      return a;
    };
    auto run = [&](bool first_only, double* wall_s, double* cpu) {
      const std::string key = first_only ? "first" : "all";
      double best = 1e300, best_cpu = 1e300;
      for (int i = 0; i < 3; ++i) {  // the fastest of three (neighbours on a shared machine)
        const double c_before = bench::child_cpu()[key].first;
        const auto a0 = std::chrono::steady_clock::now();
        if (bench::run_child(args(first_only), key) != 0) return false;
        best = std::min(
            best, std::chrono::duration<double>(std::chrono::steady_clock::now() - a0).count());
        best_cpu = std::min(best_cpu, bench::child_cpu()[key].first - c_before);
      }
      *wall_s = best;
      *cpu = best_cpu;
      return true;
    };
    double all_s = 0.0, all_cpu = 0.0, first_s = 0.0, first_cpu = 0.0;
    if (!run(false, &all_s, &all_cpu) || !run(true, &first_s, &first_cpu)) {
      std::printf("bench_gvio: rnx2rtkp could not run (not installed?): no RTKLIB ratio\n");
    } else {
      const double n = static_cast<double>(n_epochs);
      const double per_run_ms = all_s / n * 1e3;
      const double per_epoch_ms = std::max(0.0, all_s - first_s) / std::max(1.0, n - 1.0) * 1e3;
      const double per_epoch_cpu_ms =
          std::max(0.0, all_cpu - first_cpu) / std::max(1.0, n - 1.0) * 1e3;
      std::printf(
          "bench_gvio: rnx2rtkp -p 2 (kinematic EKF, GPS + BeiDou, same files, %zu epochs): %.3f "
          "ms "
          "per epoch processing (%.3f ms CPU; whole run incl. reading %.3f ms per epoch); the "
          "window update p50 is %.1fx that (%.1fx the whole run per epoch)\n",
          n_epochs, per_epoch_ms, per_epoch_cpu_ms, per_run_ms,
          per_epoch_ms > 0.0 ? p50 / per_epoch_ms : 0.0, p50 / per_run_ms);
    }
  }
  if (!made.empty()) fs::remove_all(made);
  return rc;
}
