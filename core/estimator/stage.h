// The estimator stage interface: WLS today, RTK and the Ceres sliding window beside it later.
#pragma once

#include <string_view>

#include "core/gnss/solution.h"
#include "core/gnss/types.h"

namespace canyon {

class EphemerisStore;

// Everything a stage may use for one rover epoch. Optional aiding inputs are null when absent.
struct EpochContext {
  const ObsEpoch* rover = nullptr;
  const EphemerisStore* ephemerides = nullptr;
  const ObsEpoch* base = nullptr;  // RTK base epoch (later stages)
  // Per-satellite external classification (e.g. LiDAR NLOS), indexed by SatId::index(); may be null.
  const void* aiding = nullptr;
};

// A stage turns an epoch into a solution. It keeps whatever state it needs between epochs
// (previous fix as the linearisation point, filters), allocates nothing on the hot path after
// its first epochs, throws nothing, and always fills `out->status` with the reason when it fails.
class EstimatorStage {
 public:
  virtual ~EstimatorStage() = default;
  virtual std::string_view name() const = 0;
  virtual void process(const EpochContext& ctx, PositionSolution* out) = 0;
  virtual void reset() = 0;
};

}  // namespace canyon
