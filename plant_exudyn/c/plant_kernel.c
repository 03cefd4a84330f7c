/* The plant's per-step contact kernel: contact wrenches, deflection check and object pose
 * from the ODE2 state vectors, in one call (plant_exudyn/kernel.py loads it by ctypes).
 *
 * Kinematics of the arms: the robot's C rigid-body model (robot_model/c/rbd.c, the controller's too, on
 * the robot_data.c generated from the same URDF as Exudyn's kinematic tree).  The object is
 * a rigid body on a NodeRigidBodyRotVecLG: position p = ref_p + c_p, rotation
 * R = exp(ref_psi + c_psi), velocity coordinates (v world, omega body frame).
 *
 * Laws (those of the plant's Exudyn connectors, tests/plant_kernel_test.py checks them
 * against GetObjectOutput):
 *   hand (RigidBodySpringDamper, isotropic k, d, kr, dr):
 *     f = -(k (p1 - p0) + d (v1 - v0)),
 *     t = -(kr A0 rotxyz(A0^T A1) + dr (w1 - w0))      (xyz Tait-Bryan angles),
 *   fingertip (CartesianSpringDamper): f = -(k (p1 - p0) + d (v1 - v0)),
 * index 0 the robot-side marker, 1 the object-side marker; f, t act ON the object, world frame.
 *
 * Layout of the inputs (plant_exudyn/kernel.py packs them):
 *   ipar[0] = ODE2 index of the object node's first coordinate (the tree's are 0 .. NQ-1),
 *   ipar[1] = size of the ODE2 vectors x, v;
 *   dpar: ref_p(3) ref_psi(3) Roff(9) | per contact: R1(9) p1(3) (object-side marker in the
 *   node frame) | per contact: k d kr dr (read at every call: changing them is immediate).
 * Outputs: out[0 .. NX-1] f; out[NX .. NX+2] object position; out[NX+3 .. NX+11] object
 * rotation (row-major, node rotation times Roff); out[NX+12] largest squared distance of the
 * contact points of the contacts whose parameters are not all 0 (NaN if any is NaN); out[NX+13] the sum of all entries of x and v (not finite
 * if any is not: the plant's divergence check); out[NX+14] max |v_i| (NaN if any is NaN).
 * No heap, no static state: reentrant. */
#include "rbd.h"

#include "mat3.h"

#include <math.h>
#include <string.h>

#define KCROWS ROBOT_CROWS
#define KNX (ROBOT_NC * KCROWS)

int plant_kernel_nx(void) { return KNX; }
int plant_kernel_nq(void) { return ROBOT_NQ; }
int plant_kernel_nc(void) { return ROBOT_NC; }
int plant_kernel_rows(void) { return KCROWS; }

/* xyz Tait-Bryan angles of R = Rx Ry Rz (Exudyn's RotationMatrix2RotXYZ) */
static void rot_xyz(const double R[9], double a[3])
{
    const double c1 = sqrt(R[5] * R[5] + R[8] * R[8]);
    a[1] = atan2(R[2], c1);
    if (c1 > 1e-14) {
        a[0] = atan2(-R[5], R[8]);
        a[2] = atan2(-R[1], R[0]);
    } else {
        a[0] = 0.0;
        a[2] = atan2(R[3], R[4]);
    }
}

/* returns 0; -1 if ROBOT_NC == 0 (nothing to compute) */
int plant_kernel_eval(const double *x, const double *v, const int *ipar, const double *dpar, double *out)
{
    RbdData d;
    const int io = ipar[0];
    const double *refp = dpar, *refr = dpar + 3, *Roff = dpar + 6;
    const double *cpose = dpar + 15;
    const double *cpar = dpar + 15 + 12 * ROBOT_NC;
    double psi[3], Rn[9], po[3], vo[3], wo[3], wb[3];
    double dmax2 = 0.0;
    int c, k;
    if (ROBOT_NC == 0) return -1;
    {
        const int n = ipar[1];
        double sum = 0.0, vmax = 0.0;
        for (k = 0; k < n; ++k) {
            const double a = fabs(v[k]);
            sum += x[k] + v[k];
            if (a > vmax || a != a) vmax = a;
        }
        out[KNX + 13] = sum;
        out[KNX + 14] = vmax;
    }
    rbd_forward(x, v, &d);
    for (k = 0; k < 3; ++k) {
        po[k] = refp[k] + x[io + k];
        psi[k] = refr[k] + x[io + 3 + k];
        vo[k] = v[io + k];
        wb[k] = v[io + 3 + k];
    }
    mat3_rotvec_to_R(psi, Rn);
    mat3_vec(Rn, wb, wo);
    memcpy(out + KNX, po, sizeof po);
    mat3_mul(Rn, Roff, out + KNX + 3);
    for (c = 0; c < ROBOT_NC; ++c) {
        const RobotContact *ct = &robot_contacts[c];
        const int pa = ct->parent;
        const double *R1l = cpose + 12 * c, *p1l = cpose + 12 * c + 9;
        const double kk = cpar[4 * c], dd = cpar[4 * c + 1];
        double A0[9], p0[3], r0[3], v0[3], r1[3], p1[3], v1[3], dx[3], dv[3];
        double *f = out + c * KCROWS;
        mat3_vec(d.R[pa], ct->p, r0);
        vec3_cross(d.w[pa], r0, v0);
        mat3_vec(Rn, p1l, r1);
        vec3_cross(wo, r1, v1);
        for (k = 0; k < 3; ++k) {
            p0[k] = d.p[pa][k] + r0[k];
            v0[k] += d.v[pa][k];
            p1[k] = po[k] + r1[k];
            v1[k] += vo[k];
            dx[k] = p1[k] - p0[k];
            dv[k] = v1[k] - v0[k];
        }
        if (kk != 0.0 || dd != 0.0 || (KCROWS == 6 && (cpar[4 * c + 2] != 0.0 || cpar[4 * c + 3] != 0.0))) {
            /* a contact with all parameters 0 (a broken contact) holds nothing: not checked */
            const double s = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
            if (s > dmax2 || s != s) dmax2 = s;
        }
        for (k = 0; k < 3; ++k) f[k] = -(kk * dx[k] + dd * dv[k]);
        if (KCROWS == 6) {
            const double kr = cpar[4 * c + 2], dr = cpar[4 * c + 3];
            double A1[9], Rr[9], ang[3], tl[3], dw[3];
            mat3_mul(d.R[pa], ct->R, A0);
            mat3_mul(Rn, R1l, A1);
            mat3_tmul(A0, A1, Rr);
            for (k = 0; k < 3; ++k) dw[k] = wo[k] - d.w[pa][k];
            rot_xyz(Rr, ang);
            for (k = 0; k < 3; ++k) tl[k] = kr * ang[k];
            mat3_vec(A0, tl, ang);
            for (k = 0; k < 3; ++k) f[3 + k] = -(ang[k] + dr * dw[k]);
        }
    }
    out[KNX + 12] = dmax2;
    return 0;
}
