/* fmi2_host fuzz mode: seeded random FMI call sequences, in allowed and forbidden orders, on
 * random parameter sets.
 *
 * Per case: up to three instances, a parameter set (valid, extreme, NaN/inf, out of range,
 * inverted limits, poses outside the workspace) and a sequence of calls that follows the happy
 * path with probability p_happy and is otherwise drawn from every fmi2 function with random,
 * mostly wrong arguments (dead and foreign handles, NULL and zero-length arrays, wrong nx,
 * garbage FMU states and serialized buffers, bad step sizes and times).
 *
 * The host keeps its own model of each instance's FMI phase and time, and checks per call:
 *  - a call that FMI 2.0 (or this FMU's documented contract) forbids must be rejected;
 *  - a rejected call on a live instance logs at least one error message during the call;
 *  - a call on a dead, foreign or NULL handle returns fmi2Error and logs nothing;
 *  - a rejected call changes no variable, and every value read is finite;
 *  - an FMU state restored (directly or through serialize/deserialize) gives back exactly the
 *    values read when it was taken;
 *  - the FMU frees every block it allocated by fmi2FreeInstance, and nothing twice.
 * The summary is one JSON object on stdout; the exit code is 1 when any check failed. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "host.h"

#define MAX_SLOTS 3
#define MAX_STATES 6
#define MAX_BUFS 3
#define MAX_DEAD 32
#define MAX_PARAMS 24
#define MAX_PROBLEMS 12

typedef enum { P_NONE, P_INST, P_INIT, P_STEP, P_EVENT, P_CONT, P_TERM, P_ERROR, P_FATAL } HPhase;
static const char *const PHASE_NAMES[] = {"none",  "instantiated", "init",  "step",
                                          "event", "continuous",   "terminated", "error",
                                          "fatal"};

typedef struct {
    double r[N_REALS];
    fmi2Integer i[N_INTEGERS];
    fmi2Boolean b[N_BOOLEANS];
} Values;

typedef struct {
    fmi2Component c;
    fmi2Type type;
    int has_logger;
    LogEnv log;
    char name[320];
    HPhase phase;
    double time;
    int setup_done;
    int base_applied; /* the case's base parameters, re-applied after each reset */
    double tau_hold[N_CABLES];
    int have_hold;
    int me_stage;
    double x[N_STATES], dx[N_STATES];
} Slot;

typedef struct {
    fmi2FMUstate s; /* NULL = unused */
    int owner;
    fmi2Type type;
    HPhase phase;
    double time;
    int have_values;
    Values v;
} StateRec;

typedef struct {
    unsigned char *bytes;
    size_t size;
    fmi2Type type;
    HPhase phase;
    double time;
    int have_values;
    Values v;
} BufRec;

typedef struct {
    int is_int;
    fmi2ValueReference vr;
    double value;
    int ivalue;
    int in_init; /* set in initialization mode instead of instantiated */
    int done;
} Param;

typedef struct {
    long cases, calls, status[7];
    long rejected, with_message, without_message, unreachable;
    long must_reject, inconsistencies;
    long fn_ok[FN_COUNT], fn_rejected[FN_COUNT];
    long dead_handle_calls, steps_ok, inits_ok, me_steps_ok, restores_checked, unchanged_checked;
    long alloc_failures_injected, leaks;
    double max_case_seconds;
    long slowest_case;
    int n_problems;
    char problems[MAX_PROBLEMS][240];
} Stats;

typedef struct {
    const Api *api;
    Rng rng;
    long case_no;
    int trace;
    Slot slot[MAX_SLOTS];
    StateRec st[MAX_STATES];
    BufRec buf[MAX_BUFS];
    void *dead[MAX_DEAD]; /* freed instances and states */
    int n_dead;
    Param param[MAX_PARAMS];
    int n_param;
    int base_nodes;
    double p_happy;
    size_t ser_size; /* serialized state size, once the FMU told it */
    long call_index;
    /* per call */
    long log_before, errors_before, bad_before;
    Values a, b;
} Ctx;

static Stats stats;
static double trace_clock;
static double now(void);
static unsigned char foreign[4096]; /* a pointer no FMU function may take for one of its own */
static fmi2ValueReference all_reals[N_REALS], all_ints[N_INTEGERS], all_bools[N_BOOLEANS];
static Ctx ctx_storage;

/* ------------------------------------------------------------------ bookkeeping */

static void problem(Ctx *x, const char *fmt, const char *a, const char *b) {
    char text[200];
    snprintf(text, sizeof text, fmt, a, b);
    stats.inconsistencies++;
    if (stats.n_problems < MAX_PROBLEMS)
        snprintf(stats.problems[stats.n_problems++], sizeof stats.problems[0],
                 "case %ld call %ld: %s", x->case_no, x->call_index, text);
    if (x->trace)
        fprintf(stderr, "PROBLEM case %ld call %ld: %s\n", x->case_no, x->call_index, text);
}

static void begin(Ctx *x, Slot *s) {
    x->log_before = host_logger_calls;
    x->errors_before = s ? s->log.errors : 0;
    x->bad_before = s ? s->log.bad_calls : 0;
}

/* Records the outcome of one call. s = the live slot called, or NULL for a dead, foreign or NULL
 * handle; must = FMI forbids the call (it has to be rejected). Returns 1 if it was rejected. */
static int record(Ctx *x, int fn, Slot *s, fmi2Status st, int must, const char *what) {
    x->call_index++;
    stats.calls++;
    stats.status[(unsigned)st <= fmi2Pending ? (int)st : 6]++;
    const int rejected = st == fmi2Error || st == fmi2Fatal;
    if (rejected)
        stats.fn_rejected[fn]++;
    else
        stats.fn_ok[fn]++;
    if (x->trace) {
        const double t = now();
        fprintf(stderr, "  #%ld %s [%s] %s%s -> %s (%.1f ms)\n", x->call_index, FN_NAMES[fn],
                s ? PHASE_NAMES[s->phase] : "dead", what, must ? " (must reject)" : "",
                status_name(st), 1e3 * (t - trace_clock));
        trace_clock = t;
    }
    if (st != fmi2OK && st != fmi2Error && st != fmi2Fatal)
        problem(x, "%s returned %s (this FMU only answers ok, error or fatal)", FN_NAMES[fn],
                status_name(st));
    if (must) stats.must_reject++;
    if (!s) {
        stats.dead_handle_calls++;
        if (st != fmi2Error) problem(x, "%s on a dead handle returned %s", FN_NAMES[fn],
                                     status_name(st));
        if (host_logger_calls != x->log_before)
            problem(x, "%s on a dead handle called a logger (%s)", FN_NAMES[fn], what);
        if (rejected) {
            stats.rejected++;
            stats.unreachable++;
        }
        return rejected;
    }
    if (s->log.bad_calls != x->bad_before)
        problem(x, "%s: bad logger call (wrong instance name, NULL string or '%%'): %s",
                FN_NAMES[fn], s->log.last);
    if (rejected) {
        stats.rejected++;
        if (!s->has_logger)
            stats.unreachable++;
        else if (s->log.errors > x->errors_before)
            stats.with_message++;
        else {
            stats.without_message++;
            problem(x, "%s rejected without a log message (%s)", FN_NAMES[fn], what);
        }
        s->phase = st == fmi2Fatal ? P_FATAL : (s->phase == P_FATAL ? P_FATAL : P_ERROR);
    } else if (must) {
        problem(x, "%s accepted a forbidden call: %s", FN_NAMES[fn], what);
    }
    return rejected;
}

static int is_running(const Slot *s) {
    return s->phase == P_STEP || s->phase == P_EVENT || s->phase == P_CONT;
}

