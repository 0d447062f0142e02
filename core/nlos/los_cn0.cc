// LOS C/N0 level per constellation and elevation bin (see los_cn0.h).
#include "core/nlos/los_cn0.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace canyon {

int LosCn0Level::bin_of(double el_rad) {
  const double el_deg = el_rad * 180.0 / std::numbers::pi;
  return std::clamp(static_cast<int>(el_deg / 10.0), 0, kBins - 1);
}

void LosCn0Level::add(Constellation sys, double el_rad, double cn0_dbhz) {
  const auto s = static_cast<std::size_t>(sys);
  if (s >= bins_.size() || !(cn0_dbhz > 0.0) || !(el_rad > 0.0)) return;
  Bin& b = bins_[s][static_cast<std::size_t>(bin_of(el_rad))];
  b.cn0_dbhz[static_cast<std::size_t>(b.next)] = cn0_dbhz;
  b.next = (b.next + 1) % kWindow;
  b.n = std::min(b.n + 1, kWindow);
}

double LosCn0Level::level_dbhz(Constellation sys, double el_rad) const {
  const auto s = static_cast<std::size_t>(sys);
  if (s >= bins_.size() || !(el_rad > 0.0)) return NAN;
  // A bin the street has not shown enough LOS signals in borrows the nearest lower one: the
  // LOS level rises with elevation, so that level is lower and the test only more lenient.
  int i = bin_of(el_rad);
  while (i >= 0 && bins_[s][static_cast<std::size_t>(i)].n < kMinSamples) --i;
  if (i < 0) return NAN;
  const Bin& b = bins_[s][static_cast<std::size_t>(i)];
  std::array<double, kWindow> v = b.cn0_dbhz;
  const auto k = static_cast<int>(std::lround(kQuantile * (b.n - 1)));
  std::nth_element(v.begin(), v.begin() + k, v.begin() + b.n);
  return v[static_cast<std::size_t>(k)];
}

}  // namespace canyon
