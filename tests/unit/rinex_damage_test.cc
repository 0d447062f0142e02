// RINEX observation reader damage: a corpus of damaged files made from real RINEX 3 files
// (truncated, garbage inside, nan/inf/1e308 values, duplicated and out-of-order epochs, wrong
// satellite counts, overlong records): every case counted by kind, no damaged epoch returned,
// and every other epoch parsed byte-identical to the clean file's (issue 21).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "core/gnss/rinex.h"
#include "daemon/runtime/channel.h"
#include "daemon/runtime/sources.h"
#include "daemon/runtime/time_base.h"
#include "drivers/io/file_reader.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

// An epoch as bytes: every field printed exactly (hex floats), so that "identical" means
// bit-identical, NaN absent values included.
std::string serialize(const ObsEpoch& e) {
  std::string s = std::to_string(e.t.ns) + " " + std::to_string(e.flag) + "\n";
  char buf[256];
  for (const SatObs& sat : e.sats) {
    s += sat.sat.to_string();
    for (int k = 0; k < sat.n_signals; ++k) {
      const SignalObs& g = sat.signals[static_cast<std::size_t>(k)];
      std::snprintf(buf, sizeof(buf), " [%c%c %a %a %a %a %u %u]", g.code[0], g.code[1],
                    g.pseudorange_m, g.carrier_cycles, g.doppler_hz, g.cn0_dbhz, g.lli, g.band);
      s += buf;
    }
    s += "\n";
  }
  return s;
}

struct Parsed {
  std::vector<std::string> epochs;  // serialized
  RinexObsDamageCounts damage;
  std::vector<std::string> warnings;
  bool error = false;
};

Parsed parse(const std::string& text) {
  Parsed p;
  auto r = RinexObsReader::open(text, "damaged.obs");
  EXPECT_TRUE(r.ok());
  if (!r.ok()) return p;
  ObsEpoch e;
  for (;;) {
    auto more = r->next(&e);
    if (!more.ok()) {
      p.error = true;
      break;
    }
    if (!*more) break;
    p.epochs.push_back(serialize(e));
  }
  p.damage = r->damage();
  p.warnings = r->warnings();
  if (p.damage.total() > 0) std::printf("[ damage   ] %s\n", p.damage.summary().c_str());
  return p;
}

// The file cut into its header and its epoch blocks (each from its '>' line to the next),
// independently of the reader.
struct Blocks {
  std::string header;
  std::vector<std::string> epochs;
  std::string join() const {
    std::string s = header;
    for (const auto& b : epochs) s += b;
    return s;
  }
};

Blocks split(const std::string& text) {
  Blocks b;
  const std::size_t end_of_header = text.find("END OF HEADER");
  std::size_t pos = text.find('\n', end_of_header) + 1;
  b.header = text.substr(0, pos);
  while (pos < text.size()) {
    std::size_t next = pos;
    do {
      next = text.find('\n', next);
      next = next == std::string::npos ? text.size() : next + 1;
    } while (next < text.size() && text[next] != '>');
    b.epochs.push_back(text.substr(pos, next - pos));
    pos = next;
  }
  return b;
}

std::vector<std::string> lines_of(const std::string& block) {
  std::vector<std::string> v;
  std::size_t pos = 0;
  while (pos < block.size()) {
    const std::size_t nl = block.find('\n', pos);
    v.push_back(block.substr(pos, nl - pos + 1));
    pos = nl + 1;
  }
  return v;
}

std::string joined(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l;
  return s;
}

// The index of observation type `code` (e.g. "C1C") for system `sys` in the header's
// SYS / # / OBS TYPES records, read here from the text.
int type_index(const std::string& header, char sys, const std::string& code) {
  std::vector<std::string> types;
  bool in_sys = false;
  for (const std::string& l : lines_of(header)) {
    if (l.find("SYS / # / OBS TYPES") == std::string::npos) continue;
    if (l[0] != ' ') in_sys = l[0] == sys;
    if (!in_sys) continue;
    for (std::size_t c = 7; c + 3 <= 58 && c + 3 <= l.size(); c += 4) {
      const std::string t = l.substr(c, 3);
      if (t != "   ") types.push_back(t);
    }
  }
  for (std::size_t i = 0; i < types.size(); ++i) {
    if (types[i] == code) return static_cast<int>(i);
  }
  return -1;
}

