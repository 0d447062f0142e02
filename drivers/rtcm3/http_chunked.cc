// Chunked transfer-coding state machine.
#include "drivers/rtcm3/http_chunked.h"

#include <algorithm>
#include <cstring>

namespace canyon::rtcm3 {

namespace {
int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}
// A chunk larger than this is not an NTRIP stream (and would overflow the size arithmetic).
constexpr int kMaxSizeDigits = 8;
}  // namespace

std::size_t ChunkedDecoder::decode(std::span<const std::byte> in, std::span<std::byte> out) {
  std::size_t n_out = 0;
  std::size_t i = 0;
  while (i < in.size()) {
    const char c = static_cast<char>(in[i]);
    switch (state_) {
      case State::kSize: {
        const int v = hex_value(c);
        if (v >= 0) {
          if (++size_digits_ > kMaxSizeDigits) {
            fail("chunk size with more than 8 hex digits");
            return n_out;
          }
          remaining_ = remaining_ * 16 + static_cast<std::uint64_t>(v);
        } else if (size_digits_ > 0 && (c == ';' || c == ' ' || c == '\t')) {
          state_ = State::kExtension;
        } else if (size_digits_ > 0 && c == '\r') {
          state_ = State::kSizeLf;
        } else if (size_digits_ > 0 && c == '\n') {
          state_ = remaining_ == 0 ? State::kTrailer : State::kData;
        } else {
          fail("malformed chunk size line");
          return n_out;
        }
        ++i;
        break;
      }
      case State::kExtension:
        if (c == '\n') state_ = remaining_ == 0 ? State::kTrailer : State::kData;
        ++i;
        break;
      case State::kSizeLf:
        if (c != '\n') {
          fail("chunk size line without LF");
          return n_out;
        }
        state_ = remaining_ == 0 ? State::kTrailer : State::kData;
        ++i;
        break;
      case State::kData: {
        const std::size_t take =
            static_cast<std::size_t>(std::min<std::uint64_t>(remaining_, in.size() - i));
        const std::size_t room = out.size() - n_out;
        const std::size_t k = std::min(take, room);
        std::memcpy(out.data() + n_out, in.data() + i, k);
        n_out += k;
        i += k;
        remaining_ -= k;
        if (remaining_ == 0) state_ = State::kDataCr;
        if (k < take) return n_out;  // caller's buffer is full (cannot happen with out >= in)
        break;
      }
      case State::kDataCr:
        if (c == '\r') {
          state_ = State::kDataLf;
        } else if (c == '\n') {
          state_ = State::kSize;
          size_digits_ = 0;
        } else {
          fail("chunk data not followed by CRLF");
          return n_out;
        }
        ++i;
        break;
      case State::kDataLf:
        if (c != '\n') {
          fail("chunk data not followed by CRLF");
          return n_out;
        }
        state_ = State::kSize;
        size_digits_ = 0;
        remaining_ = 0;
        ++i;
        break;
      case State::kTrailer:
        // Trailer fields end with an empty line.
        if (c == '\r') {
          ++i;
          break;
        }
        if (c == '\n') {
          if (trailer_line_empty_) {
            state_ = State::kDone;
          }
          trailer_line_empty_ = true;
        } else {
          trailer_line_empty_ = false;
        }
        ++i;
        break;
      case State::kTrailerLf:
      case State::kDone:
      case State::kError:
        return n_out;
    }
  }
  return n_out;
}

}  // namespace canyon::rtcm3
