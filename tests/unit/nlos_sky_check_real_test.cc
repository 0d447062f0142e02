// The real static sky-camera check (issue 18): shared/data ge_fisheye_static_tokyo's Google Earth
// zenith render resampled into its fisheye model, segmented by canyon's U-net and Otsu-blue, the
// F9P's real satellites projected into it, and the PLATEAU LOD1 model's ray cast beside it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "core/vision/cv/sky_segmenter_factory.h"
#include "tests/unit/test_data.h"
#include "tools/lib/sky_check.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr char kGe[] = "ge_fisheye_static_tokyo";
constexpr char kObj[] = "plateau_tokyo_static_53394603_lod1/53394603_bldg_6677.obj.gz";

TEST(SkyCheck, GoogleEarthUpwardCameraLooksUpWithNorthAtTheTopAndEastOnTheLeft) {
  // Looking straight up from below, a right-handed camera with north at the top of the image has
  // east on its left (the mirror of a map): the KML's heading 180, tilt 180.
  GeCameraView v;
  v.heading_deg = 180.0;
  v.tilt_deg = 180.0;
  auto r = ge_camera_to_enu(v);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR((*r - r->transpose().inverse()).norm(), 0.0, 1e-12);  // a rotation
  EXPECT_NEAR(r->determinant(), 1.0, 1e-12);
  EXPECT_NEAR(r->col(2).z(), 1.0, 1e-12);  // optical axis up
  vision::FisheyeOptions fo;
  fo.width_px = fo.height_px = 600;
  fo.cx_px = fo.cy_px = 299.5;
  fo.f_px = 300.0 / (M_PI / 2);
  fo.fov_deg = 180.0;
  auto cam = vision::FisheyeCamera::create(fo);
  ASSERT_TRUE(cam.ok());
  const Eigen::Quaterniond id = Eigen::Quaterniond::Identity();
  const vision::Pixel north = vision::project_az_el(*cam, 0.0, 45 * kDeg, id, *r);
  const vision::Pixel east = vision::project_az_el(*cam, 90 * kDeg, 45 * kDeg, id, *r);
  EXPECT_NEAR(north.u_px, 299.5, 1e-9);
  EXPECT_NEAR(north.v_px, 299.5 - fo.f_px * 45 * kDeg, 1e-9);  // equidistant: r = f theta
  EXPECT_NEAR(east.u_px, 299.5 - fo.f_px * 45 * kDeg, 1e-9);
  EXPECT_NEAR(east.v_px, 299.5, 1e-9);
  // Tilt 0 looks down with the heading at the top; heading 0: north up, east right (a map).
  v.heading_deg = 0.0;
  v.tilt_deg = 0.0;
  r = ge_camera_to_enu(v);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR((r->col(0) - Eigen::Vector3d(1, 0, 0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((r->col(1) - Eigen::Vector3d(0, -1, 0)).norm(), 0.0, 1e-12);
  v.roll_deg = 1.0;
  EXPECT_FALSE(ge_camera_to_enu(v).ok());
}

TEST(SkyCheck, FishcamXmlIsTheEquidistantLensAndErrorsNameTheProblem) {
  const std::string xml =
      "<struct><width>600</width> <hight>600</hight> <xc>300</xc> <yc>300</yc>"
      "<r>0, 300</r> <el>90, 0</el> <degree>1</degree></struct>";
  auto o = parse_fishcam_xml(xml, "fishcam.xml");
  ASSERT_TRUE(o.ok()) << o.error().message;
  EXPECT_NEAR(o->f_px, 300.0 / (M_PI / 2), 1e-9);
  EXPECT_DOUBLE_EQ(o->cx_px, 299.0);
  EXPECT_DOUBLE_EQ(o->fov_deg, 180.0);
  std::string bad = xml;
  bad.replace(bad.find("<degree>1"), 9, "<degree>2");
  EXPECT_EQ(parse_fishcam_xml(bad, "f.xml").error().message,
            "f.xml: degree 2.000000 outside [1, 1] (only the equidistant r(el) is a model here)");
  bad = xml;
  bad.replace(bad.find("<r>0,"), 5, "<r>9,");
  EXPECT_FALSE(parse_fishcam_xml(bad, "f.xml").ok());  // r(el 90) is not the centre
}

TEST(SkyCheck, RealTokyoRenderCameraLosSatellitesAreAtLeast5DbStrongerThanNlos) {
  for (const char* f :
       {"rover.obs.gz", "rover.nav", "ge_fov160-000001.jpg", "ge_fov160.kml", "fishcam.xml"})
    CANYON_REQUIRE_SHARED(std::string(kGe) + "/" + f);
  CANYON_REQUIRE_SHARED(kObj);
  const std::string dir = testing::shared_data(kGe) + "/";
  SkyCheckOptions o;
  o.obs_path = dir + "rover.obs.gz";
  o.nav_paths = {dir + "rover.nav"};
  o.image_path = dir + "ge_fov160-000001.jpg";
  o.kml_path = dir + "ge_fov160.kml";
  o.fishcam_path = dir + "fishcam.xml";
  o.scene_path = testing::shared_data(kObj);
  o.epsg = 6677;
  const std::string model =
      (fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "models" / "skyseg_unet.onnx")
          .lexically_normal()
          .string();
  // Measured (canyon skycheck, 33 satellites G/R/E/J/C, 356 epochs, L1-family C/N0): U-net LOS
  // 16 sats 43.54 / NLOS 13 sats 32.91 dB-Hz (+10.6 dB), model agreement 22/28; Otsu-blue
  // +7.3 dB, 20/28; the model alone: LOS 15 / NLOS 17 sats, +9.9 dB.
  for (const std::string seg : {"unet", "otsu"}) {
    SCOPED_TRACE(seg);
    const SkySegmenterFactory factory = [&](int w, int h) {
      return vision::make_sky_segmenter(seg, model, w, h);
    };
    auto r = run_sky_check(o, factory);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->epochs, 356);  // 04:43:55-04:49:50 at 1 Hz
    EXPECT_GE(r->camera_los.sats, 8);
    EXPECT_GE(r->camera_nlos.sats, 5);
    const double gap = r->camera_los.mean_cn0_dbhz - r->camera_nlos.mean_cn0_dbhz;
    std::printf(
        "%s: camera LOS %d sats %.2f dB-Hz, NLOS %d sats %.2f dB-Hz (%+.2f dB); model "
        "LOS %d %.2f, NLOS %d %.2f; agree %d / %d\n",
        r->segmenter.c_str(), r->camera_los.sats, r->camera_los.mean_cn0_dbhz, r->camera_nlos.sats,
        r->camera_nlos.mean_cn0_dbhz, gap, r->model_los.sats, r->model_los.mean_cn0_dbhz,
        r->model_nlos.sats, r->model_nlos.mean_cn0_dbhz, r->agree, r->agree + r->disagree);
    EXPECT_GE(gap, 5.0);  // the acceptance
    EXPECT_GE(r->camera_los.obs_mean_cn0_dbhz - r->camera_nlos.obs_mean_cn0_dbhz, 5.0);
    // The model, independent of the image, separates the same receiver's C/N0 as well, and the
    // camera agrees with it on most of the satellites both decide.
    EXPECT_GE(r->model_los.mean_cn0_dbhz - r->model_nlos.mean_cn0_dbhz, 5.0);
    EXPECT_GE(r->agree, 0.7 * (r->agree + r->disagree));
  }

  // The geometry read from the KML is what makes camera and model agree: the same image turned
  // by 90 deg (heading 270 instead of 180) agrees with the model clearly less.
  const std::string turned = (fs::temp_directory_path() / "canyon_skycheck_turned.kml").string();
  {
    std::string kml;
    FILE* in = std::fopen(o.kml_path.c_str(), "rb");
    ASSERT_NE(in, nullptr);
    char buf[4096];
    for (std::size_t n; (n = std::fread(buf, 1, sizeof(buf), in)) > 0;) kml.append(buf, n);
    std::fclose(in);
    const std::size_t h = kml.find("<heading>180");
    ASSERT_NE(h, std::string::npos);
    kml.replace(h, 12, "<heading>270");
    FILE* out = std::fopen(turned.c_str(), "wb");
    ASSERT_NE(out, nullptr);
    std::fwrite(kml.data(), 1, kml.size(), out);
    std::fclose(out);
  }
  SkyCheckOptions ot = o;
  ot.kml_path = turned;
  const SkySegmenterFactory unet = [&](int w, int h) {
    return vision::make_sky_segmenter("unet", model, w, h);
  };
  auto right = run_sky_check(o, unet);
  auto wrong = run_sky_check(ot, unet);
  ASSERT_TRUE(right.ok() && wrong.ok());
  const double share_right = right->agree / static_cast<double>(right->agree + right->disagree);
  const double share_wrong = wrong->agree / static_cast<double>(wrong->agree + wrong->disagree);
  std::printf("model agreement: KML heading %.3f, turned 90 deg %.3f\n", share_right, share_wrong);
  EXPECT_GT(share_right, share_wrong + 0.1);
  fs::remove(turned);
}

}  // namespace
}  // namespace canyon
