#include "core/fusion/lio.h"

#include <algorithm>
#include <cmath>

namespace canyon::fusion {
namespace {

Eigen::Isometry3d pose_of(const KeyframeState& s) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = s.attitude().normalized().toRotationMatrix();
  t.translation() = s.position();
  return t;
}

// The sample's measurement at t_ns, linear between a and b.
void interpolate(const ImuSample& a, const ImuSample& b, std::int64_t t_ns, Eigen::Vector3d* acc,
                 Eigen::Vector3d* gyr) {
  const double span = static_cast<double>(b.gnss_time_ns - a.gnss_time_ns);
  const double u =
      span > 0.0 ? std::clamp(static_cast<double>(t_ns - a.gnss_time_ns) / span, 0.0, 1.0) : 0.0;
  *acc = a.accel_m_s2 + u * (b.accel_m_s2 - a.accel_m_s2);
  *gyr = a.gyro_rad_s + u * (b.gyro_rad_s - a.gyro_rad_s);
}

}  // namespace

bool LioEstimator::placed() const {
  return started() && offset_cov_m2_.maxCoeff() < 0.5 * kUnplacedVariance;
}

bool LioOptions::is_valid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error != nullptr) *error = m;
    return false;
  };
  if (window.max_keyframes < 2) return fail("lio: window.max_keyframes must be >= 2");
  if (!(point_sigma_m > 0.0)) return fail("lio: point_sigma_m must be > 0");
  if (!(huber_m > 0.0)) return fail("lio: huber_m must be > 0");
  if (max_matches_per_scan < 10) return fail("lio: max_matches_per_scan must be >= 10");
  if (association_rounds < 1 || association_rounds > 10) {
    return fail("lio: association_rounds must be in [1, 10]");
  }
  if (start_iterations < 1 || start_iterations > 1000) {
    return fail("lio: start_iterations must be in [1, 1000]");
  }
  if (!(keyframe_spacing_m >= 0.0)) return fail("lio: keyframe_spacing_m must be >= 0");
  if (!(max_position_offset_s > 0.0)) return fail("lio: max_position_offset_s must be > 0");
  if (!(drift_sigma_fraction > 0.0)) return fail("lio: drift_sigma_fraction must be > 0");
  if (!(position_gate_chi2 > 0.0)) return fail("lio: position_gate_chi2 must be > 0");
  if (!(map_shift_m >= 0.0)) return fail("lio: map_shift_m must be >= 0");
  if (!(max_scan_gap_s > 0.0)) return fail("lio: max_scan_gap_s must be > 0");
  if (ahrs_tilt_sigma_rad < 0.0) return fail("lio: ahrs_tilt_sigma_rad must be >= 0");
  if (!(vehicle.lateral_sigma_m_s >= 0.0) || !(vehicle.vertical_sigma_m_s >= 0.0)) {
    return fail("lio: vehicle.lateral_sigma_m_s and vertical_sigma_m_s must be >= 0 (0 = off)");
  }
  std::string e;
  if (!deskew.is_valid(&e) || !map.is_valid(&e) || !match.is_valid(&e)) return fail("lio: " + e);
  return true;
}

LioEstimator::LioEstimator(const LioOptions& options, const Eigen::Isometry3d& imu_T_lidar)
    : options_(options),
      imu_T_lidar_(imu_T_lidar),
      window_(options.window),
      pre_(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), options.noise),
      voxel_(options.voxel),
      ground_voxel_(options.ground_voxel),
      ground_filter_(options.ground),
      map_(options.map),
      slots_(static_cast<std::size_t>(std::max(1.0, options.map.window_scans))) {}

