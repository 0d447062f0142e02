#include "core/fusion/sliding_window.h"

#include <ceres/ceres.h>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include "core/fusion/imu_factor.h"
#include "core/fusion/position_factor.h"

namespace canyon::fusion {
namespace {

using PoseManifold =
    ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;
using Vector15 = Eigen::Matrix<double, 15, 1>;

// The marginalization prior: r = S (x [-] x0) + e over its blocks, where [-] is the pose
// manifold's Minus (Ceres' EigenQuaternionManifold: delta = atan2(|u|, w) / |u| u of u = q q0^-1)
// and a difference for the Euclidean blocks, so the tangent is the one the Jacobians were taken
// in.
class PriorFactor {
 public:
  PriorFactor(std::vector<std::vector<double>> x0, std::vector<bool> pose, Eigen::MatrixXd s,
              Eigen::VectorXd e)
      : x0_(std::move(x0)), pose_(std::move(pose)), s_(std::move(s)), e_(std::move(e)) {}

  template <typename T>
  bool operator()(const T* const* x, T* residual) const {
    Eigen::Matrix<T, Eigen::Dynamic, 1> dx(s_.cols());
    int o = 0;
    for (std::size_t b = 0; b < x0_.size(); ++b) {
      const std::vector<double>& x0 = x0_[b];
      if (!pose_[b]) {
        for (std::size_t i = 0; i < x0.size(); ++i) dx(o++) = x[b][i] - static_cast<T>(x0[i]);
        continue;
      }
      for (int i = 0; i < 3; ++i)
        dx(o++) = x[b][i] - static_cast<T>(x0[static_cast<std::size_t>(i)]);
      const Eigen::Map<const Eigen::Quaternion<T>> q(x[b] + 3);
      const Eigen::Quaternion<T> q0(static_cast<T>(x0[6]), static_cast<T>(x0[3]),
                                    static_cast<T>(x0[4]), static_cast<T>(x0[5]));
      const Eigen::Quaternion<T> u = q * q0.conjugate();
      const Eigen::Matrix<T, 3, 1> v = u.vec();
      const T n2 = v.squaredNorm();
      if (n2 < static_cast<T>(1e-20)) {
        dx.template segment<3>(o) = v / u.w();
      } else {
        const T n = sqrt(n2);
        dx.template segment<3>(o) = atan2(n, u.w()) / n * v;
      }
      o += 3;
    }
    Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, 1>> out(residual, s_.rows());
    out = s_.cast<T>() * dx + e_.cast<T>();
    return true;
  }

 private:
  std::vector<std::vector<double>> x0_;
  std::vector<bool> pose_;
  Eigen::MatrixXd s_;
  Eigen::VectorXd e_;
};

template <typename Prior>
ceres::CostFunction* prior_cost(const Prior& p) {
  std::vector<std::vector<double>> x0;
  std::vector<bool> pose;
  for (const auto& b : p.blocks) {
    x0.push_back(b.x0);
    pose.push_back(b.pose);
  }
  auto* c = new ceres::DynamicAutoDiffCostFunction<PriorFactor, 4>(
      new PriorFactor(std::move(x0), std::move(pose), p.sqrt_h, p.e));
  for (const auto& b : p.blocks) c->AddParameterBlock(b.size);
  c->SetNumResiduals(static_cast<int>(p.sqrt_h.rows()));
  return c;
}

// A Gaussian prior on one scalar block (a new ambiguity) or the link: (x - x0) / sigma.
class ScalarPrior {
 public:
  ScalarPrior(std::vector<double> x0, std::vector<double> sigma)
      : x0_(std::move(x0)), sigma_(std::move(sigma)) {}
  template <typename T>
  bool operator()(const T* const* x, T* r) const {
    for (std::size_t i = 0; i < x0_.size(); ++i)
      r[i] = (x[0][i] - static_cast<T>(x0_[i])) / static_cast<T>(sigma_[i]);
    return true;
  }
  static ceres::CostFunction* create(std::vector<double> x0, std::vector<double> sigma) {
    const int n = static_cast<int>(x0.size());
    auto* c = new ceres::DynamicAutoDiffCostFunction<ScalarPrior, 4>(
        new ScalarPrior(std::move(x0), std::move(sigma)));
    c->AddParameterBlock(n);
    c->SetNumResiduals(n);
    return c;
  }

 private:
  std::vector<double> x0_, sigma_;
};

// One residual block's whitened residual and its Jacobian in a tangent layout: block b's
// columns start at tangent_offset[b] (pose blocks 6 wide, through the manifold's Plus Jacobian).
struct Linearized {
  Eigen::MatrixXd j;
  Eigen::VectorXd r;
};

Linearized linearize(const ceres::CostFunction& cost, const std::vector<double*>& params,
                     const std::vector<int>& tangent_offset, const std::vector<bool>& is_pose,
                     int cols) {
  const int rows = cost.num_residuals();
  Linearized out;
  out.r.resize(rows);
  out.j = Eigen::MatrixXd::Zero(rows, cols);
  const auto& sizes = cost.parameter_block_sizes();
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> jac(
      params.size());
  std::vector<double*> jac_ptr(params.size());
  for (std::size_t b = 0; b < params.size(); ++b) {
    jac[b].resize(rows, sizes[b]);
    jac_ptr[b] = jac[b].data();
  }
  cost.Evaluate(params.data(), out.r.data(), jac_ptr.data());
  const PoseManifold pose_manifold;
  for (std::size_t b = 0; b < params.size(); ++b) {
    if (is_pose[b]) {
      Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus;
      pose_manifold.PlusJacobian(params[b], plus.data());
      out.j.block(0, tangent_offset[b], rows, 6) += jac[b] * plus;
    } else {
      out.j.block(0, tangent_offset[b], rows, sizes[b]) += jac[b];
    }
  }
  return out;
}

// Square roots of a symmetric positive semi-definite A = V L V^T: s = L^1/2 V^T (s^T s = A) and
// w = L^-1/2 V^T on the eigenvalues above the numerical floor (w^T w = A's pseudo-inverse).
struct PsdRoot {
  Eigen::MatrixXd s, w;
};
PsdRoot psd_root(const Eigen::MatrixXd& a) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (a + a.transpose()));
  const double eps = 1e-10 * std::max(1.0, es.eigenvalues().maxCoeff());
  const Eigen::Index n = a.rows();
  Eigen::VectorXd sq(n), isq(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double l = es.eigenvalues()(i);
    sq(i) = l > eps ? std::sqrt(l) : 0.0;
    isq(i) = l > eps ? 1.0 / std::sqrt(l) : 0.0;
  }
  return {sq.asDiagonal() * es.eigenvectors().transpose(),
          isq.asDiagonal() * es.eigenvectors().transpose()};
}

