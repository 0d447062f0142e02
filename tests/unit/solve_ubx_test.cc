// `canyon solve --ubx`: a u-blox log solves like RTKLIB's RINEX of the same log (shipped RTKCONV-EX
// conversion, and Debian's convbin run here as an independent RAWX + SFRBX decoder).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>

#include "core/geo/geodesy.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

const std::string kBlockz = "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz";
const std::string kUbx = kBlockz + ".ubx.gz";
const std::string kObs = kBlockz + ".obs.gz";
const std::string kNav = kBlockz + ".nav";

// Runs a shell command; its exit status and what it printed on stdout and stderr.
std::pair<int, std::string> run(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (p == nullptr) return {-1, out};
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int status = ::pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

struct PosRecord {
  Eigen::Vector3d ecef_m;
  int ns = 0;
};

// The records of an RTKLIB .pos file keyed by "week tow" as printed.
std::map<std::string, PosRecord> read_pos(const std::string& path) {
  std::map<std::string, PosRecord> out;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '%') continue;
    std::istringstream s(line);
    std::string week, tow;
    double lat = 0.0, lon = 0.0, h = 0.0;
    int q = 0, ns = 0;
    if (!(s >> week >> tow >> lat >> lon >> h >> q >> ns)) continue;
    const Eigen::Vector3d llh(lat * M_PI / 180.0, lon * M_PI / 180.0, h);
    out[week + " " + tow] = {geo::llh_to_ecef(llh), ns};
  }
  return out;
}

class SolveUbx : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/canyon_solve_ubx_XXXXXX";
    ASSERT_NE(::mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    canyon_ = std::string(CANYON_BIN_DIR) + "/canyon";
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  // `canyon solve ARGS --out DIR/NAME`; the records written.
  std::map<std::string, PosRecord> solve(const std::string& args, const std::string& name) {
    const std::string out = dir_ + "/" + name;
    const auto [rc, text] = run(canyon_ + " solve --quiet " + args + " --out " + out);
    EXPECT_EQ(rc, 0) << text;
    return read_pos(out);
  }
  // Every epoch of `a` is in `b` with the same satellite count and within 1 cm; the largest
  // difference.
  static double compare(const std::map<std::string, PosRecord>& a,
                        const std::map<std::string, PosRecord>& b) {
    EXPECT_EQ(a.size(), b.size());
    double worst_m = 0.0;
    for (const auto& [t, ra] : a) {
      const auto it = b.find(t);
      if (it == b.end()) {
        ADD_FAILURE() << "epoch " << t << " only in one solution";
        continue;
      }
      EXPECT_EQ(ra.ns, it->second.ns) << t;
      const double d = (ra.ecef_m - it->second.ecef_m).norm();
      EXPECT_LT(d, 0.01) << t;
      worst_m = std::max(worst_m, d);
    }
    return worst_m;
  }
  std::string dir_, canyon_;
};

// Observations from RXM-RAWX against RTKLIB's RINEX obs of the same log, with the same
// navigation (the shipped nav file replaces the log's SFRBX ephemerides when given). The RINEX
// prints pseudoranges to the millimetre, so the fixes differ by about that.
TEST_F(SolveUbx, RawxSolvesLikeTheShippedRinex) {
  CANYON_REQUIRE_SHARED(kUbx);
  CANYON_REQUIRE_SHARED(kObs);
  CANYON_REQUIRE_SHARED(kNav);
  const std::string nav = " --nav " + testing::shared_data(kNav);
  const auto ubx = solve("--ubx " + testing::shared_data(kUbx) + nav, "ubx.pos");
  const auto rinex = solve("--obs " + testing::shared_data(kObs) + nav, "rinex.pos");
  ASSERT_EQ(rinex.size(), 186u);  // every RXM-RAWX epoch of the log solved (SOURCES.md: 186)
  const double worst_m = compare(ubx, rinex);
  std::printf("--ubx vs RTKCONV-EX RINEX: %zu epochs, largest difference %.2f mm\n", ubx.size(),
              worst_m * 1e3);
}

// The log's own navigation (RXM-SFRBX) and observations against Debian's convbin (RTKLIB 2.4.3)
// conversion of the same bytes, solved as RINEX. Independence limit: convbin writes no Galileo
// record for the F9P's I/NAV stream and no BeiDou Klobuchar set (which our D1 decoder keeps and
// the solver applies), so Galileo and BeiDou stay out; GPS, GLONASS and QZSS are compared.
TEST_F(SolveUbx, LogNavigationSolvesLikeConvbin) {
  CANYON_REQUIRE_SHARED(kUbx);
  if (!fs::exists("/usr/bin/convbin")) GTEST_SKIP() << "Debian convbin (package rtklib) missing";
  const Result<std::string> bytes = read_file(testing::shared_data(kUbx));
  ASSERT_TRUE(bytes.ok()) << bytes.error().message;
  {
    std::ofstream f(dir_ + "/in.ubx", std::ios::binary);
    f.write(bytes->data(), static_cast<std::streamsize>(bytes->size()));
  }
  const auto [rc, text] = run("/usr/bin/convbin -r ubx -v 3.04 -od -os -oi -ot -ol -n " + dir_ +
                              "/cb.nav -o " + dir_ + "/cb.obs " + dir_ + "/in.ubx");
  ASSERT_EQ(rc, 0) << text;
  const auto ubx = solve("--systems GRJ --ubx " + testing::shared_data(kUbx), "ubx.pos");
  const auto convbin =
      solve("--systems GRJ --obs " + dir_ + "/cb.obs --nav " + dir_ + "/cb.nav", "convbin.pos");
  EXPECT_GT(convbin.size(), 180u);
  const double worst_m = compare(ubx, convbin);
  std::printf("--ubx (SFRBX navigation) vs convbin: %zu epochs, largest difference %.2f mm\n",
              ubx.size(), worst_m * 1e3);
}

TEST_F(SolveUbx, InputSelectionErrorsSayWhatIsWrong) {
  CANYON_REQUIRE_SHARED(kObs);
  const std::string out = " --out " + dir_ + "/x.pos";
  const std::string obs = testing::shared_data(kObs);
  auto [rc, text] = run(canyon_ + " solve --ubx " + obs + out);
  EXPECT_NE(rc, 0);
  EXPECT_NE(text.find("not a UBX log"), std::string::npos) << text;
  std::tie(rc, text) = run(canyon_ + " solve --obs " + obs + out);
  EXPECT_NE(rc, 0);
  EXPECT_NE(text.find("--obs needs --nav"), std::string::npos) << text;
  std::tie(rc, text) = run(canyon_ + " solve" + out);
  EXPECT_NE(rc, 0);
  EXPECT_NE(text.find("exactly one of --obs"), std::string::npos) << text;
  std::tie(rc, text) = run(canyon_ + " solve --mode rtk --ubx " + obs + out);
  EXPECT_NE(rc, 0);
  EXPECT_NE(text.find("not --ubx"), std::string::npos) << text;
}

}  // namespace
}  // namespace canyon
