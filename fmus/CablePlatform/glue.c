/* CablePlatform: the FMI glue both interface versions share (see glue.h).
 *
 * Handles are checked before use: a registry holds the live instances and the live FMU states,
 * and every entry point looks its instance (and FMU state) up by comparing pointer values, so
 * a freed, foreign or NULL pointer is never dereferenced. Such a call returns an error without
 * a log message, because the logger is only reachable through a live instance. Freeing an
 * unknown or already freed instance is a no-op. The registry is guarded by a mutex, so instances
 * may be created and freed from several threads; calls on one instance must not overlap (FMI
 * 2.0 section 2.1.5, FMI 3.0 section 2.2.1), and the registry does not make them. A stale
 * pointer whose memory the host has since handed to a new instance refers to that new instance:
 * the handle is the pointer, there is nothing else to tell them apart. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
#else
#include <pthread.h>
#endif

#include "glue.h"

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
static FmuState *live_states;

Instance *glue_live(const void *comp) {
    Instance *found = NULL;
    if (!comp) return NULL;
    lock();
    for (Instance *c = live_instances; c; c = c->next)
        if ((const void *)c == comp) {
            found = c;
            break;
        }
    unlock();
    return found;
}

static FmuState *live_state(const void *state) {
    FmuState *found = NULL;
    if (!state) return NULL;
    lock();
    for (FmuState *s = live_states; s; s = s->next)
        if ((const void *)s == state) {
            found = s;
            break;
        }
    unlock();
    return found;
}

Instance *glue_new(GlueAlloc alloc, GlueRelease release) {
    Instance *c = (Instance *)alloc(1, sizeof(Instance));
    if (!c) return NULL;
    memset(c, 0, sizeof *c);
    c->alloc = alloc;
    c->release = release;
    return c;
}

int glue_set_name(Instance *c, const char *name) {
    if (!(c->name = (char *)c->alloc(strlen(name) + 1, 1))) return 1;
    strcpy(c->name, name);
    return 0;
}

void glue_register(Instance *c, int type, int logging) {
    c->logging = logging ? 1 : 0;
    c->type = type;
    model_reset(&c->d);
    c->phase = ST_INSTANTIATED;
    lock();
    c->next = live_instances;
    live_instances = c;
    unlock();
}

static void register_state(FmuState *s) {
    lock();
    s->next = live_states;
    live_states = s;
    unlock();
}

/* Unlinks s if it is live; 1 = it was. */
static int unregister_state(FmuState *s) {
    int found = 0;
    lock();
    for (FmuState **p = &live_states; *p; p = &(*p)->next)
        if (*p == s) {
            *p = s->next;
            found = 1;
            break;
        }
    unlock();
    return found;
}

