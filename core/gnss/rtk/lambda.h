// Integer least squares for carrier-phase ambiguities: LAMBDA decorrelation and MLAMBDA search.
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

namespace canyon::rtk {

// Largest ambiguity vector the solver takes (workspace is sized for it once, at construction).
inline constexpr int kMaxAmbiguities = 160;

// Result of one integer least-squares problem min (a - z)^T Q^-1 (a - z) over integer z.
struct LambdaResult {
  bool ok = false;     // false: Q not positive definite, n out of range, or the search ran out
  int n = 0;           // ambiguities
  int m = 0;           // candidates returned (best first)
  double ratio = 0.0;  // squared norm of the 2nd best over the best (ratio test statistic)
  // Bootstrapped success rate of the decorrelated problem, prod(2 Phi(1 / (2 sqrt(d_i))) - 1)
  // (Teunissen 1998): a lower bound of the ILS success rate, so it is a conservative gate.
  double success_rate = 0.0;
  // Ambiguity dilution of precision, det(Q)^(1/(2n)) in cycles (Teunissen & Odijk 1997):
  // invariant under the Z-transform, so it is sqrt of the geometric mean of the conditional
  // variances d_i.
  double adop_cycles = 0.0;
};

// LAMBDA (de Jonge & Tiberius 1996) with the MLAMBDA search of Chang, Yang & Zhou 2005:
//  1. Q = L^T D L (L unit lower triangular), factorised from the last row up;
//  2. reduction: integer Gauss transformations decorrelate L, and adjacent permutations order
//     the conditional variances D (the Z-transform, unimodular so integers map to integers);
//  3. depth-first search of the transformed problem with the search ellipsoid shrunk to the
//     m-th best candidate found so far (no initial chi^2 to guess), zig-zag enumeration around
//     the conditional estimates;
//  4. back-transform of the candidates with Z^-T.
// The workspace is allocated in the constructor; solve() allocates nothing.
class LambdaSolver {
 public:
  LambdaSolver();

  // a: float ambiguities (n), q: their covariance (n x n, only the lower triangle is read),
  // m candidates (1 or 2; 2 gives the ratio). candidates (n x m, column j = j-th best) and
  // residuals_sq (m, squared Q^-1 norms) receive the result when non-null.
  // warm_start: the caller says these are the same ambiguities, in the same order, as in the
  // previous successful call (an RTK filter from one epoch to the next). The previous Z then
  // preconditions Q (Q' = Z^T Q Z is already nearly reduced, so the reduction does a handful of
  // transformations instead of thousands). Any unimodular Z is valid for any Q, so this changes
  // the work, not the integer least-squares solution, ratio or residuals; the bootstrapped
  // success rate and ADOP are of the decorrelated problem reached (ADOP is Z-invariant).
  LambdaResult solve(const Eigen::Ref<const Eigen::VectorXd>& a,
                     const Eigen::Ref<const Eigen::MatrixXd>& q, int m,
                     Eigen::Ref<Eigen::MatrixXd> candidates, std::span<double> residuals_sq,
                     bool warm_start = false);

  // Conditional variances d_i of the last decorrelated problem (ascending index = L^T D L
  // order); for tests and diagnostics.
  std::span<const double> conditional_variances() const {
    return {d_.data(), static_cast<std::size_t>(last_n_)};
  }

 private:
  // L^T D L factorisation of q into l_, d_; false when q is not positive definite.
  bool factorize(const Eigen::Ref<const Eigen::MatrixXd>& q, int n);
  void reduce(int n);
  void gauss(int n, int i, int j);
  void permute(int n, int j, double delta);
  bool search(int n, int m);

  // z_ is the Z of this reduction and w_ = Z^-T, kept by the same column operations (so the
  // candidates come back without a matrix inverse); zp_/wp_ are those of the last successful call
  // (the warm start), tmp_/qw_ the preconditioned problem.
  Eigen::MatrixXd l_, z_, w_, zp_, wp_, tmp_, qw_, s_, cand_, work_;
  Eigen::VectorXd d_, zs_, zb_, zi_, step_, dist_, cand_sq_;
  // Row indices of the non-zeros of each column of zp_ (column j from j * kMaxAmbiguities).
  std::vector<int> nz_row_;
  std::vector<int> nz_count_;
  int last_n_ = 0;
  int prev_n_ = 0;  // dimension of zp_/wp_, 0 = none
  int found_ = 0;
};

}  // namespace canyon::rtk
