// Dense inner loops of the RTK filter and LAMBDA, built per ISA where the platform allows.
#include "core/gnss/rtk/kernels.h"

#include <cmath>

#if defined(__x86_64__) && defined(__linux__) && defined(__GLIBC__) && \
    !defined(__SANITIZE_ADDRESS__)
#define CANYON_VECTOR_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define CANYON_VECTOR_CLONES
#endif

namespace canyon::rtk::kernels {

CANYON_VECTOR_CLONES
void rank_update_lower(double* p, int ldp, const double* w, int ldw, int rows, int n) {
  for (int j = 0; j < n; ++j) {
    double* __restrict pc = p + static_cast<long>(j) * ldp;
    int a = 0;
    // Four rows of W per pass over the column: the column is loaded and stored once per four.
    for (; a + 4 <= rows; a += 4) {
      const double* w0 = w + static_cast<long>(a) * ldw;
      const double* w1 = w0 + ldw;
      const double* w2 = w1 + ldw;
      const double* w3 = w2 + ldw;
      const double c0 = w0[j], c1 = w1[j], c2 = w2[j], c3 = w3[j];
      for (int i = j; i < n; ++i) pc[i] -= w0[i] * c0 + w1[i] * c1 + w2[i] * c2 + w3[i] * c3;
    }
    if (a + 2 <= rows) {
      const double* w0 = w + static_cast<long>(a) * ldw;
      const double* w1 = w0 + ldw;
      const double c0 = w0[j], c1 = w1[j];
      for (int i = j; i < n; ++i) pc[i] -= w0[i] * c0 + w1[i] * c1;
      a += 2;
    }
    if (a < rows) {
      const double* w0 = w + static_cast<long>(a) * ldw;
      const double c0 = w0[j];
      for (int i = j; i < n; ++i) pc[i] -= w0[i] * c0;
    }
  }
}

CANYON_VECTOR_CLONES
void forward_rows(const double* l, int len, double* w, int ldw, int n, double* y) {
  for (int a = 0; a < len; ++a) {
    double* __restrict wa = w + static_cast<long>(a) * ldw;
    const double* la = l + a * len;
    double ya = y[a];
    int b = 0;
    for (; b + 4 <= a; b += 4) {
      const double* w0 = w + static_cast<long>(b) * ldw;
      const double* w1 = w0 + ldw;
      const double* w2 = w1 + ldw;
      const double* w3 = w2 + ldw;
      const double l0 = la[b], l1 = la[b + 1], l2 = la[b + 2], l3 = la[b + 3];
      ya -= l0 * y[b] + l1 * y[b + 1] + l2 * y[b + 2] + l3 * y[b + 3];
      for (int i = 0; i < n; ++i) wa[i] -= l0 * w0[i] + l1 * w1[i] + l2 * w2[i] + l3 * w3[i];
    }
    for (; b < a; ++b) {
      const double* wb = w + static_cast<long>(b) * ldw;
      const double lb = la[b];
      ya -= lb * y[b];
      for (int i = 0; i < n; ++i) wa[i] -= lb * wb[i];
    }
    const double laa = la[a];
    y[a] = ya / laa;
    for (int i = 0; i < n; ++i) wa[i] /= laa;
  }
}

CANYON_VECTOR_CLONES
bool cholesky_lower(double* a, int lda, int m) {
  for (int j = 0; j < m; ++j) {
    double* __restrict cj = a + static_cast<long>(j) * lda;
    if (!(cj[j] > 0.0)) return false;
    const double cjj = std::sqrt(cj[j]);
    cj[j] = cjj;
    for (int i = j + 1; i < m; ++i) cj[i] /= cjj;
    for (int k = j + 1; k < m; ++k) {
      const double ckj = cj[k];
      double* __restrict ck = a + static_cast<long>(k) * lda;
      for (int i = k; i < m; ++i) ck[i] -= cj[i] * ckj;
    }
  }
  return true;
}

CANYON_VECTOR_CLONES
bool ltdl(double* a, int lda, int n, double* l, int ldl, double* d, double* row) {
  for (int i = n - 1; i >= 0; --i) {
    const double di = a[i + static_cast<long>(i) * lda];
    d[i] = di;
    if (!(di > 0.0) || !std::isfinite(di)) return false;
    const double s = std::sqrt(di);
    for (int j = 0; j <= i; ++j) row[j] = a[i + static_cast<long>(j) * lda] / s;
    // Schur complement of the leading i x i block: A(j, k) -= row[j] row[k], k <= j < i.
    for (int k = 0; k < i; ++k) {
      const double rk = row[k];
      double* __restrict ak = a + static_cast<long>(k) * lda;
      for (int j = k; j < i; ++j) ak[j] -= row[j] * rk;
    }
    for (int j = 0; j <= i; ++j) l[i + static_cast<long>(j) * ldl] = row[j] / row[i];
    for (int j = i + 1; j < n; ++j) l[i + static_cast<long>(j) * ldl] = 0.0;
  }
  return true;
}

CANYON_VECTOR_CLONES
void sparse_right_product(const double* q, const double* z, const int* nz, const int* count, int n,
                          int ld, double* t) {
  for (int j = 0; j < n; ++j) {
    double* __restrict tj = t + static_cast<long>(j) * ld;
    for (int i = 0; i < n; ++i) tj[i] = 0.0;
    const double* zj = z + static_cast<long>(j) * ld;
    const int* nzj = nz + static_cast<long>(j) * ld;
    for (int c = 0; c < count[j]; ++c) {
      const int k = nzj[c];
      const double zkj = zj[k];
      const double* qk = q + static_cast<long>(k) * ld;
      for (int i = 0; i < n; ++i) tj[i] += qk[i] * zkj;
    }
  }
}

CANYON_VECTOR_CLONES
void sparse_lower_gram(const double* z, const double* t, const int* nz, const int* count, int n,
                       int ld, double* out) {
  for (int j = 0; j < n; ++j) {
    const double* tj = t + static_cast<long>(j) * ld;
    for (int i = j; i < n; ++i) {
      const double* zi = z + static_cast<long>(i) * ld;
      const int* nzi = nz + static_cast<long>(i) * ld;
      double sum = 0.0;
      for (int c = 0; c < count[i]; ++c) sum += zi[nzi[c]] * tj[nzi[c]];
      out[i + static_cast<long>(j) * ld] = sum;
    }
  }
}

CANYON_VECTOR_CLONES
void axpy(double* y, const double* x, double a, int n) {
  double* __restrict yy = y;
  for (int i = 0; i < n; ++i) yy[i] += a * x[i];
}

}  // namespace canyon::rtk::kernels