void LioEstimator::start(std::int64_t t_ns, const KeyframeState& state,
                         const KeyframePrior& prior) {
  t0_ns_ = t_ns;
  newest_ns_ = t_ns;
  KeyframeState s = state;
  s.t_s = 0.0;
  window_ = SlidingWindow(options_.window);
  window_.start(s, prior);
  map_.clear();
  target_stale_ = true;
  slot_head_ = 0;
  slot_count_ = 0;
  distance_since_fix_m_ = 0.0;
  offset_m_.setZero();
  offset_cov_m2_ = Eigen::Matrix3d::Identity() * prior.position_m * prior.position_m;
  shift_total_m_.setZero();
  ++starts_;
}

void LioEstimator::add_imu(const ImuSample& sample) {
  if (!sample.has_accel || !sample.has_gyro || sample.gnss_time_ns == 0) return;
  if (!imu_.empty() && sample.gnss_time_ns <= imu_.back().gnss_time_ns) return;
  imu_.push_back(sample);
  // Before the window starts, keep only the newest (its attitude may start it).
  if (!started()) {
    while (imu_.size() > 2) imu_.pop_front();
  }
}

void LioEstimator::add_imu_through(std::span<const ImuSample> sorted, std::size_t* next,
                                   std::int64_t t_end_ns) {
  while (*next < sorted.size()) {
    const ImuSample& s = sorted[(*next)++];
    add_imu(s);
    if (s.gnss_time_ns > t_end_ns) break;
  }
}

void LioEstimator::add_position(std::int64_t t_ns, const Eigen::Vector3d& position_m,
                                const Eigen::Matrix3d& cov_m2) {
  pending_.push_back(PendingPosition{t_ns, position_m, cov_m2});
}

void LioEstimator::add_velocity(std::int64_t t_ns, const Eigen::Vector3d& velocity_m_s,
                                const Eigen::Matrix3d& cov_m2_s2) {
  if (!velocity_m_s.allFinite()) return;
  last_velocity_ = Velocity{true, t_ns, velocity_m_s, cov_m2_s2};
}

Eigen::Isometry3d LioEstimator::world_T_imu() const {
  if (!started()) return Eigen::Isometry3d::Identity();
  Eigen::Isometry3d t = pose_of(window_.newest());
  t.translation() += offset_m_;
  return t;
}

std::int64_t LioEstimator::newest_t_ns() const { return newest_ns_; }

Eigen::Isometry3d LioEstimator::odometry_T_imu() const {
  if (!started()) return Eigen::Isometry3d::Identity();
  Eigen::Isometry3d t = pose_of(window_.newest());
  t.translation() -= shift_total_m_;
  return t;
}

Eigen::Matrix3d LioEstimator::position_cov_m2() const {
  return window_.newest_position_cov() + offset_cov_m2_;
}

bool LioEstimator::update_offset(const Eigen::Vector3d& position_m, const Eigen::Matrix3d& cov_m2) {
  // z = p_map + d + noise: innovation against the window's newest antenna position.
  const KeyframeState& k = window_.newest();
  const Eigen::Vector3d antenna = k.position() + k.attitude() * options_.window.lever_arm_m;
  const Eigen::Vector3d nu = position_m - antenna - offset_m_;
  const Eigen::Matrix3d s = offset_cov_m2_ + cov_m2 + window_.newest_position_cov();
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(s);
  if (ldlt.info() != Eigen::Success) return false;
  if (nu.dot(ldlt.solve(nu)) > options_.position_gate_chi2) return false;
  const Eigen::Matrix3d gain = offset_cov_m2_ * ldlt.solve(Eigen::Matrix3d::Identity());
  offset_m_ += gain * nu;
  const Eigen::Matrix3d p = (Eigen::Matrix3d::Identity() - gain) * offset_cov_m2_;
  offset_cov_m2_ = 0.5 * (p + p.transpose());
  return true;
}

void LioEstimator::feed_back_offset() {
  const Eigen::Vector3d d = offset_m_;
  window_.translate(d);
  map_.clear();
  target_stale_ = true;
  for (std::size_t i = 0; i < slot_count_; ++i) {
    MapSlot& slot = slots_[(slot_head_ + i) % slots_.size()];
    slot.world_T_lidar.translation() += d;
    map_.insert(slot.obstacles, slot.ground, slot.world_T_lidar, false);
  }
  slot_origin_m_ += d;
  shift_total_m_ += d;
  ++map_shifts_;
  offset_m_.setZero();
}