void glue_free_instance(const void *comp) {
    Instance *c = NULL;
    FmuState *orphans = NULL;
    if (!comp) return;
    lock();
    for (Instance **p = &live_instances; *p; p = &(*p)->next)
        if ((const void *)*p == comp) {
            c = *p;
            *p = c->next;
            break;
        }
    if (c) /* FMU states the host did not free go with their owner */
        for (FmuState **p = &live_states; *p;) {
            FmuState *s = *p;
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
    GlueRelease release = c->release;
    while (orphans) {
        FmuState *s = orphans;
        orphans = s->next;
        memset(s, 0, sizeof *s);
        release(s);
    }
    release(c->name);
    memset(c, 0, sizeof *c);
    release(c);
}

/* ------------------------------------------------------------------ logging */

static void emit(Instance *c, int status, const char *category, const char *text) {
    if (c && c->emit) c->emit(c, status, category, text);
}

static void logv(Instance *c, int status, const char *fmt, va_list ap) {
    char buf[1200];
    vsnprintf(buf, sizeof buf, fmt, ap);
    if (status == GLUE_OK && !c->logging) return;
    emit(c, status, status == GLUE_OK ? "logAll" : status == GLUE_WARNING ? "logStatusWarning"
                                                                           : "logStatusError",
         buf);
}

int glue_fail(Instance *c, int status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    logv(c, status, fmt, ap);
    va_end(ap);
    if (status == GLUE_ERROR && c->phase != ST_FATAL) c->phase = ST_ERROR;
    if (status == GLUE_FATAL) c->phase = ST_FATAL;
    return status;
}

static void model_log(void *ctx, int is_error, const char *message) {
    Instance *c = (Instance *)ctx;
    if (is_error)
        emit(c, GLUE_ERROR, "logStatusError", message);
    else if (c->logging)
        emit(c, GLUE_OK, "logAll", message);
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

static const char *type_name(int type) {
    return type == GLUE_ME ? "Model Exchange" : "Co-Simulation";
}

int glue_not_allowed(Instance *c, const char *fn, int allowed) {
    if (!c) return 1;
    if (c->phase & allowed) return 0;
    glue_fail(c, c->phase == ST_FATAL ? GLUE_FATAL : GLUE_ERROR, "%s is not allowed in %s", fn,
              phase_name(c->phase));
    return 1;
}

int glue_wrong_type(Instance *c, const char *fn, int needed) {
    if (c->type == needed) return 0;
    glue_fail(c, GLUE_ERROR, "%s is a %s function; this instance was instantiated for %s", fn,
              type_name(needed), type_name(c->type));
    return 1;
}

int glue_null_array(Instance *c, const char *fn, const void *p, size_t n) {
    if (n > 0 && !p) {
        glue_fail(c, GLUE_ERROR, "%s: array argument is NULL with %zu elements", fn, n);
        return 1;
    }
    return 0;
}

/* ------------------------------------------------------------------ lazy computations */

int glue_ensure_initialized(Instance *c) {
    if (c->d.initialized) return GLUE_OK;
    /* a failed initialization leaves every variable as it was */
    memcpy(&c->scratch, &c->d, sizeof c->d);
    if (model_initialize(&c->scratch, model_log, c)) {
        c->phase = ST_ERROR;
        return GLUE_ERROR;
    }
    memcpy(&c->d, &c->scratch, sizeof c->d);
    return GLUE_OK;
}

int glue_ensure_outputs(Instance *c) {
    if (c->phase == ST_INSTANTIATED || c->phase == ST_ERROR || c->phase == ST_TERMINATED)
        return GLUE_OK;
    if (c->phase == ST_INIT) {
        if (glue_ensure_initialized(c) != GLUE_OK) return GLUE_ERROR;
    }
    if (!c->d.outputs_valid && c->d.initialized) model_outputs(&c->d);
    return GLUE_OK;
}

/* ------------------------------------------------------------------ life cycle */

int glue_set_debug_logging(Instance *c, const char *fn, int on, const void *categories,
                           size_t n) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    if (glue_null_array(c, fn, categories, n)) return GLUE_ERROR;
    c->logging = on ? 1 : 0;
    return GLUE_OK;
}

int glue_setup(Instance *c, const char *fn, double start, int stop_defined, double stop) {
    if (!isfinite(start))
        return glue_fail(c, GLUE_ERROR, "%s: startTime = %g is not finite", fn, start);
    if (stop_defined && !(stop >= start))
        return glue_fail(c, GLUE_ERROR, "%s: stopTime = %g is before startTime = %g", fn, stop,
                         start);
    c->d.time = start;
    return GLUE_OK;
}

int glue_enter_initialization(Instance *c, const char *fn) {
    if (glue_not_allowed(c, fn, ST_INSTANTIATED)) return GLUE_ERROR;
    c->phase = ST_INIT;
    return GLUE_OK;
}

int glue_exit_initialization(Instance *c, const char *fn) {
    if (glue_not_allowed(c, fn, ST_INIT)) return GLUE_ERROR;
    if (glue_ensure_initialized(c) != GLUE_OK) return GLUE_ERROR;
    model_outputs(&c->d);
    c->phase = c->type == GLUE_COSIM ? ST_STEP_COMPLETE : ST_EVENT;
    return GLUE_OK;
}

int glue_terminate(Instance *c, const char *fn) {
    if (glue_not_allowed(c, fn, ST_RUNNING | ST_ERROR)) return GLUE_ERROR;
    c->phase = ST_TERMINATED;
    return GLUE_OK;
}

int glue_reset(Instance *c, const char *fn) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    model_reset(&c->d);
    c->phase = ST_INSTANTIATED;
    return GLUE_OK;
}

