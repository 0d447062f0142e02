// Plumbing shared by the `canyon decode` back ends: file in, parser fed, filtered JSON lines out.
#pragma once

// Header-only on purpose: the nmea/xsens back-end tests compile one decode_<fmt>.cc against
// their driver alone (tests/CMakeLists.txt), so the helper must not need canyon_tools_lib.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <span>
#include <string>
#include <string_view>

#include "core/common/result.h"
#include "drivers/common/json_line.h"
#include "drivers/common/parser_stats.h"
#include "drivers/io/file_reader.h"
#include "tools/lib/decode.h"

namespace canyon {

// Writes one JSON object per line, applying DecodeOptions. Sinks ask start() first, so a line
// the filter rejects is never built.
class JsonLineWriter {
 public:
  JsonLineWriter(std::FILE* out, const DecodeOptions& options) : out_(out), options_(options) {}

  // Begins a line of this type in *j; false when the type is filtered out or --count reached.
  bool start(std::string_view type, JsonLine* j) const {
    if (done() || !wanted(type)) return false;
    j->field("type", type);
    return true;
  }
  void emit(const JsonLine& j) {
    const std::string s = j.str();
    std::fwrite(s.data(), 1, s.size(), out_);
    std::fputc('\n', out_);
    ++written_;
  }
  bool done() const { return options_.max_messages != 0 && written_ >= options_.max_messages; }
  std::uint64_t written() const { return written_; }

 private:
  bool wanted(std::string_view type) const {
    return options_.types.empty() ||
           std::find(options_.types.begin(), options_.types.end(), type) != options_.types.end();
  }

  std::FILE* out_;
  const DecodeOptions& options_;
  std::uint64_t written_ = 0;
};

// Reads `path` (gzip inflated) and feeds it to `parser` in chunks until the end or until the
// writer has printed --count lines; calls finish() at the end when the parser has one. A damaged
// .gz feeds what inflated before the damage and reports where it stopped in input_damage.
template <typename Parser>
Result<DecodeReport> feed_file(const std::string& path, Parser& parser,
                               const JsonLineWriter& writer) {
  Result<FileBytes> file = read_file_recovering(path);
  if (!file.ok()) return file.error();
  const std::string& bytes = file->bytes;
  const std::span<const std::byte> all = std::as_bytes(std::span(bytes.data(), bytes.size()));
  // Chunks only so that --count can stop early; the parsers frame across feed() calls.
  constexpr std::size_t kChunkBytes = 64 * 1024;
  for (std::size_t i = 0; i < all.size() && !writer.done(); i += kChunkBytes) {
    parser.feed(all.subspan(i, std::min(kChunkBytes, all.size() - i)));
  }
  if constexpr (requires { parser.finish(); }) {
    if (!writer.done()) parser.finish();
  }
  DecodeReport report;
  static_cast<ParserStats&>(report) = parser.stats();
  report.input_damage = file->damage;
  return report;
}

}  // namespace canyon
