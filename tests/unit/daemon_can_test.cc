// CAN output: DBC reader, DBC-layout encoder vs. the generic DBC decoder and canmatrix, the
// SocketCAN writer through a SOCK_SEQPACKET socketpair, candump -L logs (and can-utils log2asc).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <numbers>
#include <sstream>
#include <string>

#include "core/geo/geodesy.h"
#include "daemon/can_candump.h"
#include "daemon/can_dbc.h"
#include "daemon/can_frames.h"
#include "daemon/can_publisher.h"
#include "daemon/can_socket.h"
#include "daemon/output_sinks.h"
#include "daemon/runtime/output.h"
#include "test_data.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = std::numbers::pi / 180.0;

std::string dbc_path() {
  return (fs::path(CANYON_TEST_DATA) / ".." / ".." / "config" / "canyon.dbc").string();
}

DbcDatabase load_canyon_dbc() {
  auto db = load_dbc(dbc_path());
  EXPECT_TRUE(db.ok()) << (db.ok() ? "" : db.error().message);
  return db.ok() ? std::move(db).value() : DbcDatabase{};
}

// A moving solution at a known place: Nagoya, 35.1 N 136.9 E, 50 m; ENU velocity (3, 4, -0.5)
// m/s, so heading atan2(3, 4) = 36.8699 deg and speed 5 m/s.
PositionSolution moving_solution() {
  PositionSolution s;
  s.t = GnssTime::from_week_tow(2320, 116400.25);
  s.status = SolutionStatus::kOk;
  const double lat = 35.1, lon = 136.9;
  s.ecef_m = geo::llh_to_ecef(Eigen::Vector3d(lat * kDeg, lon * kDeg, 50.0));
  const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(lat * kDeg, lon * kDeg);
  s.has_velocity = true;
  s.vel_ecef_m_s = r.transpose() * Eigen::Vector3d(3.0, 4.0, -0.5);
  s.cov_enu_m2 = Eigen::Vector3d(2.25, 4.0, 9.0).asDiagonal();  // sigmas 1.5, 2, 3 m
  // Horizontal velocity variance 0.04 + 0.05 -> sigma_speed sqrt(0.09) = 0.3 m/s.
  s.vel_cov_ecef_m2_s2 = r.transpose() * Eigen::Vector3d(0.04, 0.05, 0.2).asDiagonal() * r;
  s.hdop = 1.23;
  s.n_used = 17;
  return s;
}

std::map<std::string, double> decode_all(const DbcDatabase& db, const std::array<CanFrame, 6>& f) {
  std::map<std::string, double> v;
  for (const CanFrame& frame : f) {
    const DbcMessage* m = db.find(frame.id, frame.extended);
    EXPECT_NE(m, nullptr) << frame.id;
    if (m == nullptr) continue;
    for (const auto& s : decode_message(*m, frame.payload())) v[s.signal->name] = s.value;
  }
  return v;
}

TEST(CanDbc, CanyonDbcLayoutAsWritten) {
  const DbcDatabase db = load_canyon_dbc();
  ASSERT_EQ(db.messages.size(), 6u);
  const DbcMessage* pos = db.find(0x300, false);
  ASSERT_NE(pos, nullptr);
  EXPECT_EQ(pos->name, "CANYON_Position");
  EXPECT_EQ(pos->length, 8);
  const DbcSignal* lat = pos->find("Latitude");
  ASSERT_NE(lat, nullptr);
  EXPECT_EQ(lat->start_bit, 0);
  EXPECT_EQ(lat->length, 32);
  EXPECT_TRUE(lat->little_endian);
  EXPECT_TRUE(lat->is_signed);
  EXPECT_DOUBLE_EQ(lat->factor, 1e-7);
  EXPECT_EQ(lat->unit, "deg");
  const DbcSignal* mode = db.find("CANYON_Status")->find("Mode");
  ASSERT_NE(mode, nullptr);
  // The VAL_ table uses OutputMode's numbers.
  EXPECT_EQ(value_name(*mode, static_cast<int>(OutputMode::kCrWls)), "CR-WLS");
  EXPECT_EQ(value_name(*mode, static_cast<int>(OutputMode::kImuHold)), "IMU hold");
  EXPECT_EQ(value_name(*db.find("CANYON_Status")->find("FixType"), 5), "Predicted");
  // CANYON_Integrity's VAL_ tables use IntegrityStatus's and IntegrityMethod's numbers.
  const DbcMessage* integrity = db.find("CANYON_Integrity");
  ASSERT_NE(integrity, nullptr);
  EXPECT_EQ(
      value_name(*integrity->find("IntegrityStatus"), static_cast<int>(IntegrityStatus::kAlert)),
      "Alert");
  EXPECT_EQ(
      value_name(*integrity->find("PlMethod"), static_cast<int>(IntegrityMethod::kCovariance)),
      "Covariance");
}

