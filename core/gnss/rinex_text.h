// Fixed-column text helpers shared by the RINEX readers: lines, labels and Fortran-style fields.
#pragma once

#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

namespace canyon::rinex_text {

// Walks a text line by line; a line excludes its "\n" and a trailing "\r" (CRLF files).
struct LineCursor {
  std::string_view text;
  std::size_t pos = 0;
  int line_no = 0;

  bool next(std::string_view* line) {
    if (pos >= text.size()) return false;
    const char* begin = text.data() + pos;
    const std::size_t left = text.size() - pos;
    const void* nl = std::memchr(begin, '\n', left);
    std::size_t len = nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - begin) : left;
    pos += len + (nl ? 1 : 0);
    if (len > 0 && begin[len - 1] == '\r') --len;
    *line = std::string_view(begin, len);
    ++line_no;
    return true;
  }
  // The next line without consuming it.
  bool peek(std::string_view* line) const {
    LineCursor copy = *this;
    return copy.next(line);
  }
};

// Columns [start, start + width) of a line, clipped to its end (RINEX writers trim lines).
inline std::string_view column(std::string_view line, std::size_t start, std::size_t width) {
  if (start >= line.size()) return {};
  return line.substr(start, width);
}

inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r'; }

inline std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

inline bool is_blank(std::string_view s) { return trim(s).empty(); }

// Header labels sit in columns 61-80, but writers that pad comments by characters rather than
// bytes (Shift-JIS, UTF-8) or overflow a data field shift them; matching the end of the
// right-trimmed line finds them either way.
inline bool has_label(std::string_view line, std::string_view label) {
  while (!line.empty() && is_space(line.back())) line.remove_suffix(1);
  return line.size() >= label.size() && line.substr(line.size() - label.size()) == label;
}

enum class Field : std::uint8_t { kBlank, kOk, kBad };

// Plain fixed-point fields ("  23456789.123", "-1234.567": nearly every observation) without
// the copy and std::from_chars: the digits as an integer m < 2^53 and k <= 22 decimals give
// m / 10^k, one correctly rounded division of two exact doubles, which is the value from_chars
// returns (Clinger 1990). False (nothing written) for anything else: exponents, more than 15
// digits, no digit, a second sign or point.
inline bool parse_fixed_point(std::string_view field, double* out) {
  static constexpr double kPow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                      1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                      1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
  std::uint64_t m = 0;
  int digits = 0, decimals = 0;
  bool negative = false, sign = false, point = false;
  for (char c : field) {
    if (c >= '0' && c <= '9') {
      if (++digits > 15) return false;
      m = m * 10 + static_cast<std::uint64_t>(c - '0');
      decimals += point ? 1 : 0;
    } else if (c == ' ' || c == '\t' || c == '\r') {
      continue;  // BN mode, as parse_real
    } else if (c == '.' && !point) {
      point = true;
    } else if ((c == '-' || c == '+') && !sign && digits == 0 && !point) {
      sign = true;
      negative = c == '-';
    } else {
      return false;
    }
  }
  if (digits == 0) return false;
  const double v = static_cast<double>(m) / kPow10[decimals];
  *out = negative ? -v : v;
  return true;
}

// A Fortran F/E/D field: embedded blanks are ignored (Fortran's default BN mode, which some
// nav writers rely on: ". 000000000000D+00"), 'D' is an exponent letter, '+' may lead.
inline Field parse_real(std::string_view field, double* out) {
  if (parse_fixed_point(field, out)) return Field::kOk;
  char buf[48];
  std::size_t n = 0;
  for (char c : field) {
    if (is_space(c)) continue;
    if (n + 1 >= sizeof(buf)) return Field::kBad;
    if (c == 'D' || c == 'd' || c == 'e') c = 'E';
    const bool ok = (c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' || c == 'E';
    if (!ok) return Field::kBad;
    buf[n++] = c;
  }
  if (n == 0) return Field::kBlank;
  const char* begin = buf;
  if (*begin == '+') ++begin;  // std::from_chars takes no leading '+'
  if (begin == buf + n) return Field::kBad;
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(begin, buf + n, v);
  if (ec != std::errc() || ptr != buf + n || !std::isfinite(v)) return Field::kBad;
  *out = v;
  return Field::kOk;
}

// An integer field (I format): blanks around, optional sign, at most 9 digits.
inline Field parse_int(std::string_view field, int* out) {
  field = trim(field);
  if (field.empty()) return Field::kBlank;
  bool negative = false;
  if (field.front() == '-' || field.front() == '+') {
    negative = field.front() == '-';
    field.remove_prefix(1);
  }
  if (field.empty() || field.size() > 9) return Field::kBad;
  int v = 0;
  for (char c : field) {
    if (c < '0' || c > '9') return Field::kBad;
    v = v * 10 + (c - '0');
  }
  *out = negative ? -v : v;
  return Field::kOk;
}

// Seconds written as F11.7 ("33.9970000") split into whole seconds and exact nanoseconds, so
// receiver-clock-driven tags such as .997 land on the nanosecond without double rounding.
inline Field parse_seconds_ns(std::string_view field, int* whole_s, std::int64_t* frac_ns) {
  field = trim(field);
  if (field.empty()) return Field::kBlank;
  int whole = 0;
  std::size_t i = 0;
  int digits = 0;
  for (; i < field.size() && field[i] >= '0' && field[i] <= '9'; ++i) {
    if (++digits > 3) return Field::kBad;
    whole = whole * 10 + (field[i] - '0');
  }
  std::int64_t frac = 0;
  int frac_digits = 0;
  if (i < field.size() && field[i] == '.') {
    for (++i; i < field.size() && field[i] >= '0' && field[i] <= '9'; ++i) {
      if (frac_digits < 9) {
        frac = frac * 10 + (field[i] - '0');
        ++frac_digits;
      }
    }
  }
  if (i != field.size() || (digits == 0 && frac_digits == 0)) return Field::kBad;
  for (; frac_digits < 9; ++frac_digits) frac *= 10;
  *whole_s = whole;
  *frac_ns = frac;
  return Field::kOk;
}

// "file:line: reason", the form every RINEX error and warning takes.
inline std::string where(std::string_view file, int line_no, std::string_view reason) {
  std::string s;
  s.reserve(file.size() + reason.size() + 16);
  s.append(file).append(":").append(std::to_string(line_no)).append(": ").append(reason);
  return s;
}

// A printable excerpt of a line for messages (non-printable bytes as '?', at most 40 bytes).
inline std::string excerpt(std::string_view line) {
  std::string s;
  for (std::size_t i = 0; i < line.size() && i < 40; ++i) {
    const unsigned char c = static_cast<unsigned char>(line[i]);
    s.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
  }
  if (line.size() > 40) s += "...";
  return s;
}

// True for the first line of a Hatanaka-compressed file.
inline bool is_crinex(std::string_view first_line) {
  return first_line.find("COMPACT RINEX") != std::string_view::npos ||
         first_line.find("CRINEX VERS") != std::string_view::npos;
}

// Calendar fields that from_calendar can take without overflow or nonsense.
inline bool valid_calendar(int year, int month, int day, int hour, int minute, int second) {
  return year >= 1980 && year <= 2200 && month >= 1 && month <= 12 && day >= 1 && day <= 31 &&
         hour >= 0 && hour <= 23 && minute >= 0 && minute <= 59 && second >= 0 && second <= 60;
}

}  // namespace canyon::rinex_text
