// RTKLIB .pos solution files: a writer byte-compatible with rnx2rtkp 2.4.3 and a reader for both.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/solution.h"
#include "core/integrity/protection_level.h"
#include "core/time/gnss_time.h"

namespace canyon {

// RTKLIB solution quality flag (the Q column).
enum class PosQuality : int {
  kFix = 1,
  kFloat = 2,
  kSbas = 3,
  kDgps = 4,
  kSingle = 5,
  kPpp = 6,
};

// rnx2rtkp default prints "week tow"; -t prints "yyyy/mm/dd hh:mm:ss.sss".
enum class PosTimeFormat { kWeekTow, kCalendar };
// Default lat/lon/height; rnx2rtkp -e prints ECEF x/y/z instead.
enum class PosCoordinates { kLlh, kXyz };

struct PosWriteOptions {
  PosTimeFormat time_format = PosTimeFormat::kWeekTow;
  PosCoordinates coordinates = PosCoordinates::kLlh;
  int time_decimals = 3;  // rnx2rtkp -d
  // rnx2rtkp ends the "% program"... header block with LF but the legend, column header and
  // every solution line with CRLF (outsolheads/outsols write "\r\n"). Keeping that makes our files
  // byte-comparable with RTKLIB's; set false for plain LF everywhere.
  bool rtklib_line_endings = true;
  // Three columns after RTKLIB's ratio: hpl(m), vpl(m) and the integrity status ("ok", "alert",
  // "unavail"), from PositionSolution::integrity. RTKLIB's readers stop at ratio; off keeps the
  // file byte-comparable with rnx2rtkp's.
  bool integrity_columns = false;
};

// The RTKPOST "out-outopt" block (processing options) — rnx2rtkp omits it unless configured.
struct PosProcessingInfo {
  std::string pos_mode = "Single";
  double elev_mask_deg = 15.0;
  std::string ionos_opt = "Broadcast";
  std::string tropo_opt = "Saastamoinen";
  std::string ephemeris = "Broadcast";
  std::vector<Constellation> navi_sys;  // printed in RTKLIB order: GPS GLONASS Galileo QZSS BDS
};

struct PosHeader {
  std::string program = "canyon ver.0.1.0";
  std::vector<std::string> inp_files;
  std::optional<GnssTime> obs_start;  // first/last rover observation epoch (GPST)
  std::optional<GnssTime> obs_end;
  std::optional<PosProcessingInfo> options;
};

// Everything before the first solution line: "% program" ... "%", legend, column header.
std::string format_pos_header(const PosHeader& header, const PosWriteOptions& options);

// One solution line (with its line ending), or "" when the solution is not kOk: RTKLIB writes no
// line for epochs without a solution, and neither do we.
std::string format_pos_line(const PositionSolution& sol, PosQuality quality,
                            const PosWriteOptions& options);

// The RTK columns of a line: age of the differential data and the AR ratio (rnx2rtkp prints
// "%6.2f %6.1f"; 0 for single-point solutions).
struct PosRtkColumns {
  double age_s = 0.0;
  double ratio = 0.0;
};
std::string format_pos_line(const PositionSolution& sol, PosQuality quality,
                            const PosWriteOptions& options, const PosRtkColumns& rtk);
// With the integrity columns (PosWriteOptions::integrity_columns) from `integrity`; the other
// overloads write "0.00 0.00 unavail" there.
std::string format_pos_line(const PositionSolution& sol, PosQuality quality,
                            const PosWriteOptions& options, const PosRtkColumns& rtk,
                            const IntegrityInfo& integrity);

// The word of the .pos integrity column: "ok", "alert" (a PL above its alert limit), "fault" (a
// subset solution separated beyond its threshold), "unavail".
std::string_view pos_integrity_word(const IntegrityInfo& info);

// The position covariance rotated to the local ENU frame at the solution, as RTKLIB's covenu()
// does from the ECEF covariance (so ECEF and ENU columns always agree).
Eigen::Matrix3d enu_covariance_m2(const PositionSolution& sol);

// RTKLIB's sqvar(): a covariance printed as a signed standard deviation, sign(c) * sqrt(|c|).
double signed_sqrt(double covariance);

struct PosRecord {
  GnssTime t;  // GPST (UTC/JST files are converted)
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  double h_m = 0.0;  // ellipsoidal
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
  int q = 0;
  int ns = 0;
  // For lat/lon files: sdn, sde, sdu. For x/y/z files: sdx, sdy, sdz in the same slots.
  double sdn_m = 0.0;
  double sde_m = 0.0;
  double sdu_m = 0.0;
  // The signed square root of the north-east covariance (RTKLIB's sdne; x/y files: sdxy).
  double sdne_m = 0.0;
  double age_s = 0.0;
  double ratio = 0.0;
  // The integrity columns of canyon's files (hpl(m) vpl(m) integrity); has_integrity false when
  // the file has none.
  bool has_integrity = false;
  double hpl_m = 0.0;
  double vpl_m = 0.0;
  IntegrityStatus integrity = IntegrityStatus::kUnavailable;
  bool separation_fault = false;  // "fault": a subset solution separated (alert by the test)
};

// Parses a .pos text: lat/lon (decimal degrees or d m s) or x/y/z, "week tow" or calendar time,
// GPST/UTC/JST, space or comma separated (RTKLIB -s). ENU-baseline files are rejected (no base).
Result<std::vector<PosRecord>> parse_pos(std::string_view text);
Result<std::vector<PosRecord>> read_pos_file(const std::string& path);

// Small text helpers shared by the solution/ground-truth readers in tools/lib.
namespace text {
// Lines without their terminator (LF or CRLF); a final line without one is included.
std::vector<std::string_view> split_lines(std::string_view text);
std::vector<std::string_view> split_ws(std::string_view line);
// Splits on `sep` and trims each field.
std::vector<std::string_view> split_on(std::string_view line, char sep);
std::string_view trim(std::string_view s);
// The whole token must be a number (strtod syntax); false leaves *out unchanged.
bool parse_double(std::string_view s, double* out);
}  // namespace text

}  // namespace canyon
