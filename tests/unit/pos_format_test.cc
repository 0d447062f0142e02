// Tests of the RTKLIB .pos writer and reader against rnx2rtkp 2.4.3 b34 output and shared files.
#include "tools/lib/pos_format.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "tests/unit/test_data.h"

namespace canyon {
namespace {

// Golden text produced by the Debian rtklib 2.4.3 b34 package:
//   rnx2rtkp -p 0 -sys G,C [-t] [-e] -o x.pos COM3_190428_124409.obs hksc1180.19n hksc1180.19b
// (obs inflated from urbannav_hk_20190428_tst). First epoch of each run. Note RTKLIB's endings:
// LF for the "% program" block, CRLF for the legend, the column header and every solution line.
constexpr const char* kRnx2rtkpHeaderWeekTow =
    "% program   : rnx2rtkp ver.2.4.3 b34\n"
    "% inp file  : tst.obs\n"
    "% inp file  : /work/shared/data/urbannav_hk_20190428_tst/hksc1180.19n\n"
    "% inp file  : /work/shared/data/urbannav_hk_20190428_tst/hksc1180.19b\n"
    "% obs start : 2019/04/28 12:44:34.0 GPST (week2051  45874.0s)\n"
    "% obs end   : 2019/04/28 13:13:53.0 GPST (week2051  47633.0s)\n"
    "%\n"
    "% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of "
    "satellites)\r\n"
    "%  GPST          latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  "
    "sdne(m)  sdeu(m)  sdun(m) age(s)  ratio\r\n";
constexpr const char* kRnx2rtkpLlhWeekTow =
    "2051  45874.000   22.301488584  114.190309377    22.2825   5   8   6.1942   5.9971  31.6842   "
    "2.4494 -11.1722   6.1897   0.00    0.0\r\n";
constexpr const char* kRnx2rtkpXyzHeaderCalendar =
    "% (x/y/z-ecef=WGS84,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)\r\n"
    "%  GPST                      x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)   "
    "sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio\r\n";
constexpr const char* kRnx2rtkpXyzCalendar =
    "2019/04/28 12:44:34.000  -2419241.3571   5385492.0913   2405341.9008   5   8   9.0881  "
    "28.1303  14.2937 -14.8848  18.7414 -10.5802   0.00    0.0\r\n";
// rnx2rtkp with out-outopt=on, pos1-navsys=33 (GPS+BDS), broadcast iono, Saastamoinen.
constexpr const char* kRnx2rtkpOptionsBlock =
    "% pos mode  : Single\r\n"
    "% elev mask : 15.0 deg\r\n"
    "% ionos opt : Broadcast\r\n"
    "% tropo opt : Saastamoinen\r\n"
    "% ephemeris : Broadcast\r\n"
    "% navi sys  : GPS BDS\r\n"
    "%\n";

// The solution behind the golden lines, rebuilt from the x/y/z line: ECEF position and the ECEF
// covariance from the printed sd's (variance = sd^2, covariance = sign * sd^2).
PositionSolution golden_solution() {
  PositionSolution s;
  s.t = GnssTime::from_week_tow(2051, 45874.0);
  s.status = SolutionStatus::kOk;
  s.ecef_m = Eigen::Vector3d(-2419241.3571, 5385492.0913, 2405341.9008);
  const auto sq = [](double sd) { return sd < 0 ? -sd * sd : sd * sd; };
  s.cov_ecef_m2 << sq(9.0881), sq(-14.8848), sq(-10.5802),  //
      sq(-14.8848), sq(28.1303), sq(18.7414),               //
      sq(-10.5802), sq(18.7414), sq(14.2937);
  s.n_used = 8;
  return s;
}

TEST(PosFormat, HeaderMatchesRnx2rtkpByteForByte) {
  PosHeader h;
  h.program = "rnx2rtkp ver.2.4.3 b34";
  h.inp_files = {"tst.obs", "/work/shared/data/urbannav_hk_20190428_tst/hksc1180.19n",
                 "/work/shared/data/urbannav_hk_20190428_tst/hksc1180.19b"};
  // TIME OF FIRST/LAST OBS are 12:44:33.997 and 13:13:53.001; RTKLIB prints them to 0.1 s.
  h.obs_start = GnssTime::from_week_tow(2051, 45873.997);
  h.obs_end = GnssTime::from_week_tow(2051, 47633.001);
  EXPECT_EQ(format_pos_header(h, PosWriteOptions{}), kRnx2rtkpHeaderWeekTow);
}

TEST(PosFormat, OptionsBlockMatchesRnx2rtkp) {
  PosHeader h;
  h.options = PosProcessingInfo{};
  h.options->navi_sys = {Constellation::kBeidou, Constellation::kGps};  // printed G before C
  const std::string header = format_pos_header(h, PosWriteOptions{});
  EXPECT_NE(header.find(kRnx2rtkpOptionsBlock), std::string::npos) << header;
}

TEST(PosFormat, XyzCalendarLineMatchesRnx2rtkpExactly) {
  PosWriteOptions o;
  o.time_format = PosTimeFormat::kCalendar;
  o.coordinates = PosCoordinates::kXyz;
  EXPECT_EQ(format_pos_line(golden_solution(), PosQuality::kSingle, o), kRnx2rtkpXyzCalendar);
  PosHeader h;
  h.program = "x";
  const std::string header = format_pos_header(h, o);
  EXPECT_EQ(header.substr(header.size() - std::string(kRnx2rtkpXyzHeaderCalendar).size()),
            kRnx2rtkpXyzHeaderCalendar);
}

TEST(PosFormat, LlhWeekTowLineMatchesRnx2rtkp) {
  const std::string line = format_pos_line(golden_solution(), PosQuality::kSingle, {});
  const std::string golden = kRnx2rtkpLlhWeekTow;
  // Same layout (every column at the same place) ...
  ASSERT_EQ(line.size(), golden.size()) << line;
  // ... and the same numbers. Our input is the 0.1 mm / 4-decimal print of RTKLIB's state, so
  // the last digit may differ: 1e-9 deg is 0.1 mm.
  Result<std::vector<PosRecord>> ours = parse_pos(line);
  Result<std::vector<PosRecord>> theirs = parse_pos(golden);
  ASSERT_TRUE(ours.ok() && theirs.ok());
  const PosRecord& a = ours->front();
  const PosRecord& b = theirs->front();
  EXPECT_EQ(a.t, b.t);
  EXPECT_NEAR(a.lat_deg, b.lat_deg, 2e-9);
  EXPECT_NEAR(a.lon_deg, b.lon_deg, 2e-9);
  EXPECT_NEAR(a.h_m, b.h_m, 2e-4);
  EXPECT_EQ(a.q, 5);
  EXPECT_EQ(a.ns, 8);
  EXPECT_NEAR(a.sdn_m, 6.1942, 2e-4);
  EXPECT_NEAR(a.sde_m, 5.9971, 2e-4);
  EXPECT_NEAR(a.sdu_m, 31.6842, 2e-4);
  // The signed off-diagonal columns (sdne, sdeu, sdun), read straight from the text. The ECEF
  // sd's we start from carry 5e-5 m of print rounding, worth a few 1e-4 m after the rotation.
  const auto off_diagonals = [](const std::string& l) {
    std::vector<double> v(3);
    std::sscanf(l.c_str() + l.size() - 41, "%lf %lf %lf", &v[0], &v[1], &v[2]);
    return v;
  };
  const std::vector<double> ours_off = off_diagonals(line);
  const std::vector<double> golden_off = off_diagonals(golden);
  EXPECT_NEAR(golden_off[0], 2.4494, 1e-9);  // the scan itself reads the right columns
  EXPECT_NEAR(golden_off[1], -11.1722, 1e-9);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(ours_off[i], golden_off[i], 6e-4) << i;
}

TEST(PosFormat, NoLineForEpochsWithoutSolution) {
  PositionSolution s = golden_solution();
  s.status = SolutionStatus::kTooFewSignals;
  EXPECT_EQ(format_pos_line(s, PosQuality::kSingle, {}), "");
}

TEST(PosFormat, WeekRolloverOnRounding) {
  // 0.4 ms before the end of week 2051 prints, to 3 decimals, as the start of week 2052.
  PositionSolution s = golden_solution();
  s.t = GnssTime::from_ns(GnssTime::from_week_tow(2052, 0.0).ns - 400'000);
  const std::string line = format_pos_line(s, PosQuality::kSingle, {});
  EXPECT_EQ(line.substr(0, 15), "2052      0.000");
  PosWriteOptions cal;
  cal.time_format = PosTimeFormat::kCalendar;
  // Week 2052 starts on Sunday 2019-05-05 00:00:00 GPST.
  EXPECT_EQ(format_pos_line(s, PosQuality::kSingle, cal).substr(0, 23), "2019/05/05 00:00:00.000");
}

TEST(PosFormat, SignedSqrt) {
  EXPECT_DOUBLE_EQ(signed_sqrt(-4.0), -2.0);
  EXPECT_DOUBLE_EQ(signed_sqrt(9.0), 3.0);
  EXPECT_DOUBLE_EQ(signed_sqrt(0.0), 0.0);
}

TEST(PosFormat, ReaderBothTimeFormsAgree) {
  const std::string tow = kRnx2rtkpLlhWeekTow;
  const std::string cal =
      "%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)\n"
      "2019/04/28 12:44:34.000   22.301488584  114.190309377    22.2825   5   8   6.1942   5.9971"
      "  31.6842   2.4494 -11.1722   6.1897   0.00    0.0\n";
  Result<std::vector<PosRecord>> a = parse_pos(tow);
  Result<std::vector<PosRecord>> b = parse_pos(cal);
  ASSERT_TRUE(a.ok()) << a.error().message;
  ASSERT_TRUE(b.ok()) << b.error().message;
  ASSERT_EQ(a->size(), 1u);
  ASSERT_EQ(b->size(), 1u);
  EXPECT_EQ(a->front().t, b->front().t);
  EXPECT_EQ(a->front().t, GnssTime::from_week_tow(2051, 45874.0));
  EXPECT_DOUBLE_EQ(a->front().lat_deg, 22.301488584);
}

TEST(PosFormat, ReaderUtcAndDmsAndXyz) {
  // rnx2rtkp -u prints UTC: 12:44:16 UTC is 12:44:34 GPST (18 leap seconds in 2019).
  const std::string utc =
      "%  UTC                   latitude(deg) longitude(deg)  height(m)   Q  ns\n"
      "2019/04/28 12:44:16.000   22.301488584  114.190309377    22.2825   5   8\n";
  Result<std::vector<PosRecord>> u = parse_pos(utc);
  ASSERT_TRUE(u.ok()) << u.error().message;
  EXPECT_EQ(u->front().t, GnssTime::from_week_tow(2051, 45874.0));
  // rnx2rtkp -g: 22 deg 18 min 4.31949 s = 22.301199858 deg; a southern/western sign on degrees.
  const std::string dms =
      "%  GPST          latitude(d'\")  longitude(d'\")  height(m)   Q  ns\n"
      "2051  45874.000   22 18 04.31949  -114 10 44.60559     3.4720   5   8\n";
  Result<std::vector<PosRecord>> d = parse_pos(dms);
  ASSERT_TRUE(d.ok()) << d.error().message;
  EXPECT_NEAR(d->front().lat_deg, 22.0 + 18.0 / 60.0 + 4.31949 / 3600.0, 1e-12);
  EXPECT_NEAR(d->front().lon_deg, -(114.0 + 10.0 / 60.0 + 44.60559 / 3600.0), 1e-12);
  Result<std::vector<PosRecord>> x =
      parse_pos(std::string(kRnx2rtkpXyzHeaderCalendar) + kRnx2rtkpXyzCalendar);
  ASSERT_TRUE(x.ok()) << x.error().message;
  EXPECT_DOUBLE_EQ(x->front().ecef_m.x(), -2419241.3571);
  EXPECT_DOUBLE_EQ(x->front().sdu_m, 14.2937);  // sdz in the third slot
  // Geodetic latitude of that point printed by rnx2rtkp (llh run of the same epoch).
  EXPECT_NEAR(x->front().lat_deg, 22.301488584, 2e-9);
}

TEST(PosFormat, WriteReadRoundTrip) {
  PosWriteOptions o;
  o.rtklib_line_endings = false;
  std::string text = format_pos_header(PosHeader{}, o);
  PositionSolution s = golden_solution();
  for (int i = 0; i < 5; ++i) {
    s.t = GnssTime::from_week_tow(2051, 46700.997 + i);
    text += format_pos_line(s, PosQuality::kSingle, o);
  }
  Result<std::vector<PosRecord>> r = parse_pos(text);
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->size(), 5u);
  EXPECT_EQ(r->at(4).t, GnssTime::from_week_tow(2051, 46704.997));
  EXPECT_LT((r->at(0).ecef_m - s.ecef_m).norm(), 2e-4);  // 1e-9 deg and 0.1 mm of print
}

// canyon's integrity columns follow ratio; the reader takes them back, RTKLIB-style readers of the
// first 15 columns see the same values as without them.
TEST(PosFormat, IntegrityColumnsRoundTrip) {
  PosWriteOptions o;
  o.rtklib_line_endings = false;
  o.integrity_columns = true;
  std::string text = format_pos_header(PosHeader{}, o);
  EXPECT_NE(text.find("ratio   hpl(m)   vpl(m) integrity"), std::string::npos) << text;
  PositionSolution s = golden_solution();
  const IntegrityStatus statuses[] = {IntegrityStatus::kOk, IntegrityStatus::kAlert,
                                      IntegrityStatus::kAlert, IntegrityStatus::kUnavailable};
  for (int i = 0; i < 4; ++i) {
    s.t = GnssTime::from_week_tow(2051, 46700.997 + i);
    IntegrityInfo in;
    in.status = statuses[i];
    in.separation_fault = i == 2;
    in.hpl_m = 4.25 + i;
    in.vpl_m = 7.5 + i;
    text += format_pos_line(s, PosQuality::kSingle, o, PosRtkColumns{}, in);
  }
  PosWriteOptions plain = o;
  plain.integrity_columns = false;
  const std::string without = format_pos_line(s, PosQuality::kSingle, plain);
  const std::string with = format_pos_line(s, PosQuality::kSingle, o, PosRtkColumns{}, {});
  EXPECT_EQ(with.substr(0, without.size() - 1), without.substr(0, without.size() - 1));
  EXPECT_EQ(with.substr(without.size() - 1), "     0.00     0.00 unavail  \n");
  Result<std::vector<PosRecord>> r = parse_pos(text);
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_TRUE(r->at(i).has_integrity);
    EXPECT_EQ(r->at(i).integrity, statuses[i]) << i;
    EXPECT_EQ(r->at(i).separation_fault, i == 2) << i;
    if (statuses[i] != IntegrityStatus::kUnavailable) {
      EXPECT_DOUBLE_EQ(r->at(i).hpl_m, 4.25 + i);
      EXPECT_DOUBLE_EQ(r->at(i).vpl_m, 7.5 + i);
    }
  }
}

TEST(PosFormat, ReadsCommaSeparatedRtklib242File) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/rtklibResult_rtk_vs_hksc.pos");
  Result<std::vector<PosRecord>> r =
      read_pos_file(testing::shared_data("urbannav_hk_20190428_tst/rtklibResult_rtk_vs_hksc.pos"));
  ASSERT_TRUE(r.ok()) << r.error().message;
  // 894 data lines, the last cut after its time ("2051, 46896.000"): 893 records.
  ASSERT_EQ(r->size(), 893u);
  const PosRecord& f = r->front();
  EXPECT_EQ(f.t, GnssTime::from_week_tow(2051, 45874.0));
  EXPECT_DOUBLE_EQ(f.lat_deg, 22.301487388);
  EXPECT_DOUBLE_EQ(f.lon_deg, 114.190297421);
  EXPECT_DOUBLE_EQ(f.h_m, 11.2072);
  EXPECT_EQ(f.q, 2);
  EXPECT_EQ(f.ns, 5);
  EXPECT_DOUBLE_EQ(f.sdn_m, 0.8321);
  EXPECT_DOUBLE_EQ(f.age_s, 4.00);
}

