/* CablePlatform: the FMI 2.0 glue (Model Exchange and Co-Simulation in one binary).
 *
 * The FMI 2.0 entry points over the shared glue (glue.c: registry, state machine, checks, values,
 * FMU states); all physics is in model.c. Every rejected call returns fmi2Error (or fmi2Fatal)
 * with a log message naming what is wrong; a freed, foreign or NULL handle gets fmi2Error and no
 * message (no logger is reachable), and fmi2FreeInstance of one is a no-op. */
#include <stdint.h>
#include <string.h>

#include "fmi2Functions.h"
#include "glue.h"

const uint32_t GLUE_FMU_STATE_MAGIC = 0xCAB1E5A7UL;

/* The FMI 2.0 logger takes the message as a printf format (and #vr# references): no
 * conversions may reach it. */
static void emit2(const Instance *c, int status, const char *category, const char *text) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->host_logger;
    if (!logger) return;
    char clean[1200];
    size_t n = 0;
    for (; text[n] && n < sizeof clean - 1; n++) clean[n] = text[n] == '%' || text[n] == '#' ? '?' : text[n];
    clean[n] = 0;
    logger(c->env, c->name, (fmi2Status)status, category, clean);
}

#define LIVE(comp) glue_live(comp)

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    return glue_set_debug_logging(LIVE(comp), "fmi2SetDebugLogging", loggingOn, categories,
                                  nCategories);
}

/* Instantiation errors have no instance yet: log through the callbacks directly. */
static void instantiate_error(const fmi2CallbackFunctions *f, fmi2String name, const char *text) {
    if (f && f->logger)
        f->logger(f->componentEnvironment, name ? name : "CablePlatform", fmi2Error,
                  "logStatusError", text);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;
    if (!functions->allocateMemory || !functions->freeMemory) {
        instantiate_error(functions, instanceName,
                          "fmi2Instantiate: allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    Instance *c = glue_new(functions->allocateMemory, functions->freeMemory);
    if (!c) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: out of memory");
        return NULL;
    }
    const char *error = NULL;
    if (!instanceName || !instanceName[0])
        error = "fmi2Instantiate: instanceName is empty";
    else if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)
        error = "fmi2Instantiate: unknown fmuType";
    else if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0)
        error = "fmi2Instantiate: the GUID does not match this binary's modelDescription.xml";
    else if (glue_set_name(c, instanceName))
        error = "fmi2Instantiate: out of memory";
    if (error) {
        functions->freeMemory(c);
        instantiate_error(functions, instanceName, error);
        return NULL;
    }
    c->emit = emit2;
    c->host_logger = (void (*)(void))functions->logger;
    c->env = functions->componentEnvironment;
    glue_register(c, fmuType == fmi2ModelExchange ? GLUE_ME : GLUE_COSIM, loggingOn);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) { glue_free_instance(comp); }

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    Instance *c = LIVE(comp);
    (void)toleranceDefined;
    (void)tolerance;
    if (glue_not_allowed(c, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    return glue_setup(c, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    return glue_enter_initialization(LIVE(comp), "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    return glue_exit_initialization(LIVE(comp), "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    return glue_terminate(LIVE(comp), "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component comp) { return glue_reset(LIVE(comp), "fmi2Reset"); }

/* ------------------------------------------------------------------ getters and setters */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return glue_get_reals(LIVE(comp), "fmi2GetReal", vr, nvr, value, 0);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return glue_get_integers(LIVE(comp), "fmi2GetInteger", vr, nvr, value, 0);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance *c = LIVE(comp);
    if (glue_check_get_booleans(c, "fmi2GetBoolean", vr, nvr, value, 0) != GLUE_OK)
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++) value[n] = c->d.b[vr[n]] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)value;
    return glue_no_variables(LIVE(comp), "fmi2GetString", ST_ANY_BUT_FATAL, vr, nvr, "String");
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return glue_set_reals(LIVE(comp), "fmi2SetReal", vr, nvr, value, 0);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return glue_set_integers(LIVE(comp), "fmi2SetInteger", vr, nvr, value, 0);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return glue_set_booleans(LIVE(comp), "fmi2SetBoolean", vr, nvr, value, 0);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)value;
    return glue_no_variables(LIVE(comp), "fmi2SetString", ST_INSTANTIATED | ST_INIT | ST_RUNNING,
                             vr, nvr, "String");
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    return glue_get_state(LIVE(comp), "fmi2GetFMUstate", state);
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    return glue_set_state(LIVE(comp), "fmi2SetFMUstate", state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    return glue_free_state(LIVE(comp), "fmi2FreeFMUstate", state);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    return glue_serialized_size(LIVE(comp), "fmi2SerializedFMUstateSize", state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte data[],
                                 size_t size) {
    return glue_serialize(LIVE(comp), "fmi2SerializeFMUstate", state, (unsigned char *)data,
                          size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte data[], size_t size,
                                   fmi2FMUstate *state) {
    return glue_deserialize(LIVE(comp), "fmi2DeSerializeFMUstate", (const unsigned char *)data,
                            size, state);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Instance *c = LIVE(comp);
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (!c) return fmi2Error;
    return glue_fail(c, fmi2Error, "fmi2GetDirectionalDerivative is not provided");
}

/* ------------------------------------------------------------------ Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    return glue_enter_event_mode(LIVE(comp), "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = LIVE(comp);
    if (glue_check_event_update(c, "fmi2NewDiscreteStates") != GLUE_OK) return fmi2Error;
    if (!info) return glue_fail(c, fmi2Error, "fmi2NewDiscreteStates: eventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    return glue_enter_continuous_time_mode(LIVE(comp), "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (glue_check_completed_integrator_step(LIVE(comp), "fmi2CompletedIntegratorStep",
                                             enterEventMode, terminateSimulation) != GLUE_OK)
        return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    return glue_set_time(LIVE(comp), "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    return glue_set_continuous_states(LIVE(comp), "fmi2SetContinuousStates", x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    return glue_get_derivatives(LIVE(comp), "fmi2GetDerivatives", dx, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t nz) {
    (void)z;
    return glue_get_event_indicators(LIVE(comp), "fmi2GetEventIndicators", nz);
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    return glue_get_continuous_states(LIVE(comp), "fmi2GetContinuousStates", x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    return glue_get_nominals(LIVE(comp), "fmi2GetNominalsOfContinuousStates", x_nominal, nx);
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Instance *c = LIVE(comp);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return glue_fail(c, fmi2Error, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    Instance *c = LIVE(comp);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return glue_fail(c, fmi2Error, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    return glue_do_step(LIVE(comp), "fmi2DoStep", t, h);
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance *c = LIVE(comp);
    if (!c) return fmi2Error;
    return glue_fail(c, fmi2Error, "fmi2CancelStep: doStep never runs asynchronously");
}

static fmi2Status no_status(Instance *c, const char *fn) {
    if (!c) return fmi2Error;
    return glue_fail(c, fmi2Error, "%s: no status of this kind", fn);
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return no_status(LIVE(comp), "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = LIVE(comp);
    if (GLUE_COSIM_ONLY(c, "fmi2GetRealStatus")) return fmi2Error;
    if (s != fmi2LastSuccessfulTime || !value) return no_status(c, "fmi2GetRealStatus");
    *value = c->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return no_status(LIVE(comp), "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s, (void)value;
    return no_status(LIVE(comp), "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return no_status(LIVE(comp), "fmi2GetStringStatus");
}