TEST(CanDbc, IntelMotorolaSignedAndMultiplexedByHand) {
  const char* text =
      "VERSION \"\"\n\nNS_ :\n\tCM_\n\tVAL_\n\nBS_:\n\nBU_: A B\n\n"
      "BO_ 291 Test: 8 A\n"
      " SG_ IntelU16 : 0|16@1+ (1,0) [0|65535] \"\" B\n"
      " SG_ MotoU16 : 7|16@0+ (1,0) [0|65535] \"\" B\n"
      " SG_ IntelS8 : 16|8@1- (0.5,-1) [-65|62.5] \"V\" B\n"
      " SG_ MotoS12 : 31|12@0- (1,0) [-2048|2047] \"\" B\n\n"
      "BO_ 2566910206 Ext: 8 A\n"
      " SG_ Sel M : 0|8@1+ (1,0) [0|255] \"\" B\n"
      " SG_ A m0 : 8|16@1+ (1,0) [0|65535] \"\" B\n"
      " SG_ B m1 : 8|16@1+ (2,0) [0|131070] \"\" B\n\n"
      "CM_ SG_ 291 IntelU16 \"a comment; with a semicolon\nover two lines\";\n"
      "VAL_ 291 IntelS8 -2 \"minus two\" 0 \"zero\" ;\n";
  auto db = parse_dbc(text, "hand.dbc");
  ASSERT_TRUE(db.ok()) << db.error().message;
  const DbcMessage* m = db->find(291, false);
  ASSERT_NE(m, nullptr);
  ASSERT_EQ(m->signals.size(), 4u);
  // Bytes 12 34 FC A5 6x: Intel 16 at bit 0 = 0x3412; Motorola 16 from bit 7 = 0x1234.
  const std::uint8_t data[8] = {0x12, 0x34, 0xFC, 0xA5, 0x60, 0, 0, 0};
  EXPECT_EQ(*extract_raw(*m->find("IntelU16"), data), 0x3412);
  EXPECT_EQ(*extract_raw(*m->find("MotoU16"), data), 0x1234);
  // 0xFC signed = -4 -> -4 * 0.5 - 1 = -3.
  EXPECT_EQ(*extract_raw(*m->find("IntelS8"), data), -4);
  EXPECT_DOUBLE_EQ(*decode_signal(*m->find("IntelS8"), data), -3.0);
  // Motorola 12 bits from bit 31: byte 3 (A5) all 8 bits then byte 4's top 4 (6) = 0xA56,
  // negative as 12-bit two's complement: 0xA56 - 0x1000 = -1450.
  EXPECT_EQ(*extract_raw(*m->find("MotoS12"), data), -1450);
  // Too short a payload: no value rather than garbage.
  EXPECT_FALSE(extract_raw(*m->find("MotoS12"), std::span<const std::uint8_t>(data, 3)));

  const DbcMessage* ext = db->find(0x18FFF0FE, true);  // 2566910206 = 0x80000000 | 0x18FFF0FE
  ASSERT_NE(ext, nullptr);
  const std::uint8_t sel1[8] = {1, 0x10, 0x00};
  const auto decoded = decode_message(*ext, sel1);
  ASSERT_EQ(decoded.size(), 2u);  // Sel and B, not A
  EXPECT_EQ(decoded[1].signal->name, "B");
  EXPECT_DOUBLE_EQ(decoded[1].value, 32.0);
  EXPECT_EQ(value_name(*m->find("IntelS8"), -2), "minus two");
}

