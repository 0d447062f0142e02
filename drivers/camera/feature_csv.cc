// Feature-track CSV parser (see feature_csv.h).
#include "drivers/camera/feature_csv.h"

#include <charconv>
#include <cmath>
#include <utility>

namespace canyon {
namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) {
    s.remove_suffix(1);
  }
  return s;
}

template <typename T>
bool parse_number(std::string_view s, T* out) {
  s = trim(s);
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  const auto r = std::from_chars(s.data(), end, *out);
  return r.ec == std::errc() && r.ptr == end;
}

}  // namespace

void FeatureCsvParser::bad(const char* why) {
  ++bad_;
  if (first_bad_.empty()) first_bad_ = "line " + std::to_string(line_no_) + ": " + why;
}

void FeatureCsvParser::line(std::string_view text, std::vector<vision::FeatureFrame>* out) {
  ++line_no_;
  text = trim(text);
  if (text.empty() || text.front() == '#') return;
  if (text.rfind("t_ns", 0) == 0) return;  // the header
  std::string_view f[4];
  int n = 0;
  while (n < 4) {
    const std::size_t comma = text.find(',');
    f[n++] = text.substr(0, comma);
    if (comma == std::string_view::npos) {
      text = {};
      break;
    }
    text.remove_prefix(comma + 1);
  }
  if (n != 4 || !text.empty()) {
    bad("expected 4 fields t_ns,track_id,u_px,v_px");
    return;
  }
  std::int64_t t_ns = 0;
  std::uint64_t id = 0;
  double u = 0.0, v = 0.0;
  if (!parse_number(f[0], &t_ns) || t_ns < 0) {
    bad("t_ns is not a non-negative integer");
    return;
  }
  if (!parse_number(f[1], &id)) {
    bad("track_id is not a non-negative integer");
    return;
  }
  if (!parse_number(f[2], &u) || !parse_number(f[3], &v) || !std::isfinite(u) ||
      !std::isfinite(v) || std::fabs(u) > 1e6 || std::fabs(v) > 1e6) {
    bad("u_px / v_px is not a finite number within 1e6 px");
    return;
  }
  if (has_frame_ && t_ns < frame_.t_ns) {
    bad("t_ns before the frame being read (rows must be in time order)");
    return;
  }
  if (has_frame_ && t_ns != frame_.t_ns) {
    out->push_back(std::move(frame_));
    frame_ = vision::FeatureFrame{};
    has_frame_ = false;
  }
  if (!has_frame_) {
    frame_.t_ns = t_ns;
    frame_.features.clear();
    has_frame_ = true;
  }
  frame_.features.push_back({id, u, v});
  ++rows_;
}

void FeatureCsvParser::feed(std::string_view bytes, std::vector<vision::FeatureFrame>* out) {
  while (!bytes.empty()) {
    const std::size_t nl = bytes.find('\n');
    const std::string_view piece = bytes.substr(0, nl);
    if (!overlong_) {
      if (partial_.size() + piece.size() > kMaxLine) {
        overlong_ = true;
        partial_.clear();
      } else {
        partial_.append(piece);
      }
    }
    if (nl == std::string_view::npos) return;
    bytes.remove_prefix(nl + 1);
    if (overlong_) {
      ++line_no_;
      bad("line longer than 256 bytes");
      overlong_ = false;
    } else {
      line(partial_, out);
    }
    partial_.clear();
  }
}

void FeatureCsvParser::finish(std::vector<vision::FeatureFrame>* out) {
  if (overlong_) {
    ++line_no_;
    bad("line longer than 256 bytes");
    overlong_ = false;
  } else if (!partial_.empty()) {
    line(partial_, out);
  }
  partial_.clear();
  if (has_frame_) {
    out->push_back(std::move(frame_));
    frame_ = vision::FeatureFrame{};
    has_frame_ = false;
  }
}

}  // namespace canyon
