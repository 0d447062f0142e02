// Whole-file reader with gzip support (zlib) that keeps what inflates before any damage.
#include "drivers/io/file_reader.h"

#include <sys/stat.h>
#include <zlib.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string_view>

namespace canyon {
namespace {

// zlib reports a failed gzip trailer check with these messages (inflate.c) and no other code.
bool is_check_failure(const char* msg) {
  if (msg == nullptr) return false;
  const std::string_view m(msg);
  return m == "incorrect data check" || m == "incorrect length check";
}

// Inflates every gzip member of *raw into *out; the damage, if any, where it stopped. (`raw` is
// not const because zlib before 1.2.9 takes next_in as a mutable pointer.)
std::optional<GzipDamage> inflate_gzip(std::string* raw_in, std::string* out) {
  std::string& raw = *raw_in;
  GzipDamage damage;
  damage.compressed_size = raw.size();
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) {
    damage.kind = GzipDamage::Kind::kDataError;
    damage.zlib_message = "zlib init failed";
    return damage;
  }
  out->resize(raw.size() * 4 + 1024);
  zs.next_in = reinterpret_cast<Bytef*>(raw.data());
  zs.avail_in = static_cast<uInt>(raw.size());
  std::optional<GzipDamage> result;
  for (;;) {
    if (zs.total_out >= out->size()) out->resize(out->size() * 2);
    zs.next_out = reinterpret_cast<Bytef*>(out->data() + zs.total_out);
    zs.avail_out = static_cast<uInt>(out->size() - zs.total_out);
    const int rc = inflate(&zs, Z_NO_FLUSH);
    if (rc == Z_STREAM_END) {
      if (zs.avail_in == 0) break;
      // Concatenated gzip members: continue with the next one (total_in/out keep counting).
      const uLong in = zs.total_in, produced = zs.total_out;
      if (inflateReset(&zs) != Z_OK) break;
      zs.total_in = in;
      zs.total_out = produced;
      continue;
    }
    if (rc == Z_OK) continue;  // output space full or input still buffered: go on
    const bool input_done = zs.avail_in == 0;
    if (rc == Z_BUF_ERROR && input_done) {
      result = damage;
      result->kind = GzipDamage::Kind::kTruncated;
      result->zlib_message = "unexpected end of file";
    } else {
      result = damage;
      result->kind =
          is_check_failure(zs.msg) ? GzipDamage::Kind::kCrcMismatch : GzipDamage::Kind::kDataError;
      result->zlib_message = zs.msg != nullptr ? zs.msg : "inflate error " + std::to_string(rc);
    }
    break;
  }
  out->resize(zs.total_out);
  if (result) {
    result->compressed_offset = raw.size() - zs.avail_in;
    result->uncompressed_bytes = zs.total_out;
  }
  inflateEnd(&zs);
  return result;
}

}  // namespace

const char* to_string(GzipDamage::Kind kind) {
  switch (kind) {
    case GzipDamage::Kind::kTruncated:
      return "truncated";
    case GzipDamage::Kind::kDataError:
      return "data error";
    case GzipDamage::Kind::kCrcMismatch:
      return "crc mismatch";
  }
  return "?";
}

std::string describe(const std::string& path, const GzipDamage& d) {
  return path + ": damaged gzip (" + to_string(d.kind) + ": " + d.zlib_message +
         ") at compressed byte " + std::to_string(d.compressed_offset) + " of " +
         std::to_string(d.compressed_size) + "; " + std::to_string(d.uncompressed_bytes) +
         " bytes inflated before it" +
         (d.kind == GzipDamage::Kind::kCrcMismatch ? " (some of them wrong)" : "");
}

Result<FileBytes> read_file_recovering(const std::string& path) {
  // stdio with the size known up front: one allocation and one read, where a stringstream
  // copy costs a tenth of a whole `canyon solve` on a 2 MB observation file.
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return Error{path + ": cannot open: " + std::strerror(errno)};
  std::string raw;
  struct stat st {};
  if (::fstat(::fileno(f), &st) == 0 && S_ISREG(st.st_mode)) {
    raw.resize(static_cast<std::size_t>(st.st_size));
    raw.resize(std::fread(raw.data(), 1, raw.size(), f));
  }
  // Pipes, FIFOs and files that grew while being read: read on until the end.
  char chunk[65536];
  for (std::size_t got; (got = std::fread(chunk, 1, sizeof chunk, f)) > 0;) raw.append(chunk, got);
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return Error{path + ": read error"};
  FileBytes file;
  if (raw.size() < 2 || static_cast<unsigned char>(raw[0]) != 0x1f ||
      static_cast<unsigned char>(raw[1]) != 0x8b) {
    file.bytes = std::move(raw);
    return file;
  }
  file.damage = inflate_gzip(&raw, &file.bytes);
  return file;
}

Result<std::string> read_file(const std::string& path) {
  Result<FileBytes> file = read_file_recovering(path);
  if (!file.ok()) return file.error();
  if (file->damage) return Error{describe(path, *file->damage)};
  return std::move(file->bytes);
}

}  // namespace canyon