// The position block of the marginal covariance of `pose` over the whole problem: the
// Gauss-Newton information H = J^T J at the solution (tangent space, every parameter block),
// inverted for the three position columns by a dense LDL^T of H. A direction the window does not
// observe gets the huge variance it deserves (a relative regularization of 1e-12 keeps H
// factorable), where ceres::Covariance's DENSE_SVD pseudo-inverse would report it as certain,
// and costs 2 ms instead of 20 on a ten-keyframe window (measured, bench_lio).
// The regularized information (upper triangle) and each block's first column.
struct Information {
  Eigen::MatrixXd h;
  std::vector<double*> blocks;
  std::vector<int> col;
  int column_of(const double* p) const {
    for (std::size_t i = 0; i < blocks.size(); ++i)
      if (blocks[i] == p) return col[i];
    return -1;
  }
};
// H = J^T J of the problem's residual blocks except `without` (none: all of them), over every
// parameter block but those in `eliminate` (the visual landmarks), which are eliminated by their
// Schur complement: each residual block reaches at most one of them, so their part of H is
// block diagonal (3 x 3 per landmark) and H* = H_kk - sum_l H_kl H_ll^-1 H_lk is exact, with the
// same marginal covariance of the kept blocks as the full H (the regularization below applied
// to both parts, as it would be to the full H) at a fraction of the dense factorization's cost:
// 200 landmarks make 600 of a ten-keyframe window's ~850 tangent parameters.
bool information(ceres::Problem* problem, Information* out,
                 const std::vector<ceres::ResidualBlockId>& without = {},
                 const std::vector<double*>& eliminate = {}) {
  ceres::Problem::EvaluateOptions eo;
  std::vector<double*> all;
  problem->GetParameterBlocks(&all);
  std::vector<double*> elim;
  for (double* b : all) {
    if (std::find(eliminate.begin(), eliminate.end(), b) == eliminate.end()) {
      eo.parameter_blocks.push_back(b);
    } else {
      elim.push_back(b);
    }
  }
  out->blocks = eo.parameter_blocks;
  out->col.clear();
  int n = 0;
  for (double* b : eo.parameter_blocks) {
    out->col.push_back(n);
    n += problem->ParameterBlockTangentSize(b);
  }
  int n_elim = 0;
  for (double* b : elim) {
    if (problem->ParameterBlockTangentSize(b) != 3) return false;
    n_elim += 3;
  }
  eo.parameter_blocks.insert(eo.parameter_blocks.end(), elim.begin(), elim.end());
  if (!without.empty()) {
    problem->GetResidualBlocks(&eo.residual_blocks);
    std::erase_if(eo.residual_blocks, [&](ceres::ResidualBlockId id) {
      return std::find(without.begin(), without.end(), id) != without.end();
    });
  }
  eo.num_threads = 1;
  ceres::CRSMatrix j;
  if (!problem->Evaluate(eo, nullptr, nullptr, nullptr, &j)) return false;
  if (n + n_elim != j.num_cols) return false;
  Eigen::MatrixXd& h = out->h;
  h = Eigen::MatrixXd::Zero(n, n);
  // Per eliminated block: H_ll, and H_kl as (kept column, 3-row) pairs.
  struct Eliminated {
    Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
    std::vector<int> cols;
    std::vector<Eigen::RowVector3d> b;
  };
  std::vector<Eliminated> el(elim.size());
  for (int r = 0; r < j.num_rows; ++r) {
    const int b = j.rows[static_cast<std::size_t>(r)];
    const int e = j.rows[static_cast<std::size_t>(r) + 1];
    int l = -1;  // the eliminated block the row reaches, if any
    Eigen::RowVector3d jl = Eigen::RowVector3d::Zero();
    for (int a = b; a < e; ++a) {
      const int ca = j.cols[static_cast<std::size_t>(a)];
      const double va = j.values[static_cast<std::size_t>(a)];
      if (ca >= n) {
        if (l >= 0 && (ca - n) / 3 != l) return false;  // two landmarks in one residual block
        l = (ca - n) / 3;
        jl(ca - n - 3 * l) = va;
        continue;
      }
      for (int c = a; c < e; ++c) {
        const int cc = j.cols[static_cast<std::size_t>(c)];
        if (cc < n)
          h(std::min(ca, cc), std::max(ca, cc)) += va * j.values[static_cast<std::size_t>(c)];
      }
    }
    if (l < 0) continue;
    Eliminated& x = el[static_cast<std::size_t>(l)];
    x.c += jl.transpose() * jl;
    for (int a = b; a < e; ++a) {
      const int ca = j.cols[static_cast<std::size_t>(a)];
      if (ca >= n) continue;
      const auto it = std::find(x.cols.begin(), x.cols.end(), ca);
      const Eigen::RowVector3d v = j.values[static_cast<std::size_t>(a)] * jl;
      if (it == x.cols.end()) {
        x.cols.push_back(ca);
        x.b.push_back(v);
      } else {
        x.b[static_cast<std::size_t>(it - x.cols.begin())] += v;
      }
    }
  }
  double scale = n > 0 ? h.diagonal().maxCoeff() : 0.0;
  for (const Eliminated& x : el) scale = std::max(scale, x.c.diagonal().maxCoeff());
  scale = std::max(scale, 1e-300);
  for (int i = 0; i < n; ++i) h(i, i) += 1e-12 * scale + (h(i, i) == 0.0 ? 1.0 : 0.0);
  for (Eliminated& x : el) {
    for (int i = 0; i < 3; ++i) x.c(i, i) += 1e-12 * scale + (x.c(i, i) == 0.0 ? 1.0 : 0.0);
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(x.c);
    if (ldlt.info() != Eigen::Success) return false;
    const std::size_t m = x.cols.size();
    Eigen::MatrixXd bm(static_cast<Eigen::Index>(m), 3);
    for (std::size_t i = 0; i < m; ++i) bm.row(static_cast<Eigen::Index>(i)) = x.b[i];
    const Eigen::MatrixXd cinv_bt = ldlt.solve(bm.transpose());  // 3 x m
    for (std::size_t i = 0; i < m; ++i) {
      for (std::size_t k = 0; k < m; ++k) {
        const int ci = x.cols[i], ck = x.cols[k];
        if (ci > ck) continue;  // the upper triangle
        h(ci, ck) -=
            bm.row(static_cast<Eigen::Index>(i)).dot(cinv_bt.col(static_cast<Eigen::Index>(k)));
      }
    }
  }
  return true;
}

// The marginal covariance of the given columns (each 1 wide, or `width` from the first).
bool marginal_covariance(const Information& info, const std::vector<int>& cols,
                         Eigen::MatrixXd* out) {
  const Eigen::Index n = info.h.rows();
  const Eigen::LDLT<Eigen::MatrixXd, Eigen::Upper> ldlt(info.h);  // reads the upper triangle
  if (ldlt.info() != Eigen::Success) return false;
  Eigen::MatrixXd e = Eigen::MatrixXd::Zero(n, static_cast<Eigen::Index>(cols.size()));
  for (std::size_t i = 0; i < cols.size(); ++i) e(cols[i], static_cast<Eigen::Index>(i)) = 1.0;
  const Eigen::MatrixXd x = ldlt.solve(e);
  out->resize(static_cast<Eigen::Index>(cols.size()), static_cast<Eigen::Index>(cols.size()));
  for (std::size_t i = 0; i < cols.size(); ++i)
    out->row(static_cast<Eigen::Index>(i)) = x.row(cols[i]);
  *out = 0.5 * (*out + out->transpose());
  return out->allFinite();
}

// The position block of the marginal covariance of `pose` over the whole problem: the
// Gauss-Newton information H = J^T J at the solution (tangent space, every parameter block),
// inverted for the three position columns by a dense LDL^T of H. A direction the window does not
// observe gets the huge variance it deserves (a relative regularization of 1e-12 keeps H
// factorable), where ceres::Covariance's DENSE_SVD pseudo-inverse would report it as certain,
// and costs 2 ms instead of 20 on a ten-keyframe window (measured, bench_lio).
void newest_position_covariance(ceres::Problem* problem, const double* pose,
                                const std::vector<double*>& landmarks, Eigen::Matrix3d* out) {
  Information info;
  if (!information(problem, &info, {}, landmarks)) return;
  const int col = info.column_of(pose);
  if (col < 0) return;
  Eigen::MatrixXd c;
  if (marginal_covariance(info, {col, col + 1, col + 2}, &c)) *out = c;
}

// A held integer DD ambiguity: (N_a - N_r - z) / sigma.
class HoldFactor {
 public:
  HoldFactor(double dd_cycles, double sigma_cycles) : z_(dd_cycles), inv_(1.0 / sigma_cycles) {}
  template <typename T>
  bool operator()(const T* a, const T* r, T* res) const {
    res[0] = (a[0] - r[0] - static_cast<T>(z_)) * static_cast<T>(inv_);
    return true;
  }
  static ceres::CostFunction* create(double dd_cycles, double sigma_cycles) {
    return new ceres::AutoDiffCostFunction<HoldFactor, 1, 1, 1>(
        new HoldFactor(dd_cycles, sigma_cycles));
  }

 private:
  double z_, inv_;
};

// The IRLS weight of a standardised residual u (units of the robust scale): Huber min(1, c / |u|),
// Cauchy 1 / (1 + (u / c)^2) (spp.cc's), floored so a DD covariance stays factorable.
constexpr double kGatedWeight = 1e-6;  // a gated signal: its sigma x 1000, out of the fit

double robust_weight(RobustLoss loss, double c, double u) {
  const double a = std::fabs(u);
  double w = 1.0;
  if (loss == RobustLoss::kHuber) w = a > c ? c / a : 1.0;
  if (loss == RobustLoss::kCauchy) w = 1.0 / (1.0 + (a / c) * (a / c));
  return std::max(w, kGatedWeight);
}

double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const std::size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(h), v.end());
  const double hi = v[h];
  if (v.size() % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(h)));
}

// A block with its signals' sigmas divided by sqrt(w) (w: the reference, then the satellites).
DdBlock weighted(const DdBlock& b, const std::vector<double>& w) {
  if (w.size() != b.sats.size() + 1) return b;
  DdBlock out = b;
  out.ref.sigma_m /= std::sqrt(w[0]);
  for (std::size_t i = 0; i < out.sats.size(); ++i) out.sats[i].sigma_m /= std::sqrt(w[i + 1]);
  return out;
}

}  // namespace

SlidingWindow::SlidingWindow(const WindowOptions& options)
    : options_(options),
      gravity_(0.0, 0.0, -options.gravity_m_s2),
      code_variance_(options.code_variance_time_constant_s) {}

