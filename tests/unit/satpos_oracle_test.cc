// Broadcast satellite positions/clocks vs an independent RTKLIB transliteration (tests/oracle).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/types.h"
#include "core/time/gnss_time.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

// How it works. For every satellite of a nav set, (sat, t) queries are made at toe + {-1800,
// -900, 0, 600, 1500} s (GLONASS -1500..1500) and on both sides of, and exactly at, the midpoint
// between consecutive toes. tests/oracle/rtklib_satpos.py (RTKLIB's eph2pos/geph2pos/seleph/
// selgeph and RINEX decoding transliterated to Python, itself checked against the rnx2rtkp
// binary) answers them with its own parse and selection. canyon's EphemerisStore::compute()
// must match it to 2 cm / 0.1 ns whenever both choose the same record. When the choices differ
// (ties, health-first, windows), two comparisons keep the test exhaustive: canyon's
// kepler_state/glonass_state on the oracle's record, and a second oracle pass forced onto
// canyon's record, so every state compute() returns is checked. A canyon record RTKLIB's
// parse does not have (e.g. another toe) fails the test.

namespace canyon {
namespace {

namespace fs = std::filesystem;

constexpr double kMaxPosDiffM = 0.02;      // issue requirement: <= 2 cm
constexpr double kMaxClockDiffS = 0.1e-9;  // issue requirement: <= 0.1 ns
// Velocity is a side check: RTKLIB differentiates positions over 1 ms (bias ~ a * 0.5 ms, i.e.
// ~0.3 mm/s for a 0.6 m/s^2 orbit), so mm/s agreement is all that can be asked of the oracle.
constexpr double kMaxVelDiffMS = 5e-3;
constexpr const char* kPython = "/usr/bin/python3";

fs::path oracle_script() {
  return fs::path(CANYON_TEST_DATA) / ".." / "oracle" / "rtklib_satpos.py";
}

struct NavSet {
  std::string name;
  std::vector<std::string> files;     // relative to shared data
  std::vector<std::string> expected;  // categories that must be compared: G R E C CGEO J
};
void PrintTo(const NavSet& s, std::ostream* os) { *os << s.name; }

// Category of a satellite for the statistics: BeiDou GEOs (C01-C05, C59-C63) on their own since
// their orbit rotation differs from every other Kepler satellite.
std::string category(SatId sat) {
  if (sat.sys == Constellation::kBeidou && (sat.prn <= 5 || sat.prn >= 59)) return "CGEO";
  return std::string(1, constellation_letter(sat.sys));
}

// Validity window (s) of RTKLIB's seleph/selgeph; midpoint queries stay inside it.
double window_s(Constellation c) {
  switch (c) {
    case Constellation::kGlonass:
      return 1800.0;
    case Constellation::kGalileo:
      return 10800.0;
    case Constellation::kBeidou:
      return 21600.0;
    default:
      return 7200.0;
  }
}

struct Query {
  SatId sat;
  GnssTime t;
  bool at_toe_healthy = false;  // t is exactly the toe of a healthy record of this satellite
};

// An ephemeris record's identity as the oracle reads it: toe (GPST), issue of data and (-1 =
// any) the Galileo data-sources word.
struct RecordKey {
  GnssTime toe;
  int iode = -1;
  int code = -1;
};

struct OracleRow {
  bool none = true;
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();
  Eigen::Vector3d vel = Eigen::Vector3d::Zero();
  double clk = 0.0;
  RecordKey rec;
};

struct Stats {
  int compared = 0;            // state pairs compared (any of the three ways below)
  int same_selection = 0;      // canyon's compute() chose the oracle's record
  int selection_diff = 0;      // canyon chose another record:
  int tie = 0;                 //   both toes equally far from t (either is "nearest")
  int same_toe_other = 0;      //   same toe, other issue/data source (e.g. GAL I/NAV vs F/NAV)
  int other_toe = 0;           //   a different, not equally near toe
  int toe_selection_diff = 0;  // at a healthy record's own toe, canyon chose another toe / none
  int at_toe_healthy = 0;
  int only_oracle = 0;            // oracle has a state, canyon none
  int only_canyon = 0;            // canyon has a state, oracle (RTKLIB selection) none
  int oracle_record_missing = 0;  // the oracle's record is not in canyon's nav data
  int canyon_record_unknown = 0;  // canyon's selected record is not in RTKLIB's parse
  double max_pos = 0.0, max_clk = 0.0, max_vel = 0.0;
  std::string worst_pos, worst_clk, worst_vel;
  std::map<std::string, std::vector<std::string>> notes;  // examples by kind of difference
};

void note(Stats* s, const std::string& kind, const std::string& text) {
  auto& v = s->notes[kind];
  if (v.size() < 3) v.push_back(text);
}

std::string describe(const Query& q) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%s %d %.3f", q.sat.to_string().c_str(), q.t.week(), q.t.tow_s());
  return buf;
}

std::string tow_str(GnssTime t) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.0f", t.tow_s());
  return buf;
}

