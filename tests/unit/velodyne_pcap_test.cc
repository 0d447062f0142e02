// Acceptance: the recorded HDL-32E and VLP-16 pcaps decode into plausible revolutions.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iostream>
#include <map>
#include <numbers>
#include <random>
#include <vector>

#include "core/time/gnss_time.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/pcap_source.h"
#include "drivers/velodyne/velodyne_calibration.h"
#include "drivers/velodyne/velodyne_parser.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

constexpr const char* kHdl32 = "velodyne_pcap/sample_velodyne_hdl32.pcap";
constexpr const char* kVlp16 = "velodyne_pcap/sample_velodyne_vlp16_gps.pcap";

struct Datagram {
  std::vector<std::byte> bytes;
  std::int64_t rx_ns = 0;
  std::uint16_t port = 0;
};

std::vector<Datagram> load(const std::string& rel) {
  PcapSource src(PcapSourceOptions{testing::shared_data(rel)});
  EXPECT_TRUE(src.open().ok()) << src.last_error();
  std::vector<Datagram> out;
  std::vector<std::byte> buf(2048);
  RxChunk c;
  while (src.read(buf, 0, &c) == ReadStatus::kData) {
    out.push_back(
        {{buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(c.size)}, c.rx_mono_ns, c.port});
  }
  return out;
}

struct Collect final : VelodyneSink {
  std::vector<VelodyneScan> scans;
  std::vector<VelodynePosition> positions;
  void on_scan(const VelodyneScan& s) override { scans.push_back(s); }
  void on_position(const VelodynePosition& p) override { positions.push_back(p); }
};

// Rotation rate from the raw bytes, independent of the parser: least-squares slope of the
// unwrapped first-block azimuth (bytes 2-3, 0.01 deg) over the packet stamp (bytes 1200-1203, us).
double rotation_deg_per_s(const std::vector<Datagram>& d) {
  std::vector<double> t, a;
  double unwrap = 0.0, prev = -1.0;
  std::uint32_t t0 = 0;
  for (const Datagram& g : d) {
    if (g.bytes.size() != 1206) continue;
    const auto* p = reinterpret_cast<const std::uint8_t*>(g.bytes.data());
    const double az = (p[2] | (p[3] << 8)) * 0.01;
    std::uint32_t ts;
    std::memcpy(&ts, p + 1200, 4);
    if (t.empty()) t0 = ts;
    if (prev >= 0 && az < prev - 180.0) unwrap += 360.0;
    prev = az;
    t.push_back((static_cast<double>(ts) - t0) * 1e-6);
    a.push_back(az + unwrap);
  }
  const double n = static_cast<double>(t.size());
  double st = 0, sa = 0, stt = 0, sta = 0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    st += t[i];
    sa += a[i];
    stt += t[i] * t[i];
    sta += t[i] * a[i];
  }
  return (n * sta - st * sa) / (n * stt - st * st);
}

// RANSAC plane through points of the lowest rings; returns the origin's distance to the plane
// whose normal is within 15 deg of the sensor's z axis and has the most inliers (2 cm band).
struct Plane {
  double height_m = 0.0;
  double tilt_deg = 0.0;
  std::size_t inliers = 0;
  std::size_t candidates = 0;
};
Plane ground_plane(const PointCloud& cloud, int max_ring, double min_xy_m) {
  std::vector<const LidarPoint*> pts;
  for (const LidarPoint& p : cloud.points) {
    if (p.ring <= max_ring && p.z_m < 0 && std::hypot(p.x_m, p.y_m) > min_xy_m) pts.push_back(&p);
  }
  Plane best;
  best.candidates = pts.size();
  if (pts.size() < 3) return best;
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::size_t> pick(0, pts.size() - 1);
  for (int it = 0; it < 500; ++it) {
    const LidarPoint* a = pts[pick(rng)];
    const LidarPoint* b = pts[pick(rng)];
    const LidarPoint* c = pts[pick(rng)];
    const double ux = b->x_m - a->x_m, uy = b->y_m - a->y_m, uz = b->z_m - a->z_m;
    const double vx = c->x_m - a->x_m, vy = c->y_m - a->y_m, vz = c->z_m - a->z_m;
    double nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    const double norm = std::sqrt(nx * nx + ny * ny + nz * nz);
    if (norm < 1e-6) continue;
    nx /= norm;
    ny /= norm;
    nz /= norm;
    if (nz < 0) {
      nx = -nx;
      ny = -ny;
      nz = -nz;
    }
    const double tilt = std::acos(nz) * 180.0 / std::numbers::pi;
    if (tilt > 10.0) continue;
    const double d = -(nx * a->x_m + ny * a->y_m + nz * a->z_m);
    std::size_t in = 0;
    for (const LidarPoint* p : pts) {
      if (std::fabs(nx * p->x_m + ny * p->y_m + nz * p->z_m + d) < 0.02) ++in;
    }
    if (in > best.inliers) {
      best.inliers = in;
      best.height_m = std::fabs(d);
      best.tilt_deg = tilt;
    }
  }
  return best;
}

