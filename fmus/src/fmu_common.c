/* FMI 2.0 boilerplate shared by hydroid's FMUs: instance life cycle, get/set through the generated
 * offset tables, FMU state copies, Model Exchange and Co-Simulation entry points. See fmu_common.h. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_common.h"

/* ------------------------------------------------------------------------------------------------ */
/* logging                                                                                          */

static void vlog(ModelInstance* inst, fmi2Status status, const char* category, const char* fmt, va_list ap) {
    char buf[1024];
    vsnprintf(buf, sizeof buf, fmt, ap);
    /* The environment's logger treats the message as a format string: never pass a '%'. */
    for (char* c = buf; *c; ++c)
        if (*c == '%') *c = '/';
    if (inst && inst->functions.logger)
        inst->functions.logger(inst->functions.componentEnvironment, inst->instance_name, status, category, buf);
}

void log_event(ModelInstance* inst, const char* fmt, ...) {
    if (!inst || !inst->logging_on) return;
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2OK, "logEvents", fmt, ap);
    va_end(ap);
}

void log_warning(ModelInstance* inst, const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2Warning, "logStatusWarning", fmt, ap);
    va_end(ap);
}

void log_error(ModelInstance* inst, const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

double clamp_input(ModelInstance* inst, unsigned* latch, unsigned bit, const char* name, const char* unit, double v,
                   double lo, double hi, int* warned) {
    const unsigned mask = 1u << bit;
    double out = v;
    if (isnan(v)) out = fmin(fmax(0.0, lo), hi);
    else if (v < lo) out = lo;
    else if (v > hi) out = hi;
    if (out != v || isnan(v)) {
        if (!(*latch & mask)) {
            log_warning(inst, "input %s = %g %s is outside [%g, %g]: clamped to %g (further violations are not "
                        "reported until it returns into range)", name, v, unit, lo, hi, out);
            *warned = 1;
        }
        *latch |= mask;
    } else {
        *latch &= ~mask;
    }
    return out;
}

/* Reject a call made in the wrong phase (or with a NULL instance). */
#define CHECK_INSTANCE(c)                                                                                    \
    ModelInstance* inst = (ModelInstance*)(c);                                                               \
    if (!inst) return fmi2Error;                                                                             \
    if (inst->phase == PHASE_ERROR) return fmi2Error

static fmi2Status bad_phase(ModelInstance* inst, const char* fn) {
    log_error(inst, "%s: not allowed in the current state of the instance", fn);
    return fmi2Error;
}

/* ------------------------------------------------------------------------------------------------ */
/* version, logging, life cycle                                                                     */

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CHECK_INSTANCE(c);
    (void)nCategories;
    (void)categories;
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

static void reset_instance(ModelInstance* inst) {
    model_set_defaults(&inst->M);
    memset(&inst->S, 0, sizeof inst->S);
    model_reset(inst);
    inst->time = 0.0;
    inst->phase = PHASE_INSTANTIATED;
    inst->dirty = 1;
    inst->initialized = 0;
    inst->step_status = fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    ModelInstance tmp = {0};
    tmp.functions = *functions;
    tmp.instance_name = (char*)(instanceName ? instanceName : "?");
    if (!instanceName || !instanceName[0]) {
        log_error(&tmp, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_error(&tmp, "fmi2Instantiate: GUID %s does not match this binary (%s)", fmuGUID ? fmuGUID : "(null)",
                  MODEL_GUID);
        return NULL;
    }
    ModelInstance* inst = (ModelInstance*)calloc(1, sizeof(ModelInstance));
    if (!inst) return NULL;
    inst->instance_name = (char*)malloc(strlen(instanceName) + 1);
    if (!inst->instance_name) {
        free(inst);
        return NULL;
    }
    strcpy(inst->instance_name, instanceName);
    inst->functions = *functions;
    inst->type = fmuType;
    inst->logging_on = loggingOn ? 1 : 0;
    reset_instance(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance* inst = (ModelInstance*)c;
    if (!inst) return;
    free(inst->instance_name);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK_INSTANCE(c);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (inst->phase != PHASE_INSTANTIATED) return bad_phase(inst, "fmi2SetupExperiment");
    inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (inst->phase != PHASE_INSTANTIATED) return bad_phase(inst, "fmi2EnterInitializationMode");
    inst->phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (inst->phase != PHASE_INITIALIZATION) return bad_phase(inst, "fmi2ExitInitializationMode");
    int problems = model_check_parameters(inst);
    if (problems) {
        log_error(inst, "initialisation failed: %d invalid parameter value(s), see the messages above", problems);
        inst->phase = PHASE_ERROR;
        return fmi2Error;
    }
    model_initialize(inst);
    inst->initialized = 1;
    inst->dirty = 0;
    inst->phase = inst->type == fmi2CoSimulation ? PHASE_STEP : PHASE_EVENT;
    log_event(inst, "initialised at t = %g s", inst->time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE(c);
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance* inst = (ModelInstance*)c;
    if (!inst) return fmi2Error;
    reset_instance(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* get / set through the generated tables                                                           */

static void refresh_outputs(ModelInstance* inst) {
    if (inst->type == fmi2ModelExchange && inst->initialized && inst->dirty) {
        model_outputs(inst);
        inst->dirty = 0;
    }
}

static int valid_vr(ModelInstance* inst, fmi2ValueReference vr, int type, const char* fn) {
    if (vr >= MODEL_NVARS || VAR_TYPE[vr] != type) {
        log_error(inst, "%s: no %s variable with value reference %u", fn, type ? "Integer" : "Real", (unsigned)vr);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    CHECK_INSTANCE(c);
    if (nvr && (!vr || !value)) return fmi2Error;
    refresh_outputs(inst);
    const char* base = (const char*)&inst->M;
    for (size_t i = 0; i < nvr; ++i) {
        if (!valid_vr(inst, vr[i], 0, "fmi2GetReal")) return fmi2Error;
        value[i] = *(const double*)(base + VAR_OFFSET[vr[i]]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    if (nvr && (!vr || !value)) return fmi2Error;
    refresh_outputs(inst);
    const char* base = (const char*)&inst->M;
    for (size_t i = 0; i < nvr; ++i) {
        if (!valid_vr(inst, vr[i], 1, "fmi2GetInteger")) return fmi2Error;
        value[i] = *(const int*)(base + VAR_OFFSET[vr[i]]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    if (nvr) {
        log_error(inst, "fmi2GetBoolean: this FMU has no Boolean variables");
        return fmi2Error;
    }
    (void)vr;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    if (nvr) {
        log_error(inst, "fmi2GetString: this FMU has no String variables");
        return fmi2Error;
    }
    (void)vr;
    return fmi2OK;
}

/* May variable vr be set now? FMI 2.0 §2.2.7: inputs always (after instantiation), parameters before
 * the end of initialisation, tunable parameters also afterwards; calculated values never. */
static int settable(ModelInstance* inst, fmi2ValueReference vr, const char* fn) {
    const int caus = VAR_CAUSALITY[vr], var = VAR_VARIABILITY[vr];
    const int before_init_end = inst->phase == PHASE_INSTANTIATED || inst->phase == PHASE_INITIALIZATION;
    if (caus == CAUS_INPUT) return 1;
    if (caus == CAUS_PARAMETER && (before_init_end || var == VARIAB_TUNABLE)) return 1;
    log_error(inst, "%s: variable %s cannot be set %s", fn, VAR_NAME[vr],
              caus == CAUS_PARAMETER ? "after initialisation (not tunable)" : "(it is calculated by the FMU)");
    return 0;
}

static fmi2Status after_set(ModelInstance* inst, fmi2ValueReference vr) {
    inst->dirty = 1;
    if (inst->initialized && VAR_CAUSALITY[vr] == CAUS_PARAMETER) return model_tunable_changed(inst, vr);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    if (nvr && (!vr || !value)) return fmi2Error;
    fmi2Status status = fmi2OK;
    char* base = (char*)&inst->M;
    for (size_t i = 0; i < nvr; ++i) {
        if (!valid_vr(inst, vr[i], 0, "fmi2SetReal") || !settable(inst, vr[i], "fmi2SetReal")) return fmi2Error;
        double* slot = (double*)(base + VAR_OFFSET[vr[i]]);
        const double old = *slot;
        *slot = value[i];
        fmi2Status s = after_set(inst, vr[i]);
        if (s > fmi2Warning) {
            *slot = old;
            return s;
        }
        if (s > status) status = s;
    }
    return status;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    if (nvr && (!vr || !value)) return fmi2Error;
    fmi2Status status = fmi2OK;
    char* base = (char*)&inst->M;
    for (size_t i = 0; i < nvr; ++i) {
        if (!valid_vr(inst, vr[i], 1, "fmi2SetInteger") || !settable(inst, vr[i], "fmi2SetInteger")) return fmi2Error;
        int* slot = (int*)(base + VAR_OFFSET[vr[i]]);
        const int old = *slot;
        *slot = value[i];
        fmi2Status s = after_set(inst, vr[i]);
        if (s > fmi2Warning) {
            *slot = old;
            return s;
        }
        if (s > status) status = s;
    }
    return status;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)vr;
    (void)value;
    if (nvr) {
        log_error(inst, "fmi2SetBoolean: this FMU has no Boolean variables");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)vr;
    (void)value;
    if (nvr) {
        log_error(inst, "fmi2SetString: this FMU has no String variables");
        return fmi2Error;
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* FMU state: a flat copy of everything but the instance name and callbacks                         */

typedef struct {
    unsigned magic;
    ModelData M;
    ModelState S;
    double time;
    Phase phase;
    int dirty, initialized;
    fmi2Status step_status;
} Snapshot;

#define SNAPSHOT_MAGIC 0x48594452u /* "HYDR" */

static void take(const ModelInstance* inst, Snapshot* s) {
    s->magic = SNAPSHOT_MAGIC;
    s->M = inst->M;
    s->S = inst->S;
    s->time = inst->time;
    s->phase = inst->phase;
    s->dirty = inst->dirty;
    s->initialized = inst->initialized;
    s->step_status = inst->step_status;
}

static void restore(ModelInstance* inst, const Snapshot* s) {
    inst->M = s->M;
    inst->S = s->S;
    inst->time = s->time;
    inst->phase = s->phase;
    inst->dirty = s->dirty;
    inst->initialized = s->initialized;
    inst->step_status = s->step_status;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) {
    CHECK_INSTANCE(c);
    if (!state) return fmi2Error;
    Snapshot* s = (Snapshot*)*state;
    if (!s) {
        s = (Snapshot*)malloc(sizeof(Snapshot));
        if (!s) return fmi2Error;
        *state = s;
    }
    take(inst, s);
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    CHECK_INSTANCE(c);
    const Snapshot* s = (const Snapshot*)state;
    if (!s || s->magic != SNAPSHOT_MAGIC) return fmi2Error;
    restore(inst, s);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) {
    ModelInstance* inst = (ModelInstance*)c;
    if (!inst || !state) return fmi2Error;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
    CHECK_INSTANCE(c);
    (void)state;
    if (!size) return fmi2Error;
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    CHECK_INSTANCE(c);
    if (!state || !bytes || size < sizeof(Snapshot)) return fmi2Error;
    memcpy(bytes, state, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state) {
    CHECK_INSTANCE(c);
    if (!bytes || !state || size != sizeof(Snapshot)) return fmi2Error;
    Snapshot tmp;
    memcpy(&tmp, bytes, sizeof tmp);
    if (tmp.magic != SNAPSHOT_MAGIC) {
        log_error(inst, "fmi2DeSerializeFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    if (!*state) {
        *state = malloc(sizeof(Snapshot));
        if (!*state) return fmi2Error;
    }
    memcpy(*state, &tmp, sizeof tmp);
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK_INSTANCE(c);
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    log_error(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ------------------------------------------------------------------------------------------------ */
/* Model Exchange                                                                                   */

#define REQUIRE_ME(fn)                                                                                        \
    if (inst->type != fmi2ModelExchange) {                                                                    \
        log_error(inst, "%s: only for Model Exchange instances", fn);                                         \
        return fmi2Error;                                                                                     \
    }

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2EnterEventMode");
    if (inst->phase != PHASE_CONTINUOUS && inst->phase != PHASE_EVENT) return bad_phase(inst, "fmi2EnterEventMode");
    inst->phase = PHASE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2NewDiscreteStates");
    if (inst->phase != PHASE_EVENT) return bad_phase(inst, "fmi2NewDiscreteStates");
    if (!info) return fmi2Error;
    refresh_outputs(inst);
    (void)model_event_update(inst); /* discrete outputs only: the continuous states are never reinitialised */
    inst->dirty = 1;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2EnterContinuousTimeMode");
    if (inst->phase != PHASE_EVENT) return bad_phase(inst, "fmi2EnterContinuousTimeMode");
    inst->phase = PHASE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2SetTime");
    inst->time = time;
    inst->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2SetContinuousStates");
    if (nx != MODEL_NX || (nx && !x)) {
        log_error(inst, "fmi2SetContinuousStates: expected %d states, got %zu", MODEL_NX, nx);
        return fmi2Error;
    }
    char* base = (char*)&inst->M;
    for (size_t i = 0; i < nx; ++i) *(double*)(base + STATE_OFFSET[i]) = x[i];
    inst->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2GetContinuousStates");
    if (nx != MODEL_NX || (nx && !x)) return fmi2Error;
    const char* base = (const char*)&inst->M;
    for (size_t i = 0; i < nx; ++i) x[i] = *(const double*)(base + STATE_OFFSET[i]);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2GetNominalsOfContinuousStates");
    if (nx != MODEL_NX || (nx && !x_nominal)) return fmi2Error;
    for (size_t i = 0; i < nx; ++i) x_nominal[i] = STATE_NOMINAL[i];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2GetDerivatives");
    if (nx != MODEL_NX || (nx && !derivatives)) return fmi2Error;
    if (!inst->initialized) return bad_phase(inst, "fmi2GetDerivatives");
    model_derivatives(inst, derivatives);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    CHECK_INSTANCE(c);
    REQUIRE_ME("fmi2GetEventIndicators");
    if (ni != MODEL_NZ || (ni && !eventIndicators)) return fmi2Error;
    if (ni) model_event_indicators(inst, eventIndicators);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* Co-Simulation                                                                                    */

#define REQUIRE_CS(fn)                                                                                        \
    if (inst->type != fmi2CoSimulation) {                                                                     \
        log_error(inst, "%s: only for Co-Simulation instances", fn);                                          \
        return fmi2Error;                                                                                     \
    }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr) {
        log_error(inst, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr) {
        log_error(inst, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
        return fmi2Error;
    }
    return fmi2OK;
}

#ifdef MODEL_RATE_SENSITIVITY
/* The step-mean torque's sensitivity to the joint rate over the coming step, c = -d torque_mean / d omega, by central
 * difference: the step taken from the current state on two copies of the instance with omega +- delta (delta = the
 * input sensitivity_delta). The master's interface damper (cosim/interface_damping.py) otherwise takes these two
 * steps itself through fmi2SetFMUstate; here they cost no FMI calls. A copy logs as the instance does, and its
 * worst status is returned in *status. 0 where delta is not > 0. */
static double rate_sensitivity(const ModelInstance* inst, double h, fmi2Status* status) {
    const double delta = inst->M.sensitivity_delta;
    *status = fmi2OK;
    if (!(delta > 0.0) || !isfinite(delta)) return 0.0;
    double tau[2];
    for (int k = 0; k < 2; ++k) {
        ModelInstance probe = *inst; /* plain data (ModelData, ModelState): the copy shares nothing it writes */
        probe.M.omega = inst->M.omega + (k ? -delta : delta);
        const fmi2Status s = model_do_step(&probe, h);
        if (s > *status) *status = s;
        tau[k] = probe.M.torque_mean;
    }
    return -(tau[0] - tau[1]) / (2.0 * delta);
}
#endif

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    CHECK_INSTANCE(c);
    REQUIRE_CS("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (inst->phase != PHASE_STEP) return bad_phase(inst, "fmi2DoStep");
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        log_error(inst, "fmi2DoStep: communication step size must be finite and > 0, got %g", communicationStepSize);
        return fmi2Error;
    }
    const double tol = 1e-9 * fmax(1.0, fabs(inst->time));
    if (fabs(currentCommunicationPoint - inst->time) > tol) {
        log_error(inst, "fmi2DoStep: current communication point %.17g differs from the FMU time %.17g",
                  currentCommunicationPoint, inst->time);
        return fmi2Error;
    }
#ifdef MODEL_RATE_SENSITIVITY
    fmi2Status probed;
    const double rate_sens = rate_sensitivity(inst, communicationStepSize, &probed);
    fmi2Status s = model_do_step(inst, communicationStepSize);
    M(torque_mean_rate_sensitivity) = rate_sens;
    if (probed > s) s = probed;
#else
    fmi2Status s = model_do_step(inst, communicationStepSize);
#endif
    inst->time = currentCommunicationPoint + communicationStepSize;
    inst->step_status = s;
    if (s > fmi2Warning) inst->phase = PHASE_ERROR;
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_INSTANCE(c);
    log_error(inst, "fmi2CancelStep: doStep never returns fmi2Pending");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    CHECK_INSTANCE(c);
    if (s != fmi2DoStepStatus || !value) return fmi2Discard;
    *value = inst->step_status;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    CHECK_INSTANCE(c);
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    CHECK_INSTANCE(c);
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    CHECK_INSTANCE(c);
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    CHECK_INSTANCE(c);
    (void)s;
    (void)value;
    return fmi2Discard;
}
