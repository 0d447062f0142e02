// UBX-RXM-SFRBX navigation-message decoder: GPS/QZSS LNAV, Galileo I/NAV, BeiDou D1/D2 and GLONASS
// strings, parity/CRC checked, into the ephemeris types the RINEX reader makes (core/gnss/types.h).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "core/gnss/types.h"
#include "core/time/gnss_time.h"

namespace canyon {

// Counters of one constellation's navigation data.
struct SfrbxSystemStats {
  std::uint64_t messages = 0;         // SFRBX payloads of this system
  std::uint64_t words = 0;            // data words checked (GPS/BDS 30-bit words, GAL page halves,
                                      // GLO strings)
  std::uint64_t parity_failures = 0;  // subframes / page pairs / strings rejected by the parity,
                                      // CRC-24Q, BCH or Hamming check (nothing of them is used)
  std::uint64_t ephemerides = 0;      // new ephemerides produced
  std::uint64_t inconsistent = 0;     // complete sets that failed a sanity check (svid, toc != toe)
  std::uint64_t skipped = 0;          // valid but not decoded: CNAV, alert/dummy pages, svId 255
};

struct SfrbxStats {
  std::uint64_t payloads = 0;
  std::uint64_t short_payload = 0;  // shorter than the header, numWords or the signal needs
  std::uint64_t unknown = 0;        // gnssId we do not decode (SBAS, NavIC) or bad svId
  std::uint64_t iono_utc = 0;       // new iono / UTC parameter sets
  std::array<SfrbxSystemStats, 7> system{};  // indexed by Constellation

  const SfrbxSystemStats& of(Constellation c) const { return system[static_cast<std::size_t>(c)]; }
};

// GPS/QZSS LNAV subframe 4 page 18 or Galileo word type 6 UTC parameters (ICD field names).
struct UtcParams {
  double a0_s = 0.0;
  double a1_s_per_s = 0.0;
  double tot_s = 0.0;
  int wnt = 0;      // 8 bits as transmitted
  int dt_ls_s = 0;  // leap seconds now
  int wn_lsf = 0;   // 8 bits as transmitted
  int dn = 0;
  int dt_lsf_s = 0;  // leap seconds after WN_LSF/DN
  bool valid = false;
};

// GLONASS string 5 time parameters (ICD: tau_c GLONASS time -> UTC(SU), tau_GPS GPS - GLONASS
// fractional part, both in seconds, sign-magnitude coded on the air).
struct GlonassTimeParams {
  double tau_c_s = 0.0;
  double tau_gps_s = 0.0;
  int n4 = 0;  // four-year interval number
  bool valid = false;
};

// What the last decode() call produced.
enum class SfrbxUpdate : std::uint8_t { kNone, kKepler, kGlonass, kIonoUtc };

// Decodes RXM-SFRBX payloads one at a time and assembles ephemerides per satellite. Pure: no I/O,
// no clock; all per-satellite buffers are allocated in the constructor.
//
// Conventions follow RTKLIB's ublox.c/rcvraw.c so that our ephemerides equal a convbin-converted
// nav file field by field: sv_accuracy_m is the URA/SISA value in metres, GPS fit interval in hours
// (4 or 6), QZSS fit interval the RINEX 3 flag (0/1), Galileo data sources 513 (I/NAV, E5b/E1
// clock; RTKLIB labels I/NAV from E5b as E1-B too), BeiDou iode = AODE and iodc = AODC,
// GLONASS tau_n_s = -TauN. A new ephemeris is one whose (IODE, IODC, toe, toc) differs from the
// last one of that satellite (GLONASS: toe, i.e. tb).
class SfrbxDecoder {
 public:
  SfrbxDecoder();

  // One RXM-SFRBX payload (the UBX payload after the 6-byte header, without checksum).
  // approx_time_gpst: a GPST time near the data (the RAWX epoch) that resolves week numbers
  // (within a few days); GLONASS, whose strings carry only the time of day, needs it within
  // +-12 h. Returns true when the payload completed a new ephemeris or iono/UTC set.
  bool decode(std::span<const std::byte> payload, GnssTime approx_time_gpst);

  // Every distinct ephemeris decoded so far, in decoding order, plus GPS/BDS Klobuchar and the
  // leap seconds (GPS/QZSS page 18 or Galileo word 6).
  const NavData& nav() const { return nav_; }
  // Forgets the collected ephemerides (a daemon drains nav() periodically); per-satellite
  // subframe buffers and the "already seen" state are kept.
  void clear_nav();
  // Back to the state after construction (receiver restart, new file), without reallocating.
  void reset();
  const SfrbxStats& stats() const { return stats_; }
  SfrbxUpdate last_update() const { return last_update_; }

  const KlobucharParams& qzss_iono() const { return nav_.qzss_iono; }
  const UtcParams& gps_utc() const { return gps_utc_; }
  const UtcParams& qzss_utc() const { return qzss_utc_; }
  const UtcParams& galileo_utc() const { return galileo_utc_; }
  const GlonassTimeParams& glonass_time() const { return glonass_time_; }

 private:
  // Subframe buffers of one satellite (bit layouts as on the air, MSB first) and what it emitted.
  struct SatState {
    std::array<std::array<std::uint8_t, 30>, 3> lnav{};  // LNAV subframes 1-3, 24 data bits/word
    std::array<std::array<std::uint8_t, 16>, 7> inav{};  // I/NAV word types 0-6, 128 bits each
    std::array<std::array<std::uint8_t, 38>, 10> bds{};  // D1 subframes 1-3 / D2 sf1 pages 1-10
    std::array<std::array<std::uint8_t, 11>, 5> glo{};   // GLONASS strings 1-5, 85 bits each
    std::uint32_t glo_frame = 0;                         // u-blox superframe/frame of glo[]
    std::uint16_t lnav_have = 0, inav_have = 0, bds_have = 0, glo_have = 0;  // bit masks
    bool has_last = false;
    double last_iode = 0.0, last_iodc = 0.0;
    std::int64_t last_toe_ns = 0, last_toc_ns = 0;
  };

  bool decode_lnav(SatId sat, std::span<const std::byte> words, GnssTime approx);
  bool decode_inav(SatId sat, std::span<const std::byte> words, GnssTime approx);
  bool decode_bds(SatId sat, std::span<const std::byte> words, GnssTime approx);
  bool decode_glonass(SatId sat, int freq_id, std::span<const std::byte> words, GnssTime approx);
  bool emit(SatState& st, const KeplerEphemeris& eph, double toc_s);
  bool set_utc(UtcParams* dst, const UtcParams& src);
  bool set_iono(KlobucharParams* dst, const KlobucharParams& src);
  SfrbxSystemStats& sys_stats(Constellation c) {
    return stats_.system[static_cast<std::size_t>(c)];
  }

  std::vector<SatState> sats_;
  NavData nav_;
  SfrbxStats stats_;
  SfrbxUpdate last_update_ = SfrbxUpdate::kNone;
  UtcParams gps_utc_, qzss_utc_, galileo_utc_;
  GlonassTimeParams glonass_time_;
};

}  // namespace canyon
