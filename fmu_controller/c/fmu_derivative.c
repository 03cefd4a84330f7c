/* Directional derivatives of the controller FMU (fmi2GetDirectionalDerivative,
 * fmi3GetDirectionalDerivative): see fmu_common.h and law.h "Directional derivatives".
 *
 * What is differentiated: the Real outputs that the next doStep(t, h) would publish, as a
 * function of the Real inputs set before it, at the instance's present state (servo
 * integral, grasp offsets, SVD / eigenvalue warm starts).  tau does not depend on t or h.
 *
 * How: central differences of that map with Richardson extrapolation to sixth order
 * (steps s, s/2, s/4 with s = DD_REL_STEP * max(1, |u_j|) for input element u_j), each
 * evaluation on a scratch copy of the Model taken from the instance (model_evaluate), so
 * the instance itself is never touched.  The scratch is allocated with the instance; the
 * call does no heap use.  The law is written over double (C99, no operator overloading):
 * forward mode would need every arithmetic operation of law.c, rbd.c, linalg.c and the
 * iterative SVD / eigenvalue code rewritten, which is why this is the documented fallback
 * (measured accuracy in law.h and docs/stability.md).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_common.h"

#define DD_REL_STEP 1e-3 /* base step, relative to max(1, |u_j|) */
#define DD_LEVELS 3      /* steps s, s/2, s/4: Richardson to O(s^6) */

typedef struct {
    Model base;                       /* the instance's Model at the call, logger cleared */
    Model work;                       /* one perturbed evaluation                         */
    ModelVars plus[DD_LEVELS], minus[DD_LEVELS]; /* outputs at u_j +- s / 2^k             */
} DerivScratch;

int fmu_derivative_alloc(FmuInstance *inst) {
    inst->deriv = inst->alloc(1, sizeof(DerivScratch));
    return inst->deriv ? 0 : -1;
}

void fmu_derivative_free(FmuInstance *inst) {
    if (inst->deriv) inst->dealloc(inst->deriv);
    inst->deriv = NULL;
}

/* Table entry and element range of value reference vr if it is a Real of causality caus
 * (FMI 2: one element; FMI 3: the whole variable); logs and returns NULL otherwise. */
static const VarInfo *dd_resolve(FmuInstance *inst, const char *fn, FmuValueReference vr, VarCausality caus,
                                 const char *what, unsigned int *first, unsigned int *count) {
    unsigned int idx;
    const VarInfo *e = model_var_lookup(vr, &idx);
    if (!e || (inst->ver->array_vrs && idx != 0)) {
        FMU_LOG_ERROR(inst, "%s: unknown value reference %u", fn, vr);
        return NULL;
    }
    if (e->type != VT_REAL || e->causality != caus) {
        FMU_LOG_ERROR(inst, "%s: value reference %u (%s) is not a Real %s: derivatives are provided for the Real "
                      "outputs with respect to the Real inputs", fn, vr, e->name, what);
        return NULL;
    }
    *first = inst->ver->array_vrs ? 0 : idx;
    *count = inst->ver->array_vrs ? e->size : 1;
    return e;
}

static double *var_elem(ModelVars *v, const VarInfo *e, unsigned int j) {
    return (double *)((char *)v + e->offset) + j;
}

