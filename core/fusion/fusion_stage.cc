#include "core/fusion/fusion_stage.h"

#include <algorithm>
#include <cmath>

#include "core/geo/geodesy.h"

namespace canyon::fusion {

FusionStage::FusionStage(std::unique_ptr<EstimatorStage> gnss, const FusionStageOptions& options,
                         const MotionHoldOptions& prediction)
    : SnapshotStage(prediction),
      gnss_(std::move(gnss)),
      options_(options),
      window_([&] {
        WindowOptions w = options.window;
        w.newest_covariance = true;
        return w;
      }()),
      pre_(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), options.noise) {
  gnss_fix_.sats.reserve(kMaxSatIndex);
}

void FusionStage::reset_solver() {
  gnss_->reset();
  window_ = SlidingWindow(window_.options());
  pre_.reset(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  have_sample_ = false;
}

bool FusionStage::integrate(std::span<const ImuSample> samples) {
  bool any = false;
  for (const ImuSample& s : samples) {
    if (!s.has_accel || !s.has_gyro || s.gnss_time_ns == 0) continue;
    if (have_sample_ && s.gnss_time_ns > last_sample_.gnss_time_ns && window_.started()) {
      const double dt = static_cast<double>(s.gnss_time_ns - last_sample_.gnss_time_ns) * 1e-9;
      any = pre_.integrate(last_sample_.accel_m_s2, last_sample_.gyro_rad_s, s.accel_m_s2,
                           s.gyro_rad_s, dt) ||
            any;
    }
    if (!have_sample_ || s.gnss_time_ns > last_sample_.gnss_time_ns) last_sample_ = s;
    have_sample_ = true;
  }
  return any;
}

void FusionStage::publish(const GnssTime& t, const Eigen::Matrix3d& cov_enu_m2,
                          PositionSolution* out) const {
  const KeyframeState& k = window_.newest();
  const double dt = seconds(t.ns) - k.t_s;
  const Eigen::Vector3d p_enu =
      k.position() + k.velocity() * dt + k.attitude() * window_.options().lever_arm_m;
  const Eigen::Matrix3d enu_to_ecef = ecef_to_enu_.transpose();
  out->ecef_m = origin_ecef_m_ + enu_to_ecef * p_enu;
  out->vel_ecef_m_s = enu_to_ecef * k.velocity();
  out->has_velocity = true;
  out->cov_enu_m2 = cov_enu_m2;
  out->cov_ecef_m2 = enu_to_ecef * cov_enu_m2 * ecef_to_enu_;
}

void FusionStage::solve(const EpochContext& ctx, PositionSolution* out) {
  gnss_->process(ctx, &gnss_fix_);
  *out = gnss_fix_;
  const bool gnss_ok = out->status == SolutionStatus::kOk && out->ecef_m.allFinite();
  const bool imu = integrate(ctx.imu_samples);
  if (!window_.started()) {
    if (!gnss_ok) return;  // the GNSS stage's failure, as it is
    if (!have_sample_ || !last_sample_.has_attitude) {
      out->status = SolutionStatus::kNoObservations;
      out->reason.set("fusion: no IMU attitude yet");
      return;
    }
    // The window starts at the newest IMU sample, on this fix.
    t_ref_ns_ = last_sample_.gnss_time_ns;
    origin_ecef_m_ = out->ecef_m;
    const Eigen::Vector3d llh = geo::ecef_to_llh(origin_ecef_m_);
    ecef_to_enu_ = geo::ecef_to_enu_rotation(llh.x(), llh.y());
    KeyframeState first;
    first.t_s = 0.0;
    const Eigen::Quaterniond q = last_sample_.attitude.normalized();
    const Eigen::Vector3d v = out->has_velocity ? Eigen::Vector3d(ecef_to_enu_ * out->vel_ecef_m_s)
                                                : Eigen::Vector3d::Zero();
    const Eigen::Vector3d p = -(q * window_.options().lever_arm_m);  // the antenna at the origin
    for (int i = 0; i < 3; ++i) {
      first.pose[i] = p(i);
      first.motion[i] = v(i);
    }
    first.pose[3] = q.x();
    first.pose[4] = q.y();
    first.pose[5] = q.z();
    first.pose[6] = q.w();
    KeyframePrior prior = options_.first_keyframe;
    prior.position_m = std::sqrt(std::max(out->cov_enu_m2.diagonal().maxCoeff(), 1e-4));
    window_.start(first, prior);
    window_.add_position(ecef_to_enu_ * (out->ecef_m - origin_ecef_m_), out->cov_enu_m2);
    window_.solve();
    pre_.reset(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
    last_gnss_s_ = 0.0;
    return;  // this epoch's output is the fix itself
  }
  if (!imu || pre_.dt_s() <= 0.0) {
    if (gnss_ok) return;  // no IMU this epoch: the GNSS fix as it is
    out->reason.set("fusion: no IMU samples");
    return;
  }
  const double t_k = seconds(last_sample_.gnss_time_ns);
  window_.add_keyframe(t_k, pre_);
  if (options_.ahrs_tilt_sigma_rad > 0.0 && last_sample_.has_attitude) {
    window_.add_tilt(last_sample_.attitude, options_.ahrs_tilt_sigma_rad);
  }
  if (gnss_ok) {
    // The fix at the keyframe's time (they differ by less than one IMU period).
    const double dt = seconds(ctx.rover->t.ns) - t_k;
    Eigen::Vector3d z = ecef_to_enu_ * (out->ecef_m - origin_ecef_m_);
    if (out->has_velocity) z -= ecef_to_enu_ * out->vel_ecef_m_s * dt;
    window_.add_position(z, out->cov_enu_m2);
  }
  const SolveReport rep = window_.solve();
  pre_.reset(window_.newest().accel_bias(), window_.newest().gyro_bias());
  if (!rep.usable) {
    if (gnss_ok) return;
    out->reason.set("fusion: window solve failed");
    return;
  }
  if (gnss_ok) {
    last_gnss_s_ = t_k;
    publish(ctx.rover->t, out->cov_enu_m2, out);
    return;
  }
  const double dr_s = t_k - last_gnss_s_;
  if (dr_s > options_.max_dead_reckoning_s) {
    ReasonText why;
    why.format("fusion: dead reckoning beyond %.0f s", options_.max_dead_reckoning_s);
    out->reason = why;
    return;
  }
  ReasonText why;
  const std::string_view inner = out->reason.empty() ? to_string(out->status) : out->reason.view();
  why.format("fusion: dead reckoning %.1f s (%.*s)", dr_s, static_cast<int>(inner.size()),
             inner.data());
  out->status = SolutionStatus::kOk;
  out->quality = NavQuality::kDeadReckoning;
  out->reason = why;
  out->n_used = 0;
  out->n_aiding_rows = 0;
  out->t = ctx.rover->t;
  publish(ctx.rover->t, window_.newest_position_cov(), out);
}

}  // namespace canyon::fusion
