#include "core/fusion/rtk_ig_stage.h"

#include <algorithm>
#include <cmath>
#include <span>

#include "core/geo/geodesy.h"
#include "core/vision/feature_frame.h"

namespace canyon::fusion {

RtkIgOptions RtkIgOptions::defaults() {
  RtkIgOptions o;
  o.window.resolve_ambiguities = true;
  o.window.newest_covariance = true;
  return o;
}

RtkIgKeyframe::RtkIgKeyframe() : pre(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()) {
  pre.reserve(kRtkIgImuSteps);
}

// --- front half ---

RtkIgFront::RtkIgFront(const RtkIgOptions& options)
    : options_(options),
      wls_(options.rtk.spp),
      front_(rtk::sd_front_end_options(options.rtk)),
      pre_(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), options.noise) {
  spp_.sats.reserve(kMaxSatIndex);
  pre_.reserve(kRtkIgImuSteps);
  if (options.use_camera) {
    if (Result<vision::PinholeCamera> c = vision::PinholeCamera::create(options.camera); c.ok())
      camera_ = *c;
  }
}

void RtkIgFront::take_features(const EpochContext& ctx, RtkIgKeyframe* out) const {
  out->n_visual = 0;
  const vision::FeatureFrame* f = ctx.camera_features;
  if (!camera_ || f == nullptr) return;
  const double offset_s = static_cast<double>(f->t_ns - ctx.rover->t.ns) * 1e-9;
  if (!(std::fabs(offset_s) <= options_.camera_max_offset_s)) return;
  int n = 0;
  for (const vision::FeatureObservation& o : f->features) {
    if (n >= kRtkIgMaxFeatures) break;
    VisualObservation& v = out->visual[static_cast<std::size_t>(n)];
    v.track_id = o.track_id;
    v.xy = camera_->normalized(Eigen::Vector2d(o.u_px, o.v_px));
    n += v.xy.allFinite() ? 1 : 0;
  }
  out->n_visual = n;
}

