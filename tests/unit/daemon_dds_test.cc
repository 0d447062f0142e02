// DDS output: sample conversion (never NaN on the wire) and publisher -> `canyon listen` in
// another process over loopback (Cyclone on lo, no multicast, a random domain per test).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.h"
#include "core/geo/geodesy.h"
#include "daemon/dds_convert.h"
#include "daemon/dds_publisher.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
constexpr double kDeg = std::numbers::pi / 180.0;

PositionSolution solution_at(double lat_deg, double lon_deg, double h_m) {
  PositionSolution s;
  s.t = GnssTime::from_week_tow(2320, 116400.0);
  s.status = SolutionStatus::kOk;
  s.ecef_m = geo::llh_to_ecef(Eigen::Vector3d(lat_deg * kDeg, lon_deg * kDeg, h_m));
  s.cov_enu_m2 << 4.0, 0.5, 0.1, 0.5, 9.0, 0.2, 0.1, 0.2, 16.0;
  s.has_velocity = true;
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(lat_deg * kDeg, lon_deg * kDeg);
  s.vel_ecef_m_s = r.transpose() * Eigen::Vector3d(1.0, -2.0, 0.25);
  s.vel_cov_ecef_m2_s2 = Eigen::Matrix3d::Identity() * 0.01;
  s.gdop = 2.5;
  s.pdop = 2.0;
  s.hdop = 1.1;
  s.vdop = 1.7;
  s.n_used = 14;
  SatReport g5;
  g5.sat = SatId{Constellation::kGps, 5};
  g5.el_rad = 45 * kDeg;
  g5.az_rad = 90 * kDeg;
  g5.cn0_dbhz = 44;
  g5.residual_m = 1.25;
  g5.weight = 0.5;
  g5.used = true;
  SatReport e11;
  e11.sat = SatId{Constellation::kGalileo, 11};
  e11.el_rad = 10 * kDeg;
  e11.residual_m = std::nan("");
  e11.reason = SatReason::kLowElevation;
  s.sats = {g5, e11};
  return s;
}

PositionSolution no_fix() {
  PositionSolution s;
  s.t = GnssTime::from_week_tow(2320, 116401.0);
  s.status = SolutionStatus::kTooFewSignals;
  s.ecef_m = Eigen::Vector3d::Constant(std::nan(""));
  s.cov_enu_m2 = Eigen::Matrix3d::Constant(std::nan(""));
  s.gdop = s.pdop = s.hdop = s.vdop = std::nan("");
  s.has_velocity = true;
  s.vel_ecef_m_s = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  return s;
}