/* Reads every variable; 1 = all three reads succeeded (the reads are checked calls too). */
static int read_values(Ctx *x, Slot *s, Values *v) {
    const Api *api = x->api;
    begin(x, s);
    if (record(x, FN_GetReal, s, api->GetReal(s->c, all_reals, N_REALS, v->r), 0, "all reals"))
        return 0;
    for (int n = 0; n < N_REALS; n++)
        if (!isfinite(v->r[n])) {
            problem(x, "fmi2GetReal returned ok with %s not finite", REAL_NAMES[n], "");
            return 0;
        }
    begin(x, s);
    if (record(x, FN_GetInteger, s, api->GetInteger(s->c, all_ints, N_INTEGERS, v->i), 0,
               "all integers"))
        return 0;
    begin(x, s);
    if (record(x, FN_GetBoolean, s, api->GetBoolean(s->c, all_bools, N_BOOLEANS, v->b), 0,
               "all booleans"))
        return 0;
    return 1;
}

static int same_values(const Values *a, const Values *b) { return memcmp(a, b, sizeof *a) == 0; }

/* Values can be read without side effects in every phase but initialization mode (where a read
 * solves the statics) and fatal. */
static int readable(const Slot *s) {
    return s->c && s->has_logger && s->phase != P_INIT && s->phase != P_FATAL && s->phase != P_NONE;
}

static void push_dead(Ctx *x, void *p) {
    if (x->n_dead < MAX_DEAD)
        x->dead[x->n_dead++] = p;
    else
        x->dead[rng_int(&x->rng, 0, MAX_DEAD - 1)] = p;
}

/* A handle that is not a live instance: freed, foreign, NULL, or a live FMU state. */
static void *bad_handle(Ctx *x) {
    const int k = rng_int(&x->rng, 0, 5);
    if (k <= 1 && x->n_dead) return x->dead[rng_int(&x->rng, 0, x->n_dead - 1)];
    if (k == 2) return foreign + 64 * rng_int(&x->rng, 0, 32);
    if (k == 3)
        for (int n = 0; n < MAX_STATES; n++)
            if (x->st[n].s) return x->st[n].s;
    if (k == 4) return NULL;
    return foreign;
}

static int slot_of_state_owner_freed(Ctx *x, int slot) {
    int n_freed = 0;
    for (int n = 0; n < MAX_STATES; n++)
        if (x->st[n].s && x->st[n].owner == slot) {
            push_dead(x, x->st[n].s);
            x->st[n].s = NULL;
            n_freed++;
        }
    return n_freed;
}

/* ------------------------------------------------------------------ parameters */

static double extreme(Rng *r) {
    static const double v[] = {1e300, -1e300, 1e-300, -1e-300, 0.0, -1.0, 1e30, -1e30, 5e-324,
                               1.7976931348623157e308};
    return v[rng_int(r, 0, (int)(sizeof v / sizeof v[0]) - 1)];
}

static double special(Rng *r) {
    switch (rng_int(r, 0, 2)) {
        case 0: return NAN;
        case 1: return INFINITY;
        default: return -INFINITY;
    }
}

static double random_real(Rng *r, fmi2ValueReference vr) {
    const double start = REAL_START[vr];
    const int k = rng_int(r, 0, 99);
    if (k < 45) return start != 0.0 ? start * (0.8 + 0.45 * rng_uniform(r)) : 0.1 * rng_uniform(r);
    if (k < 55) {
        const double bound = rng_chance(r, 0.5) ? REAL_MIN[vr] : REAL_MAX[vr];
        return isfinite(bound) ? bound : extreme(r);
    }
    if (k < 70) return extreme(r);
    if (k < 80) return special(r);
    if (k < 88) {
        if (isfinite(REAL_MIN[vr]) && rng_chance(r, 0.5)) return REAL_MIN[vr] - 1.0;
        if (isfinite(REAL_MAX[vr])) return REAL_MAX[vr] + 1.0;
        return -start - 1.0;
    }
    const double mag = pow(10.0, -6.0 + 12.0 * rng_uniform(r));
    return rng_chance(r, 0.8) ? mag : -mag;
}

static void add_real(Ctx *x, fmi2ValueReference vr, double value) {
    if (x->n_param >= MAX_PARAMS) return;
    x->param[x->n_param++] = (Param){0, vr, value, 0, rng_chance(&x->rng, 0.3), 0};
}

static void add_int(Ctx *x, fmi2ValueReference vr, int value) {
    if (x->n_param >= MAX_PARAMS) return;
    x->param[x->n_param++] = (Param){1, vr, 0.0, value, rng_chance(&x->rng, 0.3), 0};
}

static void make_parameters(Ctx *x) {
    Rng *r = &x->rng;
    x->n_param = 0;
    /* small chains keep a case fast; the physics does not depend on N for these checks */
    const int k = rng_int(r, 0, 999);
    /* N_MAX_NODES is rare: its statics alone take about a second */
    x->base_nodes = k < 450   ? 0
                    : k < 850 ? rng_int(r, 1, 3)
                    : k < 995 ? rng_int(r, 4, 10)
                              : N_MAX_NODES;
    if (rng_chance(r, 0.5)) { /* light cables and 2 % modal damping: stable at 1 ms */
        add_real(x, VR_CABLE_RHO, 0.0456);
        add_real(x, VR_CABLE_C, 20.0);
        x->param[x->n_param - 1].in_init = x->param[x->n_param - 2].in_init = 0;
    }
    const int scenario = rng_int(r, 0, 9);
    if (scenario == 0) { /* limits inverted */
        add_real(x, VR_CABLE_T_MIN, REAL_START[VR_CABLE_T_MAX] * 2.0);
        const int i = rng_int(r, 0, N_CABLES - 1);
        add_real(x, VR_MOTOR_TAU_MIN(i), REAL_START[VR_MOTOR_TAU_MAX(i)]);
        add_real(x, VR_MOTOR_TAU_MAX(i), REAL_START[VR_MOTOR_TAU_MIN(i)]);
    } else if (scenario == 1) { /* a pose outside the workspace, or above the pulleys */
        for (int a = 0; a < N_AXES; a++)
            add_real(x, VR_PLATFORM_R_START(a), -100.0 + 300.0 * rng_uniform(r));
    } else if (scenario == 2) { /* a pose anywhere in the pulleys' bounding box */
        for (int a = 0; a < N_AXES; a++) {
            double lo = INFINITY, hi = -INFINITY;
            for (int i = 0; i < N_CABLES; i++) {
                lo = fmin(lo, REAL_START[VR_PULLEY_R(i, a)]);
                hi = fmax(hi, REAL_START[VR_PULLEY_R(i, a)]);
            }
            if (a == N_AXES - 1) lo = 0.0;
            add_real(x, VR_PLATFORM_R_START(a), lo + (hi - lo) * rng_uniform(r));
        }
    } else if (scenario == 3) { /* a pulley moved, possibly onto another */
        const int i = rng_int(r, 0, N_CABLES - 1), j = rng_int(r, 0, N_CABLES - 1);
        for (int a = 0; a < N_AXES; a++)
            add_real(x, VR_PULLEY_R(i, a), rng_chance(r, 0.5) ? REAL_START[VR_PULLEY_R(j, a)]
                                                              : random_real(r, VR_PULLEY_R(i, a)));
    } else if (scenario == 5) { /* each fine alone, their product (EA) overflows or vanishes */
        const double e = rng_chance(r, 0.5) ? 1e300 : 1e-300;
        add_real(x, VR_CABLE_E, e);
        add_real(x, VR_CABLE_D, e);
    } else if (scenario == 4) { /* an out-of-range or extreme node count */
        static const int bad[] = {-1, N_MAX_NODES + 1, -2147483647 - 1, 2147483647, 1000};
        add_int(x, VR_N_NODES, bad[rng_int(r, 0, 4)]);
    }
    /* a handful of random parameters and inputs, each a random kind of value */
    const int extra = rng_int(r, 0, 6);
    for (int n = 0; n < extra; n++) {
        fmi2ValueReference vr;
        int tries = 0;
        do vr = (fmi2ValueReference)rng_int(r, 0, N_REALS - 1);
        while (REAL_KIND[vr] != HK_PARAMETER && REAL_KIND[vr] != HK_INPUT && ++tries < 200);
        if (REAL_KIND[vr] != HK_PARAMETER && REAL_KIND[vr] != HK_INPUT) continue;
        /* tiny internal steps are valid but make a case take minutes: keep them out */
        if (vr == VR_H_INTERNAL) {
            static const double h[] = {0.0, 1e-4, 5e-4, 2e-3, 1e300, 1e-300, -1e-3};
            add_real(x, vr, rng_chance(r, 0.15) ? special(r) : h[rng_int(r, 0, 6)]);
            continue;
        }
        add_real(x, vr, random_real(r, vr));
    }
}

