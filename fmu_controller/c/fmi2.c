/* FMI 2.0 co-simulation wrapper of the controller core (model.h).
 *
 * Generic: every variable access goes through the generated value-reference table
 * (model_vars.h); the model identifier and GUID come from the generated fmu_info.h.
 *
 * Behaviour worth knowing (documented in docs of fmu_controller.model_description too):
 * - A call made in the wrong state, with an unknown value reference, a value of the wrong
 *   type, a non-finite Real, or an attempt to set an output / a fixed parameter after
 *   initialization is REJECTED: it returns fmi2Error, logs why, and changes nothing.  The
 *   instance stays in its state and can be used further (it does not enter the FMI
 *   "error" state).  The same holds for a doStep the model refuses (e.g. NaN input).
 * - fmi2ExitInitializationMode with invalid parameters returns fmi2Error and stays in
 *   initialization mode, so the parameters can be corrected and the call repeated.
 * - Tunable parameters set in step mode are checked at once (model_check_parameters);
 *   an invalid value is rolled back and fmi2Error returned.
 * - Messages with status error are always passed to the logger; the other categories
 *   (logStatusWarning, logEvents, logAll) only when debug logging is on for them.
 * - The FMU state is a copy of the Model struct (pointers cleared) plus the wrapper's
 *   time and mode.  The serialized form has a header (magic, format version, payload
 *   size, GUID, checksum) that fmi2DeSerializeFMUstate checks; it is specific to the
 *   FMU binary (same build, same platform).
 * - No heap use in fmi2DoStep.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_info.h"
#include "model.h"

#define INSTANCE_MAGIC 0x4F494332u /* "OIC2" */
#define STATE_MAGIC 0x53544132u    /* "STA2" */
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
    fmi2CallbackFunctions cb;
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

static void emit(Instance *inst, fmi2Status status, int cat, const char *msg) {
    char esc[1200];
    size_t i, j = 0;
    if (!inst->cb.logger) return;
    if (cat != CAT_ERROR && !inst->cat_on[cat]) return;
    /* the master may treat message as a printf format: escape '%' */
    for (i = 0; msg[i] && j + 2 < sizeof esc; i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = '\0';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, cat_names[cat], esc);
}

static void logf_(Instance *inst, fmi2Status status, int cat, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    if (!inst->cb.logger || (cat != CAT_ERROR && !inst->cat_on[cat])) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(inst, status, cat, buf);
}

#define LOG_ERROR(inst, ...) logf_((inst), fmi2Error, CAT_ERROR, __VA_ARGS__)

static void model_logger(void *env, ModelStatus status, const char *category, const char *message) {
    Instance *inst = (Instance *)env;
    fmi2Status s = status == MODEL_OK ? fmi2OK : status == MODEL_WARNING ? fmi2Warning : fmi2Error;
    int cat = cat_index(category);
    if (s == fmi2Error) cat = CAT_ERROR;
    emit(inst, s, cat, message);
}

static void attach_logger(Instance *inst) {
    inst->m.logger = model_logger;
    inst->m.logger_env = inst;
}

/* ------------------------------------------------------------ state checks ---- */

static const char *state_name(int s) {
    switch (s) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initialization mode";
    case ST_STEP: return "step mode";
    case ST_TERMINATED: return "terminated";
    default: return "unknown";
    }
}