/* ------------------------------------------------------------------ getters */

#define GET_PHASES ST_ANY_BUT_FATAL
#define SET_PHASES (ST_INSTANTIATED | ST_INIT | ST_RUNNING)

/* Value references outside base..base+count-1 are named; 1 = one was. */
static int out_of_range(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                        unsigned base, unsigned count) {
    for (size_t n = 0; n < nvr; n++)
        if (vr[n] < base || vr[n] - base >= count) {
            glue_fail(c, GLUE_ERROR, "%s: value reference %u is out of range (%u..%u)", fn, vr[n],
                      base, base + count - 1);
            return 1;
        }
    return 0;
}

int glue_get_reals(Instance *c, const char *fn, const unsigned vr[], size_t nvr, double value[],
                   int with_time) {
    if (glue_not_allowed(c, fn, GET_PHASES)) return GLUE_ERROR;
    if (glue_null_array(c, fn, vr, nvr) || glue_null_array(c, fn, value, nvr)) return GLUE_ERROR;
    if (out_of_range(c, fn, vr, nvr, 0, N_REALS + (with_time ? 1 : 0))) return GLUE_ERROR;
    if (glue_ensure_outputs(c) != GLUE_OK) return GLUE_ERROR;
    /* extreme parameters or Model Exchange states far outside the model's domain can overflow
     * a computed value: say so instead of handing out inf or NaN */
    for (size_t n = 0; n < nvr; n++)
        if (vr[n] < N_REALS && !isfinite(c->d.r[vr[n]]))
            return glue_fail(c, GLUE_ERROR,
                             "%s: %s = %g is not finite at t = %g (parameters or states "
                             "outside the model's domain)",
                             fn, REAL_NAMES[vr[n]], c->d.r[vr[n]], c->d.time);
    for (size_t n = 0; n < nvr; n++) value[n] = vr[n] < N_REALS ? c->d.r[vr[n]] : c->d.time;
    return GLUE_OK;
}

int glue_get_integers(Instance *c, const char *fn, const unsigned vr[], size_t nvr, int value[],
                      unsigned base) {
    if (glue_not_allowed(c, fn, GET_PHASES)) return GLUE_ERROR;
    if (glue_null_array(c, fn, vr, nvr) || glue_null_array(c, fn, value, nvr)) return GLUE_ERROR;
    for (size_t n = 0; n < nvr; n++) {
        if (out_of_range(c, fn, vr + n, 1, base, N_INTEGERS)) return GLUE_ERROR;
        value[n] = c->d.i[vr[n] - base];
    }
    return GLUE_OK;
}

int glue_check_get_booleans(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                            const void *value, unsigned base) {
    if (glue_not_allowed(c, fn, GET_PHASES)) return GLUE_ERROR;
    if (glue_null_array(c, fn, vr, nvr) || glue_null_array(c, fn, value, nvr)) return GLUE_ERROR;
    if (out_of_range(c, fn, vr, nvr, base, N_BOOLEANS)) return GLUE_ERROR;
    return glue_ensure_outputs(c);
}

/* ------------------------------------------------------------------ setters */

