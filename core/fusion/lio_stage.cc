#include "core/fusion/lio_stage.h"

#include <string_view>

#include "core/geo/geodesy.h"

namespace canyon::fusion {

LioSnapshot snapshot_of(const LioEstimator& lio) {
  LioSnapshot s;
  if (!lio.started()) return s;
  s.placed = lio.placed();
  s.t_ns = lio.newest_t_ns();
  s.world_T_imu = lio.world_T_imu();
  s.velocity_m_s = lio.window().newest().velocity();
  s.position_cov_m2 = lio.position_cov_m2();
  s.distance_since_fix_m = lio.distance_since_fix_m();
  s.odometry_T_imu = lio.odometry_T_imu();
  s.starts = lio.starts();
  return s;
}

void give_fix(LioEstimator* lio, const LioGnssFix& fix) {
  lio->add_position(fix.t_ns, fix.position_m, fix.cov_m2);
  if (fix.has_velocity) lio->add_velocity(fix.t_ns, fix.velocity_m_s, fix.velocity_cov_m2_s2);
}

bool DirectLioLink::latest(LioSnapshot* out) const {
  if (!lio_->started()) return false;
  *out = snapshot_of(*lio_);
  return true;
}

LioAidedStage::LioAidedStage(EstimatorStage* gnss, LioLink* link, const LioStageOptions& options,
                             const MotionHoldOptions& prediction)
    : SnapshotStage(prediction), gnss_(gnss), link_(link), options_(options) {
  gnss_fix_.sats.reserve(kMaxSatIndex);
}

void LioAidedStage::solve(const EpochContext& ctx, PositionSolution* out) {
  gnss_->process(ctx, &gnss_fix_);
  *out = gnss_fix_;
  const bool fix = out->status == SolutionStatus::kOk && out->ecef_m.allFinite();
  if (fix) {
    if (!have_origin_) {
      origin_ecef_m_ = out->ecef_m;
      const Eigen::Vector3d llh = geo::ecef_to_llh(origin_ecef_m_);
      ecef_to_enu_ = geo::ecef_to_enu_rotation(llh.x(), llh.y());
      have_origin_ = true;
    }
    // Enters the LIO with its next scan, so this epoch's output does not include it yet.
    LioGnssFix f;
    f.t_ns = ctx.rover->t.ns;
    f.position_m = ecef_to_enu_ * (out->ecef_m - origin_ecef_m_);
    f.cov_m2 = out->cov_enu_m2;
    if (out->has_velocity) {
      f.has_velocity = true;
      f.velocity_m_s = ecef_to_enu_ * out->vel_ecef_m_s;
      const double s = options_.default_velocity_sigma_m_s;
      f.velocity_cov_m2_s2 =
          out->vel_cov_ecef_m2_s2.isZero()
              ? Eigen::Matrix3d(Eigen::Matrix3d::Identity() * s * s)
              : Eigen::Matrix3d(ecef_to_enu_ * out->vel_cov_ecef_m2_s2 * ecef_to_enu_.transpose());
    }
    link_->add_fix(f);
  }
  LioSnapshot lio;
  if (!have_origin_ || !link_->latest(&lio) || !lio.placed) return;
  const double dt = static_cast<double>(ctx.rover->t.ns - lio.t_ns) * 1e-9;
  if (dt < -0.05 || dt > options_.max_lio_age_s) return;
  const Eigen::Vector3d p_enu = lio.world_T_imu * options_.lever_arm_m + lio.velocity_m_s * dt;
  const Eigen::Matrix3d enu_to_ecef = ecef_to_enu_.transpose();
  if (!fix) {
    ReasonText why;
    const std::string_view inner =
        out->reason.empty() ? to_string(out->status) : out->reason.view();
    why.format("lio: dead reckoning %.0f m since the last fix (%.*s)", lio.distance_since_fix_m,
               static_cast<int>(inner.size()), inner.data());
    out->status = SolutionStatus::kOk;
    out->quality = NavQuality::kDeadReckoning;
    out->reason = why;
    out->n_used = 0;
    out->n_aiding_rows = 0;
    out->t = ctx.rover->t;
    ++lio_dead_reckoning_;
  } else {
    ++lio_fixes_;
  }
  out->ecef_m = origin_ecef_m_ + enu_to_ecef * p_enu;
  out->vel_ecef_m_s = enu_to_ecef * lio.velocity_m_s;
  out->has_velocity = true;
  out->cov_enu_m2 = lio.position_cov_m2;
  out->cov_ecef_m2 = enu_to_ecef * out->cov_enu_m2 * ecef_to_enu_;
}

}  // namespace canyon::fusion
