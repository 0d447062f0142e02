// Sensor-only simulation on the real UrbanNav 2019 TST drive through the PolyU TST model: the sky
// mask against SOURCES.md, the pcap through drivers/velodyne, the Xbus stream through
// drivers/xsens.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/pcap_source.h"
#include "drivers/velodyne/velodyne_calibration.h"
#include "drivers/velodyne/velodyne_parser.h"
#include "drivers/xsens/xsens_parser.h"
#include "tests/unit/test_data.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/truth.h"
#include "tools/sim/sensor_only.h"

namespace canyon::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr char kKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
constexpr char kTruth[] = "urbannav_hk_20190428_tst/groundTruth_TST.csv";
constexpr char kObs[] = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";

std::string temp_dir(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("canyon_sensor_only_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

// The TST inputs, read once.
const SensorOnlyOptions& tst_inputs() {
  static const SensorOnlyOptions o = [] {
    SensorOnlyOptions x;
    x.scene_path = testing::shared_data(kKml);
    auto epochs = read_obs_epoch_times(testing::shared_data(kObs));
    EXPECT_TRUE(epochs.ok()) << epochs.error().message;
    if (epochs.ok()) x.epochs = *epochs;
    auto truth = read_truth_file(testing::shared_data(kTruth), TruthOptions{});
    EXPECT_TRUE(truth.ok()) << truth.error().message;
    if (truth.ok()) {
      for (const TruthEpoch& e : truth->epochs) x.truth.push_back(TruthFix{e.t, e.ecef_m});
    }
    return x;
  }();
  return o;
}

struct Mask {
  int week = 0;
  double tow = 0.0;
  std::array<double, 360> el{};
};

std::vector<Mask> read_skymask(const std::string& path) {
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);  // header
  EXPECT_EQ(line.substr(0, 13), "week,tow,az0,");
  std::vector<Mask> out;
  while (std::getline(f, line)) {
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream s(line);
    Mask m;
    s >> m.week >> m.tow;
    for (double& e : m.el) s >> e;
    EXPECT_FALSE(s.fail()) << line.substr(0, 40);
    out.push_back(m);
  }
  return out;
}

TEST(SensorOnly, MaskOfOneWallByHand) {
  // A 20 m wide, 20 m high block whose south face is 10 m north of an antenna 2 m up.
  Building b;
  b.footprint_m = {{-10, 10}, {10, 10}, {10, 30}, {-10, 30}};
  b.height_m = 20.0;
  std::array<double, 360> mask{}, nearest{};
  model_elevation_mask({b}, Eigen::Vector3d(0, 0, 2), mask, nearest);
  // Azimuth 0.5 deg: the face is 10 / cos(0.5 deg) away; rise 18 m.
  EXPECT_NEAR(mask[0], std::atan2(18.0, 10.0 / std::cos(0.5 * kDeg)) / kDeg, 1e-9);
  EXPECT_NEAR(nearest[0], 10.0 / std::cos(0.5 * kDeg), 1e-9);
  // Azimuth 44.5 deg: the south face still (its east end is at 45 deg).
  EXPECT_NEAR(mask[44], std::atan2(18.0, 10.0 / std::cos(44.5 * kDeg)) / kDeg, 1e-9);
  // Azimuth 30.5 deg: still the south face first (the east face, 18.4-45 deg, lies behind it).
  EXPECT_NEAR(mask[30], std::atan2(18.0, 10.0 / std::cos(30.5 * kDeg)) / kDeg, 1e-9);
  // Azimuth 45.5 deg passes south-east of the corner (10, 10): open.
  EXPECT_DOUBLE_EQ(mask[45], 0.0);
  EXPECT_TRUE(std::isinf(nearest[45]));
  EXPECT_DOUBLE_EQ(mask[90], 0.0);
  EXPECT_TRUE(std::isinf(nearest[180]));
  // An antenna above the roof sees open sky.
  model_elevation_mask({b}, Eigen::Vector3d(0, 0, 25), mask, nearest);
  EXPECT_DOUBLE_EQ(*std::max_element(mask.begin(), mask.end()), 0.0);
  EXPECT_NEAR(nearest[0], 10.0 / std::cos(0.5 * kDeg), 1e-9);
}

TEST(SensorOnly, TowRanges) {
  auto r = parse_tow_ranges("46701-46848,47041-47185");
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->size(), 2U);
  EXPECT_DOUBLE_EQ((*r)[1].first_s, 47041.0);
  EXPECT_DOUBLE_EQ((*r)[1].last_s, 47185.0);
  EXPECT_FALSE(parse_tow_ranges("46848-46701").ok());
  EXPECT_FALSE(parse_tow_ranges("46701-").ok());
  EXPECT_TRUE(parse_tow_ranges("46750").ok());
}

