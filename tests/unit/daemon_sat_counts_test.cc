// Satellite counts on a canyon-1 replay (`canyond --replay --fast`, WLS and the RTK ladder): in
// every epoch the satellites used are at most the satellites tracked, in the JSON lines and on
// DDS, and the used count is the number of satellites the same epoch's SatelliteStatus marks used,
// as an independent C subscriber (its own idlc types) reads them: the height-aiding row of the
// fit is no satellite.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "live_daemon.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::lines_of;
using testing::number_after;
using testing::slurp;
using testing::text_after;

class SatCounts : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("canyon_sat_counts_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const std::string bin = CANYON_BIN_DIR;
    sim_ok_ = std::system((bin + "/canyon sim --preset canyon1 --no-lidar --nav " +
                           testing::test_data("nagoya_static/base.nav") +
                           " --start 2024-06-24T08:10:00 --duration 30 --out " +
                           (dir_ / "sim").string() + " >/dev/null 2>&1")
                              .c_str()) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  // canyond --replay --fast in `mode` with JSON lines and DDS (the subscriber up first).
  void run(const std::string& mode) {
    ASSERT_TRUE(sim_ok_) << "canyon sim failed";
    const std::string bin = CANYON_BIN_DIR;
    const std::string src = CANYON_TEST_DATA;
    const std::string xml =
        (fs::path(src) / ".." / ".." / "config" / "cyclonedds-loopback.xml").lexically_normal();
    setenv("CYCLONEDDS_URI", ("file://" + xml).c_str(), 1);
    const int domain = 20 + static_cast<int>(getpid() % 150) + (mode == "wls" ? 0 : 1);
    json_ = dir_ / (mode + ".jsonl");
    const fs::path config = dir_ / (mode + ".yaml");
    std::ofstream(config) << "estimator:\n  mode: " << mode
                          << "\n  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: true\n"
                             "    domain_id: "
                          << domain << "\n    config_path: " << xml
                          << "\n    satellite_status: true\n    wait_for_readers_s: 20\n"
                             "  json:\n    enabled: true\n    path: "
                          << json_.string() << "\n    health: false\n";
    testing::Daemon subscriber;
    sub_ = dir_ / (mode + ".sub.txt");
    ASSERT_TRUE(
        subscriber.start({bin + "/dds_sat_subscriber", std::to_string(domain), "0", "3"}, sub_));
    const fs::path err = dir_ / (mode + ".err");
    ASSERT_EQ(std::system((bin + "/canyond --config " + config.string() + " --replay " +
                           (dir_ / "sim").string() + " --fast 2>" + err.string())
                              .c_str()),
              0)
        << slurp(err);
    EXPECT_TRUE(subscriber.wait_exit(30.0)) << "the subscriber did not finish";
    subscriber.stop(2.0);
  }

  // What the subscriber printed: per NavSolution (in order) used and tracked; per epoch (gpst_ns)
  // the SatelliteStatus entries and how many of them are used.
  struct Nav {
    long long gpst_ns;
    int used, tracked;
  };
  void read_subscriber(std::vector<Nav>* navs, std::map<long long, int>* entries,
                       std::map<long long, int>* used) {
    for (const std::string& l : lines_of(slurp(sub_))) {
      std::istringstream in(l);
      std::string tag;
      in >> tag;
      if (tag == "N") {
        long long gpst_ns = 0;
        int fix_type = 0, quality = 0, mode = 0;
        Nav n{};
        in >> gpst_ns >> fix_type >> quality >> mode >> n.used >> n.tracked;
        ASSERT_TRUE(in) << l;
        n.gpst_ns = gpst_ns;
        navs->push_back(n);
      } else if (tag == "S") {
        long long gpst_ns = 0;
        std::string sat;
        int cls = 0, delay_valid = 0, u = 0;
        double delay = 0.0;
        in >> gpst_ns >> sat >> cls >> delay_valid >> delay >> u;
        ASSERT_TRUE(in) << l;
        ++(*entries)[gpst_ns];
        (*used)[gpst_ns] += u;
      }
    }
  }

  void check(const std::string& mode) {
    run(mode);
    if (HasFatalFailure()) return;
    // JSON: every output with a position.
    std::vector<std::string> solutions;
    int json_fixes = 0, json_more = 0;
    for (const std::string& l : lines_of(slurp(json_))) {
      if (text_after(l, "type") != "solution") continue;
      solutions.push_back(l);
      if (l.find("\"n_used\"") == std::string::npos) continue;
      ++json_fixes;
      const double n_used = number_after(l, "n_used");
      const double n_tracked = number_after(l, "n_tracked");
      if (n_used > n_tracked) ++json_more;
      EXPECT_LE(n_used, n_tracked) << l;
    }
    EXPECT_GE(json_fixes, 25) << mode;
    EXPECT_EQ(json_more, 0) << mode;

    std::vector<Nav> navs;
    std::map<long long, int> entries, used;
    read_subscriber(&navs, &entries, &used);
    if (HasFatalFailure()) return;
    // One NavSolution per output, in order (reliable, keep all, --fast waits for the acks).
    ASSERT_EQ(navs.size(), solutions.size()) << mode;
    int compared = 0;
    for (std::size_t i = 0; i < navs.size(); ++i) {
      const Nav& n = navs[i];
      EXPECT_LE(n.used, n.tracked) << mode << " " << n.gpst_ns;
      const std::string& l = solutions[i];
      if (l.find("\"n_used\"") != std::string::npos) {
        EXPECT_EQ(n.used, static_cast<int>(number_after(l, "n_used"))) << l;
        EXPECT_EQ(n.tracked, static_cast<int>(number_after(l, "n_tracked"))) << l;
      }
      // SatelliteStatus is best effort: compare the epochs it delivered.
      const auto e = entries.find(n.gpst_ns);
      if (e == entries.end() || text_after(l, "kind") != "fix") continue;
      EXPECT_EQ(n.tracked, e->second) << mode << " " << n.gpst_ns;
      EXPECT_EQ(n.used, used[n.gpst_ns]) << mode << " " << n.gpst_ns;
      ++compared;
    }
    EXPECT_GE(compared, 20) << mode;
  }

  static inline fs::path dir_;
  static inline bool sim_ok_ = false;
  fs::path json_, sub_;
};

// The WLS rung: one pseudorange row per satellite plus the height-aiding row (kinematic default).
TEST_F(SatCounts, WlsUsedAreSatellitesNotRows) { check("wls"); }

// The ladder with the simulated base: RTK on top, its satellites are the double-differenced ones.
TEST_F(SatCounts, RtkLadderUsedAtMostTracked) { check("auto"); }

}  // namespace
}  // namespace canyon
