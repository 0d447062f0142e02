// RINEX observation/navigation readers against the shared recorded files and their quirks.
#include "core/gnss/rinex.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "drivers/io/file_reader.h"
#include "test_data.h"

namespace canyon {
namespace {

using ::canyon::testing::shared_data;

std::string load(const std::string& rel) {
  auto text = read_file(shared_data(rel));
  EXPECT_TRUE(text.ok()) << rel;
  return text.ok() ? text.value() : std::string();
}

// The file's lines, "\r" removed: the tests' own, independent view of the text.
std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    out.push_back(line);
    start = end + 1;
  }
  return out;
}

std::size_t header_end(const std::vector<std::string>& lines) {
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].find("END OF HEADER") != std::string::npos) return i;
  }
  return lines.size();
}

// A Fortran D/E number read with the C library, as a cross-check of the reader's own parser.
double number(const std::string& line, std::size_t start, std::size_t width) {
  std::string s = line.substr(start, width);
  std::replace(s.begin(), s.end(), 'D', 'E');
  return std::stod(s);
}

int integer(const std::string& line, std::size_t start, std::size_t width) {
  return std::stoi(line.substr(start, width));
}

// Epoch time of a RINEX 3 '>' line decoded in the test (GPST files).
GnssTime v3_epoch_time(const std::string& l) {
  CalendarTime cal{integer(l, 2, 4),  integer(l, 7, 2),  integer(l, 10, 2),
                   integer(l, 13, 2), integer(l, 16, 2), 0.0};
  const std::string sec = l.substr(19, 10);  // "33.9970000"
  const std::size_t dot = sec.find('.');
  cal.second = std::stoi(sec.substr(0, dot));
  std::string frac = sec.substr(dot + 1);
  frac.resize(9, '0');
  GnssTime t = from_calendar(cal, TimeSystem::kGpst);
  t.ns += std::stoll(frac);
  return t;
}

const SignalObs* find_signal(const SatObs& s, std::string_view code) {
  for (int i = 0; i < s.n_signals; ++i) {
    if (s.signals[i].code_view() == code) return &s.signals[i];
  }
  return nullptr;
}

const SatObs* find_sat(const ObsEpoch& e, std::string_view id) {
  for (const SatObs& s : e.sats) {
    if (s.sat.to_string() == id) return &s;
  }
  return nullptr;
}

// Error messages must point at the file and a line: "<name>:<line>: reason".
void expect_located(const Error& e, const std::string& name) {
  const std::string prefix = name + ":";
  ASSERT_EQ(e.message.rfind(prefix, 0), 0u) << e.message;
  std::size_t i = prefix.size();
  std::size_t digits = 0;
  while (i < e.message.size() && std::isdigit(static_cast<unsigned char>(e.message[i]))) {
    ++i;
    ++digits;
  }
  EXPECT_GT(digits, 0u) << e.message;
  EXPECT_EQ(e.message.substr(i, 2), ": ") << e.message;
}

bool is_obs_text(const std::string& text) {
  const std::string first = text.substr(0, text.find('\n'));
  return first.find("COMPACT RINEX") != std::string::npos ||
         (first.size() > 20 && first[20] == 'O');
}

// Record-start lines of a nav file (first three columns not blank) after the header.
int count_nav_records(const std::string& text, char system_letter = 0) {
  const auto lines = lines_of(text);
  int n = 0;
  for (std::size_t i = header_end(lines) + 1; i < lines.size(); ++i) {
    const std::string& l = lines[i];
    if (l.size() < 3 || l.substr(0, 3) == "   ") continue;
    if (system_letter == 0 || l[0] == system_letter) ++n;
  }
  return n;
}

TEST(RinexEdgeCases, EveryFileParsesOrFailsWithFileAndLine) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases");
  int files = 0;
  std::vector<std::string> failed;
  for (const auto& entry : std::filesystem::directory_iterator(shared_data("rinex_edge_cases"))) {
    const std::string name = entry.path().filename().string();
    auto text = read_file(entry.path().string());
    ASSERT_TRUE(text.ok()) << name;
    ++files;
    if (is_obs_text(*text)) {
      auto r = parse_rinex_obs(*text, name);
      if (!r.ok()) {
        expect_located(r.error(), name);
        failed.push_back(name);
      }
    } else {
      auto r = parse_rinex_nav(*text, name);
      if (!r.ok()) {
        expect_located(r.error(), name);
        failed.push_back(name);
      }
    }
  }
  EXPECT_EQ(files, 24);
  std::sort(failed.begin(), failed.end());
  // Only the Hatanaka file is refused (the one with a broken epoch time, "0 .0000000", is read
  // past that epoch: RinexEdgeCases.HatanakaAndBadTimeMessages).
  EXPECT_EQ(failed, (std::vector<std::string>{"P43300USA_R_20190012056_17M_15S_MO.crx"}));
}

TEST(RinexEdgeCases, HatanakaAndBadTimeMessages) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases");
  const std::string crx = "P43300USA_R_20190012056_17M_15S_MO.crx";
  auto r = parse_rinex_obs(load("rinex_edge_cases/" + crx), crx);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message,
            crx + ":1: Hatanaka-compressed (CRINEX) file; decompress it with crx2rnx first");
  auto n = parse_rinex_nav(load("rinex_edge_cases/" + crx), crx);
  ASSERT_FALSE(n.ok());
  EXPECT_NE(n.error().message.find("crx2rnx"), std::string::npos);
  // A RINEX 2 epoch line with a broken time: counted, its records skipped up to the next epoch
  // line, which is read.
  auto bad = parse_rinex_obs(load("rinex_edge_cases/badtime.10o"), "badtime.10o");
  ASSERT_TRUE(bad.ok()) << bad.error().message;
  EXPECT_EQ(bad->damage.count(RinexObsDamage::kBadEpochLine), 1u);
  EXPECT_EQ(bad->damage.total(), 1u);
  ASSERT_FALSE(bad->warnings.empty());
  EXPECT_EQ(bad->warnings.front().rfind("badtime.10o:5: unreadable epoch line", 0), 0u)
      << bad->warnings.front();
  ASSERT_EQ(bad->epochs.size(), 1u);
  EXPECT_EQ(bad->epochs[0].t, from_calendar({2010, 3, 5, 0, 1, 0.0}, TimeSystem::kGpst));
  ASSERT_EQ(bad->epochs[0].sats.size(), 1u);
  EXPECT_EQ(bad->epochs[0].sats[0].sat.to_string(), "G13");
}

