// The shortcuts the SPP speed work took, each against the slow computation it replaces: the RINEX
// fixed-point number path against std::from_chars, and the first-order move of a satellite state
// to the clock-corrected transmission time against a second ephemeris evaluation.
#include <gtest/gtest.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <optional>
#include <random>
#include <string>

#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/rinex_text.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

// The definition parse_real has always had: blanks dropped, D/d/e as exponent letters, a leading
// '+' allowed, then std::from_chars over the whole rest.
rinex_text::Field reference_parse(const std::string& field, double* out) {
  std::string s;
  for (char c : field) {
    if (c == ' ' || c == '\t' || c == '\r') continue;
    s.push_back(c == 'D' || c == 'd' || c == 'e' ? 'E' : c);
  }
  if (s.empty()) return rinex_text::Field::kBlank;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;
  if (b == e) return rinex_text::Field::kBad;
  for (const char* p = b; p != e; ++p) {
    const char c = *p;
    if (!((c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' || c == 'E')) {
      return rinex_text::Field::kBad;
    }
  }
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(b, e, v);
  if (ec != std::errc() || ptr != e || !std::isfinite(v)) return rinex_text::Field::kBad;
  *out = v;
  return rinex_text::Field::kOk;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST(SppSpeedPaths, FixedPointNumbersParseBitForBitAsFromChars) {
  std::mt19937_64 rng(20260101);
  const char alphabet[] = "0123456789.-+ D";
  int checked = 0, fast_shapes = 0;
  for (int n = 0; n < 400000; ++n) {
    std::string f;
    if (n % 2 == 0) {
      // Observation-like: optional sign, 1-16 digits with a point somewhere, blank padding.
      const int digits = 1 + static_cast<int>(rng() % 16);
      const int point = static_cast<int>(rng() % static_cast<unsigned>(digits + 1));
      f.assign(rng() % 4, ' ');
      if (rng() % 3 == 0) f.push_back(rng() % 2 ? '-' : '+');
      for (int i = 0; i < digits; ++i) {
        if (i == point) f.push_back('.');
        f.push_back(static_cast<char>('0' + rng() % 10));
      }
      if (rng() % 8 == 0) f.push_back(' ');
      ++fast_shapes;
    } else {
      // Anything from the RINEX number alphabet (exponents, stray signs, blanks inside).
      const int len = 1 + static_cast<int>(rng() % 18);
      for (int i = 0; i < len; ++i) f.push_back(alphabet[rng() % (sizeof(alphabet) - 1)]);
    }
    double got = 12345.0, want = 12345.0;
    const rinex_text::Field a = rinex_text::parse_real(f, &got);
    const rinex_text::Field b = reference_parse(f, &want);
    ASSERT_EQ(a, b) << "'" << f << "'";
    if (a == rinex_text::Field::kOk) {
      ASSERT_TRUE(same_bits(got, want)) << "'" << f << "': " << got << " vs " << want;
      ++checked;
    }
  }
  // Hand-picked edges: -0, no integer part, 15 and 16 digits, the largest exact decimal scale.
  for (const char* f : {"-0.000", "  .5", "5.", "-123456789012.345", "1234567890123456",
                        "0.000000000000001", "9.999999999999999", "+ 1 2.5", "-", ".", "1.-2"}) {
    double got = 1.0, want = 1.0;
    const rinex_text::Field a = rinex_text::parse_real(f, &got);
    ASSERT_EQ(a, reference_parse(f, &want)) << f;
    if (a == rinex_text::Field::kOk) {
      EXPECT_TRUE(same_bits(got, want)) << f;
    }
  }
  EXPECT_GT(checked, 200000);
  EXPECT_GT(fast_shapes, 0);
}

// The WLS stage evaluates each satellite once at the pseudorange transmission time and moves the
// state by the satellite clock offset dt (< 1 ms) with its velocity and clock drift; a second
// evaluation at t - dt is the reference. What spp.cc relies on: micrometres and < 1e-18 s, far
// below the code noise (decimetres) and the broadcast orbit error (metre).
TEST(SppSpeedPaths, FirstOrderClockMoveEqualsReevaluation) {
  const std::string dir = "urbannav_hk_20190428_tst/";
  CANYON_REQUIRE_SHARED(dir + "hksc1180.19n");
  NavData nav;
  for (const char* f : {"hksc1180.19n", "hksc1180.19b"}) {
    const Result<std::string> text = read_file(testing::shared_data(dir + f));
    ASSERT_TRUE(text.ok());
    const Result<NavData> one = parse_rinex_nav(*text, f);
    ASSERT_TRUE(one.ok()) << one.error().message;
    nav.kepler.insert(nav.kepler.end(), one->kepler.begin(), one->kepler.end());
  }
  const EphemerisStore store(nav);
  int compared = 0;
  double worst_m = 0.0, worst_s = 0.0;
  for (const KeplerEphemeris& e : nav.kepler) {
    for (double dt_s = -3000.0; dt_s <= 3000.0; dt_s += 1500.0) {
      const GnssTime t = e.toe.plus_s(dt_s);
      const std::optional<SatState> s1 = store.compute(e.sat, t);
      if (!s1) continue;
      const double clk_s = -s1->clock_bias_s;
      const std::optional<SatState> s2 = store.compute(e.sat, t.plus_s(clk_s));
      ASSERT_TRUE(s2);
      if (s2->iode != s1->iode) continue;  // another ephemeris took over at the boundary
      const Eigen::Vector3d moved = s1->pos_m + s1->vel_m_s * clk_s;
      const double clock_moved = s1->clock_bias_s + s1->clock_drift_s_s * clk_s;
      worst_m = std::max(worst_m, (moved - s2->pos_m).norm());
      worst_s = std::max(worst_s, std::fabs(clock_moved - s2->clock_bias_s));
      ++compared;
    }
  }
  EXPECT_GT(compared, 500);
  EXPECT_LT(worst_m, 1e-5);
  EXPECT_LT(worst_s, 1e-18);
  std::printf("first-order clock move: %d states, worst %.3g m, %.3g s\n", compared, worst_m,
              worst_s);
}

}  // namespace
}  // namespace canyon
