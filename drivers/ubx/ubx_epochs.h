// RXM-RAWX -> ObsEpoch conversion as RTKLIB 2.4.3 (ublox.c + convbin) does it, and UBX files.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/types.h"
#include "drivers/common/parser_stats.h"
#include "drivers/ubx/ubx_messages.h"
#include "drivers/ubx/ubx_parser.h"

namespace canyon {

// UBX gnssId/svId -> satellite, with RTKLIB's number ranges (GPS 1-32, SBAS 120-158, GAL 1-36,
// BDS 1-63, QZSS 1-10, GLO 1-27, NavIC 1-14). nullopt for GLONASS svId 255 (slot unknown) and
// anything out of range.
std::optional<SatId> ubx_sat_id(std::uint8_t gnss_id, std::uint8_t sv_id);

// UBX gnssId/sigId -> RINEX 3 code ("1C", "2L" ...). RTKLIB 2.4.3's table for the signals it
// knows (GPS L1C/A 1C, L2CL 2L, L2CM 2S; GLO L1OF 1C, L2OF 2C; GAL E1C 1C, E1B 1B, E5bI 7I,
// E5bQ 7Q; BDS B1I 2I, B2I 7I; QZSS L1C/A 1C, L1S 1Z, L2CM 2S, L2CL 2L; SBAS 1C), extended with
// the later u-blox signals RTKLIB 2.4.3 drops (GPS/QZSS L5 I/Q 5I/5Q, GAL E5a I/Q 5I/5Q,
// GAL E6 B/C 6B/6C, BDS B1C pilot/data 1P/1D, B2a pilot/data 5P/5D, B3I 6I, NavIC L5A 5A).
// `combine` gives rtklibexplorer's demo5 (RTKCONV-EX) default instead: one 'X' code per band
// (GPS 2X 5X, GAL 1X 5X 7X, QZSS 1C 2X 5X, BDS B2a 5X).
std::optional<std::array<char, 3>> ubx_signal_code(std::uint8_t gnss_id, std::uint8_t sig_id,
                                                   bool combine = false);

struct RawxConvertOptions {
  // A carrier phase with cpStdev above this index (x 0.004 cycles) is dropped: RTKLIB 2.4.3's
  // CPSTD_VALID is 5; demo5 uses 14 for F9 receivers (MAX_CPSTD_VALID_GEN9).
  int max_cp_stdev = 5;
  // When >= 0, demo5's receiver detection: this limit replaces max_cp_stdev from the RAWX after
  // the first one that carries a sigId > 1 (an F9 receiver); the first such RAWX still uses
  // max_cp_stdev, as demo5 decides the limit before reading the message.
  int max_cp_stdev_f9 = -1;
  // demo5's code merging (see ubx_signal_code).
  bool combine_codes = false;
  // convbin drops an epoch not later than the last written one by at least this (its -tt).
  double epoch_tolerance_s = 0.005;
};

struct RawxConvertCounters {
  std::uint64_t rawx = 0;          // RXM-RAWX messages converted
  std::uint64_t epochs = 0;        // epochs produced
  std::uint64_t week_zero = 0;     // RAWX with week 0 (receiver time unknown): skipped
  std::uint64_t empty = 0;         // RAWX without a usable measurement
  std::uint64_t out_of_order = 0;  // epochs not after the previous one: dropped
  std::uint64_t unknown_satellite = 0;
  std::uint64_t unknown_signal = 0;
  std::uint64_t signals_dropped = 0;  // more than kMaxSignalsPerSat codes for a satellite
};

// Stateful converter (lock time, half-cycle and slip history per satellite signal).
// LLI follows RTKLIB: bit 0 (slip) when lock time is 0 or went back, when the half-cycle
// subtraction flag changed, on the first epoch, and carried to the next valid phase when the
// phase of the slipping epoch was invalid; bit 1 when the half-cycle ambiguity is unresolved.
// BeiDou GEO phases get RTKLIB's +0.5 cycle correction. Absent values are NaN (cn0 0), as RINEX
// blanks: pseudorange without prValid, phase without cpValid / with cpMes = -0.5 / with cpStdev
// above the limit, Doppler exactly 0.
class RawxEpochConverter {
 public:
  explicit RawxEpochConverter(RawxConvertOptions options = {});

  // Converts one RAWX; true when it produced an epoch in *epoch (whose storage is reused).
  bool convert(const UbxRxmRawx& rawx, ObsEpoch* epoch);

  // Starts a new output: the next epoch is a first epoch again (every phase flagged) and slips
  // waiting for a valid phase are dropped; lock-time and half-cycle history are kept. This is
  // what convbin's second pass over a log sees after its obs-type scan pass.
  void restart_output();

  const RawxConvertCounters& counters() const { return counters_; }
  // GLONASS frequency channel per slot (index prn - 1) from RAWX freqId; -128 when unseen.
  const std::array<std::int8_t, 27>& glonass_fcn() const { return glonass_fcn_; }

 private:
  struct SignalState {
    std::array<char, 3> code{};
    double lock_s = 0.0;
    bool half_sub = false;
    bool slip_pending = false;
  };
  struct SatState {
    std::array<SignalState, 8> signals{};
    int n = 0;
  };
  SignalState* state_for(const SatId& sat, const std::array<char, 3>& code);

  RawxConvertOptions options_;
  RawxConvertCounters counters_;
  std::vector<SatState> sats_;  // by SatId::index(), allocated once
  std::array<std::int8_t, 27> glonass_fcn_;
  bool have_last_ = false;
  bool f9_seen_ = false;
  GnssTime last_t_;
};

// Everything canyon takes from a UBX log.
// When the log's receiver had a piece of navigation data: `epochs` RXM-RAWX epochs had been
// decoded before it (it arrived after epoch `epochs` - 1, and a daemon reading the stream has it
// for that epoch).
struct UbxNavArrival {
  std::size_t epochs = 0;
  enum class Kind : std::uint8_t { kKepler, kGlonass, kIono } kind = Kind::kKepler;
  std::size_t index = 0;                          // into nav.kepler / nav.glonass
  KlobucharParams gps_iono, bds_iono, qzss_iono;  // kIono: the sets as decoded so far
};

struct UbxFileData {
  std::vector<ObsEpoch> epochs;
  NavData nav;                              // from RXM-SFRBX, when built with the SFRBX decoder
  std::vector<UbxNavArrival> nav_arrivals;  // every nav update, in stream order
  bool nav_decoded = false;                 // false: this build has no drivers/ubx/sfrbx.h decoder
  std::uint64_t nav_updates = 0;  // SFRBX payloads that completed an ephemeris or iono/UTC set
  ParserStats stats;
  UbxFramerCounters framing;
  RawxConvertCounters conversion;
  std::uint64_t invalid = 0;  // frames with inconsistent contents
  // Frames per message type: "RXM-RAWX", ... and "UBX-0x27-0x00" for unnamed types; "NMEA" and
  // "RTCM3" for the pass-through frames.
  std::map<std::string, std::uint64_t> message_counts;
  std::array<std::int8_t, 27> glonass_fcn{};  // as RawxEpochConverter::glonass_fcn()
};

// Decodes a whole UBX log (gzip inflated): RAWX -> epochs, SFRBX -> nav. An Error when the file
// cannot be read or holds no valid UBX frame at all; damaged data inside is counted, not fatal.
Result<UbxFileData> read_ubx_file(const std::string& path, const RawxConvertOptions& options = {});
Result<UbxFileData> decode_ubx_bytes(std::span<const std::byte> bytes, const std::string& name,
                                     const RawxConvertOptions& options = {});

}  // namespace canyon
