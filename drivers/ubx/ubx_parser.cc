// u-blox stream framer (UBX, NMEA, RTCM3 interleaved) and the typed UBX dispatch.
#include "drivers/ubx/ubx_parser.h"

#include <algorithm>
#include <cassert>
#include <cstring>

#include "drivers/rtcm3/rtcm3_framer.h"

namespace canyon {
namespace {

int hex_value(std::uint8_t c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

bool is_text(std::uint8_t c) { return c == '\r' || (c >= 0x20 && c <= 0x7E); }

// Bytes that may open a frame: UBX sync, RTCM3 preamble, NMEA '$', a comment's '#'.
constexpr std::array<bool, 256> make_start_table() {
  std::array<bool, 256> t{};
  t[0xB5] = t[0xD3] = t['$'] = t['#'] = true;
  return t;
}
constexpr std::array<bool, 256> kStart = make_start_table();

std::span<const std::byte> as_bytes(const std::uint8_t* p, std::size_t n) {
  return {reinterpret_cast<const std::byte*>(p), n};
}

}  // namespace

UbxFramer::UbxFramer(UbxFrameHandler* handler)
    : handler_(handler),
      buf_(kCapacity),
      s1_(kCapacity + 1),
      s2_(kCapacity + 1),
      x_(kCapacity + 1),
      crc_(kCapacity + 1) {
  assert(handler_ != nullptr);
}

void UbxFramer::clear_held() {
  head_ = tail_ = 0;
  sum_from_ = sum_to_ = crc_from_ = crc_to_ = 0;
  s1_[0] = s2_[0] = x_[0] = 0;
  crc_[0] = 0;
  text_lo_ = text_hi_ = 0;
  eol_known_ = false;
  direct_to_ = 0;
}

void UbxFramer::reset() {
  clear_held();
  in_sync_ = true;
  at_line_start_ = true;
}

void UbxFramer::feed(std::span<const std::byte> bytes) {
  stats_.bytes += bytes.size();
  while (!bytes.empty()) {
    const std::size_t k = append(bytes);
    bytes = bytes.subspan(k);
    scan(false);
  }
}

void UbxFramer::finish() {
  scan(true);
  clear_held();
}

std::size_t UbxFramer::append(std::span<const std::byte> data) {
  if (tail_ == kCapacity || (head_ > 0 && kCapacity - tail_ < data.size())) {
    // Move the undecided candidate (< kMaxFrameBytes) and the states still valid over it to the
    // front; states of bytes before head_ are no longer needed.
    const std::size_t held = tail_ - head_;
    std::memmove(buf_.data(), buf_.data() + head_, held);
    if (sum_to_ >= head_) {
      const std::size_t from = std::max(sum_from_, head_);
      const std::size_t m = sum_to_ - from + 1;
      std::memmove(s1_.data() + (from - head_), s1_.data() + from, m);
      std::memmove(s2_.data() + (from - head_), s2_.data() + from, m);
      std::memmove(x_.data() + (from - head_), x_.data() + from, m);
      sum_from_ = from - head_;
      sum_to_ -= head_;
    } else {
      sum_from_ = sum_to_ = 0;
      s1_[0] = s2_[0] = x_[0] = 0;
    }
    if (crc_to_ >= head_) {
      const std::size_t from = std::max(crc_from_, head_);
      std::memmove(crc_.data() + (from - head_), crc_.data() + from,
                   (crc_to_ - from + 1) * sizeof(crc_[0]));
      crc_from_ = from - head_;
      crc_to_ -= head_;
    } else {
      crc_from_ = crc_to_ = 0;
      crc_[0] = 0;
    }
    if (text_hi_ >= head_) {
      text_lo_ = std::max(text_lo_, head_) - head_;
      text_hi_ -= head_;
    } else {
      text_lo_ = text_hi_ = 0;
    }
    if (eol_known_ && eol_body_ >= head_) {
      eol_at_ -= head_;
      eol_body_ -= head_;
    } else {
      eol_known_ = false;
    }
    direct_to_ = direct_to_ > head_ ? direct_to_ - head_ : 0;
    head_ = 0;
    tail_ = held;
  }
  const std::size_t k = std::min(data.size(), kCapacity - tail_);
  std::memcpy(buf_.data() + tail_, data.data(), k);
  tail_ += k;
  return k;
}

void UbxFramer::extend_sums(std::size_t end) {
  if (sum_to_ < head_) {
    // The bytes since the last valid state were skipped unsummed: restart the origin here.
    sum_from_ = sum_to_ = head_;
    s1_[head_] = s2_[head_] = x_[head_] = 0;
  }
  if (end <= sum_to_) return;
  std::uint8_t a = s1_[sum_to_], b = s2_[sum_to_], x = x_[sum_to_];
  for (std::size_t i = sum_to_; i < end; ++i) {
    const std::uint8_t c = buf_[i];
    a = static_cast<std::uint8_t>(a + c);
    b = static_cast<std::uint8_t>(b + a);
    x = static_cast<std::uint8_t>(x ^ c);
    s1_[i + 1] = a;
    s2_[i + 1] = b;
    x_[i + 1] = x;
  }
  work_.sum_bytes += end - sum_to_;
  sum_to_ = end;
}

bool UbxFramer::take_direct(std::size_t begin, std::size_t end) {
  if (begin < direct_to_) return false;
  direct_to_ = end;
  work_.direct_bytes += end - begin;
  return true;
}

void UbxFramer::extend_crc(std::size_t end) {
  if (crc_to_ < head_) {
    crc_from_ = crc_to_ = head_;
    crc_[head_] = 0;
  }
  if (end <= crc_to_) return;
  std::uint32_t crc = crc_[crc_to_];
  for (std::size_t i = crc_to_; i < end; ++i) {
    crc = rtcm3::crc24q_step(crc, buf_[i]);
    crc_[i + 1] = crc;
  }
  work_.crc_bytes += end - crc_to_;
  crc_to_ = end;
}

std::size_t UbxFramer::text_run_end(std::size_t from, std::size_t to) {
  if (from < text_lo_ || from > text_hi_) text_lo_ = text_hi_ = from;
  std::size_t j = text_hi_;
  while (j < to && is_text(buf_[j])) ++j;
  work_.text_bytes += j > text_hi_ ? j - text_hi_ : 0;
  text_hi_ = std::max(text_hi_, j);
  return std::min(text_hi_, to);
}

void UbxFramer::skip_bytes(std::size_t k) {
  stats_.skipped_bytes += k;
  if (in_sync_) {
    ++stats_.resyncs;
    in_sync_ = false;
  }
  head_ += k;
}

void UbxFramer::scan(bool at_eof) {
  while (head_ < tail_) {
    const std::uint8_t b = buf_[head_];
    if (!kStart[b]) {
      // A run of bytes that cannot open a frame: skip it whole.
      std::size_t j = head_ + 1;
      while (j < tail_ && !kStart[buf_[j]]) ++j;
      at_line_start_ = buf_[j - 1] == '\n';
      skip_bytes(j - head_);
      continue;
    }
    std::size_t len = 0;
    std::size_t body = 0;
    Scan r = Scan::kReject;
    UbxFrameKind kind = UbxFrameKind::kUbx;
    switch (b) {
      case 0xB5:
        r = try_ubx(&len);
        break;
      case 0xD3:
        r = try_rtcm3(&len);
        kind = UbxFrameKind::kRtcm3;
        break;
      case '$':
        r = try_nmea(&len, &body);
        kind = UbxFrameKind::kNmea;
        break;
      default:  // '#'
        if (at_line_start_) {
          r = try_comment(&len);
          if (r == Scan::kFrame) {
            // A comment is skipped text, not a frame and not garbage to resync from.
            ++work_.candidates;
            ++counters_.comment_lines;
            stats_.skipped_bytes += len;
            at_line_start_ = true;
            head_ += len;
            continue;
          }
        }
        break;
    }
    if (r == Scan::kIncomplete) {
      if (!at_eof) return;
      ++counters_.truncated_frames;
      r = Scan::kReject;
    }
    ++work_.candidates;
    if (r == Scan::kReject) {
      at_line_start_ = false;  // a start byte is never '\n'
      skip_bytes(1);
      continue;
    }
    ++stats_.frames;
    in_sync_ = true;
    const std::uint8_t* p = buf_.data() + head_;
    if (kind == UbxFrameKind::kNmea) {
      ++counters_.nmea_sentences;
      at_line_start_ = true;
      handler_->on_frame(kind, as_bytes(p, body));
    } else {
      if (kind == UbxFrameKind::kUbx) {
        ++counters_.ubx_frames;
      } else {
        ++counters_.rtcm3_frames;
      }
      at_line_start_ = false;
      handler_->on_frame(kind, as_bytes(p, len));
    }
    head_ += len;
  }
}

UbxFramer::Scan UbxFramer::try_ubx(std::size_t* len) {
  const std::size_t n = tail_ - head_;
  const std::uint8_t* p = buf_.data() + head_;
  if (n < 2) return Scan::kIncomplete;
  if (p[1] != 0x62) return Scan::kReject;
  if (n < 6) return Scan::kIncomplete;
  const std::size_t payload = p[4] | (static_cast<std::size_t>(p[5]) << 8);
  if (payload > kUbxMaxPayload) {
    ++stats_.oversize;
    return Scan::kReject;
  }
  if (n < payload + 8) return Scan::kIncomplete;
  ++work_.ubx_checks;
  // Checksum over class, id, length and payload: buf_[head_ + 2, head_ + 6 + payload).
  const std::size_t s = head_ + 2;
  const std::size_t e = head_ + 6 + payload;
  UbxFletcher ck;
  if (take_direct(s, e)) {
    for (std::size_t i = s; i < e; ++i) {
      ck.ck_a = static_cast<std::uint8_t>(ck.ck_a + buf_[i]);
      ck.ck_b = static_cast<std::uint8_t>(ck.ck_b + ck.ck_a);
    }
  } else {
    extend_sums(e);
    ck = ubx_fletcher_of_span(s1_[s], s2_[s], s1_[e], s2_[e], e - s);
  }
  if (ck.ck_a != buf_[e] || ck.ck_b != buf_[e + 1]) {
    ++stats_.bad_checksum;
    ++counters_.ubx_bad_checksum;
    return Scan::kReject;
  }
  *len = payload + 8;
  return Scan::kFrame;
}

UbxFramer::Scan UbxFramer::try_rtcm3(std::size_t* len) {
  const std::size_t n = tail_ - head_;
  const std::uint8_t* p = buf_.data() + head_;
  if (n < 3) return Scan::kIncomplete;
  if ((p[1] & 0xFC) != 0) return Scan::kReject;  // 6 reserved bits are zero in RTCM 3
  const std::size_t payload = (static_cast<std::size_t>(p[1] & 0x03) << 8) | p[2];
  if (n < payload + 6) return Scan::kIncomplete;
  ++work_.rtcm3_checks;
  const std::size_t c = head_ + 3 + payload;
  const std::uint32_t crc = (static_cast<std::uint32_t>(buf_[c]) << 16) |
                            (static_cast<std::uint32_t>(buf_[c + 1]) << 8) | buf_[c + 2];
  std::uint32_t got = 0;
  if (take_direct(head_, c)) {
    for (std::size_t i = head_; i < c; ++i) got = rtcm3::crc24q_step(got, buf_[i]);
  } else {
    extend_crc(c);
    got = rtcm3::crc24q_of_span(crc_[head_], crc_[c], 3 + payload);
  }
  if (got != crc) {
    ++stats_.bad_checksum;
    ++counters_.rtcm3_bad_crc;
    return Scan::kReject;
  }
  *len = payload + 6;
  return Scan::kFrame;
}

UbxFramer::Scan UbxFramer::try_nmea(std::size_t* len, std::size_t* body) {
  const std::size_t n = tail_ - head_;
  const std::size_t limit = std::min(n, kMaxNmeaBytes);
  // The first byte after the '$' that is not text: a line end, or binary (not a sentence).
  const std::size_t stop = text_run_end(head_ + 1, head_ + limit);
  if (stop == head_ + limit) return n < kMaxNmeaBytes ? Scan::kIncomplete : Scan::kReject;
  if (buf_[stop] != '\n') return Scan::kReject;
  if (!eol_known_ || eol_at_ != stop) {
    std::size_t e = stop;
    while (e > head_ && buf_[e - 1] == '\r') --e;
    eol_known_ = true;
    eol_at_ = stop;
    eol_body_ = e;
    work_.text_bytes += stop - e;
  }
  // The '\r's before the line end are text, so they all lie after this '$'.
  const std::size_t b = std::max(eol_body_, head_);
  const std::uint8_t* p = buf_.data() + head_;
  const std::size_t k = b - head_;  // body length, '$' included
  // "$" + at least one character + "*hh".
  if (k < 5 || p[k - 3] != '*') return Scan::kReject;
  const int hi = hex_value(p[k - 2]);
  const int lo = hex_value(p[k - 1]);
  if (hi < 0 || lo < 0) return Scan::kReject;
  // XOR of the characters between '$' and '*': buf_[head_ + 1, head_ + k - 3).
  std::uint8_t x = 0;
  if (take_direct(head_ + 1, head_ + k - 3)) {
    for (std::size_t i = head_ + 1; i < head_ + k - 3; ++i) x ^= buf_[i];
  } else {
    extend_sums(head_ + k - 3);
    x = static_cast<std::uint8_t>(x_[head_ + 1] ^ x_[head_ + k - 3]);
  }
  if (x != ((hi << 4) | lo)) {
    ++stats_.bad_checksum;
    ++counters_.nmea_bad_checksum;
    return Scan::kReject;
  }
  *len = stop - head_ + 1;
  *body = k;
  return Scan::kFrame;
}

UbxFramer::Scan UbxFramer::try_comment(std::size_t* len) {
  const std::size_t n = tail_ - head_;
  const std::uint8_t* p = buf_.data() + head_;
  const std::size_t limit = std::min(n, kMaxCommentBytes);
  for (std::size_t j = 1; j < limit; ++j) {
    const std::uint8_t c = p[j];
    if (c == '\n') {
      work_.text_bytes += j;
      *len = j + 1;
      return Scan::kFrame;
    }
    if (c != '\t' && c != '\r' && (c < 0x20 || c > 0x7E)) {
      work_.text_bytes += j;
      return Scan::kReject;
    }
  }
  work_.text_bytes += limit;
  return n < kMaxCommentBytes ? Scan::kIncomplete : Scan::kReject;
}

// ---------------------------------------------------------------------------------------------

void UbxMessageCounts::add(std::uint8_t msg_class, std::uint8_t msg_id) {
  const std::uint16_t key = static_cast<std::uint16_t>((msg_class << 8) | msg_id);
  for (int i = 0; i < n_; ++i) {
    if (keys_[i] == key) {
      ++counts_[i];
      return;
    }
  }
  if (n_ == kMaxTypes) {
    ++overflow_;
    return;
  }
  keys_[n_] = key;
  counts_[n_] = 1;
  ++n_;
}

std::uint64_t UbxMessageCounts::count(std::uint8_t msg_class, std::uint8_t msg_id) const {
  const std::uint16_t key = static_cast<std::uint16_t>((msg_class << 8) | msg_id);
  for (int i = 0; i < n_; ++i) {
    if (keys_[i] == key) return counts_[i];
  }
  return 0;
}

UbxParser::UbxParser(UbxSink* sink) : sink_(sink), framer_(this) { assert(sink_ != nullptr); }

ParserStats UbxParser::stats() const {
  ParserStats s = framer_.stats();
  s.decoded = decoded_;
  s.short_payload = short_payload_;
  s.unknown = unknown_;
  return s;
}

void UbxParser::on_frame(UbxFrameKind kind, std::span<const std::byte> frame) {
  switch (kind) {
    case UbxFrameKind::kUbx: {
      const auto msg_class = static_cast<std::uint8_t>(frame[2]);
      const auto msg_id = static_cast<std::uint8_t>(frame[3]);
      on_ubx(msg_class, msg_id, frame.subspan(6, frame.size() - 8));
      break;
    }
    case UbxFrameKind::kNmea:
      sink_->on_nmea(std::string_view(reinterpret_cast<const char*>(frame.data()), frame.size()));
      break;
    case UbxFrameKind::kRtcm3:
      sink_->on_rtcm3(frame);
      break;
  }
}

void UbxParser::count(UbxDecodeStatus status) {
  switch (status) {
    case UbxDecodeStatus::kOk:
      ++decoded_;
      break;
    case UbxDecodeStatus::kShort:
      ++short_payload_;
      break;
    case UbxDecodeStatus::kInvalid:
      ++invalid_;
      break;
  }
}

void UbxParser::on_ubx(std::uint8_t msg_class, std::uint8_t msg_id,
                       std::span<const std::byte> payload) {
  message_counts_.add(msg_class, msg_id);
  if (payload.empty()) {
    // A poll request (a host asking for the message), e.g. in a log of both directions.
    ++polls_;
    sink_->on_other_ubx(msg_class, msg_id, payload);
    return;
  }
  UbxDecodeStatus st;
  switch (static_cast<std::uint16_t>((msg_class << 8) | msg_id)) {
    case kUbxRxmRawx:
      st = decode_rxm_rawx(payload, &rawx_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_rawx(rawx_);
      return;
    case kUbxRxmSfrbx:
      st = decode_rxm_sfrbx(payload, &sfrbx_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_sfrbx(sfrbx_);
      return;
    case kUbxNavPvt:
      st = decode_nav_pvt(payload, &nav_pvt_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_nav_pvt(nav_pvt_);
      return;
    case kUbxNavSat:
      st = decode_nav_sat(payload, &nav_sat_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_nav_sat(nav_sat_);
      return;
    case kUbxNavStatus:
      st = decode_nav_status(payload, &nav_status_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_nav_status(nav_status_);
      return;
    case kUbxMonHw:
      st = decode_mon_hw(payload, &mon_hw_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_mon_hw(mon_hw_);
      return;
    case kUbxTimTp:
      st = decode_tim_tp(payload, &tim_tp_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_tim_tp(tim_tp_);
      return;
    case kUbxAckAck:
    case kUbxAckNak:
      st = decode_ack(msg_id, payload, &ack_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_ack(ack_);
      return;
    case kUbxCfgValget:
      st = decode_cfg_valget(payload, &valget_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_cfg_valget(valget_);
      return;
    case kUbxCfgValset:
      st = decode_cfg_valset(payload, &valset_);
      count(st);
      if (st == UbxDecodeStatus::kOk) sink_->on_cfg_valset(valset_);
      return;
    default:
      ++unknown_;
      sink_->on_other_ubx(msg_class, msg_id, payload);
      return;
  }
}

}  // namespace canyon
