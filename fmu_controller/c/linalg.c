/* Small dense linear algebra for the controller (see linalg.h).
 *
 * All matrices are row-major and owned by the caller.  Nothing here allocates on the heap:
 * the SVD works in two stack buffers of LA_MAXDIM x LA_MAXDIM doubles (2 x 18 KiB).
 * C99, libc and libm only. */
#include "linalg.h"

#include <float.h>
#include <math.h>
#include <string.h>

void la_matmul(int m, int k, int n, const double *A, const double *B, double *C)
{
    int i, j, l;
    for (i = 0; i < m; ++i) {
        double *c = C + (long)i * n;
        const double *a = A + (long)i * k;
        for (j = 0; j < n; ++j) c[j] = 0.0;
        for (l = 0; l < k; ++l) {
            const double ail = a[l];
            const double *b = B + (long)l * n;
            if (ail == 0.0) continue;
            for (j = 0; j < n; ++j) c[j] += ail * b[j];
        }
    }
}

void la_matmul_tn(int m, int k, int n, const double *A, const double *B, double *C)
{
    int i, j, l;
    for (i = 0; i < m * n; ++i) C[i] = 0.0;
    for (l = 0; l < k; ++l) {
        const double *a = A + (long)l * m;
        const double *b = B + (long)l * n;
        for (i = 0; i < m; ++i) {
            const double ali = a[i];
            double *c = C + (long)i * n;
            if (ali == 0.0) continue;
            for (j = 0; j < n; ++j) c[j] += ali * b[j];
        }
    }
}

void la_matmul_nt(int m, int k, int n, const double *A, const double *B, double *C)
{
    int i, j, l;
    for (i = 0; i < m; ++i) {
        const double *a = A + (long)i * k;
        for (j = 0; j < n; ++j) {
            const double *b = B + (long)j * k;
            double s = 0.0;
            for (l = 0; l < k; ++l) s += a[l] * b[l];
            C[(long)i * n + j] = s;
        }
    }
}

void la_matvec(int m, int n, const double *A, const double *x, double *y)
{
    int i, j;
    for (i = 0; i < m; ++i) {
        const double *a = A + (long)i * n;
        double s = 0.0;
        for (j = 0; j < n; ++j) s += a[j] * x[j];
        y[i] = s;
    }
}

void la_matvec_t(int m, int n, const double *A, const double *x, double *y)
{
    int i, j;
    for (j = 0; j < n; ++j) y[j] = 0.0;
    for (i = 0; i < m; ++i) {
        const double *a = A + (long)i * n;
        const double xi = x[i];
        if (xi == 0.0) continue;
        for (j = 0; j < n; ++j) y[j] += a[j] * xi;
    }
}

/* Cholesky-Banachiewicz on the lower triangle; the strict upper triangle is not touched.
 * A pivot that is not finite or not above 1e-14 * (largest initial diagonal entry) makes the
 * matrix count as not positive definite. */
int la_cholesky(int n, double *A)
{
    int i, j, k;
    double dmax = 0.0, tol;
    if (n < 0) return -1;
    for (i = 0; i < n; ++i) {
        const double d = A[(long)i * n + i];
        if (!(d > 0.0) || !isfinite(d)) return -1;
        if (d > dmax) dmax = d;
    }
    tol = 1e-14 * dmax;
    for (j = 0; j < n; ++j) {
        double *rj = A + (long)j * n;
        double d = rj[j];
        for (k = 0; k < j; ++k) d -= rj[k] * rj[k];
        if (!(d > tol) || !isfinite(d)) return -1;
        d = sqrt(d);
        rj[j] = d;
        for (i = j + 1; i < n; ++i) {
            double *ri = A + (long)i * n;
            double s = ri[j];
            for (k = 0; k < j; ++k) s -= ri[k] * rj[k];
            ri[j] = s / d;
        }
    }
    return 0;
}

