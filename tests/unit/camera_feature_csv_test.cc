// drivers/camera feature_csv: frames split on t_ns, byte-at-a-time feeding equals one feed, and
// every kind of bad line counted and the first one named.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "drivers/camera/feature_csv.h"

namespace canyon {
namespace {

constexpr const char* kGood =
    "# t_ns: exposure time\n"
    "t_ns,track_id,u_px,v_px\n"
    "1000,0,10.5,20.25\n"
    "1000,7,-0.5,1199.5\n"
    "\n"
    "2000,0,11.0,21.0\r\n"
    "3000,9,5e2,3.0";  // no final newline

TEST(FeatureCsv, FramesByTimeAndAnyChunking) {
  FeatureCsvParser whole;
  std::vector<vision::FeatureFrame> a;
  whole.feed(kGood, &a);
  // Frame 2000 is complete only once a later row is read; the unterminated last line is not.
  EXPECT_EQ(a.size(), 1U);
  whole.finish(&a);
  ASSERT_EQ(a.size(), 3U);
  EXPECT_EQ(a[0].t_ns, 1000);
  ASSERT_EQ(a[0].features.size(), 2U);
  EXPECT_EQ(a[0].features[1].track_id, 7U);
  EXPECT_EQ(a[0].features[1].u_px, -0.5);
  EXPECT_EQ(a[0].features[1].v_px, 1199.5);
  EXPECT_EQ(a[1].features[0].u_px, 11.0);
  EXPECT_EQ(a[2].features[0].u_px, 500.0);
  EXPECT_EQ(whole.rows(), 4);
  EXPECT_EQ(whole.bad_lines(), 0);
  EXPECT_EQ(whole.first_bad(), "");
  FeatureCsvParser bytes;
  std::vector<vision::FeatureFrame> b;
  const std::string s(kGood);
  for (char c : s) bytes.feed(std::string_view(&c, 1), &b);
  bytes.finish(&b);
  ASSERT_EQ(b.size(), a.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(b[i].t_ns, a[i].t_ns);
    EXPECT_EQ(b[i].features.size(), a[i].features.size());
  }
}

TEST(FeatureCsv, BadLinesCountedAndTheFirstNamed) {
  const std::string text =
      "t_ns,track_id,u_px,v_px\n"
      "1000,1,2,3\n"
      "1000,1,2\n"      // line 3: three fields
      "1000,1,2,3,4\n"  // five
      "x,1,2,3\n"       // not a time
      "-5,1,2,3\n"      // negative time
      "1000,-1,2,3\n"   // negative id
      "1000,1,nan,3\n"  // not finite
      "1000,1,2,1e9\n"  // too far
      "2000,1,2,3\n"
      "1500,1,2,3\n"             // back in time
      + std::string(300, '1') +  // over 256 bytes
      "\n2000,2,4,5\n";
  FeatureCsvParser p;
  std::vector<vision::FeatureFrame> out;
  p.feed(text, &out);
  p.finish(&out);
  EXPECT_EQ(p.bad_lines(), 9);
  EXPECT_EQ(p.first_bad(), "line 3: expected 4 fields t_ns,track_id,u_px,v_px");
  ASSERT_EQ(out.size(), 2U);
  EXPECT_EQ(out[0].features.size(), 1U);
  EXPECT_EQ(out[1].t_ns, 2000);
  EXPECT_EQ(out[1].features.size(), 2U);
  EXPECT_EQ(p.rows(), 3);
}

}  // namespace
}  // namespace canyon
