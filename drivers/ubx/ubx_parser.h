// u-blox byte-stream parser: UBX framing (with NMEA and RTCM3 interleaved) and typed dispatch.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "drivers/common/parser_stats.h"
#include "drivers/ubx/ubx_messages.h"

namespace canyon {

// What the framer found in the byte stream.
enum class UbxFrameKind : std::uint8_t {
  kUbx,    // B5 62 class id len16 payload ck_a ck_b, Fletcher-8 checksum verified
  kNmea,   // "$...*hh" line, XOR checksum verified (frame without the CR LF)
  kRtcm3,  // D3 len10 payload crc24q, CRC verified (whole frame)
};

// Counters beyond ParserStats: what kind of frames and how much text the stream carried.
struct UbxFramerCounters {
  std::uint64_t ubx_frames = 0;
  std::uint64_t nmea_sentences = 0;
  std::uint64_t rtcm3_frames = 0;
  std::uint64_t comment_lines = 0;  // '#' text lines at a line start (gpsd logs), skipped
  std::uint64_t ubx_bad_checksum = 0;
  std::uint64_t nmea_bad_checksum = 0;
  std::uint64_t rtcm3_bad_crc = 0;
  std::uint64_t truncated_frames = 0;  // incomplete frame candidates discarded by finish()
};

class UbxFrameHandler {
 public:
  virtual ~UbxFrameHandler() = default;
  // `frame` is the whole frame (sync bytes and checksum included), valid during the call only.
  virtual void on_frame(UbxFrameKind kind, std::span<const std::byte> frame) = 0;
};

// How much work the framer did: the machine-independent measure of its scan cost (issue 21).
struct UbxFramerWork {
  std::uint64_t direct_bytes = 0;  // bytes checksummed directly (spans that overlap no other)
  std::uint64_t sum_bytes = 0;     // bytes added into the running Fletcher-8 sums and XOR
  std::uint64_t crc_bytes = 0;     // bytes passed through the running CRC-24Q
  std::uint64_t ubx_checks = 0;    // complete UBX candidates whose checksum was compared
  std::uint64_t rtcm3_checks = 0;  // complete RTCM3 candidates whose CRC was compared
  std::uint64_t candidates = 0;    // sync positions (B5, D3, '$', '#') whose header was examined
  std::uint64_t text_bytes = 0;    // bytes looked at while deciding NMEA / comment candidates
};

// Fletcher-8 (u-blox CK_A, CK_B) of a span from running sums. With s1[i] the sum of the stream's
// bytes before byte i and s2[i] the sum of s1[1..i] (both mod 256), i.e. the CK_A and CK_B of
// the stream's first i bytes, a span [s, e) of m = e - s bytes has
//   CK_A = s1[e] - s1[s]
//   CK_B = sum_{k=s+1..e} (s1[k] - s1[s]) = s2[e] - s2[s] - m * s1[s]       (all mod 256),
// so a candidate's checksum costs O(1) whatever its length.
struct UbxFletcher {
  std::uint8_t ck_a = 0;
  std::uint8_t ck_b = 0;
};
inline UbxFletcher ubx_fletcher_of_span(std::uint8_t s1_begin, std::uint8_t s2_begin,
                                        std::uint8_t s1_end, std::uint8_t s2_end, std::size_t m) {
  const auto a = static_cast<std::uint8_t>(s1_end - s1_begin);
  const auto b = static_cast<std::uint8_t>(s2_end - s2_begin - (m & 0xFF) * s1_begin);
  return {a, b};
}

// Pure framer: bytes in, verified frames out. Works on whatever chunking the source delivers
// (a byte at a time or a whole file): the bytes are held in a ring-less buffer with head/tail
// indices, allocated once at construction. A candidate whose checksum fails is dropped one byte
// at a time, so a real frame that starts inside a corrupt one's declared length is still found.
// That resync is linear in the input: every byte enters the running Fletcher-8 sums and the
// running CRC-24Q at most once (lazily, only as far as a candidate needs them), so a candidate's
// checksum comes from two held states in O(1) instead of a pass over up to 8200 bytes, and runs
// of bytes that cannot start a frame are skipped without looking at candidates. A candidate that
// overlaps no earlier checked span (frames back to back) is checksummed directly instead.
class UbxFramer {
 public:
  explicit UbxFramer(UbxFrameHandler* handler);

