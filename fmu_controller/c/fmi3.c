/* FMI 3.0 co-simulation wrapper of the controller core (model.h).
 *
 * Generic: every variable access goes through the generated value-reference table
 * (model_vars.h).  In FMI 3 an array variable has ONE value reference (the first
 * element's in the table) and get/set move all of its elements (nValues = total number
 * of elements over the value references).  Value reference 0 is the independent
 * variable time (get only).
 *
 * Same policies as fmi2.c: rejected calls (wrong state, unknown value reference, wrong
 * type, wrong nValues, non-finite Float64, output or fixed parameter after
 * initialization) return fmi3Error with a log message and change nothing; the instance
 * stays usable.  fmi3ExitInitializationMode with invalid parameters stays in
 * initialization mode.  Errors are always logged; other categories when debug logging is
 * on.  No event mode, no early return, no intermediate update.  No heap use in
 * fmi3DoStep.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_info.h"
#include "model.h"

#define INSTANCE_MAGIC 0x4F494333u /* "OIC3" */
#define STATE_MAGIC 0x53544133u    /* "STA3" */
#define SERIAL_VERSION 1u

typedef enum {
    ST_INSTANTIATED = 1,
    ST_INIT = 2,
    ST_STEP = 4,
    ST_TERMINATED = 8
} InstState;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED)

enum { CAT_ERROR, CAT_WARNING, CAT_EVENTS, CAT_ALL, N_CAT };
static const char *const cat_names[N_CAT] = {"logStatusError", "logStatusWarning", "logEvents", "logAll"};

typedef struct {
    unsigned int magic;
    Model m;
    double time;
    int state;
    int cat_on[N_CAT];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char *name;
} Instance;

typedef struct {
    unsigned int magic;
    Model m; /* logger pointers cleared */
    double time;
    int state;
} SavedState;

typedef struct {
    char magic[8];
    unsigned int version;
    unsigned int state;
    unsigned long payload_size;
    unsigned long checksum;
    double time;
    char guid[64];
} SerialHeader;

/* ------------------------------------------------------------------ logging ---- */

static int cat_index(const char *category) {
    int i;
    for (i = 0; i < N_CAT; i++)
        if (category && strcmp(category, cat_names[i]) == 0) return i;
    return CAT_ALL;
}

static void emit(Instance *inst, fmi3Status status, int cat, const char *msg) {
    if (!inst->log) return;
    if (cat != CAT_ERROR && !inst->cat_on[cat]) return;
    inst->log(inst->env, status, cat_names[cat], msg);
}

static void logf_(Instance *inst, fmi3Status status, int cat, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    if (!inst->log || (cat != CAT_ERROR && !inst->cat_on[cat])) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(inst, status, cat, buf);
}

#define LOG_ERROR(inst, ...) logf_((inst), fmi3Error, CAT_ERROR, __VA_ARGS__)

static void model_logger(void *env, ModelStatus status, const char *category, const char *message) {
    Instance *inst = (Instance *)env;
    fmi3Status s = status == MODEL_OK ? fmi3OK : status == MODEL_WARNING ? fmi3Warning : fmi3Error;
    int cat = cat_index(category);
    if (s == fmi3Error) cat = CAT_ERROR;
    emit(inst, s, cat, message);
}

static void attach_logger(Instance *inst) {
    inst->m.logger = model_logger;
    inst->m.logger_env = inst;
}

/* ------------------------------------------------------------ state checks ---- */

static const char *state_name(int s) {
    switch (s) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "Initialization Mode";
    case ST_STEP: return "Step Mode";
    case ST_TERMINATED: return "Terminated";
    default: return "unknown";
    }
}

static Instance *as_instance(fmi3Instance c) {
    Instance *inst = (Instance *)c;
    if (!inst || inst->magic != INSTANCE_MAGIC) return NULL;
    return inst;
}

static int allowed(Instance *inst, const char *fn, int mask) {
    if (inst->state & mask) return 1;
    LOG_ERROR(inst, "%s must not be called in state '%s'", fn, state_name(inst->state));
    return 0;
}

#define BEGIN(fn, mask)                                  \
    Instance *inst = as_instance(instance);              \
    if (!inst) return fmi3Error;                         \
    if (!allowed(inst, fn, mask)) return fmi3Error

