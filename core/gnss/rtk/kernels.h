// Dense inner loops of the RTK filter and LAMBDA (raw column/row pointers, no allocation).
//
// On x86-64 Linux/glibc each is built twice, for AVX2 and for the baseline ISA, and the loader
// picks one for the CPU (ifunc). AVX2 without FMA: the same IEEE operations in the same order,
// element by element (no reassociation), so both give bit-identical results.
#pragma once

namespace canyon::rtk::kernels {

// P(j..n-1, j) -= sum_a W(a, j..n-1) W(a, j) for every column j: the lower triangle of
// P - W^T W. P column-major (leading dimension ldp), W row-major (rows x n, row stride ldw).
void rank_update_lower(double* p, int ldp, const double* w, int ldw, int rows, int n);

// Forward substitution with the lower-triangular L (len x len, row-major packed, stride len):
// rows of W (row-major, stride ldw, n columns) and y become L^-1 W and L^-1 y.
void forward_rows(const double* l, int len, double* w, int ldw, int n, double* y);

// In-place Cholesky factor of the lower triangle of A (m x m, column-major, leading dimension
// lda), right-looking so that every loop runs down a contiguous column. False when A is not
// positive definite (or holds NaN).
bool cholesky_lower(double* a, int lda, int m);

// Q = L^T D L with L unit lower triangular, factorised from the last row up (the LAMBDA
// order). a: the lower triangle of Q (column-major, lda), overwritten; l (column-major, ldl)
// and d receive the factors; row: scratch of n. False when Q is not positive definite.
bool ltdl(double* a, int lda, int n, double* l, int ldl, double* d, double* row);

// t(:, j) = sum_k q(:, k) z(k, j) over the non-zeros of z's column j (row indices
// nz[j * ld .. + count[j]]); q, z, t column-major n x n with leading dimension ld.
void sparse_right_product(const double* q, const double* z, const int* nz, const int* count, int n,
                          int ld, double* t);

// out(i, j) = z(:, i)^T t(:, j) for i >= j, over the non-zeros of z's column i.
void sparse_lower_gram(const double* z, const double* t, const int* nz, const int* count, int n,
                       int ld, double* out);

// y[0, n) += a x[0, n).
void axpy(double* y, const double* x, double a, int n);

}  // namespace canyon::rtk::kernels
