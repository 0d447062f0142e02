// RINEX 2.10/2.11/3.02-3.05 observation and navigation readers (pure: they parse text).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/types.h"

namespace canyon {

struct RinexObsLayout;  // column -> signal map built from the header (rinex.cc)

struct RinexObsHeader {
  double version = 0.0;
  char system = 'M';  // file system letter (G R E C J S M)
  // Observation types per system letter, as written in the file, mapped to RINEX 3 codes
  // ("C1C", "L2I", ...; RINEX 2 "C1"/"P2" mapped to "C1C"/"C2P" etc.). Index = system letter.
  std::array<std::vector<std::string>, 128> obs_types{};
  Eigen::Vector3d approx_pos_m = Eigen::Vector3d::Zero();  // zero when absent/unknown
  Eigen::Vector3d antenna_delta_hen_m = Eigen::Vector3d::Zero();
  TimeSystem time_system = TimeSystem::kGpst;
  double interval_s = 0.0;
  std::string marker_name;
  std::string receiver_type;
  std::vector<std::pair<int, int>> glonass_slots;  // (slot, frequency channel)
  int leap_seconds = -1;
  int header_lines = 0;
};

// Kinds of input damage the observation reader counts as parse errors (issue 21). An epoch with
// any of them is never returned: it is dropped, counted by kind, with a warning giving the reason.
enum class RinexObsDamage : std::uint8_t {
  kSatelliteCount,   // an epoch's satellite count disagrees with the records that follow it
  kRecordLength,     // a satellite record longer than the header's observation types allow
  kTruncatedEpoch,   // the file ends inside an epoch (records missing or the last line cut)
  kNonNumeric,       // a value field that is not a number ("nan", "inf", junk)
  kOutOfRange,       // a finite value beyond plausible bounds (see kRinexObsBounds)
  kBadSatellite,     // an unreadable satellite identifier inside an epoch
  kBadEpochLine,     // an unreadable epoch line
  kStrayLines,       // a run of lines outside any epoch (e.g. garbage), skipped
  kDuplicateEpoch,   // an epoch at the same time as the previous one returned
  kOutOfOrderEpoch,  // an epoch earlier than the previous one returned
};
inline constexpr int kRinexObsDamageKinds = 10;
// "satellite_count", "record_length", ... (the log's and the tests' name of a kind).
std::string_view to_string(RinexObsDamage kind);

// Plausible magnitudes of an observation, in the units the reader returns (after scale factors).
// A GEO pseudorange is ~4e7 m (plus receiver clock offsets of up to a few ms); F14.3 cannot hold a
// carrier phase of 1e10 cycles; ground receivers see Doppler of kHz; C/N0 is tens of dB-Hz.
struct RinexObsBounds {
  double pseudorange_m = 1e9;
  double carrier_cycles = 1e10;
  double doppler_hz = 1e6;
  double snr = 1e3;
};
inline constexpr RinexObsBounds kRinexObsBounds{};

struct RinexObsDamageCounts {
  std::array<std::uint64_t, kRinexObsDamageKinds> by_kind{};
  std::uint64_t dropped_epochs = 0;  // epochs not returned because of damage in them
  std::uint64_t count(RinexObsDamage kind) const { return by_kind[static_cast<std::size_t>(kind)]; }
  std::uint64_t total() const;  // the parse errors: every kind
  // "3 parse errors (truncated_epoch 1, non_numeric 2), 2 epochs dropped"; "" when none.
  std::string summary() const;
};

// Streaming observation reader over a whole file's text (the text must outlive the reader).
// Signals with the same 2-character code are grouped in one SignalObs; BeiDou B1I is always
// stored as band 2 ("2I") whether the file calls it C2I or C1I.
class RinexObsReader {
 public:
  // Parses the header; an error names the file, the line and the reason (e.g. CRINEX).
  static Result<RinexObsReader> open(std::string_view text, std::string file_name);

  const RinexObsHeader& header() const { return header_; }
  // Reads the next observation epoch (event records are skipped, counted in warnings).
  // Returns false at end of file; an unrecoverable syntax error is an Error naming file:line.
  Result<bool> next(ObsEpoch* epoch);
  // Recoverable problems met so far (file:line: reason), e.g. a junk epoch line skipped.
  const std::vector<std::string>& warnings() const { return warnings_; }
  // Damage met so far, by kind (each also has a warning, while warnings are not suppressed).
  const RinexObsDamageCounts& damage() const { return damage_; }
  // Bytes of the text consumed so far (progress of a streamed read).
  std::size_t bytes_read() const { return pos_; }

 private:
  RinexObsReader() = default;
  std::string_view text_;
  std::string file_name_;
  std::size_t pos_ = 0;
  int line_no_ = 0;
  RinexObsHeader header_;
  std::vector<std::string> warnings_;
  RinexObsDamageCounts damage_;
  GnssTime last_t_;  // the previous epoch returned (ordering check)
  bool have_last_ = false;
  int epoch_line_ = 0;  // line of the epoch record last read
  std::shared_ptr<const RinexObsLayout> layout_;
  friend struct RinexObsReaderAccess;
};

struct RinexObsFile {
  RinexObsHeader header;
  std::vector<ObsEpoch> epochs;
  std::vector<std::string> warnings;
  RinexObsDamageCounts damage;
};
Result<RinexObsFile> parse_rinex_obs(std::string_view text, std::string file_name);

// Navigation files: RINEX 2 GPS (.n), GLONASS (.g), Galileo (.e/.l), BDS (.b/.f), QZSS (.q),
// RINEX 3 mixed or per-system. A meteorological file is an Error saying so.
Result<NavData> parse_rinex_nav(std::string_view text, const std::string& file_name);

// Appends `from` into `into` (header iono/leap seconds fill in when missing).
void merge_nav(NavData* into, const NavData& from);

}  // namespace canyon
