// A stage whose state is its last solution (WLS, CR-WLS, RTK, RTK-NE): process() is the
// derived stage's solve(), and every finite kOk solution becomes the state that predict() moves
// forward with MotionHold (constant velocity, turned by the IMU heading change since the
// solution when both IMU samples carry an attitude).
#pragma once

#include "core/estimator/motion_hold.h"
#include "core/estimator/stage.h"

namespace canyon {

class SnapshotStage : public EstimatorStage {
 public:
  void process(const EpochContext& ctx, PositionSolution* out) final;
  void reset() final;
  bool predict(GnssTime t, const ImuSample* imu, PositionSolution* out,
               PredictionInfo* info) const final;

 protected:
  explicit SnapshotStage(const MotionHoldOptions& prediction) : hold_(prediction) {}
  // One epoch's solution, with the contract of EstimatorStage::process().
  virtual void solve(const EpochContext& ctx, PositionSolution* out) = 0;
  // Forget the solver's history (reset() also forgets the state predict() moves).
  virtual void reset_solver() = 0;

 private:
  MotionHold hold_;
};

}  // namespace canyon
