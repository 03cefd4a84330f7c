/* Test-only entry points into the law (see test_hooks.h).  Compiled into the core library
 * of the ctypes tests only (fmu_controller/build.py TEST_SOURCES), never into an FMU. */
#include <stddef.h>

#include "test_hooks.h"

#include "eig_extremes.h"
#include "law.h"

#define NX LAW_NX
#define NQ LAW_NQ
#define NC LAW_NC

int law_test_annihilator(int task, const int *task_mask, int method, const double *r,
                         double *E, double *G, int *is_explicit) {
    int mask[6];
    if (law_selection(task, task_mask, mask) < 1) return -1;
    law_grasp_matrix(ROBOT_RIGID_CONTACTS, NC, r, G);
    return law_annihilator(ROBOT_RIGID_CONTACTS, NC, r, G, mask, method, E, is_explicit);
}

int law_test_pinv(int m, int n, const double *A, const double *b, const double *z,
                  double sigma_min, double lambda_max, double *x, double *y, double *s) {
    double Ut[NQ * NX], V[NX * NX];
    if (m > NX || n > NQ || m < 1) return -1;
    law_svd_rows(m, n, A, Ut, s, V, 0);
    return law_pinv_apply(m, n, Ut, s, V, b, z, sigma_min, lambda_max, x, y, NULL, NULL);
}

int law_test_extremes(int m, const double *C, const double *warm, double *lmin, double *lmax) {
    if (m < 1 || m > NX) return -1;
    eig_sym_extremes(m, C, lmax, lmin, warm);
    return 0;
}
