/* The control law of the paper; see law.h for the decisions taken here. */
#include <math.h>
#include <string.h>

#include "law.h"
#include "linalg.h"

#define NQ LAW_NQ
#define NX LAW_NX
#define NC LAW_NC

/* ---- small helpers ------------------------------------------------------------------ */

static void skew(const double a[3], double S[9]) {
    S[0] = 0.0;   S[1] = -a[2]; S[2] = a[1];
    S[3] = a[2];  S[4] = 0.0;   S[5] = -a[0];
    S[6] = -a[1]; S[7] = a[0];  S[8] = 0.0;
}

static void cross(const double a[3], const double b[3], double c[3]) {
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static double dotn(int n, const double *a, const double *b) {
    double s = 0.0;
    for (int i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

/* C = A B, 3x3 */
static void mat3_mul(const double A[9], const double B[9], double C[9]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}
/* C = A^T B */
static void mat3_tmul(const double A[9], const double B[9], double C[9]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[i] * B[j] + A[3 + i] * B[3 + j] + A[6 + i] * B[6 + j];
}
/* C = A B^T */
static void mat3_mult(const double A[9], const double B[9], double C[9]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[3 * j] + A[3 * i + 1] * B[3 * j + 1] + A[3 * i + 2] * B[3 * j + 2];
}
static void mat3_vec(const double A[9], const double x[3], double y[3]) {
    for (int i = 0; i < 3; i++) y[i] = A[3 * i] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
}
static void mat3_tvec(const double A[9], const double x[3], double y[3]) {
    for (int i = 0; i < 3; i++) y[i] = A[i] * x[0] + A[3 + i] * x[1] + A[6 + i] * x[2];
}

/* ---- rotations ---------------------------------------------------------------------- */

void law_euler_xyz_to_R(const double e[3], double R[9]) {
    double ca = cos(e[0]), sa = sin(e[0]), cb = cos(e[1]), sb = sin(e[1]), cc = cos(e[2]), sc = sin(e[2]);
    R[0] = cb * cc;                R[1] = -cb * sc;               R[2] = sb;
    R[3] = ca * sc + sa * sb * cc; R[4] = ca * cc - sa * sb * sc; R[5] = -sa * cb;
    R[6] = sa * sc - ca * sb * cc; R[7] = sa * cc + ca * sb * sc; R[8] = ca * cb;
}

void law_R_to_euler_xyz(const double R[9], double e[3]) {
    e[1] = atan2(R[2], sqrt(R[0] * R[0] + R[1] * R[1]));
    if (fabs(R[0]) + fabs(R[1]) < 1e-12) { /* gimbal lock: b = +-pi/2, put all in a */
        e[2] = 0.0;
        e[0] = atan2(R[7], R[4]);
    } else {
        e[0] = atan2(-R[5], R[8]);
        e[2] = atan2(-R[1], R[0]);
    }
}

void law_rotvec(const double R[9], double v[3]) {
    double w[3] = {0.5 * (R[7] - R[5]), 0.5 * (R[2] - R[6]), 0.5 * (R[3] - R[1])}; /* sin(t) a */
    double s = sqrt(dot3(w, w));
    double c = 0.5 * (R[0] + R[4] + R[8] - 1.0);
    double t = atan2(s, c);
    if (c > -0.5) { /* t < 120 deg: axis from the skew part, well conditioned */
        double k = (s > 1e-12) ? t / s : 1.0 + t * t / 6.0;
        for (int i = 0; i < 3; i++) v[i] = k * w[i];
        return;
    }
    /* near pi: (R + R^T)/2 - c I = (1 - c) a a^T; take the largest column */
    double B[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) B[3 * i + j] = 0.5 * (R[3 * i + j] + R[3 * j + i]) - (i == j ? c : 0.0);
    int k = 0;
    if (B[4] > B[0]) k = 1;
    if (B[8] > B[3 * k + k]) k = 2;
    double a[3] = {B[k], B[3 + k], B[6 + k]};
    double n = sqrt(dot3(a, a));
    if (n <= 0.0) { v[0] = v[1] = v[2] = 0.0; return; }
    if (dot3(a, w) < 0.0) n = -n;
    for (int i = 0; i < 3; i++) v[i] = t * a[i] / n;
}

void law_rotvec_to_R(const double v[3], double R[9]) {
    double t = sqrt(dot3(v, v));
    double a = (t > 1e-8) ? sin(t) / t : 1.0 - t * t / 6.0;
    double b = (t > 1e-8) ? (1.0 - cos(t)) / (t * t) : 0.5 - t * t / 24.0;
    double K[9], K2[9];
    skew(v, K);
    mat3_mul(K, K, K2);
    for (int i = 0; i < 9; i++) R[i] = a * K[i] + b * K2[i] + ((i % 4) == 0 ? 1.0 : 0.0);
}

/* ---- object frame ------------------------------------------------------------------- */

/* Frame of two contacts (also the fallback of collinear or coincident ones): x along p2 - p1,
 * z the part of world +z (world +y if x is within 1e-6 rad of vertical) normal to x, y = z x x.
 * Coincident p1 = p2 give x = world +x.  See law.h. */
static void two_point_frame(const double x_in[3], double R[9]) {
    double x[3] = {x_in[0], x_in[1], x_in[2]}, z[3], y[3];
    double nx = sqrt(dot3(x, x));
    if (nx > 0.0) for (int i = 0; i < 3; i++) x[i] /= nx;
    else x[0] = 1.0, x[1] = 0.0, x[2] = 0.0;
    double u[3] = {0.0, 0.0, 1.0};
    for (int pass = 0; pass < 2; pass++) {
        double a = dot3(u, x);
        for (int i = 0; i < 3; i++) z[i] = u[i] - a * x[i];
        double nz = sqrt(dot3(z, z));
        if (nz >= 1e-6 || pass == 1) { for (int i = 0; i < 3; i++) z[i] /= nz; break; }
        u[1] = 1.0, u[2] = 0.0; /* x (nearly) vertical: use world +y */
    }
    cross(z, x, y);
    for (int i = 0; i < 3; i++) { R[3 * i] = x[i]; R[3 * i + 1] = y[i]; R[3 * i + 2] = z[i]; }
}

void law_triangle_frame(int nc, const double *pc, double R[9]) {
    double x[3], d[3], z[3], y[3];
    if (nc < 2) { /* one contact: no direction at all */
        for (int i = 0; i < 9; i++) R[i] = (i % 4) == 0 ? 1.0 : 0.0;
        return;
    }
    for (int i = 0; i < 3; i++) x[i] = pc[3 + i] - pc[i];
    if (nc < 3) { two_point_frame(x, R); return; }
    for (int i = 0; i < 3; i++) d[i] = pc[6 + i] - pc[i];
    cross(x, d, z);
    double nx = sqrt(dot3(x, x)), nz = sqrt(dot3(z, z));
    /* p1, p2, p3 collinear to 1e-9 rad (or two of them coincident): no plane, use the rule
     * of two contacts */
    if (!(nz > 1e-9 * nx * sqrt(dot3(d, d)))) { two_point_frame(x, R); return; }
    for (int i = 0; i < 3; i++) { x[i] /= nx; z[i] /= nz; }
    cross(z, x, y);
    for (int i = 0; i < 3; i++) { R[3 * i] = x[i]; R[3 * i + 1] = y[i]; R[3 * i + 2] = z[i]; }
}

/* frame that carries the offsets of contact i: contact frame (hands), triangle (fingers) */
static const double *carrier_frame(int rigid, const double *Rc, int i, const double *Rtri) {
    return rigid ? Rc + 9 * i : Rtri;
}

void law_capture_offsets(int rigid, int nc, const double *Rc, const double *pc,
                         double *offset_p, double *offset_R) {
    double pO[3] = {0.0, 0.0, 0.0}, RO[9], Rtri[9];
    for (int i = 0; i < nc; i++)
        for (int k = 0; k < 3; k++) pO[k] += pc[3 * i + k] / nc;
    if (rigid) memcpy(RO, Rc, sizeof RO);
    else law_triangle_frame(nc, pc, Rtri), memcpy(RO, Rtri, sizeof RO);
    for (int i = 0; i < nc; i++) {
        const double *Rf = carrier_frame(rigid, Rc, i, Rtri);
        double d[3] = {pO[0] - pc[3 * i], pO[1] - pc[3 * i + 1], pO[2] - pc[3 * i + 2]};
        mat3_tvec(Rf, d, offset_p + 3 * i);
        mat3_tmul(Rf, RO, offset_R + 9 * i);
    }
}

void law_offsets_from_param(int nc, const double *grasp_offset, double *offset_p, double *offset_R) {
    for (int i = 0; i < nc; i++) {
        memcpy(offset_p + 3 * i, grasp_offset + 6 * i, 3 * sizeof(double));
        law_rotvec_to_R(grasp_offset + 6 * i + 3, offset_R + 9 * i);
    }
}

void law_object_pose(int rigid, int nc, const double *Rc, const double *pc,
                     const double *offset_p, const double *offset_R, double R_O[9], double p_O[3]) {
    double Rtri[9];
    if (!rigid) law_triangle_frame(nc, pc, Rtri);
    p_O[0] = p_O[1] = p_O[2] = 0.0;
    for (int i = 0; i < nc; i++) {
        const double *Rf = carrier_frame(rigid, Rc, i, Rtri);
        double d[3];
        mat3_vec(Rf, offset_p + 3 * i, d);
        for (int k = 0; k < 3; k++) p_O[k] += (pc[3 * i + k] + d[k]) / nc;
    }
    mat3_mul(carrier_frame(rigid, Rc, 0, Rtri), offset_R, R_O);
}

/* ---- selection, grasp matrix, annihilator ------------------------------------------- */

int law_selection(int task, const int *task_mask, int mask[6]) {
    int p = 0;
    for (int i = 0; i < 6; i++) {
        switch (task) {
        case 1: mask[i] = 1; break;
        case 2: mask[i] = i < 3; break;
        case 3: mask[i] = i >= 3; break;
        case 4: mask[i] = task_mask[i] != 0; break;
        default: return -1;
        }
        p += mask[i];
    }
    return p;
}

void law_grasp_matrix(int rigid, int nc, const double *r, double *G) {
    int rows = rigid ? 6 : 3, nx = rows * nc;
    memset(G, 0, (size_t)nx * 6 * sizeof(double));
    for (int i = 0; i < nc; i++) {
        double S[9];
        skew(r + 3 * i, S);
        double *g = G + (size_t)rows * i * 6;
        for (int a = 0; a < 3; a++) {
            g[6 * a + a] = 1.0;
            for (int b = 0; b < 3; b++) g[6 * a + 3 + b] = -S[3 * a + b];
            if (rigid) g[6 * (3 + a) + 3 + a] = 1.0;
        }
    }
}

/* orthogonalise x (length m) against the rows of Q (nq x m) twice; returns the norm */
static double orth_against(int m, int nq, const double *Q, double *x) {
    for (int pass = 0; pass < 2; pass++)
        for (int k = 0; k < nq; k++) {
            double d = dotn(m, Q + (size_t)k * m, x);
            for (int i = 0; i < m; i++) x[i] -= d * Q[(size_t)k * m + i];
        }
    return sqrt(dotn(m, x, x));
}

int law_left_null(int m, int k, const double *A, double *E) {
    double Q[NX * NX];       /* orthonormal basis of range(A) then of the complement, as rows */
    double W[NX * NX];       /* candidate residuals, as rows                               */
    double x[NX], amax = 0.0;
    int nr = 0;
    if (m > NX) return -1;
    for (int j = 0; j < k; j++) {
        double n = 0.0;
        for (int i = 0; i < m; i++) n += A[i * k + j] * A[i * k + j];
        if (n > amax) amax = n;
    }
    amax = sqrt(amax);
    for (int j = 0; j < k; j++) {
        for (int i = 0; i < m; i++) x[i] = A[i * k + j];
        double n = orth_against(m, nr, Q, x);
        if (n > 1e-10 * amax && n > 0.0) {
            for (int i = 0; i < m; i++) Q[(size_t)nr * m + i] = x[i] / n;
            nr++;
        }
    }
    /* complement: project the unit vectors, pick the largest residual each time */
    for (int c = 0; c < m; c++) {
        for (int i = 0; i < m; i++) W[(size_t)c * m + i] = (i == c);
        orth_against(m, nr, Q, W + (size_t)c * m);
    }
    int used[NX] = {0};
    int rows = 0, total = nr;
    while (total < m) {
        int best = -1;
        double bn = 0.0;
        for (int c = 0; c < m; c++) {
            if (used[c]) continue;
            double n = dotn(m, W + (size_t)c * m, W + (size_t)c * m);
            if (n > bn) { bn = n; best = c; }
        }
        if (best < 0 || bn < 1e-20) break;
        used[best] = 1;
        memcpy(x, W + (size_t)best * m, (size_t)m * sizeof(double));
        double n = orth_against(m, total, Q, x);
        if (n < 1e-10) continue;
        for (int i = 0; i < m; i++) Q[(size_t)total * m + i] = x[i] / n;
        /* remove the new direction from the remaining candidates */
        for (int c = 0; c < m; c++) {
            if (used[c]) continue;
            double d = dotn(m, Q + (size_t)total * m, W + (size_t)c * m);
            for (int i = 0; i < m; i++) W[(size_t)c * m + i] -= d * Q[(size_t)total * m + i];
        }
        memcpy(E + (size_t)rows * m, Q + (size_t)total * m, (size_t)m * sizeof(double));
        rows++;
        total++;
    }
    return rows;
}

/* explicit three-finger, position-only E (13), with the pair of largest |r_i x r_j| as (1, 2) */
static int E_three_finger_position(const double *r, double *E) {
    static const int pairs[3][3] = {{0, 1, 2}, {0, 2, 1}, {1, 2, 0}};
    double best = -1.0, n[3] = {0.0, 0.0, 0.0};
    int bp = 0;
    double scale = 0.0;
    for (int i = 0; i < 3; i++) scale += dot3(r + 3 * i, r + 3 * i);
    for (int k = 0; k < 3; k++) {
        double c[3];
        cross(r + 3 * pairs[k][0], r + 3 * pairs[k][1], c);
        double v = dot3(c, c);
        if (v > best) { best = v; bp = k; memcpy(n, c, sizeof n); }
    }
    if (!(best > 1e-16 * scale * scale) || scale <= 0.0) return -1; /* collinear: numeric */
    int i1 = pairs[bp][0], i2 = pairs[bp][1], i3 = pairs[bp][2];
    const double *r1 = r + 3 * i1, *r2 = r + 3 * i2, *r3 = r + 3 * i3;
    double t[3];
    cross(r3, r2, t);
    double alpha = dot3(t, n) / best;
    cross(r1, r3, t);
    double beta = dot3(t, n) / best;
    double gamma = dot3(r3, n) / best;
    double S1[9], S2[9];
    skew(r1, S1);
    skew(r2, S2);
    memset(E, 0, 6 * 9 * sizeof(double));
    for (int a = 0; a < 3; a++) {
        E[0 * 9 + 3 * i1 + a] = r1[a];
        E[1 * 9 + 3 * i2 + a] = r2[a];
        E[2 * 9 + 3 * i1 + a] = r2[a];
        E[2 * 9 + 3 * i2 + a] = r1[a];
        for (int b = 0; b < 3; b++) {
            E[(3 + a) * 9 + 3 * i1 + b] = (a == b ? alpha : 0.0) - gamma * S2[3 * a + b];
            E[(3 + a) * 9 + 3 * i2 + b] = (a == b ? beta : 0.0) + gamma * S1[3 * a + b];
            E[(3 + a) * 9 + 3 * i3 + b] = (a == b ? -1.0 : 0.0);
        }
    }
    return 6;
}

static int E_explicit(int rigid, int nc, const double *r, const int mask[6], double *E) {
    int pos = mask[0] && mask[1] && mask[2], ori = mask[3] && mask[4] && mask[5];
    int npos = !mask[0] && !mask[1] && !mask[2], nori = !mask[3] && !mask[4] && !mask[5];
    int nx = (rigid ? 6 : 3) * nc;
    if (pos && ori) { /* full pose: E = I */
        memset(E, 0, (size_t)nx * nx * sizeof(double));
        for (int i = 0; i < nx; i++) E[i * nx + i] = 1.0;
        return nx;
    }
    if (rigid && nc == 2 && (pos && nori)) { /* two-hand, position-only */
        double S1[9], S2[9];
        skew(r, S1);
        skew(r + 3, S2);
        memset(E, 0, 9 * 12 * sizeof(double));
        for (int a = 0; a < 3; a++) {
            E[a * 12 + a] = 1.0;
            E[(3 + a) * 12 + 6 + a] = 1.0;
            E[(6 + a) * 12 + 3 + a] = 1.0;
            E[(6 + a) * 12 + 9 + a] = -1.0;
            for (int b = 0; b < 3; b++) {
                E[a * 12 + 3 + b] = S1[3 * a + b];
                E[(3 + a) * 12 + 9 + b] = S2[3 * a + b];
            }
        }
        return 9;
    }
    if (rigid && nc == 2 && (ori && npos)) { /* two-hand, orientation-only */
        memset(E, 0, 9 * 12 * sizeof(double));
        for (int a = 0; a < 3; a++) {
            E[a * 12 + a] = 1.0;
            E[a * 12 + 6 + a] = -1.0;
            E[(3 + a) * 12 + 3 + a] = 1.0;
            E[(6 + a) * 12 + 9 + a] = 1.0;
        }
        return 9;
    }
    if (!rigid && nc == 3 && (ori && npos)) { /* three-finger, orientation-only */
        memset(E, 0, 6 * 9 * sizeof(double));
        for (int a = 0; a < 3; a++) {
            E[a * 9 + a] = 1.0;
            E[a * 9 + 3 + a] = -1.0;
            E[(3 + a) * 9 + a] = 1.0;
            E[(3 + a) * 9 + 6 + a] = -1.0;
        }
        return 6;
    }
    if (!rigid && nc == 3 && (pos && nori)) return E_three_finger_position(r, E);
    return -1;
}

int law_annihilator(int rigid, int nc, const double *r, const double *G, const int mask[6],
                    int method, double *E, int *is_explicit) {
    int nx = (rigid ? 6 : 3) * nc;
    *is_explicit = 0;
    if (method == 0) {
        int rows = E_explicit(rigid, nc, r, mask, E);
        if (rows > 0) {
            /* rows scaled to unit length: same null space and (for full-rank J_hat) the same
             * q_dd*, but J_hat's singular values no longer carry the lengths |r_i| of (13),
             * so pinv_sigma_min means the same thing for explicit and numeric E */
            for (int i = 0; i < rows; i++) {
                double n = sqrt(dotn(nx, E + (size_t)i * nx, E + (size_t)i * nx));
                if (n > 0.0)
                    for (int j = 0; j < nx; j++)
                        if (E[(size_t)i * nx + j] != 0.0) E[(size_t)i * nx + j] /= n;
            }
            *is_explicit = 1;
            return rows;
        }
    }
    /* A = G S_perp, nx x k (the columns of G where mask = 0) */
    double A[NX * 6];
    int kk = 0;
    for (int j = 0; j < 6; j++) kk += !mask[j];
    for (int i = 0; i < nx; i++) {
        int c = 0;
        for (int j = 0; j < 6; j++)
            if (!mask[j]) A[i * kk + c++] = G[i * 6 + j];
    }
    return law_left_null(nx, kk, A, E);
}

/* ---- SVD and regularised inverse ---------------------------------------------------- */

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
    for (int j = 0; j < m; j++) nrm[j] = dotn(n, B + (size_t)j * n, B + (size_t)j * n);
    int sweep;
    for (sweep = 1; sweep <= 40; sweep++) {
        double offmax = 0.0; /* largest |cos| between rows met in this sweep */
        for (int p = 0; p < m - 1; p++)
            for (int q = p + 1; q < m; q++) {
                double *bp = B + (size_t)p * n, *bq = B + (size_t)q * n;
                double alpha = nrm[p], beta = nrm[q], gamma = dotn(n, bp, bq);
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
        for (int j = 0; j < m; j++) nrm[j] = dotn(n, B + (size_t)j * n, B + (size_t)j * n);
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

/* x = A^+ b, y = N z from the SVD in Ut, s, V (m rows); returns the rank */
static int pinv_apply(int m, int n, const double *Ut, const double *s, const double *V,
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
                double d = dotn(n, uj, z);
                for (int i = 0; i < n; i++) y[i] -= d * uj[i];
            }
        }
    }
    if (smax_out) *smax_out = smax;
    if (smin_out) *smin_out = (m > 0) ? smin : 0.0;
    return rank;
}

/* ---- joint-space inertia: tree-sparse factorization ------------------------------------ */

/* M = L^T L without fill-in for a kinematic tree whose joints are numbered parents first
 * (Featherstone, Rigid Body Dynamics Algorithms, sec. 6.5): L[k][i] != 0 only for i an
 * ancestor of k.  For two 7-joint arms this is two dense 7x7 problems instead of one
 * 14x14.  Returns -1 if M is not (numerically) positive definite, -2 if the numbering is
 * not parents-first (the caller then uses the dense Cholesky). */
/* 1 if every joint's parent is the previous joint or none (unbranched chains numbered
 * consecutively, like two 7-joint arms): the ancestors of k are then root(k) .. k-1 */
static int tree_is_chains(int n, int *root) {
    for (int k = 0; k < n; k++) {
        int pa = robot_joints[k].parent;
        if (pa < 0) root[k] = k;
        else if (pa == k - 1) root[k] = root[k - 1];
        else return 0;
    }
    return 1;
}

static int tree_ltl(int n, double *H) {
    double dmax = 0.0;
    int root[NQ];
    for (int k = 0; k < n; k++) {
        if (robot_joints[k].parent >= k) return -2;
        if (H[k * n + k] > dmax) dmax = H[k * n + k];
    }
    double tol = 1e-14 * dmax;
    if (n <= NQ && tree_is_chains(n, root)) {
        /* the same operations as below with the ancestor walks as index ranges (each
         * entry is updated once per k, so the order does not change any result) */
        for (int k = n - 1; k >= 0; k--) {
            double d = H[k * n + k];
            if (!(d > tol) || !isfinite(d)) return -1;
            d = sqrt(d);
            H[k * n + k] = d;
            double *hk = H + k * n;
            const int r = root[k];
            for (int i = r; i < k; i++) hk[i] /= d;
            for (int i = r; i < k; i++) {
                double *hi = H + i * n;
                const double hki = hk[i];
                for (int j = r; j <= i; j++) hi[j] -= hki * hk[j];
            }
        }
        return 0;
    }
    for (int k = n - 1; k >= 0; k--) {
        double d = H[k * n + k];
        if (!(d > tol) || !isfinite(d)) return -1;
        d = sqrt(d);
        H[k * n + k] = d;
        for (int i = robot_joints[k].parent; i >= 0; i = robot_joints[i].parent) H[k * n + i] /= d;
        for (int i = robot_joints[k].parent; i >= 0; i = robot_joints[i].parent)
            for (int j = i; j >= 0; j = robot_joints[j].parent) H[i * n + j] -= H[k * n + i] * H[k * n + j];
    }
    return 0;
}

/* solve L^T L x = b in place (L from tree_ltl) */
static void tree_ltl_solve(int n, const double *L, double *x) {
    int root[NQ];
    if (n <= NQ && tree_is_chains(n, root)) {
        for (int k = n - 1; k >= 0; k--) {
            const double *lk = L + k * n;
            const double xk = (x[k] /= lk[k]);
            for (int i = root[k]; i < k; i++) x[i] -= lk[i] * xk;
        }
        for (int k = 0; k < n; k++) {
            const double *lk = L + k * n;
            double acc = x[k];
            for (int i = k - 1; i >= root[k]; i--) acc -= lk[i] * x[i]; /* same order as the walk */
            x[k] = acc / lk[k];
        }
        return;
    }
    for (int k = n - 1; k >= 0; k--) {
        x[k] /= L[k * n + k];
        for (int i = robot_joints[k].parent; i >= 0; i = robot_joints[i].parent) x[i] -= L[k * n + i] * x[k];
    }
    for (int k = 0; k < n; k++) {
        double acc = x[k];
        for (int i = robot_joints[k].parent; i >= 0; i = robot_joints[i].parent) acc -= L[k * n + i] * x[i];
        x[k] = acc / L[k * n + k];
    }
}

/* G^T G in closed form: per contact [[I, -S], [S, -S S (+ I for hands)]], S = skew(r_i) */
static void grasp_gram(int rigid, int nc, const double *r, double *A) {
    memset(A, 0, 36 * sizeof(double));
    for (int i = 0; i < nc; i++) {
        const double *ri = r + 3 * i;
        double S[9], rr = dot3(ri, ri);
        skew(ri, S);
        for (int a = 0; a < 3; a++) {
            A[6 * a + a] += 1.0;
            A[6 * (3 + a) + 3 + a] += rr + (rigid ? 1.0 : 0.0);
            for (int b = 0; b < 3; b++) {
                A[6 * a + 3 + b] -= S[3 * a + b];
                A[6 * (3 + a) + b] += S[3 * a + b];
                A[6 * (3 + a) + 3 + b] -= ri[a] * ri[b];
            }
        }
    }
}

/* ---- fast path: J_hat of full row rank, well conditioned ------------------------------ */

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

/* warm: NULL, or last step's {lambda_min, lambda_max} of a nearby matrix (Laguerre then
 * starts just outside them if that is still outside the spectrum, else cold) */
static void sym_extremes(int m, const double *C, double *lmax, double *lmin, const double *warm) {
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

/* qdd = z + J^+ (b - J z) with J^+ = J^T (J J^T)^-1, the exact pseudoinverse and the exact
 * projector N = I - J^+ J for a J_hat of full row rank.  Used only when sigma_min >=
 * LAW_GRAM_MARGIN pinv_sigma_min (no damping would apply) and sigma_min >= LAW_GRAM_RCOND
 * sigma_max (the squared condition of J J^T stays harmless); returns -1 otherwise. */
static int gram_solve(int m, int n, LawWork *w, double sigma_min, double *qdd, double *smax, double *smin) {
    double C[NX * NX], L[NX * NX], t[NX];
    if (m > n || m < 1) return -1;
    for (int i = 0; i < m; i++) {
        const double *ji = w->Jhat + (size_t)i * n;
        for (int j = 0; j <= i; j++) {
            const double *jj = w->Jhat + (size_t)j * n;
            int lo = w->jhat_lo[i] > w->jhat_lo[j] ? w->jhat_lo[i] : w->jhat_lo[j];
            int hi = w->jhat_hi[i] < w->jhat_hi[j] ? w->jhat_hi[i] : w->jhat_hi[j];
            double acc = 0.0;
            for (int k = lo; k < hi; k++) acc += ji[k] * jj[k];
            C[i * m + j] = C[j * m + i] = acc;
        }
    }
    memcpy(L, C, (size_t)m * m * sizeof(double));
    if (la_cholesky(m, L) != 0) return -1;
    double lmax, lmin;
    double warm[2] = {w->gram_lmin, w->gram_lmax};
    sym_extremes(m, C, &lmax, &lmin, w->gram_rows == m ? warm : NULL);
    w->gram_rows = 0;
    if (!(lmin > 0.0) || !(lmax > 0.0) || !isfinite(lmax)) return -1;
    w->gram_lmin = lmin;
    w->gram_lmax = lmax;
    w->gram_rows = m;
    *smax = sqrt(lmax);
    *smin = sqrt(lmin);
    if (*smin < LAW_GRAM_MARGIN * sigma_min || *smin < LAW_GRAM_RCOND * *smax) return -1;
    for (int i = 0; i < m; i++) {
        const double *ji = w->Jhat + (size_t)i * n;
        double acc = 0.0;
        for (int k = w->jhat_lo[i]; k < w->jhat_hi[i]; k++) acc += ji[k] * w->qdd_ns[k];
        t[i] = w->bhat[i] - acc;
    }
    la_cholesky_solve(m, L, t);
    for (int j = 0; j < n; j++) qdd[j] = w->qdd_ns[j];
    for (int i = 0; i < m; i++) {
        const double *ji = w->Jhat + (size_t)i * n;
        for (int j = w->jhat_lo[i]; j < w->jhat_hi[i]; j++) qdd[j] += ji[j] * t[i];
    }
    return 0;
}

/* ---- the law ------------------------------------------------------------------------ */

static int all_finite(int n, const double *x) {
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

int law_step(const LawParams *P, const LawInput *in, LawWork *w, LawOutput *out) {
    const int rigid = ROBOT_RIGID_CONTACTS, cr = ROBOT_CROWS;
    int mask[6];
    int p = law_selection(P->task, P->task_mask, mask);
    if (p < 1) return LAW_ERR_TASK;

    /* object pose estimate, r_i */
    law_object_pose(rigid, NC, in->Rc, in->pc, in->offset_p, in->offset_R, w->R_O, w->p_O);
    for (int i = 0; i < NC; i++)
        for (int k = 0; k < 3; k++) w->r[i][k] = in->pc[3 * i + k] - w->p_O[k];
    law_grasp_matrix(rigid, NC, &w->r[0][0], w->G);

    /* y_dot = G^+ J q_dot = (G^T G)^-1 G^T x_dot   (19) */
    /* column span of each row of J (the contact Jacobians of a tree are zero outside the
     * contact's ancestors: for two arms, one arm's columns); products below skip the
     * zeros outside, which leaves every sum bitwise unchanged */
    int jlo[NX], jhi[NX];
    for (int k = 0; k < NX; k++) {
        const double *jk = in->J + (size_t)k * NQ;
        int lo = 0, hi = NQ;
        while (lo < NQ && jk[lo] == 0.0) lo++;
        while (hi > lo && jk[hi - 1] == 0.0) hi--;
        jlo[k] = lo;
        jhi[k] = hi;
    }
    double xd[NX], GtG[36], yd[6];
    for (int k = 0; k < NX; k++) {
        const double *jk = in->J + (size_t)k * NQ;
        double acc = 0.0;
        for (int j = jlo[k]; j < jhi[k]; j++) acc += jk[j] * in->qd[j];
        xd[k] = acc;
    }
    grasp_gram(rigid, NC, &w->r[0][0], GtG);
    la_matvec_t(NX, 6, w->G, xd, yd);
    if (la_cholesky(6, GtG) != 0) return LAW_ERR_GRASP;
    la_cholesky_solve(6, GtG, yd);
    memcpy(out->yd_est, yd, sizeof yd);

    /* pose output and error */
    memcpy(out->y_est, w->p_O, 3 * sizeof(double));
    law_R_to_euler_xyz(w->R_O, out->y_est + 3);
    {
        double Rref[9], Rerr[9];
        law_euler_xyz_to_R(in->y_ref + 3, Rref);
        mat3_mult(w->R_O, Rref, Rerr);
        for (int k = 0; k < 3; k++) out->dy[k] = w->p_O[k] - in->y_ref[k];
        law_rotvec(Rerr, out->dy + 3);
    }

    /* wrench estimate F = -G^T f - m g_hat   (18) */
    la_matvec_t(NX, 6, w->G, in->f, out->F_est);
    for (int k = 0; k < 6; k++) out->F_est[k] = -out->F_est[k];
    if (P->use_object_weight) {
        double rG[3], rxg[3];
        mat3_vec(w->R_O, P->object_com, rG);
        cross(rG, P->gravity, rxg);
        for (int k = 0; k < 3; k++) {
            out->F_est[k] -= P->object_mass * P->gravity[k];
            out->F_est[3 + k] -= P->object_mass * rxg[k];
        }
    }

    /* internal-force servo (15) and h */
    double arel[NC][3];
    memset(arel, 0, sizeof arel);
    {
        int pr = 0;
        for (int i = 0; i < NC; i++)
            for (int j = i + 1; j < NC; j++, pr++) {
                double u[3];
                for (int k = 0; k < 3; k++) u[k] = in->pc[3 * j + k] - in->pc[3 * i + k];
                double nu = sqrt(dot3(u, u));
                if (nu > 0.0)
                    for (int k = 0; k < 3; k++) u[k] /= nu;
                double fij = 0.0;
                for (int k = 0; k < 3; k++) fij += (in->f[cr * i + k] - in->f[cr * j + k]) * u[k];
                double e = in->f_int_ref[pr] - fij;
                double a = P->kP * e + P->kI * in->f_int_integral[pr];
                for (int k = 0; k < 3; k++) { arel[i][k] += a * u[k]; arel[j][k] -= a * u[k]; }
                out->f_int[pr] = fij;
                out->e_int[pr] = e;
            }
    }
    {
        const double *om = yd + 3;
        for (int i = 0; i < NC; i++) {
            double wr[3], wwr[3];
            cross(om, w->r[i], wr);
            cross(om, wr, wwr);
            for (int k = 0; k < 3; k++) w->h[cr * i + k] = wwr[k] + arel[i][k];
            if (rigid)
                for (int k = 0; k < 3; k++) w->h[cr * i + 3 + k] = 0.0; /* alpha_rel = 0 */
        }
    }

    /* y_dd* = Mo^-1 (F - F* - Bo y_dot - Ko dy)   (22) */
    {
        double rhs[6];
        const double *L = w->Mo_L;
        if (!w->Mo_ok || memcmp(w->Mo_key, P->Mo, sizeof w->Mo_key) != 0) {
            w->Mo_ok = 0;
            memcpy(w->Mo_L, P->Mo, sizeof w->Mo_L);
            if (la_cholesky(6, w->Mo_L) != 0) return LAW_ERR_MO;
            memcpy(w->Mo_key, P->Mo, sizeof w->Mo_key);
            w->Mo_ok = 1;
        }
        for (int a = 0; a < 6; a++) {
            double acc = out->F_est[a] - in->F_ref[a];
            for (int b = 0; b < 6; b++) acc -= P->Bo[6 * a + b] * yd[b] + P->Ko[6 * a + b] * out->dy[b];
            rhs[a] = acc;
        }
        la_cholesky_solve(6, L, rhs);
        memcpy(w->ydd_cmd, rhs, sizeof rhs);
    }

    /* E, J_hat, b_hat = E (G S+S y_dd* + h - J_dot q_dot)   (10), (21) */
    int rows = law_annihilator(rigid, NC, &w->r[0][0], w->G, mask, P->E_method, w->E, &out->E_explicit);
    if (rows < 1) return LAW_ERR_GRASP;
    {
        double ys[6], t[NX];
        for (int k = 0; k < 6; k++) ys[k] = mask[k] ? w->ydd_cmd[k] : 0.0;
        la_matvec(NX, 6, w->G, ys, t);
        for (int i = 0; i < NX; i++) t[i] += w->h[i] - in->Jdqd[i];
        la_matvec(rows, NX, w->E, t, w->bhat);
        /* J_hat = E J, skipping the zeros of E (the explicit forms are sparse) */
        memset(w->Jhat, 0, sizeof(double) * (size_t)rows * NQ);
        for (int i = 0; i < rows; i++) {
            double *ji = w->Jhat + (size_t)i * NQ;
            int lo = NQ, hi = 0;
            for (int k = 0; k < NX; k++) {
                double e = w->E[i * NX + k];
                if (e == 0.0 || jlo[k] >= jhi[k]) continue;
                const double *jk = in->J + (size_t)k * NQ;
                for (int j = jlo[k]; j < jhi[k]; j++) ji[j] += e * jk[j];
                if (jlo[k] < lo) lo = jlo[k];
                if (jhi[k] > hi) hi = jhi[k];
            }
            if (lo >= hi) lo = hi = 0;
            w->jhat_lo[i] = lo;
            w->jhat_hi[i] = hi;
        }
    }

    /* tau_f = -J^T f   (17);  qdd_ns* = Mj^-1 (tau_f - Bj qd - Kj (q - q_ref))   (22) */
    double tauf[NQ];
    for (int j = 0; j < NQ; j++) tauf[j] = 0.0;
    for (int k = 0; k < NX; k++) {
        const double *jk = in->J + (size_t)k * NQ;
        const double fk = in->f[k];
        if (fk == 0.0) continue;
        for (int j = jlo[k]; j < jhi[k]; j++) tauf[j] += jk[j] * fk;
    }
    for (int i = 0; i < NQ; i++) {
        tauf[i] = -tauf[i];
        w->qdd_ns[i] = tauf[i] - P->Bj[i] * in->qd[i] - P->Kj[i] * (in->q[i] - in->q_ref[i]);
    }
    if (P->Mj_mode == 1) {
        for (int i = 0; i < NQ; i++) w->qdd_ns[i] /= P->Mj_diag[i];
    } else {
        double L[NQ * NQ];
        memcpy(L, in->M, sizeof L);
        int rc = tree_ltl(NQ, L);
        if (rc == -2) { /* joints not numbered parents-first: dense Cholesky */
            memcpy(L, in->M, sizeof L);
            if (la_cholesky(NQ, L) != 0) return LAW_ERR_M;
            la_cholesky_solve(NQ, L, w->qdd_ns);
        } else if (rc != 0) {
            return LAW_ERR_M;
        } else {
            tree_ltl_solve(NQ, L, w->qdd_ns);
        }
    }

    /* q_dd* = J_hat^+ b_hat + N q_dd_ns*   (21): Gram path when well conditioned, else SVD */
    double smax = 0.0, smin = 0.0;
    w->path = 0;
    if (gram_solve(rows, NQ, w, P->pinv_sigma_min, out->qdd_cmd, &smax, &smin) == 0) {
        w->path = 1;
        out->jhat_rank = rows;
    } else {
        int warm = (w->svd_rows == rows);
        if (warm && (++w->svd_count & 255) == 0) warm = 2; /* re-orthonormalise V now and then */
        w->svd_sweeps = law_svd_rows(rows, NQ, w->Jhat, w->Ut, w->s, w->V, warm);
        w->svd_rows = rows;
        out->jhat_rank = pinv_apply(rows, NQ, w->Ut, w->s, w->V, w->bhat, w->qdd_ns,
                                    P->pinv_sigma_min, P->pinv_lambda_max, out->qdd_cmd, out->tau, &smax, &smin);
        for (int i = 0; i < NQ; i++) out->qdd_cmd[i] += out->tau[i]; /* tau held N qdd_ns */
    }
    out->jhat_rows = rows;
    out->jhat_sigma_min = smin;
    out->jhat_cond = (smin > 0.0) ? smax / smin : INFINITY;

    /* tau = M qdd* + c - tau_f   (20), optional clipping */
    {
        /* M[i][j] != 0 only for i, j ancestor / descendant of each other (the tree sparsity
         * tree_ltl relies on too): row i lives in [first ancestor, last descendant] */
        int mlo[NQ], mhi[NQ], parents_first = 1;
        for (int i = 0; i < NQ; i++) {
            int pa = robot_joints[i].parent;
            if (pa >= i) parents_first = 0;
            mlo[i] = (pa >= 0 && pa < i) ? mlo[pa] : i; /* root of i's tree: its smallest index */
            mhi[i] = i + 1;
        }
        for (int i = NQ - 1; i >= 0; i--) {
            int pa = robot_joints[i].parent;
            if (pa >= 0 && pa < i && mhi[i] > mhi[pa]) mhi[pa] = mhi[i]; /* last descendant + 1 */
        }
        if (!parents_first)
            for (int i = 0; i < NQ; i++) { mlo[i] = 0; mhi[i] = NQ; }
        for (int i = 0; i < NQ; i++) {
            const double *mi = in->M + (size_t)i * NQ;
            double acc = 0.0;
            for (int j = mlo[i]; j < mhi[i]; j++) acc += mi[j] * out->qdd_cmd[j];
            out->tau[i] = acc;
        }
    }
    out->clipped = 0;
    for (int i = 0; i < NQ; i++) {
        out->tau[i] += in->c[i] - tauf[i];
        double lim = P->tau_max[i];
        if (lim > 0.0 && fabs(out->tau[i]) > lim) {
            out->tau[i] = out->tau[i] > 0.0 ? lim : -lim;
            out->clipped++;
        }
    }
    if (!all_finite(NQ, out->tau) || !all_finite(NQ, out->qdd_cmd) || !all_finite(6, out->yd_est) ||
        !all_finite(6, out->F_est) || !all_finite(6, out->dy))
        return LAW_ERR_NONFINITE;
    return LAW_OK;
}

/* ---- test helpers ------------------------------------------------------------------- */

int law_test_annihilator(int task, const int *task_mask, int method, const double *r,
                         double *E, double *G, int *is_explicit) {
    int mask[6];
    if (law_selection(task, task_mask, mask) < 1) return -1;
    law_grasp_matrix(ROBOT_RIGID_CONTACTS, NC, r, G);
    return law_annihilator(ROBOT_RIGID_CONTACTS, NC, r, G, mask, method, E, is_explicit);
}

int law_test_pinv(int m, int n, const double *A, const double *b, const double *z,
                  double sigma_min, double lambda_max, double *x, double *y, double *s) {
    double Ut[NQ * NX], V[NX * NX];
    if (m > NX || n > NQ || m < 1) return -1;
    law_svd_rows(m, n, A, Ut, s, V, 0);
    return pinv_apply(m, n, Ut, s, V, b, z, sigma_min, lambda_max, x, y, NULL, NULL);
}

int law_test_extremes(int m, const double *C, const double *warm, double *lmin, double *lmax) {
    if (m < 1 || m > NX) return -1;
    sym_extremes(m, C, lmax, lmin, warm);
    return 0;
}
