// Damaged .gz input: read_file_recovering yields what inflates before the damage and says where
// it stopped. The clean prefix is checked against gzip(1) (an inflater independent of zlib).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

constexpr const char* kBlockzUbx =
    "ubx_f9p_hk_polyu_blockz_2025/COM6___9600_250916_020025_blockz.ubx.gz";

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

void write(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// What `gzip -dc` writes for `path` (it stops with an error at damage, after writing what it had).
std::string gunzip_tool(const std::string& path) {
  std::FILE* p = ::popen(("gzip -dc '" + path + "' 2>/dev/null").c_str(), "r");
  if (p == nullptr) return {};
  std::string out;
  char buf[65536];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  ::pclose(p);
  return out;
}

class GzipDamageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (fs::temp_directory_path() / ("canyon_gz_" + std::to_string(::getpid()))).string();
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_;
};

TEST_F(GzipDamageTest, TruncatedUbxGzYieldsWhatGzipRecovers) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  if (std::system("gzip --version >/dev/null 2>&1") != 0) GTEST_SKIP() << "gzip(1) missing";
  const std::string gz = slurp(testing::shared_data(kBlockzUbx));
  const Result<std::string> clean = read_file(testing::shared_data(kBlockzUbx));
  ASSERT_TRUE(clean.ok()) << clean.error().message;
  const std::string cut = dir_ + "/cut.ubx.gz";
  constexpr std::size_t kCut = 800000;  // of 1621768 compressed bytes
  write(cut, gz.substr(0, kCut));

  const Result<FileBytes> got = read_file_recovering(cut);
  ASSERT_TRUE(got.ok()) << got.error().message;
  ASSERT_TRUE(got->damage.has_value());
  const GzipDamage& d = *got->damage;
  EXPECT_EQ(d.kind, GzipDamage::Kind::kTruncated);
  EXPECT_EQ(d.compressed_size, kCut);
  EXPECT_EQ(d.compressed_offset, kCut);  // every byte was consumed: the end is the damage
  EXPECT_EQ(d.uncompressed_bytes, got->bytes.size());
  // Byte for byte what gzip(1) recovers, and a prefix of the clean file.
  const std::string oracle = gunzip_tool(cut);
  EXPECT_GT(oracle.size(), 1'500'000u);
  EXPECT_EQ(got->bytes, oracle);
  EXPECT_EQ(clean->compare(0, got->bytes.size(), got->bytes), 0);
  std::printf("truncated to %zu of %zu compressed bytes: %zu of %zu bytes recovered\n", kCut,
              gz.size(), got->bytes.size(), clean->size());

  const std::string msg = describe(cut, d);
  EXPECT_NE(msg.find("truncated"), std::string::npos) << msg;
  EXPECT_NE(msg.find("compressed byte 800000 of 800000"), std::string::npos) << msg;
  EXPECT_NE(msg.find(std::to_string(got->bytes.size()) + " bytes inflated"), std::string::npos)
      << msg;
  // The strict reader refuses the file with the same words.
  const Result<std::string> strict = read_file(cut);
  ASSERT_FALSE(strict.ok());
  EXPECT_EQ(strict.error().message, msg);
}

TEST_F(GzipDamageTest, CorruptedMiddleKeepsTheCleanPrefix) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  if (std::system("gzip --version >/dev/null 2>&1") != 0) GTEST_SKIP() << "gzip(1) missing";
  std::string gz = slurp(testing::shared_data(kBlockzUbx));
  const Result<std::string> clean = read_file(testing::shared_data(kBlockzUbx));
  ASSERT_TRUE(clean.ok());
  const std::size_t at = gz.size() / 2;
  // What the bytes before the damage inflate to, by gzip(1) on the undamaged head.
  write(dir_ + "/head.gz", gz.substr(0, at));
  const std::string before = gunzip_tool(dir_ + "/head.gz");
  ASSERT_GT(before.size(), 1'000'000u);
  for (std::size_t i = at; i < at + 64; ++i) gz[i] = static_cast<char>(0x55);
  write(dir_ + "/bad.ubx.gz", gz);

  const Result<FileBytes> got = read_file_recovering(dir_ + "/bad.ubx.gz");
  ASSERT_TRUE(got.ok());
  ASSERT_TRUE(got->damage.has_value());
  const GzipDamage& d = *got->damage;
  EXPECT_NE(d.kind, GzipDamage::Kind::kTruncated);
  EXPECT_GE(d.compressed_offset, at);  // inflate notices the damage at or after it
  EXPECT_LE(d.compressed_offset, gz.size());
  EXPECT_EQ(d.uncompressed_bytes, got->bytes.size());
  ASSERT_GE(got->bytes.size(), before.size());
  EXPECT_EQ(got->bytes.compare(0, before.size(), before), 0);
  EXPECT_EQ(clean->compare(0, before.size(), got->bytes, 0, before.size()), 0);
  std::printf("64 bytes overwritten at compressed byte %zu: %s; %zu bytes before it intact\n", at,
              describe("bad.ubx.gz", d).c_str(), before.size());
  EXPECT_NE(describe("x", d).find("at compressed byte " + std::to_string(d.compressed_offset)),
            std::string::npos);
}

TEST_F(GzipDamageTest, CrcMismatchDeliversTheMemberAndSaysSo) {
  CANYON_REQUIRE_SHARED(kBlockzUbx);
  std::string gz = slurp(testing::shared_data(kBlockzUbx));
  const Result<std::string> clean = read_file(testing::shared_data(kBlockzUbx));
  ASSERT_TRUE(clean.ok());
  gz[gz.size() - 8] = static_cast<char>(gz[gz.size() - 8] ^ 0x01);  // the trailer's CRC-32
  write(dir_ + "/crc.ubx.gz", gz);
  const Result<FileBytes> got = read_file_recovering(dir_ + "/crc.ubx.gz");
  ASSERT_TRUE(got.ok());
  ASSERT_TRUE(got->damage.has_value());
  EXPECT_EQ(got->damage->kind, GzipDamage::Kind::kCrcMismatch);
  EXPECT_EQ(got->bytes, *clean);  // the data itself is intact here; the check failed
  EXPECT_NE(describe("x", *got->damage).find("crc mismatch"), std::string::npos);
}

TEST_F(GzipDamageTest, ConcatenatedMembersAndPlainFiles) {
  const std::string path = dir_ + "/two.gz";
  for (const char* mode : {"wb", "ab"}) {
    gzFile f = gzopen(path.c_str(), mode);
    ASSERT_NE(f, nullptr);
    const std::string text = std::string(mode) == "wb" ? "first member\n" : "second member\n";
    gzwrite(f, text.data(), static_cast<unsigned>(text.size()));
    gzclose(f);
  }
  const Result<FileBytes> got = read_file_recovering(path);
  ASSERT_TRUE(got.ok());
  EXPECT_FALSE(got->damage.has_value());
  EXPECT_EQ(got->bytes, "first member\nsecond member\n");
  write(dir_ + "/plain.txt", "not compressed");
  const Result<FileBytes> plain = read_file_recovering(dir_ + "/plain.txt");
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->damage.has_value());
  EXPECT_EQ(plain->bytes, "not compressed");
  EXPECT_FALSE(read_file_recovering(dir_ + "/missing").ok());
}

}  // namespace
}  // namespace canyon