// SOURCES.md (hk_tst_whampoa_3d_building_kml): on GT epochs TOW 46701-46848 and 47041-47185 the
// model mask is "35 deg on average (per-epoch range 10-47 deg; on average 73 % of azimuths above
// 15 deg)"; the western/northern leg in between averages 4.8 deg.
TEST(SensorOnly, SkymaskReproducesSourcesStatement) {
  CANYON_REQUIRE_SHARED(kKml);
  CANYON_REQUIRE_SHARED(kTruth);
  CANYON_REQUIRE_SHARED(kObs);
  SensorOnlyOptions o = tst_inputs();
  o.write_lidar = o.write_imu = false;
  o.tow_ranges = *parse_tow_ranges("46701-46848,47041-47185");
  const std::string dir = temp_dir("mask");
  auto rep = run_sensor_only(o, dir);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  const std::vector<Mask> rows = read_skymask(dir + "/skymask.csv");
  ASSERT_EQ(rows.size(), static_cast<std::size_t>(rep->epochs));
  EXPECT_NEAR(rows.size(), 293.0, 2.0);
  double sum = 0.0, lo = 1e9, hi = -1e9, above15 = 0.0;
  for (const Mask& m : rows) {
    double s = 0.0;
    for (double e : m.el) {
      s += e;
      above15 += e > 15.0 ? 1.0 : 0.0;
    }
    s /= 360.0;
    sum += s;
    lo = std::min(lo, s);
    hi = std::max(hi, s);
  }
  const double mean = sum / static_cast<double>(rows.size());
  const double frac15 = above15 / (360.0 * static_cast<double>(rows.size()));
  std::printf(
      "TST covered epochs: %zu, mean mask %.2f deg, per-epoch %.1f-%.1f, %.1f %% > 15 deg\n",
      rows.size(), mean, lo, hi, 100.0 * frac15);
  EXPECT_NEAR(mean, 35.0, 5.5);
  EXPECT_NEAR(lo, 10.0, 2.0);
  EXPECT_NEAR(frac15, 0.73, 0.03);
  EXPECT_NEAR(rep->mean_mask_deg, mean, 0.01);

  // The uncovered leg: "a mean mask < 10 deg (average 4.8 deg)".
  o.tow_ranges = *parse_tow_ranges("46849-47040");
  const std::string dir2 = temp_dir("mask_west");
  auto west = run_sensor_only(o, dir2);
  ASSERT_TRUE(west.ok()) << west.error().message;
  std::printf("TST uncovered leg: %d epochs, mean mask %.2f deg\n", west->epochs,
              west->mean_mask_deg);
  EXPECT_LT(west->mean_mask_deg, 10.0);
  EXPECT_NEAR(west->mean_mask_deg, 4.8, 2.0);
  std::filesystem::remove_all(dir);
  std::filesystem::remove_all(dir2);
}

struct Scans final : VelodyneSink {
  std::vector<VelodyneScan> scans;
  void on_scan(const VelodyneScan& s) override { scans.push_back(s); }
  void on_position(const VelodynePosition&) override {}
};