// Replaces the 14-character value of observation `col` in a satellite record line.
std::string with_value(std::string line, int col, const std::string& value) {
  const std::size_t at = 3 + 16 * static_cast<std::size_t>(col);
  std::string field(14 - value.size(), ' ');
  field += value;
  line.replace(at, 14, field);
  return line;
}

// The first satellite record of system `sys` with a value in column `col` in `block`.
int record_with_value(const std::vector<std::string>& lines, char sys, int col) {
  for (std::size_t i = 1; i < lines.size(); ++i) {
    const std::size_t at = 3 + 16 * static_cast<std::size_t>(col);
    if (lines[i][0] == sys && lines[i].size() > at + 14 &&
        lines[i].substr(at, 14).find_first_not_of(' ') != std::string::npos) {
      return static_cast<int>(i);
    }
  }
  return -1;
}

// The clean run's epochs without those at `skip` (indices into the clean epochs).
std::vector<std::string> without(const std::vector<std::string>& clean,
                                 const std::vector<std::size_t>& skip) {
  std::vector<std::string> v;
  for (std::size_t i = 0; i < clean.size(); ++i) {
    if (std::find(skip.begin(), skip.end(), i) == skip.end()) v.push_back(clean[i]);
  }
  return v;
}

using Kind = RinexObsDamage;

struct Expect {
  std::vector<std::pair<Kind, std::uint64_t>> kinds;  // exact counts; every other kind 0
  std::uint64_t dropped = 0;
};

void expect_counts(const Parsed& p, const Expect& want) {
  std::uint64_t sum = 0;
  for (int k = 0; k < kRinexObsDamageKinds; ++k) {
    const auto kind = static_cast<Kind>(k);
    std::uint64_t n = 0;
    for (const auto& [wk, wn] : want.kinds) {
      if (wk == kind) n = wn;
    }
    EXPECT_EQ(p.damage.count(kind), n) << to_string(kind);
    sum += n;
  }
  EXPECT_EQ(p.damage.total(), sum);
  EXPECT_EQ(p.damage.dropped_epochs, want.dropped);
  if (sum > 0) {
    EXPECT_FALSE(p.damage.summary().empty());
  }
}

class RinexDamage : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const std::string& path = GetParam();
    if (path.rfind(CANYON_SHARED_DATA, 0) == 0 && !std::filesystem::exists(path)) {
      GTEST_SKIP() << "shared data not found: " << path
                   << " (set -DCANYON_SHARED_DATA=<path to shared/data>)";
    }
    auto t = read_file(path);
    ASSERT_TRUE(t.ok()) << path;
    text_ = std::move(t).value();
    blocks_ = split(text_);
    ASSERT_EQ(blocks_.join(), text_);
    ASSERT_GT(blocks_.epochs.size(), 20u);
    clean_ = parse(text_);
    ASSERT_FALSE(clean_.error);
    // The clean file has no damage, and every block is one epoch.
    expect_counts(clean_, {});
    ASSERT_EQ(clean_.epochs.size(), blocks_.epochs.size());
    mid_ = blocks_.epochs.size() / 2;
  }
  std::string text_;
  Blocks blocks_;
  Parsed clean_;
  std::size_t mid_ = 0;
};

TEST_P(RinexDamage, TruncatedMidEpoch) {
  const std::size_t last = blocks_.epochs.size() - 1;
  const std::vector<std::string> lines = lines_of(blocks_.epochs[last]);
  ASSERT_GT(lines.size(), 4u);
  // Cut at a line end halfway through the records, and inside a record line.
  const std::size_t keep = lines.size() / 2;
  Blocks b = blocks_;
  b.epochs[last] = joined({lines.begin(), lines.begin() + static_cast<std::ptrdiff_t>(keep)});
  Parsed p = parse(b.join());
  expect_counts(p, {{{Kind::kTruncatedEpoch, 1}}, 1});
  EXPECT_EQ(p.epochs, without(clean_.epochs, {last}));

  b.epochs[last] += lines[keep].substr(0, lines[keep].size() / 2);
  p = parse(b.join());
  expect_counts(p, {{{Kind::kTruncatedEpoch, 1}}, 1});
  EXPECT_EQ(p.epochs, without(clean_.epochs, {last}));

  // Every record present, the last line cut short (no line end): still truncated.
  b.epochs[last] = blocks_.epochs[last].substr(0, blocks_.epochs[last].size() - 10);
  p = parse(b.join());
  expect_counts(p, {{{Kind::kTruncatedEpoch, 1}}, 1});
  EXPECT_EQ(p.epochs, without(clean_.epochs, {last}));
}