bool same_time(GnssTime a, GnssTime b) { return std::abs(a - b) < 1e-3; }

std::vector<Query> build_queries(const NavData& nav) {
  std::map<SatId, std::vector<std::pair<GnssTime, bool>>> toes;  // (toe, healthy)
  for (const auto& e : nav.kepler) toes[e.sat].push_back({e.toe, e.health == 0.0});
  for (const auto& g : nav.glonass) toes[g.sat].push_back({g.toe, g.health == 0});
  std::map<std::pair<SatId, std::int64_t>, Query> out;
  auto add = [&](SatId sat, GnssTime t, bool at_toe_healthy) {
    Query& q = out[{sat, t.ns}];
    q.sat = sat;
    q.t = t;
    q.at_toe_healthy = q.at_toe_healthy || at_toe_healthy;
  };
  for (auto& [sat, list] : toes) {
    std::sort(list.begin(), list.end());
    const bool glo = sat.sys == Constellation::kGlonass;
    const std::vector<double> offsets = glo ? std::vector<double>{-1500, -900, 0, 600, 1500}
                                            : std::vector<double>{-1800, -900, 0, 600, 1500};
    for (const auto& [toe, healthy] : list) {
      for (double off : offsets) add(sat, toe.plus_s(off), off == 0.0 && healthy);
    }
    for (std::size_t i = 1; i < list.size(); ++i) {
      const double gap = list[i].first - list[i - 1].first;
      if (gap < 4.0 || gap > 2.0 * window_s(sat.sys)) continue;
      const GnssTime mid = list[i - 1].first.plus_s(std::floor(gap / 2.0));
      for (double off : {-1.0, 0.0, 1.0}) add(sat, mid.plus_s(off), false);
    }
  }
  std::vector<Query> v;
  for (auto& [key, q] : out) v.push_back(q);
  return v;
}

// Runs the oracle over `lines` (one query each); returns its output lines or an error text.
bool run_oracle(const std::vector<std::string>& nav_paths, const std::vector<std::string>& lines,
                const fs::path& dir, const std::string& tag, std::vector<std::string>* out_lines,
                std::string* error) {
  const fs::path times = dir / (tag + "_times.txt"), out = dir / (tag + "_out.txt"),
                 err = dir / (tag + "_err.txt");
  {
    std::ofstream f(times);
    for (const auto& l : lines) f << l << "\n";
  }
  std::string cmd = std::string(kPython) + " '" + oracle_script().string() + "'";
  for (const auto& p : nav_paths) cmd += " '" + p + "'";
  cmd += " --times '" + times.string() + "' > '" + out.string() + "' 2> '" + err.string() + "'";
  const int rc = std::system(cmd.c_str());
  std::stringstream err_text;
  err_text << std::ifstream(err).rdbuf();
  if (rc != 0) {
    *error = "oracle failed (" + std::to_string(rc) + "): " + cmd + "\n" + err_text.str();
    return false;
  }
  std::ifstream f(out);
  for (std::string l; std::getline(f, l);) {
    if (!l.empty()) out_lines->push_back(l);
  }
  if (out_lines->size() != lines.size()) {
    *error = "oracle answered " + std::to_string(out_lines->size()) + " of " +
             std::to_string(lines.size()) + " queries\n" + err_text.str();
    return false;
  }
  return true;
}

std::optional<OracleRow> parse_row(const std::string& line, const Query& q, std::string* err) {
  std::istringstream in(line);
  std::string sat, week, tow, x;
  in >> sat >> week >> tow >> x;
  if (sat != q.sat.to_string() || week != std::to_string(q.t.week())) {
    *err = "oracle line out of step: '" + line + "' for query " + describe(q);
    return std::nullopt;
  }
  OracleRow r;
  if (x == "NONE") return r;
  r.none = false;
  double y = 0, z = 0, toe_tow = 0;
  int toe_week = 0;
  in >> y >> z >> r.clk >> toe_week >> toe_tow >> r.rec.iode >> r.rec.code >> r.vel.x() >>
      r.vel.y() >> r.vel.z();
  if (!in) {
    *err = "cannot parse oracle line: '" + line + "'";
    return std::nullopt;
  }
  r.pos = {std::stod(x), y, z};
  r.rec.toe = GnssTime::from_week_tow(toe_week, toe_tow);
  return r;
}

