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

// The vehicle's attitude follows the road and the ground is the truth's road: on the whole TST
// truth, the pitch against the grade of the GT chord between the fixes 2 s before and after
// (hand: atan(rise / run)), the body rate against the attitude's own finite difference, the
// vehicle's vertical velocity in its own frame, and the static ground at every fix against the
// fix's height minus the antenna height.
TEST(SensorOnly, PitchFollowsTheRoadGradeAndTheGroundTheTruthHeights) {
  CANYON_REQUIRE_SHARED(kTruth);
  const SensorOnlyOptions& in = tst_inputs();
  ASSERT_GT(in.truth.size(), 100U);
  const Eigen::Vector3d llh0 = geo::ecef_to_llh(in.truth.front().ecef_m);
  const GnssTime t0 = in.truth.front().t;
  const double span_s = in.truth.back().t - t0;
  auto traj = TruthTrajectory::build(in.truth, llh0, t0, span_s, TruthTrajectoryOptions{});
  ASSERT_TRUE(traj.ok()) << traj.error().message;
  const TruthGround ground(*traj, 1.9, 105.0);
  const Eigen::Matrix3d r_enu = geo::ecef_to_enu_rotation(llh0.x(), llh0.y());
  int checked = 0, climbing = 0;
  double max_grade_deg = 0.0;
  std::vector<double> ground_err, fix_err, pitch_err, slope_err;
  for (std::size_t i = 2; i + 2 < in.truth.size(); ++i) {
    const double t = in.truth[i].t - t0;
    const Eigen::Vector3d p = traj->position_m(t);
    // The ground under the antenna: the road profile there minus 1.9 m (the track is sampled
    // every 2 m; a pass nearer another pass of the same street takes that pass's ground).
    Eigen::Vector2d g;
    const double h = ground.height_m(p.x(), p.y(), &g);
    ground_err.push_back(std::fabs(h - (traj->road_profile_m(t) - 1.9)));
    fix_err.push_back(std::fabs(h - (p.z() - 1.9)));
    const Eigen::Vector3d d = r_enu * (in.truth[i + 2].ecef_m - in.truth[i - 2].ecef_m);
    const double run = d.head<2>().norm();
    if (run < 15.0 || in.truth[i + 2].t - in.truth[i - 2].t > 4.5) continue;  // standing, gaps
    const double grade_deg = std::atan2(d.z(), run) / kDeg;
    const Eigen::Vector3d fwd = traj->at(t).body_to_enu.toRotationMatrix().col(0);
    const double pitch_deg = std::atan2(fwd.z(), fwd.head<2>().norm()) / kDeg;
    pitch_err.push_back(std::fabs(pitch_deg - grade_deg));
    max_grade_deg = std::max(max_grade_deg, std::fabs(grade_deg));
    climbing += std::fabs(grade_deg) > 1.0 ? 1 : 0;
    // The ground's slope along the track against the vehicle's pitch.
    const Eigen::Vector2d along = d.head<2>() / run;
    slope_err.push_back(std::fabs(std::atan(g.dot(along)) / kDeg - pitch_deg));
    ++checked;
  }
  // The body rate: R(t)^T R(t + dt) = exp(omega dt), every 0.5 s of the drive.
  double max_rate_err = 0.0, vz_sum2 = 0.0;
  int moving = 0;
  for (double t = 1.0; t + 1.0 < span_s; t += 0.5) {
    const VehicleState a = traj->at(t - 5e-4), b = traj->at(t + 5e-4), c = traj->at(t);
    const Eigen::AngleAxisd step(a.body_to_enu.inverse() * b.body_to_enu);
    const Eigen::Vector3d omega = step.axis() * step.angle() / 1e-3;
    max_rate_err = std::max(max_rate_err, (omega - c.omega_body_rad_s).norm());
    if (c.vel_m_s.head<2>().norm() > 2.0) {
      const double vz = (c.body_to_enu.inverse() * c.vel_m_s).z();
      vz_sum2 += vz * vz;
      ++moving;
    }
  }
  const double vz_rms = std::sqrt(vz_sum2 / std::max(1, moving));
  // A ray down and ahead of the LiDAR meets the ground on the ground.
  int rays = 0;
  double max_off = 0.0;
  for (double t = 1.0; t + 1.0 < span_s; t += 5.0) {
    const VehicleState st = traj->at(t);
    const Eigen::Matrix3d rb = st.body_to_enu.toRotationMatrix();
    const Eigen::Vector3d o = st.pos_m + rb * Eigen::Vector3d(0, 0, -0.28);
    for (double el_deg : {-30.0, -10.0, -3.0}) {
      const Eigen::Vector3d dir =
          rb * Eigen::Vector3d(std::cos(el_deg * kDeg), 0.0, std::sin(el_deg * kDeg));
      double range = 0.0;
      Eigen::Vector3d n;
      if (!ground.intersect(o, dir, 100.0, &range, &n)) continue;
      const Eigen::Vector3d q = o + range * dir;
      max_off = std::max(max_off, std::fabs(q.z() - ground.height_m(q.x(), q.y(), nullptr)));
      ++rays;
    }
  }
  auto quantile = [](std::vector<double> v, double q) {
    const auto k = static_cast<std::ptrdiff_t>(q * static_cast<double>(v.size() - 1));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return v[static_cast<std::size_t>(k)];
  };
  auto median = [&](const std::vector<double>& v) { return quantile(v, 0.5); };
  const double ground_median = median(ground_err), fix_median = median(fix_err);
  const double pitch_median = median(pitch_err), pitch_p90 = quantile(pitch_err, 0.9);
  const double slope_median = median(slope_err);
  const double ground_max = *std::max_element(ground_err.begin(), ground_err.end());
  const double fix_max = *std::max_element(fix_err.begin(), fix_err.end());
  std::printf(
      "pitch vs GT grade at %d moving fixes (%d climbing > 1 deg, steepest %.2f deg): |error| "
      "median %.2f, p90 %.2f deg; ground slope along the track vs pitch median %.2f deg; body rate "
      "vs finite difference max %.2e rad/s; body-frame vertical velocity "
      "RMS %.3f m/s; ground vs road profile - 1.9 m median %.3f max %.3f m, vs fix height - 1.9 m "
      "median %.3f max %.3f m; %d rays, max off the ground %.1e m\n",
      checked, climbing, max_grade_deg, pitch_median, pitch_p90, slope_median, max_rate_err, vz_rms,
      ground_median, ground_max, fix_median, fix_max, rays, max_off);
  EXPECT_GT(checked, 200);  // of the 485 fixes, those moving 15 m in 4 s
  EXPECT_GT(climbing, 20);  // the drive does climb: the check is not one of level roads
  // The chord spans 4 s (20-40 m) against the fit's 5 m sigma, and the GT's heights jump in
  // places (3 m within 40 m at TOW 47023): most fixes agree, not all.
  EXPECT_LT(pitch_median, 0.5);
  EXPECT_LT(pitch_p90, 1.5);
  EXPECT_LT(slope_median, 0.2);
  EXPECT_LT(max_rate_err, 1e-3);
  EXPECT_LT(vz_rms, 0.1);
  // The ground is the road profile except where two passes blend; the fixes' own heights move
  // about the profile by the GT's noise (12 cm of drift while standing at the start).
  EXPECT_LT(ground_median, 0.05);
  EXPECT_LT(fix_median, 0.15);
  EXPECT_GT(rays, 200);
  EXPECT_LT(max_off, 1e-3);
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