// Lasers that never report a distance anywhere in the file, from the raw bytes (HDL-32E laser 11,
// -2.67 deg, is dark in the MRPT recording).
int silent_lasers(const std::vector<Datagram>& d, int lasers) {
  std::vector<int> hits(static_cast<std::size_t>(lasers), 0);
  for (const Datagram& g : d) {
    if (g.bytes.size() != 1206) continue;
    const auto* p = reinterpret_cast<const std::uint8_t*>(g.bytes.data());
    for (int b = 0; b < 12; ++b) {
      for (int c = 0; c < 32; ++c) {
        const std::uint8_t* q = p + b * 100 + 4 + c * 3;
        if ((q[0] | q[1]) != 0) ++hits[static_cast<std::size_t>(c % lasers)];
      }
    }
  }
  return static_cast<int>(std::count(hits.begin(), hits.end(), 0));
}

struct Expect {
  const char* file;
  VelodyneModel model;
  const char* xml;
  double cycle_us;         // manual: one firing sequence incl. recharge
  double ground_min_xy_m;  // nearer returns hit the vehicle carrying the sensor
  int ground_max_ring;
  double mount_height_m;  // what is plausible for the recording (see the file's notes)
  double mount_tol_m;
  std::vector<double> vert_deg_sorted;
};

class VelodynePcap : public ::testing::TestWithParam<int> {};

Expect expect_for(int i) {
  if (i == 0) {
    // HDL-32E User's Manual elevation table, sorted low to high.
    return {kHdl32,
            VelodyneModel::kHdl32e,
            "velodyne_pcap/velodyne_default_calib_HDL-32.xml",
            46.08,
            2.5,
            3,
            2.0,
            0.3,
            {-30.67, -29.33, -28.00, -26.67, -25.33, -24.00, -22.67, -21.33, -20.00, -18.67, -17.33,
             -16.00, -14.67, -13.33, -12.00, -10.67, -9.33,  -8.00,  -6.67,  -5.33,  -4.00,  -2.67,
             -1.33,  0.00,   1.33,   2.67,   4.00,   5.33,   6.67,   8.00,   9.33,   10.67}};
  }
  // VLP-16 User Manual: -15 to +15 deg in 2 deg steps.
  return {kVlp16,
          VelodyneModel::kVlp16,
          "velodyne_pcap/velodyne_default_calib_VLP-16.xml",
          55.296,
          0.0,
          1,
          0.35,
          0.15,
          {-15, -13, -11, -9, -7, -5, -3, -1, 1, 3, 5, 7, 9, 11, 13, 15}};
}