TEST(CanDbc, ErrorsNameTheLine) {
  auto r = parse_dbc("BO_ 100 M: 8 A\n SG_ S : 60|8@1+ (1,0) [0|1] \"\" B\n", "x.dbc");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message.rfind("x.dbc:2: SG_ S: bits beyond the 8-byte message M", 0), 0u)
      << r.error().message;
  r = parse_dbc("BO_ 4095 M: 8 A\n", "x.dbc");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("x.dbc:1: BO_ M: id 4095"), std::string::npos);
  r = parse_dbc("BO_ 100 M: 8 A\n SG_ S : 0|8@2+ (1,0) [0|1] \"\" B\n", "x.dbc");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("byte order"), std::string::npos);
  r = parse_dbc("CM_ \"never closed;\n", "x.dbc");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("x.dbc:1: CM_: missing ';'"), std::string::npos);
}

// A prediction between epochs is sent with the mode of the rung it extrapolates and the
// Predicted flag (CAN used to say "IMU hold" for every prediction of a CR-WLS fix).
TEST(CanFrames, PredictionsCarryTheRungModeAndThePredictedFlag) {
  const DbcDatabase db = load_canyon_dbc();
  struct Case {
    runtime::OutputKind kind;
    std::string_view step_name, mode_step;
    bool used_imu;
    OutputMode mode;
  };
  const Case cases[] = {
      {runtime::OutputKind::kPredicted, "predicted", "cr-wls", true, OutputMode::kCrWls},
      {runtime::OutputKind::kPredicted, "predicted", "wls", false, OutputMode::kWls},
      {runtime::OutputKind::kPredicted, "predicted", "rtk", true, OutputMode::kRtk},
      {runtime::OutputKind::kPredicted, "predicted", "hold", true, OutputMode::kImuHold},
      {runtime::OutputKind::kPredicted, "predicted", "hold", false, OutputMode::kMotionHold},
      {runtime::OutputKind::kHold, "hold", "hold", true, OutputMode::kImuHold},
      {runtime::OutputKind::kFix, "cr-wls", "cr-wls", false, OutputMode::kCrWls},
  };
  for (const Case& c : cases) {
    runtime::PublishedSolution p;
    p.kind = c.kind;
    p.predicted = c.kind != runtime::OutputKind::kFix;
    p.step_name = c.step_name;
    p.mode_step = c.mode_step;
    p.used_imu = c.used_imu;
    p.solution = moving_solution();
    const OutputMeta meta = output_meta(p);
    EXPECT_EQ(meta.mode, c.mode) << c.mode_step;
    auto v = decode_all(
        db, encode_can_frames(to_can_solution(p.solution, meta, 1), CanFrameIds{}, false));
    EXPECT_EQ(v["Mode"], static_cast<int>(c.mode)) << c.mode_step;
    EXPECT_EQ(v["Predicted"], p.predicted ? 1 : 0) << c.mode_step;
    EXPECT_EQ(v["FixType"], p.predicted ? 5 : 1) << c.mode_step;
  }
}