TEST(RinexEdgeCases, Minimal2MapsRinex2Codes) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/minimal2.10o");
  auto r = parse_rinex_obs(load("rinex_edge_cases/minimal2.10o"), "minimal2.10o");
  ASSERT_TRUE(r.ok()) << r.error().message;
  const RinexObsHeader& h = r->header;
  EXPECT_DOUBLE_EQ(h.version, 2.11);
  // "L1 L2 P1 P2 C1 S1 S2": GPS P-code is W-tracked, phase joins the code of its band.
  EXPECT_EQ(h.obs_types['G'],
            (std::vector<std::string>{"L1C", "L2W", "C1W", "C2W", "C1C", "S1C", "S2W"}));
  EXPECT_EQ(h.obs_types['R'],
            (std::vector<std::string>{"L1C", "L2P", "C1P", "C2P", "C1C", "S1C", "S2P"}));
  ASSERT_EQ(r->epochs.size(), 1u);
  const ObsEpoch& e = r->epochs[0];
  EXPECT_EQ(e.t, from_calendar({2010, 3, 5, 0, 0, 30.0}, TimeSystem::kGpst));
  ASSERT_EQ(e.sats.size(), 8u);
  // " 130321269.80108 101549030.34908  24799319.672 9  24799319.752 9  24799318.768 7"
  // "        62.000          80.000"
  const SatObs& g13 = e.sats[0];
  EXPECT_EQ(g13.sat.to_string(), "G13");
  const SignalObs* l1 = find_signal(g13, "1C");
  const SignalObs* p1 = find_signal(g13, "1W");
  const SignalObs* l2 = find_signal(g13, "2W");
  ASSERT_TRUE(l1 && p1 && l2);
  EXPECT_DOUBLE_EQ(l1->carrier_cycles, 130321269.801);
  EXPECT_EQ(l1->lli, 0);
  EXPECT_DOUBLE_EQ(l1->pseudorange_m, 24799318.768);
  EXPECT_DOUBLE_EQ(l1->cn0_dbhz, 62.0);
  EXPECT_DOUBLE_EQ(p1->pseudorange_m, 24799319.672);
  EXPECT_TRUE(std::isnan(p1->carrier_cycles));
  EXPECT_DOUBLE_EQ(l2->pseudorange_m, 24799319.752);
  EXPECT_DOUBLE_EQ(l2->carrier_cycles, 101549030.349);
  EXPECT_DOUBLE_EQ(l2->cn0_dbhz, 80.0);
  EXPECT_TRUE(std::isnan(l2->doppler_hz));
  // " 129262004.57708 ... 24597748.629 7" / "        47.000": GLONASS L1 + C1 only.
  const SatObs& r19 = e.sats[1];
  EXPECT_EQ(r19.sat.to_string(), "R19");
  ASSERT_EQ(r19.n_signals, 1);
  EXPECT_EQ(r19.signals[0].code_view(), "1C");
  EXPECT_DOUBLE_EQ(r19.signals[0].carrier_cycles, 129262004.577);
  EXPECT_DOUBLE_EQ(r19.signals[0].pseudorange_m, 24597748.629);
  EXPECT_DOUBLE_EQ(r19.signals[0].cn0_dbhz, 47.0);
}

TEST(RinexEdgeCases, JunkEpochLineIsSkippedWithWarning) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/junk_time_obs3.10o");
  auto r = parse_rinex_obs(load("rinex_edge_cases/junk_time_obs3.10o"), "junk_time_obs3.10o");
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->epochs.size(), 2u);
  EXPECT_EQ(r->epochs[1].t, from_calendar({2010, 3, 5, 0, 1, 30.0}, TimeSystem::kGpst));
  ASSERT_EQ(r->warnings.size(), 1u);
  EXPECT_EQ(r->warnings[0].rfind("junk_time_obs3.10o:10: ", 0), 0u) << r->warnings[0];
}

TEST(RinexEdgeCases, Rinex2SatelliteContinuationAndEvents) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/demo.10o");
  auto r = parse_rinex_obs(load("rinex_edge_cases/demo.10o"), "demo.10o");
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_FALSE(r->epochs.empty());
  // " 10  3  5  0  0  0.0000000  0 14G13R19G32G 7R23G31G20R11G12G26G 9G21" + "G15S24"
  const std::vector<std::string> ids = {"G13", "R19", "G32", "G07", "R23", "G31", "G20",
                                        "R11", "G12", "G26", "G09", "G21", "G15", "S24"};
  std::vector<std::string> got;
  for (const SatObs& s : r->epochs[0].sats) got.push_back(s.sat.to_string());
  EXPECT_EQ(got, ids);
  EXPECT_DOUBLE_EQ(r->header.approx_pos_m.x(), 4789028.4701);
  EXPECT_DOUBLE_EQ(r->header.antenna_delta_hen_m.x(), 0.9030);
  EXPECT_EQ(r->header.leap_seconds, 15);
  EXPECT_DOUBLE_EQ(r->header.interval_s, 30.0);

  // Event flags 2/3 (cnvtToRINEX kinematic markers) are skipped, not taken as epochs.
  auto k = parse_rinex_obs(load("rinex_edge_cases/14601736.18o"), "14601736.18o");
  ASSERT_TRUE(k.ok()) << k.error().message;
  EXPECT_EQ(k->epochs.size(), 3u);
  int events = 0;
  for (const std::string& w : k->warnings) events += w.find("epoch flag") != std::string::npos;
  EXPECT_EQ(events, 3);
  // "C1 C2 C8 L1 L2 L8 P2": Galileo C8/L8 is E5 AltBOC, band 8.
  EXPECT_EQ(k->header.obs_types['E'][2], "C8X");
  const SatObs* e07 = find_sat(k->epochs[0], "E07");
  ASSERT_NE(e07, nullptr);
  const SignalObs* e1 = find_signal(*e07, "1X");
  ASSERT_NE(e1, nullptr);
  EXPECT_DOUBLE_EQ(e1->pseudorange_m, 25808828.891);
  EXPECT_DOUBLE_EQ(e1->carrier_cycles, 135626313.276);
}

TEST(RinexEdgeCases, Rinex3HeaderRecords) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/demo3.10o");
  auto r = parse_rinex_obs(load("rinex_edge_cases/demo3.10o"), "demo3.10o");
  ASSERT_TRUE(r.ok()) << r.error().message;
  // "  3 R11 -5R19 +3R23 -6" (packed tighter than the format says)
  EXPECT_EQ(r->header.glonass_slots,
            (std::vector<std::pair<int, int>>{{11, -5}, {19, 3}, {23, -6}}));
  EXPECT_EQ(r->header.leap_seconds, 15);
  EXPECT_EQ(r->header.marker_name, "MRKR");
  EXPECT_EQ(r->header.receiver_type, "ASHTECH UZ-12");
  auto t3 = parse_rinex_obs(load("rinex_edge_cases/default_time_system3.10o"), "d3.10o");
  ASSERT_TRUE(t3.ok());
  EXPECT_EQ(t3->header.system, 'E');
  EXPECT_EQ(t3->header.time_system, TimeSystem::kGst);
  // A GLONASS-only RINEX 2 file with a blank time system is on UTC ("GLO").
  auto t2 = parse_rinex_obs(load("rinex_edge_cases/default_time_system2.10o"), "d2.10o");
  ASSERT_TRUE(t2.ok());
  EXPECT_EQ(t2->header.system, 'R');
  EXPECT_EQ(t2->header.time_system, TimeSystem::kUtc);
  ASSERT_EQ(t2->epochs.size(), 1u);
  EXPECT_EQ(t2->epochs[0].t.ns,
            from_calendar({2010, 3, 5, 0, 0, 30.0}, TimeSystem::kGpst).ns + 15 * kNsPerSecond);
  auto blank = parse_rinex_obs(load("rinex_edge_cases/blank3.10o"), "blank3.10o");
  ASSERT_TRUE(blank.ok());
  EXPECT_TRUE(blank->epochs.empty());
}

