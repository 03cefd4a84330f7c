/* Test hooks: plain-array entry points into law.c's building blocks for the ctypes tests
 * (tests/law_test.py).  test_hooks.c is compiled only into the core library of the tests
 * (fmu_controller/build.py TEST_SOURCES), never into an FMU, and is not shipped in an
 * FMU's sources/. */
#ifndef TEST_HOOKS_H
#define TEST_HOOKS_H

/* E and G for contact vectors r (nc x 3); returns rows of E. */
int law_test_annihilator(int task, const int *task_mask, int method, const double *r,
                         double *E, double *G, int *is_explicit);
/* Regularised solve x = A^+ b (A m x n, m <= n, m <= ROBOT_NX, n <= ROBOT_NQ) plus the
 * projection y = N z; returns the numerical rank, writes s (m). */
int law_test_pinv(int m, int n, const double *A, const double *b, const double *z,
                  double sigma_min, double lambda_max, double *x, double *y, double *s);
/* Extreme eigenvalues of a symmetric PSD m x m matrix C (m <= ROBOT_NX) as the Gram path
 * computes them (Householder + Laguerre, bisection fallback), optionally warm-started from
 * warm = {lambda_min, lambda_max} of a nearby matrix (NULL: cold); returns 0, -1 for bad m. */
int law_test_extremes(int m, const double *C, const double *warm, double *lmin, double *lmax);

#endif
