// RTCM MSM signal ids -> RINEX 3 codes and carrier frequencies, per constellation.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>

#include "core/gnss/types.h"

namespace canyon::rtcm3 {

// Constellation of an MSM message number (1071..1137), or nullopt (NavIC and non-MSM numbers).
std::optional<Constellation> msm_constellation(int message_type);
// MSM level 1..7 of an MSM message number.
inline int msm_level(int message_type) { return message_type % 10; }

// RINEX 3 two-character code ("1C", "2I" ...) of MSM signal id 1..32 (RTCM 10403.3 tables
// 3.5-91 .. 3.5-108; BeiDou B1I is "2I" as in RINEX 3.04), empty when the id is reserved.
std::string_view msm_signal_code(Constellation sys, int signal_id);

// Carrier frequency (Hz) of band digit `band` ("1".."9" of the code) for `sys`; GLONASS FDMA
// bands 1/2 need the frequency channel k (-7..6). Returns 0 when unknown.
double carrier_frequency_hz(Constellation sys, int band, std::optional<int> glonass_channel);

// RINEX satellite number of MSM satellite id 1..64, or nullopt when it has none.
std::optional<SatId> msm_satellite(Constellation sys, int sat_id);

}  // namespace canyon::rtcm3