  void feed(std::span<const std::byte> bytes);
  // End of stream: frames still incomplete are counted as truncated and their bytes rescanned.
  void finish();
  // Forgets any partial frame (e.g. after a reconnect) without counting it.
  void reset();

  // bytes, frames, bad_checksum, resyncs, skipped_bytes, oversize (decoded/short_payload/unknown
  // are the decoder's: see UbxParser).
  const ParserStats& stats() const { return stats_; }
  const UbxFramerCounters& counters() const { return counters_; }
  const UbxFramerWork& work() const { return work_; }
  // Bytes held for an undecided candidate (a frame still arriving).
  std::size_t pending() const { return tail_ - head_; }

  // Largest candidate the framer may have to hold: a maximum-length UBX frame.
  static constexpr std::size_t kMaxFrameBytes = kUbxMaxPayload + 8;
  static constexpr std::size_t kMaxNmeaBytes = 512;  // u-blox PUBX lines exceed NMEA's 82
  static constexpr std::size_t kMaxCommentBytes = 1024;

 private:
  enum class Scan : std::uint8_t { kFrame, kIncomplete, kReject };
  // Room for one undecided candidate (< kMaxFrameBytes) plus three frames of new input: the held
  // bytes move to the front at most once per 3 * kMaxFrameBytes fed.
  static constexpr std::size_t kCapacity = 4 * kMaxFrameBytes;

  // Copies as many bytes as fit behind tail_ (moving the held ones to the front first when
  // needed); returns how many.
  std::size_t append(std::span<const std::byte> data);
  // Decides every candidate at head_ that the held bytes allow; at end of stream, all of them.
  void scan(bool at_eof);
  Scan try_ubx(std::size_t* len);
  Scan try_rtcm3(std::size_t* len);
  // `body` is the sentence without its line end.
  Scan try_nmea(std::size_t* len, std::size_t* body);
  Scan try_comment(std::size_t* len);
  // Whether the span [begin, end) overlaps no span checksummed directly before: then it is
  // checksummed directly (the clean-stream case: frames back to back, no running state to
  // write), else from the running states. Each byte is thus summed directly at most once.
  bool take_direct(std::size_t begin, std::size_t end);
  // Running sums / XOR (resp. CRC) defined from head_ (at least) up to index `end` <= tail_.
  void extend_sums(std::size_t end);
  void extend_crc(std::size_t end);
  // First byte in [from, to) that is not printable text ('\r' counts as text), or `to`.
  std::size_t text_run_end(std::size_t from, std::size_t to);
  void skip_bytes(std::size_t k);
  // Forgets the held bytes and their states (not the line / sync state).
  void clear_held();