static int settable(Instance *c, const char *fn, unsigned kind, const char *name) {
    if (kind == KIND_PARAMETER) {
        if (c->phase & (ST_INSTANTIATED | ST_INIT)) return 1;
        glue_fail(c, GLUE_ERROR,
                  "%s: parameter %s can only be set before initialization ends (now %s)", fn,
                  name, phase_name(c->phase));
        return 0;
    }
    if (kind == KIND_INPUT) {
        if (c->phase & (ST_INSTANTIATED | ST_INIT | ST_RUNNING)) return 1;
        glue_fail(c, GLUE_ERROR, "%s: input %s cannot be set in %s", fn, name,
                  phase_name(c->phase));
        return 0;
    }
    if (kind == KIND_STATE)
        glue_fail(c, GLUE_ERROR,
                  "%s: %s is a state (use %.4sSetContinuousStates in Model Exchange) and cannot "
                  "be set",
                  fn, name, fn);
    else
        glue_fail(c, GLUE_ERROR, "%s: %s is %s and cannot be set", fn, name,
                  kind == KIND_CALCULATED ? "a calculated parameter" : "computed by the model");
    return 0;
}

int glue_set_reals(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                   const double value[], int with_time) {
    char msg[512];
    if (glue_not_allowed(c, fn, SET_PHASES)) return GLUE_ERROR;
    if (glue_null_array(c, fn, vr, nvr) || glue_null_array(c, fn, value, nvr)) return GLUE_ERROR;
    for (size_t n = 0; n < nvr; n++) {
        if (out_of_range(c, fn, vr + n, 1, 0, N_REALS + (with_time ? 1 : 0))) return GLUE_ERROR;
        if (vr[n] == N_REALS)
            return glue_fail(c, GLUE_ERROR,
                             "%s: time is the independent variable and cannot be set (use "
                             "%.4sSetTime in Model Exchange)",
                             fn, fn);
        if (!settable(c, fn, REAL_KIND[vr[n]], REAL_NAMES[vr[n]])) return GLUE_ERROR;
        if (model_check_real(vr[n], value[n], msg, sizeof msg))
            return glue_fail(c, GLUE_ERROR, "%s: %s", fn, msg);
    }
    for (size_t n = 0; n < nvr; n++) {
        if (REAL_KIND[vr[n]] == KIND_PARAMETER) c->d.initialized = 0;
        c->d.r[vr[n]] = value[n];
    }
    c->d.outputs_valid = 0;
    return GLUE_OK;
}

int glue_set_integers(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                      const int value[], unsigned base) {
    if (glue_not_allowed(c, fn, SET_PHASES)) return GLUE_ERROR;
    if (glue_null_array(c, fn, vr, nvr) || glue_null_array(c, fn, value, nvr)) return GLUE_ERROR;
    for (size_t n = 0; n < nvr; n++) {
        if (out_of_range(c, fn, vr + n, 1, base, N_INTEGERS)) return GLUE_ERROR;
        const unsigned k = vr[n] - base;
        if (!settable(c, fn, INTEGER_KIND[k], INTEGER_NAMES[k])) return GLUE_ERROR;
        if (value[n] < INTEGER_MIN[k] || value[n] > INTEGER_MAX[k])
            return glue_fail(c, GLUE_ERROR, "%s: %s = %d is outside %d..%d", fn, INTEGER_NAMES[k],
                             value[n], INTEGER_MIN[k], INTEGER_MAX[k]);
    }
    for (size_t n = 0; n < nvr; n++) c->d.i[vr[n] - base] = value[n];
    if (nvr > 0) {
        c->d.initialized = 0;
        c->d.outputs_valid = 0;
    }
    return GLUE_OK;
}

