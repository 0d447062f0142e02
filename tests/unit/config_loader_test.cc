// canyond.yaml loader: example file, defaults, every class of error naming key/value/range, and
// the effective-config printer reading back to the same options; `canyond --check-config` and its
// checks of every file and device the configuration names.
#include <grp.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "config/canyond_config.h"
#include "config/config_paths.h"
#include "test_data.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

std::string example_path() {
  return (fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "canyond.yaml").string();
}

// The error for a document, or "" when it loads.
std::string error_of(const std::string& yaml) {
  const auto r = parse_daemon_config(yaml, "t.yaml");
  return r.ok() ? std::string() : r.error().message;
}

TEST(ConfigLoader, ExampleFileLoadsWithTheValuesItSpells) {
  const auto c = load_daemon_config(example_path());
  ASSERT_TRUE(c.ok()) << c.error().message;
  // Values as written in config/canyond.yaml.
  EXPECT_TRUE(c->sources.ubx.enabled);
  EXPECT_EQ(c->sources.ubx.kind, SourceKind::kSerial);
  EXPECT_EQ(c->sources.ubx.device, "/dev/ttyACM0");
  EXPECT_EQ(c->sources.ubx.baud, 460800);
  EXPECT_FALSE(c->sources.rtcm3.enabled);
  EXPECT_EQ(c->sources.rtcm3.mountpoint, "BASE0");
  EXPECT_EQ(c->sources.velodyne.data_port, 2368);
  ASSERT_EQ(c->sources.cameras.size(), 1u);
  EXPECT_EQ(c->sources.cameras[0].name, "sky");
  EXPECT_EQ(c->sources.cameras[0].rate_hz, 10);
  EXPECT_EQ(c->estimator.mode, EstimatorMode::kAuto);
  EXPECT_EQ(c->estimator.latency_ms, 200);
  EXPECT_EQ(c->outputs.can.status_id, 0x304);  // written as hex in the file
  EXPECT_EQ(c->outputs.nmea.target, "tcp:127.0.0.1:10110");
  EXPECT_EQ(c->threads.estimator.policy, SchedPolicy::kFifo);
  EXPECT_EQ(c->threads.estimator.priority, 50);
  EXPECT_EQ(c->threads.estimator.cpu, 1);
  EXPECT_EQ(c->threads.velodyne.cpu, 0);
  EXPECT_EQ(c->threads.xsens.policy, SchedPolicy::kOther);  // not in the file: default
}

TEST(ConfigLoader, EmptyDocumentGivesDefaults) {
  const auto c = parse_daemon_config("", "empty.yaml");
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_EQ(*c, DaemonConfig{});
}

TEST(ConfigLoader, DefaultsLieInsideTheirDeclaredRanges) {
  const DaemonConfig d;
  auto check = [](const auto& specs, const auto& options, const char* section) {
    for (const auto& s : specs) {
      const double v = options.*(s.member);
      EXPECT_LE(s.min, s.max) << section << "." << s.key;
      EXPECT_GE(v, s.min) << section << "." << s.key;
      EXPECT_LE(v, s.max) << section << "." << s.key;
      EXPECT_FALSE(s.unit.empty()) << section << "." << s.key;
      if (s.integer) {
        EXPECT_EQ(v, static_cast<double>(static_cast<long long>(v))) << s.key;
      }
    }
  };
  check(ubx_source_params(), d.sources.ubx, "ubx");
  check(rtcm3_source_params(), d.sources.rtcm3, "rtcm3");
  check(velodyne_source_params(), d.sources.velodyne, "velodyne");
  check(xsens_source_params(), d.sources.xsens, "xsens");
  check(camera_source_params(), CameraSourceOptions{}, "camera");
  check(estimator_params(), d.estimator, "estimator");
  check(dds_output_params(), d.outputs.dds, "dds");
  check(can_output_params(), d.outputs.can, "can");
  check(nmea_output_params(), d.outputs.nmea, "nmea");
  check(logging_params(), d.logging, "logging");
  check(thread_params(), d.threads.estimator, "thread");
}