TEST_P(VelodynePcap, RevolutionsMatchTheSensorSpec) {
  const Expect e = expect_for(GetParam());
  CANYON_REQUIRE_SHARED(e.file);
  const auto data = load(e.file);
  ASSERT_FALSE(data.empty());
  const auto xml = read_file(testing::shared_data(e.xml));
  ASSERT_TRUE(xml.ok());
  const auto calib = parse_velodyne_db_xml(*xml, e.model);
  ASSERT_TRUE(calib.ok()) << calib.error().message;
  Collect sink;
  VelodyneParser parser(*calib, &sink);
  for (const Datagram& d : data) parser.feed(d.bytes, d.rx_ns);
  parser.flush();
  const double rate = rotation_deg_per_s(data);
  const int lasers = velodyne_laser_count(e.model);
  const double theory = 360.0 / (rate * e.cycle_us * 1e-6) * lasers;
  std::cout << velodyne_model_name(e.model) << ": " << rate / 6.0 << " rpm, theoretical " << theory
            << " measurements per revolution, " << sink.scans.size() << " scans\n";
  EXPECT_EQ(parser.stream_stats().packets_lost, 0U);
  EXPECT_EQ(parser.stats().bad_checksum, 0U);
  int complete = 0;
  for (const VelodyneScan& s : sink.scans) {
    std::cout << "  scan: complete " << s.complete << " firings " << s.firings << " measurements "
              << s.measurements << " points " << s.cloud.points.size() << " az "
              << s.start_azimuth_deg << ".." << s.end_azimuth_deg << " dur " << s.duration_s
              << "\n";
    EXPECT_EQ(s.cloud.rings, lasers);
    if (!s.complete) continue;
    ++complete;
    EXPECT_NEAR(s.measurements, theory, 0.01 * theory);
    // Every ring's points lie at the manual's elevation for that ring.
    std::vector<double> lo(lasers, 99), hi(lasers, -99);
    std::vector<double> rmin(lasers, 1e9), rmax(lasers, 0);
    for (const LidarPoint& p : s.cloud.points) {
      ASSERT_LT(p.ring, lasers);
      const double r = std::sqrt(p.x_m * p.x_m + p.y_m * p.y_m + p.z_m * p.z_m);
      const double el = std::asin(p.z_m / r) * 180.0 / std::numbers::pi;
      lo[p.ring] = std::min(lo[p.ring], el);
      hi[p.ring] = std::max(hi[p.ring], el);
      rmin[p.ring] = std::min(rmin[p.ring], r);
      rmax[p.ring] = std::max(rmax[p.ring], r);
      EXPECT_GE(p.dt_ns, 0);
      EXPECT_LE(p.dt_ns, static_cast<std::int32_t>((s.duration_s + e.cycle_us * 1e-6) * 1e9));
    }
    double gmin = 1e9, gmax = 0;
    int empty_rings = 0;
    for (int r = 0; r < lasers; ++r) {
      if (lo[r] > 90) {
        ++empty_rings;  // checked against the raw bytes below
        continue;
      }
      EXPECT_NEAR(lo[r], e.vert_deg_sorted[r], 0.02) << "ring " << r;
      EXPECT_NEAR(hi[r], e.vert_deg_sorted[r], 0.02) << "ring " << r;
      gmin = std::min(gmin, rmin[r]);
      gmax = std::max(gmax, rmax[r]);
    }
    EXPECT_EQ(empty_rings, silent_lasers(data, lasers));
    std::cout << "  range " << gmin << " .. " << gmax << " m\n";
    // HDL-32E and VLP-16 data sheets: range up to 100 m; the 16-bit field could say 131 m.
    EXPECT_GT(gmin, 0.0);
    EXPECT_LE(gmax, 100.0);
    const Plane g = ground_plane(s.cloud, e.ground_max_ring, e.ground_min_xy_m);
    std::cout << "  ground: height " << g.height_m << " m, tilt " << g.tilt_deg << " deg, "
              << g.inliers << "/" << g.candidates << " inliers\n";
    EXPECT_GT(g.inliers, g.candidates / 4);
    EXPECT_NEAR(g.height_m, e.mount_height_m, e.mount_tol_m);
  }
  EXPECT_GE(complete, 1);
}

INSTANTIATE_TEST_SUITE_P(Both, VelodynePcap, ::testing::Values(0, 1));

TEST(VelodynePcapTime, ReplayStampsResolveAgainstThePcapClock) {
  CANYON_REQUIRE_SHARED(kHdl32);
  const auto data = load(kHdl32);
  ASSERT_EQ(data.size(), 500U);
  Collect sink;
  // This capture has no position packets and its sensor clock is 12.9 s off the capture time:
  // by default scans are then stamped by the capture time (velodyne_unsynced_time_test); here
  // the sensor's own count, resolved in the capture's hour, is checked.
  VelodyneOptions o;
  o.unsynced_time = VelodyneOptions::UnsyncedTime::kSensor;
  VelodyneParser parser(velodyne_factory_calibration(VelodyneModel::kHdl32e), &sink, o);
  parser.set_rx_clock_is_unix_utc(true);
  for (const Datagram& d : data) parser.feed(d.bytes, d.rx_ns);
  ASSERT_FALSE(sink.scans.empty());
  // First packet: pcap time 1319768048.284089 = 2011-10-28 02:14:08 UTC; stamp bytes 5b ce ca 31
  // = 835374683 us past the hour = 13:55.374683. The scan starts at that packet's first firing.
  const VelodyneScan& s = sink.scans.front();
  EXPECT_EQ(s.first_timestamp_us, 835374683U);
  ASSERT_TRUE(s.cloud.has_gnss_time);
  EXPECT_EQ(to_iso_string(s.cloud.t_start, TimeSystem::kUtc, 6), "2011-10-28T02:13:55.374683");
}

