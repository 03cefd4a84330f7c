/* The plant's contact kernel (plant_exudyn/kernel.py loads it by ctypes), two entry points on
 * the ODE2 state vectors:
 *   plant_kernel_eval    per macro step: contact wrenches, deflection check and object pose;
 *   plant_kernel_extras  at record instants: object velocity and angular velocity, contact
 *                        deflections and relative velocities (Plant.measure_extras).
 * Both take their contact kinematics from contact_motion() below, so the per-step call does
 * no more work than before the extras existed.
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

/* The object node's state: position po, rotation Rn (node frame), COM velocity vo and
 * angular velocity wo, world frame (the node's velocity coordinates are v world, omega body). */
typedef struct {
    double po[3], vo[3], wo[3], Rn[9];
} ObjectState;

static void object_state(const double *x, const double *v, int io, const double *dpar, ObjectState *o)
{
    const double *refp = dpar, *refr = dpar + 3;
    double psi[3], wb[3];
    int k;
    for (k = 0; k < 3; ++k) {
        o->po[k] = refp[k] + x[io + k];
        psi[k] = refr[k] + x[io + 3 + k];
        o->vo[k] = v[io + k];
        wb[k] = v[io + 3 + k];
    }
    mat3_rotvec_to_R(psi, o->Rn);
    mat3_vec(o->Rn, wb, o->wo);
}

/* Contact c's relative motion, world frame: dx = p1 - p0, dv = v1 - v0 of the contact points
 * (0 robot side, 1 object side), and for rigid contacts (KCROWS == 6) the marker rotations
 * A0, A1 and dw = w1 - w0.  The one place both entry points take it from. */
typedef struct {
    double dx[3], dv[3], A0[9], A1[9], dw[3];
} ContactMotion;

static void contact_motion(const RbdData *d, const ObjectState *o, const double *cpose, int c, ContactMotion *m)
{
    const RobotContact *ct = &robot_contacts[c];
    const int pa = ct->parent;
    const double *R1l = cpose + 12 * c, *p1l = cpose + 12 * c + 9;
    double p0[3], r0[3], v0[3], r1[3], p1[3], v1[3];
    int k;
    mat3_vec(d->R[pa], ct->p, r0);
    vec3_cross(d->w[pa], r0, v0);
    mat3_vec(o->Rn, p1l, r1);
    vec3_cross(o->wo, r1, v1);
    for (k = 0; k < 3; ++k) {
        p0[k] = d->p[pa][k] + r0[k];
        v0[k] += d->v[pa][k];
        p1[k] = o->po[k] + r1[k];
        v1[k] += o->vo[k];
        m->dx[k] = p1[k] - p0[k];
        m->dv[k] = v1[k] - v0[k];
    }
    if (KCROWS == 6) {
        mat3_mul(d->R[pa], ct->R, m->A0);
        mat3_mul(o->Rn, R1l, m->A1);
        for (k = 0; k < 3; ++k) m->dw[k] = o->wo[k] - d->w[pa][k];
    }
}

/* returns 0; -1 if ROBOT_NC == 0 (nothing to compute) */
int plant_kernel_eval(const double *x, const double *v, const int *ipar, const double *dpar, double *out)
{
    RbdData d;
    ObjectState o;
    const double *Roff = dpar + 6;
    const double *cpose = dpar + 15;
    const double *cpar = dpar + 15 + 12 * ROBOT_NC;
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
    object_state(x, v, ipar[0], dpar, &o);
    memcpy(out + KNX, o.po, sizeof o.po);
    mat3_mul(o.Rn, Roff, out + KNX + 3);
    for (c = 0; c < ROBOT_NC; ++c) {
        const double kk = cpar[4 * c], dd = cpar[4 * c + 1];
        double *f = out + c * KCROWS;
        ContactMotion m;
        contact_motion(&d, &o, cpose, c, &m);
        if (kk != 0.0 || dd != 0.0 || (KCROWS == 6 && (cpar[4 * c + 2] != 0.0 || cpar[4 * c + 3] != 0.0))) {
            /* a contact with all parameters 0 (a broken contact) holds nothing: not checked */
            const double s = m.dx[0] * m.dx[0] + m.dx[1] * m.dx[1] + m.dx[2] * m.dx[2];
            if (s > dmax2 || s != s) dmax2 = s;
        }
        for (k = 0; k < 3; ++k) f[k] = -(kk * m.dx[k] + dd * m.dv[k]);
        if (KCROWS == 6) {
            const double kr = cpar[4 * c + 2], dr = cpar[4 * c + 3];
            double Rr[9], ang[3], tl[3];
            mat3_tmul(m.A0, m.A1, Rr);
            rot_xyz(Rr, ang);
            for (k = 0; k < 3; ++k) tl[k] = kr * ang[k];
            mat3_vec(m.A0, tl, ang);
            for (k = 0; k < 3; ++k) f[3 + k] = -(ang[k] + dr * m.dw[k]);
        }
    }
    out[KNX + 12] = dmax2;
    return 0;
}

/* The recorded extras (Plant.measure_extras), same inputs as plant_kernel_eval (the contact
 * parameters are not read).  Outputs, world frame: out[0 .. 2] object COM velocity,
 * out[3 .. 5] object angular velocity, out[6 .. 6+NX-1] contact deflections (per contact
 * dx = p1 - p0; hands also A0 log(A0^T A1), the rotation vector of the relative rotation in
 * world axes, mat3_rotvec: angle in [0, pi]), out[6+NX .. 6+2NX-1] relative velocities (per
 * contact v1 - v0; hands also w1 - w0).  Returns 0; -1 if ROBOT_NC == 0. */
int plant_kernel_extras(const double *x, const double *v, const int *ipar, const double *dpar, double *out)
{
    RbdData d;
    ObjectState o;
    const double *cpose = dpar + 15;
    double *dxo = out + 6, *dvo = out + 6 + KNX;
    int c, k;
    if (ROBOT_NC == 0) return -1;
    rbd_forward(x, v, &d);
    object_state(x, v, ipar[0], dpar, &o);
    memcpy(out, o.vo, sizeof o.vo);
    memcpy(out + 3, o.wo, sizeof o.wo);
    for (c = 0; c < ROBOT_NC; ++c) {
        double *dxc = dxo + c * KCROWS, *dvc = dvo + c * KCROWS;
        ContactMotion m;
        contact_motion(&d, &o, cpose, c, &m);
        memcpy(dxc, m.dx, sizeof m.dx);
        memcpy(dvc, m.dv, sizeof m.dv);
        if (KCROWS == 6) {
            double Rr[9], lg[3];
            mat3_tmul(m.A0, m.A1, Rr);
            mat3_rotvec(Rr, lg);
            mat3_vec(m.A0, lg, dxc + 3);
            for (k = 0; k < 3; ++k) dvc[3 + k] = m.dw[k];
        }
    }
    return 0;
}