/* ------------------------------------------------------------------ the calls */

static void cb_init(fmi2CallbackFunctions *cb, Slot *s, int logger) {
    memset(cb, 0, sizeof *cb);
    cb->logger = logger ? host_logger : NULL;
    cb->allocateMemory = alloc_tracked;
    cb->freeMemory = alloc_free_tracked;
    cb->componentEnvironment = &s->log;
}

static void clear_slot(Slot *s) {
    memset(s, 0, sizeof *s);
    s->phase = P_NONE;
}

static void act_instantiate(Ctx *x, int k, int bad) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    fmi2CallbackFunctions cb;
    clear_slot(s);
    const int variant = bad ? rng_int(r, 0, 9) : -1;
    s->type = rng_chance(r, 0.75) ? fmi2CoSimulation : fmi2ModelExchange;
    s->has_logger = variant != 7;
    if (variant == 8 && rng_chance(r, 0.5)) { /* a long name: the logger must get all of it */
        memset(s->name, 'n', sizeof s->name - 1);
        s->name[sizeof s->name - 1] = 0;
    } else {
        snprintf(s->name, sizeof s->name, "fuzz%d", k);
    }
    s->log.name = s->name;
    cb_init(&cb, s, s->has_logger);
    const char *name = s->name, *guid = MODEL_GUID;
    int type = (int)s->type, must = 0, unreachable = 0;
    long failing = 0;
    switch (variant) {
        case 0: name = NULL; must = 1; s->log.name = "CablePlatform"; break;
        case 1: name = ""; must = 1; s->log.name = ""; break;
        case 2: guid = "{00000000-0000-0000-0000-000000000000}"; must = 1; break;
        case 3: guid = NULL; must = 1; break;
        case 4: type = rng_chance(r, 0.5) ? 2 : -7; must = 1; break;
        case 5: cb.allocateMemory = NULL; must = 1; break;
        case 6: failing = rng_int(r, 1, 2); must = 1; break; /* out of memory: either block */
        default: break;
    }
    if (variant == 9) unreachable = 1; /* no callbacks at all */
    if (failing) {
        alloc_inject_failures(failing);
        stats.alloc_failures_injected++;
    }
    begin(x, s);
    fmi2Component c = x->api->Instantiate(name, (fmi2Type)type, guid, "file:///nonexistent/",
                                          unreachable ? NULL : &cb, fmi2False,
                                          rng_chance(r, 0.2) ? fmi2True : fmi2False);
    alloc_inject_failures(0);
    const int rejected = c == NULL;
    x->call_index++;
    stats.calls++;
    stats.status[rejected ? fmi2Error : fmi2OK]++;
    if (rejected)
        stats.fn_rejected[FN_Instantiate]++;
    else
        stats.fn_ok[FN_Instantiate]++;
    if (must) stats.must_reject++;
    if (x->trace)
        fprintf(stderr, "  #%ld fmi2Instantiate variant %d -> %s\n", x->call_index, variant,
                rejected ? "NULL" : "instance");
    if (rejected) {
        stats.rejected++;
        if (unreachable || !s->has_logger)
            stats.unreachable++;
        else if (s->log.errors > x->errors_before)
            stats.with_message++;
        else {
            stats.without_message++;
            problem(x, "fmi2Instantiate rejected without a log message (variant %s)%s",
                    variant == 6 ? "out of memory" : "bad argument", "");
        }
        clear_slot(s);
        return;
    }
    if (must) problem(x, "fmi2Instantiate accepted bad arguments%s%s", "", "");
    if (s->log.bad_calls) problem(x, "fmi2Instantiate: bad logger call%s%s", "", "");
    s->c = c;
    s->type = (fmi2Type)type;
    s->phase = P_INST;
}

static void act_free(Ctx *x, int k) {
    Slot *s = &x->slot[k];
    if (!s->c) return;
    x->api->FreeInstance(s->c);
    x->call_index++;
    stats.calls++;
    stats.status[fmi2OK]++;
    stats.fn_ok[FN_FreeInstance]++;
    if (x->trace) fprintf(stderr, "  #%ld fmi2FreeInstance slot %d\n", x->call_index, k);
    push_dead(x, s->c);
    slot_of_state_owner_freed(x, k);
    clear_slot(s);
}

/* A random component function, called with a handle that is not a live instance. */
static void act_dead_call(Ctx *x) {
    const Api *api = x->api;
    void *h = bad_handle(x);
    const int fn = rng_int(&x->rng, FN_SetDebugLogging, FN_COUNT - 1);
    if (fn == FN_Instantiate) return;
    begin(x, NULL);
    const int st = dead_call(api, fn, h, x->st[0].s);
    if (st < 0) return;
    if (fn == FN_FreeInstance) { /* double free / free of a foreign pointer: a no-op */
        x->call_index++;
        stats.calls++;
        stats.dead_handle_calls++;
        stats.status[fmi2OK]++;
        stats.fn_ok[FN_FreeInstance]++;
        if (host_logger_calls != x->log_before)
            problem(x, "fmi2FreeInstance of a dead handle called a logger%s%s", "", "");
        return;
    }
    record(x, fn, NULL, (fmi2Status)st, 1, "dead or foreign handle");
}

static void apply_param(Ctx *x, Slot *s, const Param *p) {
    const Api *api = x->api;
    const int must = s->phase == P_TERM || s->phase == P_ERROR;
    char what[160];
    begin(x, s);
    if (p->is_int) {
        const fmi2Integer v = p->ivalue;
        const int bad = v < INTEGER_MIN[p->vr] || v > INTEGER_MAX[p->vr] ||
                        (INTEGER_KIND[p->vr] == HK_PARAMETER && is_running(s));
        snprintf(what, sizeof what, "%s = %d", INTEGER_NAMES[p->vr], v);
        record(x, FN_SetInteger, s, api->SetInteger(s->c, &p->vr, 1, &v), must || bad, what);
    } else {
        const double v = p->value;
        const int bad = !isfinite(v) || v < REAL_MIN[p->vr] || v > REAL_MAX[p->vr] ||
                        (REAL_KIND[p->vr] == HK_PARAMETER && is_running(s));
        snprintf(what, sizeof what, "%s = %g", REAL_NAMES[p->vr], v);
        record(x, FN_SetReal, s, api->SetReal(s->c, &p->vr, 1, &v), must || bad, what);
    }
}

static int find_state(Ctx *x, int want_live) {
    int idx[MAX_STATES], n = 0;
    for (int k = 0; k < MAX_STATES; k++)
        if ((x->st[k].s != NULL) == want_live) idx[n++] = k;
    return n ? idx[rng_int(&x->rng, 0, n - 1)] : -1;
}

/* A well-behaved state round trip: take a state, serialize it, deserialize it, restore it and
 * compare every value with those read when it was taken. The states stay for later calls. */
