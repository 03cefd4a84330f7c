/* J_hat's thin SVD and the regularised pseudoinverse of eq. (21) (law.h header comment). */
#include <math.h>
#include <string.h>

#include "law.h"
#include "linalg.h"

#define NX LAW_NX

int law_svd_rows(int m, int n, const double *A, double *Ut, double *s, double *V, int warm) {
    /* Rows of B = V^T A (m x n, row j = column j of A^T V) are orthogonalised by plane
     * rotations; V accumulates them.  Rows are contiguous, so the inner loops vectorise. */
    double *B = Ut;
    if (warm > 1) { /* re-orthonormalise the columns of V (rounding drift over many steps) */
        for (int j = 0; j < m && warm; j++) {
            for (int pass = 0; pass < 2; pass++)
                for (int k = 0; k < j; k++) {
                    double d = 0.0;
                    for (int i = 0; i < m; i++) d += V[i * m + k] * V[i * m + j];
                    for (int i = 0; i < m; i++) V[i * m + j] -= d * V[i * m + k];
                }
            double nn = 0.0;
            for (int i = 0; i < m; i++) nn += V[i * m + j] * V[i * m + j];
            if (!(nn > 0.25) || !isfinite(nn)) { warm = 0; break; }
            nn = 1.0 / sqrt(nn);
            for (int i = 0; i < m; i++) V[i * m + j] *= nn;
        }
    }
    if (!warm) {
        for (int i = 0; i < m * m; i++) V[i] = 0.0;
        for (int i = 0; i < m; i++) V[i * m + i] = 1.0;
        memcpy(B, A, (size_t)m * n * sizeof(double));
    } else {
        for (int j = 0; j < m; j++) {
            double *bj = B + (size_t)j * n;
            for (int i = 0; i < n; i++) bj[i] = 0.0;
            for (int k = 0; k < m; k++) {
                const double vkj = V[k * m + j], *ak = A + (size_t)k * n;
                for (int i = 0; i < n; i++) bj[i] += vkj * ak[i];
            }
        }
    }
    double nrm[NX];
    for (int j = 0; j < m; j++) nrm[j] = la_dotn(n, B + (size_t)j * n, B + (size_t)j * n);
    int sweep;
    for (sweep = 1; sweep <= 40; sweep++) {
        double offmax = 0.0; /* largest |cos| between rows met in this sweep */
        /* rows below 1e-13 of the largest are rounding noise (a rank deficiency, e.g. more
         * rows than nonzero columns): far below the rank cut LAW_RANK_RTOL, their direction
         * is meaningless and their cosines never settle, so they are not rotated */
        double nmax = 0.0;
        for (int j = 0; j < m; j++)
            if (nrm[j] > nmax) nmax = nrm[j];
        const double noise = 1e-26 * nmax;
        for (int p = 0; p < m - 1; p++)
            for (int q = p + 1; q < m; q++) {
                double *bp = B + (size_t)p * n, *bq = B + (size_t)q * n;
                double alpha = nrm[p], beta = nrm[q];
                if (alpha <= noise || beta <= noise) continue;
                double gamma = la_dotn(n, bp, bq);
                double ab = sqrt(alpha * beta);
                if (!(fabs(gamma) > 1e-12 * ab)) continue; /* already orthogonal enough */
                if (fabs(gamma) > offmax * ab) offmax = fabs(gamma) / ab;
                double zeta = (beta - alpha) / (2.0 * gamma);
                double t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                double c = 1.0 / sqrt(1.0 + t * t), sn = c * t;
                for (int i = 0; i < n; i++) {
                    double x = bp[i], y = bq[i];
                    bp[i] = c * x - sn * y;
                    bq[i] = sn * x + c * y;
                }
                for (int i = 0; i < m; i++) {
                    double vp = V[i * m + p], vq = V[i * m + q];
                    V[i * m + p] = c * vp - sn * vq;
                    V[i * m + q] = sn * vp + c * vq;
                }
                nrm[p] = alpha - t * gamma;
                nrm[q] = beta + t * gamma;
            }
        /* refresh the norms (the update formula drifts) */
        for (int j = 0; j < m; j++) nrm[j] = la_dotn(n, B + (size_t)j * n, B + (size_t)j * n);
        /* Jacobi converges quadratically: after a sweep whose largest cosine was below
         * LAW_SVD_TOL (1e-6), the remaining cosines are ~1e-12 and the next step starts
         * from this rotation anyway; stop. */
        if (offmax < LAW_SVD_TOL) break;
    }
    for (int j = 0; j < m; j++) {
        s[j] = sqrt(nrm[j]);
        double inv = s[j] > 0.0 ? 1.0 / s[j] : 0.0;
        for (int i = 0; i < n; i++) B[(size_t)j * n + i] *= inv;
    }
    return sweep;
}

double law_sigma_inv(double s, double s_tol, double sigma_min, double lambda_max) {
    if (s <= s_tol) return 0.0;
    if (s >= sigma_min) return 1.0 / s;
    double r = s / sigma_min;
    double l2 = lambda_max * lambda_max * (1.0 - r * r);
    return s / (s * s + l2);
}

int law_pinv_apply(int m, int n, const double *Ut, const double *s, const double *V,
                      const double *b, const double *z, double sigma_min, double lambda_max,
                      double *x, double *y, double *smax_out, double *smin_out) {
    double smax = 0.0, smin = INFINITY;
    for (int j = 0; j < m; j++) {
        if (s[j] > smax) smax = s[j];
        if (s[j] < smin) smin = s[j];
    }
    double tol = LAW_RANK_RTOL * smax;
    int rank = 0;
    for (int i = 0; i < n; i++) x[i] = 0.0;
    if (z)
        for (int i = 0; i < n; i++) y[i] = z[i];
    for (int j = 0; j < m; j++) {
        const double *uj = Ut + (size_t)j * n;
        double acc = 0.0;
        for (int k = 0; k < m; k++) acc += V[k * m + j] * b[k];
        double cj = acc * law_sigma_inv(s[j], tol, sigma_min, lambda_max);
        for (int i = 0; i < n; i++) x[i] += cj * uj[i];
        if (s[j] > tol) {
            rank++;
            if (z) { /* y = z - U_r U_r^T z, against the original z (orthonormal rows) */
                double d = la_dotn(n, uj, z);
                for (int i = 0; i < n; i++) y[i] -= d * uj[i];
            }
        }
    }
    if (smax_out) *smax_out = smax;
    if (smin_out) *smin_out = (m > 0) ? smin : 0.0;
    return rank;
}
