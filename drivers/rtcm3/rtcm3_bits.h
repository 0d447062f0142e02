// Bit-field access for RTCM 3 payloads (big-endian, MSB first) and the CRC-24Q checksum.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace canyon::rtcm3 {

// CRC-24Q (polynomial 0x1864CFB, initial value 0) over `data`, as RTCM 10403.3 section 4.2.
std::uint32_t crc24q(std::span<const std::uint8_t> data);

// Reads unsigned/two's-complement/sign-magnitude fields at increasing bit positions. Reads past
// the end yield zero bits and set overrun(), so a decoder checks the length once at the end
// (and before, where a length decides a loop count).
class BitReader {
 public:
  explicit BitReader(std::span<const std::uint8_t> bytes, std::size_t start_bit = 0)
      : bytes_(bytes), pos_(start_bit) {}

  std::uint64_t u(int len) {
    std::uint64_t v = 0;
    while (len > 0) {
      const std::size_t byte = pos_ >> 3;
      const int offset = static_cast<int>(pos_ & 7);
      const int take = len < 8 - offset ? len : 8 - offset;
      std::uint64_t bits = 0;
      if (byte < bytes_.size()) {
        bits = (static_cast<unsigned>(bytes_[byte]) >> (8 - offset - take)) & ((1u << take) - 1u);
      } else {
        overrun_ = true;
      }
      v = (v << take) | bits;
      pos_ += static_cast<std::size_t>(take);
      len -= take;
    }
    return v;
  }
  // Two's complement.
  std::int64_t s(int len) {
    const std::uint64_t v = u(len);
    if (len == 0) return 0;
    const std::uint64_t sign = std::uint64_t{1} << (len - 1);
    return static_cast<std::int64_t>(v ^ sign) - static_cast<std::int64_t>(sign);
  }
  // Sign-magnitude (GLONASS fields): the first bit is the sign.
  std::int64_t sm(int len) {
    const bool negative = u(1) != 0;
    const auto magnitude = static_cast<std::int64_t>(u(len - 1));
    return negative ? -magnitude : magnitude;
  }
  bool flag() { return u(1) != 0; }
  void skip(int len) { pos_ += static_cast<std::size_t>(len); }

  std::size_t pos() const { return pos_; }
  std::size_t bits_left() const {
    const std::size_t total = bytes_.size() * 8;
    return pos_ < total ? total - pos_ : 0;
  }
  bool overrun() const { return overrun_ || pos_ > bytes_.size() * 8; }

 private:
  std::span<const std::uint8_t> bytes_;
  std::size_t pos_;
  bool overrun_ = false;
};

}  // namespace canyon::rtcm3
