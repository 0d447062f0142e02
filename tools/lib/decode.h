// `canyon decode` back ends: one JSON object per decoded message, per protocol.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "drivers/common/parser_stats.h"
#include "drivers/io/file_reader.h"

namespace canyon {

// A decode run's parser counters and, for a damaged .gz input, where inflating it stopped: the
// messages in the bytes before the damage are printed all the same (an Error is returned only
// when nothing could be read).
struct DecodeReport : ParserStats {
  std::optional<GzipDamage> input_damage;
};

// Each reads the whole file (gzip inflated; pcap for velodyne), prints every decoded message as
// one JSON object per line to `out` — its name in "type", its fields under their protocol names —
// and returns the parser's counters (the caller prints them to stderr).
Result<DecodeReport> decode_ubx_json(const std::string& path, std::FILE* out);
Result<DecodeReport> decode_rtcm3_json(const std::string& path, std::FILE* out);
Result<DecodeReport> decode_velodyne_json(const std::string& path, std::FILE* out);
Result<DecodeReport> decode_xsens_json(const std::string& path, std::FILE* out);
Result<DecodeReport> decode_nmea_json(const std::string& path, std::FILE* out);

// What to print (`canyon decode --count/--type`).
struct DecodeOptions {
  std::uint64_t max_messages = 0;  // stop after this many printed lines; 0 = no limit
  std::vector<std::string> types;  // print only these "type" values; empty = every type
};
Result<DecodeReport> decode_ubx_json(const std::string& path, std::FILE* out,
                                     const DecodeOptions& options);
Result<DecodeReport> decode_rtcm3_json(const std::string& path, std::FILE* out,
                                       const DecodeOptions& options);
Result<DecodeReport> decode_velodyne_json(const std::string& path, std::FILE* out,
                                          const DecodeOptions& options);
Result<DecodeReport> decode_xsens_json(const std::string& path, std::FILE* out,
                                       const DecodeOptions& options);
Result<DecodeReport> decode_nmea_json(const std::string& path, std::FILE* out,
                                      const DecodeOptions& options);

// What a file holds, judged from its content (not its name).
enum class StreamFormat : std::uint8_t {
  kUnknown,
  kUbx,       // u-blox UBX frames (NMEA / RTCM3 may be interleaved)
  kRtcm3,     // RTCM 3 frames
  kXsens,     // Xbus frames
  kNmea,      // NMEA 0183 sentences only
  kPcap,      // libpcap / pcapng capture (Velodyne packets)
  kRinexObs,  // RINEX observation file
  kRinexNav,  // RINEX navigation file
};
// "ubx", "rtcm3", "xsens", "nmea", "pcap", "rinex-obs", "rinex-nav", "unknown".
const char* to_string(StreamFormat format);
// Classifies the first bytes of a stream (inflated; 1 MiB is plenty): capture and RINEX headers
// by their magic/label, byte streams by which protocol's checksum-valid frames cover the most
// bytes. A UBX log dominated by interleaved NMEA text is still kUbx (its decoder prints both).
StreamFormat detect_stream_format(std::span<const std::byte> head);

}  // namespace canyon