TEST(ConfigLoader, OutOfRangeNamesKeyValueRangeAndUnitWithLine) {
  EXPECT_EQ(error_of("outputs:\n  can:\n    rate_hz: 500\n"),
            "t.yaml:3:14: outputs.can.rate_hz: 500 outside [1, 100] Hz");
  EXPECT_EQ(error_of("estimator:\n  latency_ms: -1\n"),
            "t.yaml:2:15: estimator.latency_ms: -1 outside [0, 5000] ms");
}

TEST(ConfigLoader, UnknownKeysAreRejectedWithTheAllowedOnes) {
  const std::string e = error_of("outputs:\n  can:\n    bux: can1\n");
  EXPECT_EQ(e.rfind("t.yaml:3:5: outputs.can.bux: unknown key (allowed: enabled, sink, "
                    "candump_path, bus, fd,",
                    0),
            0u)
      << e;
  EXPECT_NE(error_of("colour: blue\n").find("colour: unknown key"), std::string::npos);
  EXPECT_NE(error_of("threads:\n  gpu:\n    cpu: 1\n").find("threads.gpu: unknown key"),
            std::string::npos);
}

TEST(ConfigLoader, TypeAndChoiceErrors) {
  EXPECT_EQ(error_of("sources:\n  ubx:\n    kind: usb\n"),
            "t.yaml:3:11: sources.ubx.kind: 'usb' is not one of serial, file");
  EXPECT_EQ(error_of("outputs:\n  dds:\n    enabled: maybe\n"),
            "t.yaml:3:14: outputs.dds.enabled: 'maybe' is not a boolean (true | false)");
  EXPECT_NE(error_of("sources:\n  ubx:\n    baud: 9600.5\n")
                .find("sources.ubx.baud: 9600.5 is not a whole number; allowed [1200, 4000000] "
                      "bit/s (integer)"),
            std::string::npos);
  EXPECT_NE(error_of("sources:\n  ubx:\n    baud: fast\n")
                .find("sources.ubx.baud: 'fast' is not a number"),
            std::string::npos);
  EXPECT_NE(error_of("estimator:\n  latency_ms: .nan\n").find("'.nan' is not a number"),
            std::string::npos);
  EXPECT_NE(error_of("estimator: 5\n").find("estimator: expected a mapping, got '5'"),
            std::string::npos);
  EXPECT_NE(error_of("logging:\n  level: verbose\n")
                .find("logging.level: 'verbose' is not one of trace, debug, info, warn, error, "
                      "critical, off"),
            std::string::npos);
  EXPECT_NE(error_of("sources:\n  cameras:\n    name: sky\n")
                .find("sources.cameras: expected a sequence"),
            std::string::npos);
}

TEST(ConfigLoader, StringsMustBeUtf8) {
  // Found by config_yaml_fuzz: a non-UTF-8 byte string printed back as a different string.
  EXPECT_EQ(error_of("sources:\n  rtcm3:\n    user: can\xbb\xbbyon\n"),
            "t.yaml:3:11: sources.rtcm3.user: the value is not valid UTF-8");
  EXPECT_NE(error_of("sources:\n  rtcm3:\n    user: \xc0\xaf\n").find("not valid UTF-8"),
            std::string::npos);  // overlong '/'
  EXPECT_EQ(error_of("sources:\n  rtcm3:\n    user: \"M\xc3\xbcller \xe6\x97\xa5\"\n"), "");
}

