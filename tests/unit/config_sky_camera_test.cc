// The sky camera model reader shared by canyond and `canyon solve` (config/sky_camera.h) against
// the simulator's own reader of the same keys (tools/sim parse_fisheye_options), and its errors.
#include <gtest/gtest.h>

#include <string>

#include "config/sky_camera.h"
#include "tools/sim/scenario.h"

namespace canyon {
namespace {

void expect_same(const std::string& yaml) {
  auto mine = parse_sky_camera(yaml, "cam.yaml");
  auto sim = sim::parse_fisheye_options(yaml, "cam.yaml");
  ASSERT_TRUE(mine) << mine.error().message;
  ASSERT_TRUE(sim) << sim.error().message;
  const vision::FisheyeOptions& a = mine->camera;
  const vision::FisheyeOptions& b = sim->camera;
  EXPECT_EQ(a.model, b.model);
  for (const auto& spec : vision::fisheye_params()) {
    EXPECT_EQ(a.*spec.member, b.*spec.member) << spec.key << "\n" << yaml;
  }
  EXPECT_TRUE(mine->camera_to_body.matrix().isApprox(sim->camera_to_body.matrix(), 1e-12)) << yaml;
}

TEST(SkyCameraModel, ReadsWhatTheSimulatorReads) {
  expect_same("rate_hz: 2\n");  // every default, the simulator's mount
  expect_same(
      "model: kannala_brandt\nwidth_px: 320\nheight_px: 240\nf_px: 90\nk1: 0.01\n"
      "mount:\n  translation_m: [0.1, -0.2, 0.5]\n  rpy_deg: [1, -2, 93]\n");
  expect_same(
      "width_px: 300\ncx_px: 150.25\nmount:\n  matrix: [0, -1, 0, 0.1,  1, 0, 0, 0,"
      "  0, 0, 1, 0.3,  0, 0, 0, 1]\n");
  // A scenario's section reads the same as the file of its keys.
  auto section = parse_sky_camera("duration_s: 5\nfisheye:\n  width_px: 200\n", "scenario.yaml");
  ASSERT_TRUE(section) << section.error().message;
  EXPECT_EQ(section->camera.width_px, 200.0);
  EXPECT_EQ(section->camera.cx_px, 99.5);
}

TEST(SkyCameraModel, ErrorsNameTheKey) {
  auto unknown = parse_sky_camera("widht_px: 200\n", "cam.yaml");
  ASSERT_FALSE(unknown);
  EXPECT_NE(unknown.error().message.find("cam.yaml: fisheye.widht_px: unknown key"),
            std::string::npos)
      << unknown.error().message;
  auto range = parse_sky_camera("fov_deg: 200\n", "cam.yaml");
  ASSERT_FALSE(range);
  EXPECT_NE(range.error().message.find("fov_deg"), std::string::npos) << range.error().message;
  auto mount = parse_sky_camera("mount:\n  rpy_deg: [0, 0]\n", "cam.yaml");
  ASSERT_FALSE(mount);
  EXPECT_NE(mount.error().message.find("fisheye.mount.rpy_deg"), std::string::npos)
      << mount.error().message;
  auto model = parse_sky_camera("model: pinhole\n", "cam.yaml");
  ASSERT_FALSE(model);
  EXPECT_NE(model.error().message.find("'pinhole'"), std::string::npos) << model.error().message;
}

}  // namespace
}  // namespace canyon
