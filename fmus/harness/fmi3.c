/* The FMI 3.0 adapter of the host (host.h): loading the binary, the callbacks, the calls. FMI 3.0
 * has no allocator callbacks: leaks and memory errors are the sanitizers' and valgrind's. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3.h"

static const char *const FN_NAMES[FN_COUNT] = {FMI3_FUNCTIONS(HOST_FN_NAME)};

/* FMI3_VR_TIME is N_REALS: the float value references are the Reals and time */
const FmiInfo FMI = {.host = "fmi3_host", .prefix = "fmi3", .version = 3,
                     .n_functions = FN_COUNT, .fn_names = FN_NAMES,
                     .fn_free_instance = FN_FreeInstance, .fn_terminate = FN_Terminate,
                     .n_floats = N_REALS + 1, .tracks_memory = 0, .run_model_exchange = 1};

Api api;

void fmi_load(const char *path) {
    host_open(path);
    FMI3_FUNCTIONS(HOST_FN_LOAD)
}

int fmi_takes_instance(int fn) {
    return fn != FN_GetVersion && fn != FN_InstantiateModelExchange &&
           fn != FN_InstantiateCoSimulation && fn != FN_InstantiateScheduledExecution &&
           fn != FN_FreeInstance;
}

/* ------------------------------------------------------------------ callbacks */

void checked_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    LogEnv *e = (LogEnv *)env;
    host_logger_calls++;
    if (!e) return;
    log_count(e, status, message);
    if (!category || !message) {
        e->bad_calls++;
        return;
    }
    log_show(status, category, message, 0);
}

/* Touches no global (as FMI 2.0's for the threads run). */
static void quiet_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                         fmi3String message) {
    if (env) ((LogEnv *)env)->messages++;
    log_show(status, category ? category : "?", message ? message : "(NULL)", 1);
}

Instance fmi_instantiate(const char *name, int me, const char *token, LogEnv *log, Callbacks cb) {
    fmi3LogMessageCallback logger = cb == CB_CHECKED ? checked_logger : quiet_logger;
    if (!token) token = MODEL_GUID;
    return me ? api.InstantiateModelExchange(name, token, "file:///nowhere/", fmi3False,
                                             fmi3False, log, logger)
              : api.InstantiateCoSimulation(name, token, "file:///nowhere/", fmi3False,
                                            fmi3False, fmi3False, fmi3False, NULL, 0, log,
                                            logger, NULL);
}

int fmi_refused(int k, LogEnv *log, const char **what) {
    switch (k) {
        case 0:
            *what = "eventModeUsed is refused with a message";
            return !api.InstantiateCoSimulation("d", MODEL_GUID, "", 0, 0, fmi3True, 0, NULL, 0,
                                                log, checked_logger, NULL);
        case 1:
            *what = "Scheduled Execution is refused with a message";
            return !api.InstantiateScheduledExecution("d", MODEL_GUID, "", 0, 0, log,
                                                      checked_logger, NULL, NULL, NULL);
        default: return -1;
    }
}

/* ------------------------------------------------------------------ calls */

void fmi_free(Instance c) { api.FreeInstance(c); }

int fmi_enter_init(Instance c, double start, int stop_defined, double stop) {
    return api.EnterInitializationMode(c, fmi3False, 0.0, start, stop_defined, stop);
}

int fmi_exit_init(Instance c) { return api.ExitInitializationMode(c); }

int fmi_set_nodes(Instance c, int nodes) {
    const fmi3ValueReference vr = FMI3_VR_INTEGER_BASE + VR_N_NODES;
    const fmi3Int32 n = nodes;
    return api.SetInt32(c, &vr, 1, &n, 1);
}

int fmi_get_floats(Instance c, const unsigned *vr, size_t n, double *v) {
    return api.GetFloat64(c, vr, n, v, n);
}

int fmi_set_floats(Instance c, const unsigned *vr, size_t n, const double *v) {
    return api.SetFloat64(c, vr, n, v, n);
}

int fmi_do_step(Instance c, double t, double h, int *flags, double *last) {
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    const fmi3Status st = api.DoStep(c, t, h, fmi3True, &event, &terminate, &early, last);
    *flags = event || terminate || early;
    return st;
}

int fmi_terminate(Instance c) { return api.Terminate(c); }
int fmi_reset(Instance c) { return api.Reset(c); }
int fmi_get_state(Instance c, FmuState *s) { return api.GetFMUState(c, s); }
int fmi_set_state(Instance c, FmuState s) { return api.SetFMUState(c, s); }
int fmi_free_state(Instance c, FmuState *s) { return api.FreeFMUState(c, s); }

int fmi_state_size(Instance c, FmuState s, size_t *size) {
    return api.SerializedFMUStateSize(c, s, size);
}