static Instance *as_instance(fmi2Component c) {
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
    Instance *inst = as_instance(c);                     \
    if (!inst) return fmi2Error;                         \
    if (!allowed(inst, fn, mask)) return fmi2Error

/* ------------------------------------------------------------------ common ---- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    size_t i;
    int k, on[N_CAT] = {0, 0, 0, 0};
    BEGIN("fmi2SetDebugLogging", ST_ANY);
    /* nCategories = 0: all categories on/off.  Otherwise loggingOn enables only the
     * listed categories, and loggingOff disables the listed ones and keeps the others. */
    if (nCategories == 0) {
        for (k = 0; k < N_CAT; k++) on[k] = loggingOn ? 1 : 0;
    } else {
        if (!loggingOn) memcpy(on, inst->cat_on, sizeof on);
        if (!categories) {
            LOG_ERROR(inst, "fmi2SetDebugLogging: categories is NULL but nCategories = %lu", (unsigned long)nCategories);
            return fmi2Error;
        }
        for (i = 0; i < nCategories; i++) {
            for (k = 0; k < N_CAT; k++)
                if (categories[i] && strcmp(categories[i], cat_names[k]) == 0) break;
            if (k == N_CAT) {
                LOG_ERROR(inst, "fmi2SetDebugLogging: unknown log category '%s' (use logStatusError, logStatusWarning, logEvents, logAll)",
                          categories[i] ? categories[i] : "(null)");
                return fmi2Error;
            }
            on[k] = loggingOn ? 1 : 0;
        }
    }
    memcpy(inst->cat_on, on, sizeof on);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst;
    fmi2CallbackAllocateMemory alloc;
    size_t n;
    int k;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;
    if (!instanceName) instanceName = "";
#define EARLY_ERROR(...)                                                                                       \
    do {                                                                                                       \
        char b_[512];                                                                                          \
        snprintf(b_, sizeof b_, __VA_ARGS__);                                                                  \
        if (functions->logger)                                                                                 \
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", b_); \
        return NULL;                                                                                           \
    } while (0)
    if (fmuType != fmi2CoSimulation) EARLY_ERROR("fmi2Instantiate: %s supports co-simulation only", MODEL_IDENTIFIER);
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0)
        EARLY_ERROR("fmi2Instantiate: GUID %s does not match the binary's %s (modelDescription.xml and binary differ)",
                    fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
    alloc = functions->allocateMemory ? functions->allocateMemory : calloc;
    inst = (Instance *)alloc(1, sizeof(Instance));
    if (!inst) EARLY_ERROR("fmi2Instantiate: out of memory");
    n = strlen(instanceName) + 1;
    inst->name = (char *)alloc(n, 1);
    if (!inst->name) {
        if (functions->freeMemory) functions->freeMemory(inst); else free(inst);
        EARLY_ERROR("fmi2Instantiate: out of memory");
    }
#undef EARLY_ERROR
    memcpy(inst->name, instanceName, n);
    inst->cb = *functions;
    inst->magic = INSTANCE_MAGIC;
    for (k = 0; k < N_CAT; k++) inst->cat_on[k] = loggingOn ? 1 : 0;
    model_reset(&inst->m);
    attach_logger(inst);
    inst->time = 0.0;
    inst->state = ST_INSTANTIATED;
    logf_(inst, fmi2OK, CAT_EVENTS, "fmi2Instantiate: %s instantiated", MODEL_IDENTIFIER);
    return inst;
}

static void mem_free(Instance *inst, void *p) {
    if (inst->cb.freeMemory) inst->cb.freeMemory(p); else free(p);
}

static void *mem_alloc(Instance *inst, size_t n) {
    return inst->cb.allocateMemory ? inst->cb.allocateMemory(1, n) : calloc(1, n);
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = as_instance(c);
    if (!inst) return;
    inst->magic = 0;
    mem_free(inst, inst->name);
    mem_free(inst, inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        LOG_ERROR(inst, "fmi2SetupExperiment: invalid startTime %g / stopTime %g", startTime, stopTime);
        return fmi2Error;
    }
    inst->time = startTime;
    inst->m.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN("fmi2EnterInitializationMode", ST_INSTANTIATED);
    inst->state = ST_INIT;
    logf_(inst, fmi2OK, CAT_EVENTS, "entered initialization mode at t = %g", inst->time);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelStatus s;
    BEGIN("fmi2ExitInitializationMode", ST_INIT);
    inst->m.time = inst->time;
    s = model_exit_initialization(&inst->m);
    if (s == MODEL_ERROR) {
        LOG_ERROR(inst, "fmi2ExitInitializationMode failed (see previous message); still in initialization mode: "
                        "correct the parameters/inputs and call it again");
        return fmi2Error;
    }
    inst->state = ST_STEP;
    logf_(inst, fmi2OK, CAT_EVENTS, "exited initialization mode");
    return s == MODEL_WARNING ? fmi2Warning : fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN("fmi2Terminate", ST_STEP);
    inst->state = ST_TERMINATED;
    logf_(inst, fmi2OK, CAT_EVENTS, "terminated at t = %g", inst->time);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN("fmi2Reset", ST_ANY);
    model_reset(&inst->m);
    attach_logger(inst);
    inst->time = 0.0;
    inst->state = ST_INSTANTIATED;
    logf_(inst, fmi2OK, CAT_EVENTS, "reset");
    return fmi2OK;
}

/* ------------------------------------------------------------ get and set ---- */

static const char *type_name(VarType t) {
    return t == VT_REAL ? "Real" : t == VT_INTEGER ? "Integer" : "Boolean";
}

static void elem_name(const VarInfo *e, unsigned int idx, char *buf, size_t n) {
    if (e->size == 1) snprintf(buf, n, "%s", e->name);
    else snprintf(buf, n, "%s[%u]", e->name, idx + 1);
}

static fmi2Status get_values(Instance *inst, const char *fn, const fmi2ValueReference vr[], size_t nvr, VarType type, void *out) {
    size_t i;
    unsigned int idx;
    const VarInfo *e;
    if (!allowed(inst, fn, ST_INIT | ST_STEP | ST_TERMINATED)) return fmi2Error;
    if (nvr > 0 && (!vr || !out)) {
        LOG_ERROR(inst, "%s: NULL array argument", fn);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        e = model_var_lookup(vr[i], &idx);
        if (!e) {
            LOG_ERROR(inst, "%s: unknown value reference %u", fn, vr[i]);
            return fmi2Error;
        }
        if (e->type != type) {
            LOG_ERROR(inst, "%s: value reference %u (%s) is of type %s", fn, vr[i], e->name, type_name(e->type));
            return fmi2Error;
        }
        if (type == VT_REAL) ((fmi2Real *)out)[i] = ((const double *)((const char *)&inst->m.v + e->offset))[idx];
        else ((fmi2Integer *)out)[i] = ((const int *)((const char *)&inst->m.v + e->offset))[idx];
    }
    return fmi2OK;
}

static fmi2Status set_values(Instance *inst, const char *fn, const fmi2ValueReference vr[], size_t nvr, VarType type, const void *in) {
    size_t i;
    unsigned int idx;
    int tunable_changed = 0;
    const VarInfo *e;
    char nm[64];
    if (!allowed(inst, fn, ST_INSTANTIATED | ST_INIT | ST_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !in)) {
        LOG_ERROR(inst, "%s: NULL array argument", fn);
        return fmi2Error;
    }
    /* validate everything first: a rejected call changes nothing */
    for (i = 0; i < nvr; i++) {
        e = model_var_lookup(vr[i], &idx);
        if (!e) {
            LOG_ERROR(inst, "%s: unknown value reference %u", fn, vr[i]);
            return fmi2Error;
        }
        elem_name(e, idx, nm, sizeof nm);
        if (e->type != type) {
            LOG_ERROR(inst, "%s: %s (value reference %u) is of type %s", fn, nm, vr[i], type_name(e->type));
            return fmi2Error;
        }
        if (e->causality == CAUS_OUTPUT || e->causality == CAUS_LOCAL) {
            LOG_ERROR(inst, "%s: %s is an output and cannot be set", fn, nm);
            return fmi2Error;
        }
        if (e->causality == CAUS_PARAMETER && e->variability == VAR_FIXED && inst->state == ST_STEP) {
            LOG_ERROR(inst, "%s: %s is a fixed parameter and can only be set before fmi2ExitInitializationMode", fn, nm);
            return fmi2Error;
        }
        if (type == VT_REAL && !isfinite(((const fmi2Real *)in)[i])) {
            LOG_ERROR(inst, "%s: %s = %g is not finite", fn, nm, ((const fmi2Real *)in)[i]);
            return fmi2Error;
        }
        if (e->causality == CAUS_PARAMETER && inst->state == ST_STEP) tunable_changed = 1;
    }
    {
        ModelVars saved;
        if (tunable_changed) saved = inst->m.v;
        for (i = 0; i < nvr; i++) {
            e = model_var_lookup(vr[i], &idx);
            if (type == VT_REAL) ((double *)((char *)&inst->m.v + e->offset))[idx] = ((const fmi2Real *)in)[i];
            else if (type == VT_INTEGER) ((int *)((char *)&inst->m.v + e->offset))[idx] = ((const fmi2Integer *)in)[i];
            else ((int *)((char *)&inst->m.v + e->offset))[idx] = ((const fmi2Boolean *)in)[i] ? 1 : 0;
        }
        if (tunable_changed && model_check_parameters(&inst->m) == MODEL_ERROR) {
            inst->m.v = saved;
            LOG_ERROR(inst, "%s: rejected tunable parameter values (see previous message); previous values kept", fn);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

#define BEGIN_VALUES(fn)                   \
    Instance *inst = as_instance(c);       \
    if (!inst) return fmi2Error

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN_VALUES("fmi2GetReal");
    return get_values(inst, "fmi2GetReal", vr, nvr, VT_REAL, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN_VALUES("fmi2GetInteger");
    return get_values(inst, "fmi2GetInteger", vr, nvr, VT_INTEGER, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN_VALUES("fmi2GetBoolean");
    return get_values(inst, "fmi2GetBoolean", vr, nvr, VT_BOOLEAN, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    BEGIN_VALUES("fmi2GetString");
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(inst, "fmi2GetString: the FMU has no String variables");
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN_VALUES("fmi2SetReal");
    return set_values(inst, "fmi2SetReal", vr, nvr, VT_REAL, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN_VALUES("fmi2SetInteger");
    return set_values(inst, "fmi2SetInteger", vr, nvr, VT_INTEGER, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN_VALUES("fmi2SetBoolean");
    return set_values(inst, "fmi2SetBoolean", vr, nvr, VT_BOOLEAN, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN_VALUES("fmi2SetString");
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(inst, "fmi2SetString: the FMU has no String variables");
    return fmi2Error;
}

/* ------------------------------------------------------------- FMU state ---- */

static SavedState *as_saved(Instance *inst, const char *fn, fmi2FMUstate s) {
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

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    SavedState *st;
    BEGIN("fmi2GetFMUstate", ST_ANY);
    if (!FMUstate) {
        LOG_ERROR(inst, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    if (*FMUstate) {
        st = as_saved(inst, "fmi2GetFMUstate", *FMUstate);
        if (!st) return fmi2Error;
    } else {
        st = (SavedState *)mem_alloc(inst, sizeof(SavedState));
        if (!st) {
            LOG_ERROR(inst, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    save_into(inst, st);
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    SavedState *st;
    BEGIN("fmi2SetFMUstate", ST_ANY);
    st = as_saved(inst, "fmi2SetFMUstate", FMUstate);
    if (!st) return fmi2Error;
    inst->m = st->m;
    attach_logger(inst);
    inst->time = st->time;
    inst->state = st->state;
    logf_(inst, fmi2OK, CAT_ALL, "FMU state restored (t = %g)", inst->time);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    SavedState *st;
    BEGIN("fmi2FreeFMUstate", ST_ANY);
    if (!FMUstate || !*FMUstate) return fmi2OK;
    st = as_saved(inst, "fmi2FreeFMUstate", *FMUstate);
    if (!st) return fmi2Error;
    st->magic = 0;
    mem_free(inst, st);
    *FMUstate = NULL;
    return fmi2OK;
}

static unsigned long checksum(const unsigned char *p, size_t n) {
    unsigned long h = 1469598103UL; /* FNV-1a, 32-bit constants work for any width */
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 16777619UL;
    }
    return h & 0xFFFFFFFFUL;
}

#define SERIAL_SIZE (sizeof(SerialHeader) + sizeof(Model))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", ST_ANY);
    if (!as_saved(inst, "fmi2SerializedFMUstateSize", FMUstate)) return fmi2Error;
    if (!size) {
        LOG_ERROR(inst, "fmi2SerializedFMUstateSize: size is NULL");
        return fmi2Error;
    }
    *size = SERIAL_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    SavedState *st;
    SerialHeader h;
    BEGIN("fmi2SerializeFMUstate", ST_ANY);
    st = as_saved(inst, "fmi2SerializeFMUstate", FMUstate);
    if (!st) return fmi2Error;
    if (!serializedState || size < SERIAL_SIZE) {
        LOG_ERROR(inst, "fmi2SerializeFMUstate: buffer too small (%lu bytes, need %lu)", (unsigned long)size,
                  (unsigned long)SERIAL_SIZE);
        return fmi2Error;
    }
    memset(&h, 0, sizeof h);
    memcpy(h.magic, "OICFMU2", 8);
    h.version = SERIAL_VERSION;
    h.state = (unsigned int)st->state;
    h.payload_size = (unsigned long)sizeof(Model);
    h.checksum = checksum((const unsigned char *)&st->m, sizeof(Model));
    h.time = st->time;
    strncpy(h.guid, MODEL_GUID, sizeof h.guid - 1);
    memcpy(serializedState, &h, sizeof h);
    memcpy(serializedState + sizeof h, &st->m, sizeof(Model));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    SerialHeader h;
    SavedState *st;
    BEGIN("fmi2DeSerializeFMUstate", ST_ANY);
    if (!serializedState || !FMUstate) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: NULL argument");
        return fmi2Error;
    }
    if (size != SERIAL_SIZE) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: %lu bytes given, a state of this FMU has %lu", (unsigned long)size,
                  (unsigned long)SERIAL_SIZE);
        return fmi2Error;
    }
    memcpy(&h, serializedState, sizeof h);
    if (memcmp(h.magic, "OICFMU2", 8) != 0 || h.version != SERIAL_VERSION) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: not a serialized state of this FMU (bad header or version)");
        return fmi2Error;
    }
    h.guid[sizeof h.guid - 1] = '\0';
    if (strcmp(h.guid, MODEL_GUID) != 0) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: state was serialized by another FMU (GUID %s)", h.guid);
        return fmi2Error;
    }
    if (h.payload_size != sizeof(Model) ||
        h.checksum != checksum((const unsigned char *)serializedState + sizeof h, sizeof(Model))) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: corrupted state (size or checksum mismatch)");
        return fmi2Error;
    }
    if (h.state != ST_INSTANTIATED && h.state != ST_INIT && h.state != ST_STEP && h.state != ST_TERMINATED) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: corrupted state (mode %u)", h.state);
        return fmi2Error;
    }
    if (*FMUstate) { /* re-use a state previously returned by this FMU */
        st = as_saved(inst, "fmi2DeSerializeFMUstate", *FMUstate);
        if (!st) return fmi2Error;
    } else {
        st = (SavedState *)mem_alloc(inst, sizeof(SavedState));
        if (!st) {
            LOG_ERROR(inst, "fmi2DeSerializeFMUstate: out of memory");
            return fmi2Error;
        }
    }
    st->magic = STATE_MAGIC;
    memcpy(&st->m, serializedState + sizeof h, sizeof(Model));
    st->m.logger = NULL;
    st->m.logger_env = NULL;
    st->time = h.time;
    st->state = (int)h.state;
    *FMUstate = st;
    return fmi2OK;
}

/* ---------------------------------------------------- not supported (flags) ---- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    BEGIN_VALUES("fmi2GetDirectionalDerivative");
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    LOG_ERROR(inst, "fmi2GetDirectionalDerivative is not provided (providesDirectionalDerivative = false)");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    BEGIN_VALUES("fmi2SetRealInputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    LOG_ERROR(inst, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs = false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    BEGIN_VALUES("fmi2GetRealOutputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    LOG_ERROR(inst, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

/* -------------------------------------------------------------- stepping ---- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelStatus s;
    double t = currentCommunicationPoint, h = communicationStepSize;
    BEGIN("fmi2DoStep", ST_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        LOG_ERROR(inst, "fmi2DoStep: invalid communication point %g or step size %g (must be finite, step > 0)", t, h);
        return fmi2Error;
    }
    if (fabs(t - inst->time) > 1e-9 * (1.0 + fabs(t))) {
        LOG_ERROR(inst, "fmi2DoStep: currentCommunicationPoint %.17g differs from the FMU time %.17g", t, inst->time);
        return fmi2Error;
    }
    if (inst->cat_on[CAT_ALL]) logf_(inst, fmi2OK, CAT_ALL, "fmi2DoStep(t = %g, h = %g)", t, h);
    s = model_do_step(&inst->m, t, h);
    if (s == MODEL_ERROR) {
        LOG_ERROR(inst, "fmi2DoStep at t = %g refused (see previous message); outputs and state unchanged", t);
        return fmi2Error;
    }
    inst->time = t + h;
    return s == MODEL_WARNING ? fmi2Warning : fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN_VALUES("fmi2CancelStep");
    LOG_ERROR(inst, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending in this FMU");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", ST_ANY);
    (void)s;
    (void)value;
    logf_(inst, fmi2Discard, CAT_WARNING, "fmi2GetStatus: no asynchronous step is pending");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", ST_ANY);
    if (s == fmi2LastSuccessfulTime && value) {
        *value = inst->time;
        return fmi2OK;
    }
    logf_(inst, fmi2Discard, CAT_WARNING, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", ST_ANY);
    (void)s;
    (void)value;
    logf_(inst, fmi2Discard, CAT_WARNING, "fmi2GetIntegerStatus: no integer status");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", ST_ANY);
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    logf_(inst, fmi2Discard, CAT_WARNING, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", ST_ANY);
    (void)s;
    (void)value;
    logf_(inst, fmi2Discard, CAT_WARNING, "fmi2GetStringStatus: no asynchronous step is pending");
    return fmi2Discard;
}