TEST(RinexObs, UrbanNavM8tCrlfLliOnBlankFieldsAndOffSecondEpochs) {
  const std::string rel = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  CANYON_REQUIRE_SHARED(rel);
  const std::string text = load(rel);
  ASSERT_NE(text.find("\r\n"), std::string::npos);  // CRLF file
  const auto t0 = std::chrono::steady_clock::now();
  auto r = parse_rinex_obs(text, "COM3_190428_124409.obs");
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(r.ok()) << r.error().message;
  std::printf("COM3_190428_124409.obs (%zu bytes) parsed in %.1f ms\n", text.size(), ms);
  EXPECT_LT(ms, 250.0);  // budget 50 ms in Release; generous for loaded/debug machines
  EXPECT_TRUE(r->warnings.empty());
  EXPECT_DOUBLE_EQ(r->header.version, 3.03);
  EXPECT_DOUBLE_EQ(r->header.approx_pos_m.y(), 5385498.5603);

  // Independent scan: every '>' line is an epoch, every other data line one satellite.
  const auto lines = lines_of(text);
  std::vector<GnssTime> times;
  std::size_t sat_lines = 0;
  for (std::size_t i = header_end(lines) + 1; i < lines.size(); ++i) {
    if (lines[i].empty()) continue;
    if (lines[i][0] == '>') {
      times.push_back(v3_epoch_time(lines[i]));
    } else {
      ++sat_lines;
    }
  }
  ASSERT_EQ(r->epochs.size(), times.size());
  std::size_t sats = 0;
  for (std::size_t i = 0; i < times.size(); ++i) {
    EXPECT_EQ(r->epochs[i].t, times[i]) << "epoch " << i;
    sats += r->epochs[i].sats.size();
  }
  EXPECT_EQ(sats, sat_lines);
  EXPECT_EQ(times.size(), 1760u);

  // "> 2019  4 28 12 44 33.9970000  0  8": 0.997 s exactly, to the nanosecond.
  const ObsEpoch& e = r->epochs[0];
  EXPECT_EQ(e.t.ns - from_calendar({2019, 4, 28, 12, 44, 33.0}, TimeSystem::kGpst).ns, 997'000'000);
  // "G19  19761890.586                3       -964.165          26.000": blank phase, LLI 3.
  const SatObs* g19 = find_sat(e, "G19");
  ASSERT_NE(g19, nullptr);
  ASSERT_EQ(g19->n_signals, 1);
  EXPECT_DOUBLE_EQ(g19->signals[0].pseudorange_m, 19761890.586);
  EXPECT_TRUE(std::isnan(g19->signals[0].carrier_cycles));
  EXPECT_EQ(g19->signals[0].lli, 3);
  EXPECT_DOUBLE_EQ(g19->signals[0].doppler_hz, -964.165);
  EXPECT_DOUBLE_EQ(g19->signals[0].cn0_dbhz, 26.0);
  // "G 2  21600712.022   113512506.8763        445.146          27.000"
  const SatObs* g02 = find_sat(e, "G02");
  ASSERT_NE(g02, nullptr);
  EXPECT_DOUBLE_EQ(g02->signals[0].carrier_cycles, 113512506.876);
  EXPECT_EQ(g02->signals[0].lli, 3);
  // "C11  22238239.302                3      -1212.376          20.000": C2I is band 2.
  const SatObs* c11 = find_sat(e, "C11");
  ASSERT_NE(c11, nullptr);
  EXPECT_EQ(c11->signals[0].code_view(), "2I");
  EXPECT_EQ(c11->signals[0].band, 2);
  EXPECT_DOUBLE_EQ(c11->signals[0].pseudorange_m, 22238239.302);
  EXPECT_EQ(c11->signals[0].lli, 3);
}

TEST(RinexObs, F9pBeidouC1iStoredAsBand2) {
  const std::string rel = "hk_20200603_tst_static_f9p/2020_06_03_TST_03.obs.gz";
  CANYON_REQUIRE_SHARED(rel);
  const std::string text = load(rel);
  auto r = parse_rinex_obs(text, "2020_06_03_TST_03.obs");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->header.obs_types['C'][0], "C1I");  // as written
  const auto lines = lines_of(text);
  std::size_t epochs = 0, sat_lines = 0;
  for (std::size_t i = header_end(lines) + 1; i < lines.size(); ++i) {
    if (lines[i].empty()) continue;
    (lines[i][0] == '>' ? epochs : sat_lines)++;
  }
  ASSERT_EQ(r->epochs.size(), epochs);
  std::size_t sats = 0;
  for (const ObsEpoch& e : r->epochs) sats += e.sats.size();
  EXPECT_EQ(sats, sat_lines);
  // "C 8  38008476.738 1 197920117.747 1       145.293          42.000    38008471.687 1
  //  153044367.188 1       112.385"
  const SatObs* c08 = find_sat(r->epochs[0], "C08");
  ASSERT_NE(c08, nullptr);
  ASSERT_EQ(c08->n_signals, 2);
  EXPECT_EQ(c08->signals[0].code_view(), "2I");
  EXPECT_EQ(c08->signals[0].band, 2);
  EXPECT_DOUBLE_EQ(c08->signals[0].pseudorange_m, 38008476.738);
  EXPECT_DOUBLE_EQ(c08->signals[0].carrier_cycles, 197920117.747);
  EXPECT_EQ(c08->signals[1].code_view(), "7I");
  EXPECT_DOUBLE_EQ(c08->signals[1].pseudorange_m, 38008471.687);
  EXPECT_DOUBLE_EQ(c08->signals[1].carrier_cycles, 153044367.188);
  // "E15 ... 24130327.622 1  97162828.83511": phase LLI 1 on E5b.
  const SatObs* e15 = find_sat(r->epochs[0], "E15");
  ASSERT_NE(e15, nullptr);
  const SignalObs* e5b = find_signal(*e15, "7Q");
  ASSERT_NE(e5b, nullptr);
  EXPECT_DOUBLE_EQ(e5b->carrier_cycles, 97162828.835);
  EXPECT_EQ(e5b->lli, 1);
  EXPECT_EQ(r->epochs[0].t.ns - from_calendar({2020, 6, 3, 3, 2, 27.0}, TimeSystem::kGpst).ns,
            4'000'000);
}

// A RINEX 3 text around given SYS / # / OBS TYPES lines and data lines.
std::string rinex3(const std::string& types, const std::string& body,
                   const std::string& ver = "     3.03") {
  auto pad = [](std::string s, const std::string& label) {
    s.resize(60, ' ');
    return s + label + "\n";
  };
  return pad(ver + "           OBSERVATION DATA    M", "RINEX VERSION / TYPE") + types +
         pad("", "END OF HEADER") + body;
}

