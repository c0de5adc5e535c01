/* CablePlatform: the FMI 2.0 glue (Model Exchange and Co-Simulation in one binary).
 *
 * Owns the FMI state machine, argument checks and logging; all physics is in model.c. Every
 * rejected call returns fmi2Error (or fmi2Fatal) with a log message naming what is wrong. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2, /* Co-Simulation */
    ST_EVENT = 1 << 3,         /* Model Exchange */
    ST_CONTINUOUS = 1 << 4,    /* Model Exchange */
    ST_TERMINATED = 1 << 5,
    ST_ERROR = 1 << 6,
    ST_FATAL = 1 << 7
} Phase;

#define ST_RUNNING (ST_STEP_COMPLETE | ST_EVENT | ST_CONTINUOUS)
#define ST_ANY_BUT_FATAL (~ST_FATAL)

typedef struct {
    ModelData d;
    fmi2CallbackFunctions cb;
    char name[256];
    fmi2Type type;
    int phase;
    int logging;
} Instance;

typedef struct {
    unsigned long magic;
    unsigned long size;
    char guid[64];
    ModelData d;
    int phase;
} Snapshot;

#define SNAPSHOT_MAGIC 0xCAB1E5A7UL

/* ------------------------------------------------------------------ logging */

static void emit(Instance *c, fmi2Status status, const char *category, const char *text) {
    if (!c || !c->cb.logger) return;
    char clean[1200];
    size_t n = 0;
    for (; text[n] && n < sizeof clean - 1; n++) clean[n] = text[n] == '%' || text[n] == '#' ? '?' : text[n];
    clean[n] = 0;
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, clean);
}

static void logv(Instance *c, fmi2Status status, const char *fmt, va_list ap) {
    char buf[1200];
    vsnprintf(buf, sizeof buf, fmt, ap);
    if (status == fmi2OK && !c->logging) return;
    emit(c, status, status == fmi2OK ? "logAll" : status == fmi2Warning ? "logStatusWarning"
                                                                         : "logStatusError",
         buf);
}

