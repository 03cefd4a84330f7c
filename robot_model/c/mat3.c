/* Rotations: xyz Euler angles and rotation vectors (see mat3.h). */
#include <math.h>

#include "mat3.h"

void mat3_euler_xyz_to_R(const double e[3], double R[9]) {
    double ca = cos(e[0]), sa = sin(e[0]), cb = cos(e[1]), sb = sin(e[1]), cc = cos(e[2]), sc = sin(e[2]);
    R[0] = cb * cc;                R[1] = -cb * sc;               R[2] = sb;
    R[3] = ca * sc + sa * sb * cc; R[4] = ca * cc - sa * sb * sc; R[5] = -sa * cb;
    R[6] = sa * sc - ca * sb * cc; R[7] = sa * cc + ca * sb * sc; R[8] = ca * cb;
}

void mat3_R_to_euler_xyz(const double R[9], double e[3]) {
    e[1] = atan2(R[2], sqrt(R[0] * R[0] + R[1] * R[1]));
    if (fabs(R[0]) + fabs(R[1]) < 1e-12) { /* gimbal lock: b = +-pi/2, put all in a */
        e[2] = 0.0;
        e[0] = atan2(R[7], R[4]);
    } else {
        e[0] = atan2(-R[5], R[8]);
        e[2] = atan2(-R[1], R[0]);
    }
}

void mat3_rotvec(const double R[9], double v[3]) {
    double w[3] = {0.5 * (R[7] - R[5]), 0.5 * (R[2] - R[6]), 0.5 * (R[3] - R[1])}; /* sin(t) a */
    double s = sqrt(vec3_dot(w, w));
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
    double n = sqrt(vec3_dot(a, a));
    if (n <= 0.0) { v[0] = v[1] = v[2] = 0.0; return; }
    if (vec3_dot(a, w) < 0.0) n = -n;
    for (int i = 0; i < 3; i++) v[i] = t * a[i] / n;
}

void mat3_rotvec_to_R(const double v[3], double R[9]) {
    double t = sqrt(vec3_dot(v, v));
    double a = (t > 1e-8) ? sin(t) / t : 1.0 - t * t / 6.0;
    double b = (t > 1e-8) ? (1.0 - cos(t)) / (t * t) : 0.5 - t * t / 24.0;
    double K[9], K2[9];
    mat3_skew(v, K);
    mat3_mul(K, K, K2);
    for (int i = 0; i < 9; i++) R[i] = a * K[i] + b * K2[i] + ((i % 4) == 0 ? 1.0 : 0.0);
}