TEST(VelodynePcapTime, XmlAndFactoryCalibrationAgree) {
  CANYON_REQUIRE_SHARED(kVlp16);
  const auto data = load(kVlp16);
  const auto xml =
      read_file(testing::shared_data("velodyne_pcap/velodyne_default_calib_VLP-16.xml"));
  ASSERT_TRUE(xml.ok());
  const auto calib = parse_velodyne_db_xml(*xml, VelodyneModel::kVlp16);
  ASSERT_TRUE(calib.ok());
  Collect a, b;
  VelodyneParser pa(*calib, &a);
  VelodyneParser pb(VelodyneCalibration{}, &b);  // factory table picked from product ID 0x22
  for (const Datagram& d : data) {
    pa.feed(d.bytes, d.rx_ns);
    pb.feed(d.bytes, d.rx_ns);
  }
  ASSERT_EQ(a.scans.size(), b.scans.size());
  for (std::size_t i = 0; i < a.scans.size(); ++i) {
    ASSERT_EQ(a.scans[i].cloud.points.size(), b.scans[i].cloud.points.size());
    for (std::size_t k = 0; k < a.scans[i].cloud.points.size(); ++k) {
      EXPECT_EQ(a.scans[i].cloud.points[k].x_m, b.scans[i].cloud.points[k].x_m);
      EXPECT_EQ(a.scans[i].cloud.points[k].z_m, b.scans[i].cloud.points[k].z_m);
    }
  }
}

TEST(VelodynePcapPosition, Vlp16PositionPacketsCarryValidGprmc) {
  CANYON_REQUIRE_SHARED(kVlp16);
  const auto data = load(kVlp16);
  Collect sink;
  VelodyneParser parser(VelodyneCalibration{}, &sink);
  for (const Datagram& d : data) parser.feed(d.bytes, d.rx_ns);
  // 57 of the file's 350 UDP packets are 512-byte position packets on port 8308.
  ASSERT_EQ(sink.positions.size(), 57U);
  EXPECT_EQ(parser.stream_stats().bad_nmea, 0U);
  for (const VelodynePosition& p : sink.positions) {
    EXPECT_EQ(p.nmea().substr(0, 7), "$GPRMC,");
    EXPECT_TRUE(p.nmea_checksum_ok);
    EXPECT_TRUE(p.rmc_valid);
    EXPECT_EQ(p.pps_status, 2);  // locked
  }
  // First sentence: $GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,...*2E
  const VelodynePosition& p = sink.positions.front();
  EXPECT_EQ(p.nmea(),
            "$GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,0.0,E,A*2E");
  EXPECT_EQ(to_iso_string(p.rmc_time, TimeSystem::kUtc, 3), "2016-01-21T08:18:02.000");
  EXPECT_NEAR(p.lat_deg, 36.0 + 49.7478558 / 60.0, 1e-9);
  EXPECT_NEAR(p.lon_deg, -(2.0 + 24.4542928 / 60.0), 1e-9);
  // Bytes 198-201 of that packet: 71 3a 83 40 = 1082342001 us = 18:02.342001 past 08:00 UTC.
  EXPECT_EQ(p.timestamp_us, 1082342001U);
  ASSERT_TRUE(p.has_time);  // resolved against its own RMC
  EXPECT_EQ(to_iso_string(p.t, TimeSystem::kUtc, 6), "2016-01-21T08:18:02.342001");
  // Scans after the first RMC carry absolute time too, in the same second.
  bool any = false;
  for (const VelodyneScan& s : sink.scans) {
    if (!s.cloud.has_gnss_time) continue;
    any = true;
    EXPECT_LT(std::fabs(s.cloud.t_start - p.rmc_time), 1.5);
  }
  EXPECT_TRUE(any);
}

}  // namespace
}  // namespace canyon
