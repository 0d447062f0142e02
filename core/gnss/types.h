// Typed GNSS observations and broadcast ephemerides shared by parsers, solvers and tools.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/time/gnss_time.h"

namespace canyon {

enum class Constellation : std::uint8_t { kGps, kGlonass, kGalileo, kBeidou, kQzss, kSbas, kIrnss };

// RINEX 3 system letter: G R E C J S I.
char constellation_letter(Constellation c);
std::optional<Constellation> constellation_from_letter(char c);

struct SatId {
  Constellation sys = Constellation::kGps;
  std::uint8_t prn = 0;  // RINEX 3 number (QZSS 1-10 not 193-202; SBAS 20-58 = PRN - 100)

  std::string to_string() const;                          // "G05", "C14"
  static std::optional<SatId> parse(std::string_view s);  // "G05", "G 5", "C14"; RINEX 2 " 5" = GPS
  // NOLINTNEXTLINE(modernize-use-nullptr): clang-tidy 14 misreads the defaulted <=>
  friend constexpr auto operator<=>(SatId, SatId) = default;
  // Dense index for per-satellite arrays: [0, kMaxSatIndex).
  int index() const;
};
inline constexpr int kMaxPrnPerSystem = 64;
inline constexpr int kMaxSatIndex = 7 * kMaxPrnPerSystem;

// One signal of one satellite in one epoch. A field that the file/stream does not have is NaN
// (pseudorange/phase/doppler) or 0 (cn0 unknown).
struct SignalObs {
  std::array<char, 3> code{};   // RINEX 3 observation code without the type letter: "1C", "2I"
  double pseudorange_m = 0.0;   // NaN when absent
  double carrier_cycles = 0.0;  // NaN when absent
  double doppler_hz = 0.0;      // NaN when absent
  double cn0_dbhz = 0.0;        // 0 when absent
  std::uint8_t lli = 0;   // loss-of-lock indicator bits (RINEX): 1 = slip, 2 = half-cycle ambiguity
  std::uint8_t band = 0;  // frequency band digit from the code: 1, 2, 5, 6, 7, 8
  std::string_view code_view() const { return {code.data(), code[1] ? 2u : (code[0] ? 1u : 0u)}; }
};

inline constexpr int kMaxSignalsPerSat = 4;

struct SatObs {
  SatId sat;
  std::array<SignalObs, kMaxSignalsPerSat> signals{};
  std::uint8_t n_signals = 0;
};

// All the observations of one receiver epoch (time tag in GPST, receiver clock included).
struct ObsEpoch {
  GnssTime t;
  std::uint8_t flag = 0;  // RINEX epoch flag (0 OK, 1 power failure, >1 events)
  std::vector<SatObs> sats;
};

// Klobuchar coefficients (alpha 0-3 in s, s/sc, s/sc^2, s/sc^3; beta 0-3 in s, ...).
struct KlobucharParams {
  std::array<double, 4> alpha{};
  std::array<double, 4> beta{};
  bool valid = false;
};

// Carrier frequency of a RINEX band digit of a constellation (GLONASS: the channel-0 FDMA
// frequency), 0 when unknown.
double carrier_frequency_hz(Constellation c, int band);

// Which coefficients a solver's broadcast ionosphere used (choose_broadcast_iono, atmosphere.h).
enum class IonoSource : std::uint8_t { kOff, kGps, kQzss, kDefault };
const char* to_string(IonoSource source);

// Keplerian broadcast ephemeris for GPS, QZSS, Galileo and BeiDou (RINEX field names).
struct KeplerEphemeris {
  SatId sat;
  GnssTime toc;        // clock reference time, GPST
  GnssTime toe;        // ephemeris reference time, GPST
  int week = 0;        // GPS week of toe (BDT week converted)
  double toe_s = 0.0;  // toe seconds of week in the system's own scale (BDT for BeiDou)
  double af0_s = 0.0, af1 = 0.0, af2_per_s = 0.0;
  double iode = 0.0;  // IODE (GPS/QZS), IODnav (GAL), AODE (BDS)
  double crs_m = 0.0, delta_n_rad_s = 0.0, m0_rad = 0.0;
  double cuc_rad = 0.0, e = 0.0, cus_rad = 0.0, sqrt_a = 0.0;
  double cic_rad = 0.0, omega0_rad = 0.0, cis_rad = 0.0;
  double i0_rad = 0.0, crc_m = 0.0, omega_rad = 0.0, omega_dot_rad_s = 0.0;
  double idot_rad_s = 0.0;
  double codes_on_l2 = 0.0;       // GAL: data sources bits
  double sv_accuracy_m = 0.0;     // URA (GPS), SISA (GAL)
  double health = 0.0;            // SV health (GPS bits, GAL bits, BDS SatH1)
  std::array<double, 2> tgd_s{};  // GPS TGD; GAL BGD E5a/E1, E5b/E1; BDS TGD1 B1/B3, TGD2 B2/B3
  double iodc = 0.0;              // IODC (GPS/QZS), AODC (BDS)
  double fit_interval_h = 0.0;
};

// GLONASS broadcast ephemeris (PZ-90 state at toe in km-free SI units).
struct GlonassEphemeris {
  SatId sat;
  GnssTime toe;        // GPST
  double tof_s = 0.0;  // message frame time (tk), seconds of UTC(SU) day (informational)
  std::array<double, 3> pos_m{};
  std::array<double, 3> vel_m_s{};
  std::array<double, 3> acc_m_s2{};  // lunisolar acceleration
  double tau_n_s =
      0.0;  // -TauN as RINEX gives it: SV clock bias (sec), i.e. clock = -TauN + GammaN dt
  double gamma_n = 0.0;  // relative frequency bias
  int freq_channel = 0;  // k, -7..+6
  int health = 0;
  int age_days = 0;
};

struct NavData {
  std::vector<KeplerEphemeris> kepler;
  std::vector<GlonassEphemeris> glonass;
  KlobucharParams gps_iono;
  KlobucharParams bds_iono;
  KlobucharParams qzss_iono;  // QZSS LNAV page 18 (RINEX 3 "QZSA"/"QZSB"): the GPS model
  int leap_seconds = -1;      // from the header, -1 when unknown
};

}  // namespace canyon
