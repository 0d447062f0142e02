// RTK-NE: seed A's NLOS classification (the LiDAR map of the epoch) in front of the RTK stage.
// The satellites the map classifies NLOS leave the double differences (and their weights and
// corrections reach the RTK stage's seeding WLS); with no map it is the plain RTK stage.
#pragma once

#include <string_view>

#include "core/estimator/snapshot_stage.h"
#include "core/estimator/stage.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "core/nlos/aided_wls.h"

namespace canyon {

class NlosAidedRtk final : public SnapshotStage {
 public:
  // `classify` decides the classes (its mode: r-wls de-weights every NLOS, so all of them leave
  // the DDs; cr-wls keeps the corrected ones at cnlos_weight_scale).
  NlosAidedRtk(const rtk::RtkOptions& rtk, const NlosStageOptions& classify,
               const MotionHoldOptions& prediction = MotionHoldOptions{});

  std::string_view name() const override { return "rtk-ne"; }
  // ctx.lidar_map: this epoch's map (null: RTK without NLOS exclusion); ctx.base, base_station
  // as for RtkStage.

  void set_initial_position(const Eigen::Vector3d& ecef_m);
  const rtk::RtkStage& rtk() const { return rtk_; }
  const NlosAidedWls& classifier() const { return classify_; }
  // The classifier's NLOS-aided WLS of the epoch when it has one, else the RTK stage's WLS.
  const PositionSolution* snapshot_fix() const override {
    return classified_.status == SolutionStatus::kOk ? &classified_ : rtk_.snapshot_fix();
  }

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;

  NlosAidedWls classify_;
  rtk::RtkStage rtk_;
  PositionSolution classified_;  // the classifier's own (aided WLS) fix, scratch
};

}  // namespace canyon
