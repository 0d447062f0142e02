// libFuzzer target: random integer least-squares problems through LAMBDA, cold and warm-started.
//
// The bytes give n <= 12 float ambiguities and a factor G of Q = G G^T + 0.05 I (positive
// definite, condition number bounded so that double rounding cannot flip a comparison). Checked:
// the candidates are integers, best first, and their squared distances match
// (a - z)^T Q^-1 (a - z) computed here; a warm start from the previous problem of the same size
// (any unimodular Z is a valid preconditioner) finds the same two distances as a cold solve.
#include <Eigen/Cholesky>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "core/gnss/rtk/lambda.h"

namespace {

struct Bytes {
  const std::uint8_t* p;
  std::size_t n;
  std::size_t i = 0;
  double next(double scale) {  // [-scale, scale)
    const std::uint8_t b = i < n ? p[i] : static_cast<std::uint8_t>(i * 37u);
    ++i;
    return scale * (static_cast<double>(b) - 128.0) / 128.0;
  }
};

bool close(double x, double y) { return std::fabs(x - y) <= 1e-6 * (1.0 + std::fabs(x)); }

void check(const canyon::rtk::LambdaResult& r, const Eigen::VectorXd& a, const Eigen::MatrixXd& q,
           const Eigen::MatrixXd& cand, const std::array<double, 2>& s) {
  if (!r.ok) return;
  if (!(s[0] <= s[1] * (1.0 + 1e-9) + 1e-12)) __builtin_trap();
  if (!(r.success_rate >= 0.0 && r.success_rate <= 1.0)) __builtin_trap();
  const Eigen::LLT<Eigen::MatrixXd> llt(q);
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < a.size(); ++i)
      if (cand(i, j) != std::round(cand(i, j))) __builtin_trap();
    const Eigen::VectorXd d = a - cand.col(j);
    if (!close(d.dot(llt.solve(d)), s[j])) __builtin_trap();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  Bytes b{data, size};
  const int n = 1 + data[0] % 12;
  b.i = 1;
  const double spread = 1.0 + 999.0 * (data[1] / 255.0);  // float ambiguities up to +-1000
  b.i = 2;
  // Constructed once (each holds 2 MB of workspace): `warm` keeps the previous problem's Z
  // across inputs, `cold` is always called without the warm start.
  static canyon::rtk::LambdaSolver warm;
  static canyon::rtk::LambdaSolver cold;
  for (int round = 0; round < 2; ++round) {
    Eigen::VectorXd a(n);
    Eigen::MatrixXd g(n, n);
    for (int i = 0; i < n; ++i) a(i) = b.next(spread);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) g(i, j) = b.next(1.0);
    const Eigen::MatrixXd q = g * g.transpose() + 0.05 * Eigen::MatrixXd::Identity(n, n);
    Eigen::MatrixXd c_cold(n, 2), c_warm(n, 2);
    std::array<double, 2> s_cold{}, s_warm{};
    const auto r_cold = cold.solve(a, q, 2, c_cold, s_cold);
    const auto r_warm = warm.solve(a, q, 2, c_warm, s_warm, /*warm_start=*/true);
    check(r_cold, a, q, c_cold, s_cold);
    check(r_warm, a, q, c_warm, s_warm);
    if (r_cold.ok && r_warm.ok && (!close(s_cold[0], s_warm[0]) || !close(s_cold[1], s_warm[1])))
      __builtin_trap();
  }
  return 0;
}