FmuStatus fmu_directional_derivative(FmuInstance *inst, const char *fn, const FmuValueReference unknown[],
                                     size_t nunknown, const FmuValueReference known[], size_t nknown,
                                     const double seed[], size_t nseed, double sens[], size_t nsens) {
    DerivScratch *S = (DerivScratch *)inst->deriv;
    size_t i, k, total;
    unsigned int first, count, j;
    if (!fmu_allowed(inst, fn, ST_STEP)) return FMU_ERROR;
    if ((nunknown > 0 && (!unknown || !sens)) || (nknown > 0 && (!known || !seed))) {
        FMU_LOG_ERROR(inst, "%s: NULL array argument", fn);
        return FMU_ERROR;
    }
    if (!S) {
        FMU_LOG_ERROR(inst, "%s: no derivative scratch (out of memory at instantiation)", fn);
        return FMU_ERROR;
    }
    /* validate everything first */
    for (i = 0, total = 0; i < nunknown; i++) {
        if (!dd_resolve(inst, fn, unknown[i], CAUS_OUTPUT, "output", &first, &count)) return FMU_ERROR;
        total += count;
    }
    if (total != nsens) {
        FMU_LOG_ERROR(inst, "%s: nSensitivity = %lu but the %lu unknowns have %lu elements", fn, (unsigned long)nsens,
                      (unsigned long)nunknown, (unsigned long)total);
        return FMU_ERROR;
    }
    for (i = 0, total = 0; i < nknown; i++) {
        if (!dd_resolve(inst, fn, known[i], CAUS_INPUT, "input", &first, &count)) return FMU_ERROR;
        total += count;
    }
    if (total != nseed) {
        FMU_LOG_ERROR(inst, "%s: nSeed = %lu but the %lu knowns have %lu elements", fn, (unsigned long)nseed,
                      (unsigned long)nknown, (unsigned long)total);
        return FMU_ERROR;
    }
    for (i = 0; i < nseed; i++)
        if (!isfinite(seed[i])) {
            FMU_LOG_ERROR(inst, "%s: seed[%lu] = %g is not finite", fn, (unsigned long)i, seed[i]);
            return FMU_ERROR;
        }
    S->base = inst->m;
    S->base.logger = NULL; /* perturbed evaluations are silent; failures are reported below */
    S->base.logger_env = NULL;
    for (k = 0; k < nsens; k++) sens[k] = 0.0;
    /* one column per known element with a non-zero seed */
    size_t s_at = 0;
    for (i = 0; i < nknown; i++) {
        const VarInfo *ek = dd_resolve(inst, fn, known[i], CAUS_INPUT, "input", &first, &count);
        if (!ek) return FMU_ERROR; /* validated above: cannot happen */
        for (j = first; j < first + count; j++, s_at++) {
            const double sj = seed[s_at];
            if (sj == 0.0) continue;
            const double x0 = *var_elem(&S->base.v, ek, j);
            const double step = DD_REL_STEP * (fabs(x0) > 1.0 ? fabs(x0) : 1.0);
            for (int lv = 0; lv < DD_LEVELS; lv++) {
                const double hl = step / (double)(1 << lv);
                for (int sg = 0; sg < 2; sg++) {
                    S->work = S->base;
                    *var_elem(&S->work.v, ek, j) = sg == 0 ? x0 + hl : x0 - hl;
                    if (model_evaluate(&S->work) != MODEL_OK) {
                        FMU_LOG_ERROR(inst, "%s: the control law fails at %s[%u] = %.17g (operating point %.17g %c %g): "
                                      "no derivative at this operating point", fn, ek->name, j + 1,
                                      *var_elem(&S->work.v, ek, j), x0, sg == 0 ? '+' : '-', hl);
                        return FMU_ERROR;
                    }
                    if (sg == 0) S->plus[lv] = S->work.v;
                    else S->minus[lv] = S->work.v;
                }
            }
            /* Richardson: T_l = (y(+s_l) - y(-s_l)) / (2 s_l), error c2 s^2 + c4 s^4 + ... */
            size_t o = 0;
            for (size_t u = 0; u < nunknown; u++) {
                unsigned int f2, c2, m;
                const VarInfo *eu = dd_resolve(inst, fn, unknown[u], CAUS_OUTPUT, "output", &f2, &c2);
                if (!eu) return FMU_ERROR;
                for (m = f2; m < f2 + c2; m++, o++) {
                    double T[DD_LEVELS];
                    for (int lv = 0; lv < DD_LEVELS; lv++)
                        T[lv] = (*var_elem(&S->plus[lv], eu, m) - *var_elem(&S->minus[lv], eu, m)) /
                                (2.0 * step / (double)(1 << lv));
                    const double r01 = (4.0 * T[1] - T[0]) / 3.0, r12 = (4.0 * T[2] - T[1]) / 3.0;
                    sens[o] += sj * (16.0 * r12 - r01) / 15.0;
                }
            }
        }
    }
    for (k = 0; k < nsens; k++)
        if (!isfinite(sens[k])) {
            FMU_LOG_ERROR(inst, "%s: sensitivity[%lu] is not finite (an output such as jhat_cond is infinite at this "
                          "operating point)", fn, (unsigned long)k);
            return FMU_ERROR;
        }
    return FMU_OK;
}
