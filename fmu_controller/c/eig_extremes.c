/* Extreme eigenvalues of a symmetric PSD matrix (see eig_extremes.h). */
#include <math.h>
#include <string.h>

#include "eig_extremes.h"
#include "robot_data.h"

#define NX ROBOT_NX

/* Extreme eigenvalues of the symmetric m x m matrix C: Householder tridiagonalisation
 * (no eigenvectors), then Laguerre iterations with a certified bracket (tri_extreme_laguerre,
 * to 1e-12 relative, typically 2-4 iterations); bisection on Sturm sequence counts to 1e-10
 * relative is the fallback.  Laguerre starts just outside last step's extremes when they
 * are still outside the spectrum (1-2 iterations), else from the Gershgorin bounds. */
/* Number of eigenvalues of the tridiagonal (d, e) below x: sign changes of the Sturm
 * sequence p_k = det(T_k - x I) by the three-term recurrence (multiplications only, so the
 * dependent chain is short; rescaled to stay in range, signs are all that matter). */
static int sturm_count(int m, const double *d, const double *e2, double x) {
    int c = 0;
    double pm = 1.0, p = d[0] - x;
    if (p == 0.0) p = -1e-300;
    if (p < 0.0) c++;
    for (int i = 1; i < m; i++) {
        double pn = (d[i] - x) * p - e2[i - 1] * pm;
        if (pn == 0.0) pn = (p > 0.0) ? -1e-300 : 1e-300; /* a zero counts as a sign change */
        c += (pn < 0.0) != (p < 0.0);
        pm = p;
        p = pn;
        double ap = fabs(p);
        if (ap > 1e150 || ap < 1e-150) { /* rescale both (keeps the signs) */
            double sc = 1.0 / ap;
            p *= sc;
            pm *= sc;
        }
    }
    return c;
}

/* the same for two shifts at once (independent chains in one loop: instruction-level
 * parallelism) */
static void sturm_count2(int m, const double *d, const double *e2, double x0, double x1, int *c0, int *c1) {
    int n0 = 0, n1 = 0;
    double pm0 = 1.0, p0 = d[0] - x0, pm1 = 1.0, p1 = d[0] - x1;
    if (p0 == 0.0) p0 = -1e-300;
    if (p1 == 0.0) p1 = -1e-300;
    n0 += p0 < 0.0;
    n1 += p1 < 0.0;
    for (int i = 1; i < m; i++) {
        double q0 = (d[i] - x0) * p0 - e2[i - 1] * pm0;
        double q1 = (d[i] - x1) * p1 - e2[i - 1] * pm1;
        if (q0 == 0.0) q0 = (p0 > 0.0) ? -1e-300 : 1e-300;
        if (q1 == 0.0) q1 = (p1 > 0.0) ? -1e-300 : 1e-300;
        n0 += (q0 < 0.0) != (p0 < 0.0);
        n1 += (q1 < 0.0) != (p1 < 0.0);
        pm0 = p0; p0 = q0;
        pm1 = p1; p1 = q1;
        double a0 = fabs(p0), a1 = fabs(p1);
        if (a0 > 1e150 || a0 < 1e-150) { double sc = 1.0 / a0; p0 *= sc; pm0 *= sc; }
        if (a1 > 1e150 || a1 < 1e-150) { double sc = 1.0 / a1; p1 *= sc; pm1 *= sc; }
    }
    *c0 = n0;
    *c1 = n1;
}

/* smallest and largest eigenvalues by two bisections run side by side, each to 1e-10
 * relative */
static void bisect_extremes(int m, const double *d, const double *e2, double a0, double b0, double a1, double b1,
                            double *lmin, double *lmax) {
    for (int it = 0; it < 200; it++) {
        double mid0 = 0.5 * (a0 + b0), mid1 = 0.5 * (a1 + b1);
        int go0 = (b0 - a0 > 1e-10 * fmax(fabs(a0), fabs(b0))) && mid0 > a0 && mid0 < b0;
        int go1 = (b1 - a1 > 1e-10 * fmax(fabs(a1), fabs(b1))) && mid1 > a1 && mid1 < b1;
        if (!go0 && !go1) break;
        int c0, c1;
        if (go0 && go1) sturm_count2(m, d, e2, mid0, mid1, &c0, &c1);
        else if (go0) c0 = sturm_count(m, d, e2, mid0), c1 = 0;
        else c1 = sturm_count(m, d, e2, mid1), c0 = 0;
        if (go0) { if (c0 > 0) b0 = mid0; else a0 = mid0; }
        if (go1) { if (c1 > m - 1) b1 = mid1; else a1 = mid1; }
    }
    *lmin = 0.5 * (a0 + b0);
    *lmax = 0.5 * (a1 + b1);
}