TEST(CanFrames, DecodedWithTheDbcEqualsTheSolutionWithinResolution) {
  const DbcDatabase db = load_canyon_dbc();
  const PositionSolution sol = moving_solution();
  OutputMeta meta;
  meta.mode = OutputMode::kWls;
  meta.sats_tracked = 21;
  const auto frames = encode_can_frames(to_can_solution(sol, meta, 7), CanFrameIds{}, false);
  auto v = decode_all(db, frames);
  // Half the DBC resolution (rounding), plus the geodesy round trip (far below 1e-9 deg).
  EXPECT_NEAR(v["Latitude"], 35.1, 0.5e-7 + 1e-10);
  EXPECT_NEAR(v["Longitude"], 136.9, 0.5e-7 + 1e-10);
  EXPECT_NEAR(v["HeightEllipsoid"], 50.0, 0.0005 + 1e-6);
  EXPECT_NEAR(v["TimeOfWeek"], 116400.25, 0.0005);
  EXPECT_NEAR(v["VelocityEast"], 3.0, 0.005 + 1e-9);
  EXPECT_NEAR(v["VelocityNorth"], 4.0, 0.005 + 1e-9);
  EXPECT_NEAR(v["VelocityUp"], -0.5, 0.005 + 1e-9);
  EXPECT_NEAR(v["Heading"], std::atan2(3.0, 4.0) / kDeg, 0.005);
  EXPECT_NEAR(v["SigmaEast"], 1.5, 0.005);
  EXPECT_NEAR(v["SigmaNorth"], 2.0, 0.005);
  EXPECT_NEAR(v["SigmaUp"], 3.0, 0.005);
  EXPECT_NEAR(v["SigmaSpeed"], 0.3, 0.0005 + 1e-9);
  EXPECT_EQ(v["FixType"], 1);  // SPP
  EXPECT_EQ(v["Mode"], 2);     // WLS
  EXPECT_EQ(v["SolutionStatus"], 0);
  EXPECT_EQ(v["SatsUsed"], 17);
  EXPECT_EQ(v["SatsTracked"], 21);
  EXPECT_EQ(v["GpsWeek"], 2320);
  EXPECT_NEAR(v["Hdop"], 1.2, 1e-9);  // 1.23 at 0.1 resolution
  EXPECT_EQ(v["AliveCounter"], 7);
  EXPECT_EQ(v["PositionValid"], 1);
  EXPECT_EQ(v["VelocityValid"], 1);
  EXPECT_EQ(v["HeadingValid"], 1);
  EXPECT_EQ(v["Predicted"], 0);
}

TEST(CanFrames, IntegrityFrameCarriesProtectionLevelsAndTheAlert) {
  const DbcDatabase db = load_canyon_dbc();
  OutputMeta meta;
  meta.mode = OutputMode::kCrWls;
  meta.integrity.status = IntegrityStatus::kAlert;
  meta.integrity.method = IntegrityMethod::kSolutionSeparation;
  meta.integrity.hpl_m = 14.237;
  meta.integrity.vpl_m = 700.0;  // beyond the signal range: saturates
  auto v = decode_all(
      db, encode_can_frames(to_can_solution(moving_solution(), meta, 0), CanFrameIds{}, false));
  EXPECT_NEAR(v["Hpl"], 14.24, 1e-9);
  EXPECT_NEAR(v["Vpl"], 655.35, 1e-9);
  EXPECT_EQ(v["IntegrityStatus"], 2);  // VAL_: Alert
  EXPECT_EQ(v["PlMethod"], 1);         // solution separation
  EXPECT_EQ(v["ProtectionValid"], 1);
  meta.integrity = IntegrityInfo{};
  v = decode_all(
      db, encode_can_frames(to_can_solution(moving_solution(), meta, 0), CanFrameIds{}, false));
  EXPECT_EQ(v["ProtectionValid"], 0);
  EXPECT_EQ(v["Hpl"], 0.0);
  EXPECT_EQ(v["IntegrityStatus"], 0);
}

TEST(CanFrames, NoFixClearsValidityAndSaturatesOutOfRange) {
  const DbcDatabase db = load_canyon_dbc();
  PositionSolution none = moving_solution();
  none.status = SolutionStatus::kTooFewSignals;
  none.ecef_m = Eigen::Vector3d::Constant(std::nan(""));
  auto v = decode_all(db, encode_can_frames(to_can_solution(none, {}, 0), CanFrameIds{}, false));
  EXPECT_EQ(v["PositionValid"], 0);
  EXPECT_EQ(v["VelocityValid"], 0);
  EXPECT_EQ(v["Latitude"], 0);
  EXPECT_EQ(v["SigmaEast"], 0);
  EXPECT_EQ(v["FixType"], 0);
  EXPECT_EQ(v["SolutionStatus"], 2);  // too few signals

  CanSolution big;
  big.height_m = 30000;       // above the 20000 m range
  big.vel_east_m_s = -400;    // below -327.68
  big.sigma_up_m = 1e6;       // above 655.35
  big.heading_deg = 359.999;  // rounds past the 359.99 maximum
  big.hdop = 99;
  v = decode_all(db, encode_can_frames(big, CanFrameIds{}, false));
  EXPECT_NEAR(v["HeightEllipsoid"], 20000, 1e-6);
  EXPECT_NEAR(v["VelocityEast"], -327.68, 1e-9);
  EXPECT_NEAR(v["SigmaUp"], 655.35, 1e-9);
  EXPECT_NEAR(v["Heading"], 359.99, 1e-9);
  EXPECT_NEAR(v["Hdop"], 25.5, 1e-9);

  // Standing still: heading is not valid.
  PositionSolution still = moving_solution();
  still.vel_ecef_m_s.setZero();
  v = decode_all(db, encode_can_frames(to_can_solution(still, {}, 0), CanFrameIds{}, false));
  EXPECT_EQ(v["VelocityValid"], 1);
  EXPECT_EQ(v["HeadingValid"], 0);
}