#define BEGIN_ANY()                                      \
    Instance *inst = as_instance(instance);              \
    if (!inst) return fmi3Error

#define NOT_SUPPORTED(fn, why)                           \
    do {                                                 \
        LOG_ERROR(inst, "%s is not supported: %s", fn, why); \
        return fmi3Error;                                \
    } while (0)

/* ------------------------------------------------------------------ common ---- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[]) {
    size_t i;
    int k, on[N_CAT] = {0, 0, 0, 0};
    BEGIN("fmi3SetDebugLogging", ST_ANY);
    /* nCategories = 0: all categories on/off.  Otherwise loggingOn enables only the
     * listed categories, and loggingOff disables the listed ones and keeps the others. */
    if (nCategories == 0) {
        for (k = 0; k < N_CAT; k++) on[k] = loggingOn ? 1 : 0;
    } else {
        if (!loggingOn) memcpy(on, inst->cat_on, sizeof on);
        if (!categories) {
            LOG_ERROR(inst, "fmi3SetDebugLogging: categories is NULL but nCategories = %lu", (unsigned long)nCategories);
            return fmi3Error;
        }
        for (i = 0; i < nCategories; i++) {
            for (k = 0; k < N_CAT; k++)
                if (categories[i] && strcmp(categories[i], cat_names[k]) == 0) break;
            if (k == N_CAT) {
                LOG_ERROR(inst, "fmi3SetDebugLogging: unknown log category '%s' (use logStatusError, logStatusWarning, logEvents, logAll)",
                          categories[i] ? categories[i] : "(null)");
                return fmi3Error;
            }
            on[k] = loggingOn ? 1 : 0;
        }
    }
    memcpy(inst->cat_on, on, sizeof on);
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                          fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", MODEL_IDENTIFIER " supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", MODEL_IDENTIFIER " supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                         fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *inst;
    size_t n;
    int k;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (!instanceName) instanceName = "";
#define EARLY_ERROR(...)                                                               \
    do {                                                                               \
        char b_[512];                                                                  \
        snprintf(b_, sizeof b_, __VA_ARGS__);                                          \
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", b_); \
        return NULL;                                                                   \
    } while (0)
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0)
        EARLY_ERROR("fmi3InstantiateCoSimulation: instantiationToken %s does not match the binary's %s "
                    "(modelDescription.xml and binary differ)", instantiationToken ? instantiationToken : "(null)", MODEL_GUID);
    if (eventModeUsed) EARLY_ERROR("fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode = false)");
    if (nRequiredIntermediateVariables > 0)
        EARLY_ERROR("fmi3InstantiateCoSimulation: intermediate update is not provided (providesIntermediateUpdate = false)");
    inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) EARLY_ERROR("fmi3InstantiateCoSimulation: out of memory");
    n = strlen(instanceName) + 1;
    inst->name = (char *)malloc(n);
    if (!inst->name) {
        free(inst);
        EARLY_ERROR("fmi3InstantiateCoSimulation: out of memory");
    }
#undef EARLY_ERROR
    memcpy(inst->name, instanceName, n);
    inst->env = instanceEnvironment;
    inst->log = logMessage;
    inst->magic = INSTANCE_MAGIC;
    for (k = 0; k < N_CAT; k++) inst->cat_on[k] = loggingOn ? 1 : 0;
    model_reset(&inst->m);
    attach_logger(inst);
    inst->time = 0.0;
    inst->state = ST_INSTANTIATED;
    logf_(inst, fmi3OK, CAT_EVENTS, "fmi3InstantiateCoSimulation: %s instantiated", MODEL_IDENTIFIER);
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *inst = as_instance(instance);
    if (!inst) return;
    inst->magic = 0;
    free(inst->name);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN("fmi3EnterInitializationMode", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        LOG_ERROR(inst, "fmi3EnterInitializationMode: invalid startTime %g / stopTime %g", startTime, stopTime);
        return fmi3Error;
    }
    inst->time = startTime;
    inst->m.time = startTime;
    inst->state = ST_INIT;
    logf_(inst, fmi3OK, CAT_EVENTS, "entered Initialization Mode at t = %g", startTime);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ModelStatus s;
    BEGIN("fmi3ExitInitializationMode", ST_INIT);
    inst->m.time = inst->time;
    s = model_exit_initialization(&inst->m);
    if (s == MODEL_ERROR) {
        LOG_ERROR(inst, "fmi3ExitInitializationMode failed (see previous message); still in Initialization Mode: "
                        "correct the parameters/inputs and call it again");
        return fmi3Error;
    }
    inst->state = ST_STEP;
    logf_(inst, fmi3OK, CAT_EVENTS, "entered Step Mode");
    return s == MODEL_WARNING ? fmi3Warning : fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN_ANY();
    NOT_SUPPORTED("fmi3EnterEventMode", "hasEventMode = false");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", ST_STEP);
    inst->state = ST_TERMINATED;
    logf_(inst, fmi3OK, CAT_EVENTS, "terminated at t = %g", inst->time);
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", ST_ANY);
    model_reset(&inst->m);
    attach_logger(inst);
    inst->time = 0.0;
    inst->state = ST_INSTANTIATED;
    logf_(inst, fmi3OK, CAT_EVENTS, "reset");
    return fmi3OK;
}