/* Laguerre's method on p(x) = det(T - x I) for the tridiagonal (d, e2 = e^2).  One pass of
 * the ratio recurrence q_i = d_i - x - e2_{i-1} / q_{i-1} (an LDL^T of T - x I) gives the
 * Sturm count (number of q_i < 0 = eigenvalues below x) and, with its first and second
 * derivatives, g = sum 1 / (x - l_i) = (ln p)' and hh = sum 1 / (x - l_i)^2 = -(ln p)''.
 * Returns the count. */
static int tri_laguerre_eval(int m, const double *d, const double *e2, double x, double pivmin, double *g,
                             double *hh) {
    double q = d[0] - x, dq = -1.0, ddq = 0.0;
    if (fabs(q) < pivmin) q = -pivmin;
    int c = q < 0.0;
    double iq = 1.0 / q, r1 = dq * iq;
    double G = r1, H = r1 * r1;
    for (int i = 1; i < m; i++) {
        /* q_i = d_i - x - e2/q, q_i' = -1 + e2 q'/q^2, q_i'' = e2 (q''/q^2 - 2 q'^2/q^3) */
        double t = e2[i - 1] * iq, t2 = t * iq;
        double qn = d[i] - x - t;
        double dqn = -1.0 + t2 * dq;
        double ddqn = t2 * (ddq - 2.0 * dq * r1);
        if (fabs(qn) < pivmin) qn = -pivmin;
        c += qn < 0.0;
        q = qn; dq = dqn; ddq = ddqn;
        iq = 1.0 / q;
        r1 = dq * iq;
        G += r1;
        H += r1 * r1 - ddq * iq;
    }
    *g = G;
    *hh = H;
    return c;
}

/* One extreme eigenvalue of the tridiagonal by Laguerre iterations from the outside
 * (side = -1: smallest, from x0 below it; +1: largest, from x0 above it).  For a
 * real-rooted polynomial Laguerre's iterates from outside the roots move monotonically
 * towards the extreme root without passing it (cubic convergence for a simple root,
 * fast for clusters too).  With u_i = 1 / |x - l_i|: the Laguerre step is a lower bound of
 * the distance to the extreme root and |g| / hh = sum u / sum u^2 an upper bound, so the
 * root is bracketed in every iteration; stop when the bracket is below rtol relative.
 * Returns 0, or -1 (x0 not outside, no convergence in 40 iterations, non-finite): the
 * caller then bisects. */
static int tri_extreme_laguerre(int m, const double *d, const double *e2, double x0, int side, double pivmin,
                                double rtol, double *lam) {
    double x = x0;
    const int want = side < 0 ? 0 : m; /* Sturm count outside the spectrum */
    for (int it = 0; it < 40; it++) {
        double g, hh;
        int c = tri_laguerre_eval(m, d, e2, x, pivmin, &g, &hh);
        if (c != want) {
            if (it == 0) return -1;
            *lam = x; /* rounding put x onto the root: converged */
            return 0;
        }
        double ag = fabs(g);
        if (!(ag > 0.0) || !isfinite(ag) || !isfinite(hh)) return -1;
        double disc = (m - 1) * (m * hh - g * g);
        double step = m / (ag + sqrt(disc > 0.0 ? disc : 0.0)); /* distance, lower bound */
        double ub = ag / hh;                                     /* distance, upper bound */
        if (!isfinite(step) || !(step > 0.0)) return -1;
        double xn = x - side * step;
        if (ub - step <= rtol * fabs(xn)) {
            *lam = xn - side * 0.5 * (ub - step);
            return 0;
        }
        x = xn;
    }
    return -1;
}

