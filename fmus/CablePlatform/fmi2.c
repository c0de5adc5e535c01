/* CablePlatform: the FMI 2.0 glue (Model Exchange and Co-Simulation in one binary).
 *
 * Owns the FMI state machine, argument checks and logging; all physics is in model.c. Every
 * rejected call returns fmi2Error (or fmi2Fatal) with a log message naming what is wrong.
 *
 * Handles are checked before use: a registry holds the live instances and the live FMU states,
 * and every entry point looks its component (and FMU state) up by comparing pointer values, so
 * a freed, foreign or NULL pointer is never dereferenced. Such a call returns fmi2Error without
 * a log message, because the logger is only reachable through a live instance.
 * fmi2FreeInstance of an unknown or already freed pointer is a no-op. The registry is guarded by
 * a mutex, so instances may be created and freed from several threads; calls on one instance
 * must not overlap (FMI 2.0 section 2.1.5), and the registry does not make them. A stale pointer
 * whose memory the host has since handed to a new instance refers to that new instance: the
 * handle is the pointer, there is nothing else to tell them apart. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
#else
#include <pthread.h>
#endif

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

typedef struct Instance {
    ModelData d;
    ModelData scratch; /* initialization runs here and is committed only when it succeeds */
    fmi2CallbackFunctions cb;
    char *name; /* exactly the instanceName given, passed back to the logger */
    fmi2Type type;
    int phase;
    int logging;
    struct Instance *next; /* registry */
} Instance;

/* What an FMU state holds. Serialized byte for byte (it is pointer-free and zeroed before it is
 * filled, padding included), followed by a 64-bit FNV-1a checksum of these bytes. */
typedef struct {
    uint32_t magic;
    uint32_t size;
    char guid[64];
    int32_t type;
    int32_t phase;
    ModelData d;
} Payload;

typedef struct Snapshot {
    Payload p;
    Instance *owner;                /* freed with its owner at the latest; compared, never read */
    fmi2CallbackFreeMemory release; /* the owner's freeMemory, kept so freeing needs no owner */
    struct Snapshot *next;          /* registry */
} Snapshot;

#define SNAPSHOT_MAGIC 0xCAB1E5A7UL
#define SERIALIZED_SIZE (sizeof(Payload) + sizeof(uint64_t))

/* ------------------------------------------------------------------ registry */

#if defined(_WIN32)
static SRWLOCK registry_lock = SRWLOCK_INIT;
static void lock(void) { AcquireSRWLockExclusive(&registry_lock); }
static void unlock(void) { ReleaseSRWLockExclusive(&registry_lock); }
#else
static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
static void lock(void) { pthread_mutex_lock(&registry_lock); }
static void unlock(void) { pthread_mutex_unlock(&registry_lock); }
#endif

static Instance *live_instances;
static Snapshot *live_states;

/* The instance behind comp if it is live, else NULL (comp itself is never dereferenced). */
static Instance *live(fmi2Component comp) {
    Instance *found = NULL;
    if (!comp) return NULL;
    lock();
    for (Instance *c = live_instances; c; c = c->next)
        if ((void *)c == comp) {
            found = c;
            break;
        }
    unlock();
    return found;
}

static Snapshot *live_state(fmi2FMUstate state) {
    Snapshot *found = NULL;
    if (!state) return NULL;
    lock();
    for (Snapshot *s = live_states; s; s = s->next)
        if ((void *)s == state) {
            found = s;
            break;
        }
    unlock();
    return found;
}

static void register_instance(Instance *c) {
    lock();
    c->next = live_instances;
    live_instances = c;
    unlock();
}

static void register_state(Snapshot *s) {
    lock();
    s->next = live_states;
    live_states = s;
    unlock();
}

/* Unlinks s if it is live; 1 = it was. */
static int unregister_state(Snapshot *s) {
    int found = 0;
    lock();
    for (Snapshot **p = &live_states; *p; p = &(*p)->next)
        if (*p == s) {
            *p = s->next;
            found = 1;
            break;
        }
    unlock();
    return found;
}