void SlidingWindow::start(const KeyframeState& first, const KeyframePrior& p) {
  keyframes_.clear();
  keyframes_.push_back(Keyframe{first, {}, {}, {}, {}, {}, {}, next_serial_++});
  Keyframe& k = keyframes_.back();
  tracks_.clear();
  prior_.blocks = {
      PriorBlock{k.state.pose.data(), 7, true, {first.pose.begin(), first.pose.end()}},
      PriorBlock{k.state.motion.data(), 9, false, {first.motion.begin(), first.motion.end()}}};
  Vector15 sigma;
  sigma << Eigen::Vector3d::Constant(p.position_m), Eigen::Vector3d::Constant(0.5 * p.attitude_rad),
      Eigen::Vector3d::Constant(p.velocity_m_s), Eigen::Vector3d::Constant(p.accel_bias_m_s2),
      Eigen::Vector3d::Constant(p.gyro_bias_rad_s);
  // The quaternion tangent is half the rotation angle (Ceres' EigenQuaternionManifold).
  prior_.sqrt_h = sigma.cwiseInverse().asDiagonal();
  prior_.e = Eigen::VectorXd::Zero(15);
  link_.fill(0.0);
  link_prior_folded_ = false;
  ambs_.clear();
  holds_.clear();
  for (auto& a : active_amb_) a.fill(-1);
}

void SlidingWindow::set_enu_anchor(const Eigen::Vector3d& origin_ecef_m) {
  gnss_ = true;
  anchor_ = EnuAnchor::at(origin_ecef_m);
}

int SlidingWindow::new_ambiguity(SatId sat, int slot, double init_cycles) {
  int idx = -1;
  for (std::size_t i = 0; i < ambs_.size() && idx < 0; ++i)
    if (!ambs_[i].in_use) idx = static_cast<int>(i);
  if (idx < 0) {
    ambs_.emplace_back();
    idx = static_cast<int>(ambs_.size()) - 1;
  }
  Ambiguity& a = ambs_[static_cast<std::size_t>(idx)];
  a = Ambiguity{};
  a.sat = sat;
  a.slot = slot;
  a.cycles[0] = a.init_cycles = init_cycles;
  a.in_use = a.active = true;
  return idx;
}

void SlidingWindow::add_gnss_epoch(const ImuPreintegration& pre, const Eigen::Vector3d& gyro_rad_s,
                                   std::span<const rtk::SingleDifference> sd) {
  Keyframe& k = keyframes_.back();
  GnssEpoch& e = k.gnss.emplace_back();
  e.link.pre = pre;
  e.link.gyro_rad_s = gyro_rad_s;
  e.link.gravity_m_s2 = gravity_;
  e.link.lever_arm_m = options_.lever_arm_m;
  e.link.anchor = anchor_;
  // The code's variance factor over the epochs (the wrong-fix protection's success rate): over
  // the window's weighted code at the epoch's first solve (count_code_variance), or here over
  // the raw SDs.
  const double t_s = k.state.t_s + pre.dt_s();
  e.dt_s = have_gnss_t_ ? t_s - last_gnss_t_s_ : 0.0;
  if (!options_.ar_code_variance_weighted) {
    code_variance_.update(sd, e.dt_s);
    e.counted = true;
  }
  last_gnss_t_s_ = t_s;
  have_gnss_t_ = true;
  for (const rtk::SingleDifference& d : sd) {
    const int si = d.sat.index();
    if (!d.phase_ok || si < 0 || si >= kMaxSatIndex) continue;
    int& act = active_amb_[static_cast<std::size_t>(si)][static_cast<std::size_t>(d.slot)];
    if (act >= 0 && !d.restarted) continue;
    if (act >= 0) ambs_[static_cast<std::size_t>(act)].active = false;
    act = new_ambiguity(d.sat, d.slot, (d.phase_m - d.code_m) / d.wavelength_m);
  }
  for (DdBlock& b : dd_blocks(sd, options_.phase_sigma_ratio)) {
    if (!b.phase) {
      e.code_w.emplace_back(b.sats.size() + 1, 1.0);
      e.code.push_back(std::move(b));
      continue;
    }
    std::vector<int> amb;
    auto slot_of = [&](const DdSignal& s) {
      return active_amb_[static_cast<std::size_t>(s.sat.index())][static_cast<std::size_t>(s.slot)];
    };
    amb.push_back(slot_of(b.ref));
    for (const DdSignal& s : b.sats) amb.push_back(slot_of(s));
    for (int a : amb) ++ambs_[static_cast<std::size_t>(a)].refs;
    e.phase.push_back(std::move(b));
    e.phase_amb.push_back(std::move(amb));
  }
  for (const rtk::SingleDifference& d : sd) {
    if (!std::isfinite(d.rover_doppler_hz) || !d.code_ok) continue;
    DopplerObs o;
    o.sat = d.sat;
    o.sat_pos_ecef_m = Eigen::Vector3d(d.sat_pos_m[0], d.sat_pos_m[1], d.sat_pos_m[2]);
    o.sat_vel_ecef_m_s = Eigen::Vector3d(d.sat_vel_m_s[0], d.sat_vel_m_s[1], d.sat_vel_m_s[2]);
    o.sat_clock_drift_s_s = d.sat_clock_drift_s_s;
    o.wavelength_m = d.wavelength_m;
    o.doppler_hz = d.rover_doppler_hz;
    // The SD code variance is the rover's and the base's: half of it is the rover's.
    o.sigma_m_s = std::sqrt(0.5 * d.var_code_m2) / options_.doppler_sigma_ratio;
    e.doppler.push_back(o);
  }
  e.doppler_w.assign(e.doppler.size(), 1.0);
}

void SlidingWindow::reweight_gnss() {
  if (options_.gnss_robust_loss == RobustLoss::kNone && options_.gnss_gate_false_alarm <= 0.0)
    return;
  const double c = options_.gnss_robust_threshold;
  // The gate in units of the robust scale: the two-sided normal quantile of the false alarm.
  const double gate = options_.gnss_gate_false_alarm > 0.0
                          ? std::sqrt(rtk::chi2_upper_quantile(1, options_.gnss_gate_false_alarm))
                          : 0.0;
  auto weight = [&](double u_scaled) {
    if (gate > 0.0 && std::fabs(u_scaled) > gate) return kGatedWeight;
    return robust_weight(options_.gnss_robust_loss, c, u_scaled);
  };
  std::vector<double> r, u, abs_u;
  for (Keyframe& k : keyframes_) {
    for (GnssEpoch& e : k.gnss) {
      Eigen::Vector3d p, v;
      antenna_ecef<double>(e.link, k.state.pose.data(), k.state.motion.data(), link_.data(), &p,
                           &v);
      // Code: u per signal of each block about the block's median residual.
      u.clear();
      for (const DdBlock& b : e.code) {
        r.clear();
        r.push_back(geo::geometric_range<double>(b.ref.sat_pos_ecef_m, p) + b.ref.rest_m -
                    b.ref.observed_m);
        for (const DdSignal& x : b.sats)
          r.push_back(geo::geometric_range<double>(x.sat_pos_ecef_m, p) + x.rest_m - x.observed_m);
        const double m = median_of(r);
        u.push_back((r[0] - m) / b.ref.sigma_m);
        for (std::size_t i = 0; i < b.sats.size(); ++i)
          u.push_back((r[i + 1] - m) / b.sats[i].sigma_m);
      }
      abs_u.resize(u.size());
      for (std::size_t i = 0; i < u.size(); ++i) abs_u[i] = std::fabs(u[i]);
      double scale = std::max(1.0, 1.4826 * median_of(abs_u));
      std::size_t j = 0;
      for (std::vector<double>& w : e.code_w)
        for (double& x : w) x = weight(u[j++] / scale);
      // Doppler: the range-rate residual without the clock drift, about the epoch's median.
      if (e.doppler.empty()) continue;
      r.clear();
      for (const DopplerObs& o : e.doppler) {
        r.push_back(geo::geometric_range_rate<double>(o.sat_pos_ecef_m, o.sat_vel_ecef_m_s, p, v) +
                    o.wavelength_m * o.doppler_hz - kSpeedOfLight_m_s * o.sat_clock_drift_s_s);
      }
      const double m = median_of(r);
      abs_u.resize(r.size());
      for (std::size_t i = 0; i < r.size(); ++i)
        abs_u[i] = std::fabs(r[i] - m) / e.doppler[i].sigma_m_s;
      scale = std::max(1.0, 1.4826 * median_of(abs_u));
      for (std::size_t i = 0; i < r.size(); ++i) e.doppler_w[i] = weight(abs_u[i] / scale);
    }
  }
}

