// GNSS time scales: week/TOW, calendar, leap seconds, BDT/GST/GLONASST offsets, week rollover.
#include "core/time/gnss_time.h"

#include <array>
#include <cassert>
#include <cmath>
#include <cstdio>

namespace canyon {
namespace {

constexpr std::int64_t kSecondsPerDay = 86'400;
constexpr std::int64_t kNsPerDay = kSecondsPerDay * kNsPerSecond;
constexpr std::int64_t kBdtMinusGpst_ns = -14 * kNsPerSecond;
constexpr int kBdtWeek0InGpsWeeks = 1356;  // BDT epoch 2006-01-01 00:00:00 BDT
constexpr int kGstWeek0InGpsWeeks = 1024;  // GST epoch 1999-08-22 00:00:00 GPST
constexpr std::int64_t kGlonasstMinusUtc_ns = std::int64_t{3 * 3600} * kNsPerSecond;

constexpr std::int64_t floor_div(std::int64_t a, std::int64_t b) {
  const std::int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's days_from_civil); integer
// arithmetic only, so calendar conversions are exact for any year we will ever see.
constexpr std::int64_t days_from_civil(std::int64_t y, int m, int d) {
  y -= m <= 2 ? 1 : 0;
  const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
  const std::int64_t yoe = y - era * 400;
  const std::int64_t doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const std::int64_t doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + doe - 719468;
}

struct CivilDate {
  std::int64_t year;
  int month;
  int day;
};

constexpr CivilDate civil_from_days(std::int64_t z) {
  z += 719468;
  const std::int64_t era = (z >= 0 ? z : z - 146096) / 146097;
  const std::int64_t doe = z - era * 146097;
  const std::int64_t yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const std::int64_t doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const std::int64_t mp = (5 * doy + 2) / 153;
  const int d = static_cast<int>(doy - (153 * mp + 2) / 5 + 1);
  const int m = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  return {yoe + era * 400 + (m <= 2 ? 1 : 0), m, d};
}

constexpr std::int64_t kGpsEpochDays = days_from_civil(1980, 1, 6);

// Nanoseconds since 1980-01-06 00:00:00 of a calendar date-time on the same (unnamed) scale.
constexpr std::int64_t day_start_ns(int year, int month, int day) {
  return (days_from_civil(year, month, day) - kGpsEpochDays) * kNsPerDay;
}

// Seconds -> ns, rounding the fractional part on its own so that 33.997 s gives exactly
// 33'997'000'000 ns (the whole product 33.997 * 1e9 would carry the double's 7e-15 s error into
// the rounding of large values such as TOW 604799.997).
std::int64_t seconds_to_ns(double s) {
  const double whole = std::floor(s);
  return static_cast<std::int64_t>(whole) * kNsPerSecond + std::llround((s - whole) * 1e9);
}

struct LeapEntry {
  std::int64_t utc_ns;  // UTC instant (since the GPS epoch, UTC scale) the new offset starts
  int gpst_minus_utc_s;
};

// IERS Bulletin C: every positive leap second since the GPS epoch (none announced after 2017).
constexpr std::array<LeapEntry, 18> kLeapTable{{
    {day_start_ns(1981, 7, 1), 1},
    {day_start_ns(1982, 7, 1), 2},
    {day_start_ns(1983, 7, 1), 3},
    {day_start_ns(1985, 7, 1), 4},
    {day_start_ns(1988, 1, 1), 5},
    {day_start_ns(1990, 1, 1), 6},
    {day_start_ns(1991, 1, 1), 7},
    {day_start_ns(1992, 7, 1), 8},
    {day_start_ns(1993, 7, 1), 9},
    {day_start_ns(1994, 7, 1), 10},
    {day_start_ns(1996, 1, 1), 11},
    {day_start_ns(1997, 7, 1), 12},
    {day_start_ns(1999, 1, 1), 13},
    {day_start_ns(2006, 1, 1), 14},
    {day_start_ns(2009, 1, 1), 15},
    {day_start_ns(2012, 7, 1), 16},
    {day_start_ns(2015, 7, 1), 17},
    {day_start_ns(2017, 1, 1), 18},
}};

// GPST instant at which an entry's offset is first in force.
constexpr std::int64_t entry_gpst_ns(const LeapEntry& e) {
  return e.utc_ns + e.gpst_minus_utc_s * kNsPerSecond;
}

// True when t_gpst lies inside an inserted leap second (UTC 23:59:60.x).
bool in_leap_second(GnssTime t_gpst) {
  for (const LeapEntry& e : kLeapTable) {
    const std::int64_t start = entry_gpst_ns(e);
    if (t_gpst.ns >= start - kNsPerSecond && t_gpst.ns < start) return true;
  }
  return false;
}

// A calendar split into integers so that printing and round trips never go through a double.
struct CalendarNs {
  std::int64_t year;
  int month, day, hour, minute, second;
  std::int64_t frac_ns;  // [0, 1e9)
};

CalendarNs calendar_ns_from(std::int64_t ns_since_epoch) {
  const std::int64_t days = floor_div(ns_since_epoch, kNsPerDay);
  std::int64_t rem = ns_since_epoch - days * kNsPerDay;
  const CivilDate date = civil_from_days(days + kGpsEpochDays);
  CalendarNs c{date.year, date.month, date.day, 0, 0, 0, 0};
  c.frac_ns = rem % kNsPerSecond;
  rem /= kNsPerSecond;
  c.second = static_cast<int>(rem % 60);
  rem /= 60;
  c.minute = static_cast<int>(rem % 60);
  c.hour = static_cast<int>(rem / 60);
  return c;
}

// Calendar of an instant on `system`'s scale; UTC-based scales show a leap second as second 60.
CalendarNs calendar_ns_on_scale(GnssTime t_gpst, TimeSystem system) {
  switch (system) {
    case TimeSystem::kGpst:
    case TimeSystem::kGst:
    case TimeSystem::kQzsst:
      return calendar_ns_from(t_gpst.ns);
    case TimeSystem::kBdt:
      return calendar_ns_from(t_gpst.ns + kBdtMinusGpst_ns);
    case TimeSystem::kUtc:
    case TimeSystem::kGlonasst: {
      const std::int64_t offset_ns = system == TimeSystem::kGlonasst ? kGlonasstMinusUtc_ns : 0;
      const std::int64_t scale_ns = gpst_to_utc_ns(t_gpst) + offset_ns;
      if (!in_leap_second(t_gpst)) return calendar_ns_from(scale_ns);
      // The UTC count inside the leap second equals the following second's; show 59 + 1 instead.
      CalendarNs c = calendar_ns_from(scale_ns - kNsPerSecond);
      c.second += 1;
      return c;
    }
  }
  return calendar_ns_from(t_gpst.ns);
}

}  // namespace

GnssTime GnssTime::from_week_tow(int week, double tow_s) {
  return GnssTime{static_cast<std::int64_t>(week) * kNsPerWeek + seconds_to_ns(tow_s)};
}

int GnssTime::week() const { return static_cast<int>(floor_div(ns, kNsPerWeek)); }

double GnssTime::tow_s() const {
  const std::int64_t rem = ns - floor_div(ns, kNsPerWeek) * kNsPerWeek;
  // Whole and fractional seconds separately: the nearest double to the exact TOW.
  const std::int64_t whole_s = rem / kNsPerSecond;
  return static_cast<double>(whole_s) + static_cast<double>(rem % kNsPerSecond) * 1e-9;
}

int gpst_minus_utc_s(GnssTime t_gpst) {
  for (auto it = kLeapTable.rbegin(); it != kLeapTable.rend(); ++it) {
    if (t_gpst.ns >= entry_gpst_ns(*it)) return it->gpst_minus_utc_s;
  }
  return 0;
}

int gpst_minus_utc_s_at_utc(std::int64_t utc_ns_since_gps_epoch) {
  for (auto it = kLeapTable.rbegin(); it != kLeapTable.rend(); ++it) {
    if (utc_ns_since_gps_epoch >= it->utc_ns) return it->gpst_minus_utc_s;
  }
  return 0;
}

std::int64_t gpst_to_utc_ns(GnssTime t_gpst) {
  return t_gpst.ns - gpst_minus_utc_s(t_gpst) * kNsPerSecond;
}

GnssTime utc_ns_to_gpst(std::int64_t utc_ns_since_gps_epoch) {
  return GnssTime{utc_ns_since_gps_epoch +
                  gpst_minus_utc_s_at_utc(utc_ns_since_gps_epoch) * kNsPerSecond};
}

GnssTime from_calendar(const CalendarTime& cal, TimeSystem system) {
  // A leap second (second >= 60) is read as one second after 23:59:59, with 23:59:59's offset;
  // reading it directly would land on 00:00:00 of the next day with the new offset.
  const bool leap_field = cal.second >= 60.0;
  const double second = leap_field ? cal.second - 1.0 : cal.second;
  const std::int64_t scale_ns = day_start_ns(cal.year, cal.month, cal.day) +
                                (cal.hour * 3600LL + cal.minute * 60LL) * kNsPerSecond +
                                seconds_to_ns(second);
  const std::int64_t extra_ns = leap_field ? kNsPerSecond : 0;
  switch (system) {
    case TimeSystem::kGpst:
    case TimeSystem::kGst:
    case TimeSystem::kQzsst:
      return GnssTime{scale_ns + extra_ns};
    case TimeSystem::kBdt:
      return GnssTime{scale_ns - kBdtMinusGpst_ns + extra_ns};
    case TimeSystem::kUtc:
      return GnssTime{utc_ns_to_gpst(scale_ns).ns + extra_ns};
    case TimeSystem::kGlonasst:
      return GnssTime{utc_ns_to_gpst(scale_ns - kGlonasstMinusUtc_ns).ns + extra_ns};
  }
  return GnssTime{scale_ns + extra_ns};
}

CalendarTime to_calendar(GnssTime t_gpst, TimeSystem system) {
  const CalendarNs c = calendar_ns_on_scale(t_gpst, system);
  CalendarTime cal;
  cal.year = static_cast<int>(c.year);
  cal.month = c.month;
  cal.day = c.day;
  cal.hour = c.hour;
  cal.minute = c.minute;
  cal.second = static_cast<double>(c.second) + static_cast<double>(c.frac_ns) * 1e-9;
  return cal;
}

std::string to_iso_string(GnssTime t_gpst, TimeSystem system, int decimals) {
  const CalendarNs c = calendar_ns_on_scale(t_gpst, system);
  char buf[48];
  int n = std::snprintf(buf, sizeof(buf), "%04lld-%02d-%02dT%02d:%02d:%02d",
                        static_cast<long long>(c.year), c.month, c.day, c.hour, c.minute, c.second);
  if (decimals > 0) {
    if (decimals > 9) decimals = 9;
    std::int64_t frac = c.frac_ns;
    for (int i = decimals; i < 9; ++i) frac /= 10;
    std::snprintf(buf + n, sizeof(buf) - static_cast<std::size_t>(n), ".%0*lld", decimals,
                  static_cast<long long>(frac));
  }
  return std::string(buf);
}

GnssTime from_bdt_week_sow(int bdt_week, double sow_s) {
  const GnssTime bdt_as_gps = GnssTime::from_week_tow(bdt_week + kBdtWeek0InGpsWeeks, sow_s);
  return GnssTime{bdt_as_gps.ns - kBdtMinusGpst_ns};
}

void to_bdt_week_sow(GnssTime t_gpst, int* bdt_week, double* sow_s) {
  const GnssTime bdt_as_gps{t_gpst.ns + kBdtMinusGpst_ns};
  *bdt_week = bdt_as_gps.week() - kBdtWeek0InGpsWeeks;
  *sow_s = bdt_as_gps.tow_s();
}

GnssTime from_gst_week_tow(int gst_week, double tow_s) {
  return GnssTime::from_week_tow(gst_week + kGstWeek0InGpsWeeks, tow_s);
}

void to_gst_week_tow(GnssTime t_gpst, int* gst_week, double* tow_s) {
  *gst_week = t_gpst.week() - kGstWeek0InGpsWeeks;
  *tow_s = t_gpst.tow_s();
}

int day_of_year(int year, int month, int day) {
  return static_cast<int>(days_from_civil(year, month, day) - days_from_civil(year, 1, 1)) + 1;
}

int resolve_week_modulo(int week_mod, int modulus, int reference_week) {
  assert(modulus > 0);
  const std::int64_t w = ((week_mod % modulus) + modulus) % modulus;
  const std::int64_t below = w + modulus * floor_div(reference_week - w, modulus);
  const std::int64_t above = below + modulus;
  return static_cast<int>((above - reference_week) <= (reference_week - below) ? above : below);
}

int resolve_week_rollover(int week_mod_1024, int reference_week) {
  return resolve_week_modulo(week_mod_1024, 1024, reference_week);
}

}  // namespace canyon