TEST_P(RinexDamage, GarbageInsideAnEpoch) {
  // 4 KiB of random bytes in the middle of an epoch's records.
  std::mt19937 rng(21);
  std::string garbage(4096, '\0');
  for (char& c : garbage) c = static_cast<char>(rng());
  const std::vector<std::string> lines = lines_of(blocks_.epochs[mid_]);
  ASSERT_GT(lines.size(), 4u);
  const std::size_t at = lines.size() / 2;
  std::vector<std::string> damaged(lines.begin(), lines.begin() + static_cast<std::ptrdiff_t>(at));
  damaged.push_back(garbage);
  damaged.insert(damaged.end(), lines.begin() + static_cast<std::ptrdiff_t>(at), lines.end());
  Blocks b = blocks_;
  b.epochs[mid_] = joined(damaged);
  const Parsed p = parse(b.join());
  EXPECT_FALSE(p.error);
  EXPECT_EQ(p.epochs, without(clean_.epochs, {mid_}));
  EXPECT_EQ(p.damage.dropped_epochs, 1u);
  // Random bytes read as records: unreadable satellites or too-long records, and the epoch's
  // own records pushed past its count.
  const std::uint64_t garbage_kinds =
      p.damage.count(Kind::kBadSatellite) + p.damage.count(Kind::kRecordLength) +
      p.damage.count(Kind::kSatelliteCount) + p.damage.count(Kind::kBadEpochLine) +
      p.damage.count(Kind::kStrayLines);
  EXPECT_GE(garbage_kinds, 1u);
  EXPECT_EQ(p.damage.total(), garbage_kinds);
  EXPECT_EQ(p.damage.count(Kind::kDuplicateEpoch) + p.damage.count(Kind::kOutOfOrderEpoch), 0u);

  // The same garbage between two epochs: skipped as stray lines, no epoch lost.
  b.epochs[mid_] = garbage + "\n" + blocks_.epochs[mid_];
  const Parsed q = parse(b.join());
  EXPECT_EQ(q.epochs, clean_.epochs);
  EXPECT_GE(q.damage.count(Kind::kStrayLines) + q.damage.count(Kind::kBadEpochLine), 1u);
  EXPECT_EQ(q.damage.dropped_epochs, 0u);
}

TEST_P(RinexDamage, AbsurdValues) {
  // Pseudoranges "nan", "inf", "1e308", a carrier phase "1e12", a Doppler "-2.5e7", a C/N0
  // "99999.000" in six different epochs.
  struct Case {
    std::string type;
    std::string value;
    Kind kind;
  };
  const std::vector<Case> cases = {
      {"C1C", "nan", Kind::kNonNumeric},    {"C1C", "inf", Kind::kNonNumeric},
      {"C1C", "1e308", Kind::kOutOfRange},  {"L1C", "1e12", Kind::kOutOfRange},
      {"D1C", "-2.5e7", Kind::kOutOfRange}, {"S1C", "99999.000", Kind::kOutOfRange},
  };
  Blocks b = blocks_;
  std::vector<std::size_t> hit;
  std::uint64_t non_numeric = 0, out_of_range = 0;
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const std::size_t ep = 3 + 4 * k;
    const int col = type_index(b.header, 'G', cases[k].type);
    ASSERT_GE(col, 0) << cases[k].type;
    std::vector<std::string> lines = lines_of(b.epochs[ep]);
    const int rec = record_with_value(lines, 'G', col);
    ASSERT_GT(rec, 0) << "no GPS " << cases[k].type << " in epoch " << ep;
    lines[static_cast<std::size_t>(rec)] =
        with_value(lines[static_cast<std::size_t>(rec)], col, cases[k].value);
    b.epochs[ep] = joined(lines);
    hit.push_back(ep);
    (cases[k].kind == Kind::kNonNumeric ? non_numeric : out_of_range) += 1;
  }
  const Parsed p = parse(b.join());
  expect_counts(
      p, {{{Kind::kNonNumeric, non_numeric}, {Kind::kOutOfRange, out_of_range}}, cases.size()});
  EXPECT_EQ(p.epochs, without(clean_.epochs, hit));
}