void SlidingWindow::count_code_variance() {
  for (Keyframe& k : keyframes_) {
    for (GnssEpoch& e : k.gnss) {
      if (e.counted) continue;
      e.counted = true;
      Eigen::Vector3d p, v;
      antenna_ecef<double>(e.link, k.state.pose.data(), k.state.motion.data(), link_.data(), &p,
                           &v);
      // CodeVarianceFactor's least squares (rtk::DdCodeChi2: Sherman-Morrison per block, the
      // position taken out; the range with its Sagnac term, as the SDs' model), each signal's SD
      // variance divided by its weight. A gated signal
      // (kGatedWeight) is out of the fit and of the degrees of freedom; a gated reference leaves
      // its block's common term to the others (one row less).
      rtk::DdCodeChi2 ls;
      for (std::size_t b = 0; b < e.code.size(); ++b) {
        const DdBlock& blk = e.code[b];
        const std::vector<double>& w = e.code_w[b];
        auto in_fit = [](double x) { return x > 2.0 * kGatedWeight; };
        const Eigen::Vector3d dr = blk.ref.sat_pos_ecef_m - p;
        const double rr = geo::geometric_range<double>(blk.ref.sat_pos_ecef_m, p) + blk.ref.rest_m -
                          blk.ref.observed_m;
        const Eigen::Vector3d er = dr.normalized();
        ls.begin_block(blk.ref.sigma_m * blk.ref.sigma_m / w[0]);
        int rows = 0;
        for (std::size_t i = 0; i < blk.sats.size(); ++i) {
          const DdSignal& x = blk.sats[i];
          const Eigen::Vector3d d = x.sat_pos_ecef_m - p;
          const double vi =
              (geo::geometric_range<double>(x.sat_pos_ecef_m, p) + x.rest_m - x.observed_m) - rr;
          const double wi = w[i + 1] / (x.sigma_m * x.sigma_m);
          if (!std::isfinite(vi) || !(wi > 0.0)) continue;
          ls.add_row(er - d.normalized(), vi, wi);
          rows += in_fit(w[i + 1]) ? 1 : 0;
        }
        if (!in_fit(w[0])) rows = std::max(0, rows - 1);
        ls.end_block(rows);
      }
      double chi2_min = 0.0, dof = 0.0;
      ls.result(&chi2_min, &dof);
      code_variance_.add(chi2_min, dof, e.dt_s);
    }
  }
}

bool SlidingWindow::ambiguity(SatId sat, int slot, double* cycles) const {
  const int si = sat.index();
  if (si < 0 || si >= kMaxSatIndex || slot < 0 || slot >= rtk::kMaxFrequencies) return false;
  const int a = active_amb_[static_cast<std::size_t>(si)][static_cast<std::size_t>(slot)];
  if (a < 0) return false;
  *cycles = ambs_[static_cast<std::size_t>(a)].cycles[0];
  return true;
}

int SlidingWindow::ambiguities_in_use() const {
  int n = 0;
  for (const Ambiguity& a : ambs_) n += a.in_use ? 1 : 0;
  return n;
}

KeyframeState propagate_keyframe(const KeyframeState& s, const ImuPreintegration& pre,
                                 const Eigen::Vector3d& gravity_m_s2) {
  KeyframeState out = s;
  out.t_s = s.t_s + pre.dt_s();
  const Eigen::Quaterniond qi = s.attitude();
  const double dt = pre.dt_s();
  const Eigen::Vector3d ba = s.accel_bias(), bg = s.gyro_bias();
  const Eigen::Vector3d p = s.position() + s.velocity() * dt + 0.5 * gravity_m_s2 * dt * dt +
                            qi * pre.corrected_delta_p(ba, bg);
  const Eigen::Vector3d v = s.velocity() + gravity_m_s2 * dt + qi * pre.corrected_delta_v(ba, bg);
  const Eigen::Quaterniond q = (qi * Eigen::Quaterniond(pre.corrected_delta_r(bg))).normalized();
  for (int i = 0; i < 3; ++i) {
    out.pose[i] = p(i);
    out.motion[i] = v(i);
  }
  out.pose[3] = q.x();
  out.pose[4] = q.y();
  out.pose[5] = q.z();
  out.pose[6] = q.w();
  return out;
}

KeyframeState SlidingWindow::propagate(const ImuPreintegration& pre) const {
  return propagate_keyframe(keyframes_.back().state, pre, gravity_);
}

void SlidingWindow::add_keyframe(double t_s, const ImuPreintegration& pre) {
  KeyframeState next = propagate(pre);
  next.t_s = t_s;
  keyframes_.back().imu_to_next.assign(1, pre);
  keyframes_.push_back(Keyframe{next, {}, {}, {}, {}, {}, {}, next_serial_++});
}

void SlidingWindow::add_position(const Eigen::Vector3d& position_m, const Eigen::Matrix3d& cov_m2) {
  keyframes_.back().positions.emplace_back(position_m, cov_m2);
}

void SlidingWindow::add_tilt(const Eigen::Quaterniond& body_to_world, double sigma_rad) {
  keyframes_.back().tilts.emplace_back(body_to_world, sigma_rad);
}

void SlidingWindow::set_vehicle_constraint(const VehicleConstraint& c) {
  keyframes_.back().vehicle.assign(1, c);
}

void SlidingWindow::set_lidar(int i, const LidarScanCost& cost) {
  keyframes_[static_cast<std::size_t>(i)].lidar.assign(1, cost);
}

const SlidingWindow::Keyframe* SlidingWindow::keyframe_of(std::uint64_t serial) const {
  if (keyframes_.empty() || serial < keyframes_.front().serial) return nullptr;
  const std::uint64_t i = serial - keyframes_.front().serial;
  return i < keyframes_.size() ? &keyframes_[static_cast<std::size_t>(i)] : nullptr;
}

SlidingWindow::Keyframe* SlidingWindow::keyframe_of(std::uint64_t serial) {
  return const_cast<Keyframe*>(std::as_const(*this).keyframe_of(serial));
}

void SlidingWindow::add_visual(std::span<const VisualObservation> obs) {
  if (keyframes_.empty()) return;
  const std::uint64_t kf = keyframes_.back().serial;
  for (const VisualObservation& o : obs) {
    if (!o.xy.allFinite()) continue;
    Track& t = tracks_[o.track_id];
    if (!t.obs.empty() && t.obs.back().kf == kf) {
      t.obs.back().xy = o.xy;
    } else {
      t.obs.push_back({kf, o.xy});
    }
  }
}

int SlidingWindow::landmarks() const {
  int n = 0;
  for (const auto& [id, t] : tracks_) n += t.landmark ? 1 : 0;
  return n;
}

namespace {

// A keyframe's camera: camera-to-world rotation and centre.
struct CameraPose {
  Eigen::Matrix3d r_wc;
  Eigen::Vector3d c_w;
};
CameraPose camera_pose(const KeyframeState& s, const CameraExtrinsic& e) {
  const Eigen::Quaterniond q = s.attitude().normalized();
  return {(q * e.camera_to_body.normalized()).toRotationMatrix(),
          s.position() + q * e.camera_in_body_m};
}

}  // namespace

bool SlidingWindow::landmark_position(std::uint64_t id, Eigen::Vector3d* p_world_m) const {
  const auto it = tracks_.find(id);
  if (it == tracks_.end() || !it->second.landmark) return false;
  const Track& t = it->second;
  const Keyframe* a = keyframe_of(t.obs.front().kf);
  if (a == nullptr) return false;
  const CameraPose c = camera_pose(a->state, options_.camera);
  const Eigen::Vector3d p_ca = Eigen::Vector3d(t.lm[0], t.lm[1], 1.0) / t.lm[2];
  *p_world_m = c.r_wc * p_ca + c.c_w;
  return true;
}

