// RTCM 3 framer helpers and the CRC-24Q checksum.
#include "drivers/rtcm3/rtcm3_framer.h"

#include <cstring>

#include "drivers/rtcm3/rtcm3_bits.h"

namespace canyon::rtcm3 {

namespace {

// Table for CRC-24Q, polynomial 0x1864CFB, built at compile time.
constexpr std::array<std::uint32_t, 256> make_crc_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i << 16;
    for (int k = 0; k < 8; ++k) {
      c <<= 1;
      if (c & 0x1000000u) c ^= 0x1864CFBu;
    }
    t[i] = c & 0xFFFFFFu;
  }
  return t;
}
constexpr std::array<std::uint32_t, 256> kCrcTable = make_crc_table();

}  // namespace

std::uint32_t crc24q(std::span<const std::uint8_t> data) {
  std::uint32_t crc = 0;
  for (std::uint8_t b : data) {
    crc = ((crc << 8) & 0xFFFFFFu) ^ kCrcTable[((crc >> 16) ^ b) & 0xFFu];
  }
  return crc;
}

std::uint32_t Framer::frame_crc(std::size_t n) const {
  return crc24q(std::span<const std::uint8_t>(buf_.data(), n));
}

void Framer::drop(std::size_t k) {
  if (!in_garbage_) {
    ++stats_.resyncs;
    in_garbage_ = true;
  }
  stats_.skipped_bytes += k;
  n_ -= k;
  std::memmove(buf_.data(), buf_.data() + k, n_);
}

void Framer::consume(std::size_t k) {
  in_garbage_ = false;
  n_ -= k;
  std::memmove(buf_.data(), buf_.data() + k, n_);
}

}  // namespace canyon::rtcm3
