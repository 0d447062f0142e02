// Tests of the ground-truth readers on every reference file in shared/data.
#include "tools/lib/truth.h"

#include <gtest/gtest.h>

#include <string>

#include "tests/unit/test_data.h"

namespace canyon {
namespace {

using testing::shared_data;

// ECEF references below were computed independently with /usr/bin/python3 from the WGS84
// closed form (N = a / sqrt(1 - e^2 sin^2 lat); x = (N + h) cos lat cos lon, y = (N + h) cos lat
// sin lon, z = (N (1 - e^2) + h) sin lat; a = 6378137, f = 1/298.257223563), printed to 0.1 mm.
void expect_ecef(const Eigen::Vector3d& got, double x, double y, double z) {
  EXPECT_NEAR(got.x(), x, 2e-4);
  EXPECT_NEAR(got.y(), y, 2e-4);
  EXPECT_NEAR(got.z(), z, 2e-4);
}

Result<Truth> read(const std::string& rel, const TruthOptions& o = {}) {
  return read_truth_file(shared_data(rel), o);
}

TEST(Truth, GraphGnssCsvWithWeek) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/groundTruth_TST.csv");
  Result<Truth> t = read("urbannav_hk_20190428_tst/groundTruth_TST.csv");
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_EQ(t->format, TruthFormat::kGraphGnssCsv);
  ASSERT_EQ(t->epochs.size(), 485u);  // TOW 46701..47185 at 1 Hz (SOURCES.md)
  EXPECT_EQ(t->epochs.front().t, GnssTime::from_week_tow(2051, 46701.0));
  EXPECT_EQ(t->epochs.back().t, GnssTime::from_week_tow(2051, 47185.0));
  // 2051,46701,22.30115538,114.17900033,6.59589290
  expect_ecef(t->epochs.front().ecef_m, -2418178.1114, 5385969.0297, 2405301.8108);
}

TEST(Truth, GraphGnssCsvTowOnlyNeedsReferenceWeek) {
  CANYON_REQUIRE_SHARED("hk_20200603_tst_static_f9p/groundTruth_TST.csv");
  Result<Truth> none = read("hk_20200603_tst_static_f9p/groundTruth_TST.csv");
  EXPECT_FALSE(none.ok());
  TruthOptions o;
  // Obs start of that run: 2020/06/03 03:02:27 GPST = week 2108, TOW 270147 (rtklibResult.pos).
  o.reference_time = GnssTime::from_week_tow(2108, 270147.0);
  Result<Truth> t = read("hk_20200603_tst_static_f9p/groundTruth_TST.csv", o);
  ASSERT_TRUE(t.ok()) << t.error().message;
  ASSERT_EQ(t->epochs.size(), 157u);
  EXPECT_EQ(t->epochs.front().t, GnssTime::from_week_tow(2108, 270149.0));
  // 270149,270149,22.299915404,114.177707462,4.890000000
  expect_ecef(t->epochs.front().ecef_m, -2418077.2710, 5386069.6872, 2405174.1252);
  // The week is the one putting the epoch nearest the reference: a TOW late in the week seen
  // from a reference just after the rollover belongs to the previous week.
  o.reference_time = GnssTime::from_week_tow(2109, 1000.0);
  Result<Truth> t2 = parse_truth("604000,604000,22.3,114.1,5\n604001,604001,22.3,114.1,5\n", o);
  ASSERT_TRUE(t2.ok()) << t2.error().message;
  EXPECT_EQ(t2->epochs.front().t, GnssTime::from_week_tow(2108, 604000.0));
}

TEST(Truth, SpanTextWithAndWithoutHeader) {
  CANYON_REQUIRE_SHARED("urbannav_hk_2021_groundtruth/UrbanNav_TST_GT_raw.txt.gz");
  Result<Truth> t = read("urbannav_hk_2021_groundtruth/UrbanNav_TST_GT_raw.txt.gz");
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_EQ(t->format, TruthFormat::kSpanText);
  ASSERT_EQ(t->epochs.size(), 787u);  // 789 lines minus the two header lines
  // "1621218775.00 2158.00000  95593.00   22 18 04.31949  114 10 44.60559  3.472 ..."
  EXPECT_EQ(t->epochs.front().t, GnssTime::from_week_tow(2158, 95593.0));
  expect_ecef(t->epochs.front().ecef_m, -2418181.4994, 5385962.2916, 2405305.1822);

  CANYON_REQUIRE_SHARED("urbannav_hk_2021_groundtruth/UrbanNav_whampoa.txt.gz");
  Result<Truth> w = read("urbannav_hk_2021_groundtruth/UrbanNav_whampoa.txt.gz");
  ASSERT_TRUE(w.ok()) << w.error().message;
  EXPECT_EQ(w->format, TruthFormat::kSpanText);
  EXPECT_EQ(w->epochs.size(), 1539u);
}

TEST(Truth, SmartLocLibRsfRelativeToFirstRinexEpoch) {
  CANYON_REQUIRE_SHARED("smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz_GT.txt.gz");
  CANYON_REQUIRE_SHARED("smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz.obs.gz");
  EXPECT_FALSE(read("smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz_GT.txt.gz").ok());
  Result<GnssTime> t0 =
      parse_time_spec(shared_data("smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz.obs.gz"));
  ASSERT_TRUE(t0.ok()) << t0.error().message;
  // TIME OF FIRST OBS 2016 6 6 11 10 41.7 GPS: Monday of week 1900 -> 86400 + 40241.7.
  EXPECT_EQ(*t0, GnssTime::from_week_tow(1900, 86400.0 + 11 * 3600 + 10 * 60 + 41.7));
  TruthOptions o;
  o.t0 = *t0;
  Result<Truth> t = read("smartloc_berlin_potsdamer_platz/Berlin_Potsdamer_Platz_GT.txt.gz", o);
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_EQ(t->format, TruthFormat::kLibRsfPoint3);
  ASSERT_EQ(t->epochs.size(), 1372u);
  EXPECT_EQ(t->epochs.front().t, *t0);
  EXPECT_DOUBLE_EQ(t->epochs.front().ecef_m.x(), 3785108.1107158);
  // The 8th stamp 1.5999999046326 is the irregular 0.3 s step of the RINEX file: 11:10:43.3.
  EXPECT_EQ(t->epochs[7].t, t0->plus_s(1.6));
}

TEST(Truth, StaticPositionFile) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover_position.txt");
  Result<Truth> t = read("matrtklib_static_nagoya_rtk/rover_position.txt");
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_TRUE(t->is_static);
  ASSERT_EQ(t->epochs.size(), 1u);
  // 35.13469901 136.97757549 104.8626
  expect_ecef(t->epochs.front().ecef_m, -3817681.3807, 3562839.9785, 3650158.3760);
  Result<Truth> x = parse_truth("-3817681.3807 3562839.9785 3650158.3760\n", {});
  ASSERT_TRUE(x.ok());
  EXPECT_TRUE(x->is_static);
  EXPECT_DOUBLE_EQ(x->epochs.front().ecef_m.x(), -3817681.3807);
}