void la_cholesky_solve(int n, const double *L, double *b)
{
    int i, k;
    /* L y = b */
    for (i = 0; i < n; ++i) {
        const double *ri = L + (long)i * n;
        double s = b[i];
        for (k = 0; k < i; ++k) s -= ri[k] * b[k];
        b[i] = s / ri[i];
    }
    /* L^T x = y */
    for (i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (k = i + 1; k < n; ++k) s -= L[(long)k * n + i] * b[k];
        b[i] = s / L[(long)i * n + i];
    }
}

/* ---- SVD -------------------------------------------------------------------------------
 * One-sided (Hestenes) Jacobi on the rows of W (r x L, r = min(m, n), L = max(m, n)):
 *   m >= n: W = A^T, rows are the columns of A;  m < n: W = A.
 * Plane rotations Q^T applied to W's rows (and accumulated in Q^T, r x r, starting from I)
 * make the rows mutually orthogonal: Q^T W = S X^T with X (L x r) orthonormal columns.
 *   m >= n: Q^T A^T = S U^T  ->  A = U S Q^T,  V = Q.
 *   m <  n: Q^T A   = S V^T  ->  A = Q S V^T,  U = Q.
 * Rows whose norm is negligible (rank deficiency) get orthonormal completions, so U and V
 * always have orthonormal columns. */

#define LA_SVD_MAX_SWEEPS 80

static double la_dot(int n, const double *restrict a, const double *restrict b)
{
    /* four partial sums: shorter dependency chains (the SVD is latency bound) */
    int i;
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    for (i = 0; i + 3 < n; i += 4) {
        s0 += a[i] * b[i];
        s1 += a[i + 1] * b[i + 1];
        s2 += a[i + 2] * b[i + 2];
        s3 += a[i + 3] * b[i + 3];
    }
    for (; i < n; ++i) s0 += a[i] * b[i];
    return (s0 + s1) + (s2 + s3);
}

static void la_rotate(int n, double *restrict a, double *restrict b, double c, double s)
{
    int i;
    for (i = 0; i < n; ++i) {
        const double x = a[i], y = b[i];
        a[i] = c * x - s * y;
        b[i] = s * x + c * y;
    }
}

/* Make column k of X (L x r, row-major) a unit vector orthogonal to its columns 0..k-1
 * (already orthonormal), starting from the standard basis vector that lies farthest
 * outside their span.  Used for the singular vectors of zero singular values. */
static void la_complete_col(int k, int L, int r, double *X)
{
    int e, t, i, j;
    double best = -1.0, nrm = 0.0;
    int best_e = 0;
    for (e = 0; e < L; ++e) {
        double res = 1.0;
        for (j = 0; j < k; ++j) {
            const double c = X[(long)e * r + j];
            res -= c * c;
        }
        if (res > best) {
            best = res;
            best_e = e;
        }
    }
    for (i = 0; i < L; ++i) X[(long)i * r + k] = (i == best_e) ? 1.0 : 0.0;
    for (t = 0; t < 2; ++t) { /* Gram-Schmidt twice for orthogonality to working precision */
        for (j = 0; j < k; ++j) {
            double c = 0.0;
            for (i = 0; i < L; ++i) c += X[(long)i * r + j] * X[(long)i * r + k];
            for (i = 0; i < L; ++i) X[(long)i * r + k] -= c * X[(long)i * r + j];
        }
    }
    for (i = 0; i < L; ++i) nrm += X[(long)i * r + k] * X[(long)i * r + k];
    nrm = sqrt(nrm);
    for (i = 0; i < L; ++i) X[(long)i * r + k] /= nrm;
}

