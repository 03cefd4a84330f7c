/* Tree-sparse factorisation of the joint-space inertia (see tree_ltl.h). */
#include <math.h>

#include "robot_data.h"
#include "tree_ltl.h"

#define NQ ROBOT_NQ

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

int tree_ltl(int n, double *H) {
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

void tree_ltl_solve(int n, const double *L, double *x) {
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

void tree_row_spans(int n, int *lo, int *hi) {
    int parents_first = 1;
    for (int i = 0; i < n; i++) {
        int pa = robot_joints[i].parent;
        if (pa >= i) parents_first = 0;
        lo[i] = (pa >= 0 && pa < i) ? lo[pa] : i; /* root of i's tree: its smallest index */
        hi[i] = i + 1;
    }
    for (int i = n - 1; i >= 0; i--) {
        int pa = robot_joints[i].parent;
        if (pa >= 0 && pa < i && hi[i] > hi[pa]) hi[pa] = hi[i]; /* last descendant + 1 */
    }
    if (!parents_first)
        for (int i = 0; i < n; i++) { lo[i] = 0; hi[i] = n; }
}