int SlidingWindow::triangulate_tracks() {
  int have = landmarks();
  // Candidates: the longest tracks first (the ones a KLT front end trusts most).
  std::vector<std::pair<std::size_t, Track*>> cand;
  for (auto& [id, t] : tracks_)
    if (!t.landmark && t.obs.size() >= 2) cand.emplace_back(t.obs.size(), &t);
  std::stable_sort(cand.begin(), cand.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  const double cos_min = std::cos(options_.min_parallax_deg * M_PI / 180.0);
  int created = 0;
  for (auto& [n_obs, t] : cand) {
    if (have >= options_.max_landmarks) break;
    // Rays in the world frame; parallax between the anchor's and the widest other one.
    std::vector<CameraPose> cams;
    cams.reserve(t->obs.size());
    bool ok = true;
    for (const TrackObs& o : t->obs) {
      const Keyframe* k = keyframe_of(o.kf);
      if (k == nullptr) {
        ok = false;
        break;
      }
      cams.push_back(camera_pose(k->state, options_.camera));
    }
    if (!ok) continue;
    const Eigen::Vector3d ray0 =
        cams[0].r_wc * Eigen::Vector3d(t->obs[0].xy.x(), t->obs[0].xy.y(), 1.0).normalized();
    double cos_best = 1.0;
    for (std::size_t i = 1; i < t->obs.size(); ++i) {
      const Eigen::Vector3d ray =
          cams[i].r_wc * Eigen::Vector3d(t->obs[i].xy.x(), t->obs[i].xy.y(), 1.0).normalized();
      cos_best = std::min(cos_best, ray0.dot(ray));
    }
    if (cos_best > cos_min) continue;
    // DLT: x (r3 X + t3) - (r1 X + t1) = 0, y (r3 X + t3) - (r2 X + t2) = 0 per observation, in
    // world coordinates relative to the anchor's centre (conditioning).
    Eigen::MatrixXd a(2 * static_cast<Eigen::Index>(t->obs.size()), 4);
    for (std::size_t i = 0; i < t->obs.size(); ++i) {
      const Eigen::Matrix3d r_cw = cams[i].r_wc.transpose();
      const Eigen::Vector3d t_cw = -r_cw * (cams[i].c_w - cams[0].c_w);
      Eigen::Matrix<double, 3, 4> p;
      p << r_cw, t_cw;
      const auto row = static_cast<Eigen::Index>(2 * i);
      a.row(row) = t->obs[i].xy.x() * p.row(2) - p.row(0);
      a.row(row + 1) = t->obs[i].xy.y() * p.row(2) - p.row(1);
    }
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
    const Eigen::Vector4d x = svd.matrixV().col(3);
    if (std::abs(x(3)) < 1e-12) continue;
    const Eigen::Vector3d p_rel = x.head<3>() / x(3);
    bool in_front = true;
    for (std::size_t i = 0; i < cams.size(); ++i) {
      const double z = (cams[i].r_wc.transpose() * (p_rel + cams[0].c_w - cams[i].c_w)).z();
      in_front = in_front && z > options_.min_depth_m && z < options_.max_depth_m;
    }
    if (!in_front) continue;
    // Every observation within visual_outlier_px of the point (a wrong match among three or
    // more rays shows here; between two it shows in the solve's residuals).
    const double limit = options_.visual_outlier_px / options_.camera_focal_px;
    bool fits = true;
    for (std::size_t i = 0; i < cams.size() && fits; ++i) {
      const Eigen::Vector3d p_c = cams[i].r_wc.transpose() * (p_rel + cams[0].c_w - cams[i].c_w);
      fits = (p_c.head<2>() / p_c.z() - t->obs[i].xy).norm() <= limit;
    }
    if (!fits) continue;
    if (options_.visual_low_lying) {
      std::vector<vision::TrackView> views(cams.size());
      for (std::size_t i = 0; i < cams.size(); ++i)
        views[i] = {cams[i].c_w, cams[i].r_wc, t->obs[i].xy};
      if (vision::assess_landmark(views, options_.visual_selection).verdict !=
          vision::LandmarkVerdict::kSelected) {
        continue;
      }
    }
    const Eigen::Vector3d p_ca = cams[0].r_wc.transpose() * p_rel;
    t->lm = {p_ca.x() / p_ca.z(), p_ca.y() / p_ca.z(), 1.0 / p_ca.z()};
    t->landmark = true;
    ++have;
    ++created;
  }
  return created;
}

void SlidingWindow::visual_factors(Track& t, std::vector<Term>* out) {
  Keyframe* a = keyframe_of(t.obs.front().kf);
  if (a == nullptr) return;
  const double sigma = options_.visual_sigma_px / options_.camera_focal_px;
  out->push_back({AnchorFactor::create(t.obs.front().xy, sigma), {t.lm.data()}});
  for (std::size_t i = 1; i < t.obs.size(); ++i) {
    Keyframe* k = keyframe_of(t.obs[i].kf);
    if (k == nullptr) continue;
    out->push_back({VisualFactor::create(t.obs[i].xy, options_.camera, sigma),
                    {a->state.pose.data(), k->state.pose.data(), t.lm.data()}});
  }
}

void SlidingWindow::reject_visual_outliers(double limit_px, SolveReport* report) {
  const double sigma = options_.visual_sigma_px / options_.camera_focal_px;
  const double limit = limit_px / options_.visual_sigma_px;  // whitened
  for (auto it = tracks_.begin(); it != tracks_.end();) {
    Track& t = it->second;
    if (!t.landmark) {
      ++it;
      continue;
    }
    const double depth = 1.0 / t.lm[2];
    bool drop = !(t.lm[2] > 0.0) || depth < options_.min_depth_m || depth > options_.max_depth_m;
    // The anchor's own observation off: the landmark goes (its anchor cannot move).
    const AnchorFactor af(t.obs.front().xy, sigma);
    Eigen::Vector2d ra;
    af(t.lm.data(), ra.data());
    drop = drop || !(ra.norm() <= limit);
    std::vector<bool> bad(t.obs.size(), false);
    int n_bad = 0;
    const Keyframe* a = keyframe_of(t.obs.front().kf);
    for (std::size_t i = 1; i < t.obs.size() && !drop && a != nullptr; ++i) {
      const Keyframe* k = keyframe_of(t.obs[i].kf);
      if (k == nullptr) continue;
      const VisualFactor f(t.obs[i].xy, options_.camera, sigma);
      Eigen::Vector2d r;
      f(a->state.pose.data(), k->state.pose.data(), t.lm.data(), r.data());
      const Eigen::Vector3d p_c = VisualFactor::in_observer(
          a->state.pose.data(), k->state.pose.data(), t.lm.data(),
          options_.camera.camera_to_body.normalized(), options_.camera.camera_in_body_m);
      if (!(r.norm() <= limit) || p_c.z() <= 0.0) {
        bad[i] = true;
        ++n_bad;
      }
    }
    // Half of the observations off: the anchor's own observation (or the track) is the wrong one.
    const int n_res = static_cast<int>(t.obs.size()) - 1;
    if (drop || 2 * n_bad >= std::max(2, n_res)) {
      report->n_visual_outliers += n_bad;
      ++report->n_landmarks_dropped;
      it = tracks_.erase(it);
      continue;
    }
    if (n_bad > 0) {
      report->n_visual_outliers += n_bad;
      std::vector<TrackObs> kept;
      for (std::size_t i = 0; i < t.obs.size(); ++i)
        if (!bad[i]) kept.push_back(t.obs[i]);
      t.obs = std::move(kept);
      if (t.obs.size() < 2) {
        t.landmark = false;
        ++report->n_landmarks_dropped;
      }
    }
    ++it;
  }
}

void SlidingWindow::translate(const Eigen::Vector3d& delta_m) {
  for (Keyframe& k : keyframes_) {
    for (int i = 0; i < 3; ++i) k.state.pose[i] += delta_m(i);
    for (LidarScanCost& l : k.lidar) l.translate(delta_m);
  }
  for (PriorBlock& b : prior_.blocks) {
    if (!b.pose) continue;
    for (int i = 0; i < 3; ++i) b.x0[static_cast<std::size_t>(i)] += delta_m(i);
  }
}

SolveReport SlidingWindow::solve(Marginalize marginalize, int max_iterations) {
  SolveReport report;
  if (keyframes_.empty()) return report;
  for (Keyframe& k : keyframes_) {
    if (k.imu_to_next.empty()) continue;
    ImuPreintegration& pre = k.imu_to_next[0];
    if ((k.state.gyro_bias() - pre.gyro_bias_rad_s()).norm() >
            options_.reintegrate_gyro_bias_rad_s ||
        (k.state.accel_bias() - pre.accel_bias_m_s2()).norm() >
            options_.reintegrate_accel_bias_m_s2) {
      pre.reintegrate(k.state.accel_bias(), k.state.gyro_bias());
      ++report.reintegrated;
    }
  }
  reweight_gnss();
  count_code_variance();
  reject_visual_outliers(options_.visual_gate_px, &report);
  report.n_landmarks_created = triangulate_tracks();
  ceres::Problem problem;
  for (Keyframe& k : keyframes_) {
    problem.AddParameterBlock(k.state.pose.data(), 7, new PoseManifold());
    problem.AddParameterBlock(k.state.motion.data(), 9);
  }
  {
    std::vector<Term> visual;
    for (auto& [id, t] : tracks_) {
      if (!t.landmark) continue;
      ++report.n_landmarks;
      visual_factors(t, &visual);
    }
    report.n_visual_residuals = static_cast<int>(visual.size());
    // One loss for all of them (the problem deletes it once).
    const double c = options_.visual_loss_px / options_.visual_sigma_px;
    ceres::LossFunction* loss = nullptr;
    if (!visual.empty()) {
      loss = options_.visual_loss == WindowOptions::VisualLoss::kCauchy
                 ? static_cast<ceres::LossFunction*>(new ceres::CauchyLoss(c))
                 : new ceres::HuberLoss(c);
    }
    for (Term& t : visual) problem.AddResidualBlock(t.cost, loss, t.blocks);
  }
  {
    std::vector<double*> blocks;
    for (const PriorBlock& b : prior_.blocks) blocks.push_back(b.ptr);
    problem.AddResidualBlock(prior_cost(prior_), nullptr, blocks);
  }
  std::vector<Term> gnss_terms;
  for (Keyframe& k : keyframes_) gnss_factors(k, &gnss_terms);
  initial_gnss_priors(&gnss_terms, false);
  for (Term& t : gnss_terms) problem.AddResidualBlock(t.cost, nullptr, t.blocks);
  for (std::size_t i = 0; i < keyframes_.size(); ++i) {
    Keyframe& k = keyframes_[i];
    for (const auto& [z, cov] : k.positions) {
      problem.AddResidualBlock(PositionFactor::create(z, cov, options_.lever_arm_m), nullptr,
                               k.state.pose.data());
    }
    for (const auto& [q, sigma] : k.tilts) {
      problem.AddResidualBlock(TiltFactor::create(q, sigma), nullptr, k.state.pose.data());
    }
    for (const LidarScanCost& l : k.lidar) {
      problem.AddResidualBlock(l.create(), nullptr, k.state.pose.data());
    }
    for (const VehicleConstraint& c : k.vehicle) {
      problem.AddResidualBlock(VehicleVelocityFactor::create(c), nullptr, k.state.pose.data(),
                               k.state.motion.data());
    }
    if (!k.imu_to_next.empty() && i + 1 < keyframes_.size()) {
      Keyframe& n = keyframes_[i + 1];
      problem.AddResidualBlock(ImuFactor::create(k.imu_to_next[0], gravity_), nullptr,
                               k.state.pose.data(), k.state.motion.data(), n.state.pose.data(),
                               n.state.motion.data());
    }
  }
  ceres::Solver::Options o;
  // The window's normal equations are block-banded (each factor touches one or two keyframes):
  // sparse Cholesky beats dense QR 1.7x on ten LIO keyframes (measured on canyon 1).
  o.linear_solver_type = ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)
                             ? ceres::SPARSE_NORMAL_CHOLESKY
                             : ceres::DENSE_NORMAL_CHOLESKY;
  // With visual landmarks (3 parameters each, each factor on one of them): the Schur complement,
  // landmarks eliminated first, as in bundle adjustment, and the reduced system (keyframes, link,
  // ambiguities: ~260 parameters of ten keyframes, coupled through the ambiguities) dense.
  // bench_gvio (150 landmarks, canyon 1): CPU per window update 39 ms with SPARSE_SCHUR, 28 ms
  // with DENSE_SCHUR (the same estimates).
  if (report.n_landmarks > 0) {
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    std::vector<double*> blocks;
    problem.GetParameterBlocks(&blocks);
    for (double* b : blocks) ordering->AddElementToGroup(b, 1);
    for (auto& [id, t] : tracks_) {
      if (t.landmark && problem.HasParameterBlock(t.lm.data()))
        ordering->AddElementToGroup(t.lm.data(), 0);
    }
    o.linear_solver_ordering = ordering;
    o.linear_solver_type = ceres::DENSE_SCHUR;
  }
  o.max_num_iterations = max_iterations > 0 ? max_iterations : options_.max_iterations;
  o.max_solver_time_in_seconds = options_.max_solver_time_s;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  // Holds whose ambiguities are still in the problem.
  std::erase_if(holds_, [&](const Hold& h) {
    return !ambs_[static_cast<std::size_t>(h.amb)].in_use ||
           !ambs_[static_cast<std::size_t>(h.ref)].in_use ||
           !problem.HasParameterBlock(ambs_[static_cast<std::size_t>(h.amb)].cycles.data()) ||
           !problem.HasParameterBlock(ambs_[static_cast<std::size_t>(h.ref)].cycles.data());
  });
  std::vector<ceres::ResidualBlockId> hold_ids;
  auto add_hold = [&](const Hold& h) {
    hold_ids.push_back(
        problem.AddResidualBlock(HoldFactor::create(h.dd_cycles, options_.hold_sigma_cycles),
                                 nullptr, ambs_[static_cast<std::size_t>(h.amb)].cycles.data(),
                                 ambs_[static_cast<std::size_t>(h.ref)].cycles.data()));
  };
  for (const Hold& h : holds_) add_hold(h);
  ceres::Solver::Summary summary;
  ceres::Solve(o, &problem, &summary);
  if (options_.resolve_ambiguities && gnss_ && marginalize == Marginalize::kYes &&
      summary.IsSolutionUsable()) {
    const std::size_t held = holds_.size();
    resolve(&problem, hold_ids, &report);
    if (holds_.size() > held) {
      // The float state, to return to when the wrong-fix test takes the fix back.
      std::vector<double*> blocks;
      problem.GetParameterBlocks(&blocks);
      std::vector<std::vector<double>> saved;
      saved.reserve(blocks.size());
      for (double* b : blocks) {
        const int size = problem.ParameterBlockSize(b);
        saved.emplace_back(b, b + size);
      }
      const std::size_t first_new_id = hold_ids.size();
      for (std::size_t i = held; i < holds_.size(); ++i) add_hold(holds_[i]);
      ceres::Solver::Summary fixed;
      ceres::Solve(o, &problem, &fixed);
      const bool pass =
          fixed.IsSolutionUsable() && (!options_.wrong_fix_check || fix_residuals_pass(&report));
      if (pass) {
        summary = fixed;
      } else {
        // A fix the residuals reject is output as float and never held (RtkStage's rule).
        for (std::size_t i = 0; i < blocks.size(); ++i)
          std::copy(saved[i].begin(), saved[i].end(), blocks[i]);
        for (std::size_t i = first_new_id; i < hold_ids.size(); ++i)
          problem.RemoveResidualBlock(hold_ids[i]);
        hold_ids.resize(first_new_id);
        holds_.resize(held);
        report.fixed = false;
        report.fix_rejected = fixed.IsSolutionUsable();
      }
    }
  }
  report.usable = summary.IsSolutionUsable();
  report.iterations = static_cast<int>(summary.iterations.size());
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  report.solver_time_s = summary.total_time_in_seconds;
  report.n_residual_blocks = summary.num_residual_blocks;
  report.n_parameter_blocks = summary.num_parameter_blocks;
  report.n_effective_parameters = summary.num_effective_parameters;
  report.n_residuals = summary.num_residuals;
  report.n_gnss_residual_blocks = static_cast<int>(gnss_terms.size());
  // Only the solve whose result stays (it marginalizes; the association rounds before it are
  // re-solved): the dense covariance costs more than the solve.
  if (marginalize == Marginalize::kYes) newest_cov_.setZero();
  if (options_.newest_covariance && report.usable && marginalize == Marginalize::kYes) {
    std::vector<double*> landmarks;
    for (auto& [id, t] : tracks_)
      if (t.landmark) landmarks.push_back(t.lm.data());
    newest_position_covariance(&problem, keyframes_.back().state.pose.data(), landmarks,
                               &newest_cov_);
  }
  for (Keyframe& k : keyframes_) {
    Eigen::Map<Eigen::Quaterniond> q(k.state.pose.data() + 3);
    q.normalize();
  }
  if (report.usable) reject_visual_outliers(options_.visual_outlier_px, &report);
  if (marginalize == Marginalize::kYes) {
    while (options_.max_keyframes > 0 && size() > options_.max_keyframes) marginalize_oldest();
  }
  return report;
}