int la_svd(int m, int n, const double *A, double *U, double *s, double *V)
{
    double W[LA_MAXDIM * LA_MAXDIM];  /* r x L working rows                        */
    double Qt[LA_MAXDIM * LA_MAXDIM]; /* r x r accumulated rotations               */
    double sv[LA_MAXDIM];
    int order[LA_MAXDIM];
    const int tall = (m >= n);
    const int r = tall ? n : m, L = tall ? m : n;
    int i, j, k, sweep, converged = 0;
    const double tol = 4.0 * DBL_EPSILON, tol2 = tol * tol;
    double negligible;

    if (m <= 0 || n <= 0 || m > LA_MAXDIM || n > LA_MAXDIM) return -1;

    /* W and Qt */
    if (tall) {
        for (i = 0; i < m; ++i)
            for (j = 0; j < n; ++j) W[(long)j * L + i] = A[(long)i * n + j];
    } else {
        memcpy(W, A, sizeof(double) * (size_t)m * (size_t)n);
    }
    {
        double fro2 = 0.0;
        for (i = 0; i < r * L; ++i) fro2 += W[i] * W[i];
        negligible = DBL_EPSILON * DBL_EPSILON * fro2; /* squared row norm below eps ||A||_F */
    }
    for (i = 0; i < r * r; ++i) Qt[i] = 0.0;
    for (i = 0; i < r; ++i) Qt[(long)i * r + i] = 1.0;

    for (sweep = 0; sweep < LA_SVD_MAX_SWEEPS && !converged; ++sweep) {
        double nrm2[LA_MAXDIM]; /* squared row norms, refreshed every sweep, updated per rotation */
        converged = 1;
        for (i = 0; i < r; ++i) nrm2[i] = la_dot(L, W + (long)i * L, W + (long)i * L);
        for (i = 0; i < r - 1; ++i) {
            double *wi = W + (long)i * L;
            for (j = i + 1; j < r; ++j) {
                double *wj = W + (long)j * L;
                const double alpha = nrm2[i], beta = nrm2[j];
                const double gamma = la_dot(L, wi, wj);
                double zeta, t, c, sn;
                /* skip converged pairs, and rows at rounding-noise level (a zero singular value:
                 * relative to its own norm such a row never becomes orthogonal) */
                if (alpha <= negligible || beta <= negligible) continue;
                if (gamma == 0.0 || !(gamma * gamma > tol2 * (alpha * beta))) continue;
                converged = 0;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                sn = c * t;
                /* rotation that zeroes the (i, j) inner product; t solves t^2 + 2 zeta t - 1 = 0,
                 * so the new squared norms are alpha - t gamma and beta + t gamma */
                la_rotate(L, wi, wj, c, sn);
                la_rotate(r, Qt + (long)i * r, Qt + (long)j * r, c, sn);
                nrm2[i] = alpha - t * gamma;
                nrm2[j] = beta + t * gamma;
            }
        }
    }

    /* singular values = row norms; sort descending (insertion sort, r <= 48) */
    for (i = 0; i < r; ++i) {
        sv[i] = sqrt(la_dot(L, W + (long)i * L, W + (long)i * L));
        order[i] = i;
    }
    for (i = 1; i < r; ++i) {
        const int oi = order[i];
        j = i - 1;
        while (j >= 0 && sv[order[j]] < sv[oi]) {
            order[j + 1] = order[j];
            --j;
        }
        order[j + 1] = oi;
    }

    /* Write outputs in descending order: the long-side factor X (L x r) from the unit rows
     * of W, the short-side factor Q (r x r) from the rows of Qt. */
    {
        double *X = tall ? U : V;  /* L x r */
        double *Qo = tall ? V : U; /* r x r */
        const double small = sv[order[0]] * (double)L * DBL_EPSILON;
        for (k = 0; k < r; ++k) {
            const int o = order[k];
            const double sk = sv[o];
            s[k] = sk;
            if (sk > small && sk > 0.0) {
                const double *wo = W + (long)o * L;
                for (i = 0; i < L; ++i) X[(long)i * r + k] = wo[i] / sk;
            } else {
                la_complete_col(k, L, r, X); /* descending: columns 0..k-1 are already set */
            }
            for (i = 0; i < r; ++i) Qo[(long)i * r + k] = Qt[(long)o * r + i];
        }
    }
    return converged ? 0 : -1;
}