static void act_roundtrip(Ctx *x, int k) {
    const Api *api = x->api;
    Slot *s = &x->slot[k];
    const int n1 = find_state(x, 0);
    if (n1 < 0 || !readable(s)) return;
    if (!read_values(x, s, &x->a)) return;
    fmi2FMUstate taken = NULL, back = NULL;
    size_t size = 0;
    begin(x, s);
    if (record(x, FN_GetFMUstate, s, api->GetFMUstate(s->c, &taken), 0, "round trip")) return;
    StateRec *sr = &x->st[n1];
    *sr = (StateRec){taken, k, s->type, s->phase, s->time, 1, x->a};
    begin(x, s);
    if (record(x, FN_SerializedFMUstateSize, s, api->SerializedFMUstateSize(s->c, taken, &size), 0,
               "round trip"))
        return;
    x->ser_size = size;
    BufRec *br = &x->buf[rng_int(&x->rng, 0, MAX_BUFS - 1)];
    free(br->bytes);
    br->size = 0;
    br->bytes = (unsigned char *)malloc(size);
    if (!br->bytes) return;
    begin(x, s);
    if (record(x, FN_SerializeFMUstate, s,
               api->SerializeFMUstate(s->c, taken, (fmi2Byte *)br->bytes, size), 0, "round trip"))
        return;
    br->size = size;
    br->type = sr->type;
    br->phase = sr->phase;
    br->time = sr->time;
    br->have_values = 1;
    br->v = x->a;
    const int n2 = find_state(x, 0);
    if (n2 < 0) return;
    begin(x, s);
    if (record(x, FN_DeSerializeFMUstate, s,
               api->DeSerializeFMUstate(s->c, (const fmi2Byte *)br->bytes, size, &back), 0,
               "round trip"))
        return;
    x->st[n2] = (StateRec){back, k, sr->type, sr->phase, sr->time, 1, x->a};
    /* move away from the state (a step or a reset), then restore the deserialized copy */
    begin(x, s);
    if (s->phase == P_STEP &&
        !record(x, FN_DoStep, s, api->DoStep(s->c, s->time, 1e-3, 1), 0, "round trip"))
        s->time += 1e-3, stats.steps_ok++;
    begin(x, s);
    if (record(x, FN_SetFMUstate, s, api->SetFMUstate(s->c, back), 0, "round trip")) return;
    s->phase = sr->phase;
    s->time = sr->time;
    s->have_hold = 0;
    if (readable(s) && read_values(x, s, &x->b)) {
        stats.restores_checked++;
        if (!same_values(&x->a, &x->b))
            problem(x, "a serialized, deserialized and restored state gave other values%s%s",
                    "", "");
    }
}

/* The next call of a well-behaved host. */
static void act_happy(Ctx *x, int k) {
    const Api *api = x->api;
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    char what[96];
    if (!s->c) {
        act_instantiate(x, k, 0);
        return;
    }
    if (rng_chance(r, 0.04)) {
        act_roundtrip(x, k);
        return;
    }
    switch (s->phase) {
        case P_INST:
            if (!s->setup_done) {
                const double t0 = rng_chance(r, 0.7) ? 0.0 : 10.0 * rng_uniform(r);
                begin(x, s);
                if (!record(x, FN_SetupExperiment, s,
                            api->SetupExperiment(s->c, fmi2False, 0.0, t0, fmi2False, 0.0), 0,
                            "valid")) {
                    s->time = t0;
                }
                s->setup_done = 1;
                return;
            }
            if (!s->base_applied) {
                const fmi2ValueReference vr = VR_N_NODES;
                const fmi2Integer n = x->base_nodes;
                s->base_applied = 1;
                begin(x, s);
                char text[32];
                snprintf(text, sizeof text, "N_nodes = %d (base)", n);
                record(x, FN_SetInteger, s, api->SetInteger(s->c, &vr, 1, &n), 0, text);
                return;
            }
            for (int n = 0; n < x->n_param; n++)
                if (!x->param[n].done && !x->param[n].in_init) {
                    x->param[n].done = 1;
                    apply_param(x, s, &x->param[n]);
                    return;
                }
            begin(x, s);
            if (!record(x, FN_EnterInitializationMode, s, api->EnterInitializationMode(s->c), 0,
                        "valid"))
                s->phase = P_INIT;
            return;
        case P_INIT:
            for (int n = 0; n < x->n_param; n++)
                if (!x->param[n].done) {
                    x->param[n].done = 1;
                    apply_param(x, s, &x->param[n]);
                    return;
                }
            begin(x, s);
            if (!record(x, FN_ExitInitializationMode, s, api->ExitInitializationMode(s->c), 0,
                        "valid")) {
                s->phase = s->type == fmi2CoSimulation ? P_STEP : P_EVENT;
                stats.inits_ok++;
            }
            return;
        case P_STEP:
            if (!s->have_hold || rng_chance(r, 0.2)) {
                fmi2ValueReference vr[N_CABLES];
                fmi2Real tau[N_CABLES];
                for (int i = 0; i < N_CABLES; i++) {
                    vr[i] = s->have_hold ? VR_MOTOR_TAU(i) : VR_MOTOR_TAU_HOLD(i);
                    tau[i] = s->tau_hold[i] * (1.0 + 0.02 * (rng_uniform(r) - 0.5));
                }
                begin(x, s);
                if (!s->have_hold) {
                    if (!record(x, FN_GetReal, s, api->GetReal(s->c, vr, N_CABLES, s->tau_hold),
                                0, "holding torques"))
                        s->have_hold = 1;
                } else {
                    record(x, FN_SetReal, s, api->SetReal(s->c, vr, N_CABLES, tau), 0, "torques");
                }
                return;
            }
            {
                const double h = rng_chance(r, 0.9) ? 1e-3 : 1e-2;
                snprintf(what, sizeof what, "t = %g, h = %g", s->time, h);
                begin(x, s);
                if (!record(x, FN_DoStep, s, api->DoStep(s->c, s->time, h, fmi2True), 0, what)) {
                    s->time += h;
                    stats.steps_ok++;
                }
            }
            return;
        case P_EVENT: {
            fmi2EventInfo info;
            begin(x, s);
            if (rng_chance(r, 0.5)) {
                record(x, FN_NewDiscreteStates, s, api->NewDiscreteStates(s->c, &info), 0, "valid");
            } else if (!record(x, FN_EnterContinuousTimeMode, s,
                               api->EnterContinuousTimeMode(s->c), 0, "valid")) {
                s->phase = P_CONT;
                s->me_stage = 0;
            }
            return;
        }
        case P_CONT: { /* explicit Euler: x, dx, time, x + h dx, completed */
            const double h = 1e-5;
            fmi2Boolean enter = 0, term = 0;
            const int stage = s->me_stage;
            s->me_stage = (s->me_stage + 1) % 5;
            begin(x, s);
            switch (stage) {
                case 0:
                    record(x, FN_GetContinuousStates, s,
                           api->GetContinuousStates(s->c, s->x, N_STATES), 0, "valid");
                    return;
                case 1:
                    record(x, FN_GetDerivatives, s, api->GetDerivatives(s->c, s->dx, N_STATES),
                           0, "valid");
                    return;
                case 2:
                    if (!record(x, FN_SetTime, s, api->SetTime(s->c, s->time + h), 0, "valid"))
                        s->time += h;
                    return;
                case 3:
                    for (int n = 0; n < N_STATES; n++) s->x[n] += h * s->dx[n];
                    record(x, FN_SetContinuousStates, s,
                           api->SetContinuousStates(s->c, s->x, N_STATES), 0, "euler");
                    return;
                default:
                    if (!record(x, FN_CompletedIntegratorStep, s,
                                api->CompletedIntegratorStep(s->c, fmi2True, &enter, &term), 0,
                                "valid"))
                        stats.me_steps_ok++;
                    return;
            }
        }
        case P_TERM:
        case P_ERROR:
            if (rng_chance(r, 0.15)) {
                act_free(x, k);
                return;
            }
            begin(x, s);
            if (s->phase == P_ERROR && rng_chance(r, 0.2)) {
                if (!record(x, FN_Terminate, s, api->Terminate(s->c), 0, "from error"))
                    s->phase = P_TERM;
                return;
            }
            if (!record(x, FN_Reset, s, api->Reset(s->c), 0, "valid")) {
                s->phase = P_INST;
                s->time = 0.0;
                s->setup_done = s->base_applied = s->have_hold = 0;
            }
            return;
        default:
            return;
    }
}


