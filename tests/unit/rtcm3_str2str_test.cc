// RTKLIB str2str as the real peer: UBX -> RTCM3 (MSM4/5/7, 1005, 1033, ephemerides), decoded by
// canyon and compared with convbin's independent UBX -> RINEX conversion of the same log.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "drivers/rtcm3/ntrip_client.h"
#include "drivers/rtcm3/rtcm3_parser.h"
#include "tests/unit/rtcm3_test_support.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

using testing::ChildProcess;
using testing::Listener;
using testing::TempDir;

constexpr char kUbxRel[] = "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.ubx.gz";
// Station position for 1005: the APPROX POSITION of the RINEX beside the log (ECEF, m).
constexpr char kStaX[] = "-2418220.5428", kStaY[] = "5385748.0793", kStaZ[] = "2405783.9573";

bool have_tool(const char* name) {
  const std::string cmd = std::string("command -v ") + name + " >/dev/null 2>&1";
  return std::system(cmd.c_str()) == 0;
}

// Collects everything the parser emits.
struct Collector : rtcm3::Sink {
  std::vector<ObsEpoch> epochs;
  std::vector<rtcm3::StationArp> stations;
  std::vector<rtcm3::Descriptor> descriptors;
  std::vector<rtcm3::KeplerMessage> kepler;
  std::vector<rtcm3::GlonassMessage> glonass;
  std::map<int, int> msm_count;
  void on_msm(const rtcm3::MsmMessage& m) override { ++msm_count[m.header.message_type]; }
  void on_epoch(const ObsEpoch& e) override { epochs.push_back(e); }
  void on_station(const rtcm3::StationArp& s) override { stations.push_back(s); }
  void on_descriptor(const rtcm3::Descriptor& d) override { descriptors.push_back(d); }
  void on_kepler(const rtcm3::KeplerMessage& k) override { kepler.push_back(k); }
  void on_glonass(const rtcm3::GlonassMessage& g) override { glonass.push_back(g); }
};

GnssTime approx_time() {
  // Two hours before the log starts (file name: 2025-09-16 02:00:25): week and day numbers
  // must come out right from a rough time.
  return from_calendar(CalendarTime{2025, 9, 16, 0, 0, 0.0}, TimeSystem::kGpst);
}

