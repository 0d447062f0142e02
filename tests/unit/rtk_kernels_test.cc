// The RTK filter's and LAMBDA's dense kernels against Eigen's own products and factorisations.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <random>
#include <vector>

#include "core/gnss/rtk/kernels.h"

namespace canyon::rtk {
namespace {

constexpr int kLd = 40;  // leading dimension larger than the sizes used, as in the stage

Eigen::MatrixXd random_spd(int n, std::mt19937* rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd a(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) a(i, j) = g(*rng);
  return a * a.transpose() + n * Eigen::MatrixXd::Identity(n, n);
}

TEST(RtkKernels, RankUpdateLowerIsPMinusWtW) {
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int rows : {1, 2, 3, 4, 5, 7, 8, 11}) {
    const int n = 23;
    const Eigen::MatrixXd p0 = random_spd(n, &rng);
    Eigen::MatrixXd w(rows, n);
    for (int a = 0; a < rows; ++a)
      for (int i = 0; i < n; ++i) w(a, i) = g(rng);
    std::vector<double> p(kLd * kLd, 0.0), wr(rows * kLd, 0.0);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) p[i + j * kLd] = p0(i, j);
    for (int a = 0; a < rows; ++a)
      for (int i = 0; i < n; ++i) wr[a * kLd + i] = w(a, i);
    kernels::rank_update_lower(p.data(), kLd, wr.data(), kLd, rows, n);
    const Eigen::MatrixXd expect = p0 - w.transpose() * w;
    for (int j = 0; j < n; ++j) {
      for (int i = j; i < n; ++i) EXPECT_NEAR(p[i + j * kLd], expect(i, j), 1e-12) << rows;
      // The strict upper triangle is not touched.
      for (int i = 0; i < j; ++i) EXPECT_EQ(p[i + j * kLd], p0(i, j));
    }
  }
}

TEST(RtkKernels, ForwardRowsSolvesLowerTriangle) {
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int len : {1, 3, 4, 5, 9}) {
    const int n = 17;
    const Eigen::MatrixXd s = random_spd(len, &rng);
    const Eigen::MatrixXd l = Eigen::LLT<Eigen::MatrixXd>(s).matrixL();
    Eigen::MatrixXd w(len, n);
    Eigen::VectorXd y(len);
    for (int a = 0; a < len; ++a) {
      y(a) = g(rng);
      for (int i = 0; i < n; ++i) w(a, i) = g(rng);
    }
    std::vector<double> lp(len * len), wr(len * kLd), yv(y.data(), y.data() + len);
    for (int a = 0; a < len; ++a)
      for (int b = 0; b < len; ++b) lp[a * len + b] = l(a, b);
    for (int a = 0; a < len; ++a)
      for (int i = 0; i < n; ++i) wr[a * kLd + i] = w(a, i);
    kernels::forward_rows(lp.data(), len, wr.data(), kLd, n, yv.data());
    const Eigen::MatrixXd w_expect = l.triangularView<Eigen::Lower>().solve(w);
    const Eigen::VectorXd y_expect = l.triangularView<Eigen::Lower>().solve(y);
    for (int a = 0; a < len; ++a) {
      EXPECT_NEAR(yv[a], y_expect(a), 1e-12);
      for (int i = 0; i < n; ++i) EXPECT_NEAR(wr[a * kLd + i], w_expect(a, i), 1e-12);
    }
  }
}

TEST(RtkKernels, CholeskyLowerMatchesEigenAndRejectsIndefinite) {
  std::mt19937 rng(3);
  const int m = 19;
  const Eigen::MatrixXd q = random_spd(m, &rng);
  std::vector<double> a(kLd * kLd, 0.0);
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < m; ++i) a[i + j * kLd] = q(i, j);
  ASSERT_TRUE(kernels::cholesky_lower(a.data(), kLd, m));
  const Eigen::MatrixXd l = Eigen::LLT<Eigen::MatrixXd>(q).matrixL();
  for (int j = 0; j < m; ++j)
    for (int i = j; i < m; ++i) EXPECT_NEAR(a[i + j * kLd], l(i, j), 1e-12);
  // diag(1, -1): not positive definite.
  std::vector<double> b = {1.0, 0.0, 0.0, -1.0};
  EXPECT_FALSE(kernels::cholesky_lower(b.data(), 2, 2));
}

TEST(RtkKernels, LtdlReconstructsQ) {
  std::mt19937 rng(5);
  const int n = 14;
  const Eigen::MatrixXd q = random_spd(n, &rng);
  std::vector<double> a(kLd * kLd, 0.0), l(kLd * kLd, -9.0), d(n), row(n);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) a[i + j * kLd] = q(i, j);
  ASSERT_TRUE(kernels::ltdl(a.data(), kLd, n, l.data(), kLd, d.data(), row.data()));
  Eigen::MatrixXd lm(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) lm(i, j) = l[i + j * kLd];
  for (int i = 0; i < n; ++i) {
    EXPECT_EQ(lm(i, i), 1.0);
    for (int j = i + 1; j < n; ++j) EXPECT_EQ(lm(i, j), 0.0);  // unit lower triangular
    EXPECT_GT(d[i], 0.0);
  }
  const Eigen::MatrixXd back = lm.transpose() * Eigen::VectorXd::Map(d.data(), n).asDiagonal() * lm;
  EXPECT_LT((back - q).cwiseAbs().maxCoeff(), 1e-11);
  // The last conditional variance is Q's last diagonal element (nothing after it).
  EXPECT_NEAR(d[n - 1], q(n - 1, n - 1), 1e-12);
}

TEST(RtkKernels, SparseProductsMatchDense) {
  std::mt19937 rng(9);
  std::uniform_int_distribution<int> coin(0, 3), val(-3, 3);
  const int n = 12;
  const Eigen::MatrixXd q = random_spd(n, &rng);
  Eigen::MatrixXd z = Eigen::MatrixXd::Zero(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      if (coin(rng) == 0) z(i, j) = val(rng);
  std::vector<double> qf(kLd * kLd, 0.0), zf(kLd * kLd, 0.0), t(kLd * kLd, 0.0),
      out(kLd * kLd, 0.0);
  std::vector<int> nz(kLd * kLd), count(n);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      qf[i + j * kLd] = q(i, j);
      zf[i + j * kLd] = z(i, j);
      if (z(i, j) != 0.0) nz[j * kLd + count[j]++] = i;
    }
  }
  kernels::sparse_right_product(qf.data(), zf.data(), nz.data(), count.data(), n, kLd, t.data());
  kernels::sparse_lower_gram(zf.data(), t.data(), nz.data(), count.data(), n, kLd, out.data());
  const Eigen::MatrixXd t_expect = q * z;
  const Eigen::MatrixXd g_expect = z.transpose() * q * z;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) EXPECT_NEAR(t[i + j * kLd], t_expect(i, j), 1e-11);
    for (int i = j; i < n; ++i) EXPECT_NEAR(out[i + j * kLd], g_expect(i, j), 1e-10);
  }
}

TEST(RtkKernels, Axpy) {
  std::vector<double> y = {1.0, 2.0, 3.0, 4.0, 5.0}, x = {1.0, -1.0, 0.5, 0.0, 2.0};
  kernels::axpy(y.data(), x.data(), -2.0, 5);
  EXPECT_EQ(y, (std::vector<double>{-1.0, 4.0, 2.0, 4.0, 1.0}));
}

}  // namespace
}  // namespace canyon::rtk
