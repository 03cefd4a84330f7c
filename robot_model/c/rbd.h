/* The controller's own rigid-body model of the robot (fixed-base kinematic tree).
 * Data comes from robot_data.h/.c, generated from the URDF by fmu_controller/codegen.py.
 * All quantities are in the world frame unless stated otherwise. */
#ifndef RBD_H
#define RBD_H

#include "robot_data.h"

/* Per-call data (Pinocchio style: the model is the const tables in robot_data.c). */
typedef struct {
    double R[ROBOT_NQ][9];  /* world rotation of each joint frame (row-major)          */
    double p[ROBOT_NQ][3];  /* world position of each joint frame origin               */
    double z[ROBOT_NQ][3];  /* world joint axis                                         */
    double w[ROBOT_NQ][3];  /* world angular velocity of each body                      */
    double v[ROBOT_NQ][3];  /* world linear velocity of each joint frame origin         */
    double ab[ROBOT_NQ][3]; /* angular acceleration of each body for qdd = 0            */
    double lb[ROBOT_NQ][3]; /* linear acceleration of each joint frame origin, qdd = 0  */
    double q[ROBOT_NQ], qd[ROBOT_NQ];
    /* added for the dynamics (filled by rbd_forward as well): */
    double rc[ROBOT_NQ][3];  /* world vector from joint frame origin to body COM        */
    double com[ROBOT_NQ][3]; /* world position of each body's COM                       */
    double Iw[ROBOT_NQ][9];  /* body rotational inertia about its COM, world axes       */
} RbdData;

/* sizeof(RbdData), for callers that hold the data through a foreign interface (tests). */
unsigned long rbd_data_size(void);
/* Forward kinematics and velocities (and qdd = 0 accelerations) for q, qd. */
void rbd_forward(const double *q, const double *qd, RbdData *d);
/* World pose of contact frame c (after rbd_forward). */
void rbd_contact_pose(const RbdData *d, int c, double R[9], double p[3]);
/* Contact Jacobian, ROBOT_CROWS x ROBOT_NQ row-major: rows 0-2 linear velocity of the
 * contact point, rows 3-5 (rigid contacts only) angular velocity. */
void rbd_contact_jacobian(const RbdData *d, int c, double *J);
/* J_dot * q_dot of contact c (classical acceleration of the contact point and angular
 * acceleration for qdd = 0), ROBOT_CROWS entries. */
void rbd_contact_jdot_qd(const RbdData *d, int c, double *out);
/* Joint-space inertia M(q), ROBOT_NQ x ROBOT_NQ row-major (composite rigid body). */
void rbd_mass_matrix(const RbdData *d, double *M);
/* Bias forces c(q, qd) = Coriolis + centrifugal + gravity (recursive Newton-Euler with
 * qdd = 0), gravity the world gravity vector. */
void rbd_bias_forces(const RbdData *d, const double gravity[3], double *c);

#endif