TEST(Truth, RtklibPosAsTruthWithQualityFilter) {
  CANYON_REQUIRE_SHARED("matrtklib_static_nagoya_rtk/rover_rtk.pos");
  TruthOptions o;
  o.pos_max_quality = 1;
  Result<Truth> t = read("matrtklib_static_nagoya_rtk/rover_rtk.pos", o);
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_EQ(t->format, TruthFormat::kRtklibPos);
  EXPECT_EQ(t->epochs.size(), 301u);  // all 301 epochs are Q=1 (awk count)
  // 2024/06/24 08:20:00.000 GPST = week 2320, TOW 116400 (file header).
  EXPECT_EQ(t->epochs.front().t, GnssTime::from_week_tow(2320, 116400.0));
  const std::string floats =
      "2051 1.000 22.3 114.1 10.0 2 8\n2051 2.000 22.3 114.1 10.0 1 8\n2051 3.000 22.3 114.1 10 5 "
      "8\n";
  Result<Truth> f = parse_truth(floats, o);
  ASSERT_TRUE(f.ok()) << f.error().message;
  ASSERT_EQ(f->epochs.size(), 1u);
  EXPECT_EQ(f->epochs.front().t, GnssTime::from_week_tow(2051, 2.0));
}

TEST(Truth, PpcReferenceCsvEcefAndLlh) {
  // Header of the taroz PPC-Dataset reference.csv.
  const std::string ecef =
      "GPS TOW (s),GPS Week,Latitude (deg),Longitude (deg),Ellipsoid Height (m),ECEF X (m),"
      "ECEF Y (m),ECEF Z (m),Roll (deg),Pitch (deg),Heading (deg)\n"
      "187470.2,2324,35.0,139.0,10.0,-3961767.630,3349008.712,3698309.780,0,0,0\n"
      "187470.0,2324,35.0,139.0,10.0,-3961767.000,3349008.000,3698309.000,0,0,0\n";
  EXPECT_EQ(detect_truth_format(ecef), TruthFormat::kPpcReferenceCsv);
  Result<Truth> t = parse_truth(ecef, {});
  ASSERT_TRUE(t.ok()) << t.error().message;
  ASSERT_EQ(t->epochs.size(), 2u);
  // Sorted by time; ECEF columns win over lat/lon when both exist.
  EXPECT_EQ(t->epochs.front().t, GnssTime::from_week_tow(2324, 187470.0));
  EXPECT_DOUBLE_EQ(t->epochs.back().ecef_m.x(), -3961767.630);
  const std::string llh =
      "GPS TOW (s),GPS Week,Latitude (deg),Longitude (deg),Ellipsoid Height (m)\n"
      "10.00,2324,35.13469901,136.97757549,104.8626\n";
  Result<Truth> l = parse_truth(llh, {});
  ASSERT_TRUE(l.ok()) << l.error().message;
  expect_ecef(l->epochs.front().ecef_m, -3817681.3807, 3562839.9785, 3650158.3760);
}