TEST_P(RinexDamage, DuplicatedEpoch) {
  Blocks b = blocks_;
  b.epochs.insert(b.epochs.begin() + static_cast<std::ptrdiff_t>(mid_) + 1, b.epochs[mid_]);
  const Parsed p = parse(b.join());
  expect_counts(p, {{{Kind::kDuplicateEpoch, 1}}, 1});
  EXPECT_EQ(p.epochs, clean_.epochs);
}

TEST_P(RinexDamage, OutOfOrderEpoch) {
  // Epochs mid and mid+1 swapped: mid+1 comes first, mid is then earlier and dropped.
  Blocks b = blocks_;
  std::swap(b.epochs[mid_], b.epochs[mid_ + 1]);
  const Parsed p = parse(b.join());
  expect_counts(p, {{{Kind::kOutOfOrderEpoch, 1}}, 1});
  EXPECT_EQ(p.epochs, without(clean_.epochs, {mid_}));
}

TEST_P(RinexDamage, SatelliteCountAndRecordLengthDisagreeWithTheHeader) {
  // Epoch line's count (columns 32-35) one more than the records, then one fewer.
  auto recount = [](std::string block, int delta) {
    const int n = std::stoi(block.substr(32, 3));
    char buf[16];
    std::snprintf(buf, sizeof(buf), "%3d", n + delta);
    block.replace(32, 3, buf);
    return block;
  };
  Blocks b = blocks_;
  b.epochs[mid_] = recount(b.epochs[mid_], +1);
  b.epochs[mid_ + 4] = recount(b.epochs[mid_ + 4], -1);
  // A record longer than its system's observation types allow.
  std::vector<std::string> lines = lines_of(b.epochs[mid_ + 8]);
  std::string& rec = lines[1];
  rec.insert(rec.find_last_not_of("\r\n") + 1,
             std::string(3 + 16 * 20 - std::min<std::size_t>(rec.size(), 3 + 16 * 20), ' ') +
                 "    12345678.901");
  b.epochs[mid_ + 8] = joined(lines);
  const Parsed p = parse(b.join());
  expect_counts(p, {{{Kind::kSatelliteCount, 2}, {Kind::kRecordLength, 1}}, 3});
  EXPECT_EQ(p.epochs, without(clean_.epochs, {mid_, mid_ + 4, mid_ + 8}));
}

// RINEX 2: records are cut by the counts (an epoch line, its satellite list continuation lines,
// then ceil(types / 5) lines per satellite; an event record's count is its header lines), read
// here from the text. `epoch_block[k]` is the block of the k-th observation epoch; empty when
// the header has no "# / TYPES OF OBSERV".
struct BlocksV2 : Blocks {
  std::vector<std::size_t> epoch_block;
};

BlocksV2 split_v2(const std::string& text) {
  BlocksV2 b;
  const std::size_t types_at = text.find("# / TYPES OF OBSERV");
  if (types_at == std::string::npos) return b;
  const int n_types = std::stoi(text.substr(text.rfind('\n', types_at) + 1, 6));
  std::size_t pos = text.find('\n', text.find("END OF HEADER")) + 1;
  b.header = text.substr(0, pos);
  auto skip_lines = [&](std::size_t at, int k) {
    for (int i = 0; i < k && at < text.size(); ++i) at = text.find('\n', at) + 1;
    return at;
  };
  while (pos < text.size()) {
    const char flag = text[pos + 28];
    const int n = std::stoi(text.substr(pos + 29, 3));
    const bool event = flag >= '2' && flag <= '5';
    const int lines = event ? 1 + n : 1 + (n - 1) / 12 + n * ((n_types + 4) / 5);
    const std::size_t next = skip_lines(pos, lines);
    if (!event) b.epoch_block.push_back(b.epochs.size());
    b.epochs.push_back(text.substr(pos, next - pos));
    pos = next;
  }
  return b;
}

