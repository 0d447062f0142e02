// Reads a whole file into memory, transparently inflating gzip (.gz) content.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "core/common/result.h"

namespace canyon {

// Where and why inflating a damaged gzip file stopped.
struct GzipDamage {
  enum class Kind : std::uint8_t {
    kTruncated,    // the file ended inside a member (deflate data or trailer missing)
    kDataError,    // invalid deflate data, or a bad header (incl. garbage after a member)
    kCrcMismatch,  // a member inflated to its end but its CRC-32 or length check failed
  };
  Kind kind = Kind::kTruncated;
  std::uint64_t compressed_offset = 0;   // bytes of the file inflate had consumed at the stop
  std::uint64_t compressed_size = 0;     // the file's size
  std::uint64_t uncompressed_bytes = 0;  // bytes delivered: everything inflated before the stop
  std::string zlib_message;              // zlib's own words ("invalid distance too far back")
};
const char* to_string(GzipDamage::Kind kind);  // "truncated", "data error", "crc mismatch"
// "PATH: damaged gzip (truncated: ...) at compressed byte X of Y; N bytes inflated before it".
std::string describe(const std::string& path, const GzipDamage& damage);

struct FileBytes {
  std::string bytes;
  // Set when a gzip file is damaged: `bytes` then holds what inflated before the stop (with a
  // CRC mismatch, the whole member, which is known to differ somewhere from what was written).
  std::optional<GzipDamage> damage;
};

// The file's bytes; gzip content (magic 1f 8b) is decompressed whatever the file name. A damaged
// gzip file is not an Error here: the bytes that inflated come back with `damage` set, so that a
// tool can carry on with them and then report where the file stopped. Error: cannot open/read.
Result<FileBytes> read_file_recovering(const std::string& path);

// As above, but a damaged gzip file is an Error (describe()'s text): for inputs that are useless
// in part (configuration, calibration, truth files).
Result<std::string> read_file(const std::string& path);

}  // namespace canyon
