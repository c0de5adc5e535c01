/* CablePlatform: the FMI 3.0 glue (Model Exchange and Co-Simulation in one binary).
 *
 * The FMI 3.0 entry points over the shared glue (glue.c), beside fmi2.c; all physics is in
 * model.c. Every rejected call returns fmi3Error (or fmi3Fatal) with a log message naming what is
 * wrong; a freed, foreign or NULL handle gets fmi3Error and no message, and fmi3FreeInstance of
 * one is a no-op.
 *
 * FMI 3.0 specifics: value references are unique over all variables (Float64 0..N_REALS-1 as in
 * FMI 2.0, time = FMI3_VR_TIME, then Int32 and Boolean from FMI3_VR_INTEGER_BASE and
 * FMI3_VR_BOOLEAN_BASE); there are no memory callbacks (calloc/free); Co-Simulation has no
 * event mode (hasEventMode = false: eventModeUsed is refused) and never returns early;
 * variable types the model has none of (Float32, the other integer types, String, Binary,
 * Clock) answer an error naming the type unless no value reference is passed. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "glue.h"

const uint32_t GLUE_FMU_STATE_MAGIC = 0xCAB1E5A3UL;

#define SET_PHASES (ST_INSTANTIATED | ST_INIT | ST_RUNNING)

/* The FMI 3.0 logger takes the message as plain text. */
static void emit3(const Instance *c, int status, const char *category, const char *text) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)c->host_logger;
    if (logger) logger(c->env, (fmi3Status)status, category, text);
}

#define LIVE(instance) glue_live(instance)

/* nValues must equal nValueReferences: every variable of this model is a scalar. */
static int scalar_count(Instance *c, const char *fn, size_t nvr, size_t n_values) {
    if (!c) return 1;
    if (n_values == nvr) return 0;
    glue_fail(c, GLUE_ERROR, "%s: nValues = %zu, but the %zu value references are all scalars",
              fn, n_values, nvr);
    return 1;
}