TEST(CanSocket, WireImagesMatchLinuxCanStructs) {
  CanFrame f;
  f.id = 0x18FF0001;
  f.extended = true;
  f.len = 3;
  f.data[0] = 0xAA;
  f.data[1] = 0xBB;
  f.data[2] = 0xCC;
  std::uint8_t buf[72];
  // struct can_frame: can_id (u32, host order, CAN_EFF_FLAG 0x80000000), can_dlc, 3 pad, data[8].
  ASSERT_EQ(to_wire(f, buf), 16u);
  std::uint32_t id = 0;
  std::memcpy(&id, buf, 4);
  EXPECT_EQ(id, 0x98FF0001u);
  EXPECT_EQ(buf[4], 3);
  EXPECT_EQ(buf[8], 0xAA);
  EXPECT_EQ(buf[10], 0xCC);
  CanFrame back;
  ASSERT_TRUE(from_wire({buf, 16}, &back));
  EXPECT_EQ(back, f);
  // struct canfd_frame: 72 bytes, len at 4, flags at 5.
  f.fd = true;
  f.fd_flags = 1;
  f.len = 12;
  ASSERT_EQ(to_wire(f, buf), 72u);
  EXPECT_EQ(buf[4], 12);
  EXPECT_EQ(buf[5], 1);
  ASSERT_TRUE(from_wire({buf, 72}, &back));
  EXPECT_EQ(back, f);
  EXPECT_FALSE(from_wire({buf, 20}, &back));
}

TEST(CanSocket, PublisherThroughSeqpacketSocketpairAtItsRate) {
  auto pair = make_can_socketpair(false);
  ASSERT_TRUE(pair.ok()) << pair.error().message;
  auto& [tx, rx] = *pair;
  CanOutputOptions o;
  o.rate_hz = 10;
  CanPublisher pub(o, tx.get());
  const PositionSolution sol = moving_solution();
  OutputMeta meta;
  meta.mode = OutputMode::kWls;
  const std::int64_t ms = 1'000'000;
  EXPECT_EQ(pub.publish(sol, meta, 1000 * ms), 6);
  EXPECT_EQ(pub.publish(sol, meta, 1050 * ms), 0);  // within the 100 ms cycle
  EXPECT_EQ(pub.publish(sol, meta, 1100 * ms), 6);
  EXPECT_EQ(pub.cycles(), 2u);
  EXPECT_EQ(pub.send_errors(), 0u);

  const DbcDatabase db = load_canyon_dbc();
  const auto expected0 = encode_can_frames(to_can_solution(sol, meta, 0), CanFrameIds{}, false);
  const auto expected1 = encode_can_frames(to_can_solution(sol, meta, 1), CanFrameIds{}, false);
  for (int i = 0; i < 12; ++i) {
    CanFrame f;
    ASSERT_EQ(rx->receive(&f, 1000), ReadStatus::kData) << i;
    EXPECT_EQ(f, (i < 6 ? expected0 : expected1)[i % 6]) << i;
  }
  CanFrame none;
  EXPECT_EQ(rx->receive(&none, 10), ReadStatus::kTimeout);

  // A classic socket refuses FD frames; an FD one carries 72-byte images.
  CanFrame fd_frame = expected0[0];
  fd_frame.fd = true;
  EXPECT_FALSE(tx->send(fd_frame).ok());
  auto fd_pair = make_can_socketpair(true);
  ASSERT_TRUE(fd_pair.ok());
  ASSERT_TRUE(fd_pair->first->send(fd_frame).ok());
  CanFrame got;
  ASSERT_EQ(fd_pair->second->receive(&got, 1000), ReadStatus::kData);
  EXPECT_EQ(got, fd_frame);
}