TEST(ConfigLoader, CrossFieldRules) {
  EXPECT_NE(error_of("sources:\n  ubx:\n    enabled: true\n    kind: file\n")
                .find("sources.ubx.path: required when kind is file"),
            std::string::npos);
  EXPECT_NE(error_of("sources:\n  rtcm3:\n    enabled: true\n    host: x\n")
                .find("sources.rtcm3.mountpoint: required when kind is ntrip"),
            std::string::npos);
  EXPECT_NE(error_of("threads:\n  estimator:\n    policy: fifo\n")
                .find("threads.estimator.priority: 0 outside [1, 99] with policy fifo"),
            std::string::npos);
  EXPECT_NE(error_of("threads:\n  ubx:\n    priority: 10\n")
                .find("threads.ubx.priority: 10 needs policy fifo"),
            std::string::npos);
  EXPECT_NE(error_of("outputs:\n  can:\n    status_id: 0x800\n")
                .find("outputs.can.status_id: 2048 outside [0, 2047] (11-bit id"),
            std::string::npos);
  EXPECT_TRUE(
      error_of("outputs:\n  can:\n    extended_ids: true\n    status_id: 0x18FF0001\n").empty());
  EXPECT_NE(error_of("outputs:\n  can:\n    velocity_id: 0x300\n")
                .find("outputs.can.velocity_id: 768 is already used by outputs.can.position_id"),
            std::string::npos);
  EXPECT_EQ(error_of("outputs:\n  can:\n    sink: vcan\n"),
            "t.yaml:3:11: outputs.can.sink: 'vcan' is not one of socket, candump");
  EXPECT_EQ(error_of("outputs:\n  can:\n    enabled: true\n    sink: candump\n"),
            "t.yaml:3:5: outputs.can.candump_path: required when sink is candump");
  EXPECT_TRUE(error_of("outputs:\n  can:\n    sink: candump\n").empty());  // disabled
  EXPECT_NE(error_of("outputs:\n  can:\n    bus: a_very_long_interface\n")
                .find("outputs.can.bus: 'a_very_long_interface' is not a network interface name"),
            std::string::npos);
  EXPECT_NE(error_of("sources:\n  xsens:\n    enabled: true\nestimator:\n  xsens_delay_ms: 300\n")
                .find("estimator.xsens_delay_ms: 300 ms exceeds estimator.latency_ms 200 ms"),
            std::string::npos);
  // The RTK-IG rung holds its own IMU window: not with the LIO rungs; the key and the other named.
  EXPECT_EQ(error_of("estimator:\n  rtk_ig: true\n  rtk_lio: true\n"),
            "t.yaml:2:11: estimator.rtk_ig: true together with estimator.rtk_lio true: choose one "
            "(rtk_ig solves RTK and the IMU in its own window; rtk_lio feeds the LIO from another "
            "rung)");
  EXPECT_NE(error_of("estimator:\n  rtk_ig: true\n  lio: true\n")
                .find("estimator.rtk_ig: true together with estimator.lio true"),
            std::string::npos);
  EXPECT_TRUE(error_of("estimator:\n  rtk_ig: true\n").empty());
  EXPECT_NE(error_of("estimator:\n  rtk_ig_max_age_s: 60\n").find("estimator.rtk_ig_max_age_s"),
            std::string::npos);
  EXPECT_NE(error_of("outputs:\n  nmea:\n    target: udp:1.2.3.4:5\n")
                .find("outputs.nmea.target: 'udp:1.2.3.4:5' is not"),
            std::string::npos);
  EXPECT_NE(error_of("outputs:\n  nmea:\n    target: tcp:0.0.0.0:70000\n").find("nmea.target"),
            std::string::npos);
  EXPECT_NE(error_of("sources:\n  cameras:\n    - name: a\n      device: /dev/video0\n    - name: "
                     "a\n      device: /dev/video1\n")
                .find("sources.cameras[1].name: 'a' names two cameras"),
            std::string::npos);
  EXPECT_NE(error_of("sources:\n  velodyne:\n    position_port: 2368\n")
                .find("sources.velodyne.position_port: 2368 equals data_port"),
            std::string::npos);
  const std::string offset = error_of("sources:\n  velodyne:\n    max_clock_offset_s: 3600\n");
  EXPECT_NE(offset.find("sources.velodyne.max_clock_offset_s: 3600"), std::string::npos) << offset;
  EXPECT_NE(offset.find("1800"), std::string::npos) << offset;
  const auto c =
      parse_daemon_config("sources:\n  velodyne:\n    max_clock_offset_s: 0.5\n", "t.yaml");
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_EQ(c->sources.velodyne.max_clock_offset_s, 0.5);
}

TEST(ConfigLoader, DuplicateKeysAndSyntaxErrors) {
  EXPECT_NE(
      error_of("logging:\n  level: info\n  level: debug\n").find("logging.level: duplicate key"),
      std::string::npos);
  const std::string e = error_of("outputs:\n  can: [1, 2\n");
  EXPECT_EQ(e.rfind("t.yaml:", 0), 0u) << e;
  EXPECT_NE(e.find("YAML syntax"), std::string::npos) << e;
}

