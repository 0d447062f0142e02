#include "core/estimator/snapshot_stage.h"

namespace canyon {

void SnapshotStage::process(const EpochContext& ctx, PositionSolution* out) {
  solve(ctx, out);
  if (out->status == SolutionStatus::kOk && out->ecef_m.allFinite() &&
      out->cov_enu_m2.allFinite()) {
    hold_.on_fix(*out, out->t.ns, ctx.imu);
  }
}

void SnapshotStage::reset() {
  reset_solver();
  hold_.reset();
}

bool SnapshotStage::predict(GnssTime t, const ImuSample* imu, PositionSolution* out,
                            PredictionInfo* info) const {
  return hold_.predict(t.ns, imu, out, &info->dt_s, &info->used_imu);
}

}  // namespace canyon
