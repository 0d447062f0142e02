// Point-to-plane ICP on SE(3) with an AHRS attitude prior and Zhang-style degeneracy remapping.
#include "core/lidar/icp.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "core/lidar/param_check.h"

namespace canyon {

namespace {
using O = IcpOptions;
constexpr std::array<ParamSpec<O>, 18> kIcpParams{{
    {"max_iterations", "1", 1, 200, &O::max_iterations, true, "Gauss-Newton iterations"},
    {"max_source_points", "1", 10, 1e7, &O::max_source_points, true,
     "source points used (stride subsampling above)"},
    {"max_correspondence_m", "m", 0.01, 20.0, &O::max_correspondence_m, false,
     "largest source-to-nearest-map-point distance that is matched"},
    {"knn", "1", 3, 50, &O::knn, true, "neighbours for the normal (PCA) fit"},
    {"max_plane_rms_m", "m", 0.001, 1.0, &O::max_plane_rms_m, false,
     "rougher neighbourhoods are not used as planes"},
    {"huber_m", "m", 0.001, 10.0, &O::huber_m, false, "Huber kernel threshold"},
    {"point_sigma_m", "m", 0.001, 10.0, &O::point_sigma_m, false,
     "point-to-plane residual sigma (weighs data against the priors)"},
    {"inlier_m", "m", 0.001, 10.0, &O::inlier_m, false, "inlier threshold for the fitness"},
    {"converged_translation_m", "m", 0.0, 1.0, &O::converged_translation_m, false,
     "stop when the step is below this and the rotation step below its threshold"},
    {"converged_rotation_deg", "deg", 0.0, 10.0, &O::converged_rotation_deg, false,
     "rotation step that counts as converged"},
    {"tilt_prior_sigma_deg", "deg", 0.0, 90.0, &O::tilt_prior_sigma_deg, false,
     "AHRS roll/pitch prior sigma; 0 disables"},
    {"yaw_prior_sigma_deg", "deg", 0.0, 180.0, &O::yaw_prior_sigma_deg, false,
     "AHRS yaw prior sigma; 0 disables"},
    {"translation_prior_sigma_m", "m", 0.0, 1000.0, &O::translation_prior_sigma_m, false,
     "motion-model translation prior sigma; 0 disables"},
    {"min_correspondences", "1", 3, 1e7, &O::min_correspondences, true,
     "fewer matches reject the registration"},
    {"min_inlier_ratio", "1", 0.0, 1.0, &O::min_inlier_ratio, false,
     "lower inlier ratios reject the registration"},
    {"max_rmse_m", "m", 0.001, 10.0, &O::max_rmse_m, false,
     "larger inlier RMSE rejects the registration"},
    {"min_translation_support", "1", 0, 1e6, &O::min_translation_support, true,
     "matched points with a normal within 60 deg of a direction that make it constrained"},
    {"min_rotation_eigen_m2", "m^2", 0.0, 1e6, &O::min_rotation_eigen_m2, false,
     "normalised rotation Hessian eigenvalue below which rotation is degenerate"},
}};

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

Eigen::Matrix3d exp_so3(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  if (a < 1e-12) return Eigen::Matrix3d::Identity() + skew(phi);
  return Eigen::AngleAxisd(a, phi / a).toRotationMatrix();
}

Eigen::Vector3d log_so3(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

int support_along(std::span<const Eigen::Vector3f> normals, const Eigen::Vector3d& v) {
  const Eigen::Vector3f vf = v.cast<float>();
  int n = 0;
  for (const Eigen::Vector3f& m : normals) n += std::abs(m.dot(vf)) >= 0.5F ? 1 : 0;
  return n;
}
}  // namespace

std::span<const ParamSpec<IcpOptions>> icp_params() { return kIcpParams; }

bool IcpOptions::is_valid(std::string* error) const {
  return check_params(icp_params(), *this, error);
}

// The target as a hash grid of kCellM cubes (as KISS-ICP keeps its map, Vizzo et al. 2023): the
// target changes with every scan, and a kd-tree's rebuild was 40 % of a CR-WLS run
// (nanoflann's divideTree; its searches another 22 %), where filling the grid is two passes.
// The searches are exact: every cell a closer point could be in is visited, for any reach and
// k; ties go to the lower point index.
namespace {
constexpr float kCellM = 1.0F;  // the default match reach (IcpOptions::max_correspondence_m)
constexpr std::uint32_t kNoCell = 0xFFFFFFFFU;

std::uint32_t cell_hash(const Eigen::Vector3i& c) {
  return static_cast<std::uint32_t>(c.x()) * 73856093U ^
         static_cast<std::uint32_t>(c.y()) * 19349663U ^
         static_cast<std::uint32_t>(c.z()) * 83492791U;
}

// The squared distance from q to the cube of cell c (0 inside).
float cell_distance2(const Eigen::Vector3f& q, const Eigen::Vector3i& c) {
  float d2 = 0.0F;
  for (int a = 0; a < 3; ++a) {
    const float lo = static_cast<float>(c[a]) * kCellM;
    const float hi = lo + kCellM;
    const float d = q[a] < lo ? lo - q[a] : (q[a] > hi ? q[a] - hi : 0.0F);
    d2 += d * d;
  }
  return d2;
}

// The k nearest so far, ascending by (distance, index).
struct Nearest {
  int k = 0;
  int n = 0;
  std::array<float, 50> d2{};
  std::array<std::uint32_t, 50> idx{};
  float worst() const { return n < k ? std::numeric_limits<float>::infinity() : d2[n - 1]; }
  void add(float dist2, std::uint32_t i) {
    if (n == k && (dist2 > d2[n - 1] || (dist2 == d2[n - 1] && i > idx[n - 1]))) return;
    int j = n < k ? n++ : n - 1;
    while (j > 0 && (d2[j - 1] > dist2 || (d2[j - 1] == dist2 && idx[j - 1] > i))) {
      d2[j] = d2[j - 1];
      idx[j] = idx[j - 1];
      --j;
    }
    d2[j] = dist2;
    idx[j] = i;
  }
};
}  // namespace

struct IcpTarget::Index {
  struct Slot {
    Eigen::Vector3i cell = Eigen::Vector3i::Zero();
    std::uint32_t begin = 0, end = 0;  // into order (end: the fill cursor while building)
    bool used = false;
  };
  std::vector<Slot> slots;  // open addressing, a power of two at least twice the points
  std::uint32_t mask = 0;
  const std::vector<Eigen::Vector3f>* points = nullptr;  // IcpTarget::points_
  std::vector<std::uint32_t> order;       // point indices grouped by cell, ascending in each
  std::vector<std::uint32_t> point_slot;  // each point's slot
  Eigen::Vector3i lo = Eigen::Vector3i::Zero(), hi = Eigen::Vector3i::Zero();  // occupied cells