// Serves `ubx` to a str2str that connects to `listener` (tcpcli input), paced over ~3 s so that
// str2str's wall-clock-driven station messages (1005/1033) come out a few times.
bool serve_ubx(Listener* listener, const std::string& ubx) {
  const int fd = listener->accept(15000);
  if (fd < 0) return false;
  constexpr std::size_t kChunk = 32 * 1024;
  bool ok = true;
  for (std::size_t pos = 0; pos < ubx.size() && ok; pos += kChunk) {
    ok = testing::send_all(fd, ubx.data() + pos, std::min(kChunk, ubx.size() - pos));
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ::close(fd);
  return ok;
}

std::vector<std::string> str2str_args(std::uint16_t in_port, const std::string& out,
                                      const std::string& msgs) {
  return {"str2str",
          "-in",
          "tcpcli://127.0.0.1:" + std::to_string(in_port) + "#ubx",
          "-out",
          out,
          "-msg",
          msgs,
          "-px",
          kStaX,
          kStaY,
          kStaZ,
          "-sta",
          "2003",
          "-a",
          "TRM59800.00,1234",
          "-i",
          "ZED-F9P,1.32,5678",
          "-r",
          "200",
          "-s",
          "5000"};
}

// Shared across the suite: the inflated UBX, convbin's RINEX (reference) and str2str's RTCM.
struct Data {
  std::unique_ptr<TempDir> dir;
  std::string ubx;
  RinexObsFile ref_obs;
  NavData ref_nav;
  std::string rtcm_msm7, rtcm_msm4, rtcm_msm5;
  // RTKLIB's own decoding of the same RTCM files (convbin -r rtcm3): a second oracle, and the
  // witness that a value missing from our decode is missing from the stream itself.
  RinexObsFile rtklib_msm7, rtklib_msm4, rtklib_msm5;
  std::string skip_reason;
};
Data* g_data = nullptr;

class Str2strTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    g_data = new Data;
    Data& d = *g_data;
    if (!std::filesystem::exists(canyon::testing::shared_data(kUbxRel))) {
      d.skip_reason = "shared data not found: " + canyon::testing::shared_data(kUbxRel);
      return;
    }
    if (!have_tool("str2str") || !have_tool("convbin")) {
      d.skip_reason = "RTKLIB str2str/convbin not installed (apt-get install rtklib)";
      return;
    }
    d.dir = std::make_unique<TempDir>();
    auto bytes = read_file(canyon::testing::shared_data(kUbxRel));
    ASSERT_TRUE(bytes.ok()) << bytes.error().message;
    d.ubx = std::move(bytes.value());
    const std::string ubx_path = d.dir->file("log.ubx");
    std::ofstream(ubx_path, std::ios::binary)
        .write(d.ubx.data(), static_cast<std::streamsize>(d.ubx.size()));

    // Independent decoder: convbin UBX -> RINEX 3.04 with Doppler and SNR.
    const int rc =
        testing::run_command({"convbin", "-r", "ubx", "-v", "3.04", "-od", "-os", "-o",
                              d.dir->file("ref.obs"), "-n", d.dir->file("ref.nav"), ubx_path},
                             d.dir->file("convbin.log"), 120000);
    ASSERT_EQ(rc, 0) << "convbin failed, see " << d.dir->file("convbin.log");
    auto obs_text = read_file(d.dir->file("ref.obs"));
    ASSERT_TRUE(obs_text.ok());
    auto obs = parse_rinex_obs(obs_text.value(), "ref.obs");
    ASSERT_TRUE(obs.ok()) << obs.error().message;
    d.ref_obs = std::move(obs.value());
    auto nav_text = read_file(d.dir->file("ref.nav"));
    ASSERT_TRUE(nav_text.ok());
    auto nav = parse_rinex_nav(nav_text.value(), "ref.nav");
    ASSERT_TRUE(nav.ok()) << nav.error().message;
    d.ref_nav = std::move(nav.value());

    // Three str2str conversions in parallel (MSM7 + station + ephemerides, MSM4, MSM5).
    struct Run {
      std::string msgs, out;
      std::string* dest;
      RinexObsFile* rtklib;
    };
    std::vector<Run> runs = {
        {"1077,1087,1097,1117,1127,1005(1),1033(1),1019,1020,1042,1044", "msm7.rtcm3", &d.rtcm_msm7,
         &d.rtklib_msm7},
        {"1074,1084,1094,1114,1124", "msm4.rtcm3", &d.rtcm_msm4, &d.rtklib_msm4},
        {"1075,1085,1095,1115,1125", "msm5.rtcm3", &d.rtcm_msm5, &d.rtklib_msm5}};
    std::vector<std::unique_ptr<Listener>> listeners;
    std::vector<std::unique_ptr<ChildProcess>> children;
    std::vector<std::thread> feeders;
    std::vector<int> fed(runs.size(), 0);
    for (std::size_t k = 0; k < runs.size(); ++k) {
      listeners.push_back(std::make_unique<Listener>());
      ASSERT_TRUE(listeners.back()->ok());
      children.push_back(std::make_unique<ChildProcess>());
      ASSERT_TRUE(children.back()->start(
          str2str_args(listeners.back()->port(), "file://" + d.dir->file(runs[k].out) + "#rtcm3",
                       runs[k].msgs),
          d.dir->file(runs[k].out + ".log")));
      feeders.emplace_back([&, k] { fed[k] = serve_ubx(listeners[k].get(), d.ubx) ? 1 : 0; });
    }
    for (std::thread& t : feeders) t.join();
    for (auto& c : children) c->stop();
    for (std::size_t k = 0; k < runs.size(); ++k) {
      ASSERT_EQ(fed[k], 1) << "str2str never connected for " << runs[k].msgs;
      auto out = read_file(d.dir->file(runs[k].out));
      ASSERT_TRUE(out.ok()) << out.error().message;
      *runs[k].dest = std::move(out.value());
      const std::string rnx = d.dir->file(runs[k].out + ".obs");
      ASSERT_EQ(
          testing::run_command({"convbin", "-r", "rtcm3", "-v", "3.04", "-tr", "2025/09/16",
                                "02:00:00", "-od", "-os", "-o", rnx, d.dir->file(runs[k].out)},
                               d.dir->file(runs[k].out + ".convbin.log"), 120000),
          0);
      auto text = read_file(rnx);
      ASSERT_TRUE(text.ok());
      auto parsed = parse_rinex_obs(text.value(), rnx);
      ASSERT_TRUE(parsed.ok()) << parsed.error().message;
      *runs[k].rtklib = std::move(parsed.value());
    }
  }
  static void TearDownTestSuite() {
    delete g_data;
    g_data = nullptr;
  }
  void SetUp() override {
    if (!g_data->skip_reason.empty()) GTEST_SKIP() << g_data->skip_reason;
    ASSERT_FALSE(g_data->rtcm_msm7.empty());
  }
};

