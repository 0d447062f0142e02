// LAMBDA decorrelation (L^T D L + Z-transform) and MLAMBDA shrinking-ellipsoid search.
#include "core/gnss/rtk/lambda.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

namespace canyon::rtk {
namespace {

// The search visits at most this many nodes: a well-posed problem of 100 ambiguities needs a
// few thousand; beyond this the float solution is too poor for the fix to be trusted anyway.
constexpr int kMaxSearchSteps = 100000;

double sign_of(double x) { return x <= 0.0 ? -1.0 : 1.0; }
double round_half_away(double x) { return std::floor(x + 0.5); }

}  // namespace

LambdaSolver::LambdaSolver()
    : l_(kMaxAmbiguities, kMaxAmbiguities),
      z_(kMaxAmbiguities, kMaxAmbiguities),
      w_(kMaxAmbiguities, kMaxAmbiguities),
      zp_(kMaxAmbiguities, kMaxAmbiguities),
      wp_(kMaxAmbiguities, kMaxAmbiguities),
      tmp_(kMaxAmbiguities, kMaxAmbiguities),
      qw_(kMaxAmbiguities, kMaxAmbiguities),
      s_(kMaxAmbiguities, kMaxAmbiguities),
      cand_(kMaxAmbiguities, 2),
      work_(kMaxAmbiguities, kMaxAmbiguities),
      d_(kMaxAmbiguities),
      zs_(kMaxAmbiguities),
      zb_(kMaxAmbiguities),
      zi_(kMaxAmbiguities),
      step_(kMaxAmbiguities),
      dist_(kMaxAmbiguities),
      cand_sq_(2) {}

bool LambdaSolver::factorize(const Eigen::Ref<const Eigen::MatrixXd>& q, int n) {
  // Q = L^T D L (L unit lower): row i of L is the regression of ambiguity i on those before it,
  // conditioned on those after it (de Jonge & Tiberius 1996, section 3.3). With J the index
  // reversal, J Q J = C C^T (an ordinary Cholesky factor, which Eigen computes blocked and
  // vectorised), so Q = U U^T with U = J C J upper triangular, U = L^T D^1/2:
  // d_i = U(i, i)^2 and L(i, j) = U(j, i) / U(i, i), U(j, i) = C(n-1-j, n-1-i).
  auto a = work_.topLeftCorner(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) a(n - 1 - j, n - 1 - i) = q(i, j);  // lower of J Q J
  Eigen::Ref<Eigen::MatrixXd> a_ref(a);
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(a_ref);
  if (llt.info() != Eigen::Success) return false;
  auto l = l_.topLeftCorner(n, n);
  for (int i = 0; i < n; ++i) {
    const double uii = a(n - 1 - i, n - 1 - i);
    d_(i) = uii * uii;
    if (!(d_(i) > 0.0) || !std::isfinite(d_(i))) return false;
    l(i, i) = 1.0;
    for (int j = 0; j < i; ++j) l(i, j) = a(n - 1 - j, n - 1 - i) / uii;
    for (int j = i + 1; j < n; ++j) l(i, j) = 0.0;
  }
  return true;
}

void LambdaSolver::gauss(int n, int i, int j) {
  // Integer Gauss transformation: makes |L(i, j)| <= 1/2 keeping Z unimodular.
  const double mu = round_half_away(l_(i, j));
  if (mu == 0.0) return;
  for (int k = i; k < n; ++k) l_(k, j) -= mu * l_(k, i);
  // Z <- Z (I - mu e_i e_j^T) and so Z^-T <- Z^-T (I + mu e_j e_i^T).
  z_.col(j).head(n) -= mu * z_.col(i).head(n);
  w_.col(i).head(n) += mu * w_.col(j).head(n);
}

void LambdaSolver::permute(int n, int j, double delta) {
  // Swap ambiguities j and j+1, updating L and D so that L^T D L is unchanged.
  const double eta = d_(j) / delta;
  const double lambda = d_(j + 1) * l_(j + 1, j) / delta;
  d_(j) = eta * d_(j + 1);
  d_(j + 1) = delta;
  for (int k = 0; k < j; ++k) {
    const double a0 = l_(j, k), a1 = l_(j + 1, k);
    l_(j, k) = -l_(j + 1, j) * a0 + a1;
    l_(j + 1, k) = eta * a0 + lambda * a1;
  }
  l_(j + 1, j) = lambda;
  for (int k = j + 2; k < n; ++k) std::swap(l_(k, j), l_(k, j + 1));
  z_.col(j).head(n).swap(z_.col(j + 1).head(n));
  w_.col(j).head(n).swap(w_.col(j + 1).head(n));
}

void LambdaSolver::reduce(int n) {
  // Decorrelate and order the conditional variances so that the search tree is narrow at its
  // root (d ascending towards index 0 is what the search from the last index wants).
  int j = n - 2, k = n - 2;
  while (j >= 0) {
    if (j <= k)
      for (int i = j + 1; i < n; ++i) gauss(n, i, j);
    const double delta = d_(j) + l_(j + 1, j) * l_(j + 1, j) * d_(j + 1);
    // The 1e-6 margin stops ping-pong swaps of equal variances.
    if (delta + 1e-6 < d_(j + 1)) {
      permute(n, j, delta);
      k = j;
      j = n - 2;
    } else {
      --j;
    }
  }
}

bool LambdaSolver::search(int n, int m) {
  // Depth-first tree search from index n-1 to 0 on the conditional estimates zb; the radius is
  // the worst of the m candidates kept (infinite until m are found).
  double chi2 = 1e300;
  int k = n - 1;
  int worst = 0;
  found_ = 0;
  dist_(k) = 0.0;
  zb_(k) = zs_(k);
  zi_(k) = round_half_away(zb_(k));
  double y = zb_(k) - zi_(k);
  step_(k) = sign_of(y);
  auto s = s_.topLeftCorner(n, n);
  s.setZero();
  for (int c = 0; c < kMaxSearchSteps; ++c) {
    const double newdist = dist_(k) + y * y / d_(k);
    if (newdist < chi2) {
      if (k != 0) {
        --k;
        dist_(k) = newdist;
        for (int i = 0; i <= k; ++i)
          s(k, i) = s(k + 1, i) + (zi_(k + 1) - zb_(k + 1)) * l_(k + 1, i);
        zb_(k) = zs_(k) + s(k, k);
        zi_(k) = round_half_away(zb_(k));
        y = zb_(k) - zi_(k);
        step_(k) = sign_of(y);
      } else {
        if (found_ < m) {
          if (found_ == 0 || newdist > cand_sq_(worst)) worst = found_;
          cand_.col(found_).head(n) = zi_.head(n);
          cand_sq_(found_++) = newdist;
        } else {
          if (newdist < cand_sq_(worst)) {
            cand_.col(worst).head(n) = zi_.head(n);
            cand_sq_(worst) = newdist;
            for (int i = 0; i < m; ++i)
              if (cand_sq_(i) > cand_sq_(worst)) worst = i;
          }
          chi2 = cand_sq_(worst);
        }
        zi_(0) += step_(0);
        y = zb_(0) - zi_(0);
        step_(0) = -step_(0) - sign_of(step_(0));
      }
    } else {
      if (k == n - 1) {
        // Tree exhausted: order the candidates best first.
        if (found_ == 2 && cand_sq_(1) < cand_sq_(0)) {
          std::swap(cand_sq_(0), cand_sq_(1));
          cand_.col(0).head(n).swap(cand_.col(1).head(n));
        }
        return found_ == m;
      }
      ++k;
      zi_(k) += step_(k);
      y = zb_(k) - zi_(k);
      step_(k) = -step_(k) - sign_of(step_(k));
    }
  }
  return false;
}

LambdaResult LambdaSolver::solve(const Eigen::Ref<const Eigen::VectorXd>& a,
                                 const Eigen::Ref<const Eigen::MatrixXd>& q, int m,
                                 Eigen::Ref<Eigen::MatrixXd> candidates,
                                 std::span<double> residuals_sq, bool warm_start) {
  LambdaResult r;
  const int n = static_cast<int>(a.size());
  r.n = n;
  last_n_ = 0;
  if (n < 1 || n > kMaxAmbiguities || m < 1 || m > 2 || q.rows() < n || q.cols() < n) return r;
  const bool warm = warm_start && prev_n_ == n;
  auto zp = zp_.topLeftCorner(n, n);
  auto wp = wp_.topLeftCorner(n, n);
  if (warm) {
    // Q' = Zp^T Q Zp and a' = Zp^T a: integers map to integers, and Q' is close to reduced.
    // Only the lower triangle of Q' is formed (factorize reads no more).
    auto t = tmp_.topLeftCorner(n, n);
    t.noalias() = q.topLeftCorner(n, n).selfadjointView<Eigen::Lower>() * zp;
    auto qw = qw_.topLeftCorner(n, n);
    qw.triangularView<Eigen::Lower>() = zp.transpose() * t;
    if (!factorize(qw, n)) return r;
    // The reduction's column operations continue on Zp and Wp: Z = Zp Z_new, Z^-T = Wp W_new.
    z_.topLeftCorner(n, n) = zp;
    w_.topLeftCorner(n, n) = wp;
  } else {
    if (!factorize(q, n)) return r;
    z_.topLeftCorner(n, n).setIdentity();
    w_.topLeftCorner(n, n).setIdentity();
  }
  reduce(n);
  last_n_ = n;
  // z = Z^T a, searched around; the candidates come back as Z^-T z.
  zs_.head(n).noalias() = z_.topLeftCorner(n, n).transpose() * a;
  if (!search(n, m)) {
    prev_n_ = 0;
    return r;
  }
  double log_det = 0.0, success = 1.0;
  for (int i = 0; i < n; ++i) {
    log_det += std::log(d_(i));
    // 2 Phi(x) - 1 = erf(x / sqrt 2) with x = 1 / (2 sigma_i).
    success *= std::erf(1.0 / (2.0 * std::sqrt(d_(i)) * std::sqrt(2.0)));
  }
  r.success_rate = success;
  r.adop_cycles = std::exp(log_det / (2.0 * n));
  r.m = m;
  r.ratio = m == 2 ? (cand_sq_(0) > 0.0 ? cand_sq_(1) / cand_sq_(0) : 1e9) : 0.0;
  // The total transform, for the next call.
  zp = z_.topLeftCorner(n, n);
  wp = w_.topLeftCorner(n, n);
  prev_n_ = n;
  if (candidates.rows() >= n && candidates.cols() >= m) {
    // F = Z^-T z: integer matrices of small entries, exact in double; the round only removes
    // the sign of a zero.
    for (int j = 0; j < m; ++j) {
      candidates.col(j).head(n).noalias() = wp * cand_.col(j).head(n);
      for (int i = 0; i < n; ++i) candidates(i, j) = std::round(candidates(i, j));
    }
  }
  for (int j = 0; j < m && j < static_cast<int>(residuals_sq.size()); ++j)
    residuals_sq[j] = cand_sq_(j);
  r.ok = true;
  return r;
}

}  // namespace canyon::rtk
