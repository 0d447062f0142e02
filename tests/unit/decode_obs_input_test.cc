// Observation input (tools/lib/obs_input.h): the same epochs and solutions from a UBX log as from
// RTKLIB's RINEX of it, and from an RTCM3 stream that RTKLIB's str2str made of the same log.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/spp.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/lib/obs_input.h"

namespace canyon {
namespace {

// The PolyU Block Z recording and RTKLIB's conversions of it, by file extension (SOURCES.md).
std::string blockz(const char* extension) {
  return std::string("ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz") + extension;
}
const std::string kBlockzUbx = blockz(".ubx.gz");
const std::string kBlockzObs = blockz(".obs.gz");
const std::string kBlockzNav = blockz(".nav");

// The shipped RINEX was written by RTKCONV-EX 2.5.0 (demo5): one 'X' code per band and phases
// kept up to cpStdev index 14 on F9 receivers (see ubx_rinex_compare_test).
ObsInputOptions demo5() {
  ObsInputOptions o;
  o.ubx.combine_codes = true;
  o.ubx.max_cp_stdev = 5;
  o.ubx.max_cp_stdev_f9 = 14;
  return o;
}

std::vector<PositionSolution> solve_all(const ObsInput& in, const NavData& nav) {
  const EphemerisStore store(nav);
  WlsStage wls{SppOptions{}};
  std::vector<PositionSolution> out;
  for (const ObsEpoch& e : in.epochs) {
    EpochContext ctx;
    ctx.rover = &e;
    ctx.ephemerides = &store;
    PositionSolution sol;
    wls.process(ctx, &sol);
    out.push_back(sol);
  }
  return out;
}

TEST(ObsInput, ChoosesTheReaderByContent) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  const Result<ObsInput> ubx = load_obs_input(testing::shared_data(kBlockzUbx));
  ASSERT_TRUE(ubx.ok()) << ubx.error().message;
  EXPECT_EQ(ubx->format, ObsInputFormat::kUbx);
  EXPECT_EQ(ubx->epochs.size(), 186u);  // RXM-RAWX 186 epochs (SOURCES.md)
  EXPECT_FALSE(ubx->nav.kepler.empty());
  EXPECT_FALSE(ubx->nav.glonass.empty());
  const Result<ObsInput> rinex = load_obs_input(testing::shared_data(kBlockzObs));
  ASSERT_TRUE(rinex.ok()) << rinex.error().message;
  EXPECT_EQ(rinex->format, ObsInputFormat::kRinex);
  EXPECT_EQ(rinex->epochs.size(), 186u);
  EXPECT_TRUE(rinex->nav.kepler.empty());
  EXPECT_GT(rinex->approx_pos_m.norm(), 6.3e6);  // APPROX POSITION XYZ of the header

  const Result<ObsInput> nav = load_obs_input(testing::shared_data(kBlockzNav));
  ASSERT_FALSE(nav.ok());
  EXPECT_NE(nav.error().message.find("navigation file"), std::string::npos) << nav.error().message;
  const Result<ObsInput> junk = load_obs_input_bytes("hello, world\n", "junk.txt");
  ASSERT_FALSE(junk.ok());
  EXPECT_NE(junk.error().message.find("junk.txt"), std::string::npos);
  const Result<ObsInput> missing = load_obs_input("/nonexistent/x.ubx");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("/nonexistent/x.ubx"), std::string::npos);
}

// The acceptance item of issue 3: solving the UBX log (observations from RAWX, ephemerides from
// SFRBX) gives the solution of solving RTKLIB's RINEX obs + nav of the same log.
TEST(ObsInput, UbxLogSolvesLikeItsRtklibRinex) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  CANYON_REQUIRE_SHARED(kBlockzObs);
  CANYON_REQUIRE_SHARED(kBlockzNav);
  const Result<ObsInput> ubx = load_obs_input(testing::shared_data(kBlockzUbx), demo5());
  ASSERT_TRUE(ubx.ok()) << ubx.error().message;
  const Result<ObsInput> rinex = load_obs_input(testing::shared_data(kBlockzObs));
  ASSERT_TRUE(rinex.ok()) << rinex.error().message;
  const Result<std::string> nav_text = read_file(testing::shared_data(kBlockzNav));
  ASSERT_TRUE(nav_text.ok());
  const Result<NavData> rinex_nav = parse_rinex_nav(*nav_text, kBlockzNav);
  ASSERT_TRUE(rinex_nav.ok()) << rinex_nav.error().message;

  // RTKCONV-EX wrote no IONOSPHERIC CORR / LEAP SECONDS header lines into its nav file, so the
  // RINEX solve runs on the default Klobuchar set; the UBX solve gets the same navigation
  // content: the ephemerides from SFRBX, without the iono parameters our decoder also found
  // (the log's QZSS page 18).
  NavData ubx_nav = ubx->nav;
  ASSERT_FALSE(rinex_nav->gps_iono.valid);
  ASSERT_FALSE(rinex_nav->bds_iono.valid);
  ASSERT_FALSE(rinex_nav->qzss_iono.valid);
  ubx_nav.gps_iono = rinex_nav->gps_iono;
  ubx_nav.bds_iono = rinex_nav->bds_iono;
  ubx_nav.qzss_iono = rinex_nav->qzss_iono;
  ubx_nav.leap_seconds = rinex_nav->leap_seconds;
  const std::vector<PositionSolution> a = solve_all(*ubx, ubx_nav);
  const std::vector<PositionSolution> b = solve_all(*rinex, *rinex_nav);
  ASSERT_EQ(ubx->epochs.size(), rinex->epochs.size());
  ASSERT_EQ(a.size(), b.size());
  int solved = 0;
  double worst_m = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    // RINEX prints the time tag to 100 ns.
    EXPECT_NEAR(ubx->epochs[i].t - rinex->epochs[i].t, 0.0, 1e-7) << i;
    ASSERT_EQ(a[i].status, b[i].status) << i;
    if (a[i].status != SolutionStatus::kOk) continue;
    ++solved;
    EXPECT_EQ(a[i].n_used, b[i].n_used) << i;
    const double d = (a[i].ecef_m - b[i].ecef_m).norm();
    worst_m = std::max(worst_m, d);
    EXPECT_LT(d, 1e-3) << "epoch " << i;
  }
  EXPECT_GT(solved, 180);
  std::printf("UBX vs RINEX SPP: %d epochs solved, largest difference %.3g m\n", solved, worst_m);
}