TEST(ConfigLoader, EffectiveConfigReadsBackEqual) {
  const auto c = load_daemon_config(example_path());
  ASSERT_TRUE(c.ok()) << c.error().message;
  const std::string text = format_daemon_config(*c);
  const auto again = parse_daemon_config(text, "effective.yaml");
  ASSERT_TRUE(again.ok()) << again.error().message << "\n" << text;
  EXPECT_EQ(*again, *c);
  // Units and ranges are printed next to the numbers for the person reading it.
  EXPECT_NE(text.find("rate_hz: 10  # [1, 100] Hz"), std::string::npos) << text;
  const auto defaults = parse_daemon_config(format_daemon_config(DaemonConfig{}), "d.yaml");
  ASSERT_TRUE(defaults.ok()) << defaults.error().message;
  EXPECT_EQ(*defaults, DaemonConfig{});
}

int run(const std::string& cmd) {
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(ConfigLoader, CanyondCheckConfig) {
  const fs::path dir = fs::temp_directory_path() / ("canyon_cfg_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string canyond = std::string(CANYON_BIN_DIR) + "/canyond";
  const fs::path out = dir / "effective.yaml";
  ASSERT_EQ(run(canyond + " --check-config " + example_path() + " > " + out.string()), 0);
  const auto printed = load_daemon_config(out.string());
  ASSERT_TRUE(printed.ok()) << printed.error().message;
  const auto c = load_daemon_config(example_path());
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(*printed, *c);

  const fs::path bad = dir / "bad.yaml";
  std::ofstream(bad) << "outputs:\n  dds:\n    domain_id: 300\n";
  const fs::path err = dir / "err.txt";
  EXPECT_NE(run(canyond + " --check-config " + bad.string() + " 2> " + err.string()), 0);
  std::ifstream in(err);
  std::string message((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(message.find(bad.string() + ":3:16: outputs.dds.domain_id: 300 outside [0, 232]"),
            std::string::npos)
      << message;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon

namespace canyon {
namespace {

TEST(ConfigLoader, RtkKeysParseAndNameTheirRanges) {
  const auto ok = parse_daemon_config(
      "estimator:\n  mode: rtk\n  rtk_accept: rtk_fixed\n  rtk_max_base_age_s: 5\n"
      "  rtk_ratio_threshold: 2.5\n  rtk_code_sigma_m: 0.5\n  base_lat_deg: 35.1\n"
      "  base_lon_deg: 136.9\n  base_height_m: 104.8\n",
      "rtk.yaml");
  ASSERT_TRUE(ok.ok()) << ok.error().message;
  EXPECT_EQ(ok->estimator.mode, EstimatorMode::kRtk);
  EXPECT_EQ(ok->estimator.rtk_accept, RtkAccept::kFixed);
  EXPECT_EQ(ok->estimator.rtk_max_base_age_s, 5);
  EXPECT_EQ(ok->estimator.rtk_ratio_threshold, 2.5);
  EXPECT_EQ(ok->estimator.rtk_code_sigma_m, 0.5);
  EXPECT_EQ(ok->estimator.base_height_m, 104.8);
  const auto age = parse_daemon_config("estimator:\n  rtk_max_base_age_s: 0.01\n", "age.yaml");
  ASSERT_FALSE(age.ok());
  EXPECT_NE(age.error().message.find("rtk_max_base_age_s"), std::string::npos)
      << age.error().message;
  EXPECT_NE(age.error().message.find("0.01"), std::string::npos) << age.error().message;
  const auto accept = parse_daemon_config("estimator:\n  rtk_accept: maybe\n", "accept.yaml");
  ASSERT_FALSE(accept.ok());
  EXPECT_NE(accept.error().message.find("rtk_accept"), std::string::npos) << accept.error().message;
  EXPECT_NE(accept.error().message.find("rtk_float"), std::string::npos) << accept.error().message;
}

// integrity.overbound_table reads a shipped table into the monitor's nominal model; a missing
// or malformed file is an error naming the key, the file and the table's line.
TEST(ConfigLoader, OverboundTableLoadsOrNamesKeyFileAndLine) {
  const std::string table = (fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "integrity" /
                             "overbound_sim_canyon1.csv")
                                .string();
  const auto ok = parse_daemon_config(
      "integrity:\n  inflate_covariance: true\n  overbound_table: " + table + "\n", "ob.yaml");
  ASSERT_TRUE(ok.ok()) << ok.error().message;
  EXPECT_TRUE(ok->integrity.inflate_covariance);
  EXPECT_EQ(ok->integrity_overbound_table, table);
  EXPECT_EQ(ok->integrity.nominal.n_rows, 16);
  EXPECT_EQ(ok->integrity.nominal.sigma_m(OverboundClass::kNlos, 50.0), 15.12);
  // It reads back equal from the effective configuration.
  const auto again = parse_daemon_config(format_daemon_config(*ok), "effective.yaml");
  ASSERT_TRUE(again.ok()) << again.error().message;
  EXPECT_EQ(*again, *ok);

  EXPECT_EQ(error_of("integrity:\n  overbound_table: /nonexistent.csv\n"),
            "t.yaml:2:20: integrity.overbound_table: '/nonexistent.csv': not a readable file");
  const fs::path bad =
      fs::temp_directory_path() / ("ob_bad_" + std::to_string(::getpid()) + ".csv");
  std::ofstream(bad) << "class,el_min_deg,el_max_deg,sigma_ob_m\nLOS,15,30,0\n";
  EXPECT_EQ(error_of("integrity:\n  overbound_table: " + bad.string() + "\n"),
            "t.yaml:2:20: integrity.overbound_table: '" + bad.string() +
                "': line 2: sigma_ob_m '0' is not a number > 0");
  fs::remove(bad);
}

// The default (no integrity section, or overbound_table: default) is the street table compiled
// in from its CSV, equal to the shipped file read at run time, with the covariance inflated; none
// and "" are the weights alone; canyond.yaml spells the default.
TEST(ConfigLoader, DefaultOverboundTableIsTheShippedStreetTableAndNoneTurnsItOff) {
  const fs::path shipped =
      fs::path(CANYON_TEST_DATA) / ".." / ".." / default_overbound_table_file();
  OverboundTable from_file;
  std::string error;
  ASSERT_TRUE(load_overbound_table(shipped.string(), &from_file, &error)) << shipped << error;
  // 4 "all" rows and the LiDAR classes' (CNLOS and FNLOS have no 60-90 degree samples).
  EXPECT_EQ(from_file.n_rows, 18);
  const DaemonConfig defaults;
  EXPECT_EQ(defaults.integrity_overbound_table, "default");
  EXPECT_TRUE(defaults.integrity.inflate_covariance);
  EXPECT_EQ(defaults.integrity.nominal, from_file);
  EXPECT_EQ(default_integrity_options().nominal, from_file);
  const auto implicit = parse_daemon_config("", "empty.yaml");
  ASSERT_TRUE(implicit.ok()) << implicit.error().message;
  EXPECT_EQ(implicit->integrity.nominal, from_file);
  const auto example = load_daemon_config(example_path());
  ASSERT_TRUE(example.ok()) << example.error().message;
  EXPECT_EQ(example->integrity.nominal, from_file);
  EXPECT_TRUE(example->integrity.inflate_covariance);
  for (const char* off : {"none", "\"\""}) {
    const auto c = parse_daemon_config(
        std::string("integrity:\n  overbound_table: ") + off + "\n  inflate_covariance: false\n",
        "off.yaml");
    ASSERT_TRUE(c.ok()) << c.error().message;
    EXPECT_TRUE(c->integrity.nominal.empty()) << off;
    EXPECT_FALSE(c->integrity.inflate_covariance);
    EXPECT_EQ(*parse_daemon_config(format_daemon_config(*c), "effective.yaml"), *c) << off;
  }
  // The class rows: unclassified signals of an unaided fix take the "all" rows (IntegrityMonitor),
  // the table itself answers per class.
  EXPECT_EQ(from_file.sigma_m(OverboundClass::kAll, 50.0), 12.83);
  EXPECT_EQ(from_file.sigma_m(OverboundClass::kUnknown, 50.0), 20.30);
}

}  // namespace
}  // namespace canyon

// --check-config's path checks (config/config_paths.h) on temporary files.
namespace canyon {
namespace {

namespace fs = std::filesystem;

class ConfigPathsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("canyon_paths_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // The folder must be searchable by the unprivileged uid of the unreadable-file case.
    fs::permissions(dir_, fs::perms::owner_all | fs::perms::group_exec | fs::perms::others_exec);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string file(const std::string& name, fs::perms mode) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << "secret\n";
    fs::permissions(p, mode);
    return p.string();
  }

  // The findings for a document, each prefixed "E " (error) or "W " (warning).
  static std::vector<std::string> findings(const std::string& yaml) {
    const auto c = parse_daemon_config(yaml, "p.yaml");
    EXPECT_TRUE(c.ok()) << c.error().message;
    std::vector<std::string> out;
    if (!c.ok()) return out;
    for (const auto& f : check_config_paths(*c, yaml, "p.yaml")) {
      out.push_back((f.error ? "E " : "W ") + f.message);
    }
    return out;
  }

  static std::string ntrip(const std::string& password_file) {
    return "sources:\n  rtcm3:\n    enabled: true\n    host: caster\n    mountpoint: M\n"
           "    password_file: " +
           password_file + "\n";
  }

  fs::path dir_;
};

constexpr fs::perms kMode0600 = fs::perms::owner_read | fs::perms::owner_write;
constexpr fs::perms kMode0640 = kMode0600 | fs::perms::group_read;
constexpr fs::perms kMode0644 = kMode0640 | fs::perms::others_read;

TEST_F(ConfigPathsTest, MissingFilesNameKeyValueAndLine) {
  const std::string missing = (dir_ / "nope").string();
  // password_file's value starts at line 6, column 20 ("    password_file: " is 19 wide).
  EXPECT_EQ(findings(ntrip(missing)),
            std::vector<std::string>{"E p.yaml:6:20: sources.rtcm3.password_file: '" + missing +
                                     "' does not exist"});
  EXPECT_EQ(findings("estimator:\n  seeda_config: " + missing + "\n"),
            std::vector<std::string>{"E p.yaml:2:17: estimator.seeda_config: '" + missing +
                                     "' does not exist"});
  // The sky camera's U-net model is checked when a camera classifies (not with nlos_source lidar,
  // nor with the Otsu segmenter, which has no model).
  // "  camera_model_path: " is 21 wide: the value starts at column 22 of line 3.
  EXPECT_EQ(findings("estimator:\n  nlos_source: fused\n  camera_model_path: " + missing + "\n"),
            std::vector<std::string>{"E p.yaml:3:22: estimator.camera_model_path: '" + missing +
                                     "' does not exist"});
  EXPECT_TRUE(findings("estimator:\n  camera_model_path: " + missing + "\n").empty());
  EXPECT_TRUE(findings("estimator:\n  nlos_source: camera\n  camera_segmenter: otsu\n"
                       "  camera_model_path: " +
                       missing + "\n")
                  .empty());
  EXPECT_EQ(findings("outputs:\n  dds:\n    config_path: " + missing + "\n"),
            std::vector<std::string>{"E p.yaml:3:18: outputs.dds.config_path: '" + missing +
                                     "' does not exist"});
  EXPECT_EQ(
      findings("sources:\n  velodyne:\n    enabled: true\n    calibration_path: " + missing + "\n"),
      std::vector<std::string>{"E p.yaml:4:23: sources.velodyne.calibration_path: '" + missing +
                               "' does not exist"});
  EXPECT_EQ(findings("sources:\n  cameras:\n    - name: a\n      kind: file\n      path: " +
                     missing + "\n"),
            std::vector<std::string>{"E p.yaml:5:13: sources.cameras[0].path: '" + missing +
                                     "' does not exist"});
}

TEST_F(ConfigPathsTest, NmeaGeoidGridIsAnInputOfTheNmeaOutput) {
  const std::string missing = (dir_ / "egm96_15.gtx").string();
  const std::string yaml =
      "outputs:\n  nmea:\n    enabled: true\n    geoid_path: " + missing + "\n";
  EXPECT_EQ(findings(yaml), std::vector<std::string>{"E p.yaml:4:17: outputs.nmea.geoid_path: '" +
                                                     missing + "' does not exist"});
  const auto c = parse_daemon_config(yaml, "p.yaml");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->outputs.nmea.geoid_path, missing);
  // "" = no geoid model: nothing to check; a disabled NMEA output names no file.
  EXPECT_TRUE(findings("outputs:\n  nmea:\n    enabled: true\n    geoid_path: \"\"\n").empty());
  EXPECT_TRUE(
      findings("outputs:\n  nmea:\n    enabled: false\n    geoid_path: " + missing + "\n").empty());
  EXPECT_EQ(DaemonConfig{}.outputs.nmea.geoid_path, "/usr/share/proj/egm96_15.gtx");
}

TEST_F(ConfigPathsTest, ExistingReadableFilesPass) {
  const std::string xml = file("dds.xml", kMode0644);
  const std::string seeda = file("seeda.yaml", kMode0644);
  EXPECT_TRUE(findings("estimator:\n  seeda_config: " + seeda +
                       "\noutputs:\n  dds:\n"
                       "    config_path: " +
                       xml + "\n")
                  .empty());
  EXPECT_TRUE(findings(ntrip(file("pw", kMode0600))).empty());
}

TEST_F(ConfigPathsTest, DisabledSourcesAndOutputsAreNotChecked) {
  const std::string missing = (dir_ / "nope").string();
  EXPECT_TRUE(findings("sources:\n  rtcm3:\n    enabled: false\n    password_file: " + missing +
                       "\n  ubx:\n    enabled: true\n    kind: file\n    path: " +
                       file("rover.ubx", kMode0644) + "\n    device: " + missing +
                       "\noutputs:\n  dds:\n    enabled: false\n    config_path: " + missing +
                       "\n  json:\n    enabled: false\n    path: " + missing + "/x.jsonl\n")
                  .empty());
}

TEST_F(ConfigPathsTest, SecretModes) {
  const std::string world = file("pw_world", kMode0644);
  EXPECT_EQ(findings(ntrip(world)),
            std::vector<std::string>{
                "E p.yaml:6:20: sources.rtcm3.password_file: '" + world +
                "' is world-readable (mode 0644); a password file must not be readable by "
                "others (chmod 0600, owner the canyon user)"});
  const std::string group = file("pw_group", kMode0640);
  const auto g = findings(ntrip(group));
  ASSERT_EQ(g.size(), 1u);
  EXPECT_EQ(g[0].rfind("W p.yaml:6:20: sources.rtcm3.password_file: '" + group +
                           "' is group-readable (mode 0640, group gid ",
                       0),
            0u)
      << g[0];
  // Not a secret: the same mode on the DDS XML is fine.
  EXPECT_TRUE(findings("outputs:\n  dds:\n    config_path: " + world + "\n").empty());
}

TEST_F(ConfigPathsTest, UnreadableFile) {
  const std::string locked = file("locked.xml", fs::perms::none);
  const std::string yaml = "outputs:\n  dds:\n    config_path: " + locked + "\n";
  const std::string expected_start =
      "E p.yaml:3:18: outputs.dds.config_path: '" + locked + "' is not readable by uid ";
  if (geteuid() != 0) {
    const auto f = findings(yaml);
    ASSERT_EQ(f.size(), 1u);
    EXPECT_EQ(f[0].rfind(expected_start, 0), 0u) << f[0];
    EXPECT_NE(f[0].find("mode 0000): Permission denied"), std::string::npos) << f[0];
    return;
  }
  // root reads anything: the check runs in a child as uid/gid 65534 (nobody) and sends back the
  // findings.
  int pipe_fd[2];
  ASSERT_EQ(pipe(pipe_fd), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    close(pipe_fd[0]);
    if (setgroups(0, nullptr) != 0 || setgid(65534) != 0 || setuid(65534) != 0) _exit(3);
    std::string text;
    for (const auto& f : findings(yaml)) text += f + "\n";
    if (write(pipe_fd[1], text.data(), text.size()) != static_cast<ssize_t>(text.size())) {
      _exit(4);
    }
    _exit(0);
  }
  close(pipe_fd[1]);
  std::string text;
  char buf[1024];
  for (ssize_t n; (n = read(pipe_fd[0], buf, sizeof(buf))) > 0;) {
    text.append(buf, static_cast<std::size_t>(n));
  }
  close(pipe_fd[0]);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  EXPECT_EQ(text.rfind(expected_start + "65534 (owner uid 0, mode 0000): Permission denied\n", 0),
            0u)
      << text;
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
}

TEST_F(ConfigPathsTest, WrongKindsDevicesAndOutputs) {
  EXPECT_EQ(findings("outputs:\n  dds:\n    config_path: " + dir_.string() + "\n"),
            std::vector<std::string>{"E p.yaml:3:18: outputs.dds.config_path: '" + dir_.string() +
                                     "' is a directory, not a file"});
  // A device that is missing is a warning (unplugged); a regular file is no device.
  const std::string missing = (dir_ / "ttyACM9").string();
  const std::string plain = file("ttyUSB9", kMode0644);
  EXPECT_EQ(findings("sources:\n  ubx:\n    enabled: true\n    device: " + missing +
                     "\n  xsens:\n    enabled: true\n    device: " + plain + "\n"),
            (std::vector<std::string>{
                "W p.yaml:4:13: sources.ubx.device: '" + missing +
                    "' does not exist (now; canyond fails at start-up unless it appears)",
                "E p.yaml:7:13: sources.xsens.device: '" + plain + "' is not a character device"}));
  // The default device when the file does not spell it: no line, "(default)".
  const auto d = findings("sources:\n  ubx:\n    enabled: true\n");
  if (!fs::exists("/dev/ttyACM0")) {
    EXPECT_EQ(d, std::vector<std::string>{"W p.yaml: sources.ubx.device: '/dev/ttyACM0' (default) "
                                          "does not exist (now; canyond fails at start-up unless "
                                          "it appears)"});
  }
  // Output files: the folder must exist.
  const std::string nowhere = (dir_ / "no_folder" / "out.jsonl").string();
  EXPECT_EQ(findings("outputs:\n  json:\n    enabled: true\n    path: " + nowhere + "\n"),
            std::vector<std::string>{"E p.yaml:4:11: outputs.json.path: '" + nowhere +
                                     "' is in a folder that does not exist (" +
                                     (dir_ / "no_folder").string() + ")"});
  // The candump log of outputs.can.sink candump likewise (nothing for the socket sink).
  const std::string can_log =
      "outputs:\n  can:\n    enabled: true\n    sink: candump\n"
      "    candump_path: ";
  EXPECT_EQ(findings(can_log + nowhere + "\n"),
            std::vector<std::string>{"E p.yaml:5:19: outputs.can.candump_path: '" + nowhere +
                                     "' is in a folder that does not exist (" +
                                     (dir_ / "no_folder").string() + ")"});
  EXPECT_TRUE(findings(can_log + (dir_ / "can.log").string() + "\n").empty());
  EXPECT_TRUE(
      findings("outputs:\n  can:\n    enabled: true\n    candump_path: " + nowhere + "\n").empty());
  EXPECT_TRUE(
      findings("outputs:\n  json:\n    enabled: true\n    path: " + (dir_ / "out.jsonl").string() +
               "\n  nmea:\n    enabled: true\n"
               "    target: file:" +
               (dir_ / "out.nmea").string() + "\n")
          .empty());
}

TEST_F(ConfigPathsTest, CanyondCheckConfigFailsOnAMissingPasswordFile) {
  const std::string canyond = std::string(CANYON_BIN_DIR) + "/canyond";
  const std::string missing = (dir_ / "ntrip.password").string();
  const fs::path cfg = dir_ / "c.yaml";
  std::ofstream(cfg) << ntrip(missing);
  const fs::path err = dir_ / "err.txt";
  const fs::path out = dir_ / "out.txt";
  EXPECT_EQ(run(canyond + " --check-config " + cfg.string() + " > " + out.string() + " 2> " +
                err.string()),
            2);
  std::ifstream in(err);
  const std::string message((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(message, "canyond: " + cfg.string() + ":6:20: sources.rtcm3.password_file: '" +
                         missing + "' does not exist\n");
  EXPECT_EQ(fs::file_size(out), 0u);  // no effective configuration for a failed check
  // With the file in place (0600) the same configuration passes and prints.
  file("ntrip.password", kMode0600);
  EXPECT_EQ(run(canyond + " --check-config " + cfg.string() + " > " + out.string() + " 2> " +
                err.string()),
            0);
  EXPECT_GT(fs::file_size(out), 0u);
  EXPECT_EQ(fs::file_size(err), 0u);
}

}  // namespace
}  // namespace canyon
