// `canyon decode`, `canyon solve` and `canyond --replay` on damaged .gz inputs: everything before
// the damage comes out exactly as from the same bytes undamaged, the error names the position,
// exit status 3.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/unit/test_data.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

constexpr const char* kUbx = "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.ubx.gz";
constexpr const char* kObs = "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.obs.gz";
constexpr const char* kNav = "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.nav";

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

void write(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    lines.push_back(text.substr(pos, end - pos));
    pos = end + 1;
  }
  return lines;
}

// The .pos records (header lines start with '%').
std::vector<std::string> pos_records(const std::string& path) {
  std::vector<std::string> out;
  for (auto& l : lines_of(slurp(path))) {
    if (!l.empty() && l[0] != '%') out.push_back(l);
  }
  return out;
}

struct CmdResult {
  int status = -1;  // exit status
  std::string out;  // stdout
  std::string err;  // stderr
};

class DamagedGz : public ::testing::Test {
 protected:
  void SetUp() override {
    canyon_ = std::string(CANYON_BIN_DIR) + "/canyon";
    if (!fs::exists(canyon_)) GTEST_SKIP() << canyon_ << " not built";
    if (std::system("gzip --version >/dev/null 2>&1") != 0) GTEST_SKIP() << "gzip(1) missing";
    dir_ = (fs::temp_directory_path() / ("canyon_dgz_" + std::to_string(::getpid()))).string();
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  CmdResult run(const std::string& args) {
    CmdResult r;
    const std::string err = dir_ + "/stderr.txt";
    std::FILE* p = ::popen((canyon_ + " " + args + " 2>" + err).c_str(), "r");
    if (p == nullptr) return r;
    char buf[65536];
    for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) r.out.append(buf, n);
    const int rc = ::pclose(p);
    r.status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    r.err = slurp(err);
    return r;
  }
  // gzip(1)'s output for the first `n` bytes of `gz` (what any inflater can get from them).
  std::string gunzip_head(const std::string& gz, std::size_t n) {
    write(dir_ + "/head.gz", gz.substr(0, n));
    std::FILE* p = ::popen(("gzip -dc '" + dir_ + "/head.gz' 2>/dev/null").c_str(), "r");
    std::string out;
    char buf[65536];
    for (std::size_t k; (k = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, k);
    ::pclose(p);
    return out;
  }
  std::string canyon_, dir_;
};

TEST_F(DamagedGz, DecodeTruncatedUbxGzPrintsEverythingBeforeTheCut) {
  CANYON_REQUIRE_SHARED(kUbx);
  const std::string gz = slurp(testing::shared_data(kUbx));
  constexpr std::size_t kCut = 800000;
  write(dir_ + "/cut.ubx.gz", gz.substr(0, kCut));
  write(dir_ + "/prefix.ubx", gunzip_head(gz, kCut));

  const CmdResult clean = run("decode --quiet '" + testing::shared_data(kUbx) + "'");
  const CmdResult cut = run("decode --quiet '" + dir_ + "/cut.ubx.gz'");
  const CmdResult prefix = run("decode --quiet '" + dir_ + "/prefix.ubx'");
  ASSERT_EQ(clean.status, 0) << clean.err;
  ASSERT_EQ(prefix.status, 0) << prefix.err;
  EXPECT_EQ(cut.status, 3) << cut.err;
  EXPECT_NE(cut.err.find("truncated"), std::string::npos) << cut.err;
  EXPECT_NE(cut.err.find("at compressed byte 800000 of 800000"), std::string::npos) << cut.err;
  // The damaged file decodes exactly like the bytes gzip(1) recovers from it ...
  EXPECT_EQ(cut.out, prefix.out);
  // ... which are the clean decode's first messages.
  const auto c = lines_of(clean.out);
  const auto d = lines_of(cut.out);
  ASSERT_GT(d.size(), 1000u);
  ASSERT_LT(d.size(), c.size());
  EXPECT_TRUE(std::equal(d.begin(), d.end(), c.begin()));
  std::printf("decode: %zu of %zu messages from the truncated file\n", d.size(), c.size());
}

TEST_F(DamagedGz, DecodeCorruptedUbxGzKeepsTheMessagesBeforeTheDamage) {
  CANYON_REQUIRE_SHARED(kUbx);
  std::string gz = slurp(testing::shared_data(kUbx));
  const std::size_t at = gz.size() / 2;
  write(dir_ + "/prefix.ubx", gunzip_head(gz, at));
  for (std::size_t i = at; i < at + 64; ++i) gz[i] = static_cast<char>(0x55);
  write(dir_ + "/bad.ubx.gz", gz);

  const CmdResult bad = run("decode --quiet '" + dir_ + "/bad.ubx.gz'");
  const CmdResult prefix = run("decode --quiet '" + dir_ + "/prefix.ubx'");
  ASSERT_EQ(prefix.status, 0) << prefix.err;
  EXPECT_EQ(bad.status, 3) << bad.err;
  EXPECT_NE(bad.err.find("damaged gzip"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("at compressed byte "), std::string::npos) << bad.err;
  const auto p = lines_of(prefix.out);
  const auto b = lines_of(bad.out);
  ASSERT_GT(p.size(), 1000u);
  ASSERT_GE(b.size(), p.size());
  EXPECT_TRUE(std::equal(p.begin(), p.end(), b.begin()));
  std::printf("decode: %zu messages before the damage, %zu printed; %s", p.size(), b.size(),
              bad.err.c_str());
}

TEST_F(DamagedGz, SolveUbxAndRinexUpToTheDamage) {
  CANYON_REQUIRE_SHARED(kUbx);
  CANYON_REQUIRE_SHARED(kObs);
  CANYON_REQUIRE_SHARED(kNav);
  const std::string ubx_gz = slurp(testing::shared_data(kUbx));
  write(dir_ + "/cut.ubx.gz", ubx_gz.substr(0, 800000));
  write(dir_ + "/prefix.ubx", gunzip_head(ubx_gz, 800000));
  const CmdResult cut =
      run("solve --quiet --ubx '" + dir_ + "/cut.ubx.gz' --out " + dir_ + "/cut.pos");
  const CmdResult prefix =
      run("solve --quiet --ubx '" + dir_ + "/prefix.ubx' --out " + dir_ + "/prefix.pos");
  ASSERT_EQ(prefix.status, 0) << prefix.err;
  EXPECT_EQ(cut.status, 3) << cut.err;
  EXPECT_NE(cut.err.find("at compressed byte 800000 of 800000"), std::string::npos) << cut.err;
  const auto cut_pos = pos_records(dir_ + "/cut.pos");
  EXPECT_GT(cut_pos.size(), 10u);
  EXPECT_EQ(cut_pos, pos_records(dir_ + "/prefix.pos"));

  // RINEX: the epoch the cut lands in is dropped; the oracle cuts the text gzip(1) recovers at
  // its last epoch line ("> " in RINEX 3).
  const std::string obs_gz = slurp(testing::shared_data(kObs));
  const std::size_t n = obs_gz.size() / 2;
  write(dir_ + "/cut.obs.gz", obs_gz.substr(0, n));
  const std::string text = gunzip_head(obs_gz, n);
  const std::size_t last_epoch = text.rfind("\n> ");
  ASSERT_NE(last_epoch, std::string::npos);
  write(dir_ + "/prefix.obs", text.substr(0, last_epoch + 1));
  const std::string nav = " --nav '" + testing::shared_data(kNav) + "'";
  const CmdResult rcut =
      run("solve --quiet --obs '" + dir_ + "/cut.obs.gz'" + nav + " --out " + dir_ + "/rcut.pos");
  const CmdResult rprefix = run("solve --quiet --obs '" + dir_ + "/prefix.obs'" + nav + " --out " +
                                dir_ + "/rprefix.pos");
  ASSERT_EQ(rprefix.status, 0) << rprefix.err;
  EXPECT_EQ(rcut.status, 3) << rcut.err;
  EXPECT_NE(rcut.err.find("truncated"), std::string::npos) << rcut.err;
  EXPECT_NE(rcut.err.find("at compressed byte " + std::to_string(n)), std::string::npos)
      << rcut.err;
  const auto rcut_pos = pos_records(dir_ + "/rcut.pos");
  EXPECT_GT(rcut_pos.size(), 10u);
  EXPECT_EQ(rcut_pos, pos_records(dir_ + "/rprefix.pos"));
  std::printf("solve: --ubx %zu epochs, --obs %zu epochs before the cut\n", cut_pos.size(),
              rcut_pos.size());
}

// canyond --replay of a directory whose UBX log (or RINEX rover file) is a cut .gz: it publishes
// what the bytes before the cut give, exactly the JSON lines of a replay of what gzip(1) recovers
// from them, logs where it stopped, and exits 3 as the tools do.
TEST_F(DamagedGz, CanyondReplaysUpToTheDamage) {
  CANYON_REQUIRE_SHARED(kUbx);
  CANYON_REQUIRE_SHARED(kObs);
  CANYON_REQUIRE_SHARED(kNav);
  const std::string canyond = std::string(CANYON_BIN_DIR) + "/canyond";
  // A replay of `dir` (its files given as name -> bytes); the JSON solution lines and the log.
  auto replay = [&](const std::string& name,
                    const std::vector<std::pair<std::string, std::string>>& files,
                    std::vector<std::string>* json, std::string* log) {
    const std::string d = dir_ + "/" + name;
    fs::create_directories(d + "/in");
    for (const auto& [file, bytes] : files) write(d + "/in/" + file, bytes);
    write(d + "/canyond.yaml",
          "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: false\n"
          "  json:\n    enabled: true\n    path: " +
              d + "/out.jsonl\n");
    const int rc = std::system((canyond + " --config " + d + "/canyond.yaml --replay " + d +
                                "/in --fast 2>" + d + "/canyond.log")
                                   .c_str());
    *log = slurp(d + "/canyond.log");
    for (const std::string& l : lines_of(slurp(d + "/out.jsonl"))) {
      if (l.find("\"type\":\"solution\"") != std::string::npos) json->push_back(l);
    }
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  };
  const std::string ubx_gz = slurp(testing::shared_data(kUbx));
  std::vector<std::string> cut, prefix;
  std::string cut_log, prefix_log;
  EXPECT_EQ(replay("ubx_cut", {{"receiver.ubx.gz", ubx_gz.substr(0, 800000)}}, &cut, &cut_log), 3)
      << cut_log;
  EXPECT_EQ(
      replay("ubx_prefix", {{"receiver.ubx", gunzip_head(ubx_gz, 800000)}}, &prefix, &prefix_log),
      0)
      << prefix_log;
  EXPECT_NE(cut_log.find("truncated"), std::string::npos) << cut_log;
  EXPECT_NE(cut_log.find("at compressed byte 800000 of 800000"), std::string::npos) << cut_log;
  EXPECT_NE(cut_log.find("1 replay input(s) damaged"), std::string::npos) << cut_log;
  EXPECT_GT(cut.size(), 50u);
  EXPECT_EQ(cut, prefix);

  // RINEX: the epoch the cut lands in is dropped (a truncated epoch); the oracle cuts the text
  // gzip(1) recovers at its last epoch line.
  const std::string obs_gz = slurp(testing::shared_data(kObs));
  const std::string nav = slurp(testing::shared_data(kNav));
  const std::size_t n = obs_gz.size() / 2;
  const std::string text = gunzip_head(obs_gz, n);
  const std::size_t last_epoch = text.rfind("\n> ");
  ASSERT_NE(last_epoch, std::string::npos);
  std::vector<std::string> rcut, rprefix;
  EXPECT_EQ(replay("obs_cut", {{"rover.obs.gz", obs_gz.substr(0, n)}, {"blockz.nav", nav}}, &rcut,
                   &cut_log),
            3)
      << cut_log;
  EXPECT_EQ(
      replay("obs_prefix", {{"rover.obs", text.substr(0, last_epoch + 1)}, {"blockz.nav", nav}},
             &rprefix, &prefix_log),
      0)
      << prefix_log;
  EXPECT_NE(cut_log.find("at compressed byte " + std::to_string(n) + " of " + std::to_string(n)),
            std::string::npos)
      << cut_log;
  EXPECT_NE(cut_log.find("truncated_epoch 1"), std::string::npos) << cut_log;
  EXPECT_GT(rcut.size(), 50u);
  EXPECT_EQ(rcut, rprefix);
  std::printf("canyond --replay: UBX %zu solutions, RINEX %zu before the cut\n", cut.size(),
              rcut.size());
}

}  // namespace
}  // namespace canyon
