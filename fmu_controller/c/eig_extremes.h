/* Extreme eigenvalues of a symmetric positive semi-definite matrix: the test of the
 * Gram fast path of law.c, lambda_min / lambda_max of J_hat J_hat^T (law.h header comment).
 * Sizes up to ROBOT_NX (robot_data.h); no heap. */
#ifndef EIG_EXTREMES_H
#define EIG_EXTREMES_H

/* lambda_min, lambda_max of the symmetric m x m matrix C (m <= ROBOT_NX, row-major, only
 * the lower triangle is read): Householder tridiagonalisation (no eigenvectors), then
 * Laguerre iterations from outside the spectrum with a certified bracket, to 1e-12
 * relative; bisection on Sturm counts to 1e-10 relative as the fallback.
 * warm: NULL, or {lambda_min, lambda_max} of a nearby matrix (last step's): Laguerre then
 * starts just outside them if that is still outside the spectrum, else cold. */
void eig_sym_extremes(int m, const double *C, double *lmax, double *lmin, const double *warm);

#endif
