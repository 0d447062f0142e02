// canyond --replay DIR end to end: systemd notify protocol, NMEA file output, no epoch lost.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

// Binds a datagram socket like systemd's NOTIFY_SOCKET and collects every message sent to it.
class NotifyHarness {
 public:
  NotifyHarness() {
    path_ = (fs::temp_directory_path() / ("canyon_notify_" + std::to_string(getpid()))).string();
    fs::remove(path_);
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path_.c_str());
    ok_ = fd_ >= 0 && bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  }
  ~NotifyHarness() {
    if (fd_ >= 0) close(fd_);
    fs::remove(path_);
  }
  bool ok() const { return ok_; }
  const std::string& path() const { return path_; }
  std::vector<std::string> drain() {
    std::vector<std::string> messages;
    char buf[4096];
    for (;;) {
      const ssize_t n = recv(fd_, buf, sizeof(buf), 0);
      if (n <= 0) break;
      messages.emplace_back(buf, static_cast<std::size_t>(n));
    }
    return messages;
  }

 private:
  std::string path_;
  int fd_ = -1;
  bool ok_ = false;
};

TEST(DaemonReplay, UrbanNavThroughQueueAndEstimatorThread) {
  const std::string rel = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  CANYON_REQUIRE_SHARED(rel);
  const std::string obs = testing::shared_data(rel);
  const std::string n1 = testing::shared_data("urbannav_hk_20190428_tst/hksc1180.19n");
  const std::string n2 = testing::shared_data("urbannav_hk_20190428_tst/hksc1180.19b");

  // The epoch count comes from our RINEX reader; the daemon must account for every one.
  auto text = read_file(obs);
  ASSERT_TRUE(text.ok());
  auto file = parse_rinex_obs(*text, obs);
  ASSERT_TRUE(file.ok());
  const std::size_t n_epochs = file->epochs.size();
  ASSERT_GT(n_epochs, 1000u);

  NotifyHarness notify;
  ASSERT_TRUE(notify.ok());
  // A replay folder as `canyond --replay DIR` takes it: rover.obs + the navigation files.
  const fs::path dir = fs::temp_directory_path() / ("canyond_replay_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::create_symlink(obs, dir / "rover.obs.gz");
  fs::create_symlink(n1, dir / "hksc1180.19n");
  fs::create_symlink(n2, dir / "hksc1180.19b");
  const fs::path out = dir / "out.nmea";
  const fs::path config = dir / "canyond.yaml";
  std::ofstream(config) << "estimator:\n  mode: wls\n  output_rate_hz: 0\n"
                        << "outputs:\n  dds:\n    enabled: false\n  nmea:\n    enabled: true\n"
                        << "    target: file:" << out.string() << "\n";
  const std::string cmd = "NOTIFY_SOCKET=" + notify.path() + " " + std::string(CANYON_BIN_DIR) +
                          "/canyond --config " + config.string() + " --replay " + dir.string() +
                          " --fast 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;

  const auto messages = notify.drain();
  ASSERT_GE(messages.size(), 2u);
  EXPECT_NE(messages.front().find("READY=1"), std::string::npos) << messages.front();
  EXPECT_NE(messages.back().find("STOPPING=1"), std::string::npos) << messages.back();

  std::ifstream in(out);
  std::string line;
  std::size_t gga = 0, nofix = 0;
  while (std::getline(in, line)) {
    if (line.rfind("$GNGGA", 0) == 0 || line.rfind("$GPGGA", 0) == 0) ++gga;
    if (line.rfind("$PCNYN", 0) == 0) ++nofix;
  }
  fs::remove_all(dir);
  // Batch replay applies back-pressure: every epoch is published, as a fix or with its reason.
  EXPECT_EQ(gga + nofix, n_epochs);
  EXPECT_GT(static_cast<double>(gga), 0.98 * static_cast<double>(n_epochs));
}

// canyond with its default integrity section (the street overbound table compiled in and
// integrity.inflate_covariance on): its published sigmas are the inflated ones (larger than with
// overbound_table: none and no inflation, never smaller), and `canyon solve --mode auto` with the
// same config writes the same JSON lines byte for byte (one builder, one monitor).
TEST(DaemonReplay, OverboundTableInflatesThePublishedSigmasAsCanyonSolveDoes) {
  const std::string rel = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  CANYON_REQUIRE_SHARED(rel);
  const fs::path dir = fs::temp_directory_path() / ("canyond_inflate_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "replay");
  fs::create_symlink(testing::shared_data(rel), dir / "replay" / "rover.obs.gz");
  for (const char* n : {"hksc1180.19n", "hksc1180.19b"}) {
    fs::create_symlink(testing::shared_data(std::string("urbannav_hk_20190428_tst/") + n),
                       dir / "replay" / n);
  }
  const std::string bin = CANYON_BIN_DIR;
  const auto run = [&](const std::string& name, const std::string& integrity) {
    const fs::path config = dir / (name + ".yaml");
    std::ofstream(config) << "estimator:\n  mode: wls\n  systems: GC\n  output_rate_hz: 0\n"
                          << integrity << "outputs:\n  dds:\n    enabled: false\n"
                          << "  json:\n    enabled: true\n    health: false\n    path: "
                          << (dir / (name + ".jsonl")).string() << "\n";
    const std::string cmd = bin + "/canyond --config " + config.string() + " --replay " +
                            (dir / "replay").string() + " --fast 2>/dev/null";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    return testing::lines_of(testing::slurp(dir / (name + ".jsonl")));
  };
  const auto plain =
      run("plain", "integrity:\n  inflate_covariance: false\n  overbound_table: none\n");
  const auto inflated = run("inflated", "");
  ASSERT_EQ(plain.size(), inflated.size());
  int larger = 0, fixes = 0;
  for (std::size_t i = 0; i < plain.size(); ++i) {
    if (plain[i].find("\"type\":\"solution\"") == std::string::npos) continue;
    if (plain[i].find("\"sd_n_m\"") == std::string::npos) continue;
    ++fixes;
    const double a = std::hypot(testing::number_after(plain[i], "sd_e_m"),
                                testing::number_after(plain[i], "sd_n_m"));
    const double b = std::hypot(testing::number_after(inflated[i], "sd_e_m"),
                                testing::number_after(inflated[i], "sd_n_m"));
    EXPECT_GE(b, a - 1e-3) << i;
    larger += b > 1.05 * a ? 1 : 0;
  }
  std::printf("[ inflate ] %d of %d fixes published with a larger 2-D sigma\n", larger, fixes);
  EXPECT_GT(fixes, 1000);
  EXPECT_GT(larger, fixes / 2);
  // The same configuration offline.
  const fs::path auto_json = dir / "auto.jsonl";
  const std::string solve =
      bin + "/canyon solve --quiet --mode auto --canyond-config " +
      (dir / "inflated.yaml").string() + " --obs " + (dir / "replay" / "rover.obs.gz").string() +
      " --nav " + (dir / "replay" / "hksc1180.19n").string() + " --nav " +
      (dir / "replay" / "hksc1180.19b").string() + " --out " + (dir / "auto.pos").string() +
      " --json " + auto_json.string() + " 2>/dev/null";
  ASSERT_EQ(std::system(solve.c_str()), 0) << solve;
  EXPECT_TRUE(testing::slurp(dir / "inflated.jsonl") == testing::slurp(auto_json))
      << "canyond and canyon solve --mode auto differ";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