TEST(CanSocket, RealSocketCanReportsMissingInterface) {
  // No CAN on this machine (and vcan cannot be created): open() must fail with a reason.
  auto s = SocketCan::open("canyon_nope0", false);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("canyon_nope0"), std::string::npos) << s.error().message;
}

// A control byte in the interface name (the fuzzer's NUL) is refused, not written back as a
// shorter name: every line the reader accepts formats and reads back to the same record (the
// fuzz target's property, replayed here on its regression input).
TEST(Candump, InterfaceNamesArePrintableAndEveryAcceptedLineRoundTrips) {
  using namespace std::string_literals;
  EXPECT_FALSE(parse_candump_line("(0000000001.000000) ca\0n0 123#00"s).ok());
  EXPECT_FALSE(parse_candump_line("(0000000001.000000) can\t0 123#00").ok());
  EXPECT_TRUE(parse_candump_line("(0000000001.000000) vcan0 123#00").ok());
  std::ifstream in(std::string(CANYON_TEST_DATA) +
                       "/../fuzz/corpus/can_candump_fuzz/regression-nul-in-interface",
                   std::ios::binary);
  ASSERT_TRUE(in.good());
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  int accepted = 0;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string::npos) eol = text.size();
    const auto rec = parse_candump_line(std::string_view(text).substr(pos, eol - pos));
    if (rec.ok()) {
      ++accepted;
      const std::string line = format_candump_line(rec.value());
      const auto again = parse_candump_line(line);
      ASSERT_TRUE(again.ok()) << line;
      EXPECT_TRUE(again.value() == rec.value()) << line;
      EXPECT_EQ(format_candump_line(again.value()), line);
    }
    pos = eol + 1;
  }
  EXPECT_GE(accepted, 2);
}

TEST(Candump, ParsesCanUtilsLinesAndFormatsThemBack) {
  // Lines in can-utils' candump -L format (lib.c sprint_canframe).
  const char* lines[] = {
      "(1436509052.249713) vcan0 044#2A366C2BBA",
      "(1436509052.449847) vcan0 0F6#7ADFE07BD2",
      "(0000000001.000001) can1 12345678#R",
      "(0000000002.000000) can0 123#R4",
      "(0000000003.500000) can0 7FF##1DEADBEEF00112233",
      "(0000000004.000000) can0 20000004#0000000000000000",
  };
  for (const char* l : lines) {
    const auto r = parse_candump_line(l);
    ASSERT_TRUE(r.ok()) << l << ": " << r.error().message;
    EXPECT_EQ(format_candump_line(*r), l);
  }
  const auto a = parse_candump_line(lines[0]);
  EXPECT_EQ(a->time_us, 1436509052249713);
  EXPECT_EQ(a->interface, "vcan0");
  EXPECT_EQ(a->frame.id, 0x044u);
  EXPECT_EQ(a->frame.len, 5);
  EXPECT_EQ(a->frame.data[4], 0xBA);
  const auto ext = parse_candump_line(lines[2]);
  EXPECT_TRUE(ext->frame.extended);
  EXPECT_TRUE(ext->frame.rtr);
  EXPECT_EQ(ext->frame.id, 0x12345678u);
  const auto fd = parse_candump_line(lines[4]);
  EXPECT_TRUE(fd->frame.fd);
  EXPECT_EQ(fd->frame.fd_flags, 1);
  EXPECT_EQ(fd->frame.len, 8);
  EXPECT_TRUE(parse_candump_line(lines[5])->frame.error_frame);
  // Accepted on input, normalised on output: lower-case hex and '.' separators (cansend).
  EXPECT_EQ(format_candump_line(*parse_candump_line("(0000000001.000000) can0 1ab#de.ad")),
            "(0000000001.000000) can0 1AB#DEAD");
  for (const char* bad : {"", "(1.5) can0 123#00", "(0000000001.000000) can0 800#00",
                          "(0000000001.000000) can0 123#0", "(0000000001.000000) can0 12#00",
                          "(0000000001.000000) can0 123#000102030405060708",
                          "(0000000001.000000) can0 123##1000102030405060708"}) {
    EXPECT_FALSE(parse_candump_line(bad).ok()) << bad;
  }
}

