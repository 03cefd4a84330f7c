/* Time fmi2DoStep of a controller FMU from C: dlopen the FMU's shared library, drive one
 * instance with smoothly varying inputs and time every call.
 *
 * usage: bench_dostep LIB GUID VR_Q VR_QD VR_F VR_TAU NX STEPS REPEATS q0_1 ... q0_nq
 * prints one line per repeat: "<median doStep ns> <median set+doStep+get ns>"
 * Build: cc -std=c99 -O2 -I<fmpy>/c-code bench_dostep.c -o bench_dostep -ldl -lm */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String cat, fmi2String msg, ...) {
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, cat, msg);
}

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define LOAD(T, name)                                                  \
    T *name = (T *)dlsym(lib, #name);                                  \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 1; }

int main(int argc, char **argv) {
    if (argc < 11) { fprintf(stderr, "usage: see source\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 1; }
    const char *guid = argv[2];
    unsigned vr_q = (unsigned)atoi(argv[3]), vr_qd = (unsigned)atoi(argv[4]), vr_f = (unsigned)atoi(argv[5]);
    unsigned vr_tau = (unsigned)atoi(argv[6]);
    int nx = atoi(argv[7]), steps = atoi(argv[8]), repeats = atoi(argv[9]);
    int nq = argc - 10, i, k, r;
    double *q0 = malloc(sizeof(double) * nq), *in = malloc(sizeof(double) * (2 * nq + nx));
    double *tau = malloc(sizeof(double) * nq), *t_step = malloc(sizeof(double) * steps), *t_io = malloc(sizeof(double) * steps);
    fmi2ValueReference *vr = malloc(sizeof(fmi2ValueReference) * (2 * nq + nx)), *vrt = malloc(sizeof(fmi2ValueReference) * nq);
    for (i = 0; i < nq; i++) q0[i] = atof(argv[10 + i]);
    for (i = 0; i < nq; i++) { vr[i] = vr_q + i; vr[nq + i] = vr_qd + i; vrt[i] = vr_tau + i; }
    for (i = 0; i < nx; i++) vr[2 * nq + i] = vr_f + i;

    LOAD(fmi2InstantiateTYPE, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2SetRealTYPE, fmi2SetReal)
    LOAD(fmi2GetRealTYPE, fmi2GetReal)
    LOAD(fmi2DoStepTYPE, fmi2DoStep)
    LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (r = 0; r < repeats; r++) {
        fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, guid, "", &cb, fmi2False, fmi2False);
        double t = 0.0, h = 0.0005;
        if (!c) return 1;
        fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c);
        fmi2SetReal(c, vr, nq, q0);
        if (fmi2ExitInitializationMode(c) > fmi2Warning) return 1;
        for (k = 0; k < steps; k++) {
            double ts = t, t0, t1, t2, t3;
            for (i = 0; i < nq; i++) {
                in[i] = q0[i] + 0.02 * sin(3.0 * ts + i + 1);
                in[nq + i] = 0.06 * cos(3.0 * ts + i + 1);
            }
            for (i = 0; i < nx; i++) in[2 * nq + i] = 2.0 * sin(2.0 * ts + i) + (i % 6 == 0 ? 5.0 : 0.0);
            t0 = now_ns();
            fmi2SetReal(c, vr, (size_t)(2 * nq + nx), in);
            t1 = now_ns();
            if (fmi2DoStep(c, t, h, fmi2True) > fmi2Warning) { fprintf(stderr, "doStep failed\n"); return 1; }
            t2 = now_ns();
            fmi2GetReal(c, vrt, (size_t)nq, tau);
            t3 = now_ns();
            t_step[k] = t2 - t1;
            t_io[k] = (t1 - t0) + (t2 - t1) + (t3 - t2);
            t += h;
        }
        qsort(t_step, (size_t)steps, sizeof(double), cmp);
        qsort(t_io, (size_t)steps, sizeof(double), cmp);
        printf("%.1f %.1f\n", t_step[steps / 2], t_io[steps / 2]);
        fmi2FreeInstance(c);
    }
    if (!isfinite(tau[0])) return 1;
    return 0;
}