bool SlidingWindow::fix_residuals_pass(SolveReport* report) {
  const GnssEpoch* e = nullptr;
  const Keyframe* kf = nullptr;
  for (auto k = keyframes_.rbegin(); k != keyframes_.rend() && e == nullptr; ++k) {
    if (!k->gnss.empty()) {
      e = &k->gnss.back();
      kf = &*k;
    }
  }
  if (e == nullptr) return true;
  // Whitened residuals of each factor of the epoch at the fixed solution: the sum of squares is
  // the DD chi-square on the block's full covariance (as RtkStage::validate_fix's).
  auto chi2 = [&](ceres::CostFunction* cost, const std::vector<const double*>& blocks, int* rows) {
    const std::unique_ptr<ceres::CostFunction> owned(cost);
    std::vector<double> r(static_cast<std::size_t>(cost->num_residuals()));
    if (!cost->Evaluate(blocks.data(), r.data(), nullptr)) return 1e300;
    *rows += cost->num_residuals();
    double sum = 0.0;
    for (const double v : r) sum += v * v;
    return sum;
  };
  int code_rows = 0, phase_rows = 0;
  double code = 0.0, phase = 0.0;
  for (std::size_t i = 0; i < e->code.size(); ++i) {
    code += chi2(DdPseudorangeFactor::create(e->link, weighted(e->code[i], e->code_w[i])),
                 {kf->state.pose.data(), kf->state.motion.data(), link_.data()}, &code_rows);
  }
  for (std::size_t i = 0; i < e->phase.size(); ++i) {
    std::vector<const double*> blocks{kf->state.pose.data(), kf->state.motion.data(), link_.data()};
    for (int a : e->phase_amb[i])
      blocks.push_back(ambs_[static_cast<std::size_t>(a)].cycles.data());
    phase += chi2(DdCarrierFactor::create(e->link, e->phase[i]), blocks, &phase_rows);
  }
  const double alpha = options_.wrong_fix_false_alarm;
  report->fix_phase_statistic = phase;
  report->fix_phase_threshold = rtk::chi2_upper_quantile(std::max(1, phase_rows - 3), alpha);
  report->fix_code_statistic = code;
  report->fix_code_threshold = code_rows > 3 ? rtk::chi2_upper_quantile(code_rows - 3, alpha) : 0.0;
  if (phase_rows > 0 && phase > report->fix_phase_threshold) return false;
  return code_rows <= 3 || code <= report->fix_code_threshold;
}

