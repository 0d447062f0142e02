// RTCM 3 transport-layer framing: 0xD3 preamble, 6 reserved bits, 10-bit length, CRC-24Q.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "drivers/common/parser_stats.h"

namespace canyon::rtcm3 {

inline constexpr std::uint8_t kPreamble = 0xD3;
inline constexpr std::size_t kMaxPayload = 1023;
inline constexpr std::size_t kMaxFrame = 3 + kMaxPayload + 3;

// Byte-at-a-time framer (gpsd packet.c style): no decoding, no I/O. A frame whose CRC fails is
// not thrown away whole: the search for the next preamble restarts one byte after the rejected
// one, so a real frame hidden inside garbage that looked like a header is still found.
class Framer {
 public:
  // Feeds bytes; calls on_frame(std::span<const std::uint8_t> payload) for each valid frame.
  // `payload` (the message bytes without header and CRC) is valid during the call only.
  template <typename OnFrame>
  void feed(std::span<const std::byte> data, OnFrame&& on_frame) {
    stats_.bytes += data.size();
    for (std::byte b : data) push(static_cast<std::uint8_t>(b), on_frame);
  }

  const ParserStats& stats() const { return stats_; }
  ParserStats& stats() { return stats_; }
  // Bytes held for an unfinished frame (a truncated last frame at end of input).
  std::size_t pending() const { return n_; }

 private:
  template <typename OnFrame>
  void push(std::uint8_t byte, OnFrame& on_frame) {
    buf_[n_++] = byte;
    // Re-examine the buffer until it holds a consistent prefix of a possible frame.
    while (n_ > 0) {
      if (buf_[0] != kPreamble) {
        drop(1);
        continue;
      }
      if (n_ < 3) return;
      if ((buf_[1] & 0xFC) != 0) {  // reserved bits must be zero: not a frame start
        drop(1);
        continue;
      }
      const std::size_t len = (static_cast<std::size_t>(buf_[1] & 0x03) << 8) | buf_[2];
      const std::size_t total = 3 + len + 3;
      if (n_ < total) return;
      const std::uint32_t crc = (static_cast<std::uint32_t>(buf_[3 + len]) << 16) |
                                (static_cast<std::uint32_t>(buf_[4 + len]) << 8) | buf_[5 + len];
      if (crc != frame_crc(3 + len)) {
        ++stats_.bad_checksum;
        drop(1);
        continue;
      }
      if (len < 2) {
        // A valid frame too short to carry a message number (a keep-alive filler).
        ++stats_.frames;
        ++stats_.short_payload;
      } else {
        ++stats_.frames;
        on_frame(std::span<const std::uint8_t>(buf_.data() + 3, len));
      }
      consume(total);
    }
  }
  std::uint32_t frame_crc(std::size_t n) const;
  // Discards `k` leading bytes as garbage (counted), keeping the rest for re-examination.
  void drop(std::size_t k);
  // Removes a framed frame.
  void consume(std::size_t k);

  std::array<std::uint8_t, kMaxFrame> buf_{};
  std::size_t n_ = 0;
  bool in_garbage_ = false;
  ParserStats stats_;
};

}  // namespace canyon::rtcm3