TEST(RinexDamageV2, CountedByKindAndOtherEpochsIdentical) {
  const std::string rel = "rtklib_gsi_2005_static_baseline/07590920.05o";
  CANYON_REQUIRE_SHARED(rel);
  auto t = read_file(testing::shared_data(rel));
  ASSERT_TRUE(t.ok());
  const std::string text = std::move(t).value();
  const BlocksV2 blocks = split_v2(text);
  ASSERT_EQ(blocks.join(), text);
  ASSERT_GT(blocks.epoch_block.size(), 30u);
  const Parsed clean = parse(text);
  expect_counts(clean, {});
  ASSERT_EQ(clean.epochs.size(), blocks.epoch_block.size());
  const auto& eb = blocks.epoch_block;
  const std::size_t mid = eb.size() / 2;
  const std::size_t last = eb.size() - 1;
  ASSERT_EQ(eb[mid + 11], eb[mid + 10] + 1);  // two adjacent epochs to swap

  Blocks b = blocks;
  auto set_first_value = [&](std::size_t block, const std::string& v) {
    std::vector<std::string> l = lines_of(b.epochs[block]);
    l[1].replace(0, 14, std::string(14 - v.size(), ' ') + v);
    b.epochs[block] = joined(l);
  };
  set_first_value(eb[3], "nan");
  set_first_value(eb[5], "1e308");
  // An overlong record line (a sixth field).
  std::vector<std::string> l = lines_of(b.epochs[eb[7]]);
  const std::size_t end = l[1].find_last_not_of("\r\n") + 1;
  l[1].insert(end, std::string(80 - std::min<std::size_t>(80, end), ' ') + "    12345678.901");
  b.epochs[eb[7]] = joined(l);
  std::swap(b.epochs[eb[mid + 10]], b.epochs[eb[mid + 11]]);
  // Truncated inside the last epoch's records (what follows it cut away with it).
  const std::vector<std::string> tail = lines_of(b.epochs[eb[last]]);
  b.epochs[eb[last]] = joined({tail.begin(), tail.begin() + 3});
  b.epochs.resize(eb[last] + 1);
  // A duplicated epoch (inserted last: the indices above stay valid).
  b.epochs.insert(b.epochs.begin() + static_cast<std::ptrdiff_t>(eb[mid]) + 1, b.epochs[eb[mid]]);
  const Parsed p = parse(b.join());
  EXPECT_FALSE(p.error);
  expect_counts(p, {{{Kind::kTruncatedEpoch, 1},
                     {Kind::kDuplicateEpoch, 1},
                     {Kind::kOutOfOrderEpoch, 1},
                     {Kind::kNonNumeric, 1},
                     {Kind::kOutOfRange, 1},
                     {Kind::kRecordLength, 1}},
                    6});
  // The swap puts epoch mid + 11 first: mid + 10 is then out of order.
  EXPECT_EQ(p.epochs, without(clean.epochs, {3, 5, 7, mid + 10, last}));
}