  UbxFrameHandler* handler_;
  std::vector<std::uint8_t> buf_;  // kCapacity, fixed at start-up
  // s1_[i], s2_[i], x_[i]: the running Fletcher-8 sums and the running XOR before buf_[i], valid
  // for i in [sum_from_, sum_to_]; crc_[i]: the running CRC-24Q before buf_[i], valid in
  // [crc_from_, crc_to_]. Their origin is arbitrary: a span needs only differences.
  std::vector<std::uint8_t> s1_;
  std::vector<std::uint8_t> s2_;
  std::vector<std::uint8_t> x_;
  std::vector<std::uint32_t> crc_;
  std::size_t head_ = 0;  // first byte of the candidate being decided
  std::size_t tail_ = 0;  // one past the last byte held
  std::size_t sum_from_ = 0, sum_to_ = 0;
  std::size_t crc_from_ = 0, crc_to_ = 0;
  // buf_[text_lo_, text_hi_) is known to be printable text: the '$' candidates inside one line
  // share that scan instead of each repeating it.
  std::size_t text_lo_ = 0, text_hi_ = 0;
  std::size_t direct_to_ = 0;  // end of the last span checksummed directly
  // The last line end met and where its sentence body ends (before its '\r's), likewise shared.
  std::size_t eol_at_ = 0, eol_body_ = 0;
  bool eol_known_ = false;
  ParserStats stats_;
  UbxFramerCounters counters_;
  UbxFramerWork work_;
  bool in_sync_ = true;        // false while skipping garbage (one resync per garbage run)
  bool at_line_start_ = true;  // previous byte was '\n' (or stream start): '#' opens a comment
};

// Typed messages out of a u-blox stream. Every method has an empty default: override the ones
// you need. References are valid during the call only (the parser reuses its buffers).
class UbxSink {
 public:
  virtual ~UbxSink() = default;
  virtual void on_rawx(const UbxRxmRawx& /*msg*/) {}
  // Raw SFRBX words; the navigation-message decoder (drivers/ubx/sfrbx.h) consumes these.
  virtual void on_sfrbx(const UbxSfrbx& /*msg*/) {}
  virtual void on_nav_pvt(const UbxNavPvt& /*msg*/) {}
  virtual void on_nav_sat(const UbxNavSat& /*msg*/) {}
  virtual void on_nav_status(const UbxNavStatus& /*msg*/) {}
  virtual void on_mon_hw(const UbxMonHw& /*msg*/) {}
  virtual void on_tim_tp(const UbxTimTp& /*msg*/) {}
  virtual void on_ack(const UbxAck& /*msg*/) {}
  virtual void on_cfg_valget(const UbxCfgValget& /*msg*/) {}
  virtual void on_cfg_valset(const UbxCfgValset& /*msg*/) {}
  // A checksum-valid UBX frame canyon does not decode, or a poll request (empty payload).
  virtual void on_other_ubx(std::uint8_t /*msg_class*/, std::uint8_t /*msg_id*/,
                            std::span<const std::byte> /*payload*/) {}
  // Pass-through of the other protocols in the same stream.
  virtual void on_nmea(std::string_view /*sentence*/) {}          // "$GNGGA,...*hh"
  virtual void on_rtcm3(std::span<const std::byte> /*frame*/) {}  // D3 ... CRC
};

// Message counts per (class, id), kept in a fixed table (no allocation per message).
class UbxMessageCounts {
 public:
  void add(std::uint8_t msg_class, std::uint8_t msg_id);
  std::uint64_t count(std::uint8_t msg_class, std::uint8_t msg_id) const;
  // Calls fn(class, id, count) for every type seen, in first-seen order.
  template <typename Fn>
  void for_each(Fn fn) const {
    for (int i = 0; i < n_; ++i) fn(keys_[i] >> 8, keys_[i] & 0xFF, counts_[i]);
  }
  std::uint64_t overflow() const { return overflow_; }  // frames of types beyond the table

 private:
  static constexpr int kMaxTypes = 256;
  std::array<std::uint16_t, kMaxTypes> keys_{};
  std::array<std::uint64_t, kMaxTypes> counts_{};
  int n_ = 0;
  std::uint64_t overflow_ = 0;
};

// Framer + decoders: feed bytes, get typed messages in `sink`.
class UbxParser : private UbxFrameHandler {
 public:
  explicit UbxParser(UbxSink* sink);

  void feed(std::span<const std::byte> bytes) { framer_.feed(bytes); }
  void finish() { framer_.finish(); }
  void reset() { framer_.reset(); }

  // Framer counters plus decoded / short_payload / unknown (UBX frames of other types).
  ParserStats stats() const;
  const UbxFramerCounters& framer_counters() const { return framer_.counters(); }
  const UbxFramerWork& framer_work() const { return framer_.work(); }
  const UbxMessageCounts& message_counts() const { return message_counts_; }
  std::uint64_t invalid() const { return invalid_; }  // frames with inconsistent contents
  std::uint64_t polls() const { return polls_; }      // empty-payload poll requests

 private:
  void on_frame(UbxFrameKind kind, std::span<const std::byte> frame) override;
  void on_ubx(std::uint8_t msg_class, std::uint8_t msg_id, std::span<const std::byte> payload);
  void count(UbxDecodeStatus status);

  UbxSink* sink_;
  UbxFramer framer_;
  UbxMessageCounts message_counts_;
  std::uint64_t decoded_ = 0;
  std::uint64_t short_payload_ = 0;
  std::uint64_t unknown_ = 0;
  std::uint64_t invalid_ = 0;
  std::uint64_t polls_ = 0;
  // Decoded messages live here so that decoding allocates nothing per message.
  UbxRxmRawx rawx_;
  UbxSfrbx sfrbx_;
  UbxNavPvt nav_pvt_;
  UbxNavSat nav_sat_;
  UbxNavStatus nav_status_;
  UbxMonHw mon_hw_;
  UbxTimTp tim_tp_;
  UbxAck ack_;
  UbxCfgValget valget_;
  UbxCfgValset valset_;
};

}  // namespace canyon