std::string types_line(const std::string& content) {
  std::string s = content;
  s.resize(60, ' ');
  return s + "SYS / # / OBS TYPES\n";
}

TEST(RinexObs, BeidouC7iBeforeC2iAndBandOrder) {
  const std::string text = rinex3(types_line("C    4 C7I L7I C2I L2I"),
                                  "> 2020 06 03 03 02 27.0000000  0  1\n"
                                  "C23  24699512.100 1 100000000.250 1  24699514.992 1 "
                                  "128616849.443 1\n");
  auto r = parse_rinex_obs(text, "c7first.rnx");
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->epochs.size(), 1u);
  const SatObs& c23 = r->epochs[0].sats.at(0);
  ASSERT_EQ(c23.n_signals, 2);
  EXPECT_EQ(c23.signals[0].code_view(), "2I");
  EXPECT_DOUBLE_EQ(c23.signals[0].pseudorange_m, 24699514.992);
  EXPECT_DOUBLE_EQ(c23.signals[0].carrier_cycles, 128616849.443);
  EXPECT_EQ(c23.signals[1].code_view(), "7I");
  EXPECT_DOUBLE_EQ(c23.signals[1].pseudorange_m, 24699512.100);
}

TEST(RinexObs, EpochFlagsPowerFailureSlipsAndScaleFactor) {
  std::string scale = "G 0010   1 C1C";
  scale.resize(60, ' ');
  scale += "SYS / SCALE FACTOR\n";
  const std::string text = rinex3(types_line("G    2 C1C L1C") + scale,
                                  "> 2020 06 03 03 02 27.0000000  1  1\n"
                                  "G05 212345678.900   113512506.876\n"
                                  "> 2020 06 03 03 02 27.0000000  6  1\n"
                                  "G05         1.000         3.000\n"
                                  "> 2020 06 03 03 02 28.0000000  5  0\n"
                                  "> 2020 06 03 03 02 29.0000000  0  1\n"
                                  "G05 212345699.000   113512509.000\n");
  auto r = parse_rinex_obs(text, "flags.rnx");
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->epochs.size(), 2u);
  EXPECT_EQ(r->epochs[0].flag, 1);
  EXPECT_DOUBLE_EQ(r->epochs[0].sats[0].signals[0].pseudorange_m, 21234567.89);  // / 10
  EXPECT_DOUBLE_EQ(r->epochs[0].sats[0].signals[0].carrier_cycles, 113512506.876);
  EXPECT_EQ(r->epochs[1].flag, 0);
  EXPECT_EQ(r->epochs[1].t, from_calendar({2020, 6, 3, 3, 2, 29.0}, TimeSystem::kGpst));
  EXPECT_EQ(r->warnings.size(), 2u);  // the slip records and the event
}

TEST(RinexObs, ShiftJisCommentDoesNotDisturbTheHeader) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/minimal3.10o");
  std::string text = load("rinex_edge_cases/minimal3.10o");
  const std::string sjis_comment =
      "\x93\x8c\x8b\x9e\x91\xe5\x8a\x77 \x8a\x43\x97\x6d\x91\xe5\x8a\x77 observer"
      "                                        COMMENT\n";
  text.insert(text.find('\n') + 1, sjis_comment);
  auto r = parse_rinex_obs(text, "sjis.10o");
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->epochs.size(), 1u);
  EXPECT_EQ(r->epochs[0].sats.size(), 8u);
}

TEST(RinexObs, SeptentrioX1ChannelIgnored) {
  const std::string rel = "matrtklib_static_nagoya_rtk/rover.obs.gz";
  CANYON_REQUIRE_SHARED(rel);
  const std::string text = load(rel);
  auto r = parse_rinex_obs(text, "rover.obs");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_DOUBLE_EQ(r->header.version, 3.04);
  ASSERT_EQ(r->header.obs_types['G'].size(), 17u);  // continuation line read
  EXPECT_EQ(r->header.obs_types['G'][0], "X1");
  EXPECT_EQ(r->header.obs_types['G'][16], "S5Q");
  EXPECT_EQ(r->header.leap_seconds, 18);
  EXPECT_DOUBLE_EQ(r->header.interval_s, 1.0);
  EXPECT_EQ(r->header.receiver_type, "SEPT MOSAIC-X5");
  ASSERT_EQ(r->header.glonass_slots.size(), 8u);
  EXPECT_EQ(r->header.glonass_slots[1], (std::pair<int, int>{2, -4}));
  const auto lines = lines_of(text);
  std::size_t epochs = 0;
  for (std::size_t i = header_end(lines) + 1; i < lines.size(); ++i) {
    epochs += !lines[i].empty() && lines[i][0] == '>';
  }
  EXPECT_EQ(r->epochs.size(), epochs);
  EXPECT_EQ(epochs, 301u);
  // "C01         9.000    36842422.530 7 191848164.08007       161.587 7        44.438 ..."
  const SatObs* c01 = find_sat(r->epochs[0], "C01");
  ASSERT_NE(c01, nullptr);
  EXPECT_EQ(c01->n_signals, 3);  // B1I, B3I, B2I; the channel number is no signal
  const SignalObs* b1 = find_signal(*c01, "2I");
  ASSERT_NE(b1, nullptr);
  EXPECT_DOUBLE_EQ(b1->pseudorange_m, 36842422.530);
  EXPECT_DOUBLE_EQ(b1->carrier_cycles, 191848164.080);
  EXPECT_DOUBLE_EQ(b1->doppler_hz, 161.587);
  EXPECT_DOUBLE_EQ(b1->cn0_dbhz, 44.438);
  for (int i = 0; i < c01->n_signals; ++i) EXPECT_NE(c01->signals[i].pseudorange_m, 9.0);
  // GPS with 1C, 2W, 2L, 5Q fits the four signal slots.
  for (const SatObs& s : r->epochs[0].sats) EXPECT_LE(s.n_signals, kMaxSignalsPerSat);
}

