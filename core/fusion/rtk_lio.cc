#include "core/fusion/rtk_lio.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>

#include "core/geo/geodesy.h"
#include "core/lidar/param_check.h"

namespace canyon::fusion {

bool LandmarkOptions::is_valid(std::string* error) const {
  auto fail = [error](const char* what) {
    if (error != nullptr) *error = what;
    return false;
  };
  if (!(sectors >= 1 && sectors <= rtk::kMaxLandmarks))
    return fail("landmarks.sectors must be in [1, 16]");
  if (!(min_range_m > 0.0 && max_range_m > min_range_m))
    return fail("landmarks: need 0 < min_range_m < max_range_m");
  if (!(max_height_m > min_height_m)) return fail("landmarks: need min_height_m < max_height_m");
  if (!(fit_radius_m > 0.0)) return fail("landmarks.fit_radius_m must be > 0");
  if (min_map_points < 3 || min_scan_points < 1)
    return fail("landmarks: min_map_points >= 3, min_scan_points >= 1");
  if (!(max_plane_rms_m > 0.0 && scan_inlier_m > 0.0))
    return fail("landmarks: max_plane_rms_m and scan_inlier_m must be > 0");
  if (!(max_normal_z >= 0.0 && max_normal_z < 1.0 && min_incidence_cos >= 0.0 &&
        min_incidence_cos < 1.0))
    return fail("landmarks: max_normal_z and min_incidence_cos in [0, 1)");
  if (!(point_sigma_m > 0.0 && attitude_sigma_rad >= 0.0 && model_sigma_m >= 0.0 &&
        velocity_sigma_m_s >= 0.0 && max_scan_age_s > 0.0))
    return fail("landmarks: sigmas >= 0 (point_sigma_m > 0), max_scan_age_s > 0");
  return true;
}

LandmarkSet::LandmarkSet(const LandmarkOptions& options)
    : options_(options), sector_points_(static_cast<std::size_t>(options.sectors)) {
  landmarks_.reserve(static_cast<std::size_t>(options.sectors));
  ranges_out_.reserve(static_cast<std::size_t>(options.sectors));
}

bool LandmarkSet::fit_sector(const Eigen::Vector3d& lidar_m, std::span<const int> points,
                             Landmark* out) {
  // Seeds at the near end of the sector (the facade the LiDAR sees first), then further out:
  // the points at a few range quantiles, found by a histogram of the ranges (no sort).
  if (points.empty()) return false;
  ranges_.clear();
  constexpr int kBins = 128;
  std::array<int, kBins> hist{};
  const double bin_m = (options_.max_range_m - options_.min_range_m) / kBins;
  for (int i : points) {
    const Eigen::Vector3d p = targets_[static_cast<std::size_t>(i)].cast<double>() - lidar_m;
    const double r = std::hypot(p.x(), p.y());
    ranges_.push_back(static_cast<float>(r));
    ++hist[static_cast<std::size_t>(
        std::clamp(static_cast<int>((r - options_.min_range_m) / bin_m), 0, kBins - 1))];
  }
  bool found = false;
  double best_score = 0.0;
  constexpr std::array<double, 3> kQuantiles = {0.02, 0.15, 0.35};
  for (double q : kQuantiles) {
    const auto want = static_cast<std::size_t>(q * static_cast<double>(points.size() - 1));
    std::size_t acc = 0;
    int bin = 0;
    for (; bin < kBins - 1; ++bin) {
      acc += static_cast<std::size_t>(hist[static_cast<std::size_t>(bin)]);
      if (acc > want) break;
    }
    const double lo = options_.min_range_m + bin * bin_m;
    int seed = -1;
    for (std::size_t k = 0; k < points.size(); ++k) {
      if (ranges_[k] >= lo && ranges_[k] <= lo + bin_m) {
        seed = points[k];
        break;
      }
    }
    if (seed < 0) continue;
    const Eigen::Vector3d c0 = targets_[static_cast<std::size_t>(seed)].cast<double>();
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
    int m = 0;
    const double r2 = options_.fit_radius_m * options_.fit_radius_m;
    for (int i : points) {
      const Eigen::Vector3d p = targets_[static_cast<std::size_t>(i)].cast<double>();
      const Eigen::Vector2d dh = (p - c0).head<2>();
      if (dh.squaredNorm() > r2) continue;
      sum += p - c0;
      outer += (p - c0) * (p - c0).transpose();
      ++m;
    }
    if (m < options_.min_map_points) continue;
    const Eigen::Vector3d mean = sum / m;
    const Eigen::Matrix3d cov = outer / m - mean * mean.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    if (eig.info() != Eigen::Success) continue;
    const double rms = std::sqrt(std::max(0.0, eig.eigenvalues()(0)));
    // A plane, not a pole: the second axis spans more than a metre.
    if (rms > options_.max_plane_rms_m || eig.eigenvalues()(1) < 0.25) continue;
    Eigen::Vector3d normal = eig.eigenvectors().col(0);
    if (std::fabs(normal.z()) > options_.max_normal_z) continue;
    const Eigen::Vector3d centre = c0 + mean;
    Eigen::Vector3d ray = centre - lidar_m;
    const double range = ray.norm();
    ray /= range;
    if (normal.dot(lidar_m - centre) < 0.0) normal = -normal;
    const double incidence = std::fabs(normal.dot(ray));
    if (incidence < options_.min_incidence_cos) continue;
    const double score = m * incidence / (1.0 + 0.05 * range);
    if (found && score <= best_score) continue;
    found = true;
    best_score = score;
    out->normal = normal;
    out->d_m = normal.dot(centre);
    out->centre_m = centre;
    out->map_points = m;
    out->rms_m = rms;
  }
  return found;
}

bool LandmarkSet::measure(const LioEstimator& lio, const Eigen::Vector3d& lever_arm_m,
                          LandmarkScan* out) {
  out->n = 0;
  if (!lio.placed() || lio.map().scans() == 0) return false;
  // The map is kept in the window's frame; the world adds the offset not yet fed back.
  const Eigen::Vector3d& offset = lio.map_offset_m();
  const Eigen::Isometry3d w_imu = lio.world_T_imu();
  const Eigen::Isometry3d w_lidar = w_imu * lio.imu_T_lidar();
  const Eigen::Matrix3d rot = w_lidar.rotation();
  const Eigen::Vector3d lidar_m = w_lidar.translation() - offset;  // map frame
  out->t_ns = lio.newest_t_ns();
  out->offset_m = offset;
  out->offset_cov_m2 = lio.map_offset_cov_m2();
  out->lidar_minus_antenna_m = w_lidar.translation() - w_imu * lever_arm_m;
  out->velocity_m_s = lio.window().newest().velocity();

  lio.map().icp_targets(&targets_);
  for (auto& s : sector_points_) s.clear();
  const double sector_rad = 2.0 * M_PI / options_.sectors;
  for (std::size_t i = 0; i < targets_.size(); ++i) {
    const Eigen::Vector3d p = targets_[i].cast<double>() - lidar_m;
    if (p.z() < options_.min_height_m || p.z() > options_.max_height_m) continue;
    const double h = std::hypot(p.x(), p.y());
    if (h < options_.min_range_m || h > options_.max_range_m) continue;
    double az = std::atan2(p.x(), p.y());
    if (az < 0.0) az += 2.0 * M_PI;
    const int s = std::min(static_cast<int>(az / sector_rad), options_.sectors - 1);
    sector_points_[static_cast<std::size_t>(s)].push_back(static_cast<int>(i));
  }
  const std::span<const Eigen::Vector3f> scan = lio.last_points();
  for (const auto& pts : sector_points_) {
    if (out->n >= rtk::kMaxLandmarks) break;
    Landmark lm;
    if (!fit_sector(lidar_m, pts, &lm)) continue;
    // The LiDAR's distance to the plane from the scan and the attitude alone.
    double sum = 0.0, sum_range = 0.0;
    int m = 0;
    const double r2 = options_.fit_radius_m * options_.fit_radius_m;
    for (const Eigen::Vector3f& qf : scan) {
      const Eigen::Vector3d w = rot * qf.cast<double>();
      const Eigen::Vector3d p = lidar_m + w;
      if (std::fabs(lm.normal.dot(p) - lm.d_m) > options_.scan_inlier_m) continue;
      if ((p - lm.centre_m).head<2>().squaredNorm() > r2) continue;
      sum += lm.normal.dot(w);
      sum_range += w.norm();
      ++m;
    }
    if (m < options_.min_scan_points) continue;
    lm.scan_points = m;
    lm.distance_m = -sum / m;  // n points to the LiDAR: n . w < 0 on the plane
    const auto k = static_cast<std::size_t>(out->n++);
    out->landmarks[k] = lm;
    out->mean_range_m[k] = sum_range / m;
  }
  return out->n > 0;
}

int LandmarkSet::ranges_at(const LandmarkScan& scan, std::int64_t t_ns,
                           const Eigen::Vector3d& origin_ecef_m, const Eigen::Matrix3d& ecef_to_enu,
                           LandmarkInput* out) {
  landmarks_.clear();
  ranges_out_.clear();
  out->ranges = {};
  out->map_cov_ecef_m2.setZero();
  if (scan.n == 0) return 0;
  const double dt = static_cast<double>(t_ns - scan.t_ns) * 1e-9;
  if (!(std::fabs(dt) <= options_.max_scan_age_s)) return 0;
  for (int i = 0; i < scan.n; ++i) {
    const Landmark& lm = scan.landmarks[static_cast<std::size_t>(i)];
    const double range = scan.mean_range_m[static_cast<std::size_t>(i)];
    // n . p_antenna(world) = d + n . offset - distance' - n . (lidar - antenna) + n . v dt,
    // distance' = mean n . (R q) = -distance.
    const double value_world = lm.d_m + lm.normal.dot(scan.offset_m) + lm.distance_m -
                               lm.normal.dot(scan.lidar_minus_antenna_m) +
                               lm.normal.dot(scan.velocity_m_s) * dt;
    const double sa = options_.attitude_sigma_rad * range;
    const double sv = options_.velocity_sigma_m_s * dt;
    LandmarkRange r;
    r.u_ecef = ecef_to_enu.transpose() * lm.normal;
    r.value_m = value_world + r.u_ecef.dot(origin_ecef_m);
    r.var_m2 = options_.point_sigma_m * options_.point_sigma_m / lm.scan_points +
               options_.model_sigma_m * options_.model_sigma_m + sa * sa + sv * sv;
    landmarks_.push_back(lm);
    ranges_out_.push_back(r);
  }
  out->ranges = ranges_out_;
  out->map_cov_ecef_m2 = ecef_to_enu.transpose() * scan.offset_cov_m2 * ecef_to_enu;
  return static_cast<int>(ranges_out_.size());
}

int LandmarkSet::build(const LioEstimator& lio, std::int64_t t_ns,
                       const Eigen::Vector3d& lever_arm_m, const Eigen::Vector3d& origin_ecef_m,
                       const Eigen::Matrix3d& ecef_to_enu, LandmarkInput* out) {
  measure(lio, lever_arm_m, &scan_);
  return ranges_at(scan_, t_ns, origin_ecef_m, ecef_to_enu, out);
}

bool DirectRtkLioLink::latest(LioSnapshot* out) const {
  if (!lio_->started()) return false;
  *out = snapshot_of(*lio_);
  return true;
}

FeedbackDecision rtk_feedback(const PositionSolution& sol, const rtk::RtkInfo& info,
                              const Eigen::Vector3d& gnss_float_ecef_m,
                              const Eigen::Matrix3d& gnss_float_cov_ecef_m2,
                              const PositionSolution* snapshot, FloatFeedback mode) {
  FeedbackDecision d;
  if (sol.status != SolutionStatus::kOk || !sol.ecef_m.allFinite()) return d;
  // The wrong-fix protection rejected this epoch's fix: its DDs disagree with themselves, and
  // neither the fix nor the float they made goes to the map.
  if (info.fix_rejected) return d;
  if (info.quality == rtk::RtkQuality::kFixed && sol.quality == NavQuality::kRtkFixed) {
    d.kind = RtkFeedback::kFixed;
    d.ecef_m = sol.ecef_m;
    d.cov_ecef_m2 = sol.cov_ecef_m2;
    return d;
  }
  if (mode == FloatFeedback::kNone || info.quality != rtk::RtkQuality::kFloat) return d;
  const bool snap = snapshot != nullptr && snapshot->status == SolutionStatus::kOk &&
                    snapshot->ecef_m.allFinite() && snapshot->cov_ecef_m2.allFinite();
  // The code residuals' own variance factor: the float's covariance is the model's, and in a
  // canyon the model is optimistic by that factor.
  const Eigen::Matrix3d float_cov =
      gnss_float_cov_ecef_m2 * std::max(1.0, info.code_variance_factor);
  switch (mode) {
    case FloatFeedback::kFloat:
      if (!gnss_float_ecef_m.allFinite()) return d;
      d.ecef_m = gnss_float_ecef_m;
      d.cov_ecef_m2 = float_cov;
      break;
    case FloatFeedback::kFloatSnapshotCov:
      if (!snap || !gnss_float_ecef_m.allFinite()) return d;
      d.ecef_m = gnss_float_ecef_m;
      d.cov_ecef_m2 =
          snapshot->cov_ecef_m2.trace() > float_cov.trace() ? snapshot->cov_ecef_m2 : float_cov;
      break;
    case FloatFeedback::kSnapshot:
      if (!snap) return d;
      d.ecef_m = snapshot->ecef_m;
      d.cov_ecef_m2 = snapshot->cov_ecef_m2;
      break;
    case FloatFeedback::kNone:
      return d;
  }
  d.kind = RtkFeedback::kFloat;
  return d;
}

namespace {
using RO = RtkLioOptions;
constexpr std::array<ParamSpec<RO>, 5> kRtkLioParams{{
    {"odometry_sigma_fraction", "1", 1e-6, 0.1, &RO::odometry_sigma_fraction, false,
     "horizontal odometry sigma per metre travelled"},
    {"odometry_vertical_sigma_fraction", "1", 1e-6, 0.1, &RO::odometry_vertical_sigma_fraction,
     false, "vertical odometry sigma per metre travelled"},
    {"odometry_floor_sigma_m", "m", 0.0, 10.0, &RO::odometry_floor_sigma_m, false,
     "odometry sigma per axis whatever the distance"},
    {"odometry_velocity_sigma_m_s", "m/s", 0.0, 10.0, &RO::odometry_velocity_sigma_m_s, false,
     "velocity sigma of a keyframe extrapolated to the epoch"},
    {"max_lio_age_s", "s", 1e-3, 10.0, &RO::max_lio_age_s, false,
     "oldest keyframe dead-reckoned to an epoch"},
}};
}  // namespace

bool RtkLioOptions::is_valid(std::string* error) const {
  return landmarks.is_valid(error) &&
         check_params(std::span<const ParamSpec<RO>>(kRtkLioParams), *this, error);
}

RtkLioLoop::RtkLioLoop(const RtkLioOptions& options, RtkLioLink* link)
    : options_(options), link_(link), set_(options.landmarks) {}

const OdometryInput* RtkLioLoop::odometry_for(GnssTime t) {
  const bool had = have_odometry_;
  have_odometry_ = false;
  if (!options_.use_odometry || !have_origin_) return nullptr;
  LioSnapshot lio;
  if (!link_->latest(&lio)) return nullptr;
  const double dt = static_cast<double>(t.ns - lio.t_ns) * 1e-9;
  if (dt < -0.05 || dt > options_.max_lio_age_s) return nullptr;
  // The antenna at t by the odometry alone (the keyframe's velocity is the window's, which the
  // GNSS never corrects either).
  const Eigen::Vector3d antenna = lio.odometry_T_imu * options_.lever_arm_m + lio.velocity_m_s * dt;
  const double extrapolation_m = options_.odometry_velocity_sigma_m_s * std::fabs(dt);
  const bool same_frame = had && lio.starts == odometry_starts_;
  const Eigen::Vector3d previous = odometry_antenna_m_;
  const double previous_extrapolation_m = odometry_extrapolation_m_;
  const GnssTime t_from = odometry_t_;
  have_odometry_ = true;
  odometry_t_ = t;
  odometry_antenna_m_ = antenna;
  odometry_extrapolation_m_ = extrapolation_m;
  odometry_starts_ = lio.starts;
  if (!same_frame) return nullptr;
  const Eigen::Vector3d d_enu = antenna - previous;
  const double distance = d_enu.norm();
  const double common = options_.odometry_floor_sigma_m * options_.odometry_floor_sigma_m +
                        extrapolation_m * extrapolation_m +
                        previous_extrapolation_m * previous_extrapolation_m;
  const double h = options_.odometry_sigma_fraction * distance;
  const double v = options_.odometry_vertical_sigma_fraction * distance;
  const Eigen::Vector3d var_enu(h * h + common, h * h + common, v * v + common);
  odometry_.t_from = t_from;
  odometry_.t_to = t;
  odometry_.displacement_ecef_m = ecef_to_enu_.transpose() * d_enu;
  odometry_.cov_ecef_m2 = ecef_to_enu_.transpose() * var_enu.asDiagonal() * ecef_to_enu_;
  ++stats_.epochs_with_odometry;
  return &odometry_;
}

const LandmarkInput* RtkLioLoop::landmarks_for(GnssTime t) {
  ++stats_.epochs;
  if (!options_.use_landmarks || !have_origin_) return nullptr;
  if (!link_->landmarks(&scan_)) return nullptr;
  const int n = set_.ranges_at(scan_, t.ns, origin_ecef_m_, ecef_to_enu_, &input_);
  if (n == 0) return nullptr;
  ++stats_.epochs_with_landmarks;
  return &input_;
}

FeedbackDecision RtkLioLoop::after_epoch(GnssTime t, const rtk::RtkStage& rtk,
                                         const PositionSolution* snapshot, PositionSolution* sol) {
  const rtk::RtkInfo& info = rtk.info();
  if (info.quality == rtk::RtkQuality::kFixed || info.quality == rtk::RtkQuality::kFloat) {
    stats_.landmark_rows += static_cast<std::size_t>(std::max(0, info.n_landmarks));
  }
  FeedbackDecision d =
      rtk_feedback(*sol, info, rtk.gnss_float_ecef_m(), rtk.gnss_float_cov_ecef_m2(), snapshot,
                   options_.float_feedback);
  if (d.kind == RtkFeedback::kFloat) d.cov_ecef_m2 *= options_.float_feedback_cov_scale;
  if (d.kind == RtkFeedback::kNone) {
    ++stats_.not_fed;
    if (info.fix_rejected) ++stats_.rejected_fixes_not_fed;
  } else {
    if (!have_origin_) {
      origin_ecef_m_ = d.ecef_m;
      const Eigen::Vector3d llh = geo::ecef_to_llh(origin_ecef_m_);
      ecef_to_enu_ = geo::ecef_to_enu_rotation(llh.x(), llh.y());
      have_origin_ = true;
    }
    // Enters the LIO with its next scan.
    LioGnssFix f;
    f.t_ns = t.ns;
    f.position_m = ecef_to_enu_ * (d.ecef_m - origin_ecef_m_);
    f.cov_m2 = ecef_to_enu_ * d.cov_ecef_m2 * ecef_to_enu_.transpose();
    if (sol->has_velocity && sol->vel_cov_ecef_m2_s2.allFinite()) {
      f.has_velocity = true;
      f.velocity_m_s = ecef_to_enu_ * sol->vel_ecef_m_s;
      f.velocity_cov_m2_s2 = ecef_to_enu_ * sol->vel_cov_ecef_m2_s2 * ecef_to_enu_.transpose();
    }
    link_->add_fix(f);
    ++(d.kind == RtkFeedback::kFixed ? stats_.fed_fixed : stats_.fed_float);
  }
  LioSnapshot lio;
  if (sol->status == SolutionStatus::kOk || !have_origin_ || !link_->latest(&lio) || !lio.placed)
    return d;
  // No RTK solution: the LIO's dead reckoning, as the LIO rung gives it.
  const double dt = static_cast<double>(t.ns - lio.t_ns) * 1e-9;
  if (dt < -0.05 || dt > options_.max_lio_age_s) return d;
  const Eigen::Vector3d p_enu = lio.world_T_imu * options_.lever_arm_m + lio.velocity_m_s * dt;
  const Eigen::Matrix3d enu_to_ecef = ecef_to_enu_.transpose();
  ReasonText why;
  why.format("rtk-lio: dead reckoning %.0f m since the last feedback", lio.distance_since_fix_m);
  sol->status = SolutionStatus::kOk;
  sol->quality = NavQuality::kDeadReckoning;
  sol->reason = why;
  sol->t = t;
  sol->n_used = 0;
  sol->ecef_m = origin_ecef_m_ + enu_to_ecef * p_enu;
  sol->vel_ecef_m_s = enu_to_ecef * lio.velocity_m_s;
  sol->has_velocity = true;
  sol->cov_enu_m2 = lio.position_cov_m2;
  sol->cov_ecef_m2 = enu_to_ecef * sol->cov_enu_m2 * ecef_to_enu_;
  ++stats_.dead_reckoning;
  return d;
}

RtkLioStage::RtkLioStage(const rtk::RtkOptions& rtk, const NlosStageOptions& classify,
                         const RtkLioOptions& options, RtkLioLink* link,
                         const MotionHoldOptions& prediction)
    : SnapshotStage(prediction), rtk_(rtk, classify), loop_(options, link) {}

void RtkLioStage::solve(const EpochContext& ctx, PositionSolution* out) {
  EpochContext c = ctx;
  c.landmarks = loop_.landmarks_for(ctx.rover->t);
  c.odometry = loop_.odometry_for(ctx.rover->t);
  rtk_.process(c, out);
  loop_.after_epoch(ctx.rover->t, rtk_.rtk(), rtk_.snapshot_fix(), out);
}

}  // namespace canyon::fusion