/* eig_extremes.h */
void eig_sym_extremes(int m, const double *C, double *lmax, double *lmin, const double *warm) {
    double A[NX * NX], d[NX], e[NX], v[NX], pv[NX];
    memcpy(A, C, (size_t)m * m * sizeof(double));
    /* Householder tridiagonalisation; only the lower triangle of A is kept up to date */
    for (int k = 0; k + 2 < m; k++) {
        double nx = 0.0;
        for (int i = k + 1; i < m; i++) nx += A[i * m + k] * A[i * m + k];
        nx = sqrt(nx);
        double x0 = A[(k + 1) * m + k];
        double alpha = (x0 > 0.0) ? -nx : nx;
        for (int i = k + 1; i < m; i++) v[i] = A[i * m + k];
        v[k + 1] -= alpha;
        double nv = 0.0;
        for (int i = k + 1; i < m; i++) nv += v[i] * v[i];
        d[k] = A[k * m + k];
        if (nv <= 0.0 || nx == 0.0) { e[k] = x0; continue; } /* column already reduced */
        nv = 1.0 / sqrt(nv);
        for (int i = k + 1; i < m; i++) v[i] *= nv;
        e[k] = alpha;
        /* A22 <- H A22 H = A22 - 2 v q^T - 2 q v^T, q = p - (v.p) v, p = A22 v */
        double vp = 0.0;
        for (int i = k + 1; i < m; i++) {
            double acc = 0.0;
            for (int j = k + 1; j <= i; j++) acc += A[i * m + j] * v[j];
            for (int j = i + 1; j < m; j++) acc += A[j * m + i] * v[j];
            pv[i] = acc;
            vp += v[i] * acc;
        }
        for (int i = k + 1; i < m; i++) pv[i] -= vp * v[i];
        for (int i = k + 1; i < m; i++) {
            const double vi = 2.0 * v[i], pi = 2.0 * pv[i];
            double *ai = A + i * m;
            for (int j = k + 1; j <= i; j++) ai[j] -= vi * pv[j] + pi * v[j];
        }
    }
    if (m >= 2) {
        d[m - 2] = A[(m - 2) * m + m - 2];
        e[m - 2] = A[(m - 1) * m + m - 2];
    }
    d[m - 1] = A[(m - 1) * m + m - 1];
    /* brackets: Gershgorin bounds, and min/max of the diagonal (Rayleigh quotients) */
    double lo = d[0], hi = d[0], dmin = d[0], dmax = d[0];
    for (int i = 0; i < m; i++) {
        double r = (i > 0 ? fabs(e[i - 1]) : 0.0) + (i + 1 < m ? fabs(e[i]) : 0.0);
        lo = fmin(lo, d[i] - r);
        hi = fmax(hi, d[i] + r);
        dmin = fmin(dmin, d[i]);
        dmax = fmax(dmax, d[i]);
    }
    double scale = fmax(fabs(lo), fabs(hi));
    double pad = 1e-14 * scale + 1e-300, e2[NX];
    for (int i = 0; i + 1 < m; i++) e2[i] = e[i] * e[i];
    /* C is PSD: lambda_min in [0, min d], lambda_max in [max d, Gershgorin].  Laguerre from
     * the outer ends (to 1e-12 relative); bisection if it refuses. */
    double pivmin = 1e-290 + 1e-300 * scale;
    const double x0min = fmax(lo, 0.0) - pad, x0max = hi + pad;
    int ok_min = 0, ok_max = 0;
    if (warm && warm[0] > 0.0 && warm[0] * (1.0 - 1e-4) > x0min)
        ok_min = tri_extreme_laguerre(m, d, e2, warm[0] * (1.0 - 1e-4), -1, pivmin, 1e-12, lmin) == 0;
    if (warm && warm[1] > 0.0 && warm[1] * (1.0 + 1e-4) < x0max)
        ok_max = tri_extreme_laguerre(m, d, e2, warm[1] * (1.0 + 1e-4), +1, pivmin, 1e-12, lmax) == 0;
    if (!ok_min) ok_min = tri_extreme_laguerre(m, d, e2, x0min, -1, pivmin, 1e-12, lmin) == 0;
    if (!ok_max) ok_max = tri_extreme_laguerre(m, d, e2, x0max, +1, pivmin, 1e-12, lmax) == 0;
    if (!ok_min || !ok_max) {
        double bmin, bmax;
        bisect_extremes(m, d, e2, fmax(lo, 0.0) - pad, dmin + pad, dmax - pad, hi + pad, &bmin, &bmax);
        if (!ok_min) *lmin = bmin;
        if (!ok_max) *lmax = bmax;
    }
}
