/* Tree-sparse factorisation of the joint-space inertia (see tree_ltl.h). */
#include <math.h>

#include "tree_ltl.h"

#define NQ ROBOT_NQ

void tree_info_init(TreeInfo *t) {
    const int n = NQ;
    /* chains: every joint's parent is the previous joint or none */
    t->chains = 1;
    for (int k = 0; k < n; k++) {
        int pa = robot_joints[k].parent;
        if (pa < 0) t->root[k] = k;
        else if (pa == k - 1) t->root[k] = t->root[k - 1];
        else { t->chains = 0; t->root[k] = 0; }
    }
    t->parents_first = 1;
    for (int i = 0; i < n; i++) {
        int pa = robot_joints[i].parent;
        if (pa >= i) t->parents_first = 0;
        t->lo[i] = (pa >= 0 && pa < i) ? t->lo[pa] : i; /* root of i's tree: its smallest index */
        t->hi[i] = i + 1;
    }
    for (int i = n - 1; i >= 0; i--) {
        int pa = robot_joints[i].parent;
        if (pa >= 0 && pa < i && t->hi[i] > t->hi[pa]) t->hi[pa] = t->hi[i]; /* last descendant + 1 */
    }
    if (!t->parents_first) {
        t->chains = 0;
        for (int i = 0; i < n; i++) { t->lo[i] = 0; t->hi[i] = n; }
    }
}

int tree_ltl(const TreeInfo *t, double *H) {
    const int n = NQ;
    double dmax = 0.0;
    if (!t->parents_first) return -2;
    for (int k = 0; k < n; k++)
        if (H[k * n + k] > dmax) dmax = H[k * n + k];
    double tol = 1e-14 * dmax;
    if (t->chains) {
        /* the same operations as below with the ancestor walks as index ranges (each
         * entry is updated once per k, so the order does not change any result) */
        for (int k = n - 1; k >= 0; k--) {
            double d = H[k * n + k];
            if (!(d > tol) || !isfinite(d)) return -1;
            d = sqrt(d);
            H[k * n + k] = d;
            double *hk = H + k * n;
            const int r = t->root[k];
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

void tree_ltl_solve(const TreeInfo *t, const double *L, double *x) {
    const int n = NQ;
    if (t->chains) {
        for (int k = n - 1; k >= 0; k--) {
            const double *lk = L + k * n;
            const double xk = (x[k] /= lk[k]);
            for (int i = t->root[k]; i < k; i++) x[i] -= lk[i] * xk;
        }
        for (int k = 0; k < n; k++) {
            const double *lk = L + k * n;
            double acc = x[k];
            for (int i = k - 1; i >= t->root[k]; i--) acc -= lk[i] * x[i]; /* same order as the walk */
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