bool all_finite(const canyon_NavSolution& n) {
  std::vector<double> v{n.tow_s, n.lat_deg, n.lon_deg, n.height_m, n.gdop,
                        n.pdop,  n.hdop,    n.vdop,    n.hpl_m,    n.vpl_m};
  for (double x : n.ecef_m) v.push_back(x);
  for (double x : n.vel_enu_m_s) v.push_back(x);
  for (double x : n.pos_cov_enu_m2) v.push_back(x);
  for (double x : n.vel_cov_enu_m2_s2) v.push_back(x);
  for (double x : v) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

TEST(DdsConvert, FixCarriesPositionVelocityAndCovariance) {
  canyon_NavSolution n{};
  OutputMeta meta;
  meta.mode = OutputMode::kWls;
  meta.rx_mono_ns = 123;
  meta.sats_tracked = 20;
  to_dds(solution_at(35.1, 136.9, 50.0), meta, 7, 456, &n);
  EXPECT_EQ(n.seq_no, 7u);
  EXPECT_EQ(n.gps_week, 2320);
  EXPECT_DOUBLE_EQ(n.tow_s, 116400.0);
  EXPECT_EQ(n.gpst_ns, (2320LL * 604800 + 116400) * 1'000'000'000LL);
  EXPECT_EQ(n.rx_mono_ns, 123);
  EXPECT_EQ(n.publish_mono_ns, 456);
  EXPECT_EQ(n.fix_type, canyon_FIX_SPP);
  EXPECT_EQ(n.mode, canyon_MODE_WLS);
  EXPECT_TRUE(n.position_valid);
  EXPECT_NEAR(n.lat_deg, 35.1, 1e-9);
  EXPECT_NEAR(n.lon_deg, 136.9, 1e-9);
  EXPECT_NEAR(n.height_m, 50.0, 1e-6);
  EXPECT_TRUE(n.velocity_valid);
  EXPECT_NEAR(n.vel_enu_m_s[0], 1.0, 1e-9);
  EXPECT_NEAR(n.vel_enu_m_s[1], -2.0, 1e-9);
  EXPECT_NEAR(n.vel_enu_m_s[2], 0.25, 1e-9);
  EXPECT_TRUE(n.covariance_valid);
  const double upper[6] = {4.0, 0.5, 0.1, 9.0, 0.2, 16.0};
  for (int i = 0; i < 6; ++i) EXPECT_DOUBLE_EQ(n.pos_cov_enu_m2[i], upper[i]) << i;
  EXPECT_NEAR(n.vel_cov_enu_m2_s2[0], 0.01, 1e-12);  // isotropic: same in ENU
  EXPECT_EQ(n.sats_used, 14);
  EXPECT_EQ(n.sats_tracked, 20);
  EXPECT_FALSE(n.protection_valid);  // the meta carries no protection level
  EXPECT_EQ(n.integrity, canyon_INTEGRITY_UNAVAILABLE);
  EXPECT_TRUE(all_finite(n));
}

TEST(DdsConvert, ProtectionLevelsAndAlertFromTheIntegrityMonitor) {
  canyon_NavSolution n{};
  OutputMeta meta;
  meta.mode = OutputMode::kWls;
  meta.integrity.status = IntegrityStatus::kAlert;
  meta.integrity.method = IntegrityMethod::kSolutionSeparation;
  meta.integrity.hpl_m = 14.2;
  meta.integrity.vpl_m = 21.5;
  meta.integrity.text.set("alert: HPL 14.2 m > AL 10 m");
  to_dds(solution_at(35.1, 136.9, 50.0), meta, 7, 456, &n);
  EXPECT_TRUE(n.protection_valid);
  EXPECT_DOUBLE_EQ(n.hpl_m, 14.2);
  EXPECT_DOUBLE_EQ(n.vpl_m, 21.5);
  EXPECT_EQ(n.integrity, canyon_INTEGRITY_ALERT);
  EXPECT_STREQ(n.integrity_text, "alert: HPL 14.2 m > AL 10 m");
  meta.integrity.status = IntegrityStatus::kUnavailable;
  to_dds(solution_at(35.1, 136.9, 50.0), meta, 8, 456, &n);
  EXPECT_FALSE(n.protection_valid);
  EXPECT_EQ(n.hpl_m, 0.0);
  EXPECT_EQ(n.integrity, canyon_INTEGRITY_UNAVAILABLE);
}

TEST(DdsConvert, NoFixNeverPutsNanOnTheWire) {
  canyon_NavSolution n{};
  to_dds(no_fix(), OutputMeta{}, 0, 0, &n);
  EXPECT_EQ(n.fix_type, canyon_FIX_NONE);
  EXPECT_EQ(n.solution_status, canyon_STATUS_TOO_FEW_SIGNALS);
  EXPECT_FALSE(n.position_valid);
  EXPECT_FALSE(n.velocity_valid);
  EXPECT_FALSE(n.covariance_valid);
  EXPECT_EQ(n.lat_deg, 0.0);
  EXPECT_TRUE(all_finite(n));

  // A fix whose covariance or velocity is not finite keeps its position only.
  PositionSolution partial = solution_at(35.1, 136.9, 50.0);
  partial.cov_enu_m2(1, 1) = std::nan("");
  partial.vel_ecef_m_s[0] = std::nan("");
  partial.hdop = std::numeric_limits<double>::infinity();
  to_dds(partial, OutputMeta{}, 0, 0, &n);
  EXPECT_TRUE(n.position_valid);
  EXPECT_FALSE(n.covariance_valid);
  EXPECT_FALSE(n.velocity_valid);
  EXPECT_EQ(n.hdop, 0.0);
  EXPECT_TRUE(all_finite(n));
}

TEST(DdsConvert, SatellitesAndHealthUseCallerBuffers) {
  std::vector<canyon_SatelliteEntry> buf(kMaxDdsSatellites);
  canyon_SatelliteStatus st{};
  st.satellites._buffer = buf.data();
  EXPECT_EQ(to_dds(solution_at(35.1, 136.9, 50.0), 3, &st), 0u);
  ASSERT_EQ(st.satellites._length, 2u);
  EXPECT_EQ(st.satellites._buffer, buf.data());  // nothing allocated
  EXPECT_EQ(buf[0].system, 'G');
  EXPECT_EQ(buf[0].prn, 5);
  EXPECT_NEAR(buf[0].elevation_deg, 45.0f, 1e-4);
  EXPECT_NEAR(buf[0].azimuth_deg, 90.0f, 1e-4);
  EXPECT_TRUE(buf[0].residual_valid);
  EXPECT_TRUE(buf[0].used);
  EXPECT_EQ(buf[1].system, 'E');
  EXPECT_FALSE(buf[1].residual_valid);  // NaN residual -> flag + 0
  EXPECT_EQ(buf[1].residual_m, 0.0f);
  EXPECT_EQ(buf[1].reason, static_cast<std::uint8_t>(SatReason::kLowElevation));

  PositionSolution many = solution_at(35.1, 136.9, 50.0);
  many.sats.resize(kMaxDdsSatellites + 5);
  EXPECT_EQ(to_dds(many, 4, &st), 5u);
  EXPECT_EQ(st.satellites._length, kMaxDdsSatellites);

  std::vector<canyon_SourceHealth> sbuf(kMaxDdsSources);
  canyon_Health h{};
  h.sources._buffer = sbuf.data();
  const SourceHealthSnapshot sources[] = {
      {"ubx-with-a-long-name", true, 10.0, 1000, 100, 2, 3, 4, 5}};
  HealthSnapshot snap;
  snap.sources = sources;
  snap.latency_p99_ms = std::nan("");
  to_dds(snap, 1, 99, &h);
  ASSERT_EQ(h.sources._length, 1u);
  EXPECT_STREQ(sbuf[0].name, "ubx-with-a-long");  // 15 characters: string<15>
  EXPECT_EQ(sbuf[0].parse_errors, 2u);
  EXPECT_EQ(h.latency_p99_ms, 0.0f);
}

// ---- across processes ----

using testing::Child;
using testing::child_running;
using testing::finish;
using testing::spawn;

class DdsLoopback : public ::testing::Test {
 protected:
  void SetUp() override {
    const fs::path xml =
        fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "cyclonedds-loopback.xml";
    ASSERT_TRUE(fs::exists(xml));
    // The child inherits it: both ends use lo only, unicast discovery via 127.0.0.1.
    setenv("CYCLONEDDS_URI", ("file://" + fs::canonical(xml).string()).c_str(), 1);
    std::random_device rd;
    domain_ = 1 + static_cast<int>(rd() % 200);
    canyon_ = std::string(CANYON_BIN_DIR) + "/canyon";
  }

  bool wait_for_reader(DdsPublisher& pub, DdsTopic topic) {
    for (int i = 0; i < 300; ++i) {
      if (pub.matched_readers(topic) > 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }

  int domain_ = 0;
  std::string canyon_;
};

TEST_F(DdsLoopback, ListenInAnotherProcessReceivesEveryNavSolution) {
  DdsPublisherOptions o;
  o.domain_id = domain_;
  auto pub = DdsPublisher::create(o);
  ASSERT_TRUE(pub.ok()) << pub.error().message;
  constexpr int kSamples = 20;
  Child c = spawn({canyon_, "listen", "--count", std::to_string(kSamples), "--domain",
                   std::to_string(domain_), "--timeout", "60"});
  ASSERT_GT(c.pid, 0);
  ASSERT_TRUE(wait_for_reader(**pub, DdsTopic::kNavSolution)) << "listener never matched";
  OutputMeta meta;
  meta.mode = OutputMode::kWls;
  for (int i = 0; i < kSamples; ++i) {
    const PositionSolution s = i == 7 ? no_fix() : solution_at(35.1 + i * 1e-5, 136.9, 50.0 + i);
    meta.rx_mono_ns = 1000 + i;
    ASSERT_TRUE((*pub)->publish(s, meta, 2000 + i));
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  int status = 0;
  const std::string out = finish(c, &status, std::chrono::seconds(60));
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << out;
  const auto lines = lines_of(out);
  ASSERT_EQ(lines.size(), static_cast<std::size_t>(kSamples)) << out;
  for (int i = 0; i < kSamples; ++i) {
    const std::string& l = lines[i];
    EXPECT_EQ(number_after(l, "seq_no"), i) << l;  // reliable: none lost, in order
    EXPECT_EQ(number_after(l, "rx_mono_ns"), 1000 + i) << l;
    EXPECT_EQ(number_after(l, "publish_mono_ns"), 2000 + i) << l;
    EXPECT_EQ(l.find("null"), std::string::npos) << "non-finite value on the wire: " << l;
    EXPECT_NE(l.find("\"mode\":\"wls\""), std::string::npos) << l;
    if (i == 7) {
      EXPECT_NE(l.find("\"position_valid\":false"), std::string::npos) << l;
      EXPECT_NE(l.find("\"solution_status\":\"too_few_signals\""), std::string::npos) << l;
      EXPECT_NE(l.find("\"fix_type\":\"none\""), std::string::npos) << l;
      EXPECT_EQ(number_after(l, "lat_deg"), 0.0) << l;
      continue;
    }
    EXPECT_NE(l.find("\"position_valid\":true"), std::string::npos) << l;
    EXPECT_NEAR(number_after(l, "lat_deg"), 35.1 + i * 1e-5, 1e-9) << l;
    EXPECT_NEAR(number_after(l, "lon_deg"), 136.9, 1e-9) << l;
    EXPECT_NEAR(number_after(l, "height_m"), 50.0 + i, 1e-6) << l;
    EXPECT_EQ(number_after(l, "sats_used"), 14) << l;
    EXPECT_NE(l.find("\"pos_cov_enu_m2\":[4,0.5,0.1,9,0.2,16]"), std::string::npos) << l;
  }
  EXPECT_EQ((*pub)->write_errors(), 0u);
}

TEST_F(DdsLoopback, LateListenerGetsCurrentHealthThroughTransientLocal) {
  DdsPublisherOptions o;
  o.domain_id = domain_;
  o.satellite_status = false;
  auto pub = DdsPublisher::create(o);
  ASSERT_TRUE(pub.ok()) << pub.error().message;
  const SourceHealthSnapshot sources[] = {{.name = "ubx",
                                           .connected = true,
                                           .rate_hz = 10.0,
                                           .bytes = 123456,
                                           .messages = 1000,
                                           .parse_errors = 3,
                                           .queue_depth = 2,
                                           .queue_drops = 1,
                                           .late_inputs = 0,
                                           .unknown = 4,
                                           .skipped_bytes = 2368,
                                           .read_errors = 6,
                                           .clock_backsteps = 7,
                                           .clock_jumps = 8,
                                           .out_of_order = 9,
                                           .silent_s = 0.25,
                                           .last_error = "caster: HTTP 401 Unauthorized"},
                                          {.name = "velodyne", .silent_s = 3.5, .last_error = ""}};
  HealthSnapshot h;
  h.sources = sources;
  h.epochs_processed = 42;
  h.latency_p50_ms = 1.5;
  h.processing_p99_ms = 4.75;
  h.mode = OutputMode::kCrWls;
  h.lidar_worker = {.active = true,
                    .queue_depth = 1,
                    .scans_processed = 600,
                    .scans_dropped = 2,
                    .scan_p50_ms = 30.5,
                    .scan_p99_ms = 61.25,
                    .scan_max_ms = 80.0,
                    .late_map_epochs = 3,
                    .late_map_old = 2,
                    .late_map_fallback = 1};
  h.iono = IonoSource::kDefault;
  runtime::OutputHealth can;
  std::snprintf(can.name.data(), can.name.size(), "can");
  std::snprintf(can.target.data(), can.target.size(), "can:can0");
  can.cycles = 600;
  can.sent = 3000;
  can.queue_full = 590;
  can.other_errors = 10;
  std::snprintf(can.last_error.data(), can.last_error.size(), "%s",
                "No buffer space available (queue full)");
  h.outputs = std::span<const runtime::OutputHealth>(&can, 1);
  // Published before the listener exists: only TRANSIENT_LOCAL durability can deliver it.
  ASSERT_TRUE((*pub)->publish_health(h, 5));
  Child c = spawn({canyon_, "listen", "--topic", "health", "--count", "1", "--domain",
                   std::to_string(domain_), "--timeout", "60"});
  int status = 0;
  const std::string out = finish(c, &status, std::chrono::seconds(60));
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << out;
  const auto lines = lines_of(out);
  ASSERT_EQ(lines.size(), 1u) << out;
  const std::string& l = lines[0];
  EXPECT_NE(l.find("\"topic\":\"canyon/Health\""), std::string::npos) << l;
  EXPECT_NE(l.find("{\"name\":\"ubx\",\"connected\":true,\"rate_hz\":10,\"bytes\":123456,"
                   "\"messages\":1000,\"parse_errors\":3,\"queue_depth\":2,\"queue_drops\":1,"
                   "\"late_inputs\":0,\"unknown\":4,\"skipped_bytes\":2368,\"read_errors\":6,"
                   "\"clock_backsteps\":7,\"clock_jumps\":8,\"out_of_order\":9,\"silent_s\":0.25,"
                   "\"last_error\":\"caster: HTTP 401 Unauthorized\"}"),
            std::string::npos)
      << l;
  EXPECT_NE(l.find("\"name\":\"velodyne\",\"connected\":false"), std::string::npos) << l;
  EXPECT_NE(l.find("\"out_of_order\":0,\"silent_s\":3.5,\"last_error\":\"\"}"), std::string::npos)
      << l;
  // Version 5: the ionosphere in use and the CAN output's delivery counters.
  EXPECT_NE(l.find("\"iono\":\"default\""), std::string::npos) << l;
  EXPECT_NE(l.find("\"outputs\":[{\"name\":\"can\",\"target\":\"can:can0\",\"cycles\":600,"
                   "\"sent\":3000,\"queue_full\":590,\"other_errors\":10,"
                   "\"last_error\":\"No buffer space available (queue full)\"}]"),
            std::string::npos)
      << l;
  EXPECT_EQ(number_after(l, "processing_p99_ms"), 4.75);
  EXPECT_NE(l.find("\"lidar_worker\":{\"queue_depth\":1,\"scans_processed\":600,"
                   "\"scans_dropped\":2,\"scan_p50_ms\":30.5,\"scan_p99_ms\":61.25,"
                   "\"scan_max_ms\":80,\"late_map_epochs\":3,\"late_map_old\":2,"
                   "\"late_map_fallback\":1}"),
            std::string::npos)
      << l;
  EXPECT_EQ(number_after(l, "epochs_processed"), 42);
  EXPECT_EQ(number_after(l, "latency_p50_ms"), 1.5);
  EXPECT_NE(l.find("\"mode\":\"cr_wls\""), std::string::npos) << l;
}

TEST_F(DdsLoopback, SatelliteStatusBestEffortReachesListener) {
  DdsPublisherOptions o;
  o.domain_id = domain_;
  auto pub = DdsPublisher::create(o);
  ASSERT_TRUE(pub.ok()) << pub.error().message;
  Child c = spawn({canyon_, "listen", "--topic", "sat", "--count", "3", "--domain",
                   std::to_string(domain_), "--timeout", "60"});
  ASSERT_TRUE(wait_for_reader(**pub, DdsTopic::kSatelliteStatus));
  // Best effort may lose a sample in principle; keep publishing until the listener has three.
  const PositionSolution s = solution_at(35.1, 136.9, 50.0);
  for (int i = 0; i < 500 && child_running(c); ++i) {
    (*pub)->publish(s, OutputMeta{}, i);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  int status = 0;
  const std::string out = finish(c, &status, std::chrono::seconds(30));
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << out;
  const auto lines = lines_of(out);
  ASSERT_EQ(lines.size(), 3u) << out;
  const std::string& l = lines[0];
  EXPECT_NE(l.find("{\"sat\":\"G05\",\"elevation_deg\":45,\"azimuth_deg\":90,\"cn0_dbhz\":44,"
                   "\"los_class\":\"unknown\",\"delay_valid\":false,\"nlos_delay_m\":0,"
                   "\"residual_valid\":true,\"residual_m\":1.25,\"weight\":0.5,\"used\":true,"
                   "\"reason\":\"used\",\"class_sensor\":\"\",\"kind\":\"satellite\"}"),
            std::string::npos)
      << l;
  EXPECT_NE(l.find("\"sat\":\"E11\""), std::string::npos) << l;
  EXPECT_EQ(l.find("null"), std::string::npos) << l;
}

}  // namespace
}  // namespace canyon