void SlidingWindow::resolve(ceres::Problem* problem,
                            const std::vector<ceres::ResidualBlockId>& hold_ids,
                            SolveReport* report) {
  const GnssEpoch* e = nullptr;
  for (auto k = keyframes_.rbegin(); k != keyframes_.rend() && e == nullptr; ++k)
    if (!k->gnss.empty()) e = &k->gnss.back();
  if (e == nullptr) return;
  // The newest epoch's fixable DD pairs, highest first.
  struct Pair {
    int amb, ref;
    double el_rad;
  };
  std::vector<Pair> pairs;
  for (std::size_t i = 0; i < e->phase.size(); ++i) {
    const DdBlock& b = e->phase[i];
    if (!b.ref.fixable) continue;
    for (std::size_t j = 0; j < b.sats.size(); ++j) {
      if (b.sats[j].fixable)
        pairs.push_back({e->phase_amb[i][j + 1], e->phase_amb[i][0], b.sats[j].el_rad});
    }
  }
  // Held pairs first (their integers are known: the window has them at the hold's sigma), then by
  // elevation: partial AR drops the new and the low ones first.
  auto held = [&](const Pair& p) {
    for (const Hold& h : holds_)
      if (h.amb == p.amb && h.ref == p.ref) return true;
    return false;
  };
  std::stable_sort(pairs.begin(), pairs.end(), [&](const Pair& x, const Pair& y) {
    const bool hx = held(x), hy = held(y);
    return hx != hy ? hx : x.el_rad > y.el_rad;
  });
  const int n = static_cast<int>(pairs.size());
  report->n_ambiguities = n;
  if (n < options_.ar_min_ambiguities) return;
  // The visual landmarks are eliminated from the information (Schur complement), not inverted.
  std::vector<double*> landmarks;
  for (auto& [id, t] : tracks_)
    if (t.landmark) landmarks.push_back(t.lm.data());
  Information info;
  if (!information(problem, &info, {}, landmarks)) return;
  // The SD ambiguities involved, their covariance, the DD transform.
  std::vector<int> sd_of, cols;
  auto index_of = [&](int amb) {
    for (std::size_t i = 0; i < sd_of.size(); ++i)
      if (sd_of[i] == amb) return static_cast<int>(i);
    sd_of.push_back(amb);
    cols.push_back(info.column_of(ambs_[static_cast<std::size_t>(amb)].cycles.data()));
    return static_cast<int>(sd_of.size()) - 1;
  };
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(n, 2 * n);
  for (int k = 0; k < n; ++k) {
    d(k, index_of(pairs[static_cast<std::size_t>(k)].amb)) = 1.0;
    d(k, index_of(pairs[static_cast<std::size_t>(k)].ref)) -= 1.0;
  }
  for (int c : cols)
    if (c < 0) return;
  Eigen::MatrixXd q_sd;
  if (!marginal_covariance(info, cols, &q_sd)) return;
  const Eigen::MatrixXd dd = d.leftCols(static_cast<Eigen::Index>(sd_of.size()));
  const Eigen::MatrixXd q = dd * q_sd * dd.transpose();
  // ADOP before the holds: det(Qa)^(1 / 2n) of the float information.
  auto adop = [](const Eigen::MatrixXd& qa) {
    const Eigen::LLT<Eigen::MatrixXd> llt(qa);
    if (llt.info() != Eigen::Success) return 0.0;
    double log_det_half = 0.0;
    for (Eigen::Index i = 0; i < qa.rows(); ++i) log_det_half += std::log(llt.matrixL()(i, i));
    return std::exp(log_det_half / static_cast<double>(qa.rows()));
  };
  report->adop_float_cycles = adop(q);
  if (!hold_ids.empty()) {
    Information float_info;
    Eigen::MatrixXd q_float;
    if (information(problem, &float_info, hold_ids, landmarks)) {
      std::vector<int> float_cols;
      float_cols.reserve(sd_of.size());
      for (int amb : sd_of) {
        float_cols.push_back(
            float_info.column_of(ambs_[static_cast<std::size_t>(amb)].cycles.data()));
      }
      if (std::find(float_cols.begin(), float_cols.end(), -1) == float_cols.end() &&
          marginal_covariance(float_info, float_cols, &q_float))
        report->adop_float_cycles = adop(dd * q_float * dd.transpose());
    }
  }
  const double f = code_variance_.factor();
  report->code_variance_factor = f;
  Eigen::VectorXd a(n);
  for (int k = 0; k < n; ++k) {
    const Pair& p = pairs[static_cast<std::size_t>(k)];
    a(k) = ambs_[static_cast<std::size_t>(p.amb)].cycles[0] -
           ambs_[static_cast<std::size_t>(p.ref)].cycles[0];
  }
  // Partial AR: the lowest satellites leave one at a time.
  Eigen::MatrixXd cand(n, 2);
  std::array<double, 2> res_sq{};
  for (int m = n; m >= std::max(options_.ar_min_ambiguities, n - options_.ar_max_drops); --m) {
    const rtk::LambdaResult r =
        lambda_.solve(a.head(m), q.topLeftCorner(m, m), 2, cand.topRows(m), res_sq);
    if (m == n) report->adop_cycles = r.adop_cycles;
    report->ratio = r.ratio;
    report->model_success_rate = r.success_rate;
    // Qa scaled by the code's variance factor (RtkStage::try_fix has the reasoning).
    report->success_rate = options_.ar_code_variance_factor && f > 1.0
                               ? rtk::scaled_success_rate(lambda_.conditional_variances(), f)
                               : r.success_rate;
    if (!r.ok || r.ratio < options_.ar_ratio || report->success_rate < options_.ar_min_success_rate)
      continue;
    for (int k = 0; k < m; ++k) {
      const Pair& p = pairs[static_cast<std::size_t>(k)];
      bool have = false;
      for (const Hold& h : holds_) have = have || (h.amb == p.amb && h.ref == p.ref);
      if (!have) holds_.push_back({p.amb, p.ref, cand(k, 0)});
    }
    report->fixed = true;
    report->n_fixed = m;
    return;
  }
}

void SlidingWindow::gnss_factors(Keyframe& k, std::vector<Term>* out) {
  for (GnssEpoch& e : k.gnss) {
    for (std::size_t i = 0; i < e.code.size(); ++i) {
      out->push_back({DdPseudorangeFactor::create(e.link, weighted(e.code[i], e.code_w[i])),
                      {k.state.pose.data(), k.state.motion.data(), link_.data()}});
    }
    for (std::size_t i = 0; i < e.phase.size(); ++i) {
      Term t{DdCarrierFactor::create(e.link, e.phase[i]),
             {k.state.pose.data(), k.state.motion.data(), link_.data()}};
      for (int a : e.phase_amb[i])
        t.blocks.push_back(ambs_[static_cast<std::size_t>(a)].cycles.data());
      out->push_back(std::move(t));
    }
    if (!e.doppler.empty()) {
      std::vector<DopplerObs> obs = e.doppler;
      for (std::size_t i = 0; i < obs.size() && i < e.doppler_w.size(); ++i)
        obs[i].sigma_m_s /= std::sqrt(e.doppler_w[i]);
      out->push_back(
          {DopplerFactor::create(e.link, std::move(obs)),
           {k.state.pose.data(), k.state.motion.data(), link_.data(), e.drift_m_s.data()}});
    }
  }
}