TEST(RinexObs, SmartLocRinex211FiveHz) {
  const std::string rel = "smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz.obs.gz";
  CANYON_REQUIRE_SHARED(rel);
  const std::string text = load(rel);
  auto r = parse_rinex_obs(text, "Berlin_Potsdamer_Platz.obs");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->header.obs_types['G'], (std::vector<std::string>{"C1C", "L1C", "S1C", "D1C"}));
  EXPECT_TRUE(r->header.approx_pos_m.isZero());  // no APPROX POSITION XYZ record
  // Independent walk: epoch line, ceil(n/12) - 1 continuation lines, n one-line records.
  const auto lines = lines_of(text);
  std::vector<GnssTime> times;
  std::size_t sat_total = 0;
  for (std::size_t i = header_end(lines) + 1; i < lines.size();) {
    const std::string& l = lines[i];
    const int n = integer(l, 29, 3);
    CalendarTime cal{2000 + integer(l, 1, 2), integer(l, 4, 2),  integer(l, 7, 2),
                     integer(l, 10, 2),       integer(l, 13, 2), 0.0};
    cal.second = integer(l, 16, 2);
    GnssTime t = from_calendar(cal, TimeSystem::kGpst);
    t.ns += std::stoll(l.substr(19, 7)) * 100;  // 7 decimals -> ns
    times.push_back(t);
    sat_total += static_cast<std::size_t>(n);
    i += 1 + static_cast<std::size_t>((n - 1) / 12) + static_cast<std::size_t>(n);
  }
  ASSERT_EQ(r->epochs.size(), times.size());
  std::size_t sats = 0;
  for (std::size_t i = 0; i < times.size(); ++i) {
    EXPECT_EQ(r->epochs[i].t, times[i]) << i;
    sats += r->epochs[i].sats.size();
  }
  EXPECT_EQ(sats, sat_total);
  // ~5 Hz, irregular: the median step is 0.2 s to within a few ms.
  std::vector<double> steps;
  for (std::size_t i = 1; i < times.size(); ++i) steps.push_back(times[i] - times[i - 1]);
  std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
  EXPECT_NEAR(steps[steps.size() / 2], 0.2, 0.01);
  // "  19834589.652 8 104231461.634 8        49.000 8       221.941 8" (G12)
  const ObsEpoch& e = r->epochs[0];
  ASSERT_EQ(e.sats.size(), 19u);
  EXPECT_EQ(e.sats[12].sat.to_string(), "R09");  // first of the continuation line
  const SignalObs& s = e.sats[0].signals[0];
  EXPECT_EQ(e.sats[0].sat.to_string(), "G12");
  EXPECT_EQ(s.code_view(), "1C");
  EXPECT_DOUBLE_EQ(s.pseudorange_m, 19834589.652);
  EXPECT_DOUBLE_EQ(s.carrier_cycles, 104231461.634);
  EXPECT_DOUBLE_EQ(s.cn0_dbhz, 49.0);
  EXPECT_DOUBLE_EQ(s.doppler_hz, 221.941);
}

TEST(RinexObs, GsiRinex210) {
  const std::string rel = "rtklib_gsi_2005_static_baseline/07590920.05o";
  CANYON_REQUIRE_SHARED(rel);
  auto r = parse_rinex_obs(load(rel), "07590920.05o");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_DOUBLE_EQ(r->header.version, 2.10);
  EXPECT_EQ(r->header.marker_name, "0759");
  EXPECT_EQ(r->header.receiver_type, "TRIMBLE 5700");
  EXPECT_DOUBLE_EQ(r->header.approx_pos_m.x(), -3976219.5082);
  EXPECT_EQ(r->header.obs_types['G'], (std::vector<std::string>{"L1C", "C1C", "L2W", "C2W"}));
  EXPECT_EQ(r->epochs.size(), 120u);  // 30 s for one hour (SOURCES.md)
  // "  55923622.160    24767686.375    43647388.2424   24767684.8224" (G 3)
  const SatObs& g03 = r->epochs[0].sats[0];
  EXPECT_EQ(g03.sat.to_string(), "G03");
  const SignalObs* l1 = find_signal(g03, "1C");
  const SignalObs* l2 = find_signal(g03, "2W");
  ASSERT_TRUE(l1 && l2);
  EXPECT_DOUBLE_EQ(l1->carrier_cycles, 55923622.160);
  EXPECT_DOUBLE_EQ(l1->pseudorange_m, 24767686.375);
  EXPECT_DOUBLE_EQ(l2->carrier_cycles, 43647388.242);
  EXPECT_EQ(l2->lli, 4);  // anti-spoofing bit
  EXPECT_DOUBLE_EQ(l2->pseudorange_m, 24767684.822);
  // After the flag-4 splice record: " 05  4  2  0 48  0.0040000  0  8G 1G 4..."
  const auto it = std::find_if(r->epochs.begin(), r->epochs.end(), [](const ObsEpoch& e) {
    return e.t.ns == from_calendar({2005, 4, 2, 0, 48, 0.0}, TimeSystem::kGpst).ns + 4'000'000;
  });
  ASSERT_NE(it, r->epochs.end());
  EXPECT_EQ(it->sats.size(), 8u);
}

TEST(RinexObs, ReaderStreamsAndRefusesOtherFiles) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/demo.10n");
  auto nav_as_obs = parse_rinex_obs(load("rinex_edge_cases/demo.10n"), "demo.10n");
  ASSERT_FALSE(nav_as_obs.ok());
  EXPECT_NE(nav_as_obs.error().message.find("navigation"), std::string::npos);
  expect_located(nav_as_obs.error(), "demo.10n");
  auto met = parse_rinex_obs(load("hk_20200603_tst_static_f9p/hksc155c.20m"), "hksc155c.20m");
  ASSERT_FALSE(met.ok());
  EXPECT_NE(met.error().message.find("meteorological"), std::string::npos);
  auto junk = parse_rinex_obs("hello\nworld\n", "junk.txt");
  ASSERT_FALSE(junk.ok());
  EXPECT_EQ(junk.error().message.rfind("junk.txt:1: ", 0), 0u);
  auto no_end = parse_rinex_obs(rinex3(types_line("G    1 C1C"), "").substr(0, 161), "cut.rnx");
  ASSERT_FALSE(no_end.ok());
  expect_located(no_end.error(), "cut.rnx");

  const std::string text = load("rinex_edge_cases/demo.10o");
  auto reader = RinexObsReader::open(text, "demo.10o");
  ASSERT_TRUE(reader.ok());
  ObsEpoch e;
  int n = 0;
  while (true) {
    auto more = reader->next(&e);
    ASSERT_TRUE(more.ok());
    if (!*more) break;
    ++n;
  }
  EXPECT_EQ(n, 2);
  auto again = reader->next(&e);  // stays at the end
  ASSERT_TRUE(again.ok());
  EXPECT_FALSE(*again);
}

// Every prefix of small files: never a crash; an error always names the file and a line.
TEST(RinexFuzzLite, EveryPrefixParsesOrFailsLocated) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases");
  for (const char* name : {"demo.10o", "demo3.10o", "14601736.18o", "demo.10n", "galileo3.15n",
                           "spare_filled_nav3.rnx"}) {
    const std::string text = load(std::string("rinex_edge_cases/") + name);
    for (std::size_t len = 0; len <= text.size(); len += 7) {
      const std::string_view prefix(text.data(), len);
      if (is_obs_text(text)) {
        auto r = parse_rinex_obs(prefix, name);
        if (!r.ok()) expect_located(r.error(), name);
      } else {
        auto r = parse_rinex_nav(prefix, name);
        if (!r.ok()) expect_located(r.error(), name);
      }
    }
  }
}

