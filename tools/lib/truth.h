// Ground-truth readers for every reference format in shared/data, detected from the content.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/time/gnss_time.h"

namespace canyon {

enum class TruthFormat {
  kAuto,
  // GraphGNSSLib groundTruth_*.csv, no header: "week,tow,lat,lon,h". The 2020 TST file repeats
  // the TOW in the first column ("tow,tow,lat,lon,h"); the week then comes from reference_time.
  kGraphGnssCsv,
  // taroz PPC-Dataset reference.csv: header "GPS TOW (s),GPS Week,Latitude (deg),...,ECEF X (m)..."
  kPpcReferenceCsv,
  // NovAtel SPAN text of UrbanNav 2021: "UTCTime Week GPSTime Lat(D M S) Lon(D M S) H-Ell ..."
  // with or without the two header lines; week/TOW (GPST) are used, UTCTime is ignored.
  kSpanText,
  // smartLoc / libRSF "point3 t X Y Z cov..." with t in seconds relative to t0 (see TruthOptions).
  kLibRsfPoint3,
  // An RTKLIB .pos file used as the reference.
  kRtklibPos,
  // One position for the whole run: "lat_deg lon_deg h_m" (MatRTKLIB *_position.txt) or ECEF.
  kStaticPoint,
};
std::string_view to_string(TruthFormat f);
std::optional<TruthFormat> truth_format_from_string(std::string_view s);

struct TruthEpoch {
  GnssTime t;
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
};

struct Truth {
  TruthFormat format = TruthFormat::kAuto;  // the format actually read
  // A static reference holds one epoch (its time meaningless) valid at every instant.
  bool is_static = false;
  std::vector<TruthEpoch> epochs;  // sorted by t, duplicates removed
};

struct TruthOptions {
  TruthFormat format = TruthFormat::kAuto;
  // Origin of relative time stamps (libRSF point3). For smartLoc it is the first epoch of the
  // RINEX obs file of the same run (TIME OF FIRST OBS, GPST): every one of the 1372 GT stamps of
  // Berlin_Potsdamer_Platz lands on a RINEX epoch tag (11:10:41.7 + t) to < 1 ms, including the
  // irregular 0.2/0.3 s steps; the GT stamps are exactly the libRSF Input file's, and there the
  // G12 pseudorange changes over t = 0 -> 0.3 -> 0.5 -> 0.7 (-12.691, -21.294, -29.749 m) equal
  // the RINEX C1 changes from 11:10:41.7 to 42.0, 42.2, 42.4 (-12.690, -21.293, -29.748 m).
  std::optional<GnssTime> t0;
  // Resolves files that carry a time of week without the week (2020 TST csv): the week is chosen
  // so that each epoch lies within half a week of this instant (e.g. the first solution epoch).
  std::optional<GnssTime> reference_time;
  // For kRtklibPos references: keep only records with 1 <= Q <= this (1 = fixed only); 0 keeps all.
  int pos_max_quality = 0;
};

TruthFormat detect_truth_format(std::string_view text);
Result<Truth> parse_truth(std::string_view text, const TruthOptions& options);
Result<Truth> read_truth_file(const std::string& path, const TruthOptions& options);

// First and last epoch of a RINEX observation file, from the TIME OF FIRST/LAST OBS header
// records (GPST). `last` is empty when the header has no TIME OF LAST OBS.
struct ObsSpan {
  GnssTime first;
  std::optional<GnssTime> last;
};
Result<ObsSpan> parse_rinex_obs_span(std::string_view text);
Result<ObsSpan> read_rinex_obs_span(const std::string& path);

// A GPST instant typed by a person: "WEEK,TOW" / "WEEK:TOW" / "WEEK TOW", or
// "YYYY/MM/DD hh:mm:ss[.sss]" (also with '-' and 'T'), or the path of a RINEX obs file (its
// TIME OF FIRST OBS).
Result<GnssTime> parse_time_spec(const std::string& spec);

}  // namespace canyon