/* ------------------------------------------------------------------ logging */

static void emit(Instance *c, fmi2Status status, const char *category, const char *text) {
    if (!c || !c->cb.logger) return;
    char clean[1200];
    size_t n = 0;
    /* the logger treats the message as a printf format: no conversions in it */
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
    if (status == fmi2Error && c->phase != ST_FATAL) c->phase = ST_ERROR;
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
    fail(c, c->phase == ST_FATAL ? fmi2Fatal : fmi2Error, "%s is not allowed in %s", fn,
         phase_name(c->phase));
    return 1;
}

/* Model Exchange functions on a Co-Simulation instance and vice versa. */
static int wrong_type(Instance *c, const char *fn, fmi2Type needed) {
    if (c->type == needed) return 0;
    fail(c, fmi2Error, "%s is a %s function; this instance was instantiated for %s", fn,
         needed == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation",
         c->type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation");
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
    /* a failed initialization leaves every variable as it was */
    memcpy(&c->scratch, &c->d, sizeof c->d);
    if (model_initialize(&c->scratch, model_log, c)) {
        c->phase = ST_ERROR;
        return fmi2Error;
    }
    memcpy(&c->d, &c->scratch, sizeof c->d);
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
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2SetDebugLogging", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (null_array(c, "fmi2SetDebugLogging", categories, nCategories)) return fmi2Error;
    c->logging = loggingOn ? 1 : 0;
    return fmi2OK;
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
    Instance *c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!c) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(c, 0, sizeof *c);
    const char *error = NULL;
    if (!instanceName || !instanceName[0])
        error = "fmi2Instantiate: instanceName is empty";
    else if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)
        error = "fmi2Instantiate: unknown fmuType";
    else if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0)
        error = "fmi2Instantiate: the GUID does not match this binary's modelDescription.xml";
    else if (!(c->name = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1)))
        error = "fmi2Instantiate: out of memory";
    if (error) {
        functions->freeMemory(c);
        instantiate_error(functions, instanceName, error);
        return NULL;
    }
    strcpy(c->name, instanceName);
    c->cb = *functions;
    c->logging = loggingOn ? 1 : 0;
    c->type = fmuType;
    model_reset(&c->d);
    c->phase = ST_INSTANTIATED;
    register_instance(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = NULL;
    Snapshot *orphans = NULL;
    if (!comp) return;
    lock();
    for (Instance **p = &live_instances; *p; p = &(*p)->next)
        if ((void *)*p == comp) {
            c = *p;
            *p = c->next;
            break;
        }
    if (c) /* FMU states the host did not free go with their owner */
        for (Snapshot **p = &live_states; *p;) {
            Snapshot *s = *p;
            if (s->owner == c) {
                *p = s->next;
                s->next = orphans;
                orphans = s;
            } else {
                p = &s->next;
            }
        }
    unlock();
    if (!c) return; /* unknown or already freed: nothing to do */
    fmi2CallbackFreeMemory release = c->cb.freeMemory;
    while (orphans) {
        Snapshot *s = orphans;
        orphans = s->next;
        memset(s, 0, sizeof *s);
        release(s);
    }
    release(c->name);
    memset(c, 0, sizeof *c);
    release(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    Instance *c = live(comp);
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
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    c->phase = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    if (ensure_initialized(c) != fmi2OK) return fmi2Error;
    model_outputs(&c->d);
    c->phase = c->type == fmi2CoSimulation ? ST_STEP_COMPLETE : ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2Terminate", ST_RUNNING | ST_ERROR)) return fmi2Error;
    c->phase = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2Reset", ST_ANY_BUT_FATAL)) return fmi2Error;
    model_reset(&c->d);
    c->phase = ST_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------ getters */

#define GET_PHASES ST_ANY_BUT_FATAL

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2GetReal", GET_PHASES)) return fmi2Error;
    if (null_array(c, "fmi2GetReal", vr, nvr) || null_array(c, "fmi2GetReal", value, nvr))
        return fmi2Error;
    for (size_t n = 0; n < nvr; n++)
        if (vr[n] >= N_REALS)
            return fail(c, fmi2Error, "fmi2GetReal: value reference %u is out of range (0..%d)",
                        vr[n], N_REALS - 1);
    if (ensure_outputs(c) != fmi2OK) return fmi2Error;
    /* extreme parameters or Model Exchange states far outside the model's domain can overflow
     * a computed value: say so instead of handing out inf or NaN */
    for (size_t n = 0; n < nvr; n++)
        if (!isfinite(c->d.r[vr[n]]))
            return fail(c, fmi2Error,
                        "fmi2GetReal: %s = %g is not finite at t = %g (parameters or states "
                        "outside the model's domain)",
                        REAL_NAMES[vr[n]], c->d.r[vr[n]], c->d.time);
    for (size_t n = 0; n < nvr; n++) value[n] = c->d.r[vr[n]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Instance *c = live(comp);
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
    Instance *c = live(comp);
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
    Instance *c = live(comp);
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
    Instance *c = live(comp);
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
    Instance *c = live(comp);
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
    if (nvr > 0) {
        c->d.initialized = 0;
        c->d.outputs_valid = 0;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *c = live(comp);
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
    Instance *c = live(comp);
    (void)value;
    if (not_allowed(c, "fmi2SetString", ST_INSTANTIATED | ST_INIT | ST_RUNNING)) return fmi2Error;
    if (nvr > 0)
        return fail(c, fmi2Error, "fmi2SetString: the model has no String variables (vr %u)",
                    vr ? vr[0] : 0u);
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMU state */

static void fill_payload(Payload *p, const Instance *c) {
    memset(p, 0, sizeof *p);
    p->magic = SNAPSHOT_MAGIC;
    p->size = (uint32_t)sizeof(Payload);
    snprintf(p->guid, sizeof p->guid, "%s", MODEL_GUID);
    p->type = (int32_t)c->type;
    p->phase = c->phase;
    memcpy(&p->d, &c->d, sizeof p->d);
}

static uint64_t checksum(const unsigned char *bytes, size_t n) {
    uint64_t h = 0xcbf29ce484222325ULL; /* FNV-1a: any single changed byte changes the result */
    for (size_t k = 0; k < n; k++) {
        h ^= bytes[k];
        h *= 0x100000001b3ULL;
    }
    return h;
}

static int valid_phase(int32_t phase) {
    return phase == ST_INSTANTIATED || phase == ST_INIT || phase == ST_STEP_COMPLETE ||
           phase == ST_EVENT || phase == ST_CONTINUOUS || phase == ST_TERMINATED ||
           phase == ST_ERROR;
}

/* Everything the model relies on in a deserialized state (the checksum only catches damage:
 * a crafted buffer can carry any bytes). NULL = fine, else what is wrong. */
static const char *payload_problem(const Payload *p) {
    if (p->magic != SNAPSHOT_MAGIC || p->size != sizeof(Payload))
        return "not an FMU state of this model";
    if (strncmp(p->guid, MODEL_GUID, sizeof p->guid) != 0)
        return "an FMU state of another model version (GUID differs)";
    if (p->type != fmi2ModelExchange && p->type != fmi2CoSimulation) return "unknown FMU type";
    if (!valid_phase(p->phase)) return "invalid phase";
    const ModelData *d = &p->d;
    for (unsigned vr = 0; vr < N_INTEGERS; vr++)
        if (d->i[vr] < INTEGER_MIN[vr] || d->i[vr] > INTEGER_MAX[vr])
            return "an Integer variable out of its range";
    for (unsigned vr = 0; vr < N_BOOLEANS; vr++)
        if (d->b[vr] != 0 && d->b[vr] != 1) return "a Boolean variable that is neither 0 nor 1";
    if ((d->initialized != 0 && d->initialized != 1) ||
        (d->outputs_valid != 0 && d->outputs_valid != 1))
        return "invalid flags";
    if ((p->phase & ST_RUNNING) && !d->initialized)
        return "a running state without initialization";
    if (!isfinite(d->time)) return "a time that is not finite";
    for (unsigned vr = 0; vr < N_REALS; vr++)
        if (!isfinite(d->r[vr])) return "a Real variable that is not finite";
    return NULL;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2GetFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!state) return fail(c, fmi2Error, "fmi2GetFMUstate: FMUstate pointer is NULL");
    Snapshot *s = NULL;
    if (*state) {
        s = live_state(*state);
        if (!s)
            return fail(c, fmi2Error,
                        "fmi2GetFMUstate: *FMUstate is neither NULL nor a live FMU state of "
                        "this model (freed, or never returned by it)");
    } else {
        s = (Snapshot *)c->cb.allocateMemory(1, sizeof(Snapshot));
        if (!s) return fail(c, fmi2Error, "fmi2GetFMUstate: out of memory");
        memset(s, 0, sizeof *s);
        s->owner = c;
        s->release = c->cb.freeMemory;
        fill_payload(&s->p, c);
        register_state(s);
        *state = s;
        return fmi2OK;
    }
    fill_payload(&s->p, c);
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2SetFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    const Snapshot *s = live_state(state);
    if (!s)
        return fail(c, fmi2Error,
                    "fmi2SetFMUstate: not a live FMU state of this model (NULL, freed, or never "
                    "returned by it)");
    if (s->p.type != (int32_t)c->type)
        return fail(c, fmi2Error,
                    "fmi2SetFMUstate: the state was taken from a %s instance, this one is %s",
                    s->p.type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation",
                    c->type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation");
    memcpy(&c->d, &s->p.d, sizeof c->d);
    c->phase = s->p.phase;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2FreeFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!state) return fail(c, fmi2Error, "fmi2FreeFMUstate: FMUstate pointer is NULL");
    if (!*state) return fmi2OK;
    Snapshot *s = (Snapshot *)*state;
    if (!unregister_state(s))
        return fail(c, fmi2Error,
                    "fmi2FreeFMUstate: not a live FMU state of this model (freed already, or "
                    "never returned by it)");
    fmi2CallbackFreeMemory release = s->release;
    memset(s, 0, sizeof *s);
    release(s);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2SerializedFMUstateSize", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!size) return fail(c, fmi2Error, "fmi2SerializedFMUstateSize: size pointer is NULL");
    if (!live_state(state))
        return fail(c, fmi2Error, "fmi2SerializedFMUstateSize: not a live FMU state of this model");
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte data[],
                                 size_t size) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2SerializeFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    const Snapshot *s = live_state(state);
    if (!s) return fail(c, fmi2Error, "fmi2SerializeFMUstate: not a live FMU state of this model");
    if (!data || size < SERIALIZED_SIZE)
        return fail(c, fmi2Error,
                    "fmi2SerializeFMUstate: buffer %s of %zu bytes, a state needs %zu",
                    data ? "" : "(NULL)", size, SERIALIZED_SIZE);
    const uint64_t sum = checksum((const unsigned char *)&s->p, sizeof s->p);
    memcpy(data, &s->p, sizeof s->p);
    memcpy(data + sizeof s->p, &sum, sizeof sum);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte data[], size_t size,
                                   fmi2FMUstate *state) {
    Instance *c = live(comp);
    if (not_allowed(c, "fmi2DeSerializeFMUstate", ST_ANY_BUT_FATAL)) return fmi2Error;
    if (!state) return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: FMUstate pointer is NULL");
    if (!data || size != SERIALIZED_SIZE)
        return fail(c, fmi2Error,
                    "fmi2DeSerializeFMUstate: %zu bytes%s is not a serialized state of %zu bytes",
                    size, data ? "" : " (NULL)", SERIALIZED_SIZE);
    uint64_t sum;
    memcpy(&sum, data + sizeof(Payload), sizeof sum);
    if (sum != checksum((const unsigned char *)data, sizeof(Payload)))
        return fail(c, fmi2Error,
                    "fmi2DeSerializeFMUstate: checksum mismatch (damaged or not a state)");
    Snapshot *s = (Snapshot *)c->cb.allocateMemory(1, sizeof(Snapshot));
    if (!s) return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    memset(s, 0, sizeof *s);
    memcpy(&s->p, data, sizeof s->p);
    const char *problem = payload_problem(&s->p);
    if (problem) {
        c->cb.freeMemory(s);
        return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: the data holds %s", problem);
    }
    s->owner = c;
    s->release = c->cb.freeMemory;
    register_state(s);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Instance *c = live(comp);
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2GetDirectionalDerivative is not provided");
}

/* ------------------------------------------------------------------ Model Exchange */

#define ME_ONLY(c, fn) (not_allowed(c, fn, ST_ANY_BUT_FATAL) || wrong_type(c, fn, fmi2ModelExchange))

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance *c = live(comp);
    if (ME_ONLY(c, "fmi2EnterEventMode")) return fmi2Error;
    if (not_allowed(c, "fmi2EnterEventMode", ST_EVENT | ST_CONTINUOUS)) return fmi2Error;
    c->phase = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = live(comp);
    if (ME_ONLY(c, "fmi2NewDiscreteStates")) return fmi2Error;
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
    Instance *c = live(comp);
    if (ME_ONLY(c, "fmi2EnterContinuousTimeMode")) return fmi2Error;
    if (not_allowed(c, "fmi2EnterContinuousTimeMode", ST_EVENT)) return fmi2Error;
    c->phase = ST_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    Instance *c = live(comp);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (ME_ONLY(c, "fmi2CompletedIntegratorStep")) return fmi2Error;
    if (not_allowed(c, "fmi2CompletedIntegratorStep", ST_CONTINUOUS)) return fmi2Error;
    if (!enterEventMode || !terminateSimulation)
        return fail(c, fmi2Error, "fmi2CompletedIntegratorStep: NULL output argument");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance *c = live(comp);
    if (ME_ONLY(c, "fmi2SetTime")) return fmi2Error;
    if (not_allowed(c, "fmi2SetTime", ST_EVENT | ST_CONTINUOUS)) return fmi2Error;
    if (!isfinite(time)) return fail(c, fmi2Error, "fmi2SetTime: time = %g is not finite", time);
    c->d.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance *c = live(comp);
    if (ME_ONLY(c, "fmi2SetContinuousStates")) return fmi2Error;
    if (not_allowed(c, "fmi2SetContinuousStates", ST_EVENT | ST_CONTINUOUS)) return fmi2Error;
    if (nx != N_STATES || !x)
        return fail(c, fmi2Error, "fmi2SetContinuousStates: got %zu states%s, the model has %d",
                    nx, x ? "" : " (NULL)", N_STATES);
    for (size_t n = 0; n < nx; n++)
        if (!isfinite(x[n]))
            return fail(c, fmi2Error, "fmi2SetContinuousStates: %s = %g is not finite at t = %g",
                        REAL_NAMES[STATE_VR[n]], x[n], c->d.time);
    for (size_t n = 0; n < nx; n++) c->d.r[STATE_VR[n]] = x[n];
    c->d.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    Instance *c = live(comp);
    char msg[512];
    if (ME_ONLY(c, "fmi2GetDerivatives")) return fmi2Error;
    if (not_allowed(c, "fmi2GetDerivatives", ST_EVENT | ST_CONTINUOUS | ST_TERMINATED | ST_ERROR))
        return fmi2Error;
    if (nx != N_STATES || !dx)
        return fail(c, fmi2Error,
                    "fmi2GetDerivatives: asked for %zu derivatives%s, the model has %d", nx,
                    dx ? "" : " (NULL)", N_STATES);
    if (!c->d.initialized)
        return fail(c, fmi2Error, "fmi2GetDerivatives: the model is not initialized");
    if (model_derivatives(&c->d, msg, sizeof msg))
        return fail(c, fmi2Error, "fmi2GetDerivatives: %s", msg);
    for (size_t n = 0; n < nx; n++) dx[n] = c->d.r[DERIVATIVE_VR[n]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t nz) {
    Instance *c = live(comp);
    (void)z;
    if (ME_ONLY(c, "fmi2GetEventIndicators")) return fmi2Error;
    if (nz != 0)
        return fail(c, fmi2Error, "fmi2GetEventIndicators: the model has no event indicators (%zu asked)", nz);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = live(comp);
    if (ME_ONLY(c, "fmi2GetContinuousStates")) return fmi2Error;
    if (nx != N_STATES || !x)
        return fail(c, fmi2Error,
                    "fmi2GetContinuousStates: asked for %zu states%s, the model has %d", nx,
                    x ? "" : " (NULL)", N_STATES);
    if (c->phase == ST_INIT && ensure_initialized(c) != fmi2OK) return fmi2Error;
    for (size_t n = 0; n < nx; n++) x[n] = c->d.r[STATE_VR[n]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    Instance *c = live(comp);
    if (ME_ONLY(c, "fmi2GetNominalsOfContinuousStates")) return fmi2Error;
    if (nx != N_STATES || !x_nominal)
        return fail(c, fmi2Error,
                    "fmi2GetNominalsOfContinuousStates: asked for %zu%s, the model has %d", nx,
                    x_nominal ? "" : " (NULL)", N_STATES);
    for (size_t n = 0; n < nx; n++) x_nominal[n] = STATE_NOMINAL[n];
    return fmi2OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

#define CS_ONLY(c, fn) (not_allowed(c, fn, ST_ANY_BUT_FATAL) || wrong_type(c, fn, fmi2CoSimulation))

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Instance *c = live(comp);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    Instance *c = live(comp);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *c = live(comp);
    char msg[512];
    (void)noSetPrior;
    if (CS_ONLY(c, "fmi2DoStep")) return fmi2Error;
    if (not_allowed(c, "fmi2DoStep", ST_STEP_COMPLETE)) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h))
        return fail(c, fmi2Error, "fmi2DoStep: communication step size %g must be positive", h);
    if (!isfinite(t) || fabs(t - c->d.time) > 1e-9 * fmax(1.0, fabs(t)) + 1e-12)
        return fail(c, fmi2Error,
                    "fmi2DoStep: currentCommunicationPoint %.12g differs from the FMU time %.12g "
                    "(steps must follow each other)",
                    t, c->d.time);
    if (!isfinite(t + h))
        return fail(c, fmi2Error, "fmi2DoStep: the time %g + %g overflows", t, h);
    if (model_do_step(&c->d, h, msg, sizeof msg)) return fail(c, fmi2Error, "fmi2DoStep: %s", msg);
    c->d.time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance *c = live(comp);
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "fmi2CancelStep: doStep never runs asynchronously");
}

static fmi2Status no_status(Instance *c, const char *fn) {
    if (!c) return fmi2Error;
    return fail(c, fmi2Error, "%s: no status of this kind", fn);
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return no_status(live(comp), "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = live(comp);
    if (CS_ONLY(c, "fmi2GetRealStatus")) return fmi2Error;
    if (s != fmi2LastSuccessfulTime || !value) return no_status(c, "fmi2GetRealStatus");
    *value = c->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return no_status(live(comp), "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s, (void)value;
    return no_status(live(comp), "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return no_status(live(comp), "fmi2GetStringStatus");
}