// RINEX 2 has no epoch marker: garbage inside an epoch's records pushes them out of step, the
// reader then skips up to the next line that reads as an epoch line (a readable time and
// satellite list), as it does at RINEX 3's '>'. Only the epoch the garbage is in is lost.
TEST(RinexDamageV2, GarbageInsideAnEpochResyncsAtTheNextEpochLine) {
  const std::string rel = "rtklib_gsi_2005_static_baseline/07590920.05o";
  CANYON_REQUIRE_SHARED(rel);
  auto t = read_file(testing::shared_data(rel));
  ASSERT_TRUE(t.ok());
  const std::string text = std::move(t).value();
  const BlocksV2 blocks = split_v2(text);
  ASSERT_GT(blocks.epoch_block.size(), 30u);
  const Parsed clean = parse(text);
  ASSERT_EQ(clean.epochs.size(), blocks.epoch_block.size());
  std::mt19937 rng(2);
  std::string garbage(4096, '\0');
  for (char& c : garbage) c = static_cast<char>(rng());
  for (const std::size_t k : {std::size_t{4}, blocks.epoch_block.size() / 2}) {
    Blocks b = blocks;
    std::vector<std::string> lines = lines_of(b.epochs[blocks.epoch_block[k]]);
    ASSERT_GT(lines.size(), 4u);
    lines.insert(lines.begin() + static_cast<std::ptrdiff_t>(lines.size() / 2), garbage + "\n");
    b.epochs[blocks.epoch_block[k]] = joined(lines);
    const Parsed p = parse(b.join());
    EXPECT_FALSE(p.error) << "epoch " << k;
    EXPECT_EQ(p.epochs, without(clean.epochs, {k})) << "epoch " << k;
    EXPECT_EQ(p.damage.dropped_epochs, 1u);
    EXPECT_GE(p.damage.count(Kind::kBadEpochLine), 1u);
    EXPECT_EQ(p.damage.count(Kind::kDuplicateEpoch) + p.damage.count(Kind::kOutOfOrderEpoch), 0u);

    // Between two epochs: skipped, nothing lost.
    b.epochs[blocks.epoch_block[k]] = garbage + "\n" + blocks.epochs[blocks.epoch_block[k]];
    const Parsed q = parse(b.join());
    EXPECT_EQ(q.epochs, clean.epochs) << "epoch " << k;
    EXPECT_EQ(q.damage.count(Kind::kBadEpochLine), 1u);
    EXPECT_EQ(q.damage.dropped_epochs, 0u);
  }
}

