// Pure parser of feature-track files (`canyon sim`'s camera/features.csv, or any front end's
// tracks in the same layout): "t_ns,track_id,u_px,v_px" rows in time order, one frame per t_ns.
// Comment lines (#), blank lines and the header are skipped; a bad row (not 4 fields, not
// numbers, a non-finite pixel, an id or time out of range, a time before the frame being read,
// a line over 256 bytes) is counted and skipped, and the first one is named.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/vision/feature_frame.h"

namespace canyon {

class FeatureCsvParser {
 public:
  // Bytes in any chunking. A frame is complete when a row of a later t_ns arrives: it is
  // appended to *out then.
  void feed(std::string_view bytes, std::vector<vision::FeatureFrame>* out);
  // End of input: the last line (without its newline) and the last frame.
  void finish(std::vector<vision::FeatureFrame>* out);

  std::int64_t rows() const { return rows_; }  // good rows
  std::int64_t bad_lines() const { return bad_; }
  const std::string& first_bad() const { return first_bad_; }  // "line N: why", "" when none

 private:
  static constexpr std::size_t kMaxLine = 256;
  void line(std::string_view text, std::vector<vision::FeatureFrame>* out);
  void bad(const char* why);

  std::string partial_;
  bool overlong_ = false;  // the line being gathered passed kMaxLine
  vision::FeatureFrame frame_;
  bool has_frame_ = false;
  std::int64_t line_no_ = 0;
  std::int64_t rows_ = 0;
  std::int64_t bad_ = 0;
  std::string first_bad_;
};

}  // namespace canyon
