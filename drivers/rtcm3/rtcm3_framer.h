// RTCM 3 transport-layer framing: 0xD3 preamble, 6 reserved bits, 10-bit length, CRC-24Q.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>

#include "drivers/common/parser_stats.h"

namespace canyon::rtcm3 {

inline constexpr std::uint8_t kPreamble = 0xD3;
inline constexpr std::size_t kMaxPayload = 1023;
inline constexpr std::size_t kMaxFrame = 3 + kMaxPayload + 3;

// One step of CRC-24Q (polynomial 0x1864CFB, initial value 0, no reflection) over `byte`.
std::uint32_t crc24q_step(std::uint32_t crc, std::uint8_t byte);
// The CRC-24Q of `m` bytes whose running CRC was `before` at their first byte and is `after`
// past their last one. CRC-24Q is linear, so crc(A || B) = crc(A) * x^(8|B|) + crc(B) mod the
// polynomial: crc(B) = after + before * x^(8m). O(1) in m (m <= kMaxFrame).
std::uint32_t crc24q_of_span(std::uint32_t before, std::uint32_t after, std::size_t m);

// How much work the framer did: the machine-independent measure of its scan cost.
struct FramerWork {
  std::uint64_t crc_bytes = 0;   // bytes passed through the CRC-24Q table
  std::uint64_t crc_checks = 0;  // complete candidate frames whose CRC was compared
  std::uint64_t candidates = 0;  // preamble positions whose header was examined
};

// Byte-stream framer (gpsd packet.c style): no decoding, no I/O, no allocation. A frame whose
// CRC fails is not thrown away whole: the search for the next preamble restarts one byte after
// the rejected one, so a real frame hidden inside garbage that looked like a header is still
// found. That search is linear in the input: every byte goes through the CRC table once, as it
// arrives, and the running CRC before each held byte is kept, so a candidate's CRC comes from
// two of those values in O(1) (crc24q_of_span) instead of a pass over up to 1029 bytes per
// preamble candidate, and the bytes between candidates are skipped with memchr.
class Framer {
 public:
  // Feeds bytes; calls on_frame(std::span<const std::uint8_t> payload) for each valid frame.
  // `payload` (the message bytes without header and CRC) is valid during the call only.
  template <typename OnFrame>
  void feed(std::span<const std::byte> data, OnFrame&& on_frame) {
    stats_.bytes += data.size();
    while (!data.empty()) {
      const std::size_t k = append(data);
      data = data.subspan(k);
      scan(on_frame);
    }
  }

  const ParserStats& stats() const { return stats_; }
  ParserStats& stats() { return stats_; }
  const FramerWork& work() const { return work_; }
  // Bytes held for an unfinished frame (a truncated last frame at end of input).
  std::size_t pending() const { return tail_ - head_; }

 private:
  // Room for one undecided candidate (< kMaxFrame bytes) plus three frames of new input: the
  // held bytes move to the front at most once per 3 * kMaxFrame bytes fed.
  static constexpr std::size_t kCapacity = 4 * kMaxFrame;

  // Copies as many bytes of `data` as fit, with the running CRC before each; returns how many.
  std::size_t append(std::span<const std::byte> data);

  // Decides every candidate at head_ that the held bytes allow, in stream order.
  template <typename OnFrame>
  void scan(OnFrame& on_frame) {
    while (head_ < tail_) {
      if (buf_[head_] != kPreamble) {
        const void* next = std::memchr(buf_.data() + head_, kPreamble, tail_ - head_);
        const std::size_t to =
            next == nullptr
                ? tail_
                : static_cast<std::size_t>(static_cast<const std::uint8_t*>(next) - buf_.data());
        drop(to - head_);
        continue;
      }
      const std::size_t n = tail_ - head_;
      if (n < 3) return;
      ++work_.candidates;
      if ((buf_[head_ + 1] & 0xFC) != 0) {  // reserved bits must be zero: not a frame start
        drop(1);
        continue;
      }
      const std::size_t len =
          (static_cast<std::size_t>(buf_[head_ + 1] & 0x03) << 8) | buf_[head_ + 2];
      const std::size_t total = 3 + len + 3;
      if (n < total) return;
      ++work_.crc_checks;
      const std::size_t c = head_ + 3 + len;
      const std::uint32_t crc = (static_cast<std::uint32_t>(buf_[c]) << 16) |
                                (static_cast<std::uint32_t>(buf_[c + 1]) << 8) | buf_[c + 2];
      if (crc != crc24q_of_span(crc_before_[head_], crc_before_[c], 3 + len)) {
        ++stats_.bad_checksum;
        drop(1);
        continue;
      }
      ++stats_.frames;
      if (len < 2) {
        // A valid frame too short to carry a message number (a keep-alive filler).
        ++stats_.short_payload;
      } else {
        on_frame(std::span<const std::uint8_t>(buf_.data() + head_ + 3, len));
      }
      in_garbage_ = false;
      head_ += total;
    }
  }
  // Discards `k` leading bytes as garbage (counted).
  void drop(std::size_t k);

  std::array<std::uint8_t, kCapacity> buf_{};
  // crc_before_[i]: the running CRC-24Q of the stream up to (not including) buf_[i]; entry tail_
  // is the CRC past the last byte held.
  std::array<std::uint32_t, kCapacity + 1> crc_before_{};
  std::size_t head_ = 0;  // first byte of the candidate being decided
  std::size_t tail_ = 0;  // one past the last byte held
  bool in_garbage_ = false;
  ParserStats stats_;
  FramerWork work_;
};

}  // namespace canyon::rtcm3