int glue_set_booleans(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                      const void *value, unsigned base) {
    if (glue_not_allowed(c, fn, SET_PHASES)) return GLUE_ERROR;
    if (glue_null_array(c, fn, vr, nvr) || glue_null_array(c, fn, value, nvr)) return GLUE_ERROR;
    for (size_t n = 0; n < nvr; n++) {
        if (out_of_range(c, fn, vr + n, 1, base, N_BOOLEANS)) return GLUE_ERROR;
        const unsigned k = vr[n] - base;
        if (!settable(c, fn, BOOLEAN_KIND[k], BOOLEAN_NAMES[k])) return GLUE_ERROR;
    }
    return GLUE_OK; /* every Boolean is an output: nothing is ever stored */
}

int glue_no_variables(Instance *c, const char *fn, int allowed, const unsigned vr[], size_t nvr,
                      const char *type) {
    if (glue_not_allowed(c, fn, allowed)) return GLUE_ERROR;
    if (nvr > 0)
        return glue_fail(c, GLUE_ERROR, "%s: the model has no %s variables (vr %u)", fn, type,
                         vr ? vr[0] : 0u);
    return GLUE_OK;
}

/* ------------------------------------------------------------------ FMU states */

static void fill_payload(Payload *p, const Instance *c) {
    memset(p, 0, sizeof *p);
    p->magic = GLUE_FMU_STATE_MAGIC;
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
    if (p->magic != GLUE_FMU_STATE_MAGIC || p->size != sizeof(Payload))
        return "not an FMU state of this model";
    if (strncmp(p->guid, MODEL_GUID, sizeof p->guid) != 0)
        return "an FMU state of another model version (GUID differs)";
    if (p->type != GLUE_ME && p->type != GLUE_COSIM) return "unknown FMU type";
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

int glue_get_state(Instance *c, const char *fn, void **state) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    if (!state) return glue_fail(c, GLUE_ERROR, "%s: FMUstate pointer is NULL", fn);
    FmuState *s = NULL;
    if (*state) {
        s = live_state(*state);
        if (!s)
            return glue_fail(c, GLUE_ERROR,
                             "%s: *FMUstate is neither NULL nor a live FMU state of this model "
                             "(freed, or never returned by it)",
                             fn);
    } else {
        s = (FmuState *)c->alloc(1, sizeof(FmuState));
        if (!s) return glue_fail(c, GLUE_ERROR, "%s: out of memory", fn);
        memset(s, 0, sizeof *s);
        s->owner = c;
        s->release = c->release;
        fill_payload(&s->p, c);
        register_state(s);
        *state = s;
        return GLUE_OK;
    }
    fill_payload(&s->p, c);
    return GLUE_OK;
}

int glue_set_state(Instance *c, const char *fn, const void *state) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    const FmuState *s = live_state(state);
    if (!s)
        return glue_fail(c, GLUE_ERROR,
                         "%s: not a live FMU state of this model (NULL, freed, or never "
                         "returned by it)",
                         fn);
    if (s->p.type != (int32_t)c->type)
        return glue_fail(c, GLUE_ERROR, "%s: the state was taken from a %s instance, this one is %s",
                         fn, type_name(s->p.type), type_name(c->type));
    memcpy(&c->d, &s->p.d, sizeof c->d);
    c->phase = s->p.phase;
    return GLUE_OK;
}

int glue_free_state(Instance *c, const char *fn, void **state) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    if (!state) return glue_fail(c, GLUE_ERROR, "%s: FMUstate pointer is NULL", fn);
    if (!*state) return GLUE_OK;
    FmuState *s = (FmuState *)*state;
    if (!unregister_state(s))
        return glue_fail(c, GLUE_ERROR,
                         "%s: not a live FMU state of this model (freed already, or never "
                         "returned by it)",
                         fn);
    GlueRelease release = s->release;
    memset(s, 0, sizeof *s);
    release(s);
    *state = NULL;
    return GLUE_OK;
}

int glue_serialized_size(Instance *c, const char *fn, const void *state, size_t *size) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    if (!size) return glue_fail(c, GLUE_ERROR, "%s: size pointer is NULL", fn);
    if (!live_state(state))
        return glue_fail(c, GLUE_ERROR, "%s: not a live FMU state of this model", fn);
    *size = SERIALIZED_SIZE;
    return GLUE_OK;
}