  static Eigen::Vector3i cell_of(const Eigen::Vector3f& p) {
    return (p / kCellM).array().floor().cast<int>();
  }
  std::uint32_t find(const Eigen::Vector3i& c) const {
    for (std::uint32_t s = cell_hash(c) & mask;; s = (s + 1) & mask) {
      if (!slots[s].used) return kNoCell;
      if (slots[s].cell == c) return s;
    }
  }
  void build(const std::vector<Eigen::Vector3f>& pts) {
    points = &pts;
    std::uint32_t size = 16;
    while (size < 2 * pts.size()) size *= 2;
    slots.assign(size, Slot{});
    mask = size - 1;
    point_slot.resize(pts.size());
    order.resize(pts.size());
    if (pts.empty()) return;
    lo = hi = cell_of(pts[0]);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3i c = cell_of(pts[i]);
      lo = lo.cwiseMin(c);
      hi = hi.cwiseMax(c);
      std::uint32_t s = cell_hash(c) & mask;
      while (slots[s].used && slots[s].cell != c) s = (s + 1) & mask;
      if (!slots[s].used) slots[s] = Slot{c, 0, 0, true};
      ++slots[s].end;  // the count, for now
      point_slot[i] = s;
    }
    std::uint32_t begin = 0;
    for (Slot& slot : slots) {
      if (!slot.used) continue;
      const std::uint32_t count = slot.end;
      slot.begin = slot.end = begin;
      begin += count;
    }
    for (std::size_t i = 0; i < pts.size(); ++i) {
      order[slots[point_slot[i]].end++] = static_cast<std::uint32_t>(i);
    }
  }
  // Every point of the cells in the shell at Chebyshev distance r around c0 that could still
  // enter `best` (cells no nearer than best's worst are skipped).
  void search_shell(const Eigen::Vector3f& q, const Eigen::Vector3i& c0, int r, float reach2,
                    Nearest* best) const {
    for (int dx = -r; dx <= r; ++dx) {
      for (int dy = -r; dy <= r; ++dy) {
        const bool face = std::abs(dx) == r || std::abs(dy) == r;
        for (int dz = -r; dz <= r; dz += face ? 1 : 2 * r) {
          const Eigen::Vector3i c = c0 + Eigen::Vector3i(dx, dy, dz);
          if ((c.array() < lo.array()).any() || (c.array() > hi.array()).any()) continue;
          const float cd2 = cell_distance2(q, c);
          if (cd2 > reach2 || cd2 > best->worst()) continue;
          const std::uint32_t s = find(c);
          if (s != kNoCell) {
            for (std::uint32_t j = slots[s].begin; j < slots[s].end; ++j) {
              const float d2 = ((*points)[order[j]] - q).squaredNorm();
              if (d2 <= reach2) best->add(d2, order[j]);
            }
          }
        }
      }
    }
  }
  // The k nearest points to q within reach_m (ascending; ties by index).
  void nearest(const Eigen::Vector3f& q, float reach_m, Nearest* best) const {
    best->n = 0;
    if (order.empty()) return;
    const Eigen::Vector3i c0 = cell_of(q);
    const float reach2 = reach_m * reach_m;
    // The grid's extent in shells around c0: beyond it there is no cell.
    const int last = std::max((c0 - lo).cwiseAbs().maxCoeff(), (hi - c0).cwiseAbs().maxCoeff());
    // How far q is inside its own cell: a point in shell r + 1 is at least r * kCellM + inner.
    const Eigen::Vector3f rel = q / kCellM - c0.cast<float>();
    const float inner =
        kCellM * std::min(rel.minCoeff(), (Eigen::Vector3f::Ones() - rel).minCoeff());
    for (int r = 0; r <= last; ++r) {
      search_shell(q, c0, r, reach2, best);
      const float bound = static_cast<float>(r) * kCellM + std::max(inner, 0.0F);
      if (bound * bound >= reach2 || (best->n == best->k && best->worst() <= bound * bound)) {
        return;
      }
    }
  }
};

IcpTarget::IcpTarget() : index_(std::make_unique<Index>()) {}
IcpTarget::~IcpTarget() = default;

void IcpTarget::build(std::span<const Eigen::Vector3f> points_world) {
  points_.assign(points_world.begin(), points_world.end());
  normals_.resize(points_.size());
  offsets_.resize(points_.size());
  normal_state_.assign(points_.size(), 0);
  index_->build(points_);
}

bool IcpTarget::match(const Eigen::Vector3f& q, const IcpOptions& options, Eigen::Vector3d* normal,
                      double* offset_m) {
  if (points_.empty()) return false;
  Nearest best;
  best.k = 1;
  index_->nearest(q, static_cast<float>(options.max_correspondence_m), &best);
  if (best.n != 1) return false;
  const std::uint32_t nn = best.idx[0];
  if (normal_state_[nn] == 0) {
    Nearest knn;
    knn.k = static_cast<int>(options.knn);
    index_->nearest(points_[nn], std::numeric_limits<float>::infinity(), &knn);
    const int found = knn.n;
    const auto& idx = knn.idx;
    normal_state_[nn] = 2;
    if (found >= 3) {
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int i = 0; i < found; ++i) mean += points_[idx[i]].cast<double>();
      mean /= found;
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int i = 0; i < found; ++i) {
        const Eigen::Vector3d d = points_[idx[i]].cast<double>() - mean;
        cov += d * d.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
      es.computeDirect(cov);
      const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
      const double rms = std::sqrt(ev(0) / found);
      // A plane needs spread in two directions: a single ring's collinear points are not one.
      const bool planar =
          rms <= options.max_plane_rms_m && ev(1) > 9.0 * ev(0) && ev(1) / found > 0.02 * 0.02;
      if (planar) {
        const Eigen::Vector3d n = es.eigenvectors().col(0).normalized();
        normals_[nn] = n.cast<float>();
        offsets_[nn] = static_cast<float>(-n.dot(mean));
        normal_state_[nn] = 1;
      }
    }
  }
  if (normal_state_[nn] != 1) return false;
  *normal = normals_[nn].cast<double>();
  *offset_m = offsets_[nn];
  return true;
}

