// Rover observations + broadcast navigation from one file: RINEX obs, a UBX log or an RTCM3 stream.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/types.h"
#include "core/time/gnss_time.h"
#include "drivers/io/file_reader.h"
#include "drivers/ubx/ubx_epochs.h"

namespace canyon {

enum class ObsInputFormat : std::uint8_t { kRinex, kUbx, kRtcm3 };
const char* to_string(ObsInputFormat format);  // "rinex", "ubx", "rtcm3"

struct ObsInputOptions {
  // RXM-RAWX -> observations (RTKLIB 2.4.3 convbin conventions by default).
  RawxConvertOptions ubx;
  // RTCM3: a GPST near the data. MSM time tags carry only the time of week (GLONASS: of day),
  // so without it the epochs before the first Galileo/BeiDou ephemeris cannot be placed; the
  // loader then reads the stream twice, the second time with the week learnt in the first.
  std::optional<GnssTime> approx_time;
};

struct ObsInput {
  ObsInputFormat format = ObsInputFormat::kRinex;
  std::vector<ObsEpoch> epochs;
  // Navigation data the stream itself carried: UBX RXM-SFRBX, RTCM3 1019/1020/1042/1044/1045/
  // 1046 (each ephemeris once). Empty for RINEX obs, whose navigation comes from separate files.
  NavData nav;
  // UBX: when each piece of `nav` arrived in the stream (UbxFileData::nav_arrivals).
  std::vector<UbxNavArrival> nav_arrivals;
  // RINEX APPROX POSITION XYZ or an RTCM3 1005/1006 antenna reference point; zero when unknown.
  Eigen::Vector3d approx_pos_m = Eigen::Vector3d::Zero();
  // Recoverable problems: RINEX reader warnings, damaged frames counted by the stream parsers.
  std::vector<std::string> warnings;
  // A damaged .gz input (load_obs_input): the epochs are those before the damage.
  std::optional<GzipDamage> input_damage;
};

// Reads `path` (gzip inflated) and picks the reader by content, not by name. An Error names the
// file when it cannot be read, is none of the three formats, or holds no observation epoch. A
// damaged .gz is read up to the damage (input_damage says where it stopped); for RINEX the
// epoch the damage cuts is dropped, as it may have lost satellites.
Result<ObsInput> load_obs_input(const std::string& path, const ObsInputOptions& options = {});
Result<ObsInput> load_obs_input_bytes(std::string_view bytes, const std::string& name,
                                      const ObsInputOptions& options = {});

// For RINEX observation text that ends where a damaged .gz stopped: how much of it to keep, up to
// the start of the last epoch record the reader reaches before the end or a syntax error (that
// epoch may have lost satellites or be garbled). The header's length when no epoch is readable;
// an Error when the header itself is not.
Result<std::size_t> rinex_prefix_before_damage(std::string_view text, const std::string& name);

}  // namespace canyon