static fmi2Status fail(Instance *c, fmi2Status status, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static fmi2Status fail(Instance *c, fmi2Status status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    logv(c, status, fmt, ap);
    va_end(ap);
    if (status == fmi2Error) c->phase = ST_ERROR;
    if (status == fmi2Fatal) c->phase = ST_FATAL;
    return status;
}

static void model_log(void *ctx, int is_error, const char *message) {
    Instance *c = (Instance *)ctx;
    if (is_error)
        emit(c, fmi2Error, "logStatusError", message);
    else if (c->logging)
        emit(c, fmi2OK, "logAll", message);
}

static const char *phase_name(int phase) {
    switch (phase) {
        case ST_INSTANTIATED: return "instantiated";
        case ST_INIT: return "initialization mode";
        case ST_STEP_COMPLETE: return "step complete";
        case ST_EVENT: return "event mode";
        case ST_CONTINUOUS: return "continuous-time mode";
        case ST_TERMINATED: return "terminated";
        case ST_ERROR: return "error";
        default: return "fatal";
    }
}

/* Checks that the call is allowed in the current phase; logs and returns nonzero if not. */
static int not_allowed(Instance *c, const char *fn, int allowed) {
    if (!c) return 1;
    if (c->phase & allowed) return 0;
    const int was = c->phase;
    if (was == ST_FATAL) return 1;
    fail(c, fmi2Error, "%s is not allowed in %s", fn, phase_name(was));
    return 1;
}

static int null_array(Instance *c, const char *fn, const void *p, size_t n) {
    if (n > 0 && !p) {
        fail(c, fmi2Error, "%s: array argument is NULL with %zu elements", fn, n);
        return 1;
    }
    return 0;
}

/* ------------------------------------------------------------------ lazy computations */

static fmi2Status ensure_initialized(Instance *c) {
    if (c->d.initialized) return fmi2OK;
    if (model_initialize(&c->d, model_log, c)) {
        c->phase = ST_ERROR;
        return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status ensure_outputs(Instance *c) {
    if (c->phase == ST_INSTANTIATED || c->phase == ST_ERROR || c->phase == ST_TERMINATED)
        return fmi2OK;
    if (c->phase == ST_INIT) {
        if (ensure_initialized(c) != fmi2OK) return fmi2Error;
    }
    if (!c->d.outputs_valid && c->d.initialized) model_outputs(&c->d);
    return fmi2OK;
}

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SetDebugLogging", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (null_array(c, "fmi2SetDebugLogging", categories, nCategories)) return fmi2Error;
    c->logging = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    Instance *c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!c) return NULL;
    memset(c, 0, sizeof *c);
    c->cb = *functions;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "CablePlatform");
    c->logging = loggingOn ? 1 : 0;
    c->type = fmuType;
    if (!instanceName || !instanceName[0]) {
        emit(c, fmi2Error, "logStatusError", "fmi2Instantiate: instanceName is empty");
        functions->freeMemory(c);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        emit(c, fmi2Error, "logStatusError", "fmi2Instantiate: unknown fmuType");
        functions->freeMemory(c);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        emit(c, fmi2Error, "logStatusError",
             "fmi2Instantiate: the GUID does not match this binary's modelDescription.xml");
        functions->freeMemory(c);
        return NULL;
    }
    model_reset(&c->d);
    c->phase = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return;
    fmi2CallbackFreeMemory release = c->cb.freeMemory;
    memset(c, 0, sizeof *c);
    release(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    if (not_allowed(c, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime))
        return fail(c, fmi2Error, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(c, fmi2Error, "fmi2SetupExperiment: stopTime = %g is before startTime = %g",
                    stopTime, startTime);
    c->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    c->phase = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    if (ensure_initialized(c) != fmi2OK) return fmi2Error;
    model_outputs(&c->d);
    c->phase = c->type == fmi2CoSimulation ? ST_STEP_COMPLETE : ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2Terminate", ST_RUNNING | ST_ERROR)) return fmi2Error;
    c->phase = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2Reset", ST_ANY_BUT_FATAL)) return fmi2Error;
    model_reset(&c->d);
    c->phase = ST_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------ getters */

#define GET_PHASES ST_ANY_BUT_FATAL

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2GetReal", GET_PHASES)) return fmi2Error;
    if (null_array(c, "fmi2GetReal", vr, nvr) || null_array(c, "fmi2GetReal", value, nvr))
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++)
        if (vr[n] >= N_REALS)
            return fail(c, fmi2Error, "fmi2GetReal: value reference %u is out of range (0..%d)",
                        vr[n], N_REALS - 1);
    if (ensure_outputs(c) != fmi2OK) return fmi2Error;
    for (size_t n = 0; n < nvr; n++) value[n] = c->d.r[vr[n]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2GetInteger", GET_PHASES)) return fmi2Error;
    if (null_array(c, "fmi2GetInteger", vr, nvr) || null_array(c, "fmi2GetInteger", value, nvr))
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++) {
        if (vr[n] >= N_INTEGERS)
            return fail(c, fmi2Error,
                        "fmi2GetInteger: value reference %u is out of range (0..%d)", vr[n],
                        N_INTEGERS - 1);
        value[n] = c->d.i[vr[n]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2GetBoolean", GET_PHASES)) return fmi2Error;
    if (null_array(c, "fmi2GetBoolean", vr, nvr) || null_array(c, "fmi2GetBoolean", value, nvr))
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++)
        if (vr[n] >= N_BOOLEANS)
            return fail(c, fmi2Error,
                        "fmi2GetBoolean: value reference %u is out of range (0..%d)", vr[n],
                        N_BOOLEANS - 1);
    if (ensure_outputs(c) != fmi2OK) return fmi2Error;
    for (size_t n = 0; n < nvr; n++) value[n] = c->d.b[vr[n]] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Instance *c = (Instance *)comp;
    (void)value;
    if (not_allowed(c, "fmi2GetString", GET_PHASES)) return fmi2Error;
    if (nvr > 0)
        return fail(c, fmi2Error, "fmi2GetString: the model has no String variables (vr %u)",
                    vr ? vr[0] : 0u);
    return fmi2OK;
}

/* ------------------------------------------------------------------ setters */

static int settable(Instance *c, const char *fn, unsigned kind, const char *name) {
    if (kind == KIND_PARAMETER) {
        if (c->phase & (ST_INSTANTIATED | ST_INIT)) return 1;
        fail(c, fmi2Error, "%s: parameter %s can only be set before initialization ends (now %s)",
             fn, name, phase_name(c->phase));
        return 0;
    }
    if (kind == KIND_INPUT) {
        if (c->phase & (ST_INSTANTIATED | ST_INIT | ST_RUNNING)) return 1;
        fail(c, fmi2Error, "%s: input %s cannot be set in %s", fn, name, phase_name(c->phase));
        return 0;
    }
    fail(c, fmi2Error, "%s: %s is %s and cannot be set", fn, name,
         kind == KIND_CALCULATED ? "a calculated parameter"
         : kind == KIND_STATE    ? "a state (use fmi2SetContinuousStates in Model Exchange)"
                                 : "computed by the model");
    return 0;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    char msg[512];
    if (not_allowed(c, "fmi2SetReal", ST_INSTANTIATED | ST_INIT | ST_RUNNING)) return fmi2Error;
    if (null_array(c, "fmi2SetReal", vr, nvr) || null_array(c, "fmi2SetReal", value, nvr))
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++) {
        if (vr[n] >= N_REALS)
            return fail(c, fmi2Error, "fmi2SetReal: value reference %u is out of range (0..%d)",
                        vr[n], N_REALS - 1);
        if (!settable(c, "fmi2SetReal", REAL_KIND[vr[n]], REAL_NAMES[vr[n]])) return fmi2Error;
        if (model_check_real(vr[n], value[n], msg, sizeof msg))
            return fail(c, fmi2Error, "fmi2SetReal: %s", msg);
    }
    for (size_t n = 0; n < nvr; n++) {
        if (REAL_KIND[vr[n]] == KIND_PARAMETER) c->d.initialized = 0;
        c->d.r[vr[n]] = value[n];
    }
    c->d.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SetInteger", ST_INSTANTIATED | ST_INIT | ST_RUNNING)) return fmi2Error;
    if (null_array(c, "fmi2SetInteger", vr, nvr) || null_array(c, "fmi2SetInteger", value, nvr))
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++) {
        if (vr[n] >= N_INTEGERS)
            return fail(c, fmi2Error,
                        "fmi2SetInteger: value reference %u is out of range (0..%d)", vr[n],
                        N_INTEGERS - 1);
        if (!settable(c, "fmi2SetInteger", INTEGER_KIND[vr[n]], INTEGER_NAMES[vr[n]]))
            return fmi2Error;
        if (value[n] < INTEGER_MIN[vr[n]] || value[n] > INTEGER_MAX[vr[n]])
            return fail(c, fmi2Error, "fmi2SetInteger: %s = %d is outside %d..%d",
                        INTEGER_NAMES[vr[n]], value[n], INTEGER_MIN[vr[n]], INTEGER_MAX[vr[n]]);
    }
    for (size_t n = 0; n < nvr; n++) c->d.i[vr[n]] = value[n];
    c->d.initialized = 0;
    c->d.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SetBoolean", ST_INSTANTIATED | ST_INIT | ST_RUNNING)) return fmi2Error;
    if (null_array(c, "fmi2SetBoolean", vr, nvr) || null_array(c, "fmi2SetBoolean", value, nvr))
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++) {
        if (vr[n] >= N_BOOLEANS)
            return fail(c, fmi2Error,
                        "fmi2SetBoolean: value reference %u is out of range (0..%d)", vr[n],
                        N_BOOLEANS - 1);
        if (!settable(c, "fmi2SetBoolean", BOOLEAN_KIND[vr[n]], BOOLEAN_NAMES[vr[n]]))
            return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Instance *c = (Instance *)comp;
    (void)value;
    if (not_allowed(c, "fmi2SetString", ST_INSTANTIATED | ST_INIT | ST_RUNNING)) return fmi2Error;
    if (nvr > 0)
        return fail(c, fmi2Error, "fmi2SetString: the model has no String variables (vr %u)",
                    vr ? vr[0] : 0u);
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2GetFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!state) return fail(c, fmi2Error, "fmi2GetFMUstate: FMUstate pointer is NULL");
    Snapshot *s = (Snapshot *)*state;
    if (!s) s = (Snapshot *)c->cb.allocateMemory(1, sizeof(Snapshot));
    if (!s) return fail(c, fmi2Error, "fmi2GetFMUstate: out of memory");
    s->magic = SNAPSHOT_MAGIC;
    s->size = sizeof(Snapshot);
    snprintf(s->guid, sizeof s->guid, "%s", MODEL_GUID);
    s->d = c->d;
    s->phase = c->phase;
    *state = s;
    return fmi2OK;
}

