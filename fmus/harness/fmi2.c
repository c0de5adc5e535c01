/* The FMI 2.0 adapter of the host (host.h): loading the binary, the callbacks, the calls. */
#define _POSIX_C_SOURCE 200809L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2.h"

static const char *const FN_NAMES[FN_COUNT] = {FMI2_FUNCTIONS(HOST_FN_NAME)};

const FmiInfo FMI = {.host = "fmi2_host", .prefix = "fmi2", .version = 2,
                     .n_functions = FN_COUNT, .fn_names = FN_NAMES,
                     .fn_free_instance = FN_FreeInstance, .fn_terminate = FN_Terminate,
                     .n_floats = N_REALS, .tracks_memory = 1, .run_model_exchange = 0};

Api api;

void fmi_load(const char *path) {
    host_open(path);
    FMI2_FUNCTIONS(HOST_FN_LOAD)
}

int fmi_takes_instance(int fn) {
    return fn != FN_GetTypesPlatform && fn != FN_GetVersion && fn != FN_Instantiate &&
           fn != FN_FreeInstance;
}

/* ------------------------------------------------------------------ callbacks */

void checked_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    LogEnv *e = (LogEnv *)env;
    host_logger_calls++;
    if (!e) return;
    if (!name || !category || !message || strcmp(name, e->name) != 0) {
        log_count(e, status, NULL);
        e->bad_calls++;
        return;
    }
    /* the message is a printf format: the FMU passes no arguments, so it must hold no
     * conversions; format it as a host would (this reads every byte under the sanitizers) */
    if (strchr(message, '%')) {
        log_count(e, status, message);
        e->bad_calls++;
        return;
    }
    char text[sizeof e->last];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    log_count(e, status, text);
    log_show(status, name, text, 0);
}

/* Touches no global: the threads run shares nothing but the FMU. */
static void quiet_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    (void)category;
    if (env) ((LogEnv *)env)->messages++;
    log_show(status, name ? name : "?", message ? message : "(NULL)", 1);
}

Instance fmi_instantiate(const char *name, int me, const char *token, LogEnv *log, Callbacks cb) {
    fmi2CallbackFunctions f = {quiet_logger, calloc, free, NULL, log};
    if (cb == CB_CHECKED) f = (fmi2CallbackFunctions){checked_logger, alloc_tracked,
                                                       alloc_free_tracked, NULL, log};
    if (cb == CB_KEEP) f.freeMemory = alloc_keep;
    return api.Instantiate(name, me ? fmi2ModelExchange : fmi2CoSimulation,
                           token ? token : MODEL_GUID, "file:///nowhere/", &f, fmi2False,
                           fmi2False);
}

int fmi_refused(int k, LogEnv *log, const char **what) {
    (void)k, (void)log, (void)what;
    return -1; /* FMI 2.0 has nothing else to refuse at instantiation */
}

/* ------------------------------------------------------------------ calls */

void fmi_free(Instance c) { api.FreeInstance(c); }

int fmi_enter_init(Instance c, double start, int stop_defined, double stop) {
    const fmi2Status st = api.SetupExperiment(c, fmi2False, 0.0, start, stop_defined, stop);
    return st != fmi2OK ? st : api.EnterInitializationMode(c);
}

int fmi_exit_init(Instance c) { return api.ExitInitializationMode(c); }

int fmi_set_nodes(Instance c, int nodes) {
    const fmi2ValueReference vr = VR_N_NODES;
    return api.SetInteger(c, &vr, 1, &nodes);
}

int fmi_get_floats(Instance c, const unsigned *vr, size_t n, double *v) {
    return api.GetReal(c, vr, n, v);
}

int fmi_set_floats(Instance c, const unsigned *vr, size_t n, const double *v) {
    return api.SetReal(c, vr, n, v);
}

int fmi_do_step(Instance c, double t, double h, int *flags, double *last) {
    *flags = 0;
    *last = t + h;
    return api.DoStep(c, t, h, fmi2True);
}

int fmi_terminate(Instance c) { return api.Terminate(c); }
int fmi_reset(Instance c) { return api.Reset(c); }
int fmi_get_state(Instance c, FmuState *s) { return api.GetFMUstate(c, s); }
int fmi_set_state(Instance c, FmuState s) { return api.SetFMUstate(c, s); }
int fmi_free_state(Instance c, FmuState *s) { return api.FreeFMUstate(c, s); }

int fmi_state_size(Instance c, FmuState s, size_t *size) {
    return api.SerializedFMUstateSize(c, s, size);
}

int fmi_serialize(Instance c, FmuState s, unsigned char *bytes, size_t size) {
    return api.SerializeFMUstate(c, s, (fmi2Byte *)bytes, size);
}

int fmi_deserialize(Instance c, const unsigned char *bytes, size_t size, FmuState *s) {
    return api.DeSerializeFMUstate(c, (const fmi2Byte *)bytes, size, s);
}

int fmi_enter_continuous(Instance c) {
    fmi2EventInfo info;
    const fmi2Status st = api.NewDiscreteStates(c, &info);
    return st != fmi2OK ? st : api.EnterContinuousTimeMode(c);
}