// RTKLIB's str2str re-encodes the UBX log as RTCM3 MSM7 + ephemerides; read back through the
// observation input, its pseudoranges and C/N0 equal the RAWX ones within MSM7 resolution.
TEST(ObsInput, Rtcm3FromStr2strCarriesTheUbxObservations) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  ASSERT_EQ(std::system("command -v str2str >/dev/null 2>&1"), 0)
      << "Debian's rtklib (str2str) is required: tools/install-deps.sh";
  char dir_tmpl[] = "/tmp/canyon_obs_input_XXXXXX";
  ASSERT_NE(mkdtemp(dir_tmpl), nullptr);
  const std::string dir = dir_tmpl;
  const Result<std::string> bytes = read_file(testing::shared_data(kBlockzUbx));
  ASSERT_TRUE(bytes.ok());
  {
    std::ofstream f(dir + "/in.ubx", std::ios::binary);
    f.write(bytes->data(), static_cast<std::streamsize>(bytes->size()));
  }
  // str2str does not exit at the end of a file input: wait for its status line to report the
  // end, then stop it with SIGINT (it closes the output cleanly on that).
  const std::string cmd = "cd '" + dir +
                          "' && (str2str -in file://in.ubx#ubx -out file://out.rtcm3#rtcm3 "
                          "-msg 1077,1087,1097,1117,1127,1019,1020,1042,1046 >log 2>&1 & pid=$!; "
                          "for i in $(seq 1 600); do grep -q ' end' log && break; sleep 0.1; done; "
                          "kill -INT $pid; wait $pid)";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const Result<ObsInput> rtcm = load_obs_input(dir + "/out.rtcm3");
  const Result<ObsInput> ubx = load_obs_input(testing::shared_data(kBlockzUbx));
  std::filesystem::remove_all(dir);
  ASSERT_TRUE(rtcm.ok()) << rtcm.error().message;
  ASSERT_TRUE(ubx.ok()) << ubx.error().message;
  EXPECT_EQ(rtcm->format, ObsInputFormat::kRtcm3);
  EXPECT_EQ(rtcm->epochs.size(), ubx->epochs.size());
  EXPECT_FALSE(rtcm->nav.kepler.empty());   // 1019 / 1042 / 1046
  EXPECT_FALSE(rtcm->nav.glonass.empty());  // 1020

  // MSM time tags are whole milliseconds; match epochs on that.
  std::map<std::int64_t, const ObsEpoch*> by_ms;
  for (const ObsEpoch& e : ubx->epochs) by_ms[(e.t.ns + 500'000) / 1'000'000] = &e;
  long compared = 0;
  int matched_epochs = 0;
  for (const ObsEpoch& r : rtcm->epochs) {
    const auto it = by_ms.find((r.t.ns + 500'000) / 1'000'000);
    if (it == by_ms.end()) continue;
    ++matched_epochs;
    for (const SatObs& rs : r.sats) {
      for (const SatObs& us : it->second->sats) {
        if (us.sat != rs.sat) continue;
        for (int k = 0; k < rs.n_signals; ++k) {
          const SignalObs& rsig = rs.signals[static_cast<std::size_t>(k)];
          for (int m = 0; m < us.n_signals; ++m) {
            const SignalObs& usig = us.signals[static_cast<std::size_t>(m)];
            if (usig.code_view() != rsig.code_view()) continue;
            if (std::isnan(usig.pseudorange_m) || std::isnan(rsig.pseudorange_m)) continue;
            // MSM7: rough range 1 ms / 1024 plus fine pseudorange at 2^-29 ms (0.56 mm).
            EXPECT_NEAR(rsig.pseudorange_m, usig.pseudorange_m, 1e-3)
                << rs.sat.to_string() << " " << rsig.code_view();
            // MSM7 CNR in 2^-4 dB-Hz, RAWX in whole dB-Hz.
            EXPECT_NEAR(rsig.cn0_dbhz, usig.cn0_dbhz, 0.0625);
            ++compared;
          }
        }
      }
    }
  }
  EXPECT_EQ(matched_epochs, 186);
  EXPECT_GT(compared, 186L * 30);
}

}  // namespace
}  // namespace canyon
