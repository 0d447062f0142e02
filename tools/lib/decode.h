// `canyon decode` back ends: one JSON object per decoded message, per protocol.
#pragma once

#include <cstdio>
#include <string>

#include "core/common/result.h"
#include "drivers/common/parser_stats.h"

namespace canyon {

// Each reads the whole file (gzip inflated; pcap for velodyne), prints every decoded message as
// one JSON object per line to `out` — its name in "type", its fields under their protocol names —
// and returns the parser's counters (the caller prints them to stderr).
Result<ParserStats> decode_ubx_json(const std::string& path, std::FILE* out);
Result<ParserStats> decode_rtcm3_json(const std::string& path, std::FILE* out);
Result<ParserStats> decode_velodyne_json(const std::string& path, std::FILE* out);
Result<ParserStats> decode_xsens_json(const std::string& path, std::FILE* out);
Result<ParserStats> decode_nmea_json(const std::string& path, std::FILE* out);

}  // namespace canyon
