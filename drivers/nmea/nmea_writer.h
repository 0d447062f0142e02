// NMEA-0183 GGA, RMC, GSA and GST sentences from a position solution.
#pragma once

#include <string>
#include <string_view>

#include "core/geo/geoid.h"
#include "core/gnss/solution.h"

namespace canyon {

// The NMEA 0183 limit: at most 82 characters from '$' to the CRLF, both included. Every
// sentence written here stays within it (fields are clamped, altitude decimals shortened).
inline constexpr std::size_t kNmeaMaxSentenceChars = 82;

struct NmeaOptions {
  // GGA quality: 0 invalid, 1 autonomous (SPP), 2 differential, 4 RTK fixed, 5 RTK float.
  int fix_quality = 1;
  // The geoid model (GGA field 11 = its undulation N at the fix, altitude = ellipsoidal height -
  // N). Not owned; nullptr = no model: geoid_separation_m is used instead (0 by default: the
  // ellipsoidal height goes out as the altitude with a separation of 0, as receivers without a
  // geoid table do).
  const geo::GeoidGrid* geoid = nullptr;
  double geoid_separation_m = 0.0;
};

// "hh": XOR of every character of the body (between '$' and '*'), upper-case hex.
std::string nmea_checksum(std::string_view body);
// "$" + body + "*hh\r\n".
std::string nmea_sentence(std::string_view body);

// Talker of a solution: "GP", "GL", "GA", "GB", "GQ" when one constellation was used, else "GN".
std::string nmea_talker(const PositionSolution& sol);

// Each returns complete sentence(s) with CRLF. Time is UTC (GPST - leap seconds), rounded to
// 10 ms. A solution that is not kOk (or whose position is not finite) gives GGA quality 0 / RMC
// status V with empty position.
// Field ranges (NMEA has no "overflow" value; these keep every sentence within 82 characters):
// DOPs 99.9 at most (the conventional "huge / unknown"), empty when not positive or not finite;
// satellites used 0..99; GGA altitude and separation in [-99999, 999999] m and [-999, 999] m,
// with 3 decimals, fewer when the sentence would exceed 82 characters (the two always with the
// same decimals, so altitude + separation is the ellipsoidal height at that resolution); RMC
// speed at most 9999.999 kn; GST sigmas and RMS at most 9999.999 m; GSA satellite numbers
// outside 1..999 are left out.
std::string format_gga(const PositionSolution& sol, const NmeaOptions& options);
std::string format_rmc(const PositionSolution& sol, const NmeaOptions& options);
// One GSA per constellation used (NMEA 4.10 system id field when several), 12 PRNs per sentence.
std::string format_gsa(const PositionSolution& sol);
// Pseudorange residual RMS, error ellipse (semi-major, semi-minor, orientation from true north)
// and lat/lon/alt standard deviations from the ENU covariance.
std::string format_gst(const PositionSolution& sol);

// The sentences of one epoch in the order a receiver sends them: GGA, RMC, GSA..., GST.
std::string format_nmea_epoch(const PositionSolution& sol, const NmeaOptions& options = {});

}  // namespace canyon