// What the tools publish from a damaged file (issue 21's acceptance): 400 epochs of the UrbanNav
// TST rover with garbage inside one epoch, a "nan" pseudorange in another, a duplicated epoch, two
// epochs swapped and the last epoch cut. `canyon solve` and `canyond --replay` count every case
// by kind, publish none of the damaged epochs, and every other output line is byte-identical to
// the same run on the clean file with those epochs taken out (cut here from the text, not by the
// reader). Against the whole clean file, lines before the first damaged epoch are identical and
// later ones differ by design: the WLS stage's motion prior and height track predict from the
// previous fix, over 2 s instead of 1 s across a missing epoch (see the README).
TEST(RinexDamageOutput, CountedByKindNonePublishedOtherLinesIdentical) {
  const std::string obs_rel = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  const std::string nav_rel = "urbannav_hk_20190428_tst/hksc1180.19n";
  CANYON_REQUIRE_SHARED(obs_rel);
  auto t = read_file(testing::shared_data(obs_rel));
  ASSERT_TRUE(t.ok());
  Blocks all = split(*t);
  ASSERT_GT(all.epochs.size(), 400u);
  Blocks clean = all;
  clean.epochs.resize(400);
  const Parsed clean_parsed = parse(clean.join());
  ASSERT_EQ(clean_parsed.epochs.size(), 400u);
  // The whole second of each clean epoch, as the .pos and JSON lines stamp it (1 Hz).
  std::vector<long long> tow_s;
  for (const std::string& e : clean_parsed.epochs) {
    tow_s.push_back(std::llround(GnssTime{std::stoll(e)}.tow_s()));
  }

  constexpr std::size_t kGarbage = 100, kNan = 150, kDuplicate = 200, kSwapped = 250, kLast = 399;
  Blocks damaged = clean;
  std::mt19937 rng(21);
  std::string garbage(4096, '\0');
  for (char& c : garbage) c = static_cast<char>(rng());
  std::vector<std::string> lines = lines_of(damaged.epochs[kGarbage]);
  ASSERT_GT(lines.size(), 4u);
  lines.insert(lines.begin() + static_cast<std::ptrdiff_t>(lines.size() / 2), garbage + "\n");
  damaged.epochs[kGarbage] = joined(lines);
  lines = lines_of(damaged.epochs[kNan]);
  const int col = type_index(damaged.header, 'G', "C1C");
  const int rec = record_with_value(lines, 'G', col);
  ASSERT_GT(rec, 0);
  lines[static_cast<std::size_t>(rec)] =
      with_value(lines[static_cast<std::size_t>(rec)], col, "nan");
  damaged.epochs[kNan] = joined(lines);
  // Epoch kSwapped + 1 comes first: kSwapped is then out of order.
  std::swap(damaged.epochs[kSwapped], damaged.epochs[kSwapped + 1]);
  damaged.epochs[kLast].resize(damaged.epochs[kLast].size() / 2);
  damaged.epochs.insert(damaged.epochs.begin() + kDuplicate + 1, damaged.epochs[kDuplicate]);
  const std::vector<std::size_t> lost = {kGarbage, kNan, kSwapped, kLast};
  Blocks oracle = clean;
  oracle.epochs.clear();
  for (std::size_t i = 0; i < clean.epochs.size(); ++i) {
    if (std::find(lost.begin(), lost.end(), i) == lost.end())
      oracle.epochs.push_back(clean.epochs[i]);
  }

  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("canyon_rinex_output_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  const std::string bin = CANYON_BIN_DIR, nav = testing::shared_data(nav_rel);
  struct Run {
    std::vector<std::string> pos, json;  // .pos records; JSON solution lines without "seq"
    std::string solve_err;
    int solve_rc = -1, replay_rc = -1;
  };
  auto run = [&](const std::string& name, const Blocks& b) {
    Run r;
    const std::filesystem::path d = dir / name;
    std::filesystem::create_directories(d / "replay");
    std::ofstream(d / "replay" / "rover.obs", std::ios::binary) << b.join();
    std::filesystem::copy_file(nav, d / "replay" / "hksc1180.19n");
    r.solve_rc = std::system((bin + "/canyon solve --quiet --obs " +
                              (d / "replay" / "rover.obs").string() + " --nav " + nav + " --out " +
                              (d / "out.pos").string() + " 2>" + (d / "solve.err").string())
                                 .c_str());
    r.solve_err = testing::slurp(d / "solve.err");
    for (const std::string& l : testing::lines_of(testing::slurp(d / "out.pos"))) {
      if (!l.empty() && l[0] != '%') r.pos.push_back(l);
    }
    std::ofstream(d / "canyond.yaml")
        << "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: false\n"
           "  json:\n    enabled: true\n    path: "
        << (d / "out.jsonl").string() << "\n";
    r.replay_rc = testing::run_quiet(bin + "/canyond --config " + (d / "canyond.yaml").string() +
                                     " --replay " + (d / "replay").string() + " --fast");
    for (std::string l : testing::lines_of(testing::slurp(d / "out.jsonl"))) {
      if (testing::text_after(l, "type") != "solution") continue;
      const std::size_t at = l.find("\"seq\":");
      l.erase(at, l.find(',', at) + 1 - at);
      r.json.push_back(l);
    }
    return r;
  };
  const Run c = run("clean", clean), d = run("damaged", damaged), o = run("oracle", oracle);
  for (const Run* r : {&c, &d, &o}) {
    EXPECT_EQ(r->solve_rc, 0) << r->solve_err;
    EXPECT_EQ(r->replay_rc, 0);
  }
  ASSERT_GT(c.pos.size(), 300u);
  ASSERT_GT(c.json.size(), 300u);

  // Counted by kind: canyon solve's summary line and the reader's counts agree with what was done.
  const Parsed p = parse(damaged.join());
  EXPECT_EQ(p.damage.count(Kind::kNonNumeric), 1u);
  EXPECT_EQ(p.damage.count(Kind::kDuplicateEpoch), 1u);
  EXPECT_EQ(p.damage.count(Kind::kOutOfOrderEpoch), 1u);
  EXPECT_EQ(p.damage.count(Kind::kTruncatedEpoch), 1u);
  EXPECT_EQ(p.damage.dropped_epochs, lost.size() + 1);  // and the duplicate
  EXPECT_EQ(p.epochs, without(clean_parsed.epochs, lost));
  EXPECT_NE(d.solve_err.find(p.damage.summary()), std::string::npos)
      << d.solve_err << "\nwant: " << p.damage.summary();

  // None of the damaged epochs published, as a fix or otherwise.
  // A .pos record starts "week tow".
  auto pos_tow = [](const std::string& l) {
    return std::llround(std::strtod(l.c_str() + 4, nullptr));
  };
  auto tows = [&](const std::vector<std::string>& v, bool json) {
    std::multiset<long long> s;
    for (const std::string& l : v) {
      s.insert(json ? std::llround(testing::number_after(l, "tow_s")) : pos_tow(l));
    }
    return s;
  };
  for (const bool json : {false, true}) {
    const std::multiset<long long> published = tows(json ? d.json : d.pos, json);
    for (const std::size_t k : lost) {
      EXPECT_EQ(published.count(tow_s[k]), 0u) << (json ? "JSON" : ".pos") << " epoch " << k;
    }
    EXPECT_EQ(published.count(tow_s[kDuplicate]), 1u) << (json ? "JSON" : ".pos");
  }
  // Every other line byte-identical to the clean file's run without the damaged epochs.
  EXPECT_EQ(d.pos, o.pos);
  EXPECT_EQ(d.json, o.json);
  // Against the whole clean run: identical up to the first damaged epoch.
  auto identical = [](const std::vector<std::string>& a, const std::vector<std::string>& b) {
    const std::set<std::string> in_b(b.begin(), b.end());
    return std::count_if(a.begin(), a.end(),
                         [&](const std::string& l) { return in_b.count(l) > 0; });
  };
  std::size_t before = 0;
  while (before < d.pos.size() && before < c.pos.size() && d.pos[before] == c.pos[before]) ++before;
  EXPECT_GE(before, static_cast<std::size_t>(std::count_if(
                        c.pos.begin(), c.pos.end(),
                        [&](const std::string& l) { return pos_tow(l) < tow_s[kGarbage]; })));
  std::printf(
      "[ output   ] %s; .pos: damaged %zu lines = clean-minus-damaged %zu lines (%s), clean %zu: "
      "%zu identical (first %zu in a row); JSON: damaged %zu = oracle %zu (%s), %zu of clean %zu "
      "identical\n",
      p.damage.summary().c_str(), d.pos.size(), o.pos.size(),
      d.pos == o.pos ? "identical" : "DIFFER", c.pos.size(),
      static_cast<std::size_t>(identical(d.pos, c.pos)), before, d.json.size(), o.json.size(),
      d.json == o.json ? "identical" : "DIFFER",
      static_cast<std::size_t>(identical(d.json, c.json)), c.json.size());
  if (!::testing::Test::HasFailure()) std::filesystem::remove_all(dir);
}

// The replay source (canyond --replay) reports the reader's damage as its parse errors, the
// counter Health and the exit summary read.
TEST_P(RinexDamage, ReplaySourceCountsTheDamageAsParseErrors) {
  Blocks b = blocks_;
  std::swap(b.epochs[mid_], b.epochs[mid_ + 1]);  // out of order
  const std::size_t last = b.epochs.size() - 1;
  b.epochs[last].resize(b.epochs[last].size() / 2);  // truncated
  const std::string text = b.join();
  const Parsed want = parse(text);
  ASSERT_EQ(want.damage.total(), 2u);
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("canyon_rinex_damage_" + std::to_string(::getpid()) + ".obs");
  {
    std::ofstream out(path, std::ios::binary);
    out << text;
  }
  std::atomic<bool> stop{false};
  moodycamel::spsc_sema::LightweightSemaphore wake;
  runtime::ChannelOptions options;
  options.name = "rover";
  runtime::SourceChannel channel(options, &wake, false, &stop);  // a full queue drops: fine
  runtime::ReplayClock clock(runtime::RunMode::kFast, 1.0, &stop);
  runtime::RinexObsWorker worker(path.string(), &channel, &clock, &stop);
  ASSERT_TRUE(worker.prepare().ok());
  worker.run();
  std::filesystem::remove(path);
  EXPECT_EQ(channel.counters().parse_errors.load(), want.damage.total());
  EXPECT_EQ(worker.epochs(), want.epochs.size());
  EXPECT_EQ(channel.counters().read_errors.load(), 0u);
}

INSTANTIATE_TEST_SUITE_P(
    Files, RinexDamage,
    ::testing::Values(testing::test_data("nagoya_static/rover.obs.gz"),
                      testing::shared_data("urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz")),
    [](const ::testing::TestParamInfo<std::string>& info) {
      return info.index == 0 ? std::string("NagoyaRover") : std::string("UrbanNavTst");
    });

}  // namespace
}  // namespace canyon