/* ------------------------------------------------------------ get and set ---- */

static const char *type_name(VarType t) {
    return t == VT_REAL ? "Float64" : t == VT_INTEGER ? "Int32" : "Boolean";
}

/* Table entry of an FMI 3 value reference: the first element of a variable. */
static const VarInfo *lookup3(Instance *inst, const char *fn, fmi3ValueReference vr, VarType type) {
    unsigned int idx;
    const VarInfo *e = model_var_lookup(vr, &idx);
    if (!e || idx != 0) {
        LOG_ERROR(inst, "%s: unknown value reference %u", fn, vr);
        return NULL;
    }
    if (e->type != type) {
        LOG_ERROR(inst, "%s: value reference %u (%s) is of type %s", fn, vr, e->name, type_name(e->type));
        return NULL;
    }
    return e;
}

/* Validate value references and count elements; returns -1 on error. */
static long count_values(Instance *inst, const char *fn, const fmi3ValueReference vr[], size_t nvr, VarType type,
                         size_t nValues, int allow_time) {
    size_t i, total = 0;
    const VarInfo *e;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == 0 && allow_time && type == VT_REAL) {
            total += 1;
            continue;
        }
        e = lookup3(inst, fn, vr[i], type);
        if (!e) return -1;
        total += e->size;
    }
    if (total != nValues) {
        LOG_ERROR(inst, "%s: nValues = %lu but the %lu value references have %lu elements", fn, (unsigned long)nValues,
                  (unsigned long)nvr, (unsigned long)total);
        return -1;
    }
    return (long)total;
}

static fmi3Status get_values(Instance *inst, const char *fn, const fmi3ValueReference vr[], size_t nvr, VarType type,
                             void *out, size_t nValues) {
    size_t i, k = 0;
    unsigned int j, idx;
    const VarInfo *e;
    if (!allowed(inst, fn, ST_INIT | ST_STEP | ST_TERMINATED)) return fmi3Error;
    if (nvr > 0 && (!vr || !out)) {
        LOG_ERROR(inst, "%s: NULL array argument", fn);
        return fmi3Error;
    }
    if (count_values(inst, fn, vr, nvr, type, nValues, 1) < 0) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == 0 && type == VT_REAL) {
            ((fmi3Float64 *)out)[k++] = inst->time;
            continue;
        }
        e = model_var_lookup(vr[i], &idx);
        for (j = 0; j < e->size; j++, k++) {
            const char *base = (const char *)&inst->m.v + e->offset;
            if (type == VT_REAL) ((fmi3Float64 *)out)[k] = ((const double *)base)[j];
            else if (type == VT_INTEGER) ((fmi3Int32 *)out)[k] = (fmi3Int32)((const int *)base)[j];
            else ((fmi3Boolean *)out)[k] = ((const int *)base)[j] != 0;
        }
    }
    return fmi3OK;
}