TEST(Truth, DetectsEveryFormat) {
  EXPECT_EQ(detect_truth_format("2051,46701,22.30115538,114.17900033,6.59589290\n"),
            TruthFormat::kGraphGnssCsv);
  EXPECT_EQ(detect_truth_format("point3 0 3785108.1 899901.4 5037234.4 0 0 0 0 0 0 0 0 0\n"),
            TruthFormat::kLibRsfPoint3);
  EXPECT_EQ(detect_truth_format("1621578524.00 2158.00000 455342.00   22 18 05.61075  114 11 "
                                "25.11071        2.894  -0.004   0.001  -0.007\n"),
            TruthFormat::kSpanText);
  EXPECT_EQ(detect_truth_format("% program : x\n2051 1.0 22 114 1 5 8\n"), TruthFormat::kRtklibPos);
  EXPECT_EQ(detect_truth_format("35.134707705 136.977577939 104.853"), TruthFormat::kStaticPoint);
  EXPECT_EQ(detect_truth_format("hello world\n"), TruthFormat::kAuto);
  EXPECT_FALSE(parse_truth("hello world\n", {}).ok());
}

TEST(Truth, TimeSpecForms) {
  const GnssTime expect = GnssTime::from_week_tow(1900, 126641.7);
  for (const char* s : {"1900,126641.7", "1900:126641.7", "1900 126641.7", "2016/06/06 11:10:41.7",
                        "2016-06-06T11:10:41.7"}) {
    Result<GnssTime> t = parse_time_spec(s);
    ASSERT_TRUE(t.ok()) << s << ": " << t.error().message;
    EXPECT_EQ(*t, expect) << s;
  }
  EXPECT_FALSE(parse_time_spec("yesterday").ok());
}

TEST(Truth, RinexObsSpan) {
  const std::string header =
      "     3.03           OBSERVATION DATA    M                   RINEX VERSION / TYPE\n"
      "  2019     4    28    12    44   33.9970000     GPS         TIME OF FIRST OBS   \n"
      "  2019     4    28    13    13   53.0010000     GPS         TIME OF LAST OBS    \n"
      "                                                            END OF HEADER       \n";
  Result<ObsSpan> s = parse_rinex_obs_span(header);
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_EQ(s->first, GnssTime::from_week_tow(2051, 45873.997));
  ASSERT_TRUE(s->last.has_value());
  EXPECT_EQ(*s->last, GnssTime::from_week_tow(2051, 47633.001));
}

}  // namespace
}  // namespace canyon