static int snapshot_ok(const Snapshot *s) {
    return s && s->magic == SNAPSHOT_MAGIC && s->size == sizeof(Snapshot) &&
           strncmp(s->guid, MODEL_GUID, sizeof s->guid) == 0;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SetFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    const Snapshot *s = (const Snapshot *)state;
    if (!snapshot_ok(s))
        return fail(c, fmi2Error, "fmi2SetFMUstate: not an FMU state of this model");
    c->d = s->d;
    c->phase = s->phase;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2FreeFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!state || !*state) return fmi2OK;
    Snapshot *s = (Snapshot *)*state;
    if (!snapshot_ok(s))
        return fail(c, fmi2Error, "fmi2FreeFMUstate: not an FMU state of this model");
    s->magic = 0;
    c->cb.freeMemory(s);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SerializedFMUstateSize", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!size || !snapshot_ok((const Snapshot *)state))
        return fail(c, fmi2Error, "fmi2SerializedFMUstateSize: invalid FMU state or size pointer");
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte data[],
                                 size_t size) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SerializeFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!data || !snapshot_ok((const Snapshot *)state) || size < sizeof(Snapshot))
        return fail(c, fmi2Error,
                    "fmi2SerializeFMUstate: invalid FMU state, or buffer of %zu bytes smaller "
                    "than %zu",
                    size, sizeof(Snapshot));
    memcpy(data, state, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte data[], size_t size,
                                   fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2DeSerializeFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!data || !state || size != sizeof(Snapshot))
        return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes is not a state of %zu bytes",
                    size, sizeof(Snapshot));
    Snapshot tmp;
    memcpy(&tmp, data, sizeof tmp);
    if (!snapshot_ok(&tmp))
        return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: data is not an FMU state of this model");
    Snapshot *s = (Snapshot *)c->cb.allocateMemory(1, sizeof(Snapshot));
    if (!s) return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    *s = tmp;
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Instance *c = (Instance *)comp;
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2GetDirectionalDerivative is not provided");
}

