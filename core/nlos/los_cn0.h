// The receiver's C/N0 of direct signals per constellation and elevation, learned from the
// satellites the LiDAR map classifies LOS: what a reflected signal's C/N0 is judged against.
#pragma once

#include <array>
#include <cmath>

#include "core/gnss/types.h"

namespace canyon {

// A CNLOS correction assumes one specular reflection, and one reflection costs the signal a
// bounded loss (the surface's Fresnel loss plus the RHCP antenna's rejection of the reversed
// polarisation). A signal that arrives much weaker than that below the LOS level at its
// elevation took a longer route (two facades, a roof edge, foliage) whose delay is not the
// one-bounce delay the map predicts. The LOS level is the receiver's and its antenna's own, so
// it is learned here rather than configured: per constellation (codes and antenna gains differ)
// and 10-deg elevation bin, from the last kWindow signals the map called LOS.
//
// The LOS class holds the NLOS the LiDAR cannot see (signals behind facades above its field of
// view: a third to a half of all NLOS in a deep canyon), and those are weaker, so the level is
// the upper quantile kQuantile of the window, not its median: it stays at the direct signals'
// median while up to a third of the class is such NLOS. With more contamination the level
// sinks and the test passes more corrections, i.e. it falls back to plain CR-WLS, never the
// other way round.
//
// Deterministic and allocation-free (fixed windows; the quantile is taken with a small sort).
class LosCn0Level {
 public:
  static constexpr int kBins = 9;  // 0-10, ..., 80-90 deg
  static constexpr int kWindow = 64;
  static constexpr int kMinSamples = 16;
  static constexpr double kQuantile = 0.75;

  void add(Constellation sys, double el_rad, double cn0_dbhz);
  // The bin's level; a bin with fewer than kMinSamples signals takes the nearest lower bin's
  // (NaN when none has enough).
  double level_dbhz(Constellation sys, double el_rad) const;
  void reset() { bins_ = {}; }

 private:
  struct Bin {
    std::array<double, kWindow> cn0_dbhz{};
    int n = 0;     // samples held (<= kWindow)
    int next = 0;  // ring position of the next sample
  };
  static constexpr int kSystems = 7;  // Constellation values
  static int bin_of(double el_rad);

  std::array<std::array<Bin, kBins>, kSystems> bins_{};
};

}  // namespace canyon