int fmi_n_states(Instance c, size_t *n) {
    (void)c;
    *n = N_STATES; /* FMI 2.0 asks no FMU: the model description says */
    return fmi2OK;
}

int fmi_get_states(Instance c, double *x, size_t n) { return api.GetContinuousStates(c, x, n); }
int fmi_get_derivatives(Instance c, double *dx, size_t n) { return api.GetDerivatives(c, dx, n); }
int fmi_set_time(Instance c, double t) { return api.SetTime(c, t); }
int fmi_set_states(Instance c, const double *x, size_t n) {
    return api.SetContinuousStates(c, x, n);
}

int fmi_completed_step(Instance c) {
    fmi2Boolean enter = fmi2False, terminate = fmi2False;
    return api.CompletedIntegratorStep(c, fmi2True, &enter, &terminate);
}

/* ------------------------------------------------------------------ dead handles */

int fmi_dead_call(int fn, void *h, FmuState state) {
    static unsigned char junk[4096];
    fmi2Real v[4] = {0};
    fmi2ValueReference vr[2] = {0, 1};
    fmi2Integer iv[2] = {0};
    fmi2Boolean bv[2] = {0}, b1 = 0, b2 = 0;
    fmi2String sv[2] = {NULL, NULL};
    fmi2FMUstate out = NULL, keep = state;
    fmi2EventInfo info;
    fmi2Status other;
    size_t size = 0;
    switch (fn) {
        case FN_FreeInstance: api.FreeInstance(h); return 0;
        case FN_SetDebugLogging: return api.SetDebugLogging(h, fmi2True, 0, NULL);
        case FN_SetupExperiment: return api.SetupExperiment(h, 0, 0.0, 0.0, 0, 1.0);
        case FN_EnterInitializationMode: return api.EnterInitializationMode(h);
        case FN_ExitInitializationMode: return api.ExitInitializationMode(h);
        case FN_Terminate: return api.Terminate(h);
        case FN_Reset: return api.Reset(h);
        case FN_GetReal: return api.GetReal(h, vr, 2, v);
        case FN_GetInteger: return api.GetInteger(h, vr, 1, iv);
        case FN_GetBoolean: return api.GetBoolean(h, vr, 2, bv);
        case FN_GetString: return api.GetString(h, vr, 0, sv);
        case FN_SetReal: return api.SetReal(h, vr, 2, v);
        case FN_SetInteger: return api.SetInteger(h, vr, 1, iv);
        case FN_SetBoolean: return api.SetBoolean(h, vr, 0, bv);
        case FN_SetString: return api.SetString(h, vr, 0, sv);
        case FN_GetFMUstate: return api.GetFMUstate(h, &out);
        case FN_SetFMUstate: return api.SetFMUstate(h, state);
        case FN_FreeFMUstate: return api.FreeFMUstate(h, &keep);
        case FN_SerializedFMUstateSize: return api.SerializedFMUstateSize(h, state, &size);
        case FN_SerializeFMUstate:
            return api.SerializeFMUstate(h, state, (fmi2Byte *)junk, sizeof junk);
        case FN_DeSerializeFMUstate:
            return api.DeSerializeFMUstate(h, (const fmi2Byte *)junk, sizeof junk, &out);
        case FN_GetDirectionalDerivative:
            return api.GetDirectionalDerivative(h, vr, 1, vr, 1, v, v + 1);
        case FN_EnterEventMode: return api.EnterEventMode(h);
        case FN_NewDiscreteStates: return api.NewDiscreteStates(h, &info);
        case FN_EnterContinuousTimeMode: return api.EnterContinuousTimeMode(h);
        case FN_CompletedIntegratorStep: return api.CompletedIntegratorStep(h, fmi2True, &b1, &b2);
        case FN_SetTime: return api.SetTime(h, 1.0);
        case FN_SetContinuousStates: return api.SetContinuousStates(h, v, 0);
        case FN_GetDerivatives: return api.GetDerivatives(h, v, 0);
        case FN_GetEventIndicators: return api.GetEventIndicators(h, v, 0);
        case FN_GetContinuousStates: return api.GetContinuousStates(h, v, 0);
        case FN_GetNominalsOfContinuousStates: return api.GetNominalsOfContinuousStates(h, v, 0);
        case FN_SetRealInputDerivatives: return api.SetRealInputDerivatives(h, vr, 1, iv, v);
        case FN_GetRealOutputDerivatives: return api.GetRealOutputDerivatives(h, vr, 1, iv, v);
        case FN_DoStep: return api.DoStep(h, 0.0, 1e-3, fmi2True);
        case FN_CancelStep: return api.CancelStep(h);
        case FN_GetStatus: return api.GetStatus(h, fmi2DoStepStatus, &other);
        case FN_GetRealStatus: return api.GetRealStatus(h, fmi2LastSuccessfulTime, v);
        case FN_GetIntegerStatus: return api.GetIntegerStatus(h, fmi2LastSuccessfulTime, iv);
        case FN_GetBooleanStatus: return api.GetBooleanStatus(h, fmi2Terminated, bv);
        case FN_GetStringStatus: return api.GetStringStatus(h, fmi2PendingStatus, sv);
        default: return -1; /* GetTypesPlatform, GetVersion take no component */
    }
}
