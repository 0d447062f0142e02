// Camera + LiDAR NLOS classification: the fusion rule, the margin's growth with the heading
// uncertainty, the disc's confidence rule, and end to end on simulated canyon 1 with the true sky
// masks (canyon sim --fisheye -> canyon solve --nlos lidar|camera|fused -> labels and truth).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/nlos/camera_nlos.h"
#include "tests/unit/pos_eval_util.h"
#include "tests/unit/test_data.h"
#include "tests/unit/text_util.h"
#include "tools/lib/eval.h"
#include "tools/lib/nlos_eval.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/sky_mask_source.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = 3.14159265358979323846 / 180.0;

TEST(DecideNlos, EachModeReadsItsSensorAndFusedTakesEitherBlock) {
  using E = PathEvidence;
  using S = NlosSensor;
  const E all[] = {E::kNone, E::kClear, E::kBlocked};
  for (const E l : all) {
    for (const E c : all) {
      const NlosDecision dl = decide_nlos(NlosSensorMode::kLidar, l, c);
      EXPECT_EQ(dl.path, l);
      EXPECT_EQ(dl.by, l == E::kNone ? S::kNone : S::kLidar);
      const NlosDecision dc = decide_nlos(NlosSensorMode::kCamera, l, c);
      EXPECT_EQ(dc.path, c);
      EXPECT_EQ(dc.by, c == E::kNone ? S::kNone : S::kCamera);
    }
  }
  const auto f = [](E l, E c) { return decide_nlos(NlosSensorMode::kFused, l, c); };
  // Either sensor's block wins over the other's clear; both blocked: both decided.
  EXPECT_EQ(f(E::kBlocked, E::kClear).path, E::kBlocked);
  EXPECT_EQ(f(E::kBlocked, E::kClear).by, S::kLidar);
  EXPECT_EQ(f(E::kClear, E::kBlocked).by, S::kCamera);
  EXPECT_EQ(f(E::kBlocked, E::kBlocked).by, S::kBoth);
  // Camera unknown defers to the LiDAR, and the reverse.
  EXPECT_EQ(f(E::kClear, E::kNone).path, E::kClear);
  EXPECT_EQ(f(E::kClear, E::kNone).by, S::kLidar);
  EXPECT_EQ(f(E::kNone, E::kBlocked).by, S::kCamera);
  EXPECT_EQ(f(E::kClear, E::kClear).by, S::kBoth);
  EXPECT_EQ(f(E::kNone, E::kNone).path, E::kNone);
  EXPECT_EQ(f(E::kNone, E::kNone).by, S::kNone);
}

struct Fixture {
  vision::FisheyeCamera camera;
  std::vector<std::uint8_t> pixels;
  SkyMaskInput in;
};

