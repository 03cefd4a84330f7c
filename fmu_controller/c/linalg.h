/* Small dense linear algebra for the controller (row-major, caller-owned memory).
 * No heap allocation: routines that need scratch space use stack buffers bounded by
 * LA_MAXDIM, or take a caller-supplied work array. */
#ifndef LINALG_H
#define LINALG_H

#define LA_MAXDIM 48 /* largest matrix dimension any routine accepts */

/* a . b, length n, summed in index order (one chain: bitwise reproducible; linalg.c has
 * its own four-chain dot for the SVD) */
static inline double la_dotn(int n, const double *a, const double *b) {
    double s = 0.0;
    for (int i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

/* C (m x n) = A (m x k) * B (k x n) */
void la_matmul(int m, int k, int n, const double *A, const double *B, double *C);
/* C (m x n) = A^T * B, A is k x m, B is k x n */
void la_matmul_tn(int m, int k, int n, const double *A, const double *B, double *C);
/* C (m x n) = A * B^T, A is m x k, B is n x k */
void la_matmul_nt(int m, int k, int n, const double *A, const double *B, double *C);
/* y (m) = A (m x n) x */
void la_matvec(int m, int n, const double *A, const double *x, double *y);
/* y (n) = A^T x, A is m x n */
void la_matvec_t(int m, int n, const double *A, const double *x, double *y);

/* In-place Cholesky A = L L^T of an n x n SPD matrix (lower triangle holds L).
 * Returns 0 on success, -1 if A is not (numerically) positive definite. */
int la_cholesky(int n, double *A);
/* Solve L L^T x = b in place (b becomes x), L from la_cholesky. */
void la_cholesky_solve(int n, const double *L, double *b);

/* Thin SVD A (m x n) = U diag(s) V^T by one-sided Jacobi, singular values descending.
 * r = min(m, n); U is m x r, s has r entries, V is n x r.  Returns 0, or -1 if it did
 * not converge (results still usable) or dims exceed LA_MAXDIM. */
int la_svd(int m, int n, const double *A, double *U, double *s, double *V);

#endif