double LioEstimator::integrate_to(std::int64_t t_end) {
  const Eigen::Quaterniond q0 = window_.newest().attitude().normalized();
  attitude_.clear();
  attitude_.push_back(AttitudeSample{newest_ns_, q0});
  std::int64_t t = newest_ns_;
  Eigen::Vector3d a0, g0, a1, g1;
  auto step = [&](std::int64_t t1) {
    pre_.integrate(a0, g0, a1, g1, static_cast<double>(t1 - t) * 1e-9);
    t = t1;
    attitude_.push_back(AttitudeSample{t, q0 * Eigen::Quaterniond(pre_.delta_r())});
  };
  if (!imu_.empty() && imu_.front().gnss_time_ns > t) {
    // No sample before the keyframe: the first one is held back to it.
    a0 = a1 = imu_.front().accel_m_s2;
    g0 = g1 = imu_.front().gyro_rad_s;
    step(std::min(imu_.front().gnss_time_ns, t_end));
  }
  for (std::size_t i = 0; i + 1 < imu_.size() && t < t_end; ++i) {
    const ImuSample& a = imu_[i];
    const ImuSample& b = imu_[i + 1];
    if (b.gnss_time_ns <= t) continue;
    const std::int64_t t1 = std::min(b.gnss_time_ns, t_end);
    interpolate(a, b, t, &a0, &g0);
    interpolate(a, b, t1, &a1, &g1);
    step(t1);
  }
  double held_s = 0.0;
  if (t < t_end && !imu_.empty()) {
    a0 = a1 = imu_.back().accel_m_s2;
    g0 = g1 = imu_.back().gyro_rad_s;
    held_s = static_cast<double>(t_end - t) * 1e-9;
    step(t_end);
  }
  return held_s;
}

void LioEstimator::associate(std::vector<PlaneMatch>* out) {
  out->clear();
  const Eigen::Isometry3d world_T_lidar = pose_of(window_.newest()) * imu_T_lidar_;
  const std::size_t stride = std::max<std::size_t>(
      1, source_.size() / static_cast<std::size_t>(options_.max_matches_per_scan));
  const double reach = options_.match.max_correspondence_m;
  for (std::size_t i = 0; i < source_.size(); i += stride) {
    const Eigen::Vector3d x_l = source_[i].cast<double>();
    const Eigen::Vector3d y = world_T_lidar * x_l;
    Eigen::Vector3d n;
    double d = 0.0;
    if (!target_.match(y.cast<float>(), options_.match, &n, &d)) continue;
    const double e = std::abs(n.dot(y) + d);
    if (e > reach) continue;
    const double robust = e <= options_.huber_m ? 1.0 : options_.huber_m / e;
    out->push_back(
        PlaneMatch{imu_T_lidar_ * x_l, n, d, std::sqrt(robust) / options_.point_sigma_m});
  }
}

