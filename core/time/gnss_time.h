// GNSS time as int64 nanoseconds since the GPS epoch, with conversions between time scales.
#pragma once

#include <compare>
#include <cstdint>
#include <string>

namespace canyon {

// The time scales canyon deals in. GPST is the internal scale: every GnssTime is GPST.
enum class TimeSystem : std::uint8_t { kGpst, kUtc, kGlonasst, kGst, kBdt, kQzsst };

// Calendar date and time of day in some time scale (seconds may carry a fraction).
struct CalendarTime {
  int year = 1980;
  int month = 1;
  int day = 6;
  int hour = 0;
  int minute = 0;
  double second = 0.0;
};

inline constexpr std::int64_t kNsPerSecond = 1'000'000'000;
inline constexpr std::int64_t kSecondsPerWeek = 604'800;
inline constexpr std::int64_t kNsPerWeek = kSecondsPerWeek * kNsPerSecond;

// A GPST instant: nanoseconds since 1980-01-06 00:00:00 GPST. Ordering and differences are exact.
struct GnssTime {
  std::int64_t ns = 0;

  static constexpr GnssTime from_ns(std::int64_t t_ns) { return GnssTime{t_ns}; }
  static GnssTime from_week_tow(int week, double tow_s);
  // Seconds from `this` to `other` is (other - *this).
  friend constexpr double operator-(GnssTime a, GnssTime b) {
    return static_cast<double>(a.ns - b.ns) * 1e-9;
  }
  constexpr GnssTime plus_s(double dt_s) const {
    return GnssTime{ns + static_cast<std::int64_t>(dt_s * 1e9 + (dt_s >= 0 ? 0.5 : -0.5))};
  }
  int week() const;
  double tow_s() const;
  // NOLINTNEXTLINE(modernize-use-nullptr): clang-tidy 14 misreads the defaulted <=>
  friend constexpr auto operator<=>(GnssTime, GnssTime) = default;
};

// Leap seconds (TAI - UTC - 19 s = GPST - UTC) in force at a GPST instant, from the IERS table
// compiled into the binary (last entry: 2017-01-01, 18 s).
int gpst_minus_utc_s(GnssTime t_gpst);
// Same, for a UTC instant given as nanoseconds since the GPS epoch on the UTC scale.
int gpst_minus_utc_s_at_utc(std::int64_t utc_ns_since_gps_epoch);

// Calendar <-> GnssTime. The calendar is read on `system`'s scale and converted to GPST.
// GLONASST = UTC + 3 h; BDT = GPST - 14 s; GST and QZSST = GPST.
GnssTime from_calendar(const CalendarTime& cal, TimeSystem system);
CalendarTime to_calendar(GnssTime t_gpst, TimeSystem system);

// BeiDou week/SOW (BDT, epoch 2006-01-01) <-> GPST.
GnssTime from_bdt_week_sow(int bdt_week, double sow_s);
void to_bdt_week_sow(GnssTime t_gpst, int* bdt_week, double* sow_s);

// Galileo week (GST, same epoch offset as GPS week 1024 roll-free numbering) <-> GPST.
// GST week = GPS week - 1024 in the ICD numbering; RINEX carries GAL weeks aligned with GPS weeks.
// GST week 0 starts 1999-08-22 00:00:00 GPST; GST is steered to GPST (offset broadcast, ~ns).
GnssTime from_gst_week_tow(int gst_week, double tow_s);
void to_gst_week_tow(GnssTime t_gpst, int* gst_week, double* tow_s);

// UTC as nanoseconds since 1980-01-06 00:00:00 on the UTC scale (no leap seconds counted).
// During an inserted leap second (23:59:60) the UTC count repeats the next second's first
// instants; to_calendar(..., kUtc) shows such instants as second 60 instead.
std::int64_t gpst_to_utc_ns(GnssTime t_gpst);
GnssTime utc_ns_to_gpst(std::int64_t utc_ns_since_gps_epoch);

// ISO 8601 "YYYY-MM-DDThh:mm:ss.fff" on `system`'s scale, `decimals` (0..9) digits of second
// (truncated, so a printed time never lies in the future of the instant).
std::string to_iso_string(GnssTime t_gpst, TimeSystem system, int decimals = 3);

// Day of year (1-based) of the calendar date.
int day_of_year(int year, int month, int day);

// Resolves a GPS week that was transmitted modulo 1024 against a reference week (nearest).
int resolve_week_rollover(int week_mod_1024, int reference_week);
// Same for any modulus (8192 for 13-bit GPS CNAV / BDS weeks); ties resolve to the later week.
int resolve_week_modulo(int week_mod, int modulus, int reference_week);

}  // namespace canyon
