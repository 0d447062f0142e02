// `canyon decode FILE [--format F]`: one JSON object per message on stdout, counters on stderr.
#include "tools/canyon/decode_cmd.h"

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "drivers/io/file_reader.h"
#include "tools/lib/decode.h"

namespace canyon {
namespace {

// Exit status when a damaged .gz input was decoded up to the damage (1: nothing decoded).
constexpr int kExitDamagedInput = 3;

struct DecodeArgs {
  std::string path;
  std::string format;  // empty: from the content
  DecodeOptions options;
  bool quiet = false;
};

using DecodeFn = Result<DecodeReport> (*)(const std::string&, std::FILE*, const DecodeOptions&);

DecodeFn decoder_for(const std::string& format) {
  if (format == "ubx") return &decode_ubx_json;
  if (format == "rtcm3") return &decode_rtcm3_json;
  if (format == "velodyne") return &decode_velodyne_json;
  if (format == "xsens") return &decode_xsens_json;
  if (format == "nmea") return &decode_nmea_json;
  return nullptr;
}

// The --format name for what the content looks like; empty with a reason in *why otherwise.
std::string format_from_content(const std::string& path, std::string* why) {
  // A damaged .gz is judged by what inflated; the decode reports the damage.
  Result<FileBytes> file = read_file_recovering(path);
  if (!file.ok()) {
    *why = file.error().message;
    return {};
  }
  const std::string& bytes = file->bytes;
  // The first MiB decides; a protocol that has no frame in it is not what the file holds.
  const std::size_t n = std::min<std::size_t>(bytes.size(), std::size_t{1} << 20);
  const StreamFormat f = detect_stream_format(std::as_bytes(std::span(bytes.data(), n)));
  switch (f) {
    case StreamFormat::kUbx:
    case StreamFormat::kRtcm3:
    case StreamFormat::kXsens:
    case StreamFormat::kNmea:
      return to_string(f);
    case StreamFormat::kPcap:
      return "velodyne";
    case StreamFormat::kRinexObs:
    case StreamFormat::kRinexNav:
      *why = path + " is a RINEX file (" + to_string(f) + "), not a raw receiver stream";
      return {};
    case StreamFormat::kUnknown:
      break;
  }
  *why = path + ": no UBX, RTCM3, Xbus or NMEA frame with a valid checksum and no pcap header" +
         " in the first " + std::to_string(n) + " bytes; give --format";
  if (file->damage) *why += " (" + describe(path, *file->damage) + ")";
  return {};
}

int run_decode(const DecodeArgs& a) {
  std::string format = a.format;
  if (format.empty()) {
    std::string why;
    format = format_from_content(a.path, &why);
    if (format.empty()) {
      std::fprintf(stderr, "canyon decode: %s\n", why.c_str());
      return 2;
    }
  }
  const DecodeFn decode = decoder_for(format);
  // Output is line after line of JSON: a large buffer keeps write() calls few.
  static char buffer[1 << 16];
  std::setvbuf(stdout, buffer, _IOFBF, sizeof(buffer));
  const Result<DecodeReport> stats = decode(a.path, stdout, a.options);
  std::fflush(stdout);
  if (!stats.ok()) {
    std::fprintf(stderr, "canyon decode: %s\n", stats.error().message.c_str());
    return 1;
  }
  if (!a.quiet) {
    const DecodeReport& s = *stats;
    std::fprintf(stderr,
                 "canyon decode: %s %s: %" PRIu64 " bytes, %" PRIu64 " frames, %" PRIu64
                 " decoded, %" PRIu64 " bad checksum, %" PRIu64 " short payload, %" PRIu64
                 " unknown, %" PRIu64 " resyncs (%" PRIu64 " bytes skipped), %" PRIu64
                 " oversize\n",
                 format.c_str(), a.path.c_str(), s.bytes, s.frames, s.decoded, s.bad_checksum,
                 s.short_payload, s.unknown, s.resyncs, s.skipped_bytes, s.oversize);
  }
  if (stats->input_damage) {
    // Printed even with --quiet: the output is incomplete, and the exit status says so too.
    std::fprintf(stderr, "canyon decode: error: %s; the output covers those bytes only\n",
                 describe(a.path, *stats->input_damage).c_str());
    return kExitDamagedInput;
  }
  return 0;
}

}  // namespace

void add_decode_command(CLI::App& app) {
  auto args = std::make_shared<DecodeArgs>();
  CLI::App* cmd = app.add_subcommand(
      "decode", "Print every message of a recorded stream as one JSON object per line");
  cmd->add_option("file", args->path,
                  "Recorded stream (.gz accepted; a damaged .gz is decoded up to the damage, "
                  "then exit status 3; pcap for velodyne)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--format", args->format,
                  "ubx, rtcm3, velodyne, xsens or nmea (default: from "
                  "the file's content)")
      ->check(CLI::IsMember({"ubx", "rtcm3", "velodyne", "xsens", "nmea"}));
  cmd->add_option("--count", args->options.max_messages, "Stop after this many printed messages");
  cmd->add_option("--type", args->options.types,
                  "Print only messages of this type (repeatable), e.g. RXM-RAWX, RTCM3-1077, GGA");
  cmd->add_flag("--quiet", args->quiet, "No parser counters on stderr");
  cmd->callback([args] {
    const int rc = run_decode(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