/* ------------------------------------------------------------------ Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2EnterEventMode", ST_EVENT | ST_CONTINUOUS)) return fmi2Error;
    c->phase = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2NewDiscreteStates", ST_EVENT)) return fmi2Error;
    if (!info) return fail(c, fmi2Error, "fmi2NewDiscreteStates: eventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2EnterContinuousTimeMode", ST_EVENT)) return fmi2Error;
    c->phase = ST_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    Instance *c = (Instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (not_allowed(c, "fmi2CompletedIntegratorStep", ST_CONTINUOUS)) return fmi2Error;
    if (!enterEventMode || !terminateSimulation)
        return fail(c, fmi2Error, "fmi2CompletedIntegratorStep: NULL output argument");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SetTime", ST_EVENT | ST_CONTINUOUS)) return fmi2Error;
    if (!isfinite(time)) return fail(c, fmi2Error, "fmi2SetTime: time = %g is not finite", time);
    c->d.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2SetContinuousStates", ST_EVENT | ST_CONTINUOUS)) return fmi2Error;
    if (nx != N_STATES || !x)
        return fail(c, fmi2Error, "fmi2SetContinuousStates: got %zu states, the model has %d", nx,
                    N_STATES);
    for (size_t n = 0; n < nx; n++)
        if (!isfinite(x[n]))
            return fail(c, fmi2Error, "fmi2SetContinuousStates: %s = %g is not finite at t = %g",
                        REAL_NAMES[STATE_VR[n]], x[n], c->d.time);
    for (size_t n = 0; n < nx; n++) c->d.r[STATE_VR[n]] = x[n];
    c->d.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    Instance *c = (Instance *)comp;
    char msg[512];
    if (not_allowed(c, "fmi2GetDerivatives", ST_EVENT | ST_CONTINUOUS | ST_TERMINATED | ST_ERROR))
        return fmi2Error;
    if (nx != N_STATES || !dx)
        return fail(c, fmi2Error, "fmi2GetDerivatives: asked for %zu derivatives, the model has %d",
                    nx, N_STATES);
    if (model_derivatives(&c->d, msg, sizeof msg)) return fail(c, fmi2Error, "%s", msg);
    for (size_t n = 0; n < nx; n++) dx[n] = c->d.r[DERIVATIVE_VR[n]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t nz) {
    Instance *c = (Instance *)comp;
    (void)z;
    if (not_allowed(c, "fmi2GetEventIndicators", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (nz != 0)
        return fail(c, fmi2Error, "fmi2GetEventIndicators: the model has no event indicators (%zu asked)", nz);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2GetContinuousStates", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (nx != N_STATES || !x)
        return fail(c, fmi2Error, "fmi2GetContinuousStates: asked for %zu states, the model has %d",
                    nx, N_STATES);
    if (c->phase == ST_INIT && ensure_initialized(c) != fmi2OK) return fmi2Error;
    for (size_t n = 0; n < nx; n++) x[n] = c->d.r[STATE_VR[n]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2GetNominalsOfContinuousStates", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (nx != N_STATES || !x_nominal)
        return fail(c, fmi2Error,
                    "fmi2GetNominalsOfContinuousStates: asked for %zu, the model has %d", nx,
                    N_STATES);
    for (size_t n = 0; n < nx; n++) x_nominal[n] = STATE_NOMINAL[n];
    return fmi2OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *c = (Instance *)comp;
    char msg[512];
    (void)noSetPrior;
    if (not_allowed(c, "fmi2DoStep", ST_STEP_COMPLETE)) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h))
        return fail(c, fmi2Error, "fmi2DoStep: communication step size %g must be positive", h);
    if (!isfinite(t) || fabs(t - c->d.time) > 1e-9 * fmax(1.0, fabs(t)) + 1e-12)
        return fail(c, fmi2Error,
                    "fmi2DoStep: currentCommunicationPoint %.12g differs from the FMU time %.12g "
                    "(steps must follow each other)",
                    t, c->d.time);
    if (model_do_step(&c->d, h, msg, sizeof msg)) return fail(c, fmi2Error, "fmi2DoStep: %s", msg);
    c->d.time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2CancelStep: doStep never runs asynchronously");
}

static fmi2Status no_status(Instance *c, const char *fn) {
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "%s: no status of this kind", fn);
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return no_status((Instance *)comp, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = (Instance *)comp;
    if (not_allowed(c, "fmi2GetRealStatus", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (s != fmi2LastSuccessfulTime || !value) return no_status(c, "fmi2GetRealStatus");
    *value = c->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return no_status((Instance *)comp, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s, (void)value;
    return no_status((Instance *)comp, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return no_status((Instance *)comp, "fmi2GetStringStatus");
}