TEST(RinexNav, Rinex2GpsValuesAndIono) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/demo.10n");
  const std::string text = load("rinex_edge_cases/demo.10n");
  auto r = parse_rinex_nav(text, "demo.10n");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->leap_seconds, 15);
  ASSERT_TRUE(r->gps_iono.valid);
  // "    0.1676D-07  0.2235D-07 -0.1192D-07 -0.1192D-07          ION ALPHA"
  EXPECT_DOUBLE_EQ(r->gps_iono.alpha[0], 0.1676e-07);
  EXPECT_DOUBLE_EQ(r->gps_iono.alpha[3], -0.1192e-07);
  EXPECT_DOUBLE_EQ(r->gps_iono.beta[1], 0.1310e+06);
  ASSERT_EQ(r->kepler.size(), static_cast<std::size_t>(count_nav_records(text)));
  const KeplerEphemeris& e = r->kepler[0];
  EXPECT_EQ(e.sat.to_string(), "G06");
  EXPECT_EQ(e.toc, from_calendar({1999, 9, 2, 19, 0, 0.0}, TimeSystem::kGpst));
  EXPECT_DOUBLE_EQ(e.af0_s, -.839701388031e-03);
  EXPECT_DOUBLE_EQ(e.iode, 91.0);
  EXPECT_DOUBLE_EQ(e.sqrt_a, .515365489006e+04);
  EXPECT_DOUBLE_EQ(e.toe_s, .409904e+06);
  EXPECT_EQ(e.week, 1025);  // ".102500000000D+04"
  EXPECT_EQ(e.toe, GnssTime::from_week_tow(1025, 409904.0));
  EXPECT_DOUBLE_EQ(e.iodc, 91.0);
  EXPECT_DOUBLE_EQ(e.omega_dot_rad_s, -.638312302555e-08);
}

TEST(RinexNav, BrdcDExponentsGpsAndGlonass) {
  CANYON_REQUIRE_SHARED("smartloc_berlin_potsdamer_platz/brdc1580.16g");
  const std::string gtext = load("smartloc_berlin_potsdamer_platz/brdc1580.16g");
  auto g = parse_rinex_nav(gtext, "brdc1580.16g");
  ASSERT_TRUE(g.ok()) << g.error().message;
  EXPECT_TRUE(g->kepler.empty());
  ASSERT_EQ(g->glonass.size(), static_cast<std::size_t>(count_nav_records(gtext)));
  EXPECT_EQ(g->leap_seconds, 17);
  // " 1 16  6  6  0 15  0.0-0.142809003591D-03 0.000000000000D+00 0.300000000000D+02"
  // "   -0.655342626953D+04-0.518354415894D+00-0.931322574616D-09 0.000000000000D+00"
  // "    0.226091289062D+05 0.124916648865D+01-0.279396772385D-08 0.100000000000D+01"
  const GlonassEphemeris& r01 = g->glonass[0];
  EXPECT_EQ(r01.sat.to_string(), "R01");
  EXPECT_EQ(r01.toe.ns, from_calendar({2016, 6, 6, 0, 15, 0.0}, TimeSystem::kGpst).ns +
                            17 * kNsPerSecond);  // UTC + 17 leap seconds
  EXPECT_DOUBLE_EQ(r01.tau_n_s, -0.142809003591e-03);
  EXPECT_DOUBLE_EQ(r01.pos_m[0], -0.655342626953e+04 * 1e3);
  EXPECT_DOUBLE_EQ(r01.vel_m_s[0], -0.518354415894e+00 * 1e3);
  EXPECT_DOUBLE_EQ(r01.acc_m_s2[1], -0.279396772385e-08 * 1e3);
  EXPECT_EQ(r01.freq_channel, 1);
  EXPECT_EQ(r01.health, 0);
  EXPECT_DOUBLE_EQ(r01.tof_s, 30.0);

  const std::string ntext = load("smartloc_berlin_potsdamer_platz/brdc1580.16n");
  auto n = parse_rinex_nav(ntext, "brdc1580.16n");
  ASSERT_TRUE(n.ok()) << n.error().message;
  ASSERT_EQ(n->kepler.size(), static_cast<std::size_t>(count_nav_records(ntext)));
  // Cross-check every record's sqrt(A) and toe against the text read by the C library.
  const auto lines = lines_of(ntext);
  std::size_t k = 0;
  for (std::size_t i = header_end(lines) + 1; i + 7 < lines.size(); ++i) {
    if (lines[i].substr(0, 3) == "   ") continue;
    ASSERT_LT(k, n->kepler.size());
    EXPECT_DOUBLE_EQ(n->kepler[k].sqrt_a, number(lines[i + 2], 60, 19)) << i;
    EXPECT_DOUBLE_EQ(n->kepler[k].toe_s, number(lines[i + 3], 3, 19)) << i;
    EXPECT_EQ(n->kepler[k].week, static_cast<int>(number(lines[i + 5], 41, 19))) << i;
    ++k;
  }
  EXPECT_EQ(k, n->kepler.size());
}