int glue_serialize(Instance *c, const char *fn, const void *state, unsigned char data[],
                   size_t size) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    const FmuState *s = live_state(state);
    if (!s) return glue_fail(c, GLUE_ERROR, "%s: not a live FMU state of this model", fn);
    if (!data || size < SERIALIZED_SIZE)
        return glue_fail(c, GLUE_ERROR, "%s: buffer %s of %zu bytes, a state needs %zu", fn,
                         data ? "" : "(NULL)", size, SERIALIZED_SIZE);
    const uint64_t sum = checksum((const unsigned char *)&s->p, sizeof s->p);
    memcpy(data, &s->p, sizeof s->p);
    memcpy(data + sizeof s->p, &sum, sizeof sum);
    return GLUE_OK;
}

int glue_deserialize(Instance *c, const char *fn, const unsigned char data[], size_t size,
                     void **state) {
    if (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL)) return GLUE_ERROR;
    if (!state) return glue_fail(c, GLUE_ERROR, "%s: FMUstate pointer is NULL", fn);
    if (!data || size != SERIALIZED_SIZE)
        return glue_fail(c, GLUE_ERROR, "%s: %zu bytes%s is not a serialized state of %zu bytes",
                         fn, size, data ? "" : " (NULL)", SERIALIZED_SIZE);
    uint64_t sum;
    memcpy(&sum, data + sizeof(Payload), sizeof sum);
    if (sum != checksum(data, sizeof(Payload)))
        return glue_fail(c, GLUE_ERROR, "%s: checksum mismatch (damaged or not a state)", fn);
    FmuState *s = (FmuState *)c->alloc(1, sizeof(FmuState));
    if (!s) return glue_fail(c, GLUE_ERROR, "%s: out of memory", fn);
    memset(s, 0, sizeof *s);
    memcpy(&s->p, data, sizeof s->p);
    const char *problem = payload_problem(&s->p);
    if (problem) {
        c->release(s);
        return glue_fail(c, GLUE_ERROR, "%s: the data holds %s", fn, problem);
    }
    s->owner = c;
    s->release = c->release;
    register_state(s);
    *state = s;
    return GLUE_OK;
}

/* ------------------------------------------------------------------ Model Exchange */

int glue_enter_event_mode(Instance *c, const char *fn) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_EVENT | ST_CONTINUOUS)) return GLUE_ERROR;
    c->phase = ST_EVENT;
    return GLUE_OK;
}

int glue_check_event_update(Instance *c, const char *fn) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_EVENT)) return GLUE_ERROR;
    return GLUE_OK;
}

int glue_enter_continuous_time_mode(Instance *c, const char *fn) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_EVENT)) return GLUE_ERROR;
    c->phase = ST_CONTINUOUS;
    return GLUE_OK;
}

int glue_check_completed_integrator_step(Instance *c, const char *fn, const void *a,
                                         const void *b) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_CONTINUOUS)) return GLUE_ERROR;
    if (!a || !b) return glue_fail(c, GLUE_ERROR, "%s: NULL output argument", fn);
    return GLUE_OK;
}

int glue_set_time(Instance *c, const char *fn, double time) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_EVENT | ST_CONTINUOUS)) return GLUE_ERROR;
    if (!isfinite(time)) return glue_fail(c, GLUE_ERROR, "%s: time = %g is not finite", fn, time);
    c->d.time = time;
    return GLUE_OK;
}