std::string run_capture(const std::string& cmd, int* rc) {
  std::string out;
  std::FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) {
    *rc = -1;
    return out;
  }
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  const int status = pclose(p);
  *rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

class CandumpLog : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("canyon_can_" + std::to_string(getpid()));
    fs::create_directories(dir_);
    log_ = dir_ / "canyon.log";
    // Frames as the publisher sent them, captured from the socketpair and logged candump-style.
    auto pair = make_can_socketpair(false);
    ASSERT_TRUE(pair.ok());
    CanOutputOptions o;
    CanPublisher pub(o, pair->first.get());
    OutputMeta meta;
    meta.mode = OutputMode::kWls;
    meta.integrity.status = IntegrityStatus::kOk;
    meta.integrity.method = IntegrityMethod::kSolutionSeparation;
    meta.integrity.hpl_m = 8.25;
    meta.integrity.vpl_m = 12.5;
    std::ofstream out(log_);
    for (int cycle = 0; cycle < 3; ++cycle) {
      PositionSolution s = moving_solution();
      s.t = s.t.plus_s(0.1 * cycle);
      const std::int64_t t_ns = 1'700'000'000'000'000'000 + cycle * 100'000'000LL;
      ASSERT_EQ(pub.publish(s, meta, t_ns), 6);
      for (int i = 0; i < 6; ++i) {
        CandumpRecord rec;
        rec.interface = "can0";
        rec.time_us = t_ns / 1000 + i;
        ASSERT_EQ(pair->second->receive(&rec.frame, 1000), ReadStatus::kData);
        records_.push_back(rec);
        out << format_candump_line(rec) << "\n";
      }
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_, log_;
  std::vector<CandumpRecord> records_;
};

TEST_F(CandumpLog, RoundTripsThroughOurReader) {
  std::ifstream in(log_);
  std::string line;
  std::size_t i = 0;
  while (std::getline(in, line)) {
    const auto r = parse_candump_line(line);
    ASSERT_TRUE(r.ok()) << r.error().message;
    ASSERT_LT(i, records_.size());
    EXPECT_EQ(*r, records_[i]) << line;
    ++i;
  }
  EXPECT_EQ(i, 18u);
}

TEST_F(CandumpLog, CanUtilsLog2ascReadsOurLog) {
  if (!fs::exists("/usr/bin/log2asc")) GTEST_SKIP() << "can-utils log2asc not installed";
  int rc = 0;
  const std::string asc = run_capture("/usr/bin/log2asc -I " + log_.string() + " can0", &rc);
  ASSERT_EQ(rc, 0) << asc;
  // ASC lines: "<time> <channel> <id> Rx d <dlc> <bytes>"; log2asc parsed every frame.
  std::istringstream lines(asc);
  std::string l;
  int frames = 0;
  while (std::getline(lines, l)) {
    if (l.find(" Rx ") == std::string::npos) continue;
    ++frames;
    std::istringstream f(l);
    double t;
    int channel;
    std::string id, dir, d;
    int dlc;
    f >> t >> channel >> id >> dir >> d >> dlc;
    EXPECT_EQ(dlc, 8) << l;
    char want[8];
    std::snprintf(want, sizeof(want), "%X", records_[frames - 1].frame.id);
    EXPECT_EQ(id, want) << l;
    for (int b = 0; b < 8; ++b) {
      unsigned byte = 0;
      f >> std::hex >> byte;
      EXPECT_EQ(byte, records_[frames - 1].frame.data[b]) << l;
    }
  }
  EXPECT_EQ(frames, 18);
}

