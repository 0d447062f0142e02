// RTCM 3 framer helpers and the CRC-24Q checksum.
#include "drivers/rtcm3/rtcm3_framer.h"

#include <algorithm>
#include <cstring>

#include "drivers/rtcm3/rtcm3_bits.h"

namespace canyon::rtcm3 {

namespace {

constexpr std::uint32_t kPoly = 0x1864CFBu;  // x^24 + ... (CRC-24Q, RTCM 10403.3 §4)
constexpr std::uint32_t kMask = 0xFFFFFFu;

// Table for CRC-24Q, built at compile time.
constexpr std::array<std::uint32_t, 256> make_crc_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i << 16;
    for (int k = 0; k < 8; ++k) {
      c <<= 1;
      if (c & 0x1000000u) c ^= kPoly;
    }
    t[i] = c & kMask;
  }
  return t;
}
constexpr std::array<std::uint32_t, 256> kCrcTable = make_crc_table();

// a * b mod the CRC polynomial (carry-less, both of degree < 24): the product without
// branches, then its 23 high bits folded back a byte at a time with the CRC table, which holds
// i * x^24 mod the polynomial for every byte i.
constexpr std::uint32_t mul_mod(std::uint32_t a, std::uint32_t b) {
  std::uint64_t p = 0;
  for (int i = 0; i < 24; ++i) {
    p ^= (static_cast<std::uint64_t>(b) << i) & (0 - static_cast<std::uint64_t>((a >> i) & 1u));
  }
  p = (p & 0xFFFFFFFFFFull) ^ (static_cast<std::uint64_t>(kCrcTable[p >> 40]) << 16);
  p = (p & 0xFFFFFFFFull) ^ (static_cast<std::uint64_t>(kCrcTable[p >> 32]) << 8);
  return static_cast<std::uint32_t>((p & kMask) ^ kCrcTable[p >> 24]);
}

// kShift[m] = x^(8m) mod the polynomial, for every span length a frame can have.
constexpr std::array<std::uint32_t, kMaxFrame + 1> make_shift_table() {
  std::array<std::uint32_t, kMaxFrame + 1> t{};
  t[0] = 1;
  for (std::size_t m = 1; m <= kMaxFrame; ++m) t[m] = mul_mod(t[m - 1], 0x100u);
  return t;
}
constexpr std::array<std::uint32_t, kMaxFrame + 1> kShift = make_shift_table();

}  // namespace

std::uint32_t crc24q_step(std::uint32_t crc, std::uint8_t byte) {
  return ((crc << 8) & kMask) ^ kCrcTable[((crc >> 16) ^ byte) & 0xFFu];
}

std::uint32_t crc24q(std::span<const std::uint8_t> data) {
  std::uint32_t crc = 0;
  for (std::uint8_t b : data) crc = crc24q_step(crc, b);
  return crc;
}

std::uint32_t crc24q_of_span(std::uint32_t before, std::uint32_t after, std::size_t m) {
  return (after ^ mul_mod(before, kShift[m])) & kMask;
}

std::size_t Framer::append(std::span<const std::byte> data) {
  if (tail_ == kCapacity || (head_ > 0 && kCapacity - tail_ < data.size())) {
    // Move the undecided candidate (< kMaxFrame bytes) and its CRC states to the front.
    const std::size_t held = tail_ - head_;
    std::memmove(buf_.data(), buf_.data() + head_, held);
    std::memmove(crc_before_.data(), crc_before_.data() + head_,
                 (held + 1) * sizeof(crc_before_[0]));
    head_ = 0;
    tail_ = held;
  }
  const std::size_t k = std::min(data.size(), kCapacity - tail_);
  std::uint32_t crc = crc_before_[tail_];
  for (std::size_t i = 0; i < k; ++i) {
    const auto b = static_cast<std::uint8_t>(data[i]);
    buf_[tail_ + i] = b;
    crc = crc24q_step(crc, b);
    crc_before_[tail_ + i + 1] = crc;
  }
  tail_ += k;
  work_.crc_bytes += k;
  return k;
}

void Framer::drop(std::size_t k) {
  if (!in_garbage_) {
    ++stats_.resyncs;
    in_garbage_ = true;
  }
  stats_.skipped_bytes += k;
  head_ += k;
}

}  // namespace canyon::rtcm3