// A zenith camera (the simulator's default mount) over a mask that is sky for u >= `edge_u`.
Fixture make_fixture(int edge_u) {
  auto cam = vision::FisheyeCamera::create(vision::FisheyeOptions{});
  EXPECT_TRUE(cam);
  Fixture f{*cam, {}, {}};
  f.pixels.assign(static_cast<std::size_t>(f.camera.width()) * f.camera.height(), 0);
  for (int v = 0; v < f.camera.height(); ++v) {
    for (int u = edge_u; u < f.camera.width(); ++u) {
      f.pixels[static_cast<std::size_t>(v) * f.camera.width() + u] = 255;
    }
  }
  return f;
}
void point(Fixture* f) {
  f->in.mask = vision::SkyMaskView{f->pixels.data(), f->camera.width(), f->camera.height(),
                                   static_cast<std::size_t>(f->camera.width())};
  f->in.camera = &f->camera;
  f->in.camera_to_body = Eigen::AngleAxisd(90 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  f->in.body_to_enu = Eigen::Quaterniond::Identity();
}

TEST(SkyMargin, GrowsWithHeadingSigmaAndZenithAngle) {
  Fixture f = make_fixture(0);
  point(&f);
  CameraNlosOptions o;
  o.tilt_sigma_deg = 0.0;
  o.heading_sigma_deg = 0.0;
  const vision::SatDirection low{30 * kDeg, 20 * kDeg}, high{30 * kDeg, 80 * kDeg};
  EXPECT_NEAR(sky_margin_px(f.in, low, o), o.mask_margin_px, 1e-9);
  o.heading_sigma_deg = 1.0;
  const double m_low = sky_margin_px(f.in, low, o);
  const double m_high = sky_margin_px(f.in, high, o);
  // Zenith lens: a heading error moves a pixel by r(theta) dpsi = f theta dpsi (equidistant).
  const double dpsi = o.heading_margin_sigmas * 1.0 * kDeg;
  const double chord = [&](double theta) {
    return 2.0 * 79.0 * theta * std::sin(dpsi / 2);
  }(70 * kDeg);
  EXPECT_NEAR(m_low - o.mask_margin_px, chord, 1e-6);
  EXPECT_LT(m_high, m_low);
  o.heading_sigma_deg = 2.0;
  EXPECT_GT(sky_margin_px(f.in, low, o), m_low + 1.0);
}

TEST(ClassifySky, UnanimousOrFractionOfTheDisc) {
  // Sky for u >= 128: a satellite whose pixel lies 2 px on the sky side of that edge.
  Fixture f = make_fixture(128);
  point(&f);
  CameraNlosOptions o;
  o.heading_sigma_deg = 0.0;
  o.tilt_sigma_deg = 0.0;
  o.mask_margin_px = 4.0;
  o.min_class_fraction = 1.0;
  vision::SatDirection sat{0.0, 45 * kDeg};
  double best = 1e9;
  for (double az = 0; az < 360; az += 0.05) {
    const vision::Pixel p = vision::project_az_el(f.camera, az * kDeg, sat.el_rad, f.in.body_to_enu,
                                                  f.in.camera_to_body);
    if (p.in_image && std::abs(p.u_px - 129.5) < best) {
      best = std::abs(p.u_px - 129.5);
      sat.az_rad = az * kDeg;
    }
  }
  ASSERT_LT(best, 0.1);
  EXPECT_EQ(classify_sky(f.in, sat, o), vision::SkyClass::kUnknown);  // the disc straddles
  o.min_class_fraction = 0.6;  // ~ 3/4 of a 4 px disc 2 px into the sky is sky
  EXPECT_EQ(classify_sky(f.in, sat, o), vision::SkyClass::kSky);
  o.min_class_fraction = 0.9;
  EXPECT_EQ(classify_sky(f.in, sat, o), vision::SkyClass::kUnknown);
  o.mask_margin_px = 1.0;  // the disc is all sky now
  o.min_class_fraction = 1.0;
  EXPECT_EQ(classify_sky(f.in, sat, o), vision::SkyClass::kSky);
}

// Masks at the given GPST ns, 256 x 256, each filled with its index (to tell them apart).
class FakeMasks final : public SkyMaskSource {
 public:
  explicit FakeMasks(std::vector<std::int64_t> t_ns) : t_ns_(std::move(t_ns)) {}
  Result<bool> next(SkyMaskFrame* out) override {
    if (next_ >= t_ns_.size()) return false;
    out->width = out->height = 256;
    out->pixels.assign(256 * 256, static_cast<std::uint8_t>(next_));
    out->t_ns = t_ns_[next_++];
    return true;
  }
  std::string describe() const override { return "fake"; }

 private:
  std::vector<std::int64_t> t_ns_;
  std::size_t next_ = 0;
};

TEST(CameraAiding, NewestMaskNotLaterThanTheEpochWithinTheAgeLimit) {
  constexpr std::int64_t kS = 1'000'000'000;
  const std::int64_t t0 = 1000 * kS;
  SkyCameraModel cam;
  auto c = CameraAiding::create(std::make_unique<FakeMasks>(std::vector<std::int64_t>{
                                    t0 + kS / 2, t0 + 3 * kS / 4, t0 + 3 * kS}),
                                cam, 600'000'000);
  ASSERT_TRUE(c) << c.error().message;
  const std::vector<AttitudeSample> att = {{t0, Eigen::Quaterniond::Identity()},
                                           {t0 + 10 * kS, Eigen::Quaterniond::Identity()}};
  SkyMaskInput in;
  auto at = [&](std::int64_t t_ns) { return (*c)->advance_to(GnssTime{t_ns}, att, &in); };
  ASSERT_TRUE(at(t0));  // before the first mask
  EXPECT_EQ(in.mask.data, nullptr);
  auto r = at(t0 + kS);  // masks 0 and 1 are due: 1, the newest, 0.25 s old
  ASSERT_TRUE(r && *r);
  EXPECT_EQ(in.mask.data[0], 1);
  EXPECT_NEAR(in.age_s, 0.25, 1e-12);
  r = at(t0 + 2 * kS);  // mask 1 is 1.25 s old, mask 2 not yet taken: LiDAR only
  ASSERT_TRUE(r);
  EXPECT_FALSE(*r);
  r = at(t0 + 3 * kS);  // mask 2 exactly at the epoch
  ASSERT_TRUE(r && *r);
  EXPECT_EQ(in.mask.data[0], 2);
  EXPECT_EQ(in.age_s, 0.0);
  const CameraAidingStats& s = (*c)->stats();
  EXPECT_EQ(s.masks_read, 3u);
  EXPECT_EQ(s.masks_unused, 1u);  // mask 0, superseded by 1 before any epoch
  EXPECT_EQ(s.epochs_no_mask, 1u);
  EXPECT_EQ(s.epochs_mask_too_old, 1u);
  EXPECT_EQ(s.epochs_with_mask, 2u);
}

using testing::run_quiet;

// The camera alone as a classifier, from a fused run's sat log: its `sky` column is the
// camera's own class of every satellite (non-sky = NLOS, sky = LOS, unknown or empty =
// unclassified), written into the class column for evaluate_nlos.
std::string camera_only_log(const std::string& fused_log) {
  std::istringstream in(fused_log);
  std::string line, out;
  int cls = -1, sky = -1;
  bool header = true;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (!line.empty() && line.back() == ',') f.emplace_back();
    if (header) {
      for (int k = 0; k < static_cast<int>(f.size()); ++k) {
        if (f[k] == "class") cls = k;
        if (f[k] == "sky") sky = k;
      }
      header = false;
    } else if (cls >= 0 && sky >= 0 && sky < static_cast<int>(f.size())) {
      f[cls] = f[sky] == "non-sky" ? "FNLOS" : f[sky] == "sky" ? "LOS" : "UNKNOWN";
    }
    for (std::size_t k = 0; k < f.size(); ++k) out += (k == 0 ? "" : ",") + f[k];
    out += "\n";
  }
  EXPECT_GE(cls, 0);
  EXPECT_GE(sky, 0);
  return out;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Canyon 1, 40 s of drive, sky camera at 1 Hz with the simulator's true masks (the 90 s table of
// the README comes from the same commands).
TEST(CameraFusionCanyon1, CameraAndFusedClassesAgainstLabels) {
  const std::string bin = std::string(CANYON_BIN_DIR) + "/canyon";
  const fs::path dir = fs::temp_directory_path() / ("nlos_fusion_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "cam.yaml") << "rate_hz: 1\n";
  ASSERT_EQ(run_quiet(bin + " sim --preset canyon1 --nav " +
                      testing::test_data("nagoya_static/base.nav") +
                      " --start 2024-06-24T08:10:00 --duration 40 --fisheye " +
                      (dir / "cam.yaml").string() + " --out " + (dir / "sim").string()),
            0);
  const fs::path sim = dir / "sim";
  const std::string common =
      " --obs " + (sim / "rover.obs").string() + " --nav " + (sim / "nav.rnx").string() +
      " --lidar " + (sim / "lidar.pcap").string() + " --imu " + (sim / "imu.xbus").string() +
      " --sky-masks " + (sim / "fisheye").string() + " --quiet";
  ASSERT_EQ(run_quiet(bin + " solve --mode wls --out " + (dir / "wls.pos").string() + common), 0);
  const EvalResult wls = testing::eval_pos(dir / "wls.pos", sim / "truth.csv");
  ASSERT_GT(wls.n_evaluated, 35);
  const std::string labels = slurp(sim / "labels.csv");
  struct Row {
    std::string sensor;
    NlosEvalResult nl;
    EvalResult pos;
  };
  std::vector<Row> rows;
  for (const std::string s : {"lidar", "fused"}) {
    std::string cmd = bin;
    cmd += " solve --mode cr-wls --nlos " + s;
    cmd += " --out " + (dir / (s + ".pos")).string();
    cmd += " --sat-log " + (dir / (s + ".csv")).string();
    cmd += common;
    ASSERT_EQ(run_quiet(cmd), 0) << s;
    auto nl = evaluate_nlos(labels, slurp(dir / (s + ".csv")));
    ASSERT_TRUE(nl) << nl.error().message;
    rows.push_back({s, *nl, testing::eval_pos(dir / (s + ".pos"), sim / "truth.csv")});
  }
  auto cam = evaluate_nlos(labels, camera_only_log(slurp(dir / "fused.csv")));
  ASSERT_TRUE(cam) << cam.error().message;
  std::printf("canyon 1, 40 s, true sky masks at 1 Hz: WLS 2D mean %.2f m\n", wls.err_2d.mean_m);
  std::printf("%-7s %9s %7s %10s %7s %12s %8s %7s\n", "nlos", "precision", "recall", "recall_all",
              "uncls", "cr-wls 2D m", "x WLS", "avail%");
  for (const Row& r : rows) {
    std::printf("%-7s %9.3f %7.3f %10.3f %7zu %12.2f %8.2f %7.1f\n", r.sensor.c_str(),
                r.nl.precision, r.nl.recall, r.nl.recall_all, r.nl.unclassified,
                r.pos.err_2d.mean_m, r.pos.err_2d.mean_m / wls.err_2d.mean_m,
                r.pos.availability_pct);
  }
  std::printf("%-7s %9.3f %7.3f %10.3f %7zu   (classes of the fused run's sky column)\n", "camera",
              cam->precision, cam->recall, cam->recall_all, cam->unclassified);
  const Row& lidar = rows[0];
  const Row& fused = rows[1];
  for (const Row& r : rows) {
    EXPECT_GT(r.nl.matched + r.nl.unclassified, 400u) << r.sensor;
    EXPECT_DOUBLE_EQ(r.pos.availability_pct, 100.0) << r.sensor;
  }
  // The camera sees the upper facades the LiDAR's +10.7 deg top beam misses; with the true masks
  // and the heading-grown margin what it decides is right, and it abstains on few satellites.
  EXPECT_GE(cam->precision, 0.95) << format_nlos_eval(*cam, "camera");
  EXPECT_GE(cam->recall_all, 0.90) << format_nlos_eval(*cam, "camera");
  EXPECT_GE(fused.nl.precision, 0.95) << format_nlos_eval(fused.nl, "fused");
  EXPECT_GE(fused.nl.recall_all, 0.90) << format_nlos_eval(fused.nl, "fused");
  // Fusion finds far more of the labelled NLOS than the LiDAR alone (0.43 -> 0.95 on 90 s).
  EXPECT_GE(fused.nl.recall_all, lidar.nl.recall_all + 0.3) << format_nlos_eval(lidar.nl, "lidar");
  // Positioning: an honest floor, not the 0.70 x. Fused CR-WLS beats WLS (measured 0.96 x
  // here, 0.72 x on 90 s) but not the LiDAR alone (0.87 x, 0.59 x): the reflector corrections of
  // the NLOS that only the camera sees have a heavy error tail, and de-weighting them instead is
  // worse still (0.76 x on 90 s).
  EXPECT_LT(fused.pos.err_2d.mean_m, wls.err_2d.mean_m);

  // The camera side as it runs without a true mask: the rendered images segmented by the shipped
  // U-net and by Otsu-blue. The U-net was trained on real photos, its own synthetic skies and
  // canyon-sim renders of this street at seeds 2-5 (never seed 1, this drive). Measured on this
  // drive: U-net fused P 0.968 / R 0.915 (the previous model, which never saw a canyon-sim
  // render, 0.966 / 0.873), Otsu 0.975 / 0.762, true masks 0.980 / 0.939, LiDAR alone
  // 0.952 / 0.386.
  const std::string model =
      (fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "models" / "skyseg_unet.onnx")
          .lexically_normal()
          .string();
  std::map<std::string, NlosEvalResult> segmented;
  for (const std::string m : {"unet", "otsu"}) {
    std::string cmd = bin;
    cmd += " solve --mode cr-wls --nlos fused --segmenter " + m;
    cmd += " --skyseg-model " + model;
    cmd += " --sky-images " + (sim / "fisheye").string();
    cmd += " --out " + (dir / (m + ".pos")).string();
    cmd += " --sat-log " + (dir / (m + ".csv")).string();
    cmd += " --obs " + (sim / "rover.obs").string();
    cmd += " --nav " + (sim / "nav.rnx").string();
    cmd += " --lidar " + (sim / "lidar.pcap").string();
    cmd += " --imu " + (sim / "imu.xbus").string() + " --quiet";
    ASSERT_EQ(run_quiet(cmd), 0) << m;
    auto nl = evaluate_nlos(labels, slurp(dir / (m + ".csv")));
    ASSERT_TRUE(nl) << nl.error().message;
    std::printf("fused with %s masks: precision %.3f recall %.3f\n", m.c_str(), nl->precision,
                nl->recall_all);
    segmented[m] = *nl;
  }
  EXPECT_GE(segmented["unet"].precision, 0.95) << format_nlos_eval(segmented["unet"], "unet");
  // The fused recall (>= 0.90), here with the segmented images instead of true masks.
  EXPECT_GE(segmented["unet"].recall_all, 0.90) << format_nlos_eval(segmented["unet"], "unet");
  EXPECT_GE(segmented["unet"].recall_all, lidar.nl.recall_all + 0.3);
  EXPECT_GT(segmented["unet"].recall_all, segmented["otsu"].recall_all);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
