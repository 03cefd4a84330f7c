/* 3-vectors, 3x3 matrices (row-major) and rotations: the one home of these helpers for
 * the controller's C code (rbd.c, law.c).
 *
 * The small products are static inline here (they sit in the inner loops of the forward
 * kinematics and the law); every one reads all of its inputs before it writes its output,
 * so an output may alias an input (except mat3_mul / mat3_tmul / mat3_mult with C == B).
 * The rotation maps between matrices, xyz Euler angles and rotation vectors are in mat3.c.
 * Conventions: DESIGN.md sec. 3 and docs/architecture.md ("Object frame"). */
#ifndef MAT3_H
#define MAT3_H

#include <math.h>

static inline double vec3_dot(const double a[3], const double b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* out = a x b */
static inline void vec3_cross(const double a[3], const double b[3], double out[3]) {
    const double x = a[1] * b[2] - a[2] * b[1];
    const double y = a[2] * b[0] - a[0] * b[2];
    const double z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

/* S = skew(a), S b = a x b */
static inline void mat3_skew(const double a[3], double S[9]) {
    S[0] = 0.0;   S[1] = -a[2]; S[2] = a[1];
    S[3] = a[2];  S[4] = 0.0;   S[5] = -a[0];
    S[6] = -a[1]; S[7] = a[0];  S[8] = 0.0;
}

/* C = A B */
static inline void mat3_mul(const double A[9], const double B[9], double C[9]) {
    for (int i = 0; i < 3; ++i) {
        const double a0 = A[3 * i], a1 = A[3 * i + 1], a2 = A[3 * i + 2];
        C[3 * i] = a0 * B[0] + a1 * B[3] + a2 * B[6];
        C[3 * i + 1] = a0 * B[1] + a1 * B[4] + a2 * B[7];
        C[3 * i + 2] = a0 * B[2] + a1 * B[5] + a2 * B[8];
    }
}

/* C = A^T B (C must not alias A or B) */
static inline void mat3_tmul(const double A[9], const double B[9], double C[9]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[i] * B[j] + A[3 + i] * B[3 + j] + A[6 + i] * B[6 + j];
}

/* C = A B^T (C must not alias A or B) */
static inline void mat3_mult(const double A[9], const double B[9], double C[9]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[3 * j] + A[3 * i + 1] * B[3 * j + 1] + A[3 * i + 2] * B[3 * j + 2];
}

/* y = A x */
static inline void mat3_vec(const double A[9], const double x[3], double y[3]) {
    const double y0 = A[0] * x[0] + A[1] * x[1] + A[2] * x[2];
    const double y1 = A[3] * x[0] + A[4] * x[1] + A[5] * x[2];
    const double y2 = A[6] * x[0] + A[7] * x[1] + A[8] * x[2];
    y[0] = y0;
    y[1] = y1;
    y[2] = y2;
}

/* y = A^T x */
static inline void mat3_tvec(const double A[9], const double x[3], double y[3]) {
    const double y0 = A[0] * x[0] + A[3] * x[1] + A[6] * x[2];
    const double y1 = A[1] * x[0] + A[4] * x[1] + A[7] * x[2];
    const double y2 = A[2] * x[0] + A[5] * x[1] + A[8] * x[2];
    y[0] = y0;
    y[1] = y1;
    y[2] = y2;
}

/* Rodrigues: rotation by angle q about the unit axis a */
static inline void mat3_axis_rotation(const double a[3], double q, double R[9]) {
    const double s = sin(q), c = cos(q), v = 1.0 - c;
    const double x = a[0], y = a[1], z = a[2];
    R[0] = c + v * x * x;
    R[1] = v * x * y - s * z;
    R[2] = v * x * z + s * y;
    R[3] = v * x * y + s * z;
    R[4] = c + v * y * y;
    R[5] = v * y * z - s * x;
    R[6] = v * x * z - s * y;
    R[7] = v * y * z + s * x;
    R[8] = c + v * z * z;
}

/* ---- rotations (mat3.c) ------------------------------------------------------------- */
void mat3_euler_xyz_to_R(const double e[3], double R[9]); /* R = Rx(a) Ry(b) Rz(c)       */
void mat3_R_to_euler_xyz(const double R[9], double e[3]);
void mat3_rotvec(const double R[9], double v[3]);         /* log map, angle in [0, pi]    */
void mat3_rotvec_to_R(const double v[3], double R[9]);    /* exp map                      */

#endif