TEST_F(CandumpLog, CanmatrixDecodesOurFramesWithCanyonDbc) {
  // canmatrix (Debian python3-canmatrix) is an independent DBC reader and signal decoder.
  int rc = 0;
  run_capture("/usr/bin/python3 -c 'import canmatrix.formats' 2>/dev/null", &rc);
  if (rc != 0)
    GTEST_SKIP() << "python3-canmatrix not installed (apt-get install python3-canmatrix)";
  const fs::path script = dir_ / "decode.py";
  std::ofstream(script) << R"(import sys, canmatrix, canmatrix.formats
db = list(canmatrix.formats.loadp(sys.argv[1]).values())[0]
for line in open(sys.argv[2]):
    frame_text = line.split()[2]
    can_id, data = frame_text.split('#')
    frame = db.frame_by_id(canmatrix.ArbitrationId(int(can_id, 16)))
    for name, sig in frame.decode(bytearray.fromhex(data)).items():
        print(frame.name, name, float(sig.phys_value))
)";
  const std::string out = run_capture("/usr/bin/python3 " + script.string() + " " + dbc_path() +
                                          " " + log_.string() + " 2>/dev/null",
                                      &rc);
  ASSERT_EQ(rc, 0) << out;
  std::map<std::string, std::vector<double>> values;
  std::istringstream lines(out);
  std::string frame, name;
  double v;
  while (lines >> frame >> name >> v) values[name].push_back(v);
  ASSERT_EQ(values["Latitude"].size(), 3u) << out;
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(values["Latitude"][c], 35.1, 0.5e-7 + 1e-10);
    EXPECT_NEAR(values["Longitude"][c], 136.9, 0.5e-7 + 1e-10);
    EXPECT_NEAR(values["HeightEllipsoid"][c], 50.0, 0.0005 + 1e-6);
    EXPECT_NEAR(values["TimeOfWeek"][c], 116400.25 + 0.1 * c, 0.0005 + 1e-9);
    EXPECT_NEAR(values["VelocityUp"][c], -0.5, 0.005 + 1e-9);
    EXPECT_NEAR(values["Heading"][c], 36.8699, 0.005 + 1e-4);
    EXPECT_NEAR(values["SigmaNorth"][c], 2.0, 0.005);
    EXPECT_EQ(values["Mode"][c], 2);
    EXPECT_EQ(values["AliveCounter"][c], c);
    EXPECT_EQ(values["PositionValid"][c], 1);
    EXPECT_NEAR(values["Hpl"][c], 8.25, 1e-9);
    EXPECT_NEAR(values["Vpl"][c], 12.5, 1e-9);
    EXPECT_EQ(values["IntegrityStatus"][c], 1);
  }
}

TEST_F(CandumpLog, CandumpDecodeCommandPrintsPhysicalValues) {
  int rc = 0;
  const std::string out = run_capture(std::string(CANYON_BIN_DIR) + "/canyon candump-decode " +
                                          log_.string() + " --dbc " + dbc_path() + " 2>/dev/null",
                                      &rc);
  ASSERT_EQ(rc, 0) << out;
  std::istringstream lines(out);
  std::string l;
  int n = 0;
  while (std::getline(lines, l)) {
    ++n;
    if (n == 1) {
      EXPECT_NE(l.find("\"message\":\"CANYON_Position\""), std::string::npos) << l;
      const auto p = l.find("\"Latitude\":");
      ASSERT_NE(p, std::string::npos) << l;
      EXPECT_NEAR(std::strtod(l.c_str() + p + 11, nullptr), 35.1, 0.5e-7 + 1e-10) << l;
    }
    if (n == 5) {
      EXPECT_NE(l.find("\"Mode\":{\"value\":2,\"name\":\"WLS\"}"), std::string::npos) << l;
    }
    if (n == 6) {
      EXPECT_NE(l.find("\"IntegrityStatus\":{\"value\":1,\"name\":\"OK\"}"), std::string::npos)
          << l;
    }
  }
  EXPECT_EQ(n, 18);
  // A bad line is reported with its line number and makes the exit status non-zero.
  std::ofstream(log_, std::ios::app) << "garbage\n";
  const std::string err =
      run_capture(std::string(CANYON_BIN_DIR) + "/canyon candump-decode " + log_.string() +
                      " --dbc " + dbc_path() + " 2>&1 >/dev/null",
                  &rc);
  EXPECT_NE(rc, 0);
  EXPECT_NE(err.find(":19: candump line column 1"), std::string::npos) << err;
}

}  // namespace
}  // namespace canyon