/* A state handle for a call: live (index >= 0 in *rec), or dead / foreign / NULL / an instance. */
static fmi2FMUstate pick_state(Ctx *x, int k, int *rec) {
    Rng *r = &x->rng;
    *rec = -1;
    const int v = rng_int(r, 0, 9);
    if (v < 6) {
        const int n = find_state(x, 1);
        if (n >= 0) {
            *rec = n;
            return x->st[n].s;
        }
    }
    if (v == 6 && x->n_dead) return x->dead[rng_int(r, 0, x->n_dead - 1)];
    if (v == 7) return x->slot[k].c; /* an instance is not a state */
    if (v == 8) return NULL;
    return foreign + 8 * rng_int(r, 0, 100);
}

static void act_state(Ctx *x, int k, int kind) {
    const Api *api = x->api;
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    int rec;
    const int fatal = s->phase == P_FATAL;
    switch (kind) {
        case 0: { /* get */
            const int v = rng_int(r, 0, 9);
            int n = find_state(x, v < 7 ? 0 : 1);
            fmi2FMUstate tmp = v == 8 ? (fmi2FMUstate)foreign : NULL;
            if (v < 7 && n < 0) return; /* no free record */
            if (v == 7 && n < 0) return;
            if (v == 7) tmp = x->st[n].s;
            const int readable_now = readable(s);
            if (readable_now && !read_values(x, s, &x->a)) return;
            begin(x, s);
            const int must = fatal || v >= 8;
            if (record(x, FN_GetFMUstate, s, api->GetFMUstate(s->c, v == 9 ? NULL : &tmp), must,
                       v == 7 ? "overwrite" : v == 8 ? "garbage *state" : v == 9 ? "NULL" : "new"))
                return;
            if (v >= 8) return;
            StateRec *sr = &x->st[n];
            if (v < 7) sr->owner = k;
            sr->s = tmp;
            sr->type = s->type;
            sr->phase = s->phase;
            sr->time = s->time;
            sr->have_values = readable_now;
            if (readable_now) sr->v = x->a;
            return;
        }
        case 1: { /* set */
            fmi2FMUstate h = pick_state(x, k, &rec);
            const int must = fatal || rec < 0 || x->st[rec].type != s->type;
            const int readable_before = readable(s);
            if (readable_before && !read_values(x, s, &x->a)) return;
            begin(x, s);
            if (record(x, FN_SetFMUstate, s, api->SetFMUstate(s->c, h), must,
                       rec >= 0 ? "live state" : "not a live state")) {
                if (readable_before && readable(s) && read_values(x, s, &x->b)) {
                    stats.unchanged_checked++;
                    if (!same_values(&x->a, &x->b))
                        problem(x, "a rejected fmi2SetFMUstate changed values%s%s", "", "");
                }
                return;
            }
            StateRec *sr = &x->st[rec];
            s->phase = sr->phase;
            s->time = sr->time;
            s->have_hold = 0;
            if (sr->have_values && readable(s) && read_values(x, s, &x->b)) {
                stats.restores_checked++;
                if (!same_values(&sr->v, &x->b))
                    problem(x, "fmi2SetFMUstate did not restore the values read when the state "
                            "was taken%s%s", "", "");
            }
            return;
        }
        case 2: { /* free */
            const int v = rng_int(r, 0, 9);
            fmi2FMUstate h = v == 8 ? NULL : pick_state(x, k, &rec);
            if (v == 8) rec = -1;
            const int null_ptr = v == 9;
            const int must = fatal || null_ptr || (rec < 0 && h != NULL);
            begin(x, s);
            if (record(x, FN_FreeFMUstate, s, api->FreeFMUstate(s->c, null_ptr ? NULL : &h), must,
                       null_ptr    ? "NULL pointer"
                       : rec >= 0 ? "live state"
                       : h        ? "not a live state"
                                  : "*state NULL"))
                return;
            if (h != NULL && !null_ptr)
                problem(x, "fmi2FreeFMUstate did not set *state to NULL%s%s", "", "");
            if (rec >= 0) {
                push_dead(x, x->st[rec].s);
                x->st[rec].s = NULL;
            }
            return;
        }
        case 3: { /* size */
            fmi2FMUstate h = pick_state(x, k, &rec);
            size_t size = 0;
            const int null_size = rng_chance(r, 0.15);
            begin(x, s);
            if (!record(x, FN_SerializedFMUstateSize, s,
                        api->SerializedFMUstateSize(s->c, h, null_size ? NULL : &size),
                        fatal || rec < 0 || null_size, "size"))
                x->ser_size = size;
            return;
        }
        case 4: { /* serialize */
            fmi2FMUstate h = pick_state(x, k, &rec);
            const int b = rng_int(r, 0, MAX_BUFS - 1);
            BufRec *br = &x->buf[b];
            if (!x->ser_size) return;
            size_t size = x->ser_size;
            const int v = rng_int(r, 0, 9);
            if (v == 7) size = x->ser_size - 1 - (size_t)rng_int(r, 0, 100);
            if (v == 8) size = 0;
            free(br->bytes);
            br->bytes = (unsigned char *)malloc(x->ser_size + 16);
            br->size = 0;
            if (!br->bytes) return;
            begin(x, s);
            if (record(x, FN_SerializeFMUstate, s,
                       api->SerializeFMUstate(s->c, h, v == 9 ? NULL : (fmi2Byte *)br->bytes, size),
                       fatal || rec < 0 || v >= 7, "serialize"))
                return;
            if (rec < 0) return;
            br->size = x->ser_size;
            br->type = x->st[rec].type;
            br->phase = x->st[rec].phase;
            br->time = x->st[rec].time;
            br->have_values = x->st[rec].have_values;
            if (br->have_values) br->v = x->st[rec].v;
            return;
        }
        default: { /* deserialize, from a valid, damaged, truncated or garbage buffer */
            const int b = rng_int(r, 0, MAX_BUFS - 1);
            BufRec *br = &x->buf[b];
            const int n = find_state(x, 0);
            if (n < 0) return;
            unsigned char *data = NULL;
            unsigned char garbage[512];
            size_t size = 0;
            int valid = 0, v = rng_int(r, 0, 9), null_ptr = 0;
            unsigned char *copy = NULL;
            if (v < 5 && br->size) {
                copy = (unsigned char *)malloc(br->size);
                if (!copy) return;
                memcpy(copy, br->bytes, br->size);
                data = copy;
                size = br->size;
                valid = 1;
                if (v == 1) { /* one byte changed: the checksum must see it */
                    copy[rng_int(r, 0, (int)size - 1)] ^= (unsigned char)rng_int(r, 1, 255);
                    valid = 0;
                } else if (v == 2) {
                    size -= (size_t)rng_int(r, 1, 64);
                    valid = 0;
                } else if (v == 3) {
                    null_ptr = 1;
                    valid = 0;
                }
            } else if (v < 8) {
                for (size_t q = 0; q < sizeof garbage; q++) garbage[q] = (unsigned char)rng_next(r);
                data = garbage;
                size = v == 5 ? sizeof garbage : v == 6 ? 0 : (size_t)-1;
                if (v == 7 && x->ser_size) { /* right size, random bytes */
                    copy = (unsigned char *)malloc(x->ser_size);
                    if (!copy) return;
                    for (size_t q = 0; q < x->ser_size; q++) copy[q] = (unsigned char)rng_next(r);
                    data = copy;
                    size = x->ser_size;
                }
            } else {
                data = NULL;
                size = x->ser_size;
            }
            fmi2FMUstate out = NULL;
            begin(x, s);
            const int rejected =
                record(x, FN_DeSerializeFMUstate, s,
                       api->DeSerializeFMUstate(s->c, (const fmi2Byte *)data, size,
                                                null_ptr ? NULL : &out),
                       fatal || !valid, valid ? "valid buffer" : "damaged or garbage buffer");
            if (valid && rejected && !fatal)
                problem(x, "fmi2DeSerializeFMUstate rejected a valid buffer%s%s", "", "");
            if (!rejected && out) {
                StateRec *sr = &x->st[n];
                sr->s = out;
                sr->owner = k;
                sr->type = br->type;
                sr->phase = br->phase;
                sr->time = br->time;
                sr->have_values = valid && br->have_values;
                if (sr->have_values) sr->v = br->v;
            }
            free(copy);
            return;
        }
    }
}

