#include "core/nlos/aided_rtk.h"

namespace canyon {

NlosAidedRtk::NlosAidedRtk(const rtk::RtkOptions& rtk, const NlosStageOptions& classify,
                           const MotionHoldOptions& prediction)
    : SnapshotStage(prediction), classify_(classify), rtk_(rtk) {
  classified_.sats.reserve(kMaxSatIndex);
}

void NlosAidedRtk::reset_solver() {
  classify_.reset();
  rtk_.reset();
}

void NlosAidedRtk::set_initial_position(const Eigen::Vector3d& ecef_m) {
  classify_.set_initial_position(ecef_m);
  rtk_.set_initial_position(ecef_m);
}

void NlosAidedRtk::solve(const EpochContext& ctx, PositionSolution* out) {
  if (ctx.lidar_map == nullptr || ctx.lidar_map->map == nullptr) {
    classified_.status = SolutionStatus::kNoObservations;  // this epoch has no classifier fix
    rtk_.process(ctx, out);
    return;
  }
  classify_.process(ctx, &classified_);
  EpochContext aided = ctx;
  aided.aiding = &classify_.aiding();
  rtk_.process(aided, out);
}

}  // namespace canyon
