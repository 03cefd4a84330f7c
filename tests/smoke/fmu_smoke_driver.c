/* Smoke driver for the controller FMU binaries of every platform (tests/fmu_platforms_test.py).
 *
 * Loads an FMU's shared library (LoadLibrary on Windows, dlopen elsewhere), instantiates it
 * for co-simulation, sets input values in initialization mode, runs N doSteps of size H and
 * prints the requested outputs after every step, each value as %.17g and as its IEEE-754
 * bit pattern (16 hex digits) so that two platforms can be compared bit for bit.
 *
 *   fmu_smoke_driver VERSION LIBRARY TOKEN N H [-i VR BITS[,BITS...]]... [-o VR COUNT]...
 *
 * VERSION 2 or 3; TOKEN the GUID (FMI 2) / instantiationToken (FMI 3); an input value is
 * given as the 16 hex digits of its bit pattern (exact, independent of the C library's
 * strtod); "-i VR a,b,c" sets COUNT=3 values starting at value reference VR (FMI 3 array
 * variable) and "-o VR COUNT" reads COUNT values from VR.  For FMI 2 every scalar has its
 * own value reference, so the caller passes one -i / -o per scalar.
 *
 * Output: one line per step "step K t T" followed by one line per output value
 * "VR INDEX %.17g BITS".  Exit status 0 on success, 1 on an FMI error (named on stderr),
 * 2 for bad arguments.  Written for the tests; C99, no allocation after argument parsing.
 */
#if defined(_WIN32)
#define __USE_MINGW_ANSI_STDIO 1 /* C99 printf (%.17g) rather than the old msvcrt one */
#include <windows.h>
#else
#include <dlfcn.h>
#endif

#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAX_VALUES 4096
#define MAX_ITEMS 1024

typedef struct {
    unsigned int vr;
    size_t first; /* index of its first value in the value buffer */
    size_t count;
} item_t;

static item_t in_items[MAX_ITEMS], out_items[MAX_ITEMS];
static size_t n_in, n_out, n_in_values, n_out_values;
static double in_values[MAX_VALUES], out_values[MAX_VALUES];

static void *lib_handle;

static void *load_library(const char *path) {
#if defined(_WIN32)
    return (void *)LoadLibraryA(path);
#else
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
}

typedef void (*fn_t)(void);

static fn_t symbol(const char *name) {
    fn_t f;
#if defined(_WIN32)
    f = (fn_t)GetProcAddress((HMODULE)lib_handle, name);
#else
    void *p = dlsym(lib_handle, name);
    memcpy(&f, &p, sizeof f); /* ISO C has no object-to-function pointer cast */
#endif
    if (!f) {
        fprintf(stderr, "error: symbol %s not found in the library\n", name);
        exit(1);
    }
    return f;
}

static double from_bits(const char *hex) {
    char *end;
    uint64_t u = (uint64_t)strtoull(hex, &end, 16);
    double d;
    if (end == hex || (*end != '\0' && *end != ',')) {
        fprintf(stderr, "error: bad value bits '%s' (16 hex digits expected)\n", hex);
        exit(2);
    }
    memcpy(&d, &u, sizeof d);
    return d;
}

static uint64_t to_bits(double d) {
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    return u;
}

static void parse_input(const char *vr, const char *list) {
    const char *p = list;
    item_t *it;
    if (n_in == MAX_ITEMS) { fprintf(stderr, "error: too many inputs\n"); exit(2); }
    it = &in_items[n_in++];
    it->vr = (unsigned int)strtoul(vr, NULL, 10);
    it->first = n_in_values;
    it->count = 0;
    for (;;) {
        if (n_in_values == MAX_VALUES) { fprintf(stderr, "error: too many input values\n"); exit(2); }
        in_values[n_in_values++] = from_bits(p);
        it->count++;
        p = strchr(p, ',');
        if (!p) break;
        p++;
    }
}

static void parse_output(const char *vr, const char *count) {
    item_t *it;
    if (n_out == MAX_ITEMS) { fprintf(stderr, "error: too many outputs\n"); exit(2); }
    it = &out_items[n_out++];
    it->vr = (unsigned int)strtoul(vr, NULL, 10);
    it->first = n_out_values;
    it->count = (size_t)strtoul(count, NULL, 10);
    if (it->count == 0 || n_out_values + it->count > MAX_VALUES) {
        fprintf(stderr, "error: bad output count '%s'\n", count);
        exit(2);
    }
    n_out_values += it->count;
}

static void print_outputs(long step, double t) {
    size_t i, k;
    printf("step %ld t %.17g\n", step, t);
    for (i = 0; i < n_out; i++)
        for (k = 0; k < out_items[i].count; k++) {
            double v = out_values[out_items[i].first + k];
            printf("%u %u %.17g %016" PRIx64 "\n", out_items[i].vr, (unsigned int)k, v, to_bits(v));
        }
}

static void fmi2_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name ? name : "", (int)status, category ? category : "", message ? message : "");
}

static void fmi3_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category ? category : "", message ? message : "");
}

#define CHECK(call, what)                                                    \
    do {                                                                     \
        int s_ = (int)(call);                                                \
        if (s_ > 1) { /* worse than warning */                              \
            fprintf(stderr, "error: %s returned status %d\n", what, s_);    \
            return 1;                                                        \
        }                                                                    \
    } while (0)

