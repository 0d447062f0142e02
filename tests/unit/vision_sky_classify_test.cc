// Per-satellite sky classification on hand-made masks: the class, the margin, off-image.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "core/vision/fisheye_camera.h"
#include "core/vision/sky_classify.h"

namespace canyon::vision {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

// Heading east with the default mount (forward = image top): azimuth 90 deg at elevation el maps
// to v = cy - f (90 deg - el) on the centre column.
struct Rig {
  FisheyeCamera cam = *FisheyeCamera::create(FisheyeOptions{});
  Eigen::Matrix3d mount = Eigen::AngleAxisd(0.5 * kPi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  Eigen::Quaterniond att = Eigen::Quaterniond::Identity();
  // Rows above `edge_v` are a building (0), the rest sky (255).
  std::vector<std::uint8_t> mask;
  SkyMaskView view(double edge_v) {
    mask.assign(static_cast<std::size_t>(cam.width()) * cam.height(), 255);
    for (int v = 0; v < cam.height(); ++v) {
      for (int u = 0; u < cam.width(); ++u) {
        if (v < edge_v) mask[static_cast<std::size_t>(v) * cam.width() + u] = 0;
      }
    }
    return SkyMaskView{mask.data(), cam.width(), cam.height(),
                       static_cast<std::size_t>(cam.width())};
  }
  double v_of(double el_deg) const {
    return cam.options().cy_px - cam.options().f_px * (90.0 - el_deg) * kDeg;
  }
};

TEST(SkyClassify, ClassAndMargin) {
  Rig rig;
  // The building edge (ahead, east) at elevation 40 deg.
  const SkyMaskView view = rig.view(rig.v_of(40.0));
  SkyClassifyOptions o;
  o.margin_px = 3.0;
  const double px_per_deg = rig.cam.options().f_px * kDeg;  // 1.38 px
  auto at = [&](double el_deg) {
    return classify_direction(view, rig.cam, SatDirection{90.0 * kDeg, el_deg * kDeg}, rig.att,
                              rig.mount, o);
  };
  EXPECT_EQ(at(60.0), SkyClass::kSky);
  EXPECT_EQ(at(20.0), SkyClass::kNonSky);
  // Within 3 px (2.2 deg) of the edge on either side: unknown.
  EXPECT_EQ(at(40.0 + 1.5 / px_per_deg), SkyClass::kUnknown);
  EXPECT_EQ(at(40.0 - 1.5 / px_per_deg), SkyClass::kUnknown);
  EXPECT_EQ(at(40.0 + 4.5 / px_per_deg), SkyClass::kSky);
  EXPECT_EQ(at(40.0 - 4.5 / px_per_deg), SkyClass::kNonSky);
  // Margin 0: the satellite's own pixel decides.
  o.margin_px = 0.0;
  EXPECT_EQ(at(40.0 + 1.5 / px_per_deg), SkyClass::kSky);
  EXPECT_EQ(at(40.0 - 1.5 / px_per_deg), SkyClass::kNonSky);
  // Below a 185 deg lens's horizon: outside, unknown.
  EXPECT_EQ(at(-5.0), SkyClass::kUnknown);
  // The same satellite behind the vehicle (azimuth 270, at the image bottom) is in open sky.
  const std::vector<SatDirection> sats = {{270.0 * kDeg, 20.0 * kDeg}, {90.0 * kDeg, 20.0 * kDeg}};
  std::vector<SkyClass> out(sats.size());
  classify_satellites(view, rig.cam, sats, rig.att, rig.mount, o, out);
  EXPECT_EQ(out[0], SkyClass::kSky);
  EXPECT_EQ(out[1], SkyClass::kNonSky);
  // Turning the vehicle round swaps them.
  const Eigen::Quaterniond west(Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitZ()));
  classify_satellites(view, rig.cam, sats, west, rig.mount, o, out);
  EXPECT_EQ(out[0], SkyClass::kNonSky);
  EXPECT_EQ(out[1], SkyClass::kSky);
}

TEST(SkyClassify, OptionsAreChecked) {
  SkyClassifyOptions o;
  std::string e;
  EXPECT_TRUE(o.is_valid(&e));
  o.margin_px = -1.0;
  EXPECT_FALSE(o.is_valid(&e));
  EXPECT_EQ(e.rfind("margin_px: -1", 0), 0U) << e;
  EXPECT_EQ(to_string(SkyClass::kNonSky), "non-sky");
}

}  // namespace
}  // namespace canyon::vision