IcpResult IcpSolver::align(std::span<const Eigen::Vector3f> source, IcpTarget* target,
                           const IcpPrior& prior) {
  const IcpOptions& o = options_;
  IcpResult res;
  res.world_T_sensor = prior.world_T_sensor;

  // Stride subsampling keeps the spatial spread of an ordered scan.
  src_.clear();
  const auto max_src = static_cast<std::size_t>(o.max_source_points);
  const std::size_t stride = source.size() > max_src ? (source.size() + max_src - 1) / max_src : 1;
  for (std::size_t i = 0; i < source.size(); i += stride) src_.push_back(source[i]);
  res.source_points = static_cast<int>(src_.size());
  if (src_.empty() || target->size() == 0) return res;

  Eigen::Matrix3d rot = prior.world_T_sensor.linear();
  Eigen::Vector3d trans = prior.world_T_sensor.translation();
  const Eigen::Matrix3d rot_prior = rot;
  const Eigen::Vector3d trans_prior = trans;
  const double info = 1.0 / (o.point_sigma_m * o.point_sigma_m);
  const double deg = std::numbers::pi / 180.0;
  Eigen::Vector3d rot_prior_w = Eigen::Vector3d::Zero();
  if (prior.has_attitude) {
    const double st = o.tilt_prior_sigma_deg * deg;
    const double sy = o.yaw_prior_sigma_deg * deg;
    rot_prior_w << (st > 0 ? 1.0 / (st * st) : 0.0), (st > 0 ? 1.0 / (st * st) : 0.0),
        (sy > 0 ? 1.0 / (sy * sy) : 0.0);
  }
  const double trans_prior_w =
      o.translation_prior_sigma_m > 0
          ? 1.0 / (o.translation_prior_sigma_m * o.translation_prior_sigma_m)
          : 0.0;

  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  const int max_iter = static_cast<int>(o.max_iterations);
  Mat6 h_data = Mat6::Zero();
  int matched = 0;
  for (int it = 0; it < max_iter; ++it) {
    Mat6 h = Mat6::Zero();
    Vec6 b = Vec6::Zero();
    h_data.setZero();
    matched = 0;
    matched_normals_.clear();
    const Eigen::Matrix3f rot_f = rot.cast<float>();
    const Eigen::Vector3f trans_f = trans.cast<float>();
    for (const Eigen::Vector3f& p : src_) {
      const Eigen::Vector3f a_f = rot_f * p;
      const Eigen::Vector3f q = a_f + trans_f;
      Eigen::Vector3d n;
      double d = 0.0;
      if (!target->match(q, o, &n, &d)) continue;
      const double r = n.dot(q.cast<double>()) + d;
      Vec6 j;
      j.head<3>() = n;
      j.tail<3>() = a_f.cast<double>().cross(n);  // d r / d phi for world-frame rotation
      const double w = std::abs(r) <= o.huber_m ? 1.0 : o.huber_m / std::abs(r);
      const Mat6 jj = j * j.transpose();
      h_data.noalias() += w * jj;
      h.noalias() += (w * info) * jj;
      b.noalias() += (w * info * r) * j;
      matched_normals_.push_back(n.cast<float>());
      ++matched;
    }
    if (matched < 6) break;
    // Priors. Rotation error in the world frame: x, y are tilt, z is yaw about the vertical.
    const Eigen::Vector3d e_rot = log_so3(rot * rot_prior.transpose());
    for (int k = 0; k < 3; ++k) {
      h(3 + k, 3 + k) += rot_prior_w(k);
      b(3 + k) += rot_prior_w(k) * e_rot(k);
    }
    h.topLeftCorner<3, 3>().diagonal().array() += trans_prior_w;
    b.head<3>() += trans_prior_w * (trans - trans_prior);

    Vec6 delta = -h.ldlt().solve(b);
    // Solution remapping: no update along translation directions the data do not constrain,
    // so they stay at the motion model's prediction instead of sliding on noise.
    const Eigen::Matrix3d ht = h_data.topLeftCorner<3, 3>() / matched;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    es.computeDirect(ht);
    const auto min_support = static_cast<int>(o.min_translation_support);
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d v = es.eigenvectors().col(k);
      if (support_along(matched_normals_, v) < min_support) {
        delta.head<3>() -= v * v.dot(delta.head<3>());
      }
    }
    if (!delta.allFinite()) break;
    trans += delta.head<3>();
    rot = exp_so3(delta.tail<3>()) * rot;
    res.iterations = it + 1;
    if (delta.head<3>().norm() < o.converged_translation_m &&
        delta.tail<3>().norm() < o.converged_rotation_deg * deg) {
      break;
    }
  }

  // Fitness at the final pose.
  int inliers = 0;
  int corr = 0;
  double sse = 0.0;
  Mat6 h_fin = Mat6::Zero();
  matched_normals_.clear();
  const Eigen::Matrix3f rot_f = rot.cast<float>();
  const Eigen::Vector3f trans_f = trans.cast<float>();
  for (const Eigen::Vector3f& p : src_) {
    const Eigen::Vector3f a_f = rot_f * p;
    const Eigen::Vector3f q = a_f + trans_f;
    Eigen::Vector3d n;
    double d = 0.0;
    if (!target->match(q, o, &n, &d)) continue;
    ++corr;
    const double r = n.dot(q.cast<double>()) + d;
    Vec6 j;
    j.head<3>() = n;
    j.tail<3>() = a_f.cast<double>().cross(n);
    const double w = std::abs(r) <= o.huber_m ? 1.0 : o.huber_m / std::abs(r);
    h_fin.noalias() += w * j * j.transpose();
    matched_normals_.push_back(n.cast<float>());
    if (std::abs(r) < o.inlier_m) {
      ++inliers;
      sse += r * r;
    }
  }
  res.correspondences = corr;
  res.inlier_ratio = corr > 0 ? static_cast<double>(inliers) / corr : 0.0;
  res.matched_ratio = static_cast<double>(corr) / static_cast<double>(src_.size());
  res.rmse_m = inliers > 0 ? std::sqrt(sse / inliers) : 0.0;
  if (corr > 0) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> et;
    et.computeDirect(Eigen::Matrix3d(h_fin.topLeftCorner<3, 3>() / corr));
    res.translation_eigen = et.eigenvalues()(0);
    res.weakest_translation_axis = et.eigenvectors().col(0);
    res.weakest_axis_support = support_along(matched_normals_, res.weakest_translation_axis);
    for (int k = 0; k < 3; ++k) {
      const int support = support_along(matched_normals_, et.eigenvectors().col(k));
      res.degenerate_translation_dims +=
          support < static_cast<int>(o.min_translation_support) ? 1 : 0;
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> er;
    er.computeDirect(Eigen::Matrix3d(h_fin.bottomRightCorner<3, 3>() / corr));
    res.rotation_eigen_m2 = er.eigenvalues()(0);
  }
  const bool fit_ok = corr >= static_cast<int>(o.min_correspondences) &&
                      res.inlier_ratio >= o.min_inlier_ratio && res.rmse_m <= o.max_rmse_m;
  if (!fit_ok) {
    res.status = IcpStatus::kRejected;
    res.world_T_sensor = prior.world_T_sensor;
    return res;
  }
  const bool degenerate =
      res.degenerate_translation_dims > 0 || res.rotation_eigen_m2 < o.min_rotation_eigen_m2;
  res.status = degenerate ? IcpStatus::kDegenerate : IcpStatus::kConverged;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  // Re-orthonormalise: the rotation went through float products and repeated exp updates.
  t.linear() = Eigen::Quaterniond(rot).normalized().toRotationMatrix();
  t.translation() = trans;
  res.world_T_sensor = t;
  return res;
}

}  // namespace canyon
