// Tests for GNSS time scales: week/TOW, calendar, leap seconds, BDT/GST/GLONASST, rollover.
#include <gtest/gtest.h>

#include "core/time/gnss_time.h"

namespace canyon {
namespace {

constexpr std::int64_t kSec = kNsPerSecond;

// Hand derivation of 2019-04-28 (used below): 1980-01-06 -> 2019-01-06 is 39 * 365 days plus the
// 10 leap days 1980 (Feb 29 1980 follows Jan 6), 1984, ..., 2016 = 14245 days; 2019-01-06 ->
// 2019-04-28 is 25 (Jan) + 28 + 31 + 28 = 112 days. 14357 days = 2051 * 7 exactly, so the date
// is the Sunday starting GPS week 2051, and 12:44:34 is TOW 12*3600 + 44*60 + 34 = 45874 s.
TEST(GnssTime, KnownDateWeekTow) {
  const GnssTime t = from_calendar({2019, 4, 28, 12, 44, 34.0}, TimeSystem::kGpst);
  EXPECT_EQ(t.week(), 2051);
  EXPECT_DOUBLE_EQ(t.tow_s(), 45874.0);
  EXPECT_EQ(t, GnssTime::from_week_tow(2051, 45874.0));
  EXPECT_EQ(t.ns, (2051LL * 604800 + 45874) * kSec);
}

TEST(GnssTime, EpochAndRolloverDates) {
  // GPS epoch: week 0, TOW 0.
  EXPECT_EQ(from_calendar({1980, 1, 6, 0, 0, 0.0}, TimeSystem::kGpst).ns, 0);
  // First rollover 1999-08-22 (week 1024): 1980-01-06 -> 1999-01-06 = 19*365 + 5 leap days
  // (1980..1996) = 6940 days; + 25 + 28 + 31 + 30 + 31 + 30 + 31 + 22 = 228 -> 7168 = 1024 * 7.
  EXPECT_EQ(from_calendar({1999, 8, 22, 0, 0, 0.0}, TimeSystem::kGpst),
            GnssTime::from_week_tow(1024, 0.0));
  // Second rollover 2019-04-07 (week 2048) is three weeks before 2019-04-28 (week 2051).
  EXPECT_EQ(from_calendar({2019, 4, 7, 0, 0, 0.0}, TimeSystem::kGpst),
            GnssTime::from_week_tow(2048, 0.0));
}

TEST(GnssTime, BeforeEpochHasNegativeWeek) {
  const GnssTime t = GnssTime::from_ns(-1 * kSec);
  EXPECT_EQ(t.week(), -1);
  EXPECT_DOUBLE_EQ(t.tow_s(), 604799.0);
  const CalendarTime c = to_calendar(t, TimeSystem::kGpst);
  EXPECT_EQ(c.year, 1980);
  EXPECT_EQ(c.month, 1);
  EXPECT_EQ(c.day, 5);
  EXPECT_EQ(c.hour, 23);
  EXPECT_EQ(c.minute, 59);
  EXPECT_DOUBLE_EQ(c.second, 59.0);
}

TEST(GnssTime, FractionalSecondsAreExactNanoseconds) {
  // A RINEX epoch 3 ms before the whole second.
  const GnssTime t = from_calendar({2019, 4, 28, 12, 44, 33.997}, TimeSystem::kGpst);
  EXPECT_EQ(t.ns, (2051LL * 604800 + 45873) * kSec + 997'000'000);
  const CalendarTime c = to_calendar(t, TimeSystem::kGpst);
  EXPECT_EQ(c.minute, 44);
  EXPECT_DOUBLE_EQ(c.second, 33.997);
  EXPECT_EQ(from_calendar(c, TimeSystem::kGpst), t);

  // Late in the week, where sec * 1e9 in one product would lose the last nanosecond.
  const GnssTime late = GnssTime::from_week_tow(2300, 604799.999999999);
  EXPECT_EQ(late.ns, 2300LL * kNsPerWeek + 604799LL * kSec + 999'999'999);
  EXPECT_EQ(GnssTime::from_week_tow(late.week(), late.tow_s()), late);

  // Every ns offset within a second survives calendar round trips on every scale.
  for (std::int64_t frac : {0LL, 1LL, 999'999'999LL, 123'456'789LL, 500'000'000LL}) {
    const GnssTime u{(2051LL * 604800 + 45874) * kSec + frac};
    for (TimeSystem sys : {TimeSystem::kGpst, TimeSystem::kUtc, TimeSystem::kGlonasst,
                           TimeSystem::kGst, TimeSystem::kBdt, TimeSystem::kQzsst}) {
      EXPECT_EQ(from_calendar(to_calendar(u, sys), sys), u) << static_cast<int>(sys) << " " << frac;
    }
  }
}

TEST(GnssTime, PlusAndDifference) {
  const GnssTime t = GnssTime::from_week_tow(2051, 45874.0);
  EXPECT_EQ(t.plus_s(0.001).ns - t.ns, 1'000'000);
  EXPECT_EQ(t.plus_s(-0.001).ns - t.ns, -1'000'000);
  EXPECT_DOUBLE_EQ(t.plus_s(86400.5) - t, 86400.5);
}

TEST(LeapSeconds, TableValues) {
  EXPECT_EQ(gpst_minus_utc_s(GnssTime{0}), 0);
  // 2006-01-01 and 2009-01-01 leap seconds (IERS Bulletin C 30 and 36): 14 then 15 s.
  EXPECT_EQ(gpst_minus_utc_s(from_calendar({2007, 6, 1, 0, 0, 0.0}, TimeSystem::kGpst)), 14);
  EXPECT_EQ(gpst_minus_utc_s(from_calendar({2010, 6, 1, 0, 0, 0.0}, TimeSystem::kGpst)), 15);
  EXPECT_EQ(gpst_minus_utc_s(from_calendar({2016, 6, 1, 0, 0, 0.0}, TimeSystem::kGpst)), 17);
  EXPECT_EQ(gpst_minus_utc_s(from_calendar({2024, 6, 1, 0, 0, 0.0}, TimeSystem::kGpst)), 18);
}

// The 2016-12-31 leap second: UTC 23:59:59 -> 23:59:60 -> 2017-01-01 00:00:00. GPST - UTC is 17 s
// before and 18 s after, so UTC 23:59:59 = GPST 00:00:16, 23:59:60 = 00:00:17 and 00:00:00 =
// 00:00:18 (all 2017-01-01 GPST).
TEST(LeapSeconds, Boundary2017) {
  const GnssTime gpst_midnight = from_calendar({2017, 1, 1, 0, 0, 0.0}, TimeSystem::kGpst);
  const GnssTime utc_59 = from_calendar({2016, 12, 31, 23, 59, 59.0}, TimeSystem::kUtc);
  const GnssTime utc_60 = from_calendar({2016, 12, 31, 23, 59, 60.0}, TimeSystem::kUtc);
  const GnssTime utc_00 = from_calendar({2017, 1, 1, 0, 0, 0.0}, TimeSystem::kUtc);
  EXPECT_EQ(utc_59.ns - gpst_midnight.ns, 16 * kSec);
  EXPECT_EQ(utc_60.ns - gpst_midnight.ns, 17 * kSec);
  EXPECT_EQ(utc_00.ns - gpst_midnight.ns, 18 * kSec);

  EXPECT_EQ(gpst_minus_utc_s(utc_59), 17);
  EXPECT_EQ(gpst_minus_utc_s(GnssTime{utc_00.ns - 1}), 17);
  EXPECT_EQ(gpst_minus_utc_s(utc_00), 18);
  const std::int64_t utc_midnight_ns = gpst_to_utc_ns(utc_00);
  EXPECT_EQ(gpst_minus_utc_s_at_utc(utc_midnight_ns), 18);
  EXPECT_EQ(gpst_minus_utc_s_at_utc(utc_midnight_ns - 1), 17);
  EXPECT_EQ(utc_ns_to_gpst(utc_midnight_ns), utc_00);

  // Inside the leap second the UTC calendar shows second 60.
  const CalendarTime in_leap = to_calendar(utc_60.plus_s(0.25), TimeSystem::kUtc);
  EXPECT_EQ(in_leap.year, 2016);
  EXPECT_EQ(in_leap.day, 31);
  EXPECT_EQ(in_leap.hour, 23);
  EXPECT_EQ(in_leap.minute, 59);
  EXPECT_DOUBLE_EQ(in_leap.second, 60.25);
  EXPECT_EQ(to_iso_string(utc_60.plus_s(0.25), TimeSystem::kUtc), "2016-12-31T23:59:60.250");
  // Moscow time saw the same leap second at 02:59:60.
  EXPECT_EQ(to_iso_string(utc_60, TimeSystem::kGlonasst, 0), "2017-01-01T02:59:60");
  EXPECT_EQ(to_iso_string(utc_00, TimeSystem::kUtc, 0), "2017-01-01T00:00:00");
}

TEST(TimeScales, Glonasst) {
  // GLONASST = UTC + 3 h. 2017-01-01 00:00:00 GPST is still before the leap second ends (at
  // 00:00:18 GPST), so GPST - UTC = 17 s there and UTC = 2016-12-31 23:59:43.
  const GnssTime t = from_calendar({2017, 1, 1, 0, 0, 0.0}, TimeSystem::kGpst);
  EXPECT_EQ(to_iso_string(t, TimeSystem::kUtc, 0), "2016-12-31T23:59:43");
  EXPECT_EQ(to_iso_string(t, TimeSystem::kGlonasst, 0), "2017-01-01T02:59:43");
  EXPECT_EQ(from_calendar({2017, 1, 1, 2, 59, 43.0}, TimeSystem::kGlonasst), t);
  // Away from leap seconds: 2019-04-28 12:44:34 GPST = 12:44:16 UTC = 15:44:16 GLONASST.
  EXPECT_EQ(from_calendar({2019, 4, 28, 15, 44, 16.0}, TimeSystem::kGlonasst),
            GnssTime::from_week_tow(2051, 45874.0));
}

// BDT week 0 begins 2006-01-01 00:00:00 BDT. 1980-01-06 -> 2006-01-06 = 26 * 365 + 7 leap days
// (1980..2004) = 9497 days, minus 5 = 9492 days = 1356 weeks; BDT = GPST - 14 s, so that instant
// is GPS week 1356, TOW 14.
TEST(TimeScales, Bdt) {
  EXPECT_EQ(from_bdt_week_sow(0, 0.0), GnssTime::from_week_tow(1356, 14.0));
  EXPECT_EQ(from_calendar({2006, 1, 1, 0, 0, 0.0}, TimeSystem::kBdt),
            GnssTime::from_week_tow(1356, 14.0));
  int week = 0;
  double sow = 0.0;
  // GPST week 2051 TOW 45874 -> BDT week 695, SOW 45860.
  to_bdt_week_sow(GnssTime::from_week_tow(2051, 45874.0), &week, &sow);
  EXPECT_EQ(week, 695);
  EXPECT_DOUBLE_EQ(sow, 45860.0);
  // 10 s into a GPS week is still the previous BDT week (SOW 604796).
  to_bdt_week_sow(GnssTime::from_week_tow(2051, 10.0), &week, &sow);
  EXPECT_EQ(week, 694);
  EXPECT_DOUBLE_EQ(sow, 604796.0);
  EXPECT_EQ(from_bdt_week_sow(694, 604796.0), GnssTime::from_week_tow(2051, 10.0));
  EXPECT_EQ(to_iso_string(GnssTime::from_week_tow(2051, 45874.0), TimeSystem::kBdt, 0),
            "2019-04-28T12:44:20");
}

TEST(TimeScales, Gst) {
  // GST week 0 = GPS week 1024 (1999-08-22); GST runs with GPST.
  EXPECT_EQ(from_gst_week_tow(0, 0.0), from_calendar({1999, 8, 22, 0, 0, 0.0}, TimeSystem::kGpst));
  int week = 0;
  double tow = 0.0;
  to_gst_week_tow(GnssTime::from_week_tow(2051, 45874.5), &week, &tow);
  EXPECT_EQ(week, 1027);
  EXPECT_DOUBLE_EQ(tow, 45874.5);
  EXPECT_EQ(from_gst_week_tow(1027, 45874.5), GnssTime::from_week_tow(2051, 45874.5));
}

TEST(Calendar, DayOfYear) {
  EXPECT_EQ(day_of_year(2019, 1, 1), 1);
  EXPECT_EQ(day_of_year(2019, 3, 1), 60);  // 31 + 28 + 1
  EXPECT_EQ(day_of_year(2020, 3, 1), 61);  // leap year
  EXPECT_EQ(day_of_year(2016, 12, 31), 366);
  EXPECT_EQ(day_of_year(2100, 12, 31), 365);  // century, not a leap year
  EXPECT_EQ(day_of_year(2000, 12, 31), 366);  // divisible by 400
}

TEST(Calendar, IsoString) {
  const GnssTime t = from_calendar({2019, 4, 28, 12, 44, 33.997}, TimeSystem::kGpst);
  EXPECT_EQ(to_iso_string(t, TimeSystem::kGpst), "2019-04-28T12:44:33.997");
  EXPECT_EQ(to_iso_string(t, TimeSystem::kGpst, 0), "2019-04-28T12:44:33");  // truncated
  EXPECT_EQ(to_iso_string(t, TimeSystem::kGpst, 9), "2019-04-28T12:44:33.997000000");
  EXPECT_EQ(to_iso_string(t, TimeSystem::kUtc, 1), "2019-04-28T12:44:15.9");
}

TEST(WeekRollover, NearestWeek) {
  // A receiver in 2019 after the April rollover sends week 3 (mod 1024) -> 2051.
  EXPECT_EQ(resolve_week_rollover(3, 2048), 2051);
  EXPECT_EQ(resolve_week_rollover(1023, 2048), 2047);
  EXPECT_EQ(resolve_week_rollover(2051 % 1024, 2100), 2051);
  EXPECT_EQ(resolve_week_rollover(0, 1500), 1024);  // 476 weeks back vs 548 forward
  EXPECT_EQ(resolve_week_rollover(100, 0), 100);
  // Exactly half a period away: the later week.
  EXPECT_EQ(resolve_week_rollover(512, 1024), 1536);
  // BDS / CNAV 13-bit weeks.
  EXPECT_EQ(resolve_week_modulo(2051 % 8192, 8192, 2000), 2051);
  EXPECT_EQ(resolve_week_modulo(5, 8192, 8190), 8197);
}

}  // namespace
}  // namespace canyon