// The record compute() uses (select_*), as a RecordKey; nullopt if none.
std::optional<RecordKey> canyon_selection(const EphemerisStore& store, const Query& q) {
  if (q.sat.sys == Constellation::kGlonass) {
    const GlonassEphemeris* g = store.select_glonass(q.sat, q.t);
    if (!g) return std::nullopt;
    return RecordKey{g->toe, -1, -1};
  }
  const KeplerEphemeris* e = store.select_kepler(q.sat, q.t);
  if (!e) return std::nullopt;
  return RecordKey{e->toe, static_cast<int>(e->iode),
                   q.sat.sys == Constellation::kGalileo ? static_cast<int>(e->codes_on_l2) : -1};
}

bool same_record(SatId sat, const RecordKey& mine, const RecordKey& theirs) {
  if (!same_time(mine.toe, theirs.toe)) return false;
  if (sat.sys == Constellation::kGlonass) return true;
  if (mine.iode != theirs.iode) return false;
  return sat.sys != Constellation::kGalileo || mine.code == theirs.code;
}

// canyon's state from the record of its nav data that is the oracle's; among duplicates with
// the same key, the one closest to the oracle's answer.
std::optional<SatState> state_of_oracle_record(const NavData& nav, const Query& q,
                                               const OracleRow& o) {
  std::optional<SatState> best;
  auto consider = [&](const SatState& s) {
    if (!best || (s.pos_m - o.pos).norm() < (best->pos_m - o.pos).norm()) best = s;
  };
  if (q.sat.sys == Constellation::kGlonass) {
    for (const auto& g : nav.glonass) {
      if (g.sat == q.sat && same_time(g.toe, o.rec.toe)) consider(glonass_state(g, q.t));
    }
  } else {
    for (const auto& e : nav.kepler) {
      const RecordKey k{
          e.toe, static_cast<int>(e.iode),
          q.sat.sys == Constellation::kGalileo ? static_cast<int>(e.codes_on_l2) : -1};
      if (e.sat == q.sat && same_record(q.sat, k, o.rec)) consider(kepler_state(e, q.t));
    }
  }
  return best;
}

void compare(const Query& q, const OracleRow& o, const SatState& s, const char* how, Stats* st) {
  ++st->compared;
  const double dp = (s.pos_m - o.pos).norm();
  const double dc = std::abs(s.clock_bias_s - o.clk);
  const double dv = (s.vel_m_s - o.vel).norm();
  char buf[200];
  if (dp > st->max_pos) {
    st->max_pos = dp;
    std::snprintf(buf, sizeof(buf), "%s [%s, toe %s] %.4f m", describe(q).c_str(), how,
                  tow_str(o.rec.toe).c_str(), dp);
    st->worst_pos = buf;
  }
  if (dc > st->max_clk) {
    st->max_clk = dc;
    std::snprintf(buf, sizeof(buf), "%s [%s, toe %s] %.4f ns", describe(q).c_str(), how,
                  tow_str(o.rec.toe).c_str(), dc * 1e9);
    st->worst_clk = buf;
  }
  if (dv > st->max_vel) {
    st->max_vel = dv;
    std::snprintf(buf, sizeof(buf), "%s [%s, toe %s] %.5f m/s", describe(q).c_str(), how,
                  tow_str(o.rec.toe).c_str(), dv);
    st->worst_vel = buf;
  }
}

class SatposOracleTest : public ::testing::TestWithParam<NavSet> {};

