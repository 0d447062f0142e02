// HTTP/1.1 chunked transfer decoding (RFC 9112 section 7.1) for NTRIP v2 streams.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

namespace canyon::rtcm3 {

// Incremental: feed whatever arrived, get the de-chunked body bytes. Chunk extensions and
// trailers are skipped. A malformed size line puts the decoder in an error state for good (the
// caller drops the connection).
class ChunkedDecoder {
 public:
  // Decodes `in` into `out` (out.size() >= in.size() always suffices); returns bytes written.
  std::size_t decode(std::span<const std::byte> in, std::span<std::byte> out);
  bool failed() const { return state_ == State::kError; }
  bool finished() const { return state_ == State::kDone; }  // the zero-size last chunk was read
  const std::string& error() const { return error_; }
  void reset() { *this = ChunkedDecoder{}; }

 private:
  enum class State : std::uint8_t {
    kSize,
    kExtension,
    kSizeLf,
    kData,
    kDataCr,
    kDataLf,
    kTrailer,
    kTrailerLf,
    kDone,
    kError
  };
  void fail(std::string why) {
    state_ = State::kError;
    error_ = std::move(why);
  }
  State state_ = State::kSize;
  std::uint64_t remaining_ = 0;
  int size_digits_ = 0;
  bool trailer_line_empty_ = true;
  std::string error_;
};

}  // namespace canyon::rtcm3
