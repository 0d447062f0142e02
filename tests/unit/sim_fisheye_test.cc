// Sky-camera renders: the true mask against closed-form and exact-prism sky solid angles, against
// the GNSS simulator's LOS/NLOS labels, through the image-sequence source, determinism, scenario
// keys, and the sensor-only mode on the real TST building model.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/vision/fisheye_camera.h"
#include "core/vision/sky_classify.h"
#include "daemon/runtime/time_base.h"
#include "drivers/camera/frame_pool.h"
#include "drivers/camera/replay_camera.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/lib/truth.h"
#include "tools/sim/fisheye_sim.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"
#include "tools/sim/sensor_only.h"
#include "tools/sim/sim.h"
#include "tools/sim/trajectory.h"

namespace canyon::sim {
namespace {

namespace fs = std::filesystem;
constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

std::string temp_dir(const std::string& name) {
  return (fs::temp_directory_path() / ("canyon_fisheye_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Sum of the solid angles of the mask's sky pixels. A pixel at theta_d = distort(theta) covers
// d Omega / dA = sin(theta) / (f^2 aspect theta_d theta_d'(theta)) sr (d Omega = sin theta
// d theta d phi, dA = f^2 aspect theta_d d theta_d d phi); equidistant: sin(theta) / (theta f^2).
double sky_solid_angle_sr(const FisheyeFrame& frame, const vision::FisheyeCamera& cam) {
  double sum = 0.0;
  const auto& o = cam.options();
  for (int v = 0; v < cam.height(); ++v) {
    for (int u = 0; u < cam.width(); ++u) {
      if (frame.mask[static_cast<std::size_t>(v) * cam.width() + u] != 255) continue;
      Eigen::Vector3d ray;
      if (!cam.unproject(u, v, &ray)) continue;
      const double theta = std::acos(std::clamp(ray.z(), -1.0, 1.0));
      double jac = 1.0;
      if (theta > 1e-6) {
        constexpr double h = 1e-7;
        const double slope = (cam.distort(theta + h) - cam.distort(theta - h)) / (2.0 * h);
        jac = std::sin(theta) / (cam.distort(theta) * slope);
      }
      sum += jac / (o.f_px * o.f_px * o.aspect);
    }
  }
  return sum;
}

Scenario parse_or_die(const std::string& yaml) {
  Result<Scenario> sc = parse_scenario(yaml, ScenarioPaths{});
  EXPECT_TRUE(sc.ok()) << (sc.ok() ? "" : sc.error().message);
  return sc.ok() ? *sc : Scenario{};
}

// A 3 km straight street along x, 22 m between facades, walls of 28 m (north) and 35 m (south).
std::string long_street_yaml(const std::string& fisheye) {
  return R"(
name: long_street
origin: {lat_deg: 35.13470, lon_deg: 136.97758, h_m: 103.0}
start_gpst: "2024-06-24T08:10:00"
duration_s: 10
nav: ["unused.nav"]
buildings:
  - {footprint_m: [[-1500, 11], [1500, 11], [1500, 31], [-1500, 31]], height_m: 28}
  - {footprint_m: [[-1500, -31], [1500, -31], [1500, -11], [-1500, -11]], height_m: 35}
trajectory:
  antenna_height_m: 1.9
  waypoints:
    - {xy_m: [-20, 2], speed_m_s: 4}
    - {xy_m: [60, 2], speed_m_s: 4}
fisheye: )" +
         fisheye + "\n";
}

TEST(FisheyeSim, LongStreetSkyIsTheClosedFormWedge) {
  // The default equidistant lens, and a Kannala-Brandt one with another size, focal length,
  // aspect and principal point.
  for (const std::string& cam :
       {std::string("{enabled: true}"),
        std::string("{enabled: true, model: kannala_brandt, k1: -0.03, k2: 0.004, width_px: 300, "
                    "height_px: 280, f_px: 92, aspect: 0.97, cx_px: 151.2, cy_px: 138.7, "
                    "fov_deg: 188}")}) {
    const Scenario sc = parse_or_die(long_street_yaml(cam));
    ASSERT_TRUE(sc.fisheye.enabled);
    const Scene scene(sc);
    auto traj = WaypointTrajectory::build(sc.trajectory, sc.duration_s);
    ASSERT_TRUE(traj.ok()) << traj.error().message;
    auto r = FisheyeRenderer::create(scene, &scene, {}, sc.fisheye);
    ASSERT_TRUE(r.ok()) << r.error().message;
    for (double t : {0.0, 4.0, 9.0}) {
      const VehicleState s = traj->at(t);
      FisheyeFrame frame;
      r->render(static_cast<std::int64_t>(t), t, s, &frame);
      // Two infinite walls: the sky is the dihedral wedge between the planes through the camera
      // and each roof edge, of solid angle 2 (pi - beta_n - beta_s).
      const Eigen::Vector3d c = s.pos_m + s.body_to_enu * sc.fisheye.camera_to_body.translation();
      const double beta_n = std::atan2(28.0 - c.z(), 11.0 - c.y());
      const double beta_s = std::atan2(35.0 - c.z(), c.y() + 11.0);
      const double analytic = 2.0 * (kPi - beta_n - beta_s);
      const double rendered = sky_solid_angle_sr(frame, r->camera());
      std::printf(
          "long street %s t=%.0f s: sky %.4f sr rendered, %.4f sr closed form (%+.2f %%), "
          "%.1f %% of the pixels\n",
          std::string(vision::to_string(sc.fisheye.camera.model)).c_str(), t, rendered, analytic,
          100.0 * (rendered / analytic - 1.0), 100.0 * frame.sky_fraction);
      // One ray per pixel: the two silhouette lines cut ~500 pixels, each off by up to half of
      // one.
      EXPECT_NEAR(rendered / analytic, 1.0, 0.005);
    }
  }
}

// The presets' buildings (no buses or trees): the rendered sky against the integral of the exact
// prism elevation mask (model_elevation_mask, an independent code path) over azimuth,
// Omega = sum_i (1 - sin el_i) * d az.
TEST(FisheyeSim, PresetSkyMatchesTheExactPrismMask) {
  for (const std::string preset : {"canyon1", "canyon2"}) {
    auto loaded = load_scenario(default_scenario_dir() + "/" + preset + ".yaml", "/nonexistent");
    ASSERT_TRUE(loaded.ok()) << loaded.error().message;
    Scenario sc = *loaded;
    sc.trees.clear();
    sc.bus_lanes.clear();
    const Scene scene(sc);
    auto traj = WaypointTrajectory::build(sc.trajectory, sc.duration_s);
    ASSERT_TRUE(traj.ok()) << traj.error().message;
    FisheyeSimOptions fo;
    fo.enabled = true;
    auto r = FisheyeRenderer::create(scene, &scene, {}, fo);
    ASSERT_TRUE(r.ok()) << r.error().message;
    double worst = 0.0;
    for (double t : {5.0, 20.0, 35.0, 100.0, 180.0, 230.0, 300.0}) {
      const VehicleState s = traj->at(t);
      FisheyeFrame frame;
      r->render(static_cast<std::int64_t>(t), t, s, &frame);
      const Eigen::Vector3d cam = s.pos_m + s.body_to_enu * fo.camera_to_body.translation();
      // Ten passes with the buildings turned about the camera by 0.1 deg steps sample the mask
      // every 0.1 deg of azimuth.
      double exact = 0.0;
      constexpr int kTurns = 10;
      for (int k = 0; k < kTurns; ++k) {
        const Eigen::Rotation2Dd turn(k * 0.1 * kDeg);
        std::vector<Building> turned = sc.buildings;
        for (Building& b : turned) {
          for (Eigen::Vector2d& v : b.footprint_m) v = cam.head<2>() + turn * (v - cam.head<2>());
        }
        std::array<double, 360> mask{}, nearest{};
        model_elevation_mask(turned, cam, mask, nearest);
        for (double el : mask) exact += (1.0 - std::sin(el * kDeg)) * kDeg / kTurns;
      }
      const double rendered = sky_solid_angle_sr(frame, r->camera());
      std::printf(
          "%s t=%5.1f s at (%6.1f, %6.1f): sky %.4f sr rendered, %.4f sr prism mask "
          "(%+.2f %%)\n",
          preset.c_str(), t, s.pos_m.x(), s.pos_m.y(), rendered, exact,
          100.0 * (rendered / exact - 1.0));
      worst = std::max(worst, std::fabs(rendered - exact));
    }
    // Both errors live on the silhouette, not in the area: the mask integral samples azimuth
    // every 0.1 deg (block corners step between samples) and the pixel grid cuts the ~500 px of
    // roof line at +-0.5 px (1 px = 1 / f^2 = 1.6e-4 sr at the centre). Measured: 0.0024 sr
    // (canyon1), 0.0051 sr (canyon2) at 256 px; at 1024 px (f = 316 px) canyon2's worst is
    // 0.0006 sr: the difference is the pixel grid, not the geometry.
    std::printf("%s: worst |rendered - prism mask| %.4f sr\n", preset.c_str(), worst);
    EXPECT_LT(worst, 0.01) << preset;
  }
}

// One canyon1 run (60 s, sky camera at 1 Hz) shared by the tests below; removed at exit.
struct Canyon1Run {
  std::string dir;
  Scenario sc;
  SimReport rep;
  bool ok = false;
  ~Canyon1Run() {
    if (!dir.empty()) fs::remove_all(dir);
  }
  void init() {
    dir = temp_dir("canyon1");
    auto loaded = load_scenario(default_scenario_dir() + "/canyon1.yaml", "/nonexistent");
    ASSERT_TRUE(loaded.ok()) << loaded.error().message;
    sc = *loaded;
    ScenarioOverrides o;
    o.nav_paths = {testing::test_data("nagoya_static/base.nav")};
    o.start_gpst = "2024-06-24T08:10:00";
    o.duration_s = 60.0;
    o.fisheye_yaml = "{rate_hz: 1}";
    Result<std::string> copy = apply_overrides(o, &sc);
    ASSERT_TRUE(copy.ok()) << copy.error().message;
    ASSERT_NE(copy->find("fisheye"), std::string::npos);
    SimOptions opt;
    opt.lidar = false;
    Result<SimReport> r = run_simulation(sc, *copy, dir, opt);
    ASSERT_TRUE(r.ok()) << r.error().message;
    rep = *r;
    std::printf("canyon1 60 s: %d frames, %.1f ms/frame to render (256 x 256), mean sky %.1f %%\n",
                rep.fisheye_frames, rep.fisheye_ms_per_frame, 100.0 * rep.fisheye_sky_fraction);
    ok = true;
  }
  static const Canyon1Run& get() {
    static Canyon1Run run;
    static const bool once = (run.init(), true);
    (void)once;
    return run;
  }
};

struct Label {
  GnssTime t;
  SatId sat;
  std::string cls;
};

std::vector<Label> read_labels(const std::string& path) {
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);
  std::vector<Label> out;
  while (std::getline(f, line)) {
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream s(line);
    int week = 0;
    double tow = 0.0;
    std::string sat, cls;
    s >> week >> tow >> sat >> cls;
    auto id = SatId::parse(sat);
    EXPECT_TRUE(id.has_value()) << sat;
    if (!id) continue;
    out.push_back(Label{GnssTime::from_week_tow(week, tow), *id, cls});
  }
  return out;
}

TEST(FisheyeSim, GnssLabelsAgreeWithTheTrueMask) {
  const Canyon1Run& run = Canyon1Run::get();
  ASSERT_TRUE(run.ok);
  ASSERT_EQ(run.rep.fisheye_frames, 61);
  const Scenario& sc = run.sc;
  Result<std::string> nav_text = read_file(run.dir + "/nav.rnx");
  ASSERT_TRUE(nav_text.ok());
  Result<NavData> nav = parse_rinex_nav(*nav_text, "nav.rnx");
  ASSERT_TRUE(nav.ok()) << nav.error().message;
  const EphemerisStore eph(std::move(*nav));
  auto traj = WaypointTrajectory::build(sc.trajectory, sc.duration_s);
  ASSERT_TRUE(traj.ok());
  const SceneFrame frame(sc);
  auto cam = vision::FisheyeCamera::create(sc.fisheye.camera);
  ASSERT_TRUE(cam.ok());
  const Eigen::Matrix3d mount = sc.fisheye.camera_to_body.linear();
  vision::SkyClassifyOptions co;
  co.margin_px = 3.0;  // the camera sits 10 cm above the antenna: < 1 px at the facades
  struct Count {
    int sky = 0, non_sky = 0, unknown = 0;
  };
  std::map<std::string, Count> counts;
  std::map<std::int64_t, cv::Mat> masks;
  constexpr std::array<double, 5> kSweep = {0.0, 1.0, 2.0, 3.0, 5.0};
  std::array<std::array<Count, 2>, kSweep.size()> sweep{};  // [margin][LOS, NLOS]
  for (const Label& l : read_labels(run.dir + "/labels.csv")) {
    // Receiver tags sit the clock bias (~0.1 ms) off the frame times (whole seconds).
    const double t_s = l.t - sc.start;
    const auto k = static_cast<std::int64_t>(std::llround(t_s));
    ASSERT_LT(std::fabs(t_s - static_cast<double>(k)), 0.005);
    if (masks.count(k) == 0) {
      char name[64];
      std::snprintf(name, sizeof(name), "/fisheye/mask_%06lld.png", static_cast<long long>(k));
      masks[k] = cv::imread(run.dir + name, cv::IMREAD_UNCHANGED);
      ASSERT_FALSE(masks[k].empty()) << name;
      ASSERT_EQ(masks[k].type(), CV_8UC1);
    }
    const cv::Mat& m = masks[k];
    const vision::SkyMaskView view{m.data, m.cols, m.rows, m.step[0]};
    const VehicleState s = traj->at(static_cast<double>(k));
    const Eigen::Vector3d p_ecef = frame.to_ecef(s.pos_m);
    const std::optional<SatState> st = eph.compute(l.sat, l.t.plus_s(-0.075));
    ASSERT_TRUE(st.has_value());
    const Eigen::Vector3d u = frame.ecef_to_enu * (st->pos_m - p_ecef).normalized();
    const vision::SatDirection dir{std::atan2(u.x(), u.y()), std::asin(u.z())};
    const vision::SkyClass c =
        vision::classify_direction(view, *cam, dir, s.body_to_enu, mount, co);
    // The detector's trade-off against the margin (printed, not asserted).
    for (std::size_t j = 0; j < kSweep.size(); ++j) {
      vision::SkyClassifyOptions cj;
      cj.margin_px = kSweep[j];
      const vision::SkyClass cc =
          vision::classify_direction(view, *cam, dir, s.body_to_enu, mount, cj);
      Count& n = sweep[j][l.cls == "NLOS" ? 1 : 0];
      (cc == vision::SkyClass::kSky      ? n.sky
       : cc == vision::SkyClass::kNonSky ? n.non_sky
                                         : n.unknown) += 1;
    }
    Count& n = counts[l.cls == "NLOS" ? "NLOS" : "LOS+MULTIPATH"];  // direct path blocked or not
    (c == vision::SkyClass::kSky      ? n.sky
     : c == vision::SkyClass::kNonSky ? n.non_sky
                                      : n.unknown) += 1;
  }
  ASSERT_EQ(counts.size(), 2U);
  const Count& nlos = counts["NLOS"];
  const Count& los = counts["LOS+MULTIPATH"];
  for (const auto& [cls, c] : counts) {
    std::printf(
        "%-14s %4d signals: %4d on sky, %4d on non-sky, %3d within %.0f px of the mask "
        "edge (unknown)\n",
        cls.c_str(), c.sky + c.non_sky + c.unknown, c.sky, c.non_sky, c.unknown, co.margin_px);
  }
  ASSERT_GT(nlos.sky + nlos.non_sky, 20);
  ASSERT_GT(los.sky + los.non_sky, 20);
  const double nlos_agree = static_cast<double>(nlos.non_sky) / (nlos.sky + nlos.non_sky);
  const double los_agree = static_cast<double>(los.sky) / (los.sky + los.non_sky);
  // As an NLOS detector (non-sky = NLOS; unknown = not detected).
  const double precision = static_cast<double>(nlos.non_sky) / (nlos.non_sky + los.non_sky);
  const double recall =
      static_cast<double>(nlos.non_sky) / (nlos.sky + nlos.non_sky + nlos.unknown);
  std::printf(
      "NLOS on non-sky %.2f %%, LOS on sky %.2f %% (edge excluded); as a detector: "
      "precision %.3f, recall %.3f\n",
      100.0 * nlos_agree, 100.0 * los_agree, precision, recall);
  EXPECT_GE(nlos_agree, 0.95);
  EXPECT_GE(los_agree, 0.95);
  std::printf("margin px | NLOS precision | NLOS recall | LOS on sky | unknown\n");
  for (std::size_t j = 0; j < kSweep.size(); ++j) {
    const Count& lo = sweep[j][0];
    const Count& nl = sweep[j][1];
    std::printf("%9.0f | %14.3f | %11.3f | %10.3f | %7d\n", kSweep[j],
                static_cast<double>(nl.non_sky) / std::max(1, nl.non_sky + lo.non_sky),
                static_cast<double>(nl.non_sky) / std::max(1, nl.sky + nl.non_sky + nl.unknown),
                static_cast<double>(lo.sky) / std::max(1, lo.sky + lo.non_sky + lo.unknown),
                lo.unknown + nl.unknown);
  }
}

TEST(FisheyeSim, ImageSequenceSourceReadsTheRender) {
  const Canyon1Run& run = Canyon1Run::get();
  ASSERT_TRUE(run.ok);
  const std::string dir = run.dir + "/fisheye";
  for (const auto& [sidecar, color, type] :
       {std::tuple{"images.csv", ImageColor::kBgr, CV_8UC3},
        std::tuple{"masks.csv", ImageColor::kUnchanged, CV_8UC1}}) {
    ImageSequenceOptions o;
    o.directory = dir;
    o.sidecar = dir + "/" + sidecar;
    o.color = color;
    ImageSequenceSource src(o);
    Result<bool> opened = src.open();
    ASSERT_TRUE(opened.ok()) << opened.error().message;
    EXPECT_EQ(src.frame_count(), 61U);
    EXPECT_EQ(src.width(), 256);
    EXPECT_EQ(src.height(), 256);
    EXPECT_EQ(src.type(), type);
    Result<std::vector<FrameTime>> rows = parse_frame_sidecar(slurp(o.sidecar), o.sidecar);
    ASSERT_TRUE(rows.ok()) << rows.error().message;
    FramePool pool(4, src.width(), src.height(), src.type());
    int slot = FramePool::kNoSlot;
    std::size_t n = 0;
    while (src.next(&pool, &slot) == FrameStatus::kFrame) {
      const Frame& f = pool.frame(slot);
      ASSERT_LT(n, rows->size());
      EXPECT_EQ(f.info.rx_mono_ns, (*rows)[n].t_ns);
      // The sidecar's Unix ns map onto the replay timeline (GPST) at the frame's scenario time,
      // as the pcap's record times do: frame n is at start + n s.
      EXPECT_EQ(runtime::unix_ns_to_gpst_ns(f.info.rx_mono_ns),
                run.sc.start.ns + static_cast<std::int64_t>(n) * 1'000'000'000LL);
      const cv::Mat direct = cv::imread(dir + "/" + (*rows)[n].key, cv::IMREAD_UNCHANGED);
      ASSERT_EQ(direct.type(), f.image.type());
      EXPECT_EQ(cv::norm(direct, f.image, cv::NORM_INF), 0.0);
      if (type == CV_8UC1) {
        // Only 0 and 255 in a mask.
        const int n255 = cv::countNonZero(f.image == 255), n0 = cv::countNonZero(f.image == 0);
        EXPECT_EQ(n255 + n0, f.image.rows * f.image.cols);
      }
      pool.release(slot);
      ++n;
    }
    EXPECT_EQ(n, 61U);
  }
}

TEST(FisheyeSim, SameSeedSameBytesAnyThreads) {
  // canyon1 with its trees and buses, 3 frames.
  auto render_to = [](const std::string& dir, std::uint64_t seed, int threads) {
    auto loaded = load_scenario(default_scenario_dir() + "/canyon1.yaml", "/nonexistent");
    EXPECT_TRUE(loaded.ok());
    Scenario sc = *loaded;
    Scenario solid_sc = sc;
    solid_sc.trees.clear();
    const Scene solid(solid_sc);
    auto traj = WaypointTrajectory::build(sc.trajectory, sc.duration_s);
    EXPECT_TRUE(traj.ok());
    FisheyeSimOptions fo = sc.fisheye;
    fo.enabled = true;
    fo.rate_hz = 1.0;
    fo.seed = seed;
    fo.threads = threads;
    auto r = FisheyeRenderer::create(solid, &solid, sc.trees, fo);
    ASSERT_TRUE(r.ok()) << r.error().message;
    // Seconds 18-20: the vehicle passes the tree at x = 60 m.
    auto rep = write_fisheye_frames(*r, *traj, {FrameSpan{18.0, 20.0}}, dir);
    EXPECT_TRUE(rep.ok()) << rep.error().message;
    EXPECT_EQ(rep->frames, 3);
  };
  const std::string a = temp_dir("det_a"), b = temp_dir("det_b"), c = temp_dir("det_c");
  render_to(a, 11, 1);
  render_to(b, 11, 2);
  render_to(c, 12, 1);
  int images_differ = 0;
  for (const std::string name :
       {"img_000018.png", "img_000019.png", "img_000020.png", "mask_000018.png", "mask_000019.png",
        "mask_000020.png", "images.csv", "masks.csv", "poses.csv"}) {
    const std::string pa = (fs::path(a) / name).string(), pb = (fs::path(b) / name).string(),
                      pc = (fs::path(c) / name).string();
    const std::string fa = slurp(pa);
    ASSERT_FALSE(fa.empty()) << name;
    EXPECT_EQ(fa, slurp(pb)) << name << " differs between 1 and 2 threads";
    if (name.rfind("img_", 0) == 0) {
      images_differ += fa != slurp(pc);
    } else if (name.rfind("mask_", 0) == 0) {
      // Another seed draws other foliage (and looks); buildings and buses stay where they are.
      const cv::Mat ma = cv::imread(pa, cv::IMREAD_UNCHANGED);
      const cv::Mat mc = cv::imread(pc, cv::IMREAD_UNCHANGED);
      const double changed = cv::countNonZero(ma != mc) / static_cast<double>(ma.total());
      std::printf("%s: %.3f %% of the mask changes with the seed\n", name.c_str(), 100.0 * changed);
      EXPECT_LT(changed, 0.01) << name;
    } else {
      EXPECT_EQ(fa, slurp(pc)) << name << ": times and poses depend on the seed";
    }
  }
  EXPECT_EQ(images_differ, 3);
  for (const std::string& d : {a, b, c}) fs::remove_all(d);
}

TEST(FisheyeSim, ScenarioKeysAreChecked) {
  auto error_of = [](const std::string& fisheye) {
    Result<Scenario> sc = parse_scenario(long_street_yaml(fisheye), ScenarioPaths{});
    return sc.ok() ? std::string() : sc.error().message;
  };
  EXPECT_EQ(error_of("{width_px: 10}"), "fisheye.width_px: 10 outside [16, 4096] px");
  EXPECT_EQ(error_of("{width_px: 100.5}"), "fisheye.width_px: 100.5 is not a whole number");
  EXPECT_EQ(error_of("{fov_deg: 200}"), "fisheye.fov_deg: 200 outside [180, 190] deg");
  EXPECT_EQ(error_of("{rate_hz: 0}"), "fisheye.rate_hz: 0 outside [0.1, 30] Hz");
  EXPECT_EQ(error_of("{model: pinhole}"),
            "fisheye.model: 'pinhole' is not one of equidistant, kannala_brandt");
  EXPECT_EQ(error_of("{cx_px: 400}").rfind("fisheye.cx_px: 400 outside [-0.5, 255.5] px", 0), 0U);
  EXPECT_EQ(error_of("{model: kannala_brandt, k1: -0.4}").rfind("fisheye.k1..k4:", 0), 0U);
  EXPECT_EQ(error_of("{zoom: 2}").rfind("fisheye.zoom: unknown key (allowed: ", 0), 0U);
  EXPECT_EQ(error_of("{mount: {rpy_deg: [0, 0]}}"),
            "fisheye.mount.rpy_deg: expected a list of 3 numbers");
  // Defaults and the principal point following the size.
  const Scenario sc = parse_or_die(long_street_yaml(
      "{enabled: true, width_px: 320, height_px: 240, f_px: 99, rate_hz: 5, mount: "
      "{translation_m: [0.3, 0, 0.05], rpy_deg: [0, 0, 90]}}"));
  EXPECT_TRUE(sc.fisheye.enabled);
  EXPECT_DOUBLE_EQ(sc.fisheye.camera.cx_px, 159.5);
  EXPECT_DOUBLE_EQ(sc.fisheye.camera.cy_px, 119.5);
  EXPECT_DOUBLE_EQ(sc.fisheye.rate_hz, 5.0);
  EXPECT_NEAR(sc.fisheye.camera_to_body.translation().x(), 0.3, 1e-12);
  EXPECT_TRUE(sc.fisheye.camera_to_body.linear().isApprox(
      FisheyeSimOptions::default_camera_to_body().linear(), 1e-12));
  // Off unless asked; --fisheye FILE turns it on.
  EXPECT_FALSE(parse_or_die(long_street_yaml("{}")).fisheye.enabled);
  auto f = parse_fisheye_options("{rate_hz: 3}", "cam.yaml");
  ASSERT_TRUE(f.ok());
  EXPECT_TRUE(f->enabled);
  auto bad = parse_fisheye_options("{f_px: 0}", "cam.yaml");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, "cam.yaml: fisheye.f_px: 0 outside [1, 10000] px");
}

// The sensor-only mode on the real TST drive and the PolyU TST building model: for every frame
// and azimuth the model's exact elevation mask (skymask.csv of the same run) separates sky
// (4 deg above it) from building (4 deg below it) in the rendered mask.
TEST(FisheyeSim, SensorOnlyRendersTheRealBuildingModel) {
  constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
  constexpr char kTruth[] = "urbannav_hk_20190428_tst/groundTruth_TST.csv";
  constexpr char kObs[] = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  CANYON_REQUIRE_SHARED(kKml);
  CANYON_REQUIRE_SHARED(kTruth);
  CANYON_REQUIRE_SHARED(kObs);
  SensorOnlyOptions o;
  o.scene_path = testing::shared_data(kKml);
  auto epochs = read_obs_epoch_times(testing::shared_data(kObs));
  ASSERT_TRUE(epochs.ok()) << epochs.error().message;
  o.epochs = *epochs;
  auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
  ASSERT_TRUE(truth.ok()) << truth.error().message;
  for (const TruthEpoch& e : truth->epochs) o.truth.push_back(TruthFix{e.t, e.ecef_m});
  o.tow_ranges = *parse_tow_ranges("46751-46760");
  o.lead_in_s = 0.0;
  o.write_lidar = o.write_imu = false;
  o.fisheye.enabled = true;
  o.fisheye.rate_hz = 1.0;
  const std::string dir = temp_dir("tst");
  auto rep = run_sensor_only(o, dir);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  std::printf("TST sensor-only: %d frames, %.1f ms/frame, mean sky %.1f %%\n", rep->fisheye_frames,
              rep->fisheye_ms_per_frame, 100.0 * rep->fisheye_sky_fraction);
  ASSERT_GE(rep->fisheye_frames, 9);
  // skymask.csv rows by TOW.
  std::map<long long, std::vector<double>> skymask;
  {
    std::ifstream f(dir + "/skymask.csv");
    std::string line;
    std::getline(f, line);
    while (std::getline(f, line)) {
      std::replace(line.begin(), line.end(), ',', ' ');
      std::istringstream s(line);
      int week = 0;
      double tow = 0.0;
      s >> week >> tow;
      std::vector<double> el(360);
      for (double& e : el) s >> e;
      skymask[std::llround(tow * 10.0)] = el;
    }
  }
  auto cam = vision::FisheyeCamera::create(o.fisheye.camera);
  ASSERT_TRUE(cam.ok());
  std::ifstream poses(dir + "/fisheye/poses.csv");
  std::string line;
  std::getline(poses, line);
  int checked = 0, agree = 0, frames = 0;
  while (std::getline(poses, line)) {
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream s(line);
    std::string file;
    long long t_ns = 0;
    int week = 0;
    double tow = 0, e = 0, n = 0, u = 0, qw = 0, qx = 0, qy = 0, qz = 0;
    s >> file >> t_ns >> week >> tow >> e >> n >> u >> qw >> qx >> qy >> qz;
    ASSERT_FALSE(s.fail()) << line;
    // The epoch this frame serves: receiver tags sit a few ms off the frame time.
    auto it = skymask.lower_bound(std::llround((tow - 0.05) * 10.0));
    if (it == skymask.end() || std::fabs(it->first / 10.0 - tow) > 0.05) continue;
    const cv::Mat m = cv::imread(dir + "/fisheye/mask" + file.substr(3), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(m.empty()) << file;
    ++frames;
    const Eigen::Quaterniond cam_to_enu(qw, qx, qy, qz);
    for (int i = 0; i < 360; ++i) {
      const double el = it->second[static_cast<std::size_t>(i)];
      const double az = (i + 0.5) * kDeg;
      for (const double probe : {el + 4.0, el - 4.0}) {
        if (probe < 1.0 || probe > 85.0) continue;
        const Eigen::Vector3d d = cam_to_enu.conjugate() * vision::enu_from_az_el(az, probe * kDeg);
        const vision::Pixel px = cam->project(d);
        ASSERT_TRUE(px.in_image);
        const bool sky = m.at<std::uint8_t>(static_cast<int>(std::lround(px.v_px)),
                                            static_cast<int>(std::lround(px.u_px))) == 255;
        ++checked;
        agree += sky == (probe > el);
      }
    }
  }
  std::printf(
      "TST: %d frames matched to epochs, %d probes 4 deg either side of the model mask, "
      "%.2f %% agree\n",
      frames, checked, 100.0 * agree / std::max(checked, 1));
  EXPECT_GE(frames, 9);
  EXPECT_GT(checked, 3000);
  EXPECT_GE(static_cast<double>(agree) / checked, 0.99);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon::sim