TEST(PosFormat, ReadsRtklibExplorerFloatColumns) {
  CANYON_REQUIRE_SHARED("ubx_x20p_rtklibexplorer_walk/gnss_1730_sf.pos");
  Result<std::vector<PosRecord>> r =
      read_pos_file(testing::shared_data("ubx_x20p_rtklibexplorer_walk/gnss_1730_sf.pos"));
  ASSERT_TRUE(r.ok()) << r.error().message;
  // 536 lines; the last is cut inside the covariance columns but still has time..ns, so it counts.
  ASSERT_EQ(r->size(), 536u);
  EXPECT_EQ(r->front().q, 1);
  EXPECT_EQ(r->front().ns, 25);
  // 2025/08/28 17:30:39.749 GPST: Thursday of week 2381 -> 4 * 86400 + 63039.749.
  EXPECT_EQ(r->front().t, GnssTime::from_week_tow(2381, 4 * 86400 + 17 * 3600 + 30 * 60 + 39.749));
}

TEST(PosFormat, EmptyPosGivesNoRecords) {
  CANYON_REQUIRE_SHARED("hk_20200603_tst_static_f9p/rtklibResult.pos");
  Result<std::vector<PosRecord>> r =
      read_pos_file(testing::shared_data("hk_20200603_tst_static_f9p/rtklibResult.pos"));
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(r->empty());
}

TEST(PosFormat, RejectsMalformedLineBeforeTheEnd) {
  const std::string text =
      "2051 1.000 22.3 114.1 10.0 5 8\ngarbage here\n2051 2.000 22.3 114.1 10.0 5 8\n";
  EXPECT_FALSE(parse_pos(text).ok());
}

}  // namespace
}  // namespace canyon