TEST(RinexNav, HkscPerSystemFiles) {
  CANYON_REQUIRE_SHARED("hk_20200603_tst_static_f9p");
  for (const char* hour : {"c", "d"}) {
    const std::string base = std::string("hk_20200603_tst_static_f9p/hksc155") + hour + ".20";
    for (const char* ext : {"n", "b", "l", "g"}) {
      const std::string text = load(base + ext);
      auto r = parse_rinex_nav(text, base + ext);
      ASSERT_TRUE(r.ok()) << r.error().message;
      const std::size_t records = static_cast<std::size_t>(count_nav_records(text));
      EXPECT_EQ(r->kepler.size() + r->glonass.size(), records) << ext;
      EXPECT_EQ(r->leap_seconds, 18) << ext;  // BDS file says 4 (BDT - UTC)
    }
    const std::string met_name = "hksc155" + std::string(hour) + ".20m";
    auto met = parse_rinex_nav(load(base + "m"), met_name);
    ASSERT_FALSE(met.ok());
    EXPECT_EQ(met.error().message.rfind(met_name + ":1: meteorological", 0), 0u)
        << met.error().message;
  }
  // BeiDou: Klobuchar from BDSA/BDSB, toc/toe in BDT.
  const std::string btext = load("hk_20200603_tst_static_f9p/hksc155c.20b");
  auto b = parse_rinex_nav(btext, "hksc155c.20b");
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE(b->bds_iono.valid);
  EXPECT_FALSE(b->gps_iono.valid);
  EXPECT_DOUBLE_EQ(b->bds_iono.alpha[0], 6.5193e-09);  // "BDSA   6.5193D-09 ..."
  EXPECT_DOUBLE_EQ(b->bds_iono.beta[3], -6.1604e+06);
  const KeplerEphemeris& c01 = b->kepler[0];
  EXPECT_EQ(c01.sat.to_string(), "C01");
  // "C01 2020 06 03 01 00 00", toe "2.628000000000D+05", BDT week "7.520000000000D+02"
  EXPECT_EQ(c01.toc.ns,
            from_calendar({2020, 6, 3, 1, 0, 0.0}, TimeSystem::kGpst).ns + 14 * kNsPerSecond);
  EXPECT_EQ(c01.toe, from_bdt_week_sow(752, 262800.0));
  EXPECT_DOUBLE_EQ(c01.toe_s, 262800.0);
  EXPECT_EQ(c01.week, 752 + 1356);
  EXPECT_DOUBLE_EQ(c01.tgd_s[0], -5.199999986161e-09);
  EXPECT_DOUBLE_EQ(c01.tgd_s[1], -1.019999995577e-08);
  // GLONASS: "R01 2020 06 03 01 45 00 6.247963756323D-05 0.000000000000D+00 2.646300000000D+05"
  auto g = parse_rinex_nav(load("hk_20200603_tst_static_f9p/hksc155c.20g"), "hksc155c.20g");
  ASSERT_TRUE(g.ok());
  const GlonassEphemeris& r01 = g->glonass[0];
  EXPECT_EQ(r01.toe.ns,
            from_calendar({2020, 6, 3, 1, 45, 0.0}, TimeSystem::kGpst).ns + 18 * kNsPerSecond);
  EXPECT_DOUBLE_EQ(r01.tau_n_s, 6.247963756323e-05);
  EXPECT_DOUBLE_EQ(r01.pos_m[0], 8.49865625e6);
  EXPECT_EQ(r01.freq_channel, 1);
  EXPECT_DOUBLE_EQ(r01.tof_s, std::fmod(264630.0, 86400.0));
  // Galileo: I/NAV (data sources 517) and F/NAV (258) records are both kept.
  const std::string ltext = load("hk_20200603_tst_static_f9p/hksc155c.20l");
  auto l = parse_rinex_nav(ltext, "hksc155c.20l");
  ASSERT_TRUE(l.ok());
  int inav = 0, fnav = 0;
  for (const KeplerEphemeris& e : l->kepler) {
    const int src = static_cast<int>(e.codes_on_l2);
    inav += (src & 0b101) != 0;
    fnav += (src & 0b010) != 0;
  }
  int inav_text = 0, fnav_text = 0;
  const auto lines = lines_of(ltext);
  for (std::size_t i = header_end(lines) + 1; i + 5 < lines.size(); ++i) {
    if (lines[i][0] != 'E') continue;
    const int src = static_cast<int>(number(lines[i + 5], 23, 19));
    inav_text += (src & 0b101) != 0;
    fnav_text += (src & 0b010) != 0;
  }
  EXPECT_EQ(inav, inav_text);
  EXPECT_EQ(fnav, fnav_text);
  EXPECT_GT(inav, 0);
  EXPECT_GT(fnav, 0);
  // GPS hourly file: GPSA/GPSB.
  auto n = parse_rinex_nav(load("hk_20200603_tst_static_f9p/hksc155c.20n"), "hksc155c.20n");
  ASSERT_TRUE(n.ok());
  ASSERT_TRUE(n->gps_iono.valid);
  EXPECT_DOUBLE_EQ(n->gps_iono.beta[0], 8.6016e+04);
}

TEST(RinexNav, AllHkscFilesInTheTree) {
  CANYON_REQUIRE_SHARED("ubx_f9p_hk_polyu_2024");
  for (const char* rel :
       {"urbannav_hk_20190428_tst/hksc1180.19n", "urbannav_hk_20190428_tst/hksc1180.19b",
        "ubx_f9p_hk_polyu_2024/hksc269h.24f", "ubx_f9p_hk_polyu_2024/hksc269h.24g",
        "ubx_f9p_hk_polyu_2024/hksc269h.24l", "ubx_f9p_hk_polyu_2024/hksc269h.24n",
        "ubx_f9p_hk_polyu_2024/hksc269h.24q"}) {
    const std::string text = load(rel);
    auto r = parse_rinex_nav(text, rel);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_EQ(r->kepler.size() + r->glonass.size(),
              static_cast<std::size_t>(count_nav_records(text)))
        << rel;
    EXPECT_EQ(r->leap_seconds, 18) << rel;
  }
  auto q = parse_rinex_nav(load("ubx_f9p_hk_polyu_2024/hksc269h.24q"), "hksc269h.24q");
  ASSERT_TRUE(q.ok());
  ASSERT_FALSE(q->kepler.empty());
  EXPECT_EQ(q->kepler[0].sat.sys, Constellation::kQzss);
}

TEST(RinexNav, TokyoRoverNavMixed) {
  CANYON_REQUIRE_SHARED("ge_fisheye_static_tokyo/rover.nav");
  const std::string text = load("ge_fisheye_static_tokyo/rover.nav");
  auto r = parse_rinex_nav(text, "rover.nav");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->kepler.size(),
            static_cast<std::size_t>(count_nav_records(text) - count_nav_records(text, 'R') -
                                     count_nav_records(text, 'S')));
  EXPECT_EQ(r->glonass.size(), static_cast<std::size_t>(count_nav_records(text, 'R')));
  EXPECT_EQ(r->leap_seconds, -1);
  // "G15 2021 10 15  6  0  0 -.113852322102E-03 ..." toe ".453600000000E+06", week 2179
  const KeplerEphemeris& g15 = r->kepler[0];
  EXPECT_EQ(g15.sat.to_string(), "G15");
  EXPECT_DOUBLE_EQ(g15.af0_s, -.113852322102e-03);
  EXPECT_EQ(g15.toe, GnssTime::from_week_tow(2179, 453600.0));
  EXPECT_EQ(g15.toc, from_calendar({2021, 10, 15, 6, 0, 0.0}, TimeSystem::kGpst));
  // No LEAP SECONDS in the header: GLONASS toe goes through the compiled leap table (18 s).
  ASSERT_FALSE(r->glonass.empty());
  const GlonassEphemeris& g = r->glonass[0];
  const auto lines = lines_of(text);
  for (std::size_t i = header_end(lines) + 1; i < lines.size(); ++i) {
    if (lines[i][0] != 'R') continue;
    const CalendarTime cal{integer(lines[i], 4, 4),  integer(lines[i], 9, 2),
                           integer(lines[i], 12, 2), integer(lines[i], 15, 2),
                           integer(lines[i], 18, 2), static_cast<double>(integer(lines[i], 21, 2))};
    EXPECT_EQ(g.toe.ns, from_calendar(cal, TimeSystem::kGpst).ns + 18 * kNsPerSecond);
    EXPECT_DOUBLE_EQ(g.tau_n_s, number(lines[i], 23, 19));
    break;
  }
}

