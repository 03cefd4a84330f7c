/* The joint-space inertia M over the kinematic tree of robot_data.h (robot_joints[].parent):
 * a factorisation M = L^T L without fill-in and the row spans of M.  Used by law.c for
 * Mj = M (eq. (22)) and tau = M q_dd* (eq. (20)).  Matrices are ROBOT_NQ x ROBOT_NQ,
 * row-major; no heap. */
#ifndef TREE_LTL_H
#define TREE_LTL_H

#include "robot_data.h"

/* What the factorisation needs to know about the tree; a function of robot_data.c only,
 * filled once by tree_info_init (law.c keeps it in LawWork). */
typedef struct {
    int parents_first;       /* every joint's parent has a smaller index                */
    int chains;              /* unbranched chains numbered consecutively (two arms)     */
    int root[ROBOT_NQ];      /* chains: first joint of k's chain (ancestors root .. k-1) */
    int lo[ROBOT_NQ], hi[ROBOT_NQ]; /* row k of M is zero outside columns [lo, hi)      */
} TreeInfo;

/* Fill t from robot_joints.  Row spans: M[i][j] != 0 only for i, j ancestor / descendant
 * of each other, so row i lives in [first ancestor, last descendant + 1]; [0, NQ) for
 * every row if the joints are not numbered parents-first. */
void tree_info_init(TreeInfo *t);
/* In place M = L^T L without fill-in for a kinematic tree whose joints are numbered
 * parents first (Featherstone, Rigid Body Dynamics Algorithms, sec. 6.5): L[k][i] != 0
 * only for i an ancestor of k.  For two 7-joint arms this is two dense 7x7 problems
 * instead of one 14x14; unbranched chains take a path with index ranges instead of
 * ancestor walks (same operations, same results).  Returns 0, -1 if M is not
 * (numerically) positive definite, -2 if the numbering is not parents-first (the caller
 * then uses the dense Cholesky). */
int tree_ltl(const TreeInfo *t, double *H);
/* Solve L^T L x = b in place (x holds b on entry), L from tree_ltl. */
void tree_ltl_solve(const TreeInfo *t, const double *L, double *x);

#endif