/* ------------------------------------------------------------------ common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    return glue_set_debug_logging(LIVE(instance), "fmi3SetDebugLogging", loggingOn, categories,
                                  nCategories);
}

static void instantiate_error(fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                              const char *text) {
    if (log) log(env, fmi3Error, "logStatusError", text);
}

static fmi3Instance instantiate(const char *fn, int type, fmi3String instanceName,
                                fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                const char *refused) {
    char text[300];
    const char *error = refused;
    if (!error && (!instanceName || !instanceName[0])) error = "instanceName is empty";
    if (!error && (!token || strcmp(token, MODEL_GUID) != 0))
        error = "the instantiationToken does not match this binary's modelDescription.xml";
    Instance *c = error ? NULL : glue_new(calloc, free);
    if (!error && (!c || glue_set_name(c, instanceName))) error = "out of memory";
    if (error) {
        if (c) free(c);
        snprintf(text, sizeof text, "%s: %s", fn, error);
        instantiate_error(env, log, text);
        return NULL;
    }
    c->emit = emit3;
    c->host_logger = (void (*)(void))log;
    c->env = env;
    glue_register(c, type, loggingOn);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath, (void)visible;
    return instantiate("fmi3InstantiateModelExchange", GLUE_ME, instanceName, instantiationToken,
                       loggingOn, instanceEnvironment, logMessage, NULL);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath, (void)visible, (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    /* earlyReturnAllowed is fine either way: doStep never returns early */
    (void)earlyReturnAllowed;
    const char *refused =
        eventModeUsed ? "eventModeUsed is true, but this FMU has no event mode in Co-Simulation "
                        "(hasEventMode = false)"
        : nRequiredIntermediateVariables > 0
            ? "requiredIntermediateVariables given, but this FMU provides no intermediate "
              "update (providesIntermediateUpdate = false)"
            : NULL;
    return instantiate("fmi3InstantiateCoSimulation", GLUE_COSIM, instanceName, instantiationToken,
                       loggingOn, instanceEnvironment, logMessage, refused);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    instantiate_error(instanceEnvironment, logMessage,
                      "fmi3InstantiateScheduledExecution: this FMU offers Model Exchange and "
                      "Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { glue_free_instance(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *c = LIVE(instance);
    const char *fn = "fmi3EnterInitializationMode";
    (void)toleranceDefined, (void)tolerance;
    if (glue_not_allowed(c, fn, ST_INSTANTIATED)) return fmi3Error;
    if (glue_setup(c, fn, startTime, stopTimeDefined, stopTime) != GLUE_OK) return fmi3Error;
    return glue_enter_initialization(c, fn);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return glue_exit_initialization(LIVE(instance), "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return glue_enter_event_mode(LIVE(instance), "fmi3EnterEventMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return glue_terminate(LIVE(instance), "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance) { return glue_reset(LIVE(instance), "fmi3Reset"); }

/* ------------------------------------------------------------------ getters and setters */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Instance *c = LIVE(instance);
    if (scalar_count(c, "fmi3GetFloat64", nvr, nValues)) return fmi3Error;
    return glue_get_reals(c, "fmi3GetFloat64", vr, nvr, values, 1);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *c = LIVE(instance);
    if (scalar_count(c, "fmi3SetFloat64", nvr, nValues)) return fmi3Error;
    return glue_set_reals(c, "fmi3SetFloat64", vr, nvr, values, 1);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    Instance *c = LIVE(instance);
    if (scalar_count(c, "fmi3GetInt32", nvr, nValues)) return fmi3Error;
    return glue_get_integers(c, "fmi3GetInt32", vr, nvr, values, FMI3_VR_INTEGER_BASE);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    Instance *c = LIVE(instance);
    if (scalar_count(c, "fmi3SetInt32", nvr, nValues)) return fmi3Error;
    return glue_set_integers(c, "fmi3SetInt32", vr, nvr, values, FMI3_VR_INTEGER_BASE);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    Instance *c = LIVE(instance);
    if (scalar_count(c, "fmi3GetBoolean", nvr, nValues)) return fmi3Error;
    if (glue_check_get_booleans(c, "fmi3GetBoolean", vr, nvr, values, FMI3_VR_BOOLEAN_BASE) !=
        GLUE_OK)
        return fmi3Error;
    for (size_t n = 0; n < nvr; n++) values[n] = c->d.b[vr[n] - FMI3_VR_BOOLEAN_BASE] != 0;
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *c = LIVE(instance);
    if (scalar_count(c, "fmi3SetBoolean", nvr, nValues)) return fmi3Error;
    return glue_set_booleans(c, "fmi3SetBoolean", vr, nvr, values, FMI3_VR_BOOLEAN_BASE);
}

/* Types the model has none of. */
#define NO_GET(Type, CType)                                                                    \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             CType values[], size_t nValues) {                                 \
        (void)values, (void)nValues;                                                           \
        return glue_no_variables(LIVE(instance), "fmi3Get" #Type, ST_ANY_BUT_FATAL, vr, nvr,   \
                                 #Type);                                                       \
    }
#define NO_SET(Type, CType)                                                                    \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             const CType values[], size_t nValues) {                           \
        (void)values, (void)nValues;                                                           \
        return glue_no_variables(LIVE(instance), "fmi3Set" #Type, SET_PHASES, vr, nvr, #Type); \
    }
#define NO_TYPE(Type, CType) NO_GET(Type, CType) NO_SET(Type, CType)

NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)
NO_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    return glue_no_variables(LIVE(instance), "fmi3GetBinary", ST_ANY_BUT_FATAL, vr, nvr,
                             "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    return glue_no_variables(LIVE(instance), "fmi3SetBinary", SET_PHASES, vr, nvr, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)values;
    return glue_no_variables(LIVE(instance), "fmi3GetClock", ST_ANY_BUT_FATAL, vr, nvr, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)values;
    return glue_no_variables(LIVE(instance), "fmi3SetClock", SET_PHASES, vr, nvr, "Clock");
}

/* A function this FMU does not provide (its capability flag is false or absent). */
static fmi3Status not_provided(Instance *c, const char *fn, const char *why) {
    if (!c) return fmi3Error;
    return glue_fail(c, GLUE_ERROR, "%s is not provided: %s", fn, why);
}

#define CLOCKS "the model has no clocks"

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    return not_provided(LIVE(instance), "fmi3GetNumberOfVariableDependencies",
                        "read the dependencies from modelDescription.xml");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents;
    (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies;
    return not_provided(LIVE(instance), "fmi3GetVariableDependencies",
                        "read the dependencies from modelDescription.xml");
}

/* ------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    return glue_get_state(LIVE(instance), "fmi3GetFMUState", state);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    return glue_set_state(LIVE(instance), "fmi3SetFMUState", state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    return glue_free_state(LIVE(instance), "fmi3FreeFMUState", state);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size) {
    return glue_serialized_size(LIVE(instance), "fmi3SerializedFMUStateSize", state, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state,
                                 fmi3Byte serializedState[], size_t size) {
    return glue_serialize(LIVE(instance), "fmi3SerializeFMUState", state,
                          (unsigned char *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *state) {
    return glue_deserialize(LIVE(instance), "fmi3DeserializeFMUState",
                            (const unsigned char *)serializedState, size, state);
}

/* ------------------------------------------------------------------ derivatives, clocks */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    return not_provided(LIVE(instance), "fmi3GetDirectionalDerivative",
                        "providesDirectionalDerivatives is false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    return not_provided(LIVE(instance), "fmi3GetAdjointDerivative",
                        "providesAdjointDerivatives is false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_provided(LIVE(instance), "fmi3EnterConfigurationMode",
                        "the model has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return not_provided(LIVE(instance), "fmi3ExitConfigurationMode",
                        "the model has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    return not_provided(LIVE(instance), "fmi3GetIntervalDecimal", CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    return not_provided(LIVE(instance), "fmi3GetIntervalFraction", CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    return not_provided(LIVE(instance), "fmi3GetShiftDecimal", CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return not_provided(LIVE(instance), "fmi3GetShiftFraction", CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr, (void)nvr, (void)intervals;
    return not_provided(LIVE(instance), "fmi3SetIntervalDecimal", CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return not_provided(LIVE(instance), "fmi3SetIntervalFraction", CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    return not_provided(LIVE(instance), "fmi3SetShiftDecimal", CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return not_provided(LIVE(instance), "fmi3SetShiftFraction", CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_provided(LIVE(instance), "fmi3EvaluateDiscreteStates",
                        "providesEvaluateDiscreteStates is false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    Instance *c = LIVE(instance);
    if (glue_check_event_update(c, "fmi3UpdateDiscreteStates") != GLUE_OK) return fmi3Error;
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return glue_fail(c, GLUE_ERROR, "fmi3UpdateDiscreteStates: NULL output argument");
    /* no discrete states, no time events */
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return glue_enter_continuous_time_mode(LIVE(instance), "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (glue_check_completed_integrator_step(LIVE(instance), "fmi3CompletedIntegratorStep",
                                             enterEventMode, terminateSimulation) != GLUE_OK)
        return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    return glue_set_time(LIVE(instance), "fmi3SetTime", time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    return glue_set_continuous_states(LIVE(instance), "fmi3SetContinuousStates",
                                      continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    return glue_get_derivatives(LIVE(instance), "fmi3GetContinuousStateDerivatives", derivatives,
                                nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    (void)eventIndicators;
    return glue_get_event_indicators(LIVE(instance), "fmi3GetEventIndicators", nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    return glue_get_continuous_states(LIVE(instance), "fmi3GetContinuousStates",
                                      continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    return glue_get_nominals(LIVE(instance), "fmi3GetNominalsOfContinuousStates", nominals,
                             nContinuousStates);
}

/* The sizes a Model Exchange importer allocates its arrays with. */
static fmi3Status report_count(Instance *c, const char *fn, size_t *out, size_t value) {
    if (GLUE_ME_ONLY(c, fn)) return fmi3Error;
    if (!out) return glue_fail(c, GLUE_ERROR, "%s: NULL output argument", fn);
    *out = value;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    return report_count(LIVE(instance), "fmi3GetNumberOfEventIndicators", nEventIndicators, 0);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    return report_count(LIVE(instance), "fmi3GetNumberOfContinuousStates", nContinuousStates,
                        N_STATES);
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    Instance *c = LIVE(instance);
    if (GLUE_COSIM_ONLY(c, "fmi3EnterStepMode")) return fmi3Error;
    /* Step Mode follows initialization directly: there is no event mode to leave */
    return glue_fail(c, GLUE_ERROR,
                     "fmi3EnterStepMode: this FMU has no event mode in Co-Simulation "
                     "(hasEventMode = false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    return not_provided(LIVE(instance), "fmi3GetOutputDerivatives",
                        "maxOutputDerivativeOrder is 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *c = LIVE(instance);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (GLUE_COSIM_ONLY(c, "fmi3DoStep")) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return glue_fail(c, GLUE_ERROR, "fmi3DoStep: NULL output argument");
    const int status =
        glue_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = c->d.time; /* the end of the step, or where a failed step started */
    return status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    return not_provided(LIVE(instance), "fmi3ActivateModelPartition",
                        "this FMU offers no Scheduled Execution");
}
