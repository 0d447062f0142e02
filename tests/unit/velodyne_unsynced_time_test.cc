// Velodyne without sync: the MRPT HDL-32E capture has no position packets and a free-running
// sensor clock. The offset to the capture time is computed here from the raw bytes (stamp at
// 1200..1203, pcap time) and compared with what the parser measures, warns and stamps.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "core/time/gnss_time.h"
#include "drivers/io/pcap_source.h"
#include "drivers/velodyne/velodyne_parser.h"
#include "drivers/velodyne/velodyne_time.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

constexpr const char* kHdl32 = "velodyne_pcap/sample_velodyne_hdl32.pcap";
constexpr const char* kVlp16 = "velodyne_pcap/sample_velodyne_vlp16_gps.pcap";
constexpr std::int64_t kHourNs = 3'600'000'000'000;
// HDL-32E: 12 blocks of one 46.08 us firing cycle per packet (user manual).
constexpr std::int64_t kHdlPacketNs = 552'960;

struct Datagram {
  std::vector<std::byte> bytes;
  std::int64_t rx_ns = 0;
};

std::vector<Datagram> load(const std::string& rel) {
  PcapSource src(PcapSourceOptions{testing::shared_data(rel)});
  EXPECT_TRUE(src.open().ok()) << src.last_error();
  std::vector<Datagram> out;
  std::vector<std::byte> buf(2048);
  RxChunk c;
  while (src.read(buf, 0, &c) == ReadStatus::kData) {
    out.push_back({{buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(c.size)}, c.rx_mono_ns});
  }
  return out;
}

struct Collect final : VelodyneSink {
  std::vector<VelodyneScan> scans;
  std::vector<VelodyneClockWarning> warnings;
  std::size_t positions = 0;
  void on_scan(const VelodyneScan& s) override { scans.push_back(s); }
  void on_position(const VelodynePosition& /*p*/) override { ++positions; }
  void on_clock_warning(const VelodyneClockWarning& w) override { warnings.push_back(w); }
};

// Sensor stamp minus capture time of the packet's first firing, both within the UTC hour.
std::int64_t raw_offset_ns(const Datagram& d) {
  std::uint32_t us = 0;
  std::memcpy(&us, reinterpret_cast<const std::uint8_t*>(d.bytes.data()) + 1200, 4);
  std::int64_t off = static_cast<std::int64_t>(us) * 1000 - ((d.rx_ns - kHdlPacketNs) % kHourNs);
  if (off >= kHourNs / 2) off -= kHourNs;
  if (off < -kHourNs / 2) off += kHourNs;
  return off;
}

GnssTime unix_to_gpst(std::int64_t unix_ns) {
  return utc_ns_to_gpst(unix_ns - kUnixToGpsEpochS * kNsPerSecond);
}

Collect run(const std::vector<Datagram>& d, const VelodyneOptions& o) {
  Collect c;
  VelodyneParser p(VelodyneCalibration{}, &c, o);
  p.set_rx_clock_is_unix_utc(true);
  for (const Datagram& g : d) p.feed(g.bytes, g.rx_ns);
  p.flush();
  return c;
}