void RtkIgFront::reset() {
  wls_.reset();
  front_.reset();
  pre_.reset(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  have_sample_ = false;
  started_ = false;
  have_newest_ = false;
}

void RtkIgFront::integrate_to(std::span<const ImuSample> samples, std::int64_t t_ns) {
  for (const ImuSample& s : samples) {
    if (!s.has_accel || !s.has_gyro || s.gnss_time_ns == 0 || s.gnss_time_ns > t_ns) continue;
    if (have_sample_ && s.gnss_time_ns <= last_sample_.gnss_time_ns) continue;
    if (have_sample_ && started_ && s.gnss_time_ns > cursor_ns_) {
      pre_.integrate(last_sample_.accel_m_s2, last_sample_.gyro_rad_s, s.accel_m_s2, s.gyro_rad_s,
                     static_cast<double>(s.gnss_time_ns - cursor_ns_) * 1e-9);
      cursor_ns_ = s.gnss_time_ns;
    }
    last_sample_ = s;
    have_sample_ = true;
  }
  // The last sample held to the epoch (at most one IMU period).
  if (have_sample_ && started_ && t_ns > cursor_ns_) {
    pre_.integrate(last_sample_.accel_m_s2, last_sample_.gyro_rad_s, last_sample_.accel_m_s2,
                   last_sample_.gyro_rad_s, static_cast<double>(t_ns - cursor_ns_) * 1e-9);
    cursor_ns_ = t_ns;
  }
}

bool RtkIgFront::start(const EpochContext& ctx, RtkIgKeyframe* out) {
  if (!have_sample_ || !last_sample_.has_attitude) return false;
  const std::int64_t t_ns = ctx.rover->t.ns;
  t_ref_ns_ = t_ns;
  cursor_ns_ = t_ns;
  out->start = true;
  out->anchor_ecef_m = spp_.ecef_m;
  KeyframeState& first = out->first;
  first = KeyframeState{};
  const Eigen::Quaterniond q = last_sample_.attitude.normalized();
  const EnuAnchor anchor = EnuAnchor::at(spp_.ecef_m);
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
  out->prior = options_.first_keyframe;
  out->prior.position_m = std::sqrt(std::max(spp_.cov_enu_m2.diagonal().maxCoeff(), 1e-4));
  pre_.reset(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  front_.forget_locks();
  started_ = true;
  ++window_id_;
  have_newest_ = false;
  return true;
}

bool RtkIgFront::measure(const EpochContext& ctx, bool may_hand, RtkIgKeyframe* out) {
  wls_.process(ctx, &spp_);
  const bool spp_good = spp_ok();
  const std::int64_t t_ns = ctx.rover->t.ns;
  const bool base_ok = ctx.base != nullptr && ctx.base_station != nullptr &&
                       ctx.base_station->ecef_m.norm() > 6.0e6 &&
                       std::fabs(ctx.rover->t - ctx.base->t) <= options_.rtk.max_base_age_s;
  if (started_ && static_cast<double>(t_ns - last_gnss_ns_) * 1e-9 > options_.max_gap_s) {
    started_ = false;  // too long without GNSS: start again
    have_newest_ = false;
  }
  integrate_to(ctx.imu_samples, t_ns);
  if (!base_ok || !may_hand) return false;  // the code-only fix, as it is
  out->start = false;
  if (!started_) {
    if (!spp_good || !start(ctx, out)) return false;
  } else {
    if (pre_.dt_s() <= 0.0) return false;  // no IMU since the last epoch
    out->pre = pre_;
  }
  out->window_id = window_id_;
  out->seq = ++seq_;
  out->t_ns = t_ns;
  out->t_s = static_cast<double>(t_ns - t_ref_ns_) * 1e-9;
  out->has_tilt = options_.ahrs_tilt_sigma_rad > 0.0 && last_sample_.has_attitude;
  if (out->has_tilt) out->tilt = last_sample_.attitude;
  // The SDs at the code fix (their model's rover range is taken out again by the factors), else
  // at the window's prediction (the newest keyframe known moved by the IMU to the epoch).
  // Without that prediction (the window's solution of the previous keyframe is not back yet:
  // canyond's worker), at the previous keyframe's point.
  Eigen::Vector3d lin = spp_good ? spp_.ecef_m : last_lin_ecef_m_;
  if (!spp_good && have_newest_) {
    EpochLink at;
    at.anchor = anchor_;
    at.lever_arm_m = options_.window.lever_arm_m;
    const KeyframeState pred = propagate_keyframe(newest_, pre_, gravity_m_s2_);
    antenna_ecef<double>(at, pred.pose.data(), pred.motion.data(), link_.data(), &lin, nullptr);
  }
  last_lin_ecef_m_ = lin;
  out->has_gnss = false;
  out->n_sds = 0;
  out->n_slips = 0;
  if (front_.form(ctx, ctx.base_station->ecef_m, lin)) {
    out->n_slips = front_.track(ctx.rover->t, ctx.base->t);
    const std::span<const rtk::SingleDifference> sd = front_.single_differences();
    out->n_sds = static_cast<int>(std::min<std::size_t>(sd.size(), kRtkIgMaxSds));
    std::copy_n(sd.begin(), out->n_sds, out->sds.begin());
    if (options_.exclude_wls_fde && spp_good) {
      for (int i = 0; i < out->n_sds; ++i) {
        rtk::SingleDifference& d = out->sds[static_cast<std::size_t>(i)];
        for (const SatReport& r : spp_.sats)
          if (r.sat == d.sat && r.reason == SatReason::kExcludedFde) d.code_ok = false;
      }
    }
    out->has_gnss = true;
    out->gyro_rad_s = last_sample_.gyro_rad_s;
    last_gnss_ns_ = t_ns;
  }
  // The next keyframe's IMU from here, at the newest biases known (the window's solution for
  // this keyframe replaces them when it comes back before any sample is integrated).
  const Eigen::Vector3d ba = have_newest_ ? newest_.accel_bias() : Eigen::Vector3d::Zero();
  const Eigen::Vector3d bg = have_newest_ ? newest_.gyro_bias() : Eigen::Vector3d::Zero();
  pre_.reset(ba, bg);
  cursor_ns_ = t_ns;
  have_newest_ = false;  // the prediction needs this keyframe's solution
  take_features(ctx, out);
  return true;
}

void RtkIgFront::on_solution(const RtkIgSolution& s) {
  if (s.window_id != window_id_ || !started_) return;  // an older window's
  if (!s.started) {
    started_ = false;  // the window dropped its first keyframe: start again
    have_newest_ = false;
    return;
  }
  if (s.seq != seq_) return;  // newer keyframes are on their way: pre_ is not from this one
  have_newest_ = true;
  newest_ = s.newest;
  link_ = s.link;
  anchor_ = s.anchor;
  gravity_m_s2_ = s.gravity_m_s2;
  if (pre_.dt_s() <= 0.0) pre_.reset(newest_.accel_bias(), newest_.gyro_bias());
}

// --- window half ---

RtkIgWindow::RtkIgWindow(const RtkIgOptions& options)
    : options_(options), window_(options.window) {}

void RtkIgWindow::reset() { window_ = SlidingWindow(options_.window); }

void RtkIgWindow::process(const RtkIgKeyframe& k, RtkIgSolution* out) {
  out->window_id = k.window_id;
  out->seq = k.seq;
  out->t_ns = k.t_ns;
  out->usable = false;
  out->report = {};
  out->n_sds = k.n_sds;
  out->n_slips = k.n_slips;
  out->n_visual = k.n_visual;
  if (k.start) {
    window_ = SlidingWindow(options_.window);
    window_.set_enu_anchor(k.anchor_ecef_m);
    window_.start(k.first, k.prior);
    window_id_ = k.window_id;
  } else if (!window_.started() || k.window_id != window_id_) {
    out->started = false;  // its window is gone
    return;
  } else {
    window_.add_keyframe(k.t_s, k.pre);
  }
  if (k.n_visual > 0) {
    window_.add_visual(
        std::span<const VisualObservation>(k.visual.data(), static_cast<std::size_t>(k.n_visual)));
  }
  if (k.has_tilt) window_.add_tilt(k.tilt, options_.ahrs_tilt_sigma_rad);
  if (k.has_gnss) {
    const ImuPreintegration none(window_.newest().accel_bias(), window_.newest().gyro_bias());
    window_.add_gnss_epoch(
        none, k.gyro_rad_s,
        std::span<const rtk::SingleDifference>(k.sds.data(), static_cast<std::size_t>(k.n_sds)));
  }
  const SolveReport rep = window_.solve();
  out->report = rep;
  if (!rep.usable || k.n_sds == 0) {
    if (k.start) window_ = SlidingWindow(options_.window);
  } else {
    EpochLink at;
    at.anchor = window_.anchor();
    at.lever_arm_m = options_.window.lever_arm_m;
    antenna_ecef<double>(at, window_.newest().pose.data(), window_.newest().motion.data(),
                         window_.link().data(), &out->ecef_m, &out->vel_ecef_m_s);
    out->usable = true;
    out->cov_world_m2 = window_.newest_position_cov();
    out->cov_ok = out->cov_world_m2.allFinite() && out->cov_world_m2.trace() > 0.0;
  }
  out->started = window_.started();
  if (out->started) {
    out->newest = window_.newest();
    out->link = window_.link();
    out->anchor = window_.anchor();
    out->gravity_m_s2 = window_.gravity();
  }
}

void rtk_ig_output(const RtkIgSolution& s, const EpochContext& ctx,
                   const Eigen::Matrix3d& fallback_cov_enu_m2, PositionSolution* out) {
  const SolveReport& rep = s.report;
  out->status = SolutionStatus::kOk;
  out->t = ctx.rover->t;
  out->ecef_m = s.ecef_m;
  out->vel_ecef_m_s = s.vel_ecef_m_s;
  out->has_velocity = true;
  // The window's newest position covariance is in its world frame: rotated by the link's yaw
  // into ENU (the link's own uncertainty is not in it).
  const double c = std::cos(s.link[0]), sn = std::sin(s.link[0]);
  Eigen::Matrix3d rz;
  rz << c, -sn, 0.0, sn, c, 0.0, 0.0, 0.0, 1.0;
  out->cov_enu_m2 =
      s.cov_ok ? Eigen::Matrix3d(rz * s.cov_world_m2 * rz.transpose()) : fallback_cov_enu_m2;
  out->cov_ecef_m2 = s.anchor.enu_to_ecef * out->cov_enu_m2 * s.anchor.enu_to_ecef.transpose();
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
  out->rtk.age_s = ctx.base != nullptr ? ctx.rover->t - ctx.base->t : 0.0;
  out->rtk.n_ambiguities = rep.n_ambiguities;
  out->rtk.n_fixed = rep.n_fixed;
  out->rtk.base_station_id = ctx.base_station != nullptr ? ctx.base_station->station_id : 0;
}

// --- both in line ---

RtkIgStage::RtkIgStage(const RtkIgOptions& options, const MotionHoldOptions& prediction)
    : SnapshotStage(prediction), front_(options), window_(options) {}

void RtkIgStage::reset_solver() {
  front_.reset();
  window_.reset();
  info_ = {};
}

void RtkIgStage::solve(const EpochContext& ctx, PositionSolution* out) {
  info_ = {};
  out->sats.clear();
  if (ctx.rover == nullptr || ctx.ephemerides == nullptr) {
    out->status = SolutionStatus::kNoObservations;
    return;
  }
  const bool handed = front_.measure(ctx, true, &key_);
  *out = front_.spp();
  if (!handed) return;  // the code-only fix
  window_.process(key_, &sol_);
  front_.on_solution(sol_);
  info_.n_sds = sol_.n_sds;
  info_.n_slips = sol_.n_slips;
  info_.n_visual = sol_.n_visual;
  info_.report = sol_.report;
  if (!sol_.usable) return;  // the code-only fix
  info_.window_epoch = true;
  rtk_ig_output(sol_, ctx, front_.spp().cov_enu_m2, out);
}

}  // namespace canyon::fusion
