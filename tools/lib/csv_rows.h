// Comma-separated tables with a header row, as canyon's own CSV outputs (sat logs, the
// simulator's labels.csv) write them: columns found by header name, in any order.
#pragma once

#include <cmath>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"

namespace canyon {

// The fields of one line, split at every comma (no quoting: canyon's tables have none).
inline std::vector<std::string_view> split_csv_line(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t b = 0;
  for (;;) {
    const std::size_t e = line.find(',', b);
    out.push_back(line.substr(b, e == std::string_view::npos ? std::string_view::npos : e - b));
    if (e == std::string_view::npos) break;
    b = e + 1;
  }
  return out;
}

inline double csv_to_double(std::string_view s) {
  const std::string tmp(s);
  char* end = nullptr;
  const double v = std::strtod(tmp.c_str(), &end);
  return end == tmp.c_str() ? NAN : v;
}

// Calls fn(values) for every data row with the `need` columns' fields in that order. Blank lines
// and lines starting with '#' are skipped; an Error names `what` and the line of a short row, or
// the column the header lacks.
template <typename Fn>
Result<bool> for_each_row(std::string_view text, std::string_view what,
                          const std::vector<std::string_view>& need, Fn&& fn) {
  std::size_t pos = 0;
  std::vector<int> col(need.size(), -1);
  bool header = true;
  std::size_t line_no = 0;
  while (pos < text.size()) {
    std::size_t e = text.find('\n', pos);
    if (e == std::string_view::npos) e = text.size();
    std::string_view line = text.substr(pos, e - pos);
    pos = e + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.empty() || line.front() == '#') continue;
    const auto f = split_csv_line(line);
    if (header) {
      for (std::size_t k = 0; k < need.size(); ++k) {
        for (std::size_t i = 0; i < f.size(); ++i)
          if (f[i] == need[k]) col[k] = static_cast<int>(i);
        if (col[k] < 0)
          return Error{std::string(what) + ": header has no column '" + std::string(need[k]) + "'"};
      }
      header = false;
      continue;
    }
    std::vector<std::string_view> v(need.size());
    for (std::size_t k = 0; k < need.size(); ++k) {
      if (static_cast<std::size_t>(col[k]) >= f.size())
        return Error{std::string(what) + ":" + std::to_string(line_no) + ": short row"};
      v[k] = f[col[k]];
    }
    fn(v);
  }
  if (header) return Error{std::string(what) + ": empty (no header)"};
  return true;
}

}  // namespace canyon
