// libFuzzer target: arbitrary bytes through the feature-track CSV parser, whole and split at a
// chosen point; the frames must come out in time order with finite pixels, and both feeds agree.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "drivers/camera/feature_csv.h"

namespace {

void check(const std::vector<canyon::vision::FeatureFrame>& frames) {
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].features.empty() || frames[i].t_ns < 0) __builtin_trap();
    if (i > 0 && frames[i].t_ns <= frames[i - 1].t_ns) __builtin_trap();
    for (const canyon::vision::FeatureObservation& f : frames[i].features) {
      if (!std::isfinite(f.u_px) || !std::isfinite(f.v_px)) __builtin_trap();
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  canyon::FeatureCsvParser whole;
  std::vector<canyon::vision::FeatureFrame> a;
  whole.feed(all, &a);
  whole.finish(&a);
  check(a);
  const std::size_t cut = size == 0 ? 0 : data[0] % (size + 1);
  canyon::FeatureCsvParser split;
  std::vector<canyon::vision::FeatureFrame> b;
  split.feed(all.substr(0, cut), &b);
  split.feed(all.substr(cut), &b);
  split.finish(&b);
  check(b);
  if (a.size() != b.size() || whole.rows() != split.rows() ||
      whole.bad_lines() != split.bad_lines()) {
    __builtin_trap();
  }
  return 0;
}
