#include "core/fusion/rtk_ig_stage.h"

#include <algorithm>
#include <cmath>

#include "core/geo/geodesy.h"

namespace canyon::fusion {

RtkIgOptions RtkIgOptions::defaults() {
  RtkIgOptions o;
  o.window.resolve_ambiguities = true;
  o.window.newest_covariance = true;
  return o;
}

RtkIgStage::RtkIgStage(const RtkIgOptions& options, const MotionHoldOptions& prediction)
    : SnapshotStage(prediction),
      options_(options),
      wls_(options.rtk.spp),
      front_(rtk::sd_front_end_options(options.rtk)),
      window_(options.window),
      pre_(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), options.noise) {
  spp_.sats.reserve(kMaxSatIndex);
}

void RtkIgStage::reset_solver() {
  wls_.reset();
  front_.reset();
  window_ = SlidingWindow(options_.window);
  pre_.reset(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  have_sample_ = false;
  info_ = {};
}

void RtkIgStage::integrate_to(std::span<const ImuSample> samples, std::int64_t t_ns) {
  for (const ImuSample& s : samples) {
    if (!s.has_accel || !s.has_gyro || s.gnss_time_ns == 0 || s.gnss_time_ns > t_ns) continue;
    if (have_sample_ && s.gnss_time_ns <= last_sample_.gnss_time_ns) continue;
    if (have_sample_ && window_.started() && s.gnss_time_ns > cursor_ns_) {
      pre_.integrate(last_sample_.accel_m_s2, last_sample_.gyro_rad_s, s.accel_m_s2, s.gyro_rad_s,
                     static_cast<double>(s.gnss_time_ns - cursor_ns_) * 1e-9);
      cursor_ns_ = s.gnss_time_ns;
    }
    last_sample_ = s;
    have_sample_ = true;
  }
  // The last sample held to the epoch (at most one IMU period).
  if (have_sample_ && window_.started() && t_ns > cursor_ns_) {
    pre_.integrate(last_sample_.accel_m_s2, last_sample_.gyro_rad_s, last_sample_.accel_m_s2,
                   last_sample_.gyro_rad_s, static_cast<double>(t_ns - cursor_ns_) * 1e-9);
    cursor_ns_ = t_ns;
  }
}

bool RtkIgStage::start(const EpochContext& ctx) {
  if (!have_sample_ || !last_sample_.has_attitude) return false;
  window_ = SlidingWindow(options_.window);
  window_.set_enu_anchor(spp_.ecef_m);
  t_ref_ns_ = ctx.rover->t.ns;
  cursor_ns_ = ctx.rover->t.ns;
  KeyframeState first;
  const Eigen::Quaterniond q = last_sample_.attitude.normalized();
  const EnuAnchor& anchor = window_.anchor();
  const Eigen::Matrix3d ecef_to_enu = anchor.enu_to_ecef.transpose();
  const Eigen::Vector3d v = spp_.has_velocity ? Eigen::Vector3d(ecef_to_enu * spp_.vel_ecef_m_s)
                                              : Eigen::Vector3d::Zero();
  const Eigen::Vector3d p = -(q * options_.window.lever_arm_m);  // the antenna at the anchor
  for (int i = 0; i < 3; ++i) {
    first.pose[static_cast<std::size_t>(i)] = p(i);
    first.motion[static_cast<std::size_t>(i)] = v(i);
  }
  first.pose[3] = q.x();
  first.pose[4] = q.y();
  first.pose[5] = q.z();
  first.pose[6] = q.w();
  KeyframePrior prior = options_.first_keyframe;
  prior.position_m = std::sqrt(std::max(spp_.cov_enu_m2.diagonal().maxCoeff(), 1e-4));
  window_.start(first, prior);
  pre_.reset(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  front_.forget_locks();
  return true;
}

void RtkIgStage::solve(const EpochContext& ctx, PositionSolution* out) {
  info_ = {};
  out->sats.clear();
  if (ctx.rover == nullptr || ctx.ephemerides == nullptr) {
    out->status = SolutionStatus::kNoObservations;
    return;
  }
  wls_.process(ctx, &spp_);
  *out = spp_;
  const bool spp_ok = spp_.status == SolutionStatus::kOk && spp_.ecef_m.allFinite();
  const std::int64_t t_ns = ctx.rover->t.ns;
  const bool base_ok = ctx.base != nullptr && ctx.base_station != nullptr &&
                       ctx.base_station->ecef_m.norm() > 6.0e6 &&
                       std::fabs(ctx.rover->t - ctx.base->t) <= options_.rtk.max_base_age_s;
  if (window_.started() && static_cast<double>(t_ns - last_gnss_ns_) * 1e-9 > options_.max_gap_s) {
    window_ = SlidingWindow(options_.window);  // too long without GNSS: start again
  }
  integrate_to(ctx.imu_samples, t_ns);
  if (!base_ok) return;  // the code-only fix, as it is
  bool first = false;
  if (!window_.started()) {
    if (!spp_ok || !start(ctx)) return;
    first = true;
  } else {
    if (pre_.dt_s() <= 0.0) return;  // no IMU since the last epoch
    window_.add_keyframe(static_cast<double>(t_ns - t_ref_ns_) * 1e-9, pre_);
  }
  if (options_.ahrs_tilt_sigma_rad > 0.0 && last_sample_.has_attitude)
    window_.add_tilt(last_sample_.attitude, options_.ahrs_tilt_sigma_rad);
  // The SDs at the code fix (their model's rover range is taken out again by the factors), else
  // at the window's prediction.
  Eigen::Vector3d lin = spp_.ecef_m;
  if (!spp_ok) {
    EpochLink at;
    at.anchor = window_.anchor();
    at.lever_arm_m = options_.window.lever_arm_m;
    antenna_ecef<double>(at, window_.newest().pose.data(), window_.newest().motion.data(),
                         window_.link().data(), &lin, nullptr);
  }
  const ImuPreintegration none(window_.newest().accel_bias(), window_.newest().gyro_bias());
  if (front_.form(ctx, ctx.base_station->ecef_m, lin)) {
    info_.n_slips = front_.track(ctx.rover->t, ctx.base->t);
    info_.n_sds = static_cast<int>(front_.single_differences().size());
    window_.add_gnss_epoch(none, last_sample_.gyro_rad_s, front_.single_differences());
    last_gnss_ns_ = t_ns;
  }
  const SolveReport rep = window_.solve();
  pre_.reset(window_.newest().accel_bias(), window_.newest().gyro_bias());
  cursor_ns_ = t_ns;
  info_.report = rep;
  if (!rep.usable || info_.n_sds == 0) {
    if (first) window_ = SlidingWindow(options_.window);
    return;  // the code-only fix
  }
  EpochLink at;
  at.anchor = window_.anchor();
  at.lever_arm_m = options_.window.lever_arm_m;
  Eigen::Vector3d ecef, vel;
  antenna_ecef<double>(at, window_.newest().pose.data(), window_.newest().motion.data(),
                       window_.link().data(), &ecef, &vel);
  info_.window_epoch = true;
  out->status = SolutionStatus::kOk;
  out->t = ctx.rover->t;
  out->ecef_m = ecef;
  out->vel_ecef_m_s = vel;
  out->has_velocity = true;
  // The window's newest position covariance is in its world frame: rotated by the link's yaw
  // into ENU (the link's own uncertainty is not in it).
  const double c = std::cos(window_.link()[0]), s = std::sin(window_.link()[0]);
  Eigen::Matrix3d rz;
  rz << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
  const Eigen::Matrix3d cov_world = window_.newest_position_cov();
  out->cov_enu_m2 = cov_world.allFinite() && cov_world.trace() > 0.0
                        ? Eigen::Matrix3d(rz * cov_world * rz.transpose())
                        : spp_.cov_enu_m2;
  out->cov_ecef_m2 = at.anchor.enu_to_ecef * out->cov_enu_m2 * at.anchor.enu_to_ecef.transpose();
  out->quality = rep.fixed ? NavQuality::kRtkFixed : NavQuality::kRtkFloat;
  out->reason.clear();
  if (rep.fix_rejected) {
    out->reason.set("fix rejected by the residual test");
  } else if (!rep.fixed && rep.n_ambiguities > 0) {
    out->reason.format("float, ratio %.2f, success rate %.3f, ADOP %.3f", rep.ratio,
                       rep.success_rate, rep.adop_float_cycles);
  }
  out->rtk.valid = true;
  out->rtk.ratio = rep.ratio;
  out->rtk.success_rate = rep.success_rate;
  out->rtk.age_s = ctx.rover->t - ctx.base->t;
  out->rtk.n_ambiguities = rep.n_ambiguities;
  out->rtk.n_fixed = rep.n_fixed;
  out->rtk.base_station_id = ctx.base_station->station_id;
}

}  // namespace canyon::fusion
