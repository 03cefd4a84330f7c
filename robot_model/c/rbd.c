/* The controller's own rigid-body model (see rbd.h).
 *
 * Formulation: everything in world coordinates.  Joints are numbered so that a parent
 * always precedes its children (robot_model/urdf.py guarantees parent < child), so
 * forward passes run i = 0..NQ-1 and backward passes i = NQ-1..0.
 *
 * Joint i's frame: T_i = T_parent * (R0, p0) * Rot(axis, q_i)   (revolute)
 *                  T_i = T_parent * (R0, p0) * Trans(axis q_i)   (prismatic)
 * Body i (everything rigidly attached to joint i's frame) has mass, COM and inertia about
 * the COM given in that frame.
 *
 * Velocities (world frame):  w_i = w_p + z_i qd_i (revolute),  v_i = velocity of the origin
 * p_i.  Accelerations for qdd = 0 (classical, i.e. second time derivative of a point):
 *   revolute:  ab_i = ab_p + w_p x z_i qd_i,
 *              lb_i = lb_p + ab_p x r + w_p x (w_p x r),            r = p_i - p_p
 *   prismatic: ab_i = ab_p,
 *              lb_i = lb_p + ab_p x r + w_p x (w_p x r) + 2 w_p x z_i qd_i.
 *
 * M by the composite-rigid-body algorithm with spatial inertias referred to the world
 * origin; c by Newton-Euler (qdd = 0, gravity as given) with moments about the world
 * origin.  No heap, no recursion. */
#include "rbd.h"

#include "mat3.h"

#include <math.h>
#include <string.h>

unsigned long rbd_data_size(void)
{
    return (unsigned long)sizeof(RbdData);
}

/* exact identity test (URDF origins without rotation give exactly 1.0 and 0.0) */
static inline int is_identity(const double R[9])
{
    return R[0] == 1.0 && R[4] == 1.0 && R[8] == 1.0 && R[1] == 0.0 && R[2] == 0.0 && R[3] == 0.0 &&
           R[5] == 0.0 && R[6] == 0.0 && R[7] == 0.0;
}

/* +k (k = 1, 2, 3) if the unit axis is exactly +e_k, -k if exactly -e_k, else 0 */
static inline int coordinate_axis(const double a[3])
{
    int k;
    if (a[1] == 0.0 && a[2] == 0.0) k = 0;
    else if (a[0] == 0.0 && a[2] == 0.0) k = 1;
    else if (a[0] == 0.0 && a[1] == 0.0) k = 2;
    else return 0;
    if (a[k] == 1.0) return k + 1;
    if (a[k] == -1.0) return -(k + 1);
    return 0;
}

/* body without mass and without rotational inertia (an intermediate link of a
 * multi-axis joint): contributes nothing to M and c */
static inline int massless(const RobotJoint *jt)
{
    int k;
    if (jt->mass != 0.0) return 0;
    for (k = 0; k < 9; ++k)
        if (jt->I[k] != 0.0) return 0;
    return 1;
}

/* ---- forward pass ---------------------------------------------------------------------- */