static int run_fmi2(const char *token, long n, double h) {
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol("fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol("fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)symbol("fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = (fmi2ExitInitializationModeTYPE *)symbol("fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol("fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol("fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)symbol("fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol("fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)symbol("fmi2FreeInstance");
    fmi2CallbackFunctions cb;
    fmi2Component c;
    size_t i;
    long k;
    double t = 0.0;

    cb.logger = fmi2_logger;
    cb.allocateMemory = calloc;
    cb.freeMemory = free;
    cb.stepFinished = NULL;
    cb.componentEnvironment = NULL;
    c = instantiate("smoke", fmi2CoSimulation, token, "file:///nonexistent/resources", &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "error: fmi2Instantiate returned NULL\n"); return 1; }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    CHECK(enter(c), "fmi2EnterInitializationMode");
    for (i = 0; i < n_in; i++) {
        size_t j;
        for (j = 0; j < in_items[i].count; j++) {
            fmi2ValueReference vr = in_items[i].vr + (fmi2ValueReference)j;
            CHECK(set_real(c, &vr, 1, &in_values[in_items[i].first + j]), "fmi2SetReal");
        }
    }
    CHECK(exit_init(c), "fmi2ExitInitializationMode");
    for (k = 1; k <= n; k++) {
        CHECK(do_step(c, t, h, fmi2True), "fmi2DoStep");
        t += h;
        for (i = 0; i < n_out; i++) {
            size_t j;
            for (j = 0; j < out_items[i].count; j++) {
                fmi2ValueReference vr = out_items[i].vr + (fmi2ValueReference)j;
                CHECK(get_real(c, &vr, 1, &out_values[out_items[i].first + j]), "fmi2GetReal");
            }
        }
        print_outputs(k, t);
    }
    CHECK(terminate(c), "fmi2Terminate");
    free_instance(c);
    return 0;
}

static int run_fmi3(const char *token, long n, double h) {
    fmi3InstantiateCoSimulationTYPE *instantiate =
        (fmi3InstantiateCoSimulationTYPE *)symbol("fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)symbol("fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_init = (fmi3ExitInitializationModeTYPE *)symbol("fmi3ExitInitializationMode");
    fmi3SetFloat64TYPE *set_f64 = (fmi3SetFloat64TYPE *)symbol("fmi3SetFloat64");
    fmi3GetFloat64TYPE *get_f64 = (fmi3GetFloat64TYPE *)symbol("fmi3GetFloat64");
    fmi3DoStepTYPE *do_step = (fmi3DoStepTYPE *)symbol("fmi3DoStep");
    fmi3TerminateTYPE *terminate = (fmi3TerminateTYPE *)symbol("fmi3Terminate");
    fmi3FreeInstanceTYPE *free_instance = (fmi3FreeInstanceTYPE *)symbol("fmi3FreeInstance");
    fmi3Instance c;
    size_t i;
    long k;
    double t = 0.0;

    c = instantiate("smoke", token, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, fmi3_logger,
                    NULL);
    if (!c) { fprintf(stderr, "error: fmi3InstantiateCoSimulation returned NULL\n"); return 1; }
    CHECK(enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "fmi3EnterInitializationMode");
    for (i = 0; i < n_in; i++) {
        fmi3ValueReference vr = in_items[i].vr;
        CHECK(set_f64(c, &vr, 1, &in_values[in_items[i].first], in_items[i].count), "fmi3SetFloat64");
    }
    CHECK(exit_init(c), "fmi3ExitInitializationMode");
    for (k = 1; k <= n; k++) {
        fmi3Boolean event_needed, terminate_sim, early;
        fmi3Float64 last_t;
        CHECK(do_step(c, t, h, fmi3True, &event_needed, &terminate_sim, &early, &last_t), "fmi3DoStep");
        t += h;
        for (i = 0; i < n_out; i++) {
            fmi3ValueReference vr = out_items[i].vr;
            CHECK(get_f64(c, &vr, 1, &out_values[out_items[i].first], out_items[i].count), "fmi3GetFloat64");
        }
        print_outputs(k, t);
    }
    CHECK(terminate(c), "fmi3Terminate");
    free_instance(c);
    return 0;
}

int main(int argc, char **argv) {
    int version, a;
    long n;
    double h;
    if (argc < 6) {
        fprintf(stderr, "usage: %s VERSION LIBRARY TOKEN N H [-i VR BITS[,BITS...]]... [-o VR COUNT]...\n", argv[0]);
        return 2;
    }
    version = atoi(argv[1]);
    n = strtol(argv[4], NULL, 10);
    h = from_bits(argv[5]);
    if ((version != 2 && version != 3) || n < 1 || !(h > 0.0)) {
        fprintf(stderr, "error: VERSION must be 2 or 3, N >= 1 and H > 0\n");
        return 2;
    }
    for (a = 6; a < argc; a += 3) {
        if (a + 2 >= argc) { fprintf(stderr, "error: option %s needs two arguments\n", argv[a]); return 2; }
        if (strcmp(argv[a], "-i") == 0) parse_input(argv[a + 1], argv[a + 2]);
        else if (strcmp(argv[a], "-o") == 0) parse_output(argv[a + 1], argv[a + 2]);
        else { fprintf(stderr, "error: unknown option %s\n", argv[a]); return 2; }
    }
    lib_handle = load_library(argv[2]);
    if (!lib_handle) {
#if defined(_WIN32)
        fprintf(stderr, "error: cannot load %s (error %lu)\n", argv[2], (unsigned long)GetLastError());
#else
        fprintf(stderr, "error: cannot load %s: %s\n", argv[2], dlerror());
#endif
        return 1;
    }
    return version == 2 ? run_fmi2(argv[3], n, h) : run_fmi3(argv[3], n, h);
}