void SlidingWindow::initial_gnss_priors(std::vector<Term>* terms, bool fold) {
  // The blocks the terms use: the link's and each ambiguity's initial prior goes with them until
  // a marginalization (fold) takes it into the prior.
  bool link_used = false;
  std::vector<bool> amb_used(ambs_.size(), false);
  for (const Term& t : *terms) {
    for (double* b : t.blocks) {
      if (b == link_.data()) link_used = true;
      for (std::size_t i = 0; i < ambs_.size(); ++i)
        if (b == ambs_[i].cycles.data()) amb_used[i] = true;
    }
  }
  std::vector<Term> priors;
  if (link_used && !link_prior_folded_) {
    const double y = options_.link_yaw_sigma_rad, t = options_.link_translation_sigma_m;
    priors.push_back({ScalarPrior::create({0, 0, 0, 0}, {y, t, t, t}), {link_.data()}});
    if (fold) link_prior_folded_ = true;
  }
  for (std::size_t i = 0; i < ambs_.size(); ++i) {
    Ambiguity& a = ambs_[i];
    if (!amb_used[i] || a.prior_folded) continue;
    priors.push_back({ScalarPrior::create({a.init_cycles}, {options_.ambiguity_init_sigma_cycles}),
                      {a.cycles.data()}});
    if (fold) a.prior_folded = true;
  }
  for (Term& t : priors) terms->push_back(std::move(t));
}

void SlidingWindow::marginalize_oldest() {
  Keyframe& k0 = keyframes_[0];
  Keyframe& k1 = keyframes_[1];
  // Every factor on keyframe 0, as (cost, blocks).
  std::vector<Term> terms;
  {
    std::vector<double*> blocks;
    for (const PriorBlock& b : prior_.blocks) blocks.push_back(b.ptr);
    terms.push_back({prior_cost(prior_), blocks});
  }
  for (const auto& [z, cov] : k0.positions)
    terms.push_back({PositionFactor::create(z, cov, options_.lever_arm_m), {k0.state.pose.data()}});
  for (const auto& [q, sigma] : k0.tilts)
    terms.push_back({TiltFactor::create(q, sigma), {k0.state.pose.data()}});
  for (const LidarScanCost& l : k0.lidar) terms.push_back({l.create(), {k0.state.pose.data()}});
  for (const VehicleConstraint& v : k0.vehicle) {
    terms.push_back(
        {VehicleVelocityFactor::create(v), {k0.state.pose.data(), k0.state.motion.data()}});
  }
  if (!k0.imu_to_next.empty()) {
    terms.push_back({ImuFactor::create(k0.imu_to_next[0], gravity_),
                     {k0.state.pose.data(), k0.state.motion.data(), k1.state.pose.data(),
                      k1.state.motion.data()}});
  }
  gnss_factors(k0, &terms);
  initial_gnss_priors(&terms, true);
  // Keyframe 0's ambiguity references leave with it.
  for (const GnssEpoch& e : k0.gnss) {
    for (const auto& amb : e.phase_amb)
      for (int a : amb) --ambs_[static_cast<std::size_t>(a)].refs;
  }
  // The blocks, eliminated ones (keyframe 0, its drifts, retired ambiguities no factor left in
  // the window uses) first, then the kept ones.
  struct Block {
    double* ptr;
    int size, tangent;
    bool pose, keep;
  };
  std::vector<Block> blocks;
  auto find = [&](double* p) {
    for (std::size_t i = 0; i < blocks.size(); ++i)
      if (blocks[i].ptr == p) return static_cast<int>(i);
    return -1;
  };
  auto eliminated = [&](double* p) {
    if (p == k0.state.pose.data() || p == k0.state.motion.data()) return true;
    for (const GnssEpoch& e : k0.gnss)
      if (p == e.drift_m_s.data()) return true;
    for (const Ambiguity& a : ambs_)
      if (p == a.cycles.data()) return !a.active && a.refs <= 0;
    return false;
  };
  for (Term& t : terms) {
    const auto& sizes = t.cost->parameter_block_sizes();
    for (std::size_t b = 0; b < t.blocks.size(); ++b) {
      if (find(t.blocks[b]) >= 0) continue;
      const bool pose = sizes[b] == 7;
      blocks.push_back(
          {t.blocks[b], sizes[b], pose ? 6 : sizes[b], pose, !eliminated(t.blocks[b])});
    }
  }
  std::stable_partition(blocks.begin(), blocks.end(), [](const Block& b) { return !b.keep; });
  std::vector<int> offset(blocks.size());
  int n = 0, m = 0;
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    offset[i] = n;
    n += blocks[i].tangent;
    if (!blocks[i].keep) m = n;
  }
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
  for (Term& t : terms) {
    std::unique_ptr<ceres::CostFunction> c(t.cost);
    std::vector<int> off;
    std::vector<bool> pose;
    for (double* p : t.blocks) {
      const int i = find(p);
      off.push_back(offset[static_cast<std::size_t>(i)]);
      pose.push_back(blocks[static_cast<std::size_t>(i)].pose);
    }
    const Linearized l = linearize(*c, t.blocks, off, pose, n);
    h += l.j.transpose() * l.j;
    b += l.j.transpose() * l.r;
  }
  // Schur complement onto the kept blocks.
  const int r = n - m;
  const PsdRoot r00 = psd_root(h.topLeftCorner(m, m));
  const Eigen::MatrixXd h00_inv = r00.w.transpose() * r00.w;
  const Eigen::MatrixXd h_star =
      h.bottomRightCorner(r, r) - h.bottomLeftCorner(r, m) * h00_inv * h.topRightCorner(m, r);
  const Eigen::VectorXd b_star = b.tail(r) - h.bottomLeftCorner(r, m) * h00_inv * b.head(m);
  // H* = S^T S, S^T e = b*.
  const PsdRoot root = psd_root(h_star);
  prior_.blocks.clear();
  for (const Block& x : blocks) {
    if (!x.keep) continue;
    prior_.blocks.push_back(
        PriorBlock{x.ptr, x.size, x.pose, std::vector<double>(x.ptr, x.ptr + x.size)});
  }
  prior_.sqrt_h = root.s;
  prior_.e = root.w * b_star;
  for (Ambiguity& a : ambs_)
    if (a.in_use && eliminated(a.cycles.data()) && find(a.cycles.data()) >= 0) a.in_use = false;
  // Retired ambiguities no factor ever used (or whose last use was eliminated) free their slot.
  for (Ambiguity& a : ambs_) {
    if (a.in_use && !a.active && a.refs <= 0) {
      bool in_prior = false;
      for (const PriorBlock& p : prior_.blocks) in_prior = in_prior || p.ptr == a.cycles.data();
      if (!in_prior) a.in_use = false;
    }
  }
  // Keyframe 0's visual observations leave with it, and the landmarks anchored in it (every
  // landmark it sees: a landmark's anchor is the oldest keyframe that sees it) move their
  // anchor to their next observing keyframe, at the current estimate of the point. Keyframe 0's
  // observation of them is dropped, not linearized into the prior: eliminating the landmarks
  // with keyframe 0 (VINS-Mono) couples every keyframe that sees them in a dense prior fixed at
  // their poses of that moment, and on the synthetic street (tests/unit/
  // fusion_visual_factor_test.cc) that prior's fixed linearization gave the window a yaw it
  // does not observe: 32 mrad of yaw drift and 3.6 m of error in 120 m where the batch of all
  // keyframes stayed at 5 mrad and 0.7 m. Moving the anchor keeps the prior on keyframe 1
  // alone (as without vision) and every later observation as a factor, counted once; the
  // information lost is one observation per landmark and marginalization.
  for (auto it = tracks_.begin(); it != tracks_.end();) {
    Track& t = it->second;
    if (t.landmark && t.obs.front().kf == k0.serial) {
      Eigen::Vector3d p_w;
      const bool have = landmark_position(it->first, &p_w);
      t.obs.erase(t.obs.begin());
      const Keyframe* a = t.obs.size() >= 2 ? keyframe_of(t.obs.front().kf) : nullptr;
      t.landmark = false;
      if (have && a != nullptr) {
        const CameraPose c = camera_pose(a->state, options_.camera);
        const Eigen::Vector3d p_c = c.r_wc.transpose() * (p_w - c.c_w);
        if (p_c.z() > options_.min_depth_m && p_c.z() < options_.max_depth_m) {
          t.lm = {p_c.x() / p_c.z(), p_c.y() / p_c.z(), 1.0 / p_c.z()};
          t.landmark = true;
        }
      }
      ++it;
      continue;
    }
    std::erase_if(t.obs, [&](const TrackObs& o) { return o.kf == k0.serial; });
    if (t.obs.empty()) {
      it = tracks_.erase(it);
      continue;
    }
    ++it;
  }
  keyframes_.pop_front();
}

}  // namespace canyon::fusion