Collector decode(const std::string& bytes, std::size_t piece = 0) {
  Collector c;
  rtcm3::Parser parser(&c);
  parser.set_approx_time(approx_time());
  const auto all = std::as_bytes(std::span<const char>(bytes.data(), bytes.size()));
  if (piece == 0) {
    parser.feed(all);
  } else {
    for (std::size_t pos = 0; pos < all.size(); pos += piece) {
      parser.feed(all.subspan(pos, std::min(piece, all.size() - pos)));
    }
  }
  parser.finish();
  EXPECT_EQ(parser.stats().bad_checksum, 0u);
  EXPECT_EQ(parser.stats().skipped_bytes, 0u);
  EXPECT_EQ(parser.stats().short_payload, 0u);
  EXPECT_EQ(parser.obs_stats().incomplete_epochs, 0u);
  return c;
}

struct Tolerance {
  double pr_m, cp_cycles, doppler_hz, cn0_dbhz;
  bool doppler;
};

struct Comparison {
  int epochs = 0, signals = 0, pr = 0, cp = 0, doppler = 0, cn0 = 0;
  int ref_signals = 0;       // reference signals of the systems the messages carry
  int absent_in_stream = 0;  // reference values the RTCM stream itself does not carry
  int lost = 0;              // reference values RTKLIB's RTCM decoder has and ours does not
  int unexplained_cycle_jumps = 0, half_cycle_mismatch = 0, nonzero_cycle_offsets = 0;
  double max_pr = 0, max_cp = 0, max_doppler = 0, max_cn0 = 0;
};

const SatObs* find_sat(const ObsEpoch& e, SatId sat) {
  for (const SatObs& s : e.sats) {
    if (s.sat == sat) return &s;
  }
  return nullptr;
}

const SignalObs* find_signal(const SatObs* s, std::string_view code) {
  if (s == nullptr) return nullptr;
  for (int k = 0; k < s->n_signals; ++k) {
    if (s->signals[static_cast<std::size_t>(k)].code_view() == code) {
      return &s->signals[static_cast<std::size_t>(k)];
    }
  }
  return nullptr;
}