TEST(VelodyneUnsyncedTime, Hdl32eStampedByCaptureTimeWithOneWarning) {
  CANYON_REQUIRE_SHARED(kHdl32);
  const std::vector<Datagram> d = load(kHdl32);
  ASSERT_EQ(d.size(), 500u);
  const std::int64_t offset = raw_offset_ns(d[0]);
  std::printf("HDL-32E sensor clock - capture time: %.6f s\n", static_cast<double>(offset) * 1e-9);
  ASSERT_GT(std::llabs(offset), 1'000'000'000);  // SOURCES.md: no position packets, free clock

  const Collect c = run(d, VelodyneOptions{});
  ASSERT_EQ(c.warnings.size(), 1u);  // 0.28 s of capture: within one warning interval
  EXPECT_EQ(c.warnings[0].packets, 1u);
  EXPECT_NEAR(static_cast<double>(c.warnings[0].offset_ns), static_cast<double>(offset), 1000.0);
  EXPECT_EQ(c.warnings[0].bound_ns, 100'000'000);
  EXPECT_EQ(c.warnings[0].stamping, VelodyneTimeSource::kReceive);
  ASSERT_GE(c.scans.size(), 3u);
  for (const VelodyneScan& s : c.scans) {
    ASSERT_TRUE(s.cloud.has_gnss_time);
    EXPECT_EQ(s.time_source, VelodyneTimeSource::kReceive);
  }
  // The first scan starts at the first firing of the first packet: its capture time.
  const GnssTime first_rx = unix_to_gpst(d[0].rx_ns - kHdlPacketNs);
  EXPECT_LT(std::llabs(c.scans[0].cloud.t_start.ns - first_rx.ns), 1'000'000);
  EXPECT_NEAR(static_cast<double>(c.scans[0].clock_offset_ns), static_cast<double>(offset), 1000.0);
  // Every scan within a millisecond of a packet's capture time, never at the sensor's count.
  for (const VelodyneScan& s : c.scans) {
    std::int64_t best = kHourNs;
    for (const Datagram& g : d) {
      best =
          std::min<std::int64_t>(best, std::llabs(s.cloud.t_start.ns - unix_to_gpst(g.rx_ns).ns));
    }
    EXPECT_LT(best, 1'000'000);
  }
}

TEST(VelodyneUnsyncedTime, SensorPolicyKeepsTheSensorClockAndWarns) {
  CANYON_REQUIRE_SHARED(kHdl32);
  const std::vector<Datagram> d = load(kHdl32);
  const std::int64_t offset = raw_offset_ns(d[0]);
  VelodyneOptions o;
  o.unsynced_time = VelodyneOptions::UnsyncedTime::kSensor;
  const Collect c = run(d, o);
  ASSERT_EQ(c.warnings.size(), 1u);
  EXPECT_EQ(c.warnings[0].stamping, VelodyneTimeSource::kSensor);
  ASSERT_FALSE(c.scans.empty());
  EXPECT_EQ(c.scans[0].time_source, VelodyneTimeSource::kSensor);
  const GnssTime first_rx = unix_to_gpst(d[0].rx_ns - kHdlPacketNs);
  EXPECT_NEAR(static_cast<double>(c.scans[0].cloud.t_start.ns - first_rx.ns),
              static_cast<double>(offset), 1e6);
}

TEST(VelodyneUnsyncedTime, WithinTheBoundNothingChanges) {
  CANYON_REQUIRE_SHARED(kHdl32);
  const std::vector<Datagram> d = load(kHdl32);
  VelodyneOptions o;
  o.max_clock_offset_s = static_cast<double>(std::llabs(raw_offset_ns(d[0]))) * 1e-9 + 1.0;
  const Collect c = run(d, o);
  EXPECT_TRUE(c.warnings.empty());
  for (const VelodyneScan& s : c.scans) EXPECT_EQ(s.time_source, VelodyneTimeSource::kSensor);
}

TEST(VelodyneUnsyncedTime, WarningsAreRateLimitedByReceiveTime) {
  CANYON_REQUIRE_SHARED(kHdl32);
  std::vector<Datagram> d = load(kHdl32);
  // The same packets received 0.5 s apart: 250 s of receive time, a warning per 60 s.
  const std::int64_t t0 = d[0].rx_ns;
  for (std::size_t i = 0; i < d.size(); ++i) {
    d[i].rx_ns = t0 + static_cast<std::int64_t>(i) * 500'000'000;
  }
  Collect c;
  VelodyneParser p(VelodyneCalibration{}, &c);
  p.set_rx_clock_is_unix_utc(true);
  for (const Datagram& g : d) p.feed(g.bytes, g.rx_ns);
  ASSERT_EQ(c.warnings.size(), 5u);  // at 0, 60, 120, 180, 240 s
  std::uint64_t packets = 0;
  for (std::size_t i = 0; i < c.warnings.size(); ++i) {
    packets += c.warnings[i].packets;
    EXPECT_EQ(c.warnings[i].rx_ns, t0 + static_cast<std::int64_t>(i) * 60'000'000'000);
  }
  EXPECT_LE(packets, p.stream_stats().clock_offset_exceeded);
  EXPECT_EQ(p.stream_stats().clock_offset_exceeded, d.size());
}

TEST(VelodyneUnsyncedTime, Vlp16WithGprmcIsSynced) {
  CANYON_REQUIRE_SHARED(kVlp16);
  const Collect c = run(load(kVlp16), VelodyneOptions{});
  EXPECT_GT(c.positions, 0u);
  ASSERT_FALSE(c.scans.empty());
  EXPECT_EQ(c.scans.back().time_source, VelodyneTimeSource::kRmc);
  // Only the scan begun before the first $GPRMC can be unsynced; the check stops once synced.
  std::size_t unsynced = 0;
  for (const VelodyneScan& s : c.scans) {
    if (s.time_source == VelodyneTimeSource::kReceive) ++unsynced;
  }
  EXPECT_LE(unsynced, 1u);
  EXPECT_LE(c.warnings.size(), 1u);
}

TEST(VelodyneUnsyncedTime, OptionsValidateNameKeyValueAndRange) {
  VelodyneOptions o;
  EXPECT_EQ(o.validate(), "");
  o.max_clock_offset_s = 0;
  EXPECT_EQ(o.validate(), "max_clock_offset_s: 0 outside (0, 1800] s");
  o.max_clock_offset_s = 0.1;
  o.clock_warning_interval_s = -1;
  EXPECT_EQ(o.validate(), "clock_warning_interval_s: -1 outside [0, 86400] s");
}

}  // namespace
}  // namespace canyon