int fmi_serialize(Instance c, FmuState s, unsigned char *bytes, size_t size) {
    return api.SerializeFMUState(c, s, bytes, size);
}

int fmi_deserialize(Instance c, const unsigned char *bytes, size_t size, FmuState *s) {
    return api.DeserializeFMUState(c, bytes, size, s);
}

int fmi_enter_continuous(Instance c) {
    fmi3Boolean b[5];
    fmi3Float64 next = 0.0;
    const fmi3Status st = api.UpdateDiscreteStates(c, b, b + 1, b + 2, b + 3, b + 4, &next);
    return st != fmi3OK ? st : api.EnterContinuousTimeMode(c);
}

int fmi_n_states(Instance c, size_t *n) { return api.GetNumberOfContinuousStates(c, n); }
int fmi_get_states(Instance c, double *x, size_t n) { return api.GetContinuousStates(c, x, n); }
int fmi_get_derivatives(Instance c, double *dx, size_t n) {
    return api.GetContinuousStateDerivatives(c, dx, n);
}
int fmi_set_time(Instance c, double t) { return api.SetTime(c, t); }
int fmi_set_states(Instance c, const double *x, size_t n) {
    return api.SetContinuousStates(c, x, n);
}

int fmi_completed_step(Instance c) {
    fmi3Boolean enter = fmi3False, terminate = fmi3False;
    return api.CompletedIntegratorStep(c, fmi3True, &enter, &terminate);
}

/* ------------------------------------------------------------------ dead handles */