static fmi3Status set_values(Instance *inst, const char *fn, const fmi3ValueReference vr[], size_t nvr, VarType type,
                             const void *in, size_t nValues) {
    size_t i, k = 0;
    unsigned int j, idx;
    int tunable_changed = 0;
    const VarInfo *e;
    if (!allowed(inst, fn, ST_INSTANTIATED | ST_INIT | ST_STEP)) return fmi3Error;
    if (nvr > 0 && (!vr || !in)) {
        LOG_ERROR(inst, "%s: NULL array argument", fn);
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++)
        if (vr[i] == 0) {
            LOG_ERROR(inst, "%s: time (value reference 0) is the independent variable and cannot be set", fn);
            return fmi3Error;
        }
    if (count_values(inst, fn, vr, nvr, type, nValues, 0) < 0) return fmi3Error;
    /* validate everything first: a rejected call changes nothing */
    for (i = 0; i < nvr; i++) {
        e = model_var_lookup(vr[i], &idx);
        if (e->causality == CAUS_OUTPUT || e->causality == CAUS_LOCAL) {
            LOG_ERROR(inst, "%s: %s is an output and cannot be set", fn, e->name);
            return fmi3Error;
        }
        if (e->causality == CAUS_PARAMETER && e->variability == VAR_FIXED && inst->state == ST_STEP) {
            LOG_ERROR(inst, "%s: %s is a fixed parameter and can only be set before fmi3ExitInitializationMode", fn, e->name);
            return fmi3Error;
        }
        if (type == VT_REAL)
            for (j = 0; j < e->size; j++, k++)
                if (!isfinite(((const fmi3Float64 *)in)[k])) {
                    if (e->size == 1) LOG_ERROR(inst, "%s: %s = %g is not finite", fn, e->name, ((const fmi3Float64 *)in)[k]);
                    else LOG_ERROR(inst, "%s: %s[%u] = %g is not finite", fn, e->name, j + 1, ((const fmi3Float64 *)in)[k]);
                    return fmi3Error;
                }
        if (e->causality == CAUS_PARAMETER && inst->state == ST_STEP) tunable_changed = 1;
    }
    {
        ModelVars saved;
        if (tunable_changed) saved = inst->m.v;
        k = 0;
        for (i = 0; i < nvr; i++) {
            char *base;
            e = model_var_lookup(vr[i], &idx);
            base = (char *)&inst->m.v + e->offset;
            for (j = 0; j < e->size; j++, k++) {
                if (type == VT_REAL) ((double *)base)[j] = ((const fmi3Float64 *)in)[k];
                else if (type == VT_INTEGER) ((int *)base)[j] = (int)((const fmi3Int32 *)in)[k];
                else ((int *)base)[j] = ((const fmi3Boolean *)in)[k] ? 1 : 0;
            }
        }
        if (tunable_changed && model_check_parameters(&inst->m) == MODEL_ERROR) {
            inst->m.v = saved;
            LOG_ERROR(inst, "%s: rejected tunable parameter values (see previous message); previous values kept", fn);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    BEGIN_ANY();
    return get_values(inst, "fmi3GetFloat64", valueReferences, nValueReferences, VT_REAL, values, nValues);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    BEGIN_ANY();
    return get_values(inst, "fmi3GetInt32", valueReferences, nValueReferences, VT_INTEGER, values, nValues);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    BEGIN_ANY();
    return get_values(inst, "fmi3GetBoolean", valueReferences, nValueReferences, VT_BOOLEAN, values, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    BEGIN_ANY();
    return set_values(inst, "fmi3SetFloat64", valueReferences, nValueReferences, VT_REAL, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    BEGIN_ANY();
    return set_values(inst, "fmi3SetInt32", valueReferences, nValueReferences, VT_INTEGER, values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    BEGIN_ANY();
    return set_values(inst, "fmi3SetBoolean", valueReferences, nValueReferences, VT_BOOLEAN, values, nValues);
}

/* Types without variables: only empty calls succeed. */
#define NO_VARS_GET(NAME, CTYPE)                                                                              \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    CTYPE values[], size_t nValues) {                                                          \
        BEGIN_ANY();                                                                                           \
        (void)valueReferences; (void)values; (void)nValues;                                                    \
        if (nValueReferences == 0) return fmi3OK;                                                              \
        LOG_ERROR(inst, "%s: the FMU has no variables of this type", #NAME);                                   \
        return fmi3Error;                                                                                      \
    }
#define NO_VARS_SET(NAME, CTYPE)                                                                              \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    const CTYPE values[], size_t nValues) {                                                    \
        BEGIN_ANY();                                                                                           \
        (void)valueReferences; (void)values; (void)nValues;                                                    \
        if (nValueReferences == 0) return fmi3OK;                                                              \
        LOG_ERROR(inst, "%s: the FMU has no variables of this type", #NAME);                                   \
        return fmi3Error;                                                                                      \
    }

NO_VARS_GET(fmi3GetFloat32, fmi3Float32)
NO_VARS_GET(fmi3GetInt8, fmi3Int8)
NO_VARS_GET(fmi3GetUInt8, fmi3UInt8)
NO_VARS_GET(fmi3GetInt16, fmi3Int16)
NO_VARS_GET(fmi3GetUInt16, fmi3UInt16)
NO_VARS_GET(fmi3GetUInt32, fmi3UInt32)
NO_VARS_GET(fmi3GetInt64, fmi3Int64)
NO_VARS_GET(fmi3GetUInt64, fmi3UInt64)
NO_VARS_GET(fmi3GetString, fmi3String)
NO_VARS_SET(fmi3SetFloat32, fmi3Float32)
NO_VARS_SET(fmi3SetInt8, fmi3Int8)
NO_VARS_SET(fmi3SetUInt8, fmi3UInt8)
NO_VARS_SET(fmi3SetInt16, fmi3Int16)
NO_VARS_SET(fmi3SetUInt16, fmi3UInt16)
NO_VARS_SET(fmi3SetUInt32, fmi3UInt32)
NO_VARS_SET(fmi3SetInt64, fmi3Int64)
NO_VARS_SET(fmi3SetUInt64, fmi3UInt64)
NO_VARS_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    BEGIN_ANY();
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    NOT_SUPPORTED("fmi3GetBinary", "the FMU has no Binary variables");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    BEGIN_ANY();
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    NOT_SUPPORTED("fmi3SetBinary", "the FMU has no Binary variables");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)values;
    if (nValueReferences == 0) return fmi3OK;
    NOT_SUPPORTED("fmi3GetClock", "the FMU has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)values;
    if (nValueReferences == 0) return fmi3OK;
    NOT_SUPPORTED("fmi3SetClock", "the FMU has no clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t *nDependencies) {
    BEGIN_ANY();
    (void)valueReference; (void)nDependencies;
    NOT_SUPPORTED("fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies = false");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    BEGIN_ANY();
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    NOT_SUPPORTED("fmi3GetVariableDependencies", "providesPerElementDependencies = false");
}

/* ------------------------------------------------------------- FMU state ---- */

static SavedState *as_saved(Instance *inst, const char *fn, fmi3FMUState s) {
    SavedState *st = (SavedState *)s;
    if (!st || st->magic != STATE_MAGIC) {
        LOG_ERROR(inst, "%s: invalid FMU state (NULL, freed or not created by this FMU)", fn);
        return NULL;
    }
    return st;
}

static void save_into(Instance *inst, SavedState *st) {
    st->magic = STATE_MAGIC;
    st->m = inst->m;
    st->m.logger = NULL;
    st->m.logger_env = NULL;
    st->time = inst->time;
    st->state = inst->state;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    SavedState *st;
    BEGIN("fmi3GetFMUState", ST_ANY);
    if (!FMUState) {
        LOG_ERROR(inst, "fmi3GetFMUState: FMUState is NULL");
        return fmi3Error;
    }
    if (*FMUState) {
        st = as_saved(inst, "fmi3GetFMUState", *FMUState);
        if (!st) return fmi3Error;
    } else {
        st = (SavedState *)calloc(1, sizeof(SavedState));
        if (!st) {
            LOG_ERROR(inst, "fmi3GetFMUState: out of memory");
            return fmi3Error;
        }
    }
    save_into(inst, st);
    *FMUState = st;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    SavedState *st;
    BEGIN("fmi3SetFMUState", ST_ANY);
    st = as_saved(inst, "fmi3SetFMUState", FMUState);
    if (!st) return fmi3Error;
    inst->m = st->m;
    attach_logger(inst);
    inst->time = st->time;
    inst->state = st->state;
    logf_(inst, fmi3OK, CAT_ALL, "FMU state restored (t = %g)", inst->time);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    SavedState *st;
    BEGIN("fmi3FreeFMUState", ST_ANY);
    if (!FMUState || !*FMUState) return fmi3OK;
    st = as_saved(inst, "fmi3FreeFMUState", *FMUState);
    if (!st) return fmi3Error;
    st->magic = 0;
    free(st);
    *FMUState = NULL;
    return fmi3OK;
}

static unsigned long checksum(const unsigned char *p, size_t n) {
    unsigned long h = 1469598103UL; /* FNV-1a */
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 16777619UL;
    }
    return h & 0xFFFFFFFFUL;
}

#define SERIAL_SIZE (sizeof(SerialHeader) + sizeof(Model))

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", ST_ANY);
    if (!as_saved(inst, "fmi3SerializedFMUStateSize", FMUState)) return fmi3Error;
    if (!size) {
        LOG_ERROR(inst, "fmi3SerializedFMUStateSize: size is NULL");
        return fmi3Error;
    }
    *size = SERIAL_SIZE;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    SavedState *st;
    SerialHeader h;
    BEGIN("fmi3SerializeFMUState", ST_ANY);
    st = as_saved(inst, "fmi3SerializeFMUState", FMUState);
    if (!st) return fmi3Error;
    if (!serializedState || size < SERIAL_SIZE) {
        LOG_ERROR(inst, "fmi3SerializeFMUState: buffer too small (%lu bytes, need %lu)", (unsigned long)size,
                  (unsigned long)SERIAL_SIZE);
        return fmi3Error;
    }
    memset(&h, 0, sizeof h);
    memcpy(h.magic, "OICFMU3", 8);
    h.version = SERIAL_VERSION;
    h.state = (unsigned int)st->state;
    h.payload_size = (unsigned long)sizeof(Model);
    h.checksum = checksum((const unsigned char *)&st->m, sizeof(Model));
    h.time = st->time;
    strncpy(h.guid, MODEL_GUID, sizeof h.guid - 1);
    memcpy(serializedState, &h, sizeof h);
    memcpy(serializedState + sizeof h, &st->m, sizeof(Model));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState *FMUState) {
    SerialHeader h;
    SavedState *st;
    BEGIN("fmi3DeserializeFMUState", ST_ANY);
    if (!serializedState || !FMUState) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: NULL argument");
        return fmi3Error;
    }
    if (size != SERIAL_SIZE) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: %lu bytes given, a state of this FMU has %lu", (unsigned long)size,
                  (unsigned long)SERIAL_SIZE);
        return fmi3Error;
    }
    memcpy(&h, serializedState, sizeof h);
    if (memcmp(h.magic, "OICFMU3", 8) != 0 || h.version != SERIAL_VERSION) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: not a serialized state of this FMU (bad header or version)");
        return fmi3Error;
    }
    h.guid[sizeof h.guid - 1] = '\0';
    if (strcmp(h.guid, MODEL_GUID) != 0) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: state was serialized by another FMU (token %s)", h.guid);
        return fmi3Error;
    }
    if (h.payload_size != sizeof(Model) ||
        h.checksum != checksum((const unsigned char *)serializedState + sizeof h, sizeof(Model))) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: corrupted state (size or checksum mismatch)");
        return fmi3Error;
    }
    if (h.state != ST_INSTANTIATED && h.state != ST_INIT && h.state != ST_STEP && h.state != ST_TERMINATED) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: corrupted state (mode %u)", h.state);
        return fmi3Error;
    }
    if (*FMUState) { /* re-use a state previously returned by this FMU */
        st = as_saved(inst, "fmi3DeserializeFMUState", *FMUState);
        if (!st) return fmi3Error;
    } else {
        st = (SavedState *)calloc(1, sizeof(SavedState));
        if (!st) {
            LOG_ERROR(inst, "fmi3DeserializeFMUState: out of memory");
            return fmi3Error;
        }
    }
    st->magic = STATE_MAGIC;
    memcpy(&st->m, serializedState + sizeof h, sizeof(Model));
    st->m.logger = NULL;
    st->m.logger_env = NULL;
    st->time = h.time;
    st->state = (int)h.state;
    *FMUState = st;
    return fmi3OK;
}

