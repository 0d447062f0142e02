// candump -L lines <-> CandumpRecord, following can-utils' sprint_canframe/parse_canframe.
#include "daemon/can_candump.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cstdio>

namespace canyon {
namespace {

constexpr std::uint32_t kErrorFlag = 0x20000000u;  // CAN_ERR_FLAG

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

Error bad(std::string_view line, std::size_t col, std::string_view what) {
  return Error{"candump line column " + std::to_string(col + 1) + ": expected " +
               std::string(what) + " in '" + std::string(line.substr(0, 120)) + "'"};
}

}  // namespace

Result<CandumpRecord> parse_candump_line(std::string_view line) {
  CandumpRecord rec;
  std::size_t p = 0;
  if (p >= line.size() || line[p] != '(') return bad(line, p, "'(' and a timestamp");
  ++p;
  std::int64_t sec = 0;
  auto r = std::from_chars(line.data() + p, line.data() + line.size(), sec);
  if (r.ec != std::errc() || sec < 0) return bad(line, p, "seconds");
  p = static_cast<std::size_t>(r.ptr - line.data());
  if (p >= line.size() || line[p] != '.') return bad(line, p, "'.'");
  ++p;
  const std::size_t us_begin = p;
  std::int64_t usec = 0;
  while (p < line.size() && line[p] >= '0' && line[p] <= '9' && p - us_begin < 6) {
    usec = usec * 10 + (line[p] - '0');
    ++p;
  }
  if (p - us_begin != 6) return bad(line, p, "six microsecond digits");
  if (sec > (INT64_MAX - usec) / 1000000) return bad(line, us_begin, "a representable time");
  rec.time_us = sec * 1000000 + usec;
  if (p >= line.size() || line[p] != ')') return bad(line, p, "')'");
  ++p;
  if (p >= line.size() || line[p] != ' ') return bad(line, p, "' '");
  ++p;
  const std::size_t if_begin = p;
  // A Linux interface name: 1-15 printable characters (never a control byte such as NUL).
  while (p < line.size() && line[p] != ' ') {
    const auto c = static_cast<unsigned char>(line[p]);
    if (c < 0x21 || c == 0x7F) return bad(line, p, "a printable interface name");
    ++p;
  }
  if (p == if_begin || p - if_begin > 15) return bad(line, if_begin, "an interface name");
  rec.interface = std::string(line.substr(if_begin, p - if_begin));
  if (p >= line.size()) return bad(line, p, "' ' and a frame");
  ++p;

  // <id>#<data> with 3 (standard) or 8 (extended) hex digits.
  const std::size_t id_begin = p;
  std::uint32_t id = 0;
  while (p < line.size() && hex_value(line[p]) >= 0 && p - id_begin < 8) {
    id = (id << 4) | static_cast<std::uint32_t>(hex_value(line[p]));
    ++p;
  }
  const std::size_t id_digits = p - id_begin;
  if (id_digits != 3 && id_digits != 8) return bad(line, id_begin, "a 3 or 8 hex digit id");
  if (p >= line.size() || line[p] != '#') return bad(line, p, "'#'");
  ++p;
  CanFrame& f = rec.frame;
  if (id_digits == 8) {
    f.extended = true;
    f.error_frame = (id & kErrorFlag) != 0;
    f.id = id & 0x1FFFFFFFu;
    if ((id & 0xC0000000u) != 0) return bad(line, id_begin, "an id below 0x40000000");
  } else {
    if (id > 0x7FF) return bad(line, id_begin, "an 11-bit id (000..7FF)");
    f.id = id;
  }

  if (p < line.size() && line[p] == '#') {
    ++p;
    if (p >= line.size() || hex_value(line[p]) < 0) return bad(line, p, "the CAN FD flags digit");
    f.fd = true;
    f.fd_flags = static_cast<std::uint8_t>(hex_value(line[p]));
    ++p;
  } else if (p < line.size() && (line[p] == 'R' || line[p] == 'r')) {
    f.rtr = true;
    ++p;
    if (p < line.size()) {
      const int dlc = hex_value(line[p]);
      if (dlc < 0 || dlc > 8) return bad(line, p, "a remote-frame length 0..8");
      f.len = static_cast<std::uint8_t>(dlc);
      ++p;
    }
    if (p != line.size()) return bad(line, p, "the end of the line");
    return rec;
  }

  int n = 0;
  const int max_len = f.fd ? 64 : 8;
  while (p < line.size()) {
    if (line[p] == '.') {  // cansend accepts '.' between bytes
      ++p;
      continue;
    }
    if (line[p] == '_' && !f.fd) break;  // len8_dlc suffix of newer can-utils
    if (p + 1 >= line.size() || hex_value(line[p]) < 0 || hex_value(line[p + 1]) < 0) {
      return bad(line, p, "two hex digits per byte");
    }
    if (n >= max_len) return bad(line, p, f.fd ? "at most 64 bytes" : "at most 8 bytes");
    f.data[n++] = static_cast<std::uint8_t>(hex_value(line[p]) * 16 + hex_value(line[p + 1]));
    p += 2;
  }
  if (p < line.size()) {  // "_<dlc>": the raw DLC 9..F of an 8-byte classic frame
    ++p;
    if (p + 1 != line.size() || hex_value(line[p]) < 9 || n != 8) {
      return bad(line, p, "a DLC 9..F after '_' on an 8-byte frame");
    }
    p = line.size();
  }
  if (f.fd && !valid_can_fd_length(n)) return bad(line, p, "a CAN FD length");
  f.len = static_cast<std::uint8_t>(n);
  return rec;
}

std::size_t format_candump_line(std::int64_t time_us, std::string_view interface, const CanFrame& f,
                                std::span<char, kMaxCandumpLine> out) {
  const std::int64_t t = time_us < 0 ? 0 : time_us;
  const std::string_view iface = interface.substr(0, 15);
  const int head =
      std::snprintf(out.data(), out.size(), "(%010lld.%06lld) ",
                    static_cast<long long>(t / 1000000), static_cast<long long>(t % 1000000));
  std::size_t n = head > 0 ? static_cast<std::size_t>(head) : 0;
  // The name's bytes as they are (printf's %s would stop at a NUL).
  for (const char c : iface) {
    if (n + 1 < out.size()) out[n++] = c;
  }
  if (n + 1 < out.size()) out[n++] = ' ';
  if (f.extended || f.error_frame) {
    n += static_cast<std::size_t>(std::snprintf(out.data() + n, out.size() - n, "%08X",
                                                f.id | (f.error_frame ? kErrorFlag : 0u)));
  } else {
    n += static_cast<std::size_t>(std::snprintf(out.data() + n, out.size() - n, "%03X", f.id));
  }
  static constexpr char kHex[] = "0123456789ABCDEF";
  const auto put = [&](char c) {
    if (n + 1 < out.size()) out[n++] = c;
  };
  put('#');
  if (f.fd) {
    put('#');
    put(kHex[f.fd_flags & 0xF]);
  } else if (f.rtr) {
    put('R');
    if (f.len > 0) put(kHex[f.len & 0xF]);
    out[n] = '\0';
    return n;
  }
  const int len = std::min<int>(f.len, f.fd ? 64 : 8);
  for (int i = 0; i < len; ++i) {
    put(kHex[f.data[i] >> 4]);
    put(kHex[f.data[i] & 0xF]);
  }
  out[n] = '\0';
  return n;
}

std::string format_candump_line(const CandumpRecord& rec) {
  std::array<char, kMaxCandumpLine> buf{};
  const std::size_t n = format_candump_line(rec.time_us, rec.interface, rec.frame, buf);
  return std::string(buf.data(), n);
}

}  // namespace canyon
