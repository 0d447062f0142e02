// LiDAR front end: per-scan deskew, ground split, ICP against the SWM, ground constraint, insert.
#include "core/lidar/lidar_odometry.h"

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "core/lidar/param_check.h"

namespace canyon {

namespace {
using L = LidarOdometryOptions;
constexpr std::array<ParamSpec<L>, 7> kOdomParams{{
    {"use_icp", "1", 0, 1, &L::use_icp, true,
     "1: scan-to-map ICP; 0: AHRS attitude + motion model only"},
    {"use_ground_constraint", "1", 0, 1, &L::use_ground_constraint, true,
     "1: the road plane under the vehicle fixes the height (absolute ground)"},
    {"ground_max_tilt_deg", "deg", 0.0, 45.0, &L::ground_max_tilt_deg, false,
     "steeper road planes (ENU) do not constrain the height"},
    {"ground_min_inliers", "1", 3, 1e6, &L::ground_min_inliers, true,
     "fewer plane inliers do not constrain the height"},
    {"redeskew_m", "m", 0.0, 10.0, &L::redeskew_m, false,
     "deskew again when the registered velocity moves the scan's end by more than this"},
    {"keyframe_spacing_m", "m", 0.0, 50.0, &L::keyframe_spacing_m, false,
     "a scan opens a new map slot after this much travel, else replaces the newest (0: always "
     "new)"},
    {"max_scan_gap_s", "s", 0.25, 3600.0, &L::max_scan_gap_s, false,
     "scans further apart restart the odometry and the map (0.5 s: a 0.8 g speed change moves "
     "the constant-velocity prediction by the ICP's 1 m capture range)"},
}};

Eigen::Isometry3d make_pose(const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.linear() = r;
  p.translation() = t;
  return p;
}
}  // namespace

std::span<const ParamSpec<LidarOdometryOptions>> lidar_odometry_params() { return kOdomParams; }

bool LidarOdometryOptions::is_valid(std::string* error) const {
  return deskew.is_valid(error) && voxel.is_valid(error) && ground_voxel.is_valid(error) &&
         ground.is_valid(error) && icp.is_valid(error) && map.is_valid(error) &&
         check_params(lidar_odometry_params(), *this, error);
}

Result<Eigen::Isometry3d> isometry_from_row_major(std::span<const double> m, double tolerance) {
  if (m.size() != 16) {
    return Error{"extrinsics: expected 16 numbers (4x4 row-major), got " +
                 std::to_string(m.size())};
  }
  for (const double v : m) {
    if (!std::isfinite(v)) return Error{"extrinsics: non-finite element"};
  }
  if (std::abs(m[12]) > tolerance || std::abs(m[13]) > tolerance || std::abs(m[14]) > tolerance ||
      std::abs(m[15] - 1.0) > tolerance) {
    return Error{"extrinsics: bottom row must be 0 0 0 1"};
  }
  Eigen::Matrix3d r;
  r << m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10];
  const double ortho = (r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (ortho > tolerance || r.determinant() < 0.0) {
    return Error{"extrinsics: rotation block is not a rotation (|R R^T - I| = " +
                 std::to_string(ortho) + ", det = " + std::to_string(r.determinant()) + ")"};
  }
  // Nearest rotation (polar decomposition): printed matrices carry rounding.
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return make_pose(svd.matrixU() * svd.matrixV().transpose(), Eigen::Vector3d(m[3], m[7], m[11]));
}

LidarOdometry::LidarOdometry(const LidarOdometryOptions& options,
                             const Eigen::Isometry3d& body_T_lidar)
    : options_(options),
      body_T_lidar_(body_T_lidar),
      voxel_(options.voxel),
      ground_voxel_(options.ground_voxel),
      ground_filter_(options.ground),
      icp_(options.icp),
      map_(options.map) {}

void LidarOdometry::reset() {
  map_.clear();
  pending_ = PendingInsert{};
  reset_motion();
}

void LidarOdometry::reset_motion() {
  scans_ = 0;
  keyframe_origin_m_.setZero();
  last_t_ns_ = 0;
  prev_t_ns_ = 0;
  last_world_T_body_ = Eigen::Isometry3d::Identity();
  prev_world_T_body_ = Eigen::Isometry3d::Identity();
  last_attitude_ = Eigen::Quaterniond::Identity();
  have_ground_ = false;
  ground_z_m_ = 0.0;
  ground_xy_m_.setZero();
  ground_gradient_.setZero();
}

ScanResult LidarOdometry::process(const ScanInput& input) {
  ScanResult res = register_scan(input);
  res.map = commit_scan();
  return res;
}

SwmInsertStats LidarOdometry::commit_scan() {
  if (!pending_.valid) return {};
  if (pending_.clear_map) map_.clear();
  pending_.valid = false;
  return map_.insert(obstacles_ds_, ground_ds_, pending_.world_T_lidar, !pending_.new_slot);
}

ScanResult LidarOdometry::register_scan(const ScanInput& input) {
  ScanResult res;
  const PointCloud& cloud = *input.cloud;
  std::int32_t dt_max = 0;
  for (const LidarPoint& p : cloud.points) dt_max = std::max(dt_max, p.dt_ns);
  const std::int64_t t_ref = cloud.t_start_mono_ns + dt_max;
  res.t_ref_ns = t_ref;
  // A gap (sensor dropout, a recording in pieces) or time going backwards: what the map and the
  // motion model hold no longer describes where the vehicle is; start over.
  bool clear_map = false;
  if (scans_ > 0 && (t_ref < last_t_ns_ ||
                     static_cast<double>(t_ref - last_t_ns_) * 1e-9 > options_.max_scan_gap_s)) {
    reset_motion();  // the map follows in commit_scan(); with scans_ = 0 no ICP looks at it
    clear_map = true;
    ++restarts_;
  }
  res.restarted = scans_ == 0;

  // Velocity: the aid, else constant velocity from the last two poses.
  Eigen::Vector3d vel = Eigen::Vector3d::Zero();
  if (input.velocity_enu_m_s) {
    vel = *input.velocity_enu_m_s;
  } else if (scans_ >= 2 && last_t_ns_ > prev_t_ns_) {
    vel = (last_world_T_body_.translation() - prev_world_T_body_.translation()) /
          (static_cast<double>(last_t_ns_ - prev_t_ns_) * 1e-9);
  }

  Eigen::Quaterniond q_ref = last_attitude_;
  res.attitude_ok = interpolate_attitude(input.attitude, t_ref, &q_ref);
  last_attitude_ = q_ref;
  const Eigen::Matrix3d r_wb = q_ref.toRotationMatrix();
  const Eigen::Matrix3d r_wl = r_wb * body_T_lidar_.linear();

  DeskewMotion motion;
  motion.attitude = input.attitude;
  motion.body_T_lidar = body_T_lidar_;
  motion.t_ref_ns = t_ref;
  const auto prepare = [&](const Eigen::Vector3d& v) {
    motion.velocity_enu_m_s = v;
    res.deskew = deskew_scan(cloud, motion, options_.deskew, &deskewed_);
    ground_filter_.split(deskewed_, r_wl, &split_);
    voxel_.filter(split_.obstacles, &obstacles_ds_);
    ground_voxel_.filter(split_.ground, &ground_ds_);
  };
  prepare(vel);
  // Prediction: AHRS attitude, constant-velocity position.
  Eigen::Vector3d t_pred = Eigen::Vector3d::Zero();
  if (scans_ > 0) {
    t_pred =
        last_world_T_body_.translation() + vel * (static_cast<double>(t_ref - last_t_ns_) * 1e-9);
  }
  const Eigen::Isometry3d pred_body = make_pose(r_wb, t_pred);
  Eigen::Isometry3d world_T_lidar = pred_body * body_T_lidar_;
  res.source = scans_ == 0 ? PoseSource::kFirstScan : PoseSource::kMotionModel;

  if (scans_ > 0 && options_.use_icp != 0.0 && map_.scans() > 0) {
    map_.icp_targets(&targets_);
    target_.build(targets_);
    source_.assign(obstacles_ds_.begin(), obstacles_ds_.end());
    source_.insert(source_.end(), ground_ds_.begin(), ground_ds_.end());
    IcpPrior prior;
    prior.world_T_sensor = world_T_lidar;
    prior.has_attitude = res.attitude_ok;
    res.icp = icp_.align(source_, &target_, prior);
    if (res.icp.status != IcpStatus::kRejected) {
      world_T_lidar = res.icp.world_T_sensor;
      res.source =
          res.icp.status == IcpStatus::kConverged ? PoseSource::kIcp : PoseSource::kIcpDegenerate;
    }
  }

  // The velocity the registration implies. When it differs from the one the scan was deskewed
  // with by more than redeskew_m over the scan (a start from rest, a missing aid, a hard
  // brake), deskew again before the points go into the map: a smeared scan would blur the map
  // that every later scan registers against.
  if (scans_ > 0 && !input.velocity_enu_m_s &&
      (res.source == PoseSource::kIcp || res.source == PoseSource::kIcpDegenerate)) {
    const double dt_s = static_cast<double>(t_ref - last_t_ns_) * 1e-9;
    const Eigen::Vector3d body_now = (world_T_lidar * body_T_lidar_.inverse()).translation();
    if (dt_s > 0.0) {
      const Eigen::Vector3d v_reg = (body_now - last_world_T_body_.translation()) / dt_s;
      const double scan_s = static_cast<double>(dt_max) * 1e-9;
      if ((v_reg - vel).norm() * scan_s > options_.redeskew_m) {
        prepare(v_reg);
        res.redeskewed = true;
      }
    }
  }
  res.ground = split_.plane;
  res.obstacle_points = obstacles_ds_.size();
  res.ground_points = ground_ds_.size();

  // Absolute ground constraint. The road plane seen in this scan, rotated into ENU with the
  // (absolute) AHRS attitude, gives the LiDAR's height above the road and the road's gradient.
  // The road height under the vehicle is carried from the previous scan along the horizontal
  // displacement with the mean gradient, so it does not inherit the registration's vertical
  // drift (nor its tilt error): z_lidar = z_road + h.
  const GroundPlane& gp = split_.plane;
  if (options_.use_ground_constraint != 0.0 && gp.valid &&
      gp.inliers >= static_cast<int>(options_.ground_min_inliers)) {
    const Eigen::Vector3d n_w = r_wl * gp.normal_lidar;
    const double max_tilt = options_.ground_max_tilt_deg * std::numbers::pi / 180.0;
    if (n_w.z() >= std::cos(max_tilt)) {
      const double h_m = gp.offset_m / n_w.z();
      const Eigen::Vector2d grad(-n_w.x() / n_w.z(), -n_w.y() / n_w.z());
      const Eigen::Vector2d xy = world_T_lidar.translation().head<2>();
      if (!have_ground_) {
        ground_z_m_ = world_T_lidar.translation().z() - h_m;
        have_ground_ = true;
      } else {
        ground_z_m_ += 0.5 * (ground_gradient_ + grad).dot(xy - ground_xy_m_);
        const double z_new = ground_z_m_ + h_m;
        res.ground_z_correction_m = z_new - world_T_lidar.translation().z();
        world_T_lidar.translation().z() = z_new;
      }
      ground_xy_m_ = xy;
      ground_gradient_ = grad;
      res.ground_constrained = true;
    }
  }

  res.world_T_lidar = world_T_lidar;
  res.world_T_body = world_T_lidar * body_T_lidar_.inverse();
  const bool new_slot = scans_ == 0 || (world_T_lidar.translation() - keyframe_origin_m_).norm() >=
                                           options_.keyframe_spacing_m;
  if (new_slot) keyframe_origin_m_ = world_T_lidar.translation();
  pending_.valid = true;
  pending_.clear_map = clear_map;
  pending_.new_slot = new_slot;
  pending_.world_T_lidar = world_T_lidar;

  prev_world_T_body_ = last_world_T_body_;
  prev_t_ns_ = last_t_ns_;
  last_world_T_body_ = res.world_T_body;
  last_t_ns_ = t_ref;
  ++scans_;
  return res;
}

}  // namespace canyon