struct Imu final : xsens::XsensSink {
  std::vector<xsens::MtData2> msgs;
  void on_mtdata2(const xsens::MtData2& m) override { msgs.push_back(m); }
};

TEST(SensorOnly, ShortRunDecodesThroughTheDrivers) {
  CANYON_REQUIRE_SHARED(kKml);
  CANYON_REQUIRE_SHARED(kTruth);
  CANYON_REQUIRE_SHARED(kObs);
  SensorOnlyOptions o = tst_inputs();
  o.tow_ranges = *parse_tow_ranges("46751-46760");
  o.lead_in_s = 1.0;
  const std::string dir = temp_dir("short");
  auto rep = run_sensor_only(o, dir);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  ASSERT_EQ(rep->epochs, 10);
  EXPECT_EQ(rep->epochs_without_scan, 0);
  EXPECT_EQ(rep->segments, 1);
  std::vector<GnssTime> epochs;
  for (GnssTime t : o.epochs) {
    if (t.tow_s() >= 46750.5 && t.tow_s() < 46760.5) epochs.push_back(t);
  }
  ASSERT_EQ(epochs.size(), 10U);

  // LiDAR: every revolution through the Velodyne driver.
  PcapSource src(PcapSourceOptions{dir + "/lidar.pcap"});
  ASSERT_TRUE(src.open().ok()) << src.last_error();
  Scans sink;
  VelodyneParser parser(velodyne_factory_calibration(VelodyneModel::kHdl32e), &sink);
  parser.set_rx_clock_is_unix_utc(true);
  std::vector<std::byte> buf(2048);
  RxChunk c;
  std::int64_t packets = 0;
  while (src.read(buf, 0, &c) == ReadStatus::kData) {
    parser.feed(std::span<const std::byte>(buf.data(), c.size), c.rx_mono_ns);
    ++packets;
  }
  parser.flush();
  EXPECT_EQ(packets, rep->lidar_packets);
  EXPECT_EQ(parser.stats().bad_checksum, 0U);
  std::vector<const VelodyneScan*> complete;
  for (const VelodyneScan& s : sink.scans) {
    if (s.complete) complete.push_back(&s);
  }
  // By hand: the segment starts on the revolution boundary S at or before the first epoch minus
  // the 1 s lead-in (so first epoch - S is in [1, 1.1) s) and ends at the last epoch E, 9 s
  // later; the boundaries in (S, E] are floor((E - S) / 0.1 s) = 100 at 600 rpm. The first turn
  // (begun mid-stream) is incomplete, every later boundary closes one complete revolution.
  const double span_s = epochs.back() - epochs.front() + 1.0;
  const int expected = static_cast<int>(std::floor(span_s / 0.1 + 1e-9)) - 1;
  std::printf("short run: %lld packets, %zu scans (%zu complete, %d expected)\n",
              static_cast<long long>(packets), sink.scans.size(), complete.size(), expected);
  EXPECT_EQ(static_cast<int>(complete.size()), expected) << "revolutions in " << span_s << " s";
  // Every epoch has a complete revolution that ended at most a few ms before it.
  for (GnssTime e : epochs) {
    double best_lag = 1e9;
    for (const VelodyneScan* s : complete) {
      ASSERT_TRUE(s->cloud.has_gnss_time);
      std::int32_t dt_max = 0;
      for (const LidarPoint& p : s->cloud.points) dt_max = std::max(dt_max, p.dt_ns);
      const double lag = (e.ns - (s->cloud.t_start.ns + dt_max)) * 1e-9;
      if (lag >= 0.0) best_lag = std::min(best_lag, lag);
    }
    EXPECT_LT(best_lag, 0.010) << "epoch TOW " << e.tow_s();
    EXPECT_GT(best_lag, 0.0);
  }
  // GNSS time of every scan inside [first epoch - lead-in - 1 turn, last epoch].
  for (const VelodyneScan* s : complete) {
    EXPECT_GT(s->cloud.t_start - epochs.front(), -1.2);
    EXPECT_LT(s->cloud.t_start - epochs.back(), 0.0);
    EXPECT_GT(s->cloud.points.size(), 20000U);  // buildings and road all round
  }
  // The road under the car: returns below the LiDAR at antenna height - 0.28 m mount offset.
  std::vector<double> z_road;
  for (const LidarPoint& p : complete.front()->cloud.points) {
    if (p.z_m < -1.0 && std::hypot(p.x_m, p.y_m) < 8.0) z_road.push_back(p.z_m);
  }
  ASSERT_GT(z_road.size(), 500U);
  std::nth_element(z_road.begin(), z_road.begin() + z_road.size() / 2, z_road.end());
  EXPECT_NEAR(z_road[z_road.size() / 2], -(1.9 - 0.28), 0.05);

  // IMU: the Xbus stream through the Xsens driver, UtcTime covering the run, heading along the
  // direction of motion of the truth (hand: chord between GT fixes 1 s apart).
  auto bytes = read_file(dir + "/imu.xbus");
  ASSERT_TRUE(bytes.ok());
  Imu imu;
  xsens::XsensParser xp(&imu);
  xp.feed(
      std::span<const std::byte>(reinterpret_cast<const std::byte*>(bytes->data()), bytes->size()));
  EXPECT_EQ(static_cast<std::int64_t>(imu.msgs.size()), rep->imu_messages);
  EXPECT_EQ(xp.stats().bad_checksum, 0U);
  ASSERT_FALSE(imu.msgs.empty());
  const SensorOnlyOptions& in = tst_inputs();
  int checked = 0;
  double max_heading_err = 0.0;
  for (const xsens::MtData2& m : imu.msgs) {
    const std::optional<GnssTime> stamp = xsens::utc_time_gpst(m);
    ASSERT_TRUE(stamp.has_value());
    const GnssTime t = *stamp;
    ASSERT_GE(t, rep->t0);
    ASSERT_LE(t, epochs.back().plus_s(0.01));
    const Eigen::Quaterniond q(m.quaternion.q0, m.quaternion.q1, m.quaternion.q2, m.quaternion.q3);
    EXPECT_NEAR(q.norm(), 1.0, 1e-6);
    // Next to a GT fix inside the run: heading vs the GT chord through that fix.
    // (The 100 Hz samples sit on the LiDAR's revolution phase, a few ms off whole seconds.)
    auto fix = std::find_if(in.truth.begin(), in.truth.end(),
                            [&](const TruthFix& f) { return std::fabs(f.t - t) < 0.005; });
    if (fix == in.truth.begin() || fix == in.truth.end() || fix + 1 == in.truth.end()) continue;
    const Eigen::Vector3d llh = geo::ecef_to_llh(fix->ecef_m);
    const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh.x(), llh.y());
    const Eigen::Vector3d d = r * ((fix + 1)->ecef_m - (fix - 1)->ecef_m);
    if (d.head<2>().norm() < 2.0) continue;  // standing
    const double chord_yaw = std::atan2(d.y(), d.x());
    const Eigen::Vector3d fwd = q.toRotationMatrix().col(0);  // body = IMU, x forward
    const double yaw = std::atan2(fwd.y(), fwd.x());
    const double err_deg = std::remainder(yaw - chord_yaw, 2 * std::numbers::pi) / kDeg;
    max_heading_err = std::max(max_heading_err, std::fabs(err_deg));
    EXPECT_NEAR(err_deg, 0.0, 3.0) << "TOW " << t.tow_s();
    ++checked;
  }
  std::printf("imu: %zu messages, heading vs GT chord at %d fixes, max |error| %.2f deg\n",
              imu.msgs.size(), checked, max_heading_err);
  EXPECT_GE(checked, 5);
  // The seed-A default mount is the one simulated.
  EXPECT_TRUE(SensorOnlyOptions::urbannav_mount().lidar_to_body.isApprox(
      default_seeda_config().body_T_lidar, 1e-6));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace canyon::sim