int glue_set_continuous_states(Instance *c, const char *fn, const double x[], size_t nx) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_EVENT | ST_CONTINUOUS)) return GLUE_ERROR;
    if (nx != N_STATES || !x)
        return glue_fail(c, GLUE_ERROR, "%s: got %zu states%s, the model has %d", fn, nx,
                         x ? "" : " (NULL)", N_STATES);
    for (size_t n = 0; n < nx; n++)
        if (!isfinite(x[n]))
            return glue_fail(c, GLUE_ERROR, "%s: %s = %g is not finite at t = %g", fn,
                             REAL_NAMES[STATE_VR[n]], x[n], c->d.time);
    for (size_t n = 0; n < nx; n++) c->d.r[STATE_VR[n]] = x[n];
    c->d.outputs_valid = 0;
    return GLUE_OK;
}

int glue_get_derivatives(Instance *c, const char *fn, double dx[], size_t nx) {
    char msg[512];
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_EVENT | ST_CONTINUOUS | ST_TERMINATED | ST_ERROR))
        return GLUE_ERROR;
    if (nx != N_STATES || !dx)
        return glue_fail(c, GLUE_ERROR, "%s: asked for %zu derivatives%s, the model has %d", fn,
                         nx, dx ? "" : " (NULL)", N_STATES);
    if (!c->d.initialized)
        return glue_fail(c, GLUE_ERROR, "%s: the model is not initialized", fn);
    if (model_derivatives(&c->d, msg, sizeof msg))
        return glue_fail(c, GLUE_ERROR, "%s: %s", fn, msg);
    for (size_t n = 0; n < nx; n++) dx[n] = c->d.r[DERIVATIVE_VR[n]];
    return GLUE_OK;
}

int glue_get_event_indicators(Instance *c, const char *fn, size_t nz) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (nz != 0)
        return glue_fail(c, GLUE_ERROR, "%s: the model has no event indicators (%zu asked)", fn,
                         nz);
    return GLUE_OK;
}

int glue_get_continuous_states(Instance *c, const char *fn, double x[], size_t nx) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (nx != N_STATES || !x)
        return glue_fail(c, GLUE_ERROR, "%s: asked for %zu states%s, the model has %d", fn, nx,
                         x ? "" : " (NULL)", N_STATES);
    if (c->phase == ST_INIT && glue_ensure_initialized(c) != GLUE_OK) return GLUE_ERROR;
    for (size_t n = 0; n < nx; n++) x[n] = c->d.r[STATE_VR[n]];
    return GLUE_OK;
}

int glue_get_nominals(Instance *c, const char *fn, double x_nominal[], size_t nx) {
    if (GLUE_ME_ONLY(c, fn)) return GLUE_ERROR;
    if (nx != N_STATES || !x_nominal)
        return glue_fail(c, GLUE_ERROR, "%s: asked for %zu%s, the model has %d", fn, nx,
                         x_nominal ? "" : " (NULL)", N_STATES);
    for (size_t n = 0; n < nx; n++) x_nominal[n] = STATE_NOMINAL[n];
    return GLUE_OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

int glue_do_step(Instance *c, const char *fn, double t, double h) {
    char msg[512];
    if (GLUE_COSIM_ONLY(c, fn)) return GLUE_ERROR;
    if (glue_not_allowed(c, fn, ST_STEP_COMPLETE)) return GLUE_ERROR;
    if (!(h > 0.0) || !isfinite(h))
        return glue_fail(c, GLUE_ERROR, "%s: communication step size %g must be positive", fn, h);
    if (!isfinite(t) || fabs(t - c->d.time) > 1e-9 * fmax(1.0, fabs(t)) + 1e-12)
        return glue_fail(c, GLUE_ERROR,
                         "%s: currentCommunicationPoint %.12g differs from the FMU time %.12g "
                         "(steps must follow each other)",
                         fn, t, c->d.time);
    if (!isfinite(t + h))
        return glue_fail(c, GLUE_ERROR, "%s: the time %g + %g overflows", fn, t, h);
    if (model_do_step(&c->d, h, msg, sizeof msg))
        return glue_fail(c, GLUE_ERROR, "%s: %s", fn, msg);
    c->d.time = t + h;
    return GLUE_OK;
}
