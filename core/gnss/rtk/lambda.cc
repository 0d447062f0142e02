// LAMBDA decorrelation (L^T D L + Z-transform) and MLAMBDA shrinking-ellipsoid search.
#include "core/gnss/rtk/lambda.h"

#include <algorithm>
#include <cmath>

#include "core/gnss/rtk/kernels.h"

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
      cand_sq_(2),
      nz_row_(kMaxAmbiguities * kMaxAmbiguities),
      nz_count_(kMaxAmbiguities) {}

bool LambdaSolver::factorize(const Eigen::Ref<const Eigen::MatrixXd>& q, int n) {
  // Q = L^T D L (L unit lower): row i of L is the regression of ambiguity i on those before it,
  // conditioned on those after it (de Jonge & Tiberius 1996, section 3.3), so the factorisation
  // runs from the last row up. Only the lower triangle of q is read; work_ receives it and is
  // reduced in place, column by column (contiguous in the column-major workspace).
  constexpr int ld = kMaxAmbiguities;
  double* a = work_.data();
  const double* qd = q.data();
  const Eigen::Index qs = q.outerStride();
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) a[i + j * ld] = qd[i + j * qs];
  return kernels::ltdl(a, ld, n, l_.data(), ld, d_.data(), zi_.data());
}

void LambdaSolver::gauss(int n, int i, int j) {
  // Integer Gauss transformation: makes |L(i, j)| <= 1/2 keeping Z unimodular.
  constexpr int ld = kMaxAmbiguities;
  double* l = l_.data();
  const double mu = round_half_away(l[i + j * ld]);
  if (mu == 0.0) return;
  kernels::axpy(l + j * ld + i, l + i * ld + i, -mu, n - i);
  // Z <- Z (I - mu e_i e_j^T) and so Z^-T <- Z^-T (I + mu e_j e_i^T).
  kernels::axpy(z_.data() + j * ld, z_.data() + i * ld, -mu, n);
  kernels::axpy(w_.data() + i * ld, w_.data() + j * ld, mu, n);
}

void LambdaSolver::permute(int n, int j, double delta) {
  // Swap ambiguities j and j+1, updating L and D so that L^T D L is unchanged.
  constexpr int ld = kMaxAmbiguities;
  double* l = l_.data();
  const double eta = d_(j) / delta;
  const double lambda = d_(j + 1) * l[(j + 1) + j * ld] / delta;
  d_(j) = eta * d_(j + 1);
  d_(j + 1) = delta;
  const double l10 = l[(j + 1) + j * ld];
  for (int k = 0; k < j; ++k) {
    const double a0 = l[j + k * ld], a1 = l[(j + 1) + k * ld];
    l[j + k * ld] = -l10 * a0 + a1;
    l[(j + 1) + k * ld] = eta * a0 + lambda * a1;
  }
  l[(j + 1) + j * ld] = lambda;
  double* c0 = l + j * ld;
  double* c1 = c0 + ld;
  for (int k = j + 2; k < n; ++k) std::swap(c0[k], c1[k]);
  double* z0 = z_.data() + j * ld;
  double* w0 = w_.data() + j * ld;
  for (int k = 0; k < n; ++k) {
    std::swap(z0[k], z0[k + ld]);
    std::swap(w0[k], w0[k + ld]);
  }
}

void LambdaSolver::reduce(int n) {
  // Decorrelate and order the conditional variances so that the search tree is narrow at its
  // root (d ascending towards index 0 is what the search from the last index wants).
  constexpr int ld = kMaxAmbiguities;
  const double* l = l_.data();
  int j = n - 2, k = n - 2;
  while (j >= 0) {
    if (j <= k) {
      for (int i = j + 1; i < n; ++i) {
        // round_half_away(L(i, j)) == 0 exactly when L(i, j) + 0.5 is in [0, 1): most entries
        // of a nearly reduced L, skipped without the call.
        const double y = l[i + j * ld] + 0.5;
        if (y >= 0.0 && y < 1.0) continue;
        gauss(n, i, j);
      }
    }
    const double l10 = l[(j + 1) + j * ld];
    const double delta = d_(j) + l10 * l10 * d_(j + 1);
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
  // the worst of the m candidates kept (infinite until m are found). st(i, k) accumulates the
  // conditioning of level k on the levels above it; it and L^T are held so that the inner loop
  // runs down contiguous columns.
  constexpr int ld = kMaxAmbiguities;
  double* lt = tmp_.data();  // lt(i, k) = L(k, i)
  const double* l = l_.data();
  for (int k = 0; k < n; ++k)
    for (int i = 0; i < k; ++i) lt[i + k * ld] = l[k + i * ld];
  double* st = s_.data();
  for (int c = 0; c < n; ++c)
    for (int i = 0; i < n; ++i) st[i + c * ld] = 0.0;
  double chi2 = 1e300;
  int k = n - 1;
  int worst = 0;
  found_ = 0;
  dist_(k) = 0.0;
  zb_(k) = zs_(k);
  zi_(k) = round_half_away(zb_(k));
  double y = zb_(k) - zi_(k);
  step_(k) = sign_of(y);
  for (int c = 0; c < kMaxSearchSteps; ++c) {
    const double newdist = dist_(k) + y * y / d_(k);
    if (newdist < chi2) {
      if (k != 0) {
        --k;
        dist_(k) = newdist;
        const double dz = zi_(k + 1) - zb_(k + 1);
        const double* up = st + (k + 1) * ld;
        const double* lk = lt + (k + 1) * ld;
        double* sk = st + k * ld;
        for (int i = 0; i <= k; ++i) sk[i] = up[i] + dz * lk[i];
        zb_(k) = zs_(k) + sk[k];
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
    // Zp is a product of integer Gauss transformations and permutations: small integers, most
    // of them zero, so both products go over its non-zeros (column by column, contiguous)
    // instead of two dense n^3 products. Only the lower triangle of Q' is formed (factorize
    // reads no more).
    constexpr int ld = kMaxAmbiguities;
    double* qf = qw_.data();  // Q, both triangles, from q's lower one
    const double* qd = q.data();
    const Eigen::Index qs = q.outerStride();
    for (int j = 0; j < n; ++j) {
      for (int i = j; i < n; ++i) {
        qf[i + j * ld] = qd[i + j * qs];
        qf[j + i * ld] = qd[i + j * qs];
      }
    }
    // Non-zeros of Zp, column by column.
    const double* zpd = zp_.data();
    int* nz = nz_row_.data();
    for (int j = 0; j < n; ++j) {
      int c = 0;
      const double* zj = zpd + j * ld;
      for (int k = 0; k < n; ++k)
        if (zj[k] != 0.0) nz[j * ld + c++] = k;
      nz_count_[j] = c;
    }
    double* t = tmp_.data();  // t = Q Zp
    kernels::sparse_right_product(qf, zpd, nz, nz_count_.data(), n, ld, t);
    // Q'(i, j) = Zp(:, i)^T t(:, j) for i >= j (Q' overwrites the copy of Q, no longer read).
    kernels::sparse_lower_gram(zpd, t, nz, nz_count_.data(), n, ld, qw_.data());
    const auto qw_view = qw_.topLeftCorner(n, n);
    if (!factorize(qw_view, n)) return r;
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
