/* The joint-space inertia M over the kinematic tree of robot_data.h (robot_joints[].parent):
 * a factorisation M = L^T L without fill-in and the row spans of M.  Used by law.c for
 * Mj = M (eq. (22)) and tau = M q_dd* (eq. (20)).  Sizes n <= ROBOT_NQ; no heap. */
#ifndef TREE_LTL_H
#define TREE_LTL_H

/* In place M = L^T L (n x n row-major, n = ROBOT_NQ) without fill-in for a kinematic tree
 * whose joints are numbered parents first (Featherstone, Rigid Body Dynamics Algorithms,
 * sec. 6.5): L[k][i] != 0 only for i an ancestor of k.  For two 7-joint arms this is two
 * dense 7x7 problems instead of one 14x14; unbranched chains numbered consecutively take
 * a path with index ranges instead of ancestor walks (same operations, same results).
 * Returns 0, -1 if M is not (numerically) positive definite, -2 if the numbering is not
 * parents-first (the caller then uses the dense Cholesky). */
int tree_ltl(int n, double *H);
/* Solve L^T L x = b in place (x holds b on entry), L from tree_ltl. */
void tree_ltl_solve(int n, const double *L, double *x);
/* M[i][j] != 0 only for i, j ancestor / descendant of each other: row i of M lives in
 * columns [lo[i], hi[i]) = [first ancestor, last descendant + 1]; [0, n) for every row if
 * the joints are not numbered parents-first. */
void tree_row_spans(int n, int *lo, int *hi);

#endif