TEST_P(SatposOracleTest, MatchesRtklibTransliteration) {
  const NavSet& set = GetParam();
  for (const auto& f : set.files) CANYON_REQUIRE_SHARED(f);
  if (!fs::exists(kPython)) GTEST_SKIP() << kPython << " not found: the oracle cannot run";
  ASSERT_TRUE(fs::exists(oracle_script())) << "oracle script missing: " << oracle_script();

  // canyon's parse of the nav files.
  NavData nav;
  std::vector<std::string> paths;
  for (const auto& f : set.files) {
    paths.push_back(testing::shared_data(f));
    auto text = read_file(paths.back());
    ASSERT_TRUE(text.ok()) << text.error().message;
    auto parsed = parse_rinex_nav(*text, paths.back());
    ASSERT_TRUE(parsed.ok()) << parsed.error().message;
    merge_nav(&nav, *parsed);
  }
  const EphemerisStore store(nav);
  const std::vector<Query> queries = build_queries(nav);
  ASSERT_FALSE(queries.empty());

  const fs::path dir = fs::path(::testing::TempDir()) /
                       ("canyon_satpos_oracle_" + set.name + "_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::vector<std::string> lines, oracle_out;
  std::string error;
  for (const auto& q : queries) lines.push_back(describe(q));
  ASSERT_TRUE(run_oracle(paths, lines, dir, "select", &oracle_out, &error)) << error;

  // Pass 1: the oracle's own selection.
  std::map<std::string, Stats> stats;
  std::vector<OracleRow> rows;
  std::vector<std::size_t> forced_idx;  // queries to re-ask with canyon's record forced
  std::vector<std::string> forced_lines;
  for (std::size_t i = 0; i < queries.size(); ++i) {
    const Query& q = queries[i];
    const auto row = parse_row(oracle_out[i], q, &error);
    ASSERT_TRUE(row.has_value()) << error;
    rows.push_back(*row);
    const OracleRow& o = *row;
    Stats& st = stats[category(q.sat)];
    if (q.at_toe_healthy) ++st.at_toe_healthy;
    const std::optional<SatState> mine = store.compute(q.sat, q.t);
    const std::optional<RecordKey> sel = canyon_selection(store, q);
    ASSERT_EQ(mine.has_value(), sel.has_value())
        << describe(q) << ": compute() and select_*() disagree on availability";
    auto force = [&]() {
      char buf[96];
      std::snprintf(buf, sizeof(buf), " %d %.3f %d %d", sel->toe.week(), sel->toe.tow_s(),
                    sel->iode, sel->code);
      forced_idx.push_back(i);
      forced_lines.push_back(describe(q) + buf);
    };
    if (o.none) {
      if (mine) {
        ++st.only_canyon;
        note(&st, "only-canyon",
             describe(q) + ": RTKLIB selects none, canyon toe " + tow_str(sel->toe));
        force();
      }
      continue;
    }
    if (!mine) {
      ++st.only_oracle;
      if (q.at_toe_healthy) ++st.toe_selection_diff;
      note(&st, "only-rtklib",
           describe(q) + ": RTKLIB selects toe " + tow_str(o.rec.toe) + ", canyon none");
    } else if (same_record(q.sat, *sel, o.rec)) {
      ++st.same_selection;
      compare(q, o, *mine, "compute", &st);
      continue;
    } else {
      ++st.selection_diff;
      std::string kind = "other-toe";
      if (same_time(sel->toe, o.rec.toe)) {
        kind = "same-toe-other-record";
        ++st.same_toe_other;
      } else if (std::abs(std::abs(q.t - sel->toe) - std::abs(q.t - o.rec.toe)) < 1e-3) {
        kind = "tie";
        ++st.tie;
      } else {
        ++st.other_toe;
        if (q.at_toe_healthy) ++st.toe_selection_diff;
      }
      note(&st, kind,
           describe(q) + ": RTKLIB toe " + tow_str(o.rec.toe) + " iode " +
               std::to_string(o.rec.iode) + " code " + std::to_string(o.rec.code) +
               ", canyon toe " + tow_str(sel->toe) + " iode " + std::to_string(sel->iode) +
               " code " + std::to_string(sel->code));
      force();
    }
    // Selection differs: canyon's orbit maths on the oracle's own record.
    const auto theirs = state_of_oracle_record(nav, q, o);
    if (!theirs) {
      ++st.oracle_record_missing;
      note(&st, "missing",
           describe(q) + ": RTKLIB's record (toe " + tow_str(o.rec.toe) + ") not in canyon's nav");
      continue;
    }
    compare(q, o, *theirs, "oracle's record", &st);
  }

  // Pass 2: compute() on canyon's own choice against the oracle forced onto that record.
  if (!forced_lines.empty()) {
    std::vector<std::string> forced_out;
    ASSERT_TRUE(run_oracle(paths, forced_lines, dir, "forced", &forced_out, &error)) << error;
    for (std::size_t k = 0; k < forced_idx.size(); ++k) {
      const Query& q = queries[forced_idx[k]];
      const auto row = parse_row(forced_out[k], q, &error);
      ASSERT_TRUE(row.has_value()) << error;
      Stats& st = stats[category(q.sat)];
      if (row->none) {
        ++st.canyon_record_unknown;
        std::string off;
        const OracleRow& own = rows[forced_idx[k]];
        if (!own.none) {
          const SatState s = *store.compute(q.sat, q.t);
          char buf[128];
          std::snprintf(buf, sizeof(buf), "; compute() is %.1f m, %.3f ns from RTKLIB's (toe %s)",
                        (s.pos_m - own.pos).norm(), (s.clock_bias_s - own.clk) * 1e9,
                        tow_str(own.rec.toe).c_str());
          off = buf;
        }
        note(&st, "canyon-record-unknown",
             forced_lines[k] + ": RTKLIB's parse has no record with canyon's toe/iode" + off);
        continue;
      }
      compare(q, *row, *store.compute(q.sat, q.t), "compute, forced", &st);
    }
  }

  std::ostringstream report;
  report << "[" << set.name << "] " << queries.size() << " queries\n";
  for (const auto& [cat, st] : stats) {
    char buf[512];
    std::snprintf(buf, sizeof(buf),
                  "  %-4s compared %5d | max pos %.5f m, clk %.6f ns, vel %.5f m/s | selection: "
                  "same %d, other %d (tie %d, same toe %d, other toe %d), only-rtklib %d, "
                  "only-canyon %d, rtklib-record-missing %d, canyon-record-unknown %d\n",
                  cat.c_str(), st.compared, st.max_pos, st.max_clk * 1e9, st.max_vel,
                  st.same_selection, st.selection_diff, st.tie, st.same_toe_other, st.other_toe,
                  st.only_oracle, st.only_canyon, st.oracle_record_missing,
                  st.canyon_record_unknown);
    report << buf;
    for (const auto& [kind, v] : st.notes) {
      for (const auto& n : v) report << "       " << kind << " e.g. " << n << "\n";
    }
  }
  std::cout << report.str();

  for (const auto& cat : set.expected) {
    ASSERT_TRUE(stats.count(cat) && stats[cat].same_selection > 0)
        << set.name << ": no " << cat << " satellite was compared\n"
        << report.str();
  }
  for (const auto& [cat, st] : stats) {
    EXPECT_LE(st.max_pos, kMaxPosDiffM) << set.name << " " << cat << " worst " << st.worst_pos;
    EXPECT_LE(st.max_clk, kMaxClockDiffS) << set.name << " " << cat << " worst " << st.worst_clk;
    EXPECT_LE(st.max_vel, kMaxVelDiffMS) << set.name << " " << cat << " worst " << st.worst_vel;
    EXPECT_EQ(st.oracle_record_missing, 0)
        << set.name << " " << cat << ": records RTKLIB reads that canyon's parser lacks";
    EXPECT_EQ(st.canyon_record_unknown, 0)
        << set.name << " " << cat << ": canyon selected records (toe/iode) RTKLIB does not have";
    // Selection rules differ on purpose (health, fit interval, windows), but at a healthy
    // record's own toe any nearest-toe rule must pick that toe: more than 2% misses there is a
    // systematic selection bug.
    EXPECT_LE(st.toe_selection_diff, std::max(1, st.at_toe_healthy / 50))
        << set.name << " " << cat << ": at " << st.at_toe_healthy
        << " healthy toes canyon chose another ephemeris " << st.toe_selection_diff << " times";
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

INSTANTIATE_TEST_SUITE_P(SharedNav, SatposOracleTest,
                         ::testing::Values(NavSet{"urbannav_hk_2019",
                                                  {"urbannav_hk_20190428_tst/hksc1180.19n",
                                                   "urbannav_hk_20190428_tst/hksc1180.19b"},
                                                  {"G", "C", "CGEO"}},
                                           NavSet{"hk_2020",
                                                  {"hk_20200603_tst_static_f9p/hksc155d.20n",
                                                   "hk_20200603_tst_static_f9p/hksc155d.20g",
                                                   "hk_20200603_tst_static_f9p/hksc155d.20l",
                                                   "hk_20200603_tst_static_f9p/hksc155d.20b"},
                                                  {"G", "R", "E", "C", "CGEO"}},
                                           NavSet{"berlin_2016",
                                                  {"smartloc_berlin_potsdamer_platz/brdc1580.16n",
                                                   "smartloc_berlin_potsdamer_platz/brdc1580.16g"},
                                                  {"G", "R"}},
                                           NavSet{"tokyo_2021",
                                                  {"ge_fisheye_static_tokyo/rover.nav"},
                                                  {"G", "R", "E", "C", "CGEO", "J"}}),
                         [](const ::testing::TestParamInfo<NavSet>& info) {
                           return info.param.name;
                         });

}  // namespace
}  // namespace canyon
