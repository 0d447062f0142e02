// Satellite identifiers and the string forms of solution enums.
#include "core/gnss/types.h"

#include <cstdio>

#include "core/gnss/constants.h"
#include "core/gnss/solution.h"

namespace canyon {

char constellation_letter(Constellation c) {
  switch (c) {
    case Constellation::kGps:
      return 'G';
    case Constellation::kGlonass:
      return 'R';
    case Constellation::kGalileo:
      return 'E';
    case Constellation::kBeidou:
      return 'C';
    case Constellation::kQzss:
      return 'J';
    case Constellation::kSbas:
      return 'S';
    case Constellation::kIrnss:
      return 'I';
  }
  return '?';
}

std::optional<Constellation> constellation_from_letter(char c) {
  switch (c) {
    case 'G':
    case ' ':
      return Constellation::kGps;
    case 'R':
      return Constellation::kGlonass;
    case 'E':
      return Constellation::kGalileo;
    case 'C':
      return Constellation::kBeidou;
    case 'J':
      return Constellation::kQzss;
    case 'S':
      return Constellation::kSbas;
    case 'I':
      return Constellation::kIrnss;
    default:
      return std::nullopt;
  }
}

std::string SatId::to_string() const {
  char buf[8];
  std::snprintf(buf, sizeof(buf), "%c%02u", constellation_letter(sys), static_cast<unsigned>(prn));
  return buf;
}

std::optional<SatId> SatId::parse(std::string_view s) {
  if (s.empty() || s.size() > 3) return std::nullopt;
  char letter = ' ';
  std::string_view digits = s;
  if (s.size() == 3) {
    letter = s[0];
    digits = s.substr(1);
  }
  const auto sys = constellation_from_letter(letter);
  if (!sys) return std::nullopt;
  int prn = 0;
  bool any = false;
  for (char ch : digits) {
    if (ch == ' ' && !any) continue;
    if (ch < '0' || ch > '9') return std::nullopt;
    prn = prn * 10 + (ch - '0');
    any = true;
  }
  if (!any || prn < 1 || prn >= kMaxPrnPerSystem) return std::nullopt;
  return SatId{*sys, static_cast<std::uint8_t>(prn)};
}

int SatId::index() const { return static_cast<int>(sys) * kMaxPrnPerSystem + prn; }

std::string_view to_string(SolutionStatus s) {
  switch (s) {
    case SolutionStatus::kOk:
      return "ok";
    case SolutionStatus::kNoObservations:
      return "no_observations";
    case SolutionStatus::kTooFewSignals:
      return "too_few_signals";
    case SolutionStatus::kNotConverged:
      return "not_converged";
    case SolutionStatus::kSingular:
      return "singular_geometry";
  }
  return "unknown";
}

std::string_view to_string(NavQuality q) {
  switch (q) {
    case NavQuality::kNone:
      return "none";
    case NavQuality::kHold:
      return "hold";
    case NavQuality::kDeadReckoning:
      return "dead_reckoning";
    case NavQuality::kSingle:
      return "single";
    case NavQuality::kSingleAided:
      return "single_aided";
    case NavQuality::kDgnss:
      return "dgnss";
    case NavQuality::kRtkFloat:
      return "rtk_float";
    case NavQuality::kRtkFixed:
      return "rtk_fixed";
  }
  return "none";
}

std::string_view to_string(LosClass c) {
  switch (c) {
    case LosClass::kUnknown:
      return "unknown";
    case LosClass::kLos:
      return "los";
    case LosClass::kMultipath:
      return "multipath";
    case LosClass::kNlos:
      return "nlos";
    case LosClass::kCnlos:
      return "cnlos";
    case LosClass::kFnlos:
      return "fnlos";
  }
  return "unknown";
}

std::string_view to_string(SatReason r) {
  switch (r) {
    case SatReason::kUsed:
      return "used";
    case SatReason::kDownweighted:
      return "downweighted";
    case SatReason::kExcludedFde:
      return "excluded_fde";
    case SatReason::kNoEphemeris:
      return "no_ephemeris";
    case SatReason::kUnhealthy:
      return "unhealthy";
    case SatReason::kLowElevation:
      return "low_elevation";
    case SatReason::kLowCn0:
      return "low_cn0";
    case SatReason::kNoPseudorange:
      return "no_pseudorange";
    case SatReason::kSystemDisabled:
      return "system_disabled";
    case SatReason::kBadClock:
      return "bad_clock";
    case SatReason::kNlosExcluded:
      return "nlos_excluded";
    case SatReason::kNotDifferenced:
      return "not_differenced";
  }
  return "unknown";
}

const char* to_string(IonoSource source) {
  switch (source) {
    case IonoSource::kOff:
      return "off";
    case IonoSource::kGps:
      return "gps";
    case IonoSource::kQzss:
      return "qzss";
    case IonoSource::kDefault:
      return "default";
  }
  return "off";
}

double carrier_frequency_hz(Constellation c, int band) {
  if (c == Constellation::kGlonass) {
    return band == 1 ? kFreqGloG1_hz : band == 2 ? kFreqGloG2_hz : 0.0;
  }
  switch (band) {
    case 1:
      return kFreqL1_hz;
    case 2:
      return c == Constellation::kBeidou ? kFreqB1I_hz : kFreqL2_hz;
    case 5:
      return kFreqL5_hz;
    case 6:
      return c == Constellation::kBeidou ? kFreqB3I_hz : kFreqE6_hz;
    case 7:
      return kFreqE5b_hz;
    case 8:
      return 1191.795e6;  // E5a+b / B2a+b
    default:
      return 0.0;
  }
}

}  // namespace canyon