TEST(RinexNav, EdgeCaseNavFiles) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases");
  // ". 000000000000D+00": a blank inside a number is ignored, as Fortran reads it.
  auto gal = parse_rinex_nav(load("rinex_edge_cases/galileo3.15n"), "galileo3.15n");
  ASSERT_TRUE(gal.ok()) << gal.error().message;
  ASSERT_EQ(gal->kepler.size(), 3u);
  EXPECT_DOUBLE_EQ(gal->kepler[2].tgd_s[1], 0.0);
  EXPECT_DOUBLE_EQ(gal->kepler[2].tgd_s[0], -.651925802231e-08);
  EXPECT_DOUBLE_EQ(gal->kepler[0].codes_on_l2, 516.0);
  EXPECT_DOUBLE_EQ(gal->kepler[1].codes_on_l2, 513.0);
  EXPECT_EQ(gal->leap_seconds, 16);
  // RINEX 2.12 Galileo (teqc): ION ALPHA holds NeQuick, not Klobuchar.
  const std::string ctext = load("rinex_edge_cases/ceda2100.18e");
  auto ceda = parse_rinex_nav(ctext, "ceda2100.18e");
  ASSERT_TRUE(ceda.ok()) << ceda.error().message;
  EXPECT_FALSE(ceda->gps_iono.valid);
  EXPECT_EQ(ceda->kepler.size(), static_cast<std::size_t>(count_nav_records(ctext)));
  EXPECT_EQ(ceda->kepler[0].sat.to_string(), "E05");
  EXPECT_DOUBLE_EQ(ceda->kepler[0].sqrt_a, 5.440621961594e+03);
  // RINEX 3.04 long name, IGS merged: leap seconds with a time system identifier.
  auto brdc = parse_rinex_nav(load("rinex_edge_cases/BRDC00IGS_R_20201360000_01D_MN.rnx"),
                              "BRDC00IGS_R_20201360000_01D_MN.rnx");
  ASSERT_TRUE(brdc.ok()) << brdc.error().message;
  EXPECT_EQ(brdc->leap_seconds, 18);
  EXPECT_TRUE(brdc->gps_iono.valid);
  EXPECT_DOUBLE_EQ(brdc->gps_iono.beta[3], -5.2429e+05);
  // QZSS RINEX 3: "J 1 2014 05 13 08 15 12", toe 2.025120000000D+05.
  auto qzss = parse_rinex_nav(load("rinex_edge_cases/qzss_nav3.14n"), "qzss_nav3.14n");
  ASSERT_TRUE(qzss.ok());
  ASSERT_EQ(qzss->kepler.size(), 1u);
  EXPECT_EQ(qzss->kepler[0].sat.to_string(), "J01");
  EXPECT_DOUBLE_EQ(qzss->kepler[0].toe_s, 202512.0);
  EXPECT_EQ(qzss->kepler[0].week, 1792);
  // SBAS-only file: nothing usable, but not an error.
  auto sbas = parse_rinex_nav(load("rinex_edge_cases/minimal3.10n"), "minimal3.10n");
  ASSERT_TRUE(sbas.ok());
  EXPECT_TRUE(sbas->kepler.empty() && sbas->glonass.empty());
  // The last line without a newline.
  auto m2 = parse_rinex_nav(load("rinex_edge_cases/minimal2.10n"), "minimal2.10n");
  ASSERT_TRUE(m2.ok());
  ASSERT_EQ(m2->kepler.size(), 1u);
  EXPECT_DOUBLE_EQ(m2->kepler[0].fit_interval_h, 0.0);
  // An observation file is refused with its name and line.
  auto obs = parse_rinex_nav(load("rinex_edge_cases/minimal3.10o"), "minimal3.10o");
  ASSERT_FALSE(obs.ok());
  EXPECT_EQ(obs.error().message.rfind("minimal3.10o:1: observation", 0), 0u);
}

TEST(RinexNav, Rinex305GlonassFourthOrbitLineAndRinex2ByExtension) {
  CANYON_REQUIRE_SHARED("hk_20200603_tst_static_f9p/hksc155c.20g");
  const auto lines = lines_of(load("hk_20200603_tst_static_f9p/hksc155c.20g"));
  const std::size_t h = header_end(lines);
  std::string text =
      "     3.05           N: GNSS NAV DATA    R: GLONASS          RINEX VERSION / TYPE\n";
  for (std::size_t i = 1; i <= h; ++i) text += lines[i] + "\n";
  // Two records, each with the 3.05 line (status flags, L1/L2 delay, URAI, health flags).
  for (std::size_t r = 0; r < 2; ++r) {
    for (std::size_t k = 0; k < 4; ++k) text += lines[h + 1 + 4 * r + k] + "\n";
    text += "     1.790000000000D+02 0.000000000000D+00 2.000000000000D+00 0.000000000000D+00\n";
  }
  auto r = parse_rinex_nav(text, "glo305.rnx");
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->glonass.size(), 2u);
  EXPECT_EQ(r->glonass[1].sat.to_string(), lines[h + 5].substr(0, 3));
  EXPECT_DOUBLE_EQ(r->glonass[1].tau_n_s, number(lines[h + 5], 23, 19));

  // A RINEX 2 "N" file takes its system from the type text or the extension (.yyq = QZSS).
  std::string demo = load("rinex_edge_cases/demo.10n");
  const std::string gps = "N: GPS NAV. MESSAGE";
  demo.replace(demo.find(gps), gps.size(), "N                  ");
  auto q = parse_rinex_nav(demo, "demo.10q");
  ASSERT_TRUE(q.ok()) << q.error().message;
  ASSERT_FALSE(q->kepler.empty());
  EXPECT_EQ(q->kepler[0].sat.to_string(), "J06");
  auto b = parse_rinex_nav(demo, "demo.10b");
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->kepler[0].sat.sys, Constellation::kBeidou);
}

TEST(RinexNav, BadNumberNamesTheLine) {
  CANYON_REQUIRE_SHARED("rinex_edge_cases/demo_nav3.17n");
  std::string text = load("rinex_edge_cases/demo_nav3.17n");
  const std::size_t pos = text.find("5.153672552109D+03");
  ASSERT_NE(pos, std::string::npos);
  text[pos + 3] = 'x';
  auto r = parse_rinex_nav(text, "demo_nav3.17n");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message.rfind("demo_nav3.17n:10: unreadable number", 0), 0u)
      << r.error().message;
}

TEST(RinexNav, MergeKeepsFirstHeaderValues) {
  CANYON_REQUIRE_SHARED("hk_20200603_tst_static_f9p/hksc155c.20n");
  auto n = parse_rinex_nav(load("hk_20200603_tst_static_f9p/hksc155c.20n"), "n");
  auto b = parse_rinex_nav(load("hk_20200603_tst_static_f9p/hksc155c.20b"), "b");
  auto g = parse_rinex_nav(load("hk_20200603_tst_static_f9p/hksc155c.20g"), "g");
  ASSERT_TRUE(n.ok() && b.ok() && g.ok());
  NavData all;
  merge_nav(&all, *n);
  merge_nav(&all, *b);
  merge_nav(&all, *g);
  EXPECT_EQ(all.kepler.size(), n->kepler.size() + b->kepler.size());
  EXPECT_EQ(all.glonass.size(), g->glonass.size());
  EXPECT_TRUE(all.gps_iono.valid);
  EXPECT_TRUE(all.bds_iono.valid);
  EXPECT_DOUBLE_EQ(all.gps_iono.alpha[0], n->gps_iono.alpha[0]);
  EXPECT_DOUBLE_EQ(all.bds_iono.alpha[0], b->bds_iono.alpha[0]);
  EXPECT_EQ(all.leap_seconds, 18);
}

}  // namespace
}  // namespace canyon
