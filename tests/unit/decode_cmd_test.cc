// `canyon decode`: content detection, the UBX JSON back end with --type/--count, and the command.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/lib/decode.h"

namespace canyon {
namespace {

constexpr const char* kBlockzUbx =
    "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.ubx.gz";

// Every line of a stream from its current position (newline stripped).
std::vector<std::string> read_lines(std::FILE* f) {
  std::vector<std::string> lines;
  char buf[1 << 16];
  std::string pending;
  while (std::fgets(buf, sizeof(buf), f) != nullptr) {
    pending += buf;
    if (!pending.empty() && pending.back() == '\n') {
      pending.pop_back();
      lines.push_back(std::move(pending));
      pending.clear();
    }
  }
  return lines;
}

std::vector<std::string> lines_of(std::FILE* f) {
  std::rewind(f);
  return read_lines(f);
}

std::string type_of(const std::string& line) {
  if (line.rfind("{\"type\":\"", 0) != 0) return {};
  return line.substr(9, line.find('"', 9) - 9);
}

StreamFormat detect_file(const std::string& rel) {
  const Result<std::string> bytes = read_file(testing::shared_data(rel));
  EXPECT_TRUE(bytes.ok()) << rel;
  if (!bytes.ok()) return StreamFormat::kUnknown;
  const std::size_t n = std::min<std::size_t>(bytes->size(), 1 << 20);
  return detect_stream_format(std::as_bytes(std::span(bytes->data(), n)));
}

TEST(DecodeDetect, RecordedFilesAreRecognisedByContent) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  const std::map<std::string, StreamFormat> cases = {
      {kBlockzUbx, StreamFormat::kUbx},
      {"ubx_f9p_hk_polyu_2024/COM18___9600_240925_072456.ubx", StreamFormat::kUbx},
      {"ubx_small_fixtures/gpsd_ublox-neo-m8t.log", StreamFormat::kUbx},  // '#' header first
      {"ubx_small_fixtures/gpsd_ublox-zed-f9p_hpg1.11.log.gz", StreamFormat::kUbx},
      {"ubx_small_fixtures/pygpsdata-RXM.log", StreamFormat::kUbx},
      {"velodyne_pcap/sample_velodyne_vlp16_gps.pcap", StreamFormat::kPcap},
      {"velodyne_pcap/sample_velodyne_hdl32.pcap", StreamFormat::kPcap},
      {"xsens_mtdata2/einride_1_output.bin", StreamFormat::kXsens},
      {"ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.obs.gz",
       StreamFormat::kRinexObs},
      {"ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.nav",
       StreamFormat::kRinexNav},
      {"ubx_f9p_hk_polyu_2024/hksc269h.24f", StreamFormat::kRinexNav},
  };
  for (const auto& [rel, want] : cases) {
    if (!std::filesystem::exists(testing::shared_data(rel))) continue;
    EXPECT_STREQ(to_string(detect_file(rel)), to_string(want)) << rel;
  }
}

TEST(DecodeDetect, SyntheticStreams) {
  using namespace std::string_literals;  // the frames hold NUL bytes
  auto bytes = [](const std::string& s) { return std::as_bytes(std::span(s.data(), s.size())); };
  // NMEA 0183 example sentence (checksum as published) repeated: NMEA, not UBX.
  const std::string gga =
      "$GPGGA,092750.000,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,*76\r\n";
  EXPECT_EQ(detect_stream_format(bytes(gga + gga + gga)), StreamFormat::kNmea);
  // RTCM 10403 example message 1005 (CRC 0x360B98), twice.
  const std::string rtcm =
      "\xD3\x00\x13\x3E\xD7\xD3\x02\x02\x98\x0E\xDE\xEF\x34\xB4\xBD\x62\xAC\x09\x41\x98\x6F\x33"
      "\x36\x0B\x98"s;
  EXPECT_EQ(detect_stream_format(bytes(rtcm + rtcm)), StreamFormat::kRtcm3);
  // NMEA-heavy UBX: two MON-VER polls (manual checksum 0E 34) among many sentences.
  const std::string mon_ver_poll = "\xB5\x62\x0A\x04\x00\x00\x0E\x34"s;
  EXPECT_EQ(detect_stream_format(bytes(gga + gga + mon_ver_poll + gga + gga + mon_ver_poll)),
            StreamFormat::kUbx);
  EXPECT_EQ(detect_stream_format(bytes("plain text, no frames\n")), StreamFormat::kUnknown);
  EXPECT_EQ(detect_stream_format({}), StreamFormat::kUnknown);
}

// The blockz log's message counts (SOURCES.md: 186 RAWX epochs, 1880 SFRBX; one NAV-PVT and one
// GNGGA per epoch, the GGA counted with grep -a over the inflated log).
TEST(DecodeUbxJson, TypeFilterAndCount) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  const std::string path = testing::shared_data(kBlockzUbx);
  {
    std::FILE* f = std::tmpfile();
    DecodeOptions o;
    o.types = {"RXM-RAWX", "RXM-SFRBX", "NAV-PVT"};
    const Result<DecodeReport> r = decode_ubx_json(path, f, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    std::map<std::string, int> n;
    for (const std::string& l : lines_of(f)) ++n[type_of(l)];
    std::fclose(f);
    EXPECT_EQ(n.size(), 3u);
    EXPECT_EQ(n["RXM-RAWX"], 186);
    EXPECT_EQ(n["RXM-SFRBX"], 1880);
    EXPECT_EQ(n["NAV-PVT"], 186);
    EXPECT_EQ(r->bad_checksum, 0u);
  }
  {
    std::FILE* f = std::tmpfile();
    DecodeOptions o;
    o.types = {"NMEA"};
    o.max_messages = 5;
    ASSERT_TRUE(decode_ubx_json(path, f, o).ok());
    const std::vector<std::string> lines = lines_of(f);
    std::fclose(f);
    ASSERT_EQ(lines.size(), 5u);
    for (const std::string& l : lines) EXPECT_EQ(type_of(l), "NMEA") << l;
  }
  {
    // The first GNGGA of the log, as text: $GNGGA,020036.00,2218.34593,N,11410.82751,E,...
    std::FILE* f = std::tmpfile();
    DecodeOptions o;
    o.types = {"NMEA"};
    ASSERT_TRUE(decode_ubx_json(path, f, o).ok());
    int gga = 0;
    std::string first;
    for (const std::string& l : lines_of(f)) {
      if (l.find("\"sentence\":\"$GNGGA,") == std::string::npos) continue;
      if (gga++ == 0) first = l;
    }
    std::fclose(f);
    EXPECT_EQ(gga, 186);
    EXPECT_NE(first.find("$GNGGA,020036.00,2218.34593,N,11410.82751,E,1,12,1.37,8.2,M,-1.6,M,,*5E"),
              std::string::npos)
        << first;
  }
}

// The command itself, when the canyon binary is built next to the tests.
TEST(DecodeCommand, AutoDetectsAndFilters) {
  const std::string canyon = std::string(CANYON_BIN_DIR) + "/canyon";
  if (!std::filesystem::exists(canyon)) GTEST_SKIP() << canyon << " not built";
  CANYON_REQUIRE_SHARED("xsens_mtdata2/einride_1_output.bin");
  auto run = [](const std::string& cmd, int* rc) {
    std::FILE* p = ::popen(cmd.c_str(), "r");
    if (p == nullptr) return std::vector<std::string>{};
    std::vector<std::string> lines = read_lines(p);
    *rc = ::pclose(p);
    return lines;
  };
  int rc = -1;
  // einride_1_output.golden holds 100 messages.
  const auto x = run(canyon + " decode --quiet '" +
                         testing::shared_data("xsens_mtdata2/einride_1_output.bin") + "'",
                     &rc);
  EXPECT_EQ(rc, 0);
  ASSERT_EQ(x.size(), 100u);
  for (const std::string& l : x) EXPECT_EQ(type_of(l), "MTData2");
  if (std::filesystem::exists(testing::shared_data(kBlockzUbx))) {
    const auto u = run(canyon + " decode --quiet --type RXM-RAWX --count 2 '" +
                           testing::shared_data(kBlockzUbx) + "'",
                       &rc);
    EXPECT_EQ(rc, 0);
    ASSERT_EQ(u.size(), 2u);
    EXPECT_EQ(type_of(u[0]), "RXM-RAWX");
    EXPECT_NE(u[0].find("\"rcvTow\":"), std::string::npos);
    EXPECT_NE(u[0].find("\"prMes\":"), std::string::npos);
  }
  // A RINEX file is refused with exit code 2 and nothing on stdout.
  const auto r = run(canyon + " decode '" +
                         testing::shared_data(
                             "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.nav") +
                         "' 2>/dev/null",
                     &rc);
  EXPECT_TRUE(r.empty());
  EXPECT_EQ(WEXITSTATUS(rc), 2);
}

}  // namespace
}  // namespace canyon