LioScanReport LioEstimator::add_scan(const PointCloud& cloud) {
  LioScanReport rep;
  const std::int64_t t_ref = scan_end_ns(cloud);
  rep.t_ns = t_ref;
  const bool gap = started() && static_cast<double>(cloud.t_start_mono_ns - newest_ns_) * 1e-9 >
                                    options_.max_scan_gap_s;
  if (!started() || gap) {
    // At the scan's first point, level with the IMU's attitude output when it has one. After a
    // gap (a LiDAR dropout, a recording in pieces) the IMU alone cannot bridge, so the window
    // and the map start over there, unplaced until the next GNSS position.
    while (imu_.size() >= 2 && imu_[1].gnss_time_ns <= cloud.t_start_mono_ns) imu_.pop_front();
    KeyframeState s;
    for (const ImuSample& x : imu_) {
      if (!x.has_attitude || x.gnss_time_ns < cloud.t_start_mono_ns) continue;
      const Eigen::Quaterniond q = x.attitude.normalized();
      s.pose[3] = q.x();
      s.pose[4] = q.y();
      s.pose[5] = q.z();
      s.pose[6] = q.w();
      break;
    }
    KeyframePrior prior = options_.first_keyframe;
    const Velocity& v = last_velocity_;
    if (v.valid && std::abs(static_cast<double>(cloud.t_start_mono_ns - v.t_ns)) * 1e-9 <=
                       options_.max_velocity_age_s) {
      for (int i = 0; i < 3; ++i) s.motion[i] = v.v_m_s(i);
      prior.velocity_m_s = std::max(0.05, std::sqrt(std::max(0.0, v.cov.diagonal().maxCoeff())));
    }
    start(cloud.t_start_mono_ns, s, prior);
    // The origin is arbitrary: the first GNSS position places the map wherever it is.
    offset_cov_m2_ = Eigen::Matrix3d::Identity() * kUnplacedVariance;
    pending_.clear();
    rep.started = true;
    rep.restarted = gap;
    if (gap) ++restarts_;
  }
  if (t_ref <= newest_ns_) return rep;  // not after the newest keyframe: nothing to add

  const KeyframeState& k = window_.newest();
  pre_.reset(k.accel_bias(), k.gyro_bias());
  rep.imu_extrapolated_s = integrate_to(t_ref);
  const KeyframeState pred = window_.propagate(pre_);

  DeskewMotion motion;
  motion.attitude = attitude_;
  motion.body_T_lidar = imu_T_lidar_;
  motion.velocity_enu_m_s = 0.5 * (k.velocity() + pred.velocity());
  motion.t_ref_ns = t_ref;
  rep.deskew = deskew_scan(cloud, motion, options_.deskew, &deskewed_);
  const Eigen::Matrix3d r_wl =
      pred.attitude().normalized().toRotationMatrix() * imu_T_lidar_.linear();
  ground_filter_.split(deskewed_, r_wl, &split_);
  voxel_.filter(split_.obstacles, &obstacles_);
  ground_voxel_.filter(split_.ground, &ground_);
  source_.assign(obstacles_.begin(), obstacles_.end());
  source_.insert(source_.end(), ground_.begin(), ground_.end());
  rep.source_points = static_cast<int>(std::min<std::size_t>(
      source_.size(), static_cast<std::size_t>(options_.max_matches_per_scan)));

  const Eigen::Vector3d p_before = k.position();
  window_.add_keyframe(seconds(t_ref), pre_);
  newest_ns_ = t_ref;
  if (options_.ahrs_tilt_sigma_rad > 0.0 && !imu_.empty() && imu_.back().has_attitude) {
    window_.add_tilt(imu_.back().attitude.normalized(), options_.ahrs_tilt_sigma_rad);
  }
  const VehicleMotionOptions& vo = options_.vehicle;
  if ((vo.lateral_sigma_m_s > 0.0 || vo.vertical_sigma_m_s > 0.0) && pre_.dt_s() > 0.0) {
    VehicleConstraint c;
    c.imu_R_vehicle = vo.imu_T_vehicle.linear();
    c.imu_p_vehicle_m = vo.imu_T_vehicle.translation();
    // The interval's mean body rate (the preintegration removed the gyro bias).
    c.body_rate_rad_s = so3_log(pre_.delta_r()) / pre_.dt_s();
    c.lateral_sigma_m_s = vo.lateral_sigma_m_s;
    c.vertical_sigma_m_s = vo.vertical_sigma_m_s;
    window_.set_vehicle_constraint(c);
  }

  const int newest = window_.size() - 1;
  if (map_.scans() > 0) {
    if (target_stale_) {
      // The map changes only when a keyframe slot enters it (or the feedback moves it): the
      // search grid and its cached plane normals serve every scan in between.
      map_.icp_targets(&targets_);
      target_.build(targets_);
      target_stale_ = false;
    }
    for (int r = 0; r < options_.association_rounds; ++r) {
      associate(&matches_);
      window_.set_lidar(newest, LidarScanCost(matches_, window_.newest().position()));
      const bool last = r + 1 == options_.association_rounds;
      rep.solve =
          window_.solve(last ? SlidingWindow::Marginalize::kYes : SlidingWindow::Marginalize::kNo);
      ++rep.rounds;
    }
    rep.matches = static_cast<int>(matches_.size());
    for (const PlaneMatch& m : matches_)
      rep.wall_matches += std::abs(m.normal_world.z()) < 0.5 ? 1 : 0;
  } else {
    // A start (the map is empty only then): to convergence (LioOptions::start_iterations).
    rep.solve = window_.solve(SlidingWindow::Marginalize::kYes, options_.start_iterations);
  }

  // The map offset: drift grows with the distance driven (sigma linear in it), then the GNSS
  // positions up to this keyframe, moved to its time along its velocity (later ones wait).
  const double d_old = distance_since_fix_m_;
  distance_since_fix_m_ += (window_.newest().position() - p_before).norm();
  const double f = options_.drift_sigma_fraction;
  offset_cov_m2_ += Eigen::Matrix3d::Identity() * f * f *
                    (distance_since_fix_m_ * distance_since_fix_m_ - d_old * d_old);
  const Eigen::Vector3d v = window_.newest().velocity();
  std::size_t kept = 0;
  for (const PendingPosition& p : pending_) {
    if (p.t_ns > t_ref) {
      pending_[kept++] = p;
      continue;
    }
    const double dt = static_cast<double>(p.t_ns - t_ref) * 1e-9;
    if (-dt > options_.max_position_offset_s) {
      ++positions_dropped_;
      continue;
    }
    if (update_offset(p.position_m - v * dt, p.cov_m2)) {
      ++rep.positions;
      distance_since_fix_m_ = 0.0;
    } else {
      ++rep.positions_rejected;
      ++positions_rejected_;
    }
  }
  pending_.resize(kept);
  if (offset_m_.norm() > options_.map_shift_m) {
    feed_back_offset();
    rep.map_shifted = true;
  }
  const Eigen::Isometry3d world_T_lidar = pose_of(window_.newest()) * imu_T_lidar_;
  const bool new_slot = slot_count_ == 0 || (world_T_lidar.translation() - slot_origin_m_).norm() >=
                                                options_.keyframe_spacing_m;
  if (new_slot) slot_origin_m_ = world_T_lidar.translation();
  rep.new_map_slot = new_slot;
  // Only keyframes keyframe_spacing_m apart enter the map. A live slot replaced by every scan
  // (LidarOdometry's policy, for buses in the NLOS map) makes the registration self-referential
  // while the vehicle stands: each scan matches the previous one at its own estimate, and the
  // window's gyro bias ran away (0.013 rad/s on the TST scene's second segment, 47 deg of yaw
  // in 140 s); against fixed keyframes it stays at the simulator's.
  if (new_slot) {
    map_.insert(obstacles_, ground_, world_T_lidar, false);
    target_stale_ = true;
    // The slot's copy (the map's eviction: a new slot past window_scans drops the oldest).
    if (slot_count_ == slots_.size()) {
      slot_head_ = (slot_head_ + 1) % slots_.size();
    } else {
      ++slot_count_;
    }
    MapSlot& slot = slots_[(slot_head_ + slot_count_ - 1) % slots_.size()];
    slot.obstacles.assign(obstacles_.begin(), obstacles_.end());
    slot.ground.assign(ground_.begin(), ground_.end());
    slot.world_T_lidar = world_T_lidar;
  }
  // Keep the last sample at or before the keyframe: the next interval interpolates from it.
  while (imu_.size() >= 2 && imu_[1].gnss_time_ns <= t_ref) imu_.pop_front();
  return rep;
}

}  // namespace canyon::fusion