/* ------------------------------------------------------- not supported ---- */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN_ANY();
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    NOT_SUPPORTED("fmi3GetDirectionalDerivative", "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN_ANY();
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    NOT_SUPPORTED("fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    BEGIN_ANY();
    NOT_SUPPORTED("fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    BEGIN_ANY();
    NOT_SUPPORTED("fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    NOT_SUPPORTED("fmi3GetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    NOT_SUPPORTED("fmi3GetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                               fmi3Float64 shifts[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    NOT_SUPPORTED("fmi3GetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    NOT_SUPPORTED("fmi3GetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                  const fmi3Float64 intervals[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    NOT_SUPPORTED("fmi3SetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    NOT_SUPPORTED("fmi3SetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                               const fmi3Float64 shifts[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    NOT_SUPPORTED("fmi3SetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    NOT_SUPPORTED("fmi3SetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    BEGIN_ANY();
    NOT_SUPPORTED("fmi3EvaluateDiscreteStates", "hasEventMode = false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged, fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    BEGIN_ANY();
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    NOT_SUPPORTED("fmi3UpdateDiscreteStates", "hasEventMode = false");
}

#define ME_ONLY(fn) NOT_SUPPORTED(fn, "model exchange function; this FMU is co-simulation only")

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN_ANY();
    ME_ONLY("fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    BEGIN_ANY();
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    ME_ONLY("fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN_ANY();
    (void)time;
    ME_ONLY("fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN_ANY();
    (void)continuousStates; (void)nContinuousStates;
    ME_ONLY("fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
    BEGIN_ANY();
    (void)derivatives; (void)nContinuousStates;
    ME_ONLY("fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    BEGIN_ANY();
    (void)eventIndicators; (void)nEventIndicators;
    ME_ONLY("fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN_ANY();
    (void)continuousStates; (void)nContinuousStates;
    ME_ONLY("fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    BEGIN_ANY();
    (void)nominals; (void)nContinuousStates;
    ME_ONLY("fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN_ANY();
    if (!nEventIndicators) {
        LOG_ERROR(inst, "fmi3GetNumberOfEventIndicators: NULL argument");
        return fmi3Error;
    }
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN_ANY();
    if (!nContinuousStates) {
        LOG_ERROR(inst, "fmi3GetNumberOfContinuousStates: NULL argument");
        return fmi3Error;
    }
    *nContinuousStates = 0;
    return fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    BEGIN_ANY();
    (void)clockReference; (void)activationTime;
    NOT_SUPPORTED("fmi3ActivateModelPartition", "scheduled execution is not provided");
}

/* -------------------------------------------------------------- stepping ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN_ANY();
    NOT_SUPPORTED("fmi3EnterStepMode", "hasEventMode = false (Step Mode is entered by fmi3ExitInitializationMode)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    BEGIN_ANY();
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    NOT_SUPPORTED("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    ModelStatus s;
    double t = currentCommunicationPoint, h = communicationStepSize;
    BEGIN("fmi3DoStep", ST_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        LOG_ERROR(inst, "fmi3DoStep: NULL output argument");
        return fmi3Error;
    }
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->time;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        LOG_ERROR(inst, "fmi3DoStep: invalid communication point %g or step size %g (must be finite, step > 0)", t, h);
        return fmi3Error;
    }
    if (fabs(t - inst->time) > 1e-9 * (1.0 + fabs(t))) {
        LOG_ERROR(inst, "fmi3DoStep: currentCommunicationPoint %.17g differs from the FMU time %.17g", t, inst->time);
        return fmi3Error;
    }
    if (inst->cat_on[CAT_ALL]) logf_(inst, fmi3OK, CAT_ALL, "fmi3DoStep(t = %g, h = %g)", t, h);
    s = model_do_step(&inst->m, t, h);
    if (s == MODEL_ERROR) {
        LOG_ERROR(inst, "fmi3DoStep at t = %g refused (see previous message); outputs and state unchanged", t);
        return fmi3Error;
    }
    inst->time = t + h;
    *lastSuccessfulTime = inst->time;
    return s == MODEL_WARNING ? fmi3Warning : fmi3OK;
}
