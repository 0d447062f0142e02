// NMEA-0183 GGA, RMC, GSA and GST sentences from a position solution.
#pragma once

#include <string>
#include <string_view>

#include "core/gnss/solution.h"

namespace canyon {

struct NmeaOptions {
  // GGA quality: 0 invalid, 1 autonomous (SPP), 2 differential, 4 RTK fixed, 5 RTK float.
  int fix_quality = 1;
  // Geoid height above the ellipsoid (GGA field 11). canyon carries no geoid model, so by default
  // the ellipsoidal height is reported as the altitude with a separation of 0, as receivers
  // without a geoid table do; a caller with a model passes N here and gets MSL altitude.
  double geoid_separation_m = 0.0;
};

// "hh": XOR of every character of the body (between '$' and '*'), upper-case hex.
std::string nmea_checksum(std::string_view body);
// "$" + body + "*hh\r\n".
std::string nmea_sentence(std::string_view body);

// Talker of a solution: "GP", "GL", "GA", "GB", "GQ" when one constellation was used, else "GN".
std::string nmea_talker(const PositionSolution& sol);

// Each returns complete sentence(s) with CRLF. Time is UTC (GPST - leap seconds), rounded to
// 10 ms. A solution that is not kOk gives GGA quality 0 / RMC status V with empty position.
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