void rbd_forward(const double *q, const double *qd, RbdData *d)
{
    static const double I3[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const double zero3[3] = {0, 0, 0};
    int i;
    for (i = 0; i < ROBOT_NQ; ++i) {
        const RobotJoint *jt = &robot_joints[i];
        const int pa = jt->parent;
        const double *Rp = pa >= 0 ? d->R[pa] : I3;
        const double *pp = pa >= 0 ? d->p[pa] : zero3;
        const double *wp = pa >= 0 ? d->w[pa] : zero3;
        const double *vp = pa >= 0 ? d->v[pa] : zero3;
        const double *abp = pa >= 0 ? d->ab[pa] : zero3;
        const double *lbp = pa >= 0 ? d->lb[pa] : zero3;
        double RpR0[9], r[3], t[3], zq[3];
        const double qi = q[i], qdi = qd[i];
        int k;

        d->q[i] = qi;
        d->qd[i] = qdi;
        if (is_identity(jt->R0)) memcpy(RpR0, Rp, sizeof RpR0);
        else mat3_mul(Rp, jt->R0, RpR0);
        const int ax = coordinate_axis(jt->axis);
        /* joint origin on the parent's (p0 = 0 exactly): r = 0 and every product with r
         * below vanishes; skipped, which leaves the sums bitwise unchanged */
        const int at_parent = jt->p0[0] == 0.0 && jt->p0[1] == 0.0 && jt->p0[2] == 0.0;
        if (ax != 0) { /* world axis = +-column of RpR0 (exactly what the product gives) */
            const int a = ax > 0 ? ax - 1 : -ax - 1;
            for (k = 0; k < 3; ++k) d->z[i][k] = ax > 0 ? RpR0[3 * k + a] : -RpR0[3 * k + a];
        } else {
            mat3_vec(RpR0, jt->axis, d->z[i]); /* world axis: unchanged by the joint's own motion */
        }
        if (at_parent) r[0] = r[1] = r[2] = 0.0;
        else mat3_vec(Rp, jt->p0, r);
        if (jt->prismatic) {
            memcpy(d->R[i], RpR0, sizeof RpR0);
            for (k = 0; k < 3; ++k) r[k] += d->z[i][k] * qi;
        } else {
            if (ax != 0) {
                /* rotation about +-e_k: only the two other columns of RpR0 change */
                const int a = ax > 0 ? ax - 1 : -ax - 1;
                const int c1 = a == 2 ? 0 : a + 1, c2 = a == 0 ? 2 : a - 1; /* (a + 1) % 3, (a + 2) % 3 */
                const double sn = sin(qi), sq = ax > 0 ? sn : -sn, cq = cos(qi);
                double *Ri = d->R[i];
                for (k = 0; k < 3; ++k) {
                    const double x = RpR0[3 * k + c1], y = RpR0[3 * k + c2];
                    Ri[3 * k + a] = RpR0[3 * k + a];
                    Ri[3 * k + c1] = cq * x + sq * y;
                    Ri[3 * k + c2] = cq * y - sq * x;
                }
            } else {
                double Rq[9];
                mat3_axis_rotation(jt->axis, qi, Rq);
                mat3_mul(RpR0, Rq, d->R[i]);
            }
        }
        for (k = 0; k < 3; ++k) {
            d->p[i][k] = pp[k] + r[k];
            zq[k] = d->z[i][k] * qdi;
        }
        if (at_parent && !jt->prismatic) {
            /* revolute about an axis through the parent's origin: v, lb as the parent's */
            double wzq[3];
            vec3_cross(wp, zq, wzq);
            for (k = 0; k < 3; ++k) {
                d->w[i][k] = wp[k] + zq[k];
                d->v[i][k] = vp[k];
                d->ab[i][k] = abp[k] + wzq[k];
                d->lb[i][k] = lbp[k];
            }
        } else {
            /* velocities */
            vec3_cross(wp, r, t);
            if (jt->prismatic) {
                for (k = 0; k < 3; ++k) {
                    d->w[i][k] = wp[k];
                    d->v[i][k] = vp[k] + t[k] + zq[k];
                }
            } else {
                for (k = 0; k < 3; ++k) {
                    d->w[i][k] = wp[k] + zq[k];
                    d->v[i][k] = vp[k] + t[k];
                }
            }
            /* accelerations for qdd = 0 */
            {
                double a1[3], a2[3], wzq[3];
                vec3_cross(abp, r, a1);
                vec3_cross(wp, t, a2); /* w_p x (w_p x r) */
                vec3_cross(wp, zq, wzq);
                if (jt->prismatic) {
                    for (k = 0; k < 3; ++k) {
                        d->ab[i][k] = abp[k];
                        d->lb[i][k] = lbp[k] + a1[k] + a2[k] + 2.0 * wzq[k];
                    }
                } else {
                    for (k = 0; k < 3; ++k) {
                        d->ab[i][k] = abp[k] + wzq[k];
                        d->lb[i][k] = lbp[k] + a1[k] + a2[k];
                    }
                }
            }
        }
        /* body COM and inertia in world coordinates */
        if (massless(jt)) {
            for (k = 0; k < 3; ++k) {
                d->rc[i][k] = 0.0;
                d->com[i][k] = d->p[i][k];
            }
            memset(d->Iw[i], 0, sizeof d->Iw[i]);
        } else if (jt->I[1] == 0.0 && jt->I[2] == 0.0 && jt->I[3] == 0.0 && jt->I[5] == 0.0 && jt->I[6] == 0.0 &&
                   jt->I[7] == 0.0) {
            /* diagonal body inertia: Iw = sum_k I_kk R e_k (R e_k)^T */
            double rc[3];
            const double *Ri = d->R[i];
            const double I0 = jt->I[0], I1 = jt->I[4], I2 = jt->I[8];
            int a, b;
            mat3_vec(Ri, jt->com, rc);
            for (k = 0; k < 3; ++k) {
                d->rc[i][k] = rc[k];
                d->com[i][k] = d->p[i][k] + rc[k];
            }
            for (a = 0; a < 3; ++a) {
                const double t0 = I0 * Ri[3 * a], t1 = I1 * Ri[3 * a + 1], t2 = I2 * Ri[3 * a + 2];
                for (b = a; b < 3; ++b) {
                    const double v = t0 * Ri[3 * b] + t1 * Ri[3 * b + 1] + t2 * Ri[3 * b + 2];
                    d->Iw[i][3 * a + b] = v;
                    d->Iw[i][3 * b + a] = v;
                }
            }
        } else {
            double rc[3], tmp[9];
            const double *Ri = d->R[i];
            mat3_vec(Ri, jt->com, rc);
            for (k = 0; k < 3; ++k) {
                d->rc[i][k] = rc[k];
                d->com[i][k] = d->p[i][k] + rc[k];
            }
            /* Iw = R I R^T */
            mat3_mul(Ri, jt->I, tmp);
            {
                int a, b;
                for (a = 0; a < 3; ++a)
                    for (b = a; b < 3; ++b) {
                        const double v = tmp[3 * a] * Ri[3 * b] + tmp[3 * a + 1] * Ri[3 * b + 1] +
                                         tmp[3 * a + 2] * Ri[3 * b + 2];
                        d->Iw[i][3 * a + b] = v;
                        d->Iw[i][3 * b + a] = v;
                    }
            }
        }
    }
}

/* ---- contacts -------------------------------------------------------------------------- */

static int contact_ok(int c)
{
    return c >= 0 && c < ROBOT_NC;
}

void rbd_contact_pose(const RbdData *d, int c, double R[9], double p[3])
{
    const RobotContact *ct;
    const double *Rb;
    double r[3];
    int k;
    if (!contact_ok(c)) {
        static const double I3[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        memcpy(R, I3, sizeof I3);
        p[0] = p[1] = p[2] = 0.0;
        return;
    }
    ct = &robot_contacts[c];
    Rb = d->R[ct->parent];
    mat3_mul(Rb, ct->R, R);
    mat3_vec(Rb, ct->p, r);
    for (k = 0; k < 3; ++k) p[k] = d->p[ct->parent][k] + r[k];
}

void rbd_contact_jacobian(const RbdData *d, int c, double *J)
{
    const int rows = ROBOT_CROWS;
    double pc[3], r[3];
    int j, k;
    memset(J, 0, sizeof(double) * (size_t)rows * ROBOT_NQ);
    if (!contact_ok(c)) return;
    {
        const RobotContact *ct = &robot_contacts[c];
        mat3_vec(d->R[ct->parent], ct->p, r);
        for (k = 0; k < 3; ++k) pc[k] = d->p[ct->parent][k] + r[k];
        for (j = ct->parent; j >= 0; j = robot_joints[j].parent) {
            const double *z = d->z[j];
            if (robot_joints[j].prismatic) {
                for (k = 0; k < 3; ++k) J[k * ROBOT_NQ + j] = z[k];
            } else {
                double dpos[3], lin[3];
                for (k = 0; k < 3; ++k) dpos[k] = pc[k] - d->p[j][k];
                vec3_cross(z, dpos, lin);
                for (k = 0; k < 3; ++k) J[k * ROBOT_NQ + j] = lin[k];
                if (rows == 6)
                    for (k = 0; k < 3; ++k) J[(3 + k) * ROBOT_NQ + j] = z[k];
            }
        }
    }
}

void rbd_contact_jdot_qd(const RbdData *d, int c, double *out)
{
    int k;
    for (k = 0; k < ROBOT_CROWS; ++k) out[k] = 0.0;
    if (!contact_ok(c)) return;
    {
        const RobotContact *ct = &robot_contacts[c];
        const int b = ct->parent;
        double r[3], t[3], a1[3], a2[3];
        mat3_vec(d->R[b], ct->p, r);
        vec3_cross(d->w[b], r, t);
        vec3_cross(d->ab[b], r, a1);
        vec3_cross(d->w[b], t, a2);
        for (k = 0; k < 3; ++k) out[k] = d->lb[b][k] + a1[k] + a2[k];
        if (ROBOT_CROWS == 6)
            for (k = 0; k < 3; ++k) out[3 + k] = d->ab[b][k];
    }
}

/* ---- dynamics -------------------------------------------------------------------------- */

/* Spatial inertia referred to the world origin O:
 *   m, h = m c (first moment), Io = Ic - m [c]x [c]x  (rotational inertia about O).
 * For a motion (w, vO) (vO: velocity of the body point at O) the momentum is
 *   linear  m vO + w x h,   angular (about O)  Io w + h x vO. */
typedef struct {
    double m;
    double h[3];
    double Io[9];
} SpInertia;

void rbd_mass_matrix(const RbdData *d, double *M)
{
    SpInertia C[ROBOT_NQ];
    int empty[ROBOT_NQ];      /* composite inertia of subtree i is exactly zero        */
    double vz[ROBOT_NQ][3];   /* p_i x z_i: velocity at O of a unit rotation about axis i */
    int i, j, k;
    /* body inertias about O */
    for (i = 0; i < ROBOT_NQ; ++i) {
        const double m = robot_joints[i].mass;
        const double *c = d->com[i];
        const double *Ic = d->Iw[i];
        SpInertia *s = &C[i];
        if (!robot_joints[i].prismatic) vec3_cross(d->p[i], d->z[i], vz[i]);
        if (massless(&robot_joints[i])) {
            memset(s, 0, sizeof *s);
            empty[i] = 1;
            continue;
        }
        empty[i] = 0;
        {
            const double cc = vec3_dot(c, c);
            s->m = m;
            for (k = 0; k < 3; ++k) s->h[k] = m * c[k];
            /* -[c]x[c]x = |c|^2 I - c c^T */
            s->Io[0] = Ic[0] + m * (cc - c[0] * c[0]);
            s->Io[4] = Ic[4] + m * (cc - c[1] * c[1]);
            s->Io[8] = Ic[8] + m * (cc - c[2] * c[2]);
            s->Io[1] = s->Io[3] = Ic[1] - m * c[0] * c[1];
            s->Io[2] = s->Io[6] = Ic[2] - m * c[0] * c[2];
            s->Io[5] = s->Io[7] = Ic[5] - m * c[1] * c[2];
        }
    }
    /* composite inertias: add each subtree into its parent */
    for (i = ROBOT_NQ - 1; i >= 0; --i) {
        const int pa = robot_joints[i].parent;
        if (pa >= 0 && !empty[i]) {
            empty[pa] = 0;
            C[pa].m += C[i].m;
            for (k = 0; k < 3; ++k) C[pa].h[k] += C[i].h[k];
            for (k = 0; k < 9; ++k) C[pa].Io[k] += C[i].Io[k];
        }
    }
    memset(M, 0, sizeof(double) * ROBOT_NQ * ROBOT_NQ);
    for (i = 0; i < ROBOT_NQ; ++i) {
        /* motion subspace of joint i about O: (w, vO) */
        double w[3], vO[3], fl[3], fa[3], t[3];
        const SpInertia *s = &C[i];
        if (empty[i]) continue; /* zero force: column i of M is zero above the diagonal too */
        if (robot_joints[i].prismatic) {
            w[0] = w[1] = w[2] = 0.0;
            for (k = 0; k < 3; ++k) vO[k] = d->z[i][k];
        } else {
            for (k = 0; k < 3; ++k) {
                w[k] = d->z[i][k];
                vO[k] = vz[i][k]; /* velocity at O of a rotation about the axis through p_i */
            }
        }
        /* force of composite body i for that motion */
        vec3_cross(w, s->h, t);
        for (k = 0; k < 3; ++k) fl[k] = s->m * vO[k] + t[k];
        mat3_vec(s->Io, w, fa);
        vec3_cross(s->h, vO, t);
        for (k = 0; k < 3; ++k) fa[k] += t[k];
        /* project on the motion subspaces of i and its ancestors */
        for (j = i; j >= 0; j = robot_joints[j].parent) {
            double v;
            if (robot_joints[j].prismatic) v = vec3_dot(d->z[j], fl);
            else v = vec3_dot(d->z[j], fa) + vec3_dot(vz[j], fl);
            M[i * ROBOT_NQ + j] = v;
            M[j * ROBOT_NQ + i] = v;
        }
    }
}

void rbd_bias_forces(const RbdData *d, const double gravity[3], double *c)
{
    double F[ROBOT_NQ][3]; /* subtree force transmitted through joint i               */
    double N[ROBOT_NQ][3]; /* subtree moment about the world origin                   */
    int i, k;
    for (i = 0; i < ROBOT_NQ; ++i) {
        const double m = robot_joints[i].mass;
        const double *w = d->w[i];
        const double *rc = d->rc[i];
        double ac[3], t[3], t2[3], Iw_w[3], Ia[3], n[3];
        if (massless(&robot_joints[i])) {
            for (k = 0; k < 3; ++k) F[i][k] = N[i][k] = 0.0;
            continue;
        }
        /* COM acceleration (qdd = 0) */
        vec3_cross(d->ab[i], rc, t);
        vec3_cross(w, rc, t2);
        vec3_cross(w, t2, ac);
        for (k = 0; k < 3; ++k) {
            ac[k] += d->lb[i][k] + t[k];
            F[i][k] = m * (ac[k] - gravity[k]);
        }
        /* Euler: n_c = Ic ab + w x (Ic w), then moment about O: n_c + c x f */
        mat3_vec(d->Iw[i], w, Iw_w);
        mat3_vec(d->Iw[i], d->ab[i], Ia);
        vec3_cross(w, Iw_w, n);
        vec3_cross(d->com[i], F[i], t);
        for (k = 0; k < 3; ++k) N[i][k] = Ia[k] + n[k] + t[k];
    }
    for (i = ROBOT_NQ - 1; i >= 0; --i) {
        const int pa = robot_joints[i].parent;
        if (robot_joints[i].prismatic) {
            c[i] = vec3_dot(d->z[i], F[i]);
        } else {
            /* moment about p_i: N - p_i x F */
            double pxF[3], Ni[3];
            vec3_cross(d->p[i], F[i], pxF);
            for (k = 0; k < 3; ++k) Ni[k] = N[i][k] - pxF[k];
            c[i] = vec3_dot(d->z[i], Ni);
        }
        if (pa >= 0)
            for (k = 0; k < 3; ++k) {
                F[pa][k] += F[i][k];
                N[pa][k] += N[i][k];
            }
    }
}