int fmi_dead_call(int fn, void *h, FmuState state) {
    static unsigned char junk[4096];
    fmi3Float64 v[4] = {0};
    fmi3Float32 f32[2] = {0};
    fmi3ValueReference vr[2] = {0, 1};
    fmi3Int32 i32[2] = {0};
    fmi3UInt64 u64[2] = {0};
    fmi3Boolean b[6] = {0};
    fmi3String sv[2] = {NULL, NULL};
    fmi3Binary bin[2] = {NULL, NULL};
    fmi3Clock clk[2] = {0};
    size_t sizes[2] = {0}, size = 0;
    fmi3IntervalQualifier q[2];
    fmi3DependencyKind kinds[2];
    fmi3FMUState out = NULL, keep = state;
    union { int8_t i8[2]; uint8_t u8[2]; int16_t i16[2]; uint16_t u16[2]; uint32_t u32[2];
            int64_t i64[2]; } any = {{0}};
    switch (fn) {
        case FN_FreeInstance: api.FreeInstance(h); return 0;
        case FN_SetDebugLogging: return api.SetDebugLogging(h, fmi3True, 0, NULL);
        case FN_EnterInitializationMode:
            return api.EnterInitializationMode(h, fmi3False, 0.0, 0.0, fmi3False, 1.0);
        case FN_ExitInitializationMode: return api.ExitInitializationMode(h);
        case FN_EnterEventMode: return api.EnterEventMode(h);
        case FN_Terminate: return api.Terminate(h);
        case FN_Reset: return api.Reset(h);
        case FN_GetFloat32: return api.GetFloat32(h, vr, 1, f32, 1);
        case FN_GetFloat64: return api.GetFloat64(h, vr, 2, v, 2);
        case FN_GetInt8: return api.GetInt8(h, vr, 1, any.i8, 1);
        case FN_GetUInt8: return api.GetUInt8(h, vr, 1, any.u8, 1);
        case FN_GetInt16: return api.GetInt16(h, vr, 1, any.i16, 1);
        case FN_GetUInt16: return api.GetUInt16(h, vr, 1, any.u16, 1);
        case FN_GetInt32: return api.GetInt32(h, vr, 1, i32, 1);
        case FN_GetUInt32: return api.GetUInt32(h, vr, 1, any.u32, 1);
        case FN_GetInt64: return api.GetInt64(h, vr, 1, any.i64, 1);
        case FN_GetUInt64: return api.GetUInt64(h, vr, 1, u64, 1);
        case FN_GetBoolean: return api.GetBoolean(h, vr, 2, b, 2);
        case FN_GetString: return api.GetString(h, vr, 0, sv, 0);
        case FN_GetBinary: return api.GetBinary(h, vr, 0, sizes, bin, 0);
        case FN_GetClock: return api.GetClock(h, vr, 0, clk);
        case FN_SetFloat32: return api.SetFloat32(h, vr, 1, f32, 1);
        case FN_SetFloat64: return api.SetFloat64(h, vr, 2, v, 2);
        case FN_SetInt8: return api.SetInt8(h, vr, 1, any.i8, 1);
        case FN_SetUInt8: return api.SetUInt8(h, vr, 1, any.u8, 1);
        case FN_SetInt16: return api.SetInt16(h, vr, 1, any.i16, 1);
        case FN_SetUInt16: return api.SetUInt16(h, vr, 1, any.u16, 1);
        case FN_SetInt32: return api.SetInt32(h, vr, 1, i32, 1);
        case FN_SetUInt32: return api.SetUInt32(h, vr, 1, any.u32, 1);
        case FN_SetInt64: return api.SetInt64(h, vr, 1, any.i64, 1);
        case FN_SetUInt64: return api.SetUInt64(h, vr, 1, u64, 1);
        case FN_SetBoolean: return api.SetBoolean(h, vr, 0, b, 0);
        case FN_SetString: return api.SetString(h, vr, 0, sv, 0);
        case FN_SetBinary: return api.SetBinary(h, vr, 0, sizes, (const fmi3Binary *)bin, 0);
        case FN_SetClock: return api.SetClock(h, vr, 0, clk);
        case FN_GetNumberOfVariableDependencies:
            return api.GetNumberOfVariableDependencies(h, 0, &size);
        case FN_GetVariableDependencies:
            return api.GetVariableDependencies(h, 0, sizes, vr, sizes, kinds, 0);
        case FN_GetFMUState: return api.GetFMUState(h, &out);
        case FN_SetFMUState: return api.SetFMUState(h, state);
        case FN_FreeFMUState: return api.FreeFMUState(h, &keep);
        case FN_SerializedFMUStateSize: return api.SerializedFMUStateSize(h, state, &size);
        case FN_SerializeFMUState: return api.SerializeFMUState(h, state, junk, sizeof junk);
        case FN_DeserializeFMUState: return api.DeserializeFMUState(h, junk, sizeof junk, &out);
        case FN_GetDirectionalDerivative:
            return api.GetDirectionalDerivative(h, vr, 1, vr, 1, v, 1, v + 1, 1);
        case FN_GetAdjointDerivative:
            return api.GetAdjointDerivative(h, vr, 1, vr, 1, v, 1, v + 1, 1);
        case FN_EnterConfigurationMode: return api.EnterConfigurationMode(h);
        case FN_ExitConfigurationMode: return api.ExitConfigurationMode(h);
        case FN_GetIntervalDecimal: return api.GetIntervalDecimal(h, vr, 1, v, q);
        case FN_GetIntervalFraction: return api.GetIntervalFraction(h, vr, 1, u64, u64 + 1, q);
        case FN_GetShiftDecimal: return api.GetShiftDecimal(h, vr, 1, v);
        case FN_GetShiftFraction: return api.GetShiftFraction(h, vr, 1, u64, u64 + 1);
        case FN_SetIntervalDecimal: return api.SetIntervalDecimal(h, vr, 1, v);
        case FN_SetIntervalFraction: return api.SetIntervalFraction(h, vr, 1, u64, u64 + 1);
        case FN_SetShiftDecimal: return api.SetShiftDecimal(h, vr, 1, v);
        case FN_SetShiftFraction: return api.SetShiftFraction(h, vr, 1, u64, u64 + 1);
        case FN_EvaluateDiscreteStates: return api.EvaluateDiscreteStates(h);
        case FN_UpdateDiscreteStates:
            return api.UpdateDiscreteStates(h, b, b + 1, b + 2, b + 3, b + 4, v);
        case FN_EnterContinuousTimeMode: return api.EnterContinuousTimeMode(h);
        case FN_CompletedIntegratorStep: return api.CompletedIntegratorStep(h, fmi3True, b, b + 1);
        case FN_SetTime: return api.SetTime(h, 1.0);
        case FN_SetContinuousStates: return api.SetContinuousStates(h, v, 0);
        case FN_GetContinuousStateDerivatives: return api.GetContinuousStateDerivatives(h, v, 0);
        case FN_GetEventIndicators: return api.GetEventIndicators(h, v, 0);
        case FN_GetContinuousStates: return api.GetContinuousStates(h, v, 0);
        case FN_GetNominalsOfContinuousStates: return api.GetNominalsOfContinuousStates(h, v, 0);
        case FN_GetNumberOfEventIndicators: return api.GetNumberOfEventIndicators(h, &size);
        case FN_GetNumberOfContinuousStates: return api.GetNumberOfContinuousStates(h, &size);
        case FN_EnterStepMode: return api.EnterStepMode(h);
        case FN_GetOutputDerivatives: return api.GetOutputDerivatives(h, vr, 1, i32, v, 1);
        case FN_DoStep: return api.DoStep(h, 0.0, 1e-3, fmi3True, b, b + 1, b + 2, v);
        case FN_ActivateModelPartition: return api.ActivateModelPartition(h, 0, 0.0);
        default: return -1; /* GetVersion, the Instantiate functions: no instance argument */
    }
}
