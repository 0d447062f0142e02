// MSM signal and satellite tables (RTCM 10403.3 section 3.5.16).
#include "drivers/rtcm3/rtcm3_signals.h"

#include <array>

#include "core/gnss/constants.h"

namespace canyon::rtcm3 {

namespace {

using SignalTable = std::array<std::string_view, 32>;  // index = signal id - 1

// clang-format off
constexpr SignalTable kGps = {
    "",   "1C", "1P", "1W", "",   "",   "",   "2C", "2P", "2W", "",   "",
    "",   "",   "2S", "2L", "2X", "",   "",   "",   "",   "5I", "5Q", "5X",
    "",   "",   "",   "",   "",   "1S", "1L", "1X"};
constexpr SignalTable kGlonass = {
    "",   "1C", "1P", "",   "",   "",   "",   "2C", "2P", "",   "",   "",
    "",   "",   "",   "",   "",   "",   "",   "",   "",   "",   "",   "",
    "",   "",   "",   "",   "",   "",   "",   ""};
constexpr SignalTable kGalileo = {
    "",   "1C", "1A", "1B", "1X", "1Z", "",   "6C", "6A", "6B", "6X", "6Z",
    "",   "7I", "7Q", "7X", "",   "8I", "8Q", "8X", "",   "5I", "5Q", "5X",
    "",   "",   "",   "",   "",   "",   "",   ""};
constexpr SignalTable kSbas = {
    "",   "1C", "",   "",   "",   "",   "",   "",   "",   "",   "",   "",
    "",   "",   "",   "",   "",   "",   "",   "",   "",   "5I", "5Q", "5X",
    "",   "",   "",   "",   "",   "",   "",   ""};
constexpr SignalTable kQzss = {
    "",   "1C", "",   "",   "",   "",   "",   "",   "6S", "6L", "6X", "",
    "",   "",   "2S", "2L", "2X", "",   "",   "",   "",   "5I", "5Q", "5X",
    "",   "",   "",   "",   "",   "1S", "1L", "1X"};
constexpr SignalTable kBeidou = {
    "",   "2I", "2Q", "2X", "",   "",   "",   "6I", "6Q", "6X", "",   "",
    "",   "7I", "7Q", "7X", "",   "",   "",   "",   "",   "5D", "5P", "5X",
    "7D", "",   "",   "",   "",   "1D", "1P", "1X"};
// clang-format on

}  // namespace

std::optional<Constellation> msm_constellation(int message_type) {
  if (message_type < 1071 || message_type > 1127 || message_type % 10 == 0 ||
      message_type % 10 > 7) {
    return std::nullopt;
  }
  switch ((message_type - 1070) / 10) {
    case 0:
      return Constellation::kGps;
    case 1:
      return Constellation::kGlonass;
    case 2:
      return Constellation::kGalileo;
    case 3:
      return Constellation::kSbas;
    case 4:
      return Constellation::kQzss;
    case 5:
      return Constellation::kBeidou;
    default:
      return std::nullopt;
  }
}

std::string_view msm_signal_code(Constellation sys, int signal_id) {
  if (signal_id < 1 || signal_id > 32) return {};
  const auto i = static_cast<std::size_t>(signal_id - 1);
  switch (sys) {
    case Constellation::kGps:
      return kGps[i];
    case Constellation::kGlonass:
      return kGlonass[i];
    case Constellation::kGalileo:
      return kGalileo[i];
    case Constellation::kSbas:
      return kSbas[i];
    case Constellation::kQzss:
      return kQzss[i];
    case Constellation::kBeidou:
      return kBeidou[i];
    default:
      return {};
  }
}

double carrier_frequency_hz(Constellation sys, int band, std::optional<int> glonass_channel) {
  switch (sys) {
    case Constellation::kGps:
    case Constellation::kQzss:
    case Constellation::kSbas:
      if (band == 1) return kFreqL1_hz;
      if (band == 2) return kFreqL2_hz;
      if (band == 5) return kFreqL5_hz;
      if (band == 6) return kFreqE6_hz;  // QZSS L6 = 1278.75 MHz
      return 0.0;
    case Constellation::kGalileo:
      if (band == 1) return kFreqL1_hz;
      if (band == 5) return kFreqL5_hz;
      if (band == 6) return kFreqE6_hz;
      if (band == 7) return kFreqE5b_hz;
      if (band == 8) return 1191.795e6;  // E5 AltBOC
      return 0.0;
    case Constellation::kBeidou:
      if (band == 1) return kFreqL1_hz;  // B1C
      if (band == 2) return kFreqB1I_hz;
      if (band == 5) return kFreqL5_hz;  // B2a
      if (band == 6) return kFreqB3I_hz;
      if (band == 7) return kFreqE5b_hz;  // B2I / B2b
      if (band == 8) return 1191.795e6;   // B2a+b
      return 0.0;
    case Constellation::kGlonass:
      if (band == 1 && glonass_channel) return kFreqGloG1_hz + kFreqGloG1Step_hz * *glonass_channel;
      if (band == 2 && glonass_channel) return kFreqGloG2_hz + kFreqGloG2Step_hz * *glonass_channel;
      return 0.0;
    default:
      return 0.0;
  }
}

std::optional<SatId> msm_satellite(Constellation sys, int sat_id) {
  if (sat_id < 1 || sat_id > 64) return std::nullopt;
  int prn = sat_id;
  switch (sys) {
    case Constellation::kSbas:
      prn = sat_id + 19;  // SBAS id 1 = PRN 120 = RINEX S20
      break;
    case Constellation::kQzss:
      if (sat_id > 10) return std::nullopt;  // id 1 = PRN 193 = RINEX J01
      break;
    default:
      break;
  }
  if (prn >= kMaxPrnPerSystem) return std::nullopt;
  return SatId{sys, static_cast<std::uint8_t>(prn)};
}

}  // namespace canyon::rtcm3