const ObsEpoch* find_epoch(const std::map<std::int64_t, const ObsEpoch*>& by_time, GnssTime t) {
  auto it = by_time.lower_bound(t.ns - 500'000);
  if (it == by_time.end() || std::llabs(it->first - t.ns) > 500'000) return nullptr;
  return it->second;
}

std::map<std::int64_t, const ObsEpoch*> index_epochs(const RinexObsFile& f) {
  std::map<std::int64_t, const ObsEpoch*> m;
  for (const ObsEpoch& e : f.epochs) m[e.t.ns] = &e;
  return m;
}

bool present(double v) { return std::isfinite(v) && v != 0.0; }

// Observations of every RTCM epoch against the reference epoch with the same time tag. A value
// the reference has and we do not must be missing from RTKLIB's decoding of the same stream
// too (`stream`), i.e. absent from the RTCM bytes. Carrier phase: MSM sends phase relative to
// the rough range and RTKLIB's encoder re-bases the integer ambiguity when a signal starts, so
// RTCM and UBX phases may differ by whole cycles; that number must stay constant until either
// side flags a slip (against RTKLIB's own RTCM decoding it must be zero: allow_cycle_offset).
Comparison compare(const std::vector<ObsEpoch>& got, const RinexObsFile& ref,
                   const RinexObsFile& stream, const Tolerance& tol, const std::string& systems,
                   bool allow_cycle_offset) {
  Comparison c;
  const auto ref_by_time = index_epochs(ref);
  const auto stream_by_time = index_epochs(stream);
  std::map<std::pair<int, std::string>, long long> cycle_offset;
  for (const ObsEpoch& e : got) {
    const ObsEpoch* r = find_epoch(ref_by_time, e.t);
    if (r == nullptr) continue;
    const ObsEpoch* se = find_epoch(stream_by_time, e.t);
    ++c.epochs;
    for (const SatObs& rs : r->sats) {
      if (systems.find(constellation_letter(rs.sat.sys)) == std::string::npos) continue;
      const SatObs* gs = find_sat(e, rs.sat);
      const SatObs* ss = se ? find_sat(*se, rs.sat) : nullptr;
      for (int k = 0; k < rs.n_signals; ++k) {
        const SignalObs& rsig = rs.signals[static_cast<std::size_t>(k)];
        ++c.ref_signals;
        const SignalObs* g = find_signal(gs, rsig.code_view());
        const SignalObs* sg = find_signal(ss, rsig.code_view());
        const std::string what = rs.sat.to_string() + " " + std::string(rsig.code_view()) + " at " +
                                 to_iso_string(e.t, TimeSystem::kGpst, 3);
        // Counts a reference value we lack: fine when the stream lacks it as well.
        auto absent = [&](double stream_value, const char* field) {
          if (sg != nullptr && present(stream_value)) {
            ++c.lost;
            ADD_FAILURE() << field << " of " << what << " decoded by RTKLIB but not by canyon";
          } else {
            ++c.absent_in_stream;
          }
        };
        if (g == nullptr) {
          absent(sg ? sg->pseudorange_m : 0.0, "signal");
          continue;
        }
        ++c.signals;
        if (present(rsig.pseudorange_m)) {
          if (!present(g->pseudorange_m)) {
            absent(sg ? sg->pseudorange_m : 0.0, "pseudorange");
          } else {
            const double d = std::abs(g->pseudorange_m - rsig.pseudorange_m);
            c.max_pr = std::max(c.max_pr, d);
            ++c.pr;
            EXPECT_LE(d, tol.pr_m) << "pseudorange " << what;
          }
        }
        if (present(rsig.carrier_cycles)) {
          if (!present(g->carrier_cycles)) {
            absent(sg ? sg->carrier_cycles : 0.0, "carrier phase");
          } else {
            const double diff = g->carrier_cycles - rsig.carrier_cycles;
            const long long n = std::llround(diff);
            const double frac = std::abs(diff - static_cast<double>(n));
            c.max_cp = std::max(c.max_cp, frac);
            ++c.cp;
            EXPECT_LE(frac, tol.cp_cycles) << "carrier phase " << what;
            if (n != 0) ++c.nonzero_cycle_offsets;
            const auto key = std::make_pair(rs.sat.index(), std::string(rsig.code_view()));
            auto off = cycle_offset.find(key);
            const bool slip = (g->lli & 1) || (rsig.lli & 1);
            if (off != cycle_offset.end() && off->second != n && !slip) {
              ++c.unexplained_cycle_jumps;
            }
            cycle_offset[key] = n;
            if (((g->lli & 2) != 0) != ((rsig.lli & 2) != 0)) ++c.half_cycle_mismatch;
          }
        }
        if (tol.doppler && present(rsig.doppler_hz)) {
          if (!present(g->doppler_hz)) {
            absent(sg ? sg->doppler_hz : 0.0, "Doppler");
          } else {
            const double d = std::abs(g->doppler_hz - rsig.doppler_hz);
            c.max_doppler = std::max(c.max_doppler, d);
            ++c.doppler;
            EXPECT_LE(d, tol.doppler_hz) << "Doppler " << what;
          }
        }
        if (rsig.cn0_dbhz > 0.0) {
          const double d = std::abs(g->cn0_dbhz - rsig.cn0_dbhz);
          c.max_cn0 = std::max(c.max_cn0, d);
          ++c.cn0;
          EXPECT_LE(d, tol.cn0_dbhz) << "C/N0 " << what;
        }
      }
    }
  }
  if (!allow_cycle_offset) {
    EXPECT_EQ(c.nonzero_cycle_offsets, 0);
  }
  std::printf(
      "[ compare  ] %d epochs, %d/%d signals; pr %d (max %.4f m), phase %d (max frac %.4f cyc), "
      "doppler %d (max %.4f Hz), cn0 %d (max %.3f); absent in stream %d, lost %d; cycle jumps "
      "%d, offsets %d, half-cycle mismatch %d\n",
      c.epochs, c.signals, c.ref_signals, c.pr, c.max_pr, c.cp, c.max_cp, c.doppler, c.max_doppler,
      c.cn0, c.max_cn0, c.absent_in_stream, c.lost, c.unexplained_cycle_jumps,
      c.nonzero_cycle_offsets, c.half_cycle_mismatch);
  return c;
}

// MSM7: pseudorange 2^-29 ms (0.56 mm), phase 2^-31 ms (0.14 mm), rate 0.1 mm/s, CNR 1/16 dB-Hz,
// plus the reference's printed precision (0.001 m / cycle / Hz).
constexpr Tolerance kMsm7Tol{0.002, 0.002, 0.002, 0.07, true};
// MSM4/5: pseudorange 2^-24 ms (18 mm), phase 2^-29 ms (0.56 mm = 0.003 L1 cycles), CNR 1 dB-Hz.
constexpr Tolerance kMsm4Tol{0.02, 0.005, 0.002, 1.0, false};
constexpr Tolerance kMsm5Tol{0.02, 0.005, 0.002, 1.0, true};

void expect_full_match(const Comparison& c, int min_epochs, bool check_half_cycle = true) {
  EXPECT_GE(c.epochs, min_epochs);
  // Every reference signal of the carried systems arrives (convbin and str2str share RTKLIB's
  // UBX signal mapping, so nothing but a decoder bug can lose one).
  EXPECT_EQ(c.signals, c.ref_signals);
  EXPECT_EQ(c.lost, 0);
  EXPECT_GT(c.pr, 1000);
  EXPECT_GT(c.cp, 1000);
  EXPECT_EQ(c.unexplained_cycle_jumps, 0);
  if (check_half_cycle) {
    EXPECT_EQ(c.half_cycle_mismatch, 0);
  }
}

TEST_F(Str2strTest, Msm7ObservationsEqualConvbinRinex) {
  const Collector c = decode(g_data->rtcm_msm7);
  const Comparison cmp =
      compare(c.epochs, g_data->ref_obs, g_data->rtklib_msm7, kMsm7Tol, "GRECJ", true);
  expect_full_match(cmp, 180);
  EXPECT_GT(cmp.doppler, 1000);
  EXPECT_GT(cmp.cn0, 1000);
  // Against RTKLIB's decoding of the very same bytes: equal to its printed precision, phase
  // ambiguities included (its LLI bit 1 follows its own lock bookkeeping, not DF420 alone, so
  // the half-cycle flag is checked against the UBX reference above instead).
  constexpr Tolerance kPrinted{0.0011, 0.0011, 0.0011, 0.001, true};
  expect_full_match(
      compare(c.epochs, g_data->rtklib_msm7, g_data->rtklib_msm7, kPrinted, "GRECJ", false), 180,
      false);
  // Each of the 186 epochs of the log is one ObsEpoch built from five MSMs.
  EXPECT_EQ(c.epochs.size(), g_data->ref_obs.epochs.size());
  EXPECT_EQ(c.msm_count.at(1077), static_cast<int>(c.epochs.size()));
}

TEST_F(Str2strTest, ByteAtATimeFeedGivesTheSameEpochs) {
  const Collector whole = decode(g_data->rtcm_msm7);
  const Collector bytes = decode(g_data->rtcm_msm7, 1);
  const Collector odd = decode(g_data->rtcm_msm7, 997);
  ASSERT_EQ(whole.epochs.size(), bytes.epochs.size());
  ASSERT_EQ(whole.epochs.size(), odd.epochs.size());
  for (std::size_t i = 0; i < whole.epochs.size(); ++i) {
    ASSERT_EQ(whole.epochs[i].t, bytes.epochs[i].t);
    ASSERT_EQ(whole.epochs[i].sats.size(), bytes.epochs[i].sats.size());
    ASSERT_EQ(whole.epochs[i].sats.size(), odd.epochs[i].sats.size());
  }
}

TEST_F(Str2strTest, Msm4AndMsm5ObservationsEqualConvbinRinex) {
  const Collector c4 = decode(g_data->rtcm_msm4);
  expect_full_match(
      compare(c4.epochs, g_data->ref_obs, g_data->rtklib_msm4, kMsm4Tol, "GRECJ", true), 180);
  const Collector c5 = decode(g_data->rtcm_msm5);
  const Comparison cmp5 =
      compare(c5.epochs, g_data->ref_obs, g_data->rtklib_msm5, kMsm5Tol, "GRECJ", true);
  expect_full_match(cmp5, 180);
  EXPECT_GT(cmp5.doppler, 1000);
}

TEST_F(Str2strTest, StationAndDescriptorMessages) {
  const Collector c = decode(g_data->rtcm_msm7);
  ASSERT_FALSE(c.stations.empty()) << "no 1005 in str2str's output";
  const rtcm3::StationArp& s = c.stations.front();
  EXPECT_EQ(s.message_type, 1005);
  EXPECT_EQ(s.station_id, 2003);
  // 0.1 mm resolution of DF025-DF027 against the -px values given to str2str.
  EXPECT_NEAR(s.ecef_m[0], std::stod(kStaX), 1e-4);
  EXPECT_NEAR(s.ecef_m[1], std::stod(kStaY), 1e-4);
  EXPECT_NEAR(s.ecef_m[2], std::stod(kStaZ), 1e-4);
  ASSERT_FALSE(c.descriptors.empty()) << "no 1033 in str2str's output";
  const rtcm3::Descriptor& d = c.descriptors.front();
  EXPECT_EQ(d.message_type, 1033);
  EXPECT_EQ(d.station_id, 2003);
  EXPECT_EQ(d.antenna_descriptor, "TRM59800.00");
  EXPECT_EQ(d.antenna_serial, "1234");
  EXPECT_EQ(d.receiver_type, "ZED-F9P");
  EXPECT_EQ(d.firmware_version, "1.32");
  EXPECT_EQ(d.receiver_serial, "5678");
}

// Relative agreement of two broadcast parameters (both come from the same quantised bits).
void expect_same(double got, double want, const std::string& what) {
  EXPECT_LE(std::abs(got - want), 1e-11 * std::max(1.0, std::abs(want)) + 1e-20) << what;
}

TEST_F(Str2strTest, EphemeridesEqualConvbinNav) {
  const Collector c = decode(g_data->rtcm_msm7);
  const NavData& ref = g_data->ref_nav;
  std::map<Constellation, int> matched;
  for (const rtcm3::KeplerMessage& m : c.kepler) {
    const KeplerEphemeris& e = m.eph;
    const KeplerEphemeris* r = nullptr;
    for (const KeplerEphemeris& k : ref.kepler) {
      if (k.sat == e.sat && k.toe == e.toe && k.iode == e.iode) r = &k;
    }
    ASSERT_NE(r, nullptr) << e.sat.to_string() << " toe " << to_iso_string(e.toe, TimeSystem::kGpst)
                          << " from " << m.message_type << " is not in convbin's nav file";
    ++matched[e.sat.sys];
    const std::string w = e.sat.to_string() + " " + std::to_string(m.message_type) + " ";
    EXPECT_EQ(e.toc, r->toc) << w << "toc";
    EXPECT_EQ(e.week, r->week) << w << "week";
    expect_same(e.toe_s, r->toe_s, w + "toe_s");
    expect_same(e.af0_s, r->af0_s, w + "af0");
    expect_same(e.af1, r->af1, w + "af1");
    expect_same(e.af2_per_s, r->af2_per_s, w + "af2");
    expect_same(e.crs_m, r->crs_m, w + "crs");
    expect_same(e.delta_n_rad_s, r->delta_n_rad_s, w + "delta_n");
    expect_same(e.m0_rad, r->m0_rad, w + "m0");
    expect_same(e.cuc_rad, r->cuc_rad, w + "cuc");
    expect_same(e.e, r->e, w + "e");
    expect_same(e.cus_rad, r->cus_rad, w + "cus");
    expect_same(e.sqrt_a, r->sqrt_a, w + "sqrt_a");
    expect_same(e.cic_rad, r->cic_rad, w + "cic");
    expect_same(e.omega0_rad, r->omega0_rad, w + "omega0");
    expect_same(e.cis_rad, r->cis_rad, w + "cis");
    expect_same(e.i0_rad, r->i0_rad, w + "i0");
    expect_same(e.crc_m, r->crc_m, w + "crc");
    expect_same(e.omega_rad, r->omega_rad, w + "omega");
    expect_same(e.omega_dot_rad_s, r->omega_dot_rad_s, w + "omega_dot");
    expect_same(e.idot_rad_s, r->idot_rad_s, w + "idot");
    expect_same(e.tgd_s[0], r->tgd_s[0], w + "tgd0");
    expect_same(e.tgd_s[1], r->tgd_s[1], w + "tgd1");
    expect_same(e.sv_accuracy_m, r->sv_accuracy_m, w + "accuracy");
    expect_same(e.health, r->health, w + "health");
    expect_same(e.iodc, r->iodc, w + "iodc");
    if (e.sat.sys != Constellation::kBeidou) {
      expect_same(e.codes_on_l2, r->codes_on_l2, w + "codes on L2");
    }
  }
  EXPECT_GT(matched[Constellation::kGps], 5);
  EXPECT_GT(matched[Constellation::kBeidou], 5);
  EXPECT_GT(matched[Constellation::kQzss], 0);
  int glo = 0;
  for (const rtcm3::GlonassMessage& m : c.glonass) {
    const GlonassEphemeris& g = m.eph;
    ASSERT_TRUE(m.time_resolved);
    const GlonassEphemeris* r = nullptr;
    for (const GlonassEphemeris& k : ref.glonass) {
      if (k.sat == g.sat && k.toe == g.toe) r = &k;
    }
    ASSERT_NE(r, nullptr) << g.sat.to_string() << " toe " << to_iso_string(g.toe, TimeSystem::kGpst)
                          << " is not in convbin's nav file";
    ++glo;
    const std::string w = g.sat.to_string() + " 1020 ";
    for (std::size_t k = 0; k < 3; ++k) {
      expect_same(g.pos_m[k], r->pos_m[k], w + "pos");
      expect_same(g.vel_m_s[k], r->vel_m_s[k], w + "vel");
      expect_same(g.acc_m_s2[k], r->acc_m_s2[k], w + "acc");
    }
    expect_same(g.tau_n_s, r->tau_n_s, w + "-TauN");
    expect_same(g.gamma_n, r->gamma_n, w + "GammaN");
    EXPECT_EQ(g.freq_channel, r->freq_channel) << w;
    EXPECT_EQ(g.health, r->health) << w;
    EXPECT_EQ(g.age_days, r->age_days) << w;
  }
  EXPECT_GT(glo, 3);
}

// --- NTRIP against str2str's caster (v1) --------------------------------------------------------

// Reads from `client` into `parser` until `done()` or the time runs out.
void pump(rtcm3::NtripClient* client, rtcm3::Parser* parser, int max_ms,
          const std::function<bool()>& done) {
  std::vector<std::byte> buf(4096);
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(max_ms);
  while (std::chrono::steady_clock::now() < until && !done()) {
    RxChunk chunk;
    const ReadStatus st = client->read(buf, 200, &chunk);
    if (st == ReadStatus::kData) {
      EXPECT_GT(chunk.rx_mono_ns, 0);
      parser->feed(std::span<const std::byte>(buf.data(), chunk.size));
    }
  }
}

TEST_F(Str2strTest, NtripV1FromStr2strCasterEqualsConvbinRinex) {
  Listener ubx_in;
  ASSERT_TRUE(ubx_in.ok());
  const std::uint16_t caster_port = testing::free_port();
  ChildProcess str2str;
  ASSERT_TRUE(str2str.start(
      str2str_args(ubx_in.port(),
                   "ntripc://canyon:s3cret-pw@:" + std::to_string(caster_port) + "/BLOCKZ#rtcm3",
                   "1077,1087,1097,1127,1005(1)"),
      g_data->dir->file("ntripc.log")));

  rtcm3::NtripOptions opt;
  opt.port = caster_port;
  opt.mountpoint = "BLOCKZ";
  opt.user = "canyon";
  opt.password = "s3cret-pw";
  opt.version = 1;
  opt.initial_backoff_ms = 100;
  opt.max_backoff_ms = 400;
  rtcm3::NtripClient client(opt);
  // The caster needs a moment to listen: retry with the client's own backoff.
  bool connected = client.open().ok();
  for (int k = 0; k < 50 && !connected; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    connected = client.open().ok();
  }
  ASSERT_TRUE(connected) << client.last_error();
  EXPECT_EQ(client.protocol_version(), 1);

  // Only now feed the UBX, so that the whole log flows through the connected client.
  std::thread feeder([&] { serve_ubx(&ubx_in, g_data->ubx); });
  Collector c;
  rtcm3::Parser parser(&c);
  parser.set_approx_time(approx_time());
  const std::size_t want = g_data->ref_obs.epochs.size();
  pump(&client, &parser, 20000, [&] { return c.epochs.size() >= want; });
  feeder.join();
  client.close();
  str2str.stop();
  parser.finish();

  EXPECT_EQ(parser.stats().bad_checksum, 0u);
  EXPECT_FALSE(c.stations.empty());
  const Comparison cmp =
      compare(c.epochs, g_data->ref_obs, g_data->rtklib_msm7, kMsm7Tol, "GREC", true);
  expect_full_match(cmp, static_cast<int>(want) - 2);
}

TEST_F(Str2strTest, WrongPasswordGives401AndRetriesWithBackoff) {
  Listener ubx_in;
  const std::uint16_t caster_port = testing::free_port();
  ChildProcess str2str;
  ASSERT_TRUE(str2str.start(
      str2str_args(ubx_in.port(),
                   "ntripc://canyon:right-pw@:" + std::to_string(caster_port) + "/BLOCKZ#rtcm3",
                   "1077"),
      g_data->dir->file("ntripc401.log")));
  rtcm3::NtripOptions opt;
  opt.port = caster_port;
  opt.mountpoint = "BLOCKZ";
  opt.user = "canyon";
  opt.password = "wrong-pw-XYZ";
  opt.version = 1;
  opt.initial_backoff_ms = 200;
  opt.max_backoff_ms = 1600;
  ASSERT_TRUE(testing::wait_for_port(caster_port, 5000)) << "str2str caster did not listen";
  rtcm3::NtripClient client(opt);
  const Result<bool> r = client.open();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("401"), std::string::npos) << r.error().message;
  EXPECT_EQ(r.error().message.find("wrong-pw-XYZ"), std::string::npos);
  EXPECT_EQ(r.error().message.find(rtcm3::base64_encode("canyon:wrong-pw-XYZ")), std::string::npos);
  EXPECT_EQ(client.describe().find("wrong-pw-XYZ"), std::string::npos);

  // read() keeps retrying on its own, backing off 200, 400, 800 ... ms, and never crashes.
  const std::uint64_t failures0 = client.failed_attempts();
  const int backoff0 = client.current_backoff_ms();
  std::vector<std::byte> buf(1024);
  std::vector<double> error_times_s;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(2000)) {
    RxChunk chunk;
    const ReadStatus st = client.read(buf, 100, &chunk);
    ASSERT_NE(st, ReadStatus::kData);
    if (st == ReadStatus::kError) {
      error_times_s.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      EXPECT_NE(client.last_error().find("401"), std::string::npos) << client.last_error();
      EXPECT_EQ(client.last_error().find("wrong-pw-XYZ"), std::string::npos);
    }
  }
  // Retries after 200, 400 and 800 ms waits: at ~0.2 s, ~0.6 s and ~1.4 s; the next is due
  // 1.6 s later, after the 2 s window.
  ASSERT_EQ(error_times_s.size(), 3u);
  EXPECT_GE(error_times_s[0], 0.18);
  EXPECT_GE(error_times_s[1] - error_times_s[0], 0.38);
  EXPECT_GE(error_times_s[2] - error_times_s[1], 0.78);
  EXPECT_EQ(client.failed_attempts(), failures0 + 3);
  EXPECT_EQ(client.current_backoff_ms(), 1600);
  EXPECT_GT(client.current_backoff_ms(), backoff0);
  str2str.stop();
}

}  // namespace
}  // namespace canyon
