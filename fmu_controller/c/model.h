/* The controller core: one instance of the multi-priority object impedance controller.
 * The FMI 2 and FMI 3 wrappers (fmi2.c, fmi3.c) only move values in and out of
 * ModelVars (generated from fmu_controller/variables.py into model_vars.h) and call
 * these functions; all of the control law lives behind this header (model.c, law.c). */
#ifndef MODEL_H
#define MODEL_H

#include "model_vars.h" /* ModelVars: every FMU variable, by its FMI base name */
#include "rbd.h"

typedef enum { MODEL_OK = 0, MODEL_WARNING = 1, MODEL_ERROR = 3 } ModelStatus;

/* Logger supplied by the wrapper: category is one of "logStatusError",
 * "logStatusWarning", "logEvents", "logAll". */
typedef void (*ModelLogger)(void *env, ModelStatus status, const char *category, const char *message);

typedef struct {
    ModelVars v;             /* all FMU variables (parameters, inputs, outputs)        */
    /* internal state (part of the FMU state) */
    double time;
    double f_int_integral[ROBOT_NPAIRS > 0 ? ROBOT_NPAIRS : 1]; /* integral of e_ij     */
    double offset_p[ROBOT_NC][3];   /* object frame origin in each contact frame        */
    double offset_R[ROBOT_NC][9];   /* object frame rotation relative to each contact   */
    int initialized;                /* offsets captured / outputs valid                  */
    /* per-call scratch (not state): preallocated, no heap use in model_step */
    RbdData rbd;
    ModelLogger logger;
    void *logger_env;
} Model;

/* Set every variable to its start value (model_vars_defaults) and clear the state. */
void model_reset(Model *m);
/* Check parameters (Mo SPD, Bo/Ko symmetric PSD, task, mask, ...).  On failure logs a
 * message naming the parameter and returns MODEL_ERROR. */
ModelStatus model_check_parameters(Model *m);
/* Leave initialization: check parameters and inputs, capture the grasp offsets (unless
 * grasp_offsets_given), compute outputs for the current inputs. */
ModelStatus model_exit_initialization(Model *m);
/* Check inputs (finite); compute outputs (tau, diagnostics) from the current inputs;
 * then advance the internal state (servo integral) by h.  Never allocates.  On NaN/Inf
 * input or a numerical failure: logs, leaves outputs unchanged, returns MODEL_ERROR. */
ModelStatus model_do_step(Model *m, double t, double h);

#endif
