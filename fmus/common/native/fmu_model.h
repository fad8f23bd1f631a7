/* The model interface of the version-neutral core (fmu_core.c, under the FMI 2.0 and 3.0 front
 * ends fmi2_layer.c and fmi3_layer.c): the nine functions a native model implements.
 *
 * A native FMU is this layer, one model (a few C files that never see an FMI type) and a
 * generated config.h (fmus/common/native/codegen.py, from the port table in
 * fmus/common/ports.py). config.h defines
 *   CFG_PREFIX(name)       the model's prefix for every external name (e.g. catmod_##name)
 *   CFG_N_VARS, CFG_VARS[] the variable table, value reference = row index
 *   CfgReal, CfgInteger,   one field per non-constant variable, named after the port
 *   CfgBoolean             (contact[k].force -> double contact_force[MAX]);
 *   CFG_STEP               the field of CfgReal holding the internal step (a fixed parameter), or
 *   CFG_FIXED_STEP         the internal step a build fixes (a model whose step is no parameter)
 *   CFG_STEP_VALUE(v)      the internal step of values v, either way
 *   CFG_MODEL_IDENTIFIER, CFG_STEPDATA_FILE, CFG_EMBEDDED, CFG_REBUILD_HINT
 *
 * The layer owns the values of the variables (FmuValues: start values, range checks, get/set by
 * value reference, constants fixed by the build) and the instance (call order, time, logging,
 * FMU state). The model owns its step data view and its own state (e.g. modal coordinates) and
 * implements the functions below. Memory: the core allocates model_bytes() once at instantiation
 * through the importer's callbacks; model_advance() never allocates, opens files, logs or formats
 * text (it returns an error code that model_explain(), outside the step path, turns into a
 * message). */
#ifndef CATHIL_FMU_MODEL_H
#define CATHIL_FMU_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "stepdata.h"
#include "config.h"

typedef struct {
    CfgReal r;
    CfgInteger i;
    CfgBoolean b;
} FmuValues;

#ifdef CFG_FIXED_STEP
#define CFG_STEP_VALUE(v) ((void)(v), CFG_FIXED_STEP)
#else
#define CFG_STEP_VALUE(v) ((v)->r.CFG_STEP)
#endif

/* Bytes of model storage for these step data (0 and a message in err if they are unusable). */
size_t CFG_PREFIX(model_bytes)(const StepData *sd, char *err, size_t errlen);

/* Point the model (mem, model_bytes() long, zeroed) at the step data. 0, or -1 and err. */
int CFG_PREFIX(model_bind)(void *mem, const StepData *sd, char *err, size_t errlen);

/* End of initialisation: check the parameters and inputs in v (those the layer's ranges cannot
 * express), put the model in its initial state and compute the outputs into v. 0, or -1 and err. */
int CFG_PREFIX(model_start)(void *model, FmuValues *v, char *err, size_t errlen);

/* Advance n_sub internal steps of CFG_STEP_VALUE(v) with the inputs in v, then update the outputs
 * in v. Step path: 0, or an error code for model_explain(); no allocation, file or text. */
int CFG_PREFIX(model_advance)(void *model, FmuValues *v, long n_sub);

/* The message of an error code of model_advance(), for time t of the failed step. */
void CFG_PREFIX(model_explain)(const void *model, const FmuValues *v, int code, double t, char *err, size_t errlen);

/* The model's own state beyond FmuValues, as doubles (a saved FMU state holds them). */
size_t CFG_PREFIX(model_state_doubles)(const void *model);
void CFG_PREFIX(model_state_save)(const void *model, double *out);
/* Check a state (values v, model doubles in) before it is restored: 0, or -1 and err. The layer
 * has already checked its integrity, identity, sizes, finiteness and the variables' ranges. */
int CFG_PREFIX(model_state_check)(const void *model, const FmuValues *v, const double *in, char *err, size_t errlen);
void CFG_PREFIX(model_state_load)(void *model, const double *in);

#endif