/* One call of a random function with random, mostly wrong arguments. Returns 1 if the call was
 * eligible for the "rejected changes nothing" check (a single call on the slot). */
static int act_random(Ctx *x, int k) {
    const Api *api = x->api;
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    const HPhase ph = s->phase;
    const int cs = s->type == fmi2CoSimulation, me = !cs, fatal = ph == P_FATAL;
    fmi2ValueReference vr[4];
    fmi2Real v[4] = {0, 0, 0, 0};
    fmi2Integer iv[4] = {0};
    fmi2Boolean bv[4] = {0};
    fmi2String sv[4] = {"a", "b", NULL, NULL};
    static fmi2Real big[N_STATES + 8];
    char what[200] = "";
    int must = fatal;
    const int fn = rng_int(r, FN_SetDebugLogging, FN_COUNT - 1);
    const int variant = rng_int(r, 0, 9);
    fmi2Status st;
    begin(x, s);
    switch (fn) {
        case FN_Instantiate:
        case FN_FreeInstance:
            return 0;
        case FN_SetDebugLogging: {
            static const fmi2String cats[] = {"logAll", "logStatusError", "nonsense"};
            const int null = variant < 3;
            must |= null;
            st = api->SetDebugLogging(s->c, (fmi2Boolean)rng_int(r, 0, 1), null ? 2 : 3,
                                      null ? NULL : cats);
            snprintf(what, sizeof what, "%s", null ? "NULL categories" : "3 categories");
            break;
        }
        case FN_SetupExperiment: {
            const double t0 = variant < 2 ? special(r) : variant < 4 ? extreme(r) : 0.0;
            const int stop_def = variant >= 4 && variant < 7;
            const double stop = variant == 4 ? t0 - 1.0 : variant == 5 ? NAN : 5.0;
            must |= ph != P_INST || !isfinite(t0) || (stop_def && !(stop >= t0));
            st = api->SetupExperiment(s->c, (fmi2Boolean)(variant & 1), -1.0, t0,
                                      (fmi2Boolean)stop_def, stop);
            snprintf(what, sizeof what, "start %g stop %g (defined %d)", t0, stop, stop_def);
            if (st == fmi2OK) s->time = t0, s->setup_done = 1;
            break;
        }
        case FN_EnterInitializationMode:
            must |= ph != P_INST;
            st = api->EnterInitializationMode(s->c);
            if (st == fmi2OK) s->phase = P_INIT;
            break;
        case FN_ExitInitializationMode:
            must |= ph != P_INIT;
            st = api->ExitInitializationMode(s->c);
            if (st == fmi2OK) s->phase = cs ? P_STEP : P_EVENT, stats.inits_ok++;
            break;
        case FN_Terminate:
            must |= ph == P_INST || ph == P_INIT || ph == P_TERM;
            st = api->Terminate(s->c);
            if (st == fmi2OK) s->phase = P_TERM;
            break;
        case FN_Reset:
            st = api->Reset(s->c);
            if (st == fmi2OK) {
                s->phase = P_INST;
                s->time = 0.0;
                s->setup_done = s->base_applied = s->have_hold = 0;
            }
            break;
        case FN_GetReal:
        case FN_GetInteger:
        case FN_GetBoolean: {
            const unsigned n_of = fn == FN_GetReal      ? N_REALS
                                  : fn == FN_GetInteger ? N_INTEGERS
                                                        : N_BOOLEANS;
            size_t nvr = (size_t)rng_int(r, 0, 4);
            for (int q = 0; q < 4; q++) vr[q] = (fmi2ValueReference)rng_int(r, 0, (int)n_of - 1);
            const fmi2ValueReference *pv = vr;
            void *out = fn == FN_GetReal      ? (void *)v
                        : fn == FN_GetInteger ? (void *)iv
                                              : (void *)bv;
            if (variant == 0 && nvr)
                vr[rng_int(r, 0, (int)nvr - 1)] = n_of + (fmi2ValueReference)rng_int(r, 0, 1000000);
            if (variant == 1) vr[0] = 0xFFFFFFFFu, nvr = nvr ? nvr : 1;
            if (variant == 2) pv = NULL;
            if (variant == 3) out = NULL;
            for (size_t q = 0; q < nvr; q++) must |= vr[q] >= n_of;
            must |= nvr > 0 && (pv == NULL || out == NULL);
            if (fn == FN_GetReal) st = api->GetReal(s->c, pv, nvr, (fmi2Real *)out);
            else if (fn == FN_GetInteger) st = api->GetInteger(s->c, pv, nvr, (fmi2Integer *)out);
            else st = api->GetBoolean(s->c, pv, nvr, (fmi2Boolean *)out);
            snprintf(what, sizeof what, "%zu values, variant %d", nvr, variant);
            if (st == fmi2OK && fn == FN_GetReal && out)
                for (size_t q = 0; q < nvr; q++)
                    if (!isfinite(v[q]))
                        problem(x, "fmi2GetReal returned ok with %s not finite", REAL_NAMES[vr[q]],
                                "");
            break;
        }
        case FN_GetString:
        case FN_SetString: {
            const size_t nvr = variant < 5 ? 0 : (size_t)rng_int(r, 1, 2);
            vr[0] = 0;
            must |= nvr > 0;
            if (fn == FN_SetString) must |= ph == P_TERM || ph == P_ERROR;
            st = fn == FN_GetString ? api->GetString(s->c, variant == 9 ? NULL : vr, nvr, sv)
                                    : api->SetString(s->c, variant == 9 ? NULL : vr, nvr, sv);
            snprintf(what, sizeof what, "%zu strings", nvr);
            break;
        }
        case FN_SetReal: {
            size_t nvr = (size_t)rng_int(r, 1, 3);
            const int pick = rng_int(r, 0, 9);
            for (size_t q = 0; q < nvr; q++) {
                if (pick < 6) { /* a parameter or input */
                    int tries = 0;
                    do vr[q] = (fmi2ValueReference)rng_int(r, 0, N_REALS - 1);
                    while (REAL_KIND[vr[q]] != HK_PARAMETER && REAL_KIND[vr[q]] != HK_INPUT &&
                           ++tries < 100);
                } else if (pick < 9) { /* anything: states, outputs, calculated parameters */
                    vr[q] = (fmi2ValueReference)rng_int(r, 0, N_REALS - 1);
                } else {
                    vr[q] = N_REALS + (fmi2ValueReference)rng_int(r, 0, 5);
                }
                v[q] = vr[q] < N_REALS ? random_real(r, vr[q] < N_REALS ? vr[q] : 0) : 1.0;
                if (vr[q] == VR_H_INTERNAL && isfinite(v[q]) && v[q] > 0.0 && v[q] < 1e-4)
                    v[q] = 1e-4; /* valid, but minutes per step */
            }
            const fmi2ValueReference *pv = variant == 0 ? NULL : vr;
            const fmi2Real *pval = variant == 1 ? NULL : v;
            if (variant == 2) nvr = 0, pv = NULL, pval = NULL; /* zero-length with NULL: fine */
            must |= ph == P_TERM || ph == P_ERROR;
            must |= nvr > 0 && (!pv || !pval);
            for (size_t q = 0; q < nvr && pv && pval; q++) {
                if (vr[q] >= N_REALS) { must = 1; continue; }
                const int kind = REAL_KIND[vr[q]];
                must |= kind != HK_PARAMETER && kind != HK_INPUT;
                must |= kind == HK_PARAMETER && is_running(s);
                must |= !isfinite(v[q]) || v[q] < REAL_MIN[vr[q]] || v[q] > REAL_MAX[vr[q]];
            }
            st = api->SetReal(s->c, pv, nvr, pval);
            snprintf(what, sizeof what, "%zu values, first %s = %g", nvr,
                     nvr && vr[0] < N_REALS ? REAL_NAMES[vr[0]] : "(out of range)", v[0]);
            break;
        }
        case FN_SetInteger: {
            static const int values[] = {0, 1, 2, 3, -1, N_MAX_NODES, N_MAX_NODES + 1,
                                         -2147483647 - 1, 2147483647};
            vr[0] = variant == 0 ? N_INTEGERS + (fmi2ValueReference)rng_int(r, 0, 10) : VR_N_NODES;
            iv[0] = values[rng_int(r, 0, 8)];
            if (iv[0] > 3 && iv[0] <= N_MAX_NODES && rng_chance(r, 0.7)) iv[0] = 3;
            const size_t nvr = variant == 1 ? 0 : 1;
            must |= ph == P_TERM || ph == P_ERROR;
            if (nvr) {
                must |= vr[0] >= N_INTEGERS;
                if (vr[0] < N_INTEGERS)
                    must |= iv[0] < INTEGER_MIN[vr[0]] || iv[0] > INTEGER_MAX[vr[0]] ||
                            (INTEGER_KIND[vr[0]] == HK_PARAMETER && is_running(s));
            }
            st = api->SetInteger(s->c, variant == 2 ? NULL : vr, nvr, iv);
            if (variant == 2 && nvr) must = 1;
            snprintf(what, sizeof what, "vr %u = %d (n %zu)", vr[0], iv[0], nvr);
            break;
        }
        case FN_SetBoolean: {
            const size_t nvr = variant < 2 ? 0 : 1;
            vr[0] = (fmi2ValueReference)rng_int(r, 0, N_BOOLEANS + 2);
            bv[0] = fmi2True;
            must |= ph == P_TERM || ph == P_ERROR;
            if (nvr)
                must |= vr[0] >= N_BOOLEANS || (BOOLEAN_KIND[vr[0]] != HK_PARAMETER &&
                                                BOOLEAN_KIND[vr[0]] != HK_INPUT);
            st = api->SetBoolean(s->c, vr, nvr, bv);
            snprintf(what, sizeof what, "vr %u (n %zu)", vr[0], nvr);
            break;
        }
        case FN_GetFMUstate: case FN_SetFMUstate: case FN_FreeFMUstate:
        case FN_SerializedFMUstateSize: case FN_SerializeFMUstate: case FN_DeSerializeFMUstate:
            act_state(x, k, fn - FN_GetFMUstate);
            return 0;
        case FN_GetDirectionalDerivative:
            vr[0] = 0;
            st = api->GetDirectionalDerivative(s->c, vr, 1, vr, 1, v, v + 1);
            must = 1;
            break;
        case FN_SetRealInputDerivatives:
            vr[0] = VR_MOTOR_TAU(0);
            iv[0] = 1;
            st = api->SetRealInputDerivatives(s->c, vr, 1, iv, v);
            must = 1;
            break;
        case FN_GetRealOutputDerivatives:
            vr[0] = VR_PLATFORM_R(0);
            iv[0] = 1;
            st = api->GetRealOutputDerivatives(s->c, vr, 1, iv, v);
            must = 1;
            break;
        case FN_CancelStep: st = api->CancelStep(s->c); must = 1; break;
        case FN_GetStatus: {
            fmi2Status o;
            st = api->GetStatus(s->c, fmi2DoStepStatus, &o);
            must = 1;
            break;
        }
        case FN_GetIntegerStatus:
            st = api->GetIntegerStatus(s->c, fmi2LastSuccessfulTime, iv);
            must = 1;
            break;
        case FN_GetBooleanStatus:
            st = api->GetBooleanStatus(s->c, fmi2Terminated, bv);
            must = 1;
            break;
        case FN_GetStringStatus:
            st = api->GetStringStatus(s->c, fmi2PendingStatus, sv);
            must = 1;
            break;
        case FN_GetRealStatus: {
            const fmi2StatusKind kind = variant < 3 ? fmi2DoStepStatus : fmi2LastSuccessfulTime;
            const int null = variant == 9;
            must |= me || kind != fmi2LastSuccessfulTime || null;
            st = api->GetRealStatus(s->c, kind, null ? NULL : v);
            break;
        }
        case FN_DoStep: {
            static const double hs[] = {1e-3,      -1e-3,  0.0,   NAN,  INFINITY,
                                        -INFINITY, 5e-324, 1e300, 1e-2, 1e-3};
            const double h = hs[variant];
            const int tv = rng_int(r, 0, 5);
            const double t = tv < 3    ? s->time
                             : tv == 3 ? s->time - 1.0
                             : tv == 4 ? s->time + 1.0
                                       : NAN;
            must |= me || ph != P_STEP || !(h > 0.0) || !isfinite(h) || !(fabs(t - s->time) < 1e-6);
            st = api->DoStep(s->c, t, h, (fmi2Boolean)rng_int(r, 0, 1));
            snprintf(what, sizeof what, "t = %g (FMU %g), h = %g", t, s->time, h);
            if (st == fmi2OK) s->time = t + h, stats.steps_ok++;
            break;
        }
        case FN_EnterEventMode:
            must |= cs || (ph != P_EVENT && ph != P_CONT);
            st = api->EnterEventMode(s->c);
            if (st == fmi2OK) s->phase = P_EVENT;
            break;
        case FN_NewDiscreteStates: {
            fmi2EventInfo info;
            must |= cs || ph != P_EVENT || variant == 0;
            st = api->NewDiscreteStates(s->c, variant == 0 ? NULL : &info);
            break;
        }
        case FN_EnterContinuousTimeMode:
            must |= cs || ph != P_EVENT;
            st = api->EnterContinuousTimeMode(s->c);
            if (st == fmi2OK) s->phase = P_CONT, s->me_stage = 0;
            break;
        case FN_CompletedIntegratorStep: {
            fmi2Boolean a = 0, b = 0;
            must |= cs || ph != P_CONT || variant < 2;
            st = api->CompletedIntegratorStep(s->c, fmi2True, variant == 0 ? NULL : &a,
                                              variant == 1 ? NULL : &b);
            break;
        }
        case FN_SetTime: {
            const double t = variant < 3   ? special(r)
                             : variant < 6 ? s->time - rng_uniform(r) /* backwards: fine in ME */
                                           : s->time + 1e-3;
            must |= cs || (ph != P_EVENT && ph != P_CONT) || !isfinite(t);
            st = api->SetTime(s->c, t);
            snprintf(what, sizeof what, "t = %g", t);
            if (st == fmi2OK) s->time = t;
            break;
        }
        case FN_SetContinuousStates:
        case FN_GetDerivatives:
        case FN_GetContinuousStates:
        case FN_GetNominalsOfContinuousStates: {
            size_t nx = N_STATES;
            fmi2Real *p = big;
            if (variant == 0) nx = 0;
            if (variant == 1) nx = N_STATES - 1;
            if (variant == 2) nx = N_STATES + (size_t)rng_int(r, 1, 8);
            if (variant == 3) p = NULL;
            const int bad = nx != N_STATES || !p;
            must |= cs || bad;
            if (fn == FN_SetContinuousStates) {
                memcpy(big, s->x, sizeof s->x);
                if (variant == 4) big[rng_int(r, 0, N_STATES - 1)] = special(r);
                if (variant == 5) big[rng_int(r, 0, N_STATES - 1)] *= 1.0 + 1e-3 * rng_uniform(r);
                if (variant == 6) big[rng_int(r, 0, N_STATES - 1)] = extreme(r);
                must |= (ph != P_EVENT && ph != P_CONT) || variant == 4;
                st = api->SetContinuousStates(s->c, p, nx);
                if (st == fmi2OK) memcpy(s->x, big, sizeof s->x);
            } else if (fn == FN_GetDerivatives) {
                must |= ph != P_EVENT && ph != P_CONT && ph != P_TERM && ph != P_ERROR;
                st = api->GetDerivatives(s->c, p, nx);
                if (st == fmi2OK)
                    for (size_t q = 0; q < nx; q++)
                        if (!isfinite(big[q])) {
                            problem(x, "fmi2GetDerivatives returned ok with %s not finite",
                                    REAL_NAMES[DERIVATIVE_VR[q]], "");
                            break;
                        }
            } else if (fn == FN_GetContinuousStates) {
                st = api->GetContinuousStates(s->c, p, nx);
            } else {
                st = api->GetNominalsOfContinuousStates(s->c, p, nx);
            }
            snprintf(what, sizeof what, "nx %zu%s variant %d", nx, p ? "" : " NULL", variant);
            break;
        }
        case FN_GetEventIndicators: {
            const size_t nz = variant < 5 ? 0 : (size_t)rng_int(r, 1, 3);
            must |= cs || nz != 0;
            st = api->GetEventIndicators(s->c, variant == 9 ? NULL : v, nz);
            break;
        }
        default:
            return 0; /* GetTypesPlatform, GetVersion: no component */
    }
    record(x, fn, s, st, must, what);
    return 1;
}

/* ------------------------------------------------------------------ one case */

static void run_case(Ctx *x) {
    const Api *api = x->api;
    Rng *r = &x->rng;
    make_parameters(x);
    x->p_happy = 0.35 + 0.6 * rng_uniform(r);
    const int n_calls = rng_int(r, 20, 140);
    const int use_slots = rng_chance(r, 0.25) ? MAX_SLOTS : 1;
    for (int q = 0; q < n_calls; q++) {
        const int k = use_slots > 1 && rng_chance(r, 0.3) ? rng_int(r, 1, use_slots - 1) : 0;
        Slot *s = &x->slot[k];
        const int u = rng_int(r, 0, 99);
        if (!s->c || rng_uniform(r) < x->p_happy) {
            act_happy(x, k);
        } else if (u < 4) {
            act_free(x, k);
            act_instantiate(x, k, 1); /* mostly bad arguments */
        } else if (u < 12) {
            act_dead_call(x);
        } else if (u < 14) {
            act_free(x, k);
        } else if (u < 30) {
            act_state(x, k, rng_int(r, 0, 5));
        } else {
            const int check = readable(s);
            const HPhase before = s->phase;
            if (check && !read_values(x, s, &x->a)) continue;
            const long rejected_before = stats.rejected;
            if (act_random(x, k) && check && stats.rejected > rejected_before && s->c &&
                readable(s) && read_values(x, s, &x->b)) {
                stats.unchanged_checked++;
                if (!same_values(&x->a, &x->b))
                    problem(x, "a rejected call changed values (phase before %s)%s",
                            PHASE_NAMES[before], "");
            }
        }
    }
    /* clean-up as a host would, sometimes sloppily (states left to fmi2FreeInstance) */
    for (int k = 0; k < MAX_SLOTS; k++) {
        Slot *s = &x->slot[k];
        if (!s->c) continue;
        if (rng_chance(r, 0.5))
            for (int n = 0; n < MAX_STATES; n++)
                if (x->st[n].s && x->st[n].owner == k) {
                    begin(x, s);
                    fmi2FMUstate h = x->st[n].s;
                    record(x, FN_FreeFMUstate, s, api->FreeFMUstate(s->c, &h), s->phase == P_FATAL,
                           "clean-up");
                    push_dead(x, x->st[n].s);
                    x->st[n].s = NULL;
                }
        if (is_running(s) && rng_chance(r, 0.7)) {
            begin(x, s);
            if (!record(x, FN_Terminate, s, api->Terminate(s->c), 0, "clean-up")) s->phase = P_TERM;
        }
        void *c = s->c;
        act_free(x, k);
        if (rng_chance(r, 0.3)) { /* double free: must be a no-op */
            begin(x, NULL);
            api->FreeInstance(c);
            stats.calls++;
            stats.dead_handle_calls++;
            stats.fn_ok[FN_FreeInstance]++;
            stats.status[fmi2OK]++;
        }
    }
    if (alloc_live_blocks() != 0) {
        char n[32];
        snprintf(n, sizeof n, "%ld", alloc_live_blocks());
        stats.leaks += alloc_live_blocks();
        problem(x, "%s blocks still allocated after every instance was freed%s", n, "");
    }
    if (alloc_problems()) problem(x, "allocator: %s%s", alloc_last_problem(), "");
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void print_summary(uint64_t seed, long first, double seconds) {
    printf("{\"mode\": \"fuzz\", \"seed\": %llu, \"first_case\": %ld, \"cases\": %ld, "
           "\"calls\": %ld, \"seconds\": %.3f,\n",
           (unsigned long long)seed, first, stats.cases, stats.calls, seconds);
    printf(" \"status\": {\"ok\": %ld, \"warning\": %ld, \"discard\": %ld, \"error\": %ld, "
           "\"fatal\": %ld, \"pending\": %ld, \"other\": %ld},\n",
           stats.status[0], stats.status[1], stats.status[2], stats.status[3], stats.status[4],
           stats.status[5], stats.status[6]);
    printf(" \"rejected\": %ld, \"rejected_with_message\": %ld, \"rejected_without_message\": %ld, "
           "\"rejected_unreachable\": %ld, \"must_reject\": %ld, \"dead_handle_calls\": %ld,\n",
           stats.rejected, stats.with_message, stats.without_message, stats.unreachable,
           stats.must_reject, stats.dead_handle_calls);
    printf(" \"steps_ok\": %ld, \"inits_ok\": %ld, \"me_steps_ok\": %ld, "
           "\"restores_checked\": %ld, \"unchanged_checked\": %ld, "
           "\"alloc_failures_injected\": %ld, \"leaked_blocks\": %ld,\n",
           stats.steps_ok, stats.inits_ok, stats.me_steps_ok, stats.restores_checked,
           stats.unchanged_checked, stats.alloc_failures_injected, stats.leaks);
    printf(" \"slowest_case\": %ld, \"slowest_case_seconds\": %.3f, \"inconsistencies\": %ld,\n",
           stats.slowest_case, stats.max_case_seconds, stats.inconsistencies);
    printf(" \"functions\": {");
    for (int f = 0; f < FN_COUNT; f++)
        printf("%s\"%s\": [%ld, %ld]", f ? ", " : "", FN_NAMES[f], stats.fn_ok[f],
               stats.fn_rejected[f]);
    printf("},\n \"problems\": [");
    for (int n = 0; n < stats.n_problems; n++) {
        printf("%s\"", n ? ", " : "");
        for (const char *c = stats.problems[n]; *c; c++)
            if (*c == '"' || *c == '\\')
                printf("\\%c", *c);
            else if ((unsigned char)*c >= 32)
                putchar(*c);
        printf("\"");
    }
    printf("]}\n");
}

int mode_fuzz(const Api *api, uint64_t seed, long first, long cases, int trace) {
    Ctx *x = &ctx_storage;
    for (unsigned n = 0; n < N_REALS; n++) all_reals[n] = n;
    for (unsigned n = 0; n < N_INTEGERS; n++) all_ints[n] = n;
    for (unsigned n = 0; n < N_BOOLEANS; n++) all_bools[n] = n;
    Rng fr;
    rng_seed(&fr, seed, 0xF0F0);
    for (size_t q = 0; q < sizeof foreign; q++) foreign[q] = (unsigned char)rng_next(&fr);
    const double t_start = now();
    for (long c = first; c < first + cases; c++) {
        for (int b = 0; b < MAX_BUFS; b++) free(x->buf[b].bytes);
        memset(x, 0, sizeof *x);
        x->api = api;
        x->trace = trace;
        x->case_no = c;
        rng_seed(&x->rng, seed, (uint64_t)c + 1);
        if (trace) fprintf(stderr, "case %ld\n", c);
        const double t0 = now();
        run_case(x);
        alloc_release_all();
        const double dt = now() - t0;
        if (dt > stats.max_case_seconds) stats.max_case_seconds = dt, stats.slowest_case = c;
        stats.cases++;
    }
    for (int b = 0; b < MAX_BUFS; b++) free(x->buf[b].bytes);
    memset(x->buf, 0, sizeof x->buf);
    print_summary(seed, first, now() - t_start);
    return stats.inconsistencies || stats.without_message ? 1 : 0;
}
