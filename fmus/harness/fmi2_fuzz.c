/* The FMI 2.0 calls of the fuzz campaign (fuzz.c): parameter sets (valid, extreme, NaN/inf, out
 * of range, inverted limits, poses outside the workspace), the happy path, and every fmi2
 * function with random, mostly wrong arguments (wrong nx, garbage FMU states and serialized
 * buffers, bad step sizes and times), each checked against what FMI 2.0 allows. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2.h"
#include "fuzz.h"

#define MAX_STATES 6
#define MAX_BUFS 3
#define MAX_PARAMS 24

struct Values {
    double r[N_REALS];
    fmi2Integer i[N_INTEGERS];
    fmi2Boolean b[N_BOOLEANS];
};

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

/* The FMI 2.0 campaign's own part of a case: FMU states, serialized buffers, parameters. */
static struct {
    StateRec st[MAX_STATES];
    BufRec buf[MAX_BUFS];
    Param param[MAX_PARAMS];
    int n_param;
    int base_nodes;
    size_t ser_size; /* serialized state size, once the FMU told it */
    Values a, b;
} o;

static fmi2ValueReference all_reals[N_REALS], all_ints[N_INTEGERS], all_bools[N_BOOLEANS];

static fmi2Type type_of(const Slot *s) { return s->me ? fmi2ModelExchange : fmi2CoSimulation; }

static void reset(Fuzz *x) {
    for (int b = 0; b < MAX_BUFS; b++) free(o.buf[b].bytes);
    memset(&o, 0, sizeof o);
    x->a = &o.a;
    x->b = &o.b;
    for (unsigned n = 0; n < N_REALS; n++) all_reals[n] = n;
    for (unsigned n = 0; n < N_INTEGERS; n++) all_ints[n] = n;
    for (unsigned n = 0; n < N_BOOLEANS; n++) all_bools[n] = n;
}

/* ------------------------------------------------------------------ bookkeeping */

/* Reads every variable; 1 = all three reads succeeded (the reads are checked calls too). */
static int read_values(Fuzz *x, Slot *s, Values *v) {
    begin(x, s);
    if (record(x, FN_GetReal, s, api.GetReal(s->c, all_reals, N_REALS, v->r), 0, "all reals"))
        return 0;
    for (int n = 0; n < N_REALS; n++)
        if (!isfinite(v->r[n])) {
            problem(x, "fmi2GetReal returned ok with %s not finite", REAL_NAMES[n], "");
            return 0;
        }
    begin(x, s);
    if (record(x, FN_GetInteger, s, api.GetInteger(s->c, all_ints, N_INTEGERS, v->i), 0,
               "all integers"))
        return 0;
    begin(x, s);
    if (record(x, FN_GetBoolean, s, api.GetBoolean(s->c, all_bools, N_BOOLEANS, v->b), 0,
               "all booleans"))
        return 0;
    return 1;
}

/* A handle that is not a live instance: freed, foreign, NULL, or a live FMU state. */
static void *bad_handle(Fuzz *x, FmuState *state) {
    *state = o.st[0].s;
    const int k = rng_int(&x->rng, 0, 5);
    if (k <= 1 && x->n_dead) return x->dead[rng_int(&x->rng, 0, x->n_dead - 1)];
    if (k == 2) return foreign + 64 * rng_int(&x->rng, 0, 32);
    if (k == 3)
        for (int n = 0; n < MAX_STATES; n++)
            if (o.st[n].s) return o.st[n].s;
    if (k == 4) return NULL;
    return foreign;
}

static void forget_states(Fuzz *x, int slot) {
    for (int n = 0; n < MAX_STATES; n++)
        if (o.st[n].s && o.st[n].owner == slot) {
            push_dead(x, o.st[n].s);
            o.st[n].s = NULL;
        }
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

static void add_real(Fuzz *x, fmi2ValueReference vr, double value) {
    if (o.n_param >= MAX_PARAMS) return;
    o.param[o.n_param++] = (Param){0, vr, value, 0, rng_chance(&x->rng, 0.3), 0};
}

static void add_int(Fuzz *x, fmi2ValueReference vr, int value) {
    if (o.n_param >= MAX_PARAMS) return;
    o.param[o.n_param++] = (Param){1, vr, 0.0, value, rng_chance(&x->rng, 0.3), 0};
}

static void make_parameters(Fuzz *x) {
    Rng *r = &x->rng;
    o.n_param = 0;
    /* small chains keep a case fast; the physics does not depend on N for these checks */
    const int k = rng_int(r, 0, 999);
    /* N_MAX_NODES is rare: its statics alone take about a second */
    o.base_nodes = k < 450   ? 0
                    : k < 850 ? rng_int(r, 1, 3)
                    : k < 995 ? rng_int(r, 4, 10)
                              : N_MAX_NODES;
    if (rng_chance(r, 0.5)) { /* light cables and 2 % modal damping: stable at 1 ms */
        add_real(x, VR_CABLE_RHO, 0.0456);
        add_real(x, VR_CABLE_C, 20.0);
        o.param[o.n_param - 1].in_init = o.param[o.n_param - 2].in_init = 0;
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
    cb->logger = logger ? checked_logger : NULL;
    cb->allocateMemory = alloc_tracked;
    cb->freeMemory = alloc_free_tracked;
    cb->componentEnvironment = &s->log;
}

static void act_instantiate(Fuzz *x, int k, int bad) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    fmi2CallbackFunctions cb;
    clear_slot(s);
    const int variant = bad ? rng_int(r, 0, 9) : -1;
    s->me = !rng_chance(r, 0.75);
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
    int type = (int)type_of(s), must = 0, unreachable = 0;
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
    fmi2Component c = api.Instantiate(name, (fmi2Type)type, guid, "file:///nonexistent/",
                                          unreachable ? NULL : &cb, fmi2False,
                                          rng_chance(r, 0.2) ? fmi2True : fmi2False);
    alloc_inject_failures(0);
    char what[48];
    snprintf(what, sizeof what, "variant %d%s", variant, variant == 6 ? " (out of memory)" : "");
    record_instantiate(x, FN_Instantiate, s, c, must, unreachable, what);
    if (c) s->me = type == fmi2ModelExchange;
}

static void apply_param(Fuzz *x, Slot *s, const Param *p) {
    const int must = s->phase == P_TERM || s->phase == P_ERROR;
    char what[160];
    begin(x, s);
    if (p->is_int) {
        const fmi2Integer v = p->ivalue;
        const int bad = v < INTEGER_MIN[p->vr] || v > INTEGER_MAX[p->vr] ||
                        (INTEGER_KIND[p->vr] == HK_PARAMETER && running(s));
        snprintf(what, sizeof what, "%s = %d", INTEGER_NAMES[p->vr], v);
        record(x, FN_SetInteger, s, api.SetInteger(s->c, &p->vr, 1, &v), must || bad, what);
    } else {
        const double v = p->value;
        const int bad = !isfinite(v) || v < REAL_MIN[p->vr] || v > REAL_MAX[p->vr] ||
                        (REAL_KIND[p->vr] == HK_PARAMETER && running(s));
        snprintf(what, sizeof what, "%s = %g", REAL_NAMES[p->vr], v);
        record(x, FN_SetReal, s, api.SetReal(s->c, &p->vr, 1, &v), must || bad, what);
    }
}

static int find_state(Fuzz *x, int want_live) {
    int idx[MAX_STATES], n = 0;
    for (int k = 0; k < MAX_STATES; k++)
        if ((o.st[k].s != NULL) == want_live) idx[n++] = k;
    return n ? idx[rng_int(&x->rng, 0, n - 1)] : -1;
}

/* A well-behaved state round trip: take a state, serialize it, deserialize it, restore it and
 * compare every value with those read when it was taken. The states stay for later calls. */
static void act_roundtrip(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    const int n1 = find_state(x, 0);
    if (n1 < 0 || !readable(s)) return;
    if (!read_values(x, s, x->a)) return;
    fmi2FMUstate taken = NULL, back = NULL;
    size_t size = 0;
    begin(x, s);
    if (record(x, FN_GetFMUstate, s, api.GetFMUstate(s->c, &taken), 0, "round trip")) return;
    StateRec *sr = &o.st[n1];
    *sr = (StateRec){taken, k, type_of(s), s->phase, s->time, 1, *x->a};
    begin(x, s);
    if (record(x, FN_SerializedFMUstateSize, s, api.SerializedFMUstateSize(s->c, taken, &size), 0,
               "round trip"))
        return;
    o.ser_size = size;
    BufRec *br = &o.buf[rng_int(&x->rng, 0, MAX_BUFS - 1)];
    free(br->bytes);
    br->size = 0;
    br->bytes = (unsigned char *)malloc(size);
    if (!br->bytes) return;
    begin(x, s);
    if (record(x, FN_SerializeFMUstate, s,
               api.SerializeFMUstate(s->c, taken, (fmi2Byte *)br->bytes, size), 0, "round trip"))
        return;
    br->size = size;
    br->type = sr->type;
    br->phase = sr->phase;
    br->time = sr->time;
    br->have_values = 1;
    br->v = *x->a;
    const int n2 = find_state(x, 0);
    if (n2 < 0) return;
    begin(x, s);
    if (record(x, FN_DeSerializeFMUstate, s,
               api.DeSerializeFMUstate(s->c, (const fmi2Byte *)br->bytes, size, &back), 0,
               "round trip"))
        return;
    o.st[n2] = (StateRec){back, k, sr->type, sr->phase, sr->time, 1, *x->a};
    /* move away from the state (a step or a reset), then restore the deserialized copy */
    begin(x, s);
    if (s->phase == P_STEP &&
        !record(x, FN_DoStep, s, api.DoStep(s->c, s->time, 1e-3, 1), 0, "round trip"))
        s->time += 1e-3, stats.steps_ok++;
    begin(x, s);
    if (record(x, FN_SetFMUstate, s, api.SetFMUstate(s->c, back), 0, "round trip")) return;
    s->phase = sr->phase;
    s->time = sr->time;
    s->have_hold = 0;
    if (readable(s) && read_values(x, s, x->b)) {
        stats.restores_checked++;
        if (!same_values(x->a, x->b))
            problem(x, "a serialized, deserialized and restored state gave other values%s%s",
                    "", "");
    }
}

/* Instantiated: set up, the base node count, the parameters set before initialization, then
 * initialization mode. */
static void happy_instantiated(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    if (!s->setup_done) {
        const double t0 = rng_chance(r, 0.7) ? 0.0 : 10.0 * rng_uniform(r);
        begin(x, s);
        if (!record(x, FN_SetupExperiment, s,
                    api.SetupExperiment(s->c, fmi2False, 0.0, t0, fmi2False, 0.0), 0,
                    "valid")) {
            s->time = t0;
        }
        s->setup_done = 1;
        return;
    }
    if (!s->base_applied) {
        const fmi2ValueReference vr = VR_N_NODES;
        const fmi2Integer n = o.base_nodes;
        s->base_applied = 1;
        begin(x, s);
        char text[32];
        snprintf(text, sizeof text, "N_nodes = %d (base)", n);
        record(x, FN_SetInteger, s, api.SetInteger(s->c, &vr, 1, &n), 0, text);
        return;
    }
    for (int n = 0; n < o.n_param; n++)
        if (!o.param[n].done && !o.param[n].in_init) {
            o.param[n].done = 1;
            apply_param(x, s, &o.param[n]);
            return;
        }
    begin(x, s);
    if (!record(x, FN_EnterInitializationMode, s, api.EnterInitializationMode(s->c), 0,
                "valid"))
        s->phase = P_INIT;
}

/* Initialization mode: the remaining parameters, then exit. */
static void happy_init(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    for (int n = 0; n < o.n_param; n++)
        if (!o.param[n].done) {
            o.param[n].done = 1;
            apply_param(x, s, &o.param[n]);
            return;
        }
    begin(x, s);
    if (!record(x, FN_ExitInitializationMode, s, api.ExitInitializationMode(s->c), 0,
                "valid")) {
        s->phase = type_of(s) == fmi2CoSimulation ? P_STEP : P_EVENT;
        stats.inits_ok++;
    }
}

/* Step mode: the holding torques read once, torques near them, steps of 1 or 10 ms. */
static void happy_step(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    char what[96];
    if (!s->have_hold || rng_chance(r, 0.2)) {
        fmi2ValueReference vr[N_CABLES];
        fmi2Real tau[N_CABLES];
        for (int i = 0; i < N_CABLES; i++) {
            vr[i] = s->have_hold ? VR_MOTOR_TAU(i) : VR_MOTOR_TAU_HOLD(i);
            tau[i] = s->tau_hold[i] * (1.0 + 0.02 * (rng_uniform(r) - 0.5));
        }
        begin(x, s);
        if (!s->have_hold) {
            if (!record(x, FN_GetReal, s, api.GetReal(s->c, vr, N_CABLES, s->tau_hold),
                        0, "holding torques"))
                s->have_hold = 1;
        } else {
            record(x, FN_SetReal, s, api.SetReal(s->c, vr, N_CABLES, tau), 0, "torques");
        }
        return;
    }
    const double h = rng_chance(r, 0.9) ? 1e-3 : 1e-2;
    snprintf(what, sizeof what, "t = %g, h = %g", s->time, h);
    begin(x, s);
    if (!record(x, FN_DoStep, s, api.DoStep(s->c, s->time, h, fmi2True), 0, what)) {
        s->time += h;
        stats.steps_ok++;
    }
}

/* Event mode: new discrete states, or on to continuous-time mode. */
static void happy_event(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    fmi2EventInfo info;
    begin(x, s);
    if (rng_chance(r, 0.5)) {
        record(x, FN_NewDiscreteStates, s, api.NewDiscreteStates(s->c, &info), 0, "valid");
    } else if (!record(x, FN_EnterContinuousTimeMode, s,
                       api.EnterContinuousTimeMode(s->c), 0, "valid")) {
        s->phase = P_CONT;
        s->me_stage = 0;
    }
}

/* Continuous-time mode, one call at a time of an explicit Euler step: x, dx, time,
 * x + h dx, completed. */
static void happy_continuous(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    const double h = 1e-5;
    fmi2Boolean enter = 0, term = 0;
    const int stage = s->me_stage;
    s->me_stage = (s->me_stage + 1) % 5;
    begin(x, s);
    switch (stage) {
        case 0:
            record(x, FN_GetContinuousStates, s,
                   api.GetContinuousStates(s->c, s->x, N_STATES), 0, "valid");
            return;
        case 1:
            record(x, FN_GetDerivatives, s, api.GetDerivatives(s->c, s->dx, N_STATES),
                   0, "valid");
            return;
        case 2:
            if (!record(x, FN_SetTime, s, api.SetTime(s->c, s->time + h), 0, "valid"))
                s->time += h;
            return;
        case 3:
            for (int n = 0; n < N_STATES; n++) s->x[n] += h * s->dx[n];
            record(x, FN_SetContinuousStates, s,
                   api.SetContinuousStates(s->c, s->x, N_STATES), 0, "euler");
            return;
        default:
            if (!record(x, FN_CompletedIntegratorStep, s,
                        api.CompletedIntegratorStep(s->c, fmi2True, &enter, &term), 0,
                        "valid"))
                stats.me_steps_ok++;
            return;
    }
}

/* Terminated or in error: free, terminate (from error) or reset. */
static void happy_stopped(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    if (rng_chance(r, 0.15)) {
        fuzz_free(x, k);
        return;
    }
    begin(x, s);
    if (s->phase == P_ERROR && rng_chance(r, 0.2)) {
        if (!record(x, FN_Terminate, s, api.Terminate(s->c), 0, "from error"))
            s->phase = P_TERM;
        return;
    }
    if (!record(x, FN_Reset, s, api.Reset(s->c), 0, "valid")) {
        s->phase = P_INST;
        s->time = 0.0;
        s->setup_done = s->base_applied = s->have_hold = 0;
    }
}

/* The next call of a well-behaved host. */
static void act_happy(Fuzz *x, int k) {
    static void (*const BY_PHASE[])(Fuzz *x, int k) = {
        [P_INST] = happy_instantiated, [P_INIT] = happy_init, [P_STEP] = happy_step,
        [P_EVENT] = happy_event, [P_CONT] = happy_continuous, [P_TERM] = happy_stopped,
        [P_ERROR] = happy_stopped, [P_FATAL] = NULL};
    const Slot *s = &x->slot[k];
    if (!s->c) {
        act_instantiate(x, k, 0);
        return;
    }
    if (rng_chance(&x->rng, 0.04)) {
        act_roundtrip(x, k);
        return;
    }
    if (BY_PHASE[s->phase]) BY_PHASE[s->phase](x, k);
}


/* Every call on a fatal instance must be rejected. */
static int fatal(const Slot *s) { return s->phase == P_FATAL; }

/* A state handle for a call: live (index >= 0 in *rec), or dead / foreign / NULL / an instance. */
static fmi2FMUstate pick_state(Fuzz *x, int k, int *rec) {
    Rng *r = &x->rng;
    *rec = -1;
    const int v = rng_int(r, 0, 9);
    if (v < 6) {
        const int n = find_state(x, 1);
        if (n >= 0) {
            *rec = n;
            return o.st[n].s;
        }
    }
    if (v == 6 && x->n_dead) return x->dead[rng_int(r, 0, x->n_dead - 1)];
    if (v == 7) return x->slot[k].c; /* an instance is not a state */
    if (v == 8) return NULL;
    return foreign + 8 * rng_int(r, 0, 100);
}

/* GetFMUstate into a free record, over a live one, into a garbage *state or NULL. */
static void state_get(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    const int v = rng_int(r, 0, 9);
    int n = find_state(x, v < 7 ? 0 : 1);
    fmi2FMUstate tmp = v == 8 ? (fmi2FMUstate)foreign : NULL;
    if (v < 7 && n < 0) return; /* no free record */
    if (v == 7 && n < 0) return;
    if (v == 7) tmp = o.st[n].s;
    const int readable_now = readable(s);
    if (readable_now && !read_values(x, s, x->a)) return;
    begin(x, s);
    const int must = fatal(s) || v >= 8;
    if (record(x, FN_GetFMUstate, s, api.GetFMUstate(s->c, v == 9 ? NULL : &tmp), must,
               v == 7 ? "overwrite" : v == 8 ? "garbage *state" : v == 9 ? "NULL" : "new"))
        return;
    if (v >= 8) return;
    StateRec *sr = &o.st[n];
    if (v < 7) sr->owner = k;
    sr->s = tmp;
    sr->type = type_of(s);
    sr->phase = s->phase;
    sr->time = s->time;
    sr->have_values = readable_now;
    if (readable_now) sr->v = *x->a;
}

/* SetFMUstate of a live state (the values come back), or of a dead, foreign or NULL one. */
static void state_set(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    int rec;
    fmi2FMUstate h = pick_state(x, k, &rec);
    const int must = fatal(s) || rec < 0 || o.st[rec].type != type_of(s);
    const int readable_before = readable(s);
    if (readable_before && !read_values(x, s, x->a)) return;
    begin(x, s);
    if (record(x, FN_SetFMUstate, s, api.SetFMUstate(s->c, h), must,
               rec >= 0 ? "live state" : "not a live state")) {
        if (readable_before && readable(s) && read_values(x, s, x->b)) {
            stats.unchanged_checked++;
            if (!same_values(x->a, x->b))
                problem(x, "a rejected fmi2SetFMUstate changed values%s%s", "", "");
        }
        return;
    }
    StateRec *sr = &o.st[rec];
    s->phase = sr->phase;
    s->time = sr->time;
    s->have_hold = 0;
    if (sr->have_values && readable(s) && read_values(x, s, x->b)) {
        stats.restores_checked++;
        if (!same_values(&sr->v, x->b))
            problem(x, "fmi2SetFMUstate did not restore the values read when the state "
                    "was taken%s%s", "", "");
    }
}

/* FreeFMUstate of a live, dead, foreign or NULL state, or through a NULL pointer. */
static void state_free(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    int rec;
    const int v = rng_int(r, 0, 9);
    fmi2FMUstate h = v == 8 ? NULL : pick_state(x, k, &rec);
    if (v == 8) rec = -1;
    const int null_ptr = v == 9;
    const int must = fatal(s) || null_ptr || (rec < 0 && h != NULL);
    begin(x, s);
    if (record(x, FN_FreeFMUstate, s, api.FreeFMUstate(s->c, null_ptr ? NULL : &h), must,
               null_ptr    ? "NULL pointer"
               : rec >= 0 ? "live state"
               : h        ? "not a live state"
                          : "*state NULL"))
        return;
    if (h != NULL && !null_ptr)
        problem(x, "fmi2FreeFMUstate did not set *state to NULL%s%s", "", "");
    if (rec >= 0) {
        push_dead(x, o.st[rec].s);
        o.st[rec].s = NULL;
    }
}

/* SerializedFMUstateSize of any state, sometimes into NULL. */
static void state_size(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    int rec;
    fmi2FMUstate h = pick_state(x, k, &rec);
    size_t size = 0;
    const int null_size = rng_chance(r, 0.15);
    begin(x, s);
    if (!record(x, FN_SerializedFMUstateSize, s,
                api.SerializedFMUstateSize(s->c, h, null_size ? NULL : &size),
                fatal(s) || rec < 0 || null_size, "size"))
        o.ser_size = size;
}

/* SerializeFMUstate into a buffer of the right size, too small, empty or NULL. */
static void state_serialize(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    int rec;
    fmi2FMUstate h = pick_state(x, k, &rec);
    const int b = rng_int(r, 0, MAX_BUFS - 1);
    BufRec *br = &o.buf[b];
    if (!o.ser_size) return;
    size_t size = o.ser_size;
    const int v = rng_int(r, 0, 9);
    if (v == 7) size = o.ser_size - 1 - (size_t)rng_int(r, 0, 100);
    if (v == 8) size = 0;
    free(br->bytes);
    br->bytes = (unsigned char *)malloc(o.ser_size + 16);
    br->size = 0;
    if (!br->bytes) return;
    begin(x, s);
    if (record(x, FN_SerializeFMUstate, s,
               api.SerializeFMUstate(s->c, h, v == 9 ? NULL : (fmi2Byte *)br->bytes, size),
               fatal(s) || rec < 0 || v >= 7, "serialize"))
        return;
    if (rec < 0) return;
    br->size = o.ser_size;
    br->type = o.st[rec].type;
    br->phase = o.st[rec].phase;
    br->time = o.st[rec].time;
    br->have_values = o.st[rec].have_values;
    if (br->have_values) br->v = o.st[rec].v;
}

/* DeSerializeFMUstate from a valid, damaged, truncated or garbage buffer. */
static void state_deserialize(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    const int b = rng_int(r, 0, MAX_BUFS - 1);
    BufRec *br = &o.buf[b];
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
        if (v == 7 && o.ser_size) { /* right size, random bytes */
            copy = (unsigned char *)malloc(o.ser_size);
            if (!copy) return;
            for (size_t q = 0; q < o.ser_size; q++) copy[q] = (unsigned char)rng_next(r);
            data = copy;
            size = o.ser_size;
        }
    } else {
        data = NULL;
        size = o.ser_size;
    }
    fmi2FMUstate out = NULL;
    const int was_fatal = fatal(s);
    begin(x, s);
    const int rejected =
        record(x, FN_DeSerializeFMUstate, s,
               api.DeSerializeFMUstate(s->c, (const fmi2Byte *)data, size,
                                        null_ptr ? NULL : &out),
               was_fatal || !valid, valid ? "valid buffer" : "damaged or garbage buffer");
    if (valid && rejected && !was_fatal)
        problem(x, "fmi2DeSerializeFMUstate rejected a valid buffer%s%s", "", "");
    if (!rejected && out) {
        StateRec *sr = &o.st[n];
        sr->s = out;
        sr->owner = k;
        sr->type = br->type;
        sr->phase = br->phase;
        sr->time = br->time;
        sr->have_values = valid && br->have_values;
        if (sr->have_values) sr->v = br->v;
    }
    free(copy);
}

/* One of the FMU state functions: kind 0..5 = Get, Set, Free, SerializedSize, Serialize,
 * DeSerialize. */
static void act_state(Fuzz *x, int k, int kind) {
    static void (*const STATE_CALLS[])(Fuzz *x, int k) = {
        state_get, state_set, state_free, state_size, state_serialize, state_deserialize};
    STATE_CALLS[kind](x, k);
}

/* ------------------------------------------------------------------ random calls */

static void call_debug_logging(Call *q) {
    static const fmi2String cats[] = {"logAll", "logStatusError", "nonsense"};
    const int null = q->variant < 3;
    q->must |= null;
    q->st = api.SetDebugLogging(q->s->c, (fmi2Boolean)rng_int(q->r, 0, 1), null ? 2 : 3,
                                null ? NULL : cats);
    snprintf(q->what, sizeof q->what, "%s", null ? "NULL categories" : "3 categories");
}

static void call_setup_experiment(Call *q) {
    Slot *s = q->s;
    const int variant = q->variant;
    const double t0 = variant < 2 ? special(q->r) : variant < 4 ? extreme(q->r) : 0.0;
    const int stop_def = variant >= 4 && variant < 7;
    const double stop = variant == 4 ? t0 - 1.0 : variant == 5 ? NAN : 5.0;
    q->must |= q->ph != P_INST || !isfinite(t0) || (stop_def && !(stop >= t0));
    q->st = api.SetupExperiment(s->c, (fmi2Boolean)(variant & 1), -1.0, t0,
                                (fmi2Boolean)stop_def, stop);
    snprintf(q->what, sizeof q->what, "start %g stop %g (defined %d)", t0, stop, stop_def);
    if (q->st == fmi2OK) s->time = t0, s->setup_done = 1;
}

/* EnterInitializationMode, ExitInitializationMode, Terminate, Reset */
static void call_phase_change(Call *q) {
    Slot *s = q->s;
    const HPhase ph = q->ph;
    switch (q->fn) {
        case FN_EnterInitializationMode:
            q->must |= ph != P_INST;
            q->st = api.EnterInitializationMode(s->c);
            if (q->st == fmi2OK) s->phase = P_INIT;
            return;
        case FN_ExitInitializationMode:
            q->must |= ph != P_INIT;
            q->st = api.ExitInitializationMode(s->c);
            if (q->st == fmi2OK) s->phase = q->cs ? P_STEP : P_EVENT, stats.inits_ok++;
            return;
        case FN_Terminate:
            q->must |= ph == P_INST || ph == P_INIT || ph == P_TERM;
            q->st = api.Terminate(s->c);
            if (q->st == fmi2OK) s->phase = P_TERM;
            return;
        default:
            q->st = api.Reset(s->c);
            if (q->st == fmi2OK) {
                s->phase = P_INST;
                s->time = 0.0;
                s->setup_done = s->base_applied = s->have_hold = 0;
            }
    }
}

/* GetReal, GetInteger, GetBoolean */
static void call_get_values(Call *q) {
    Rng *r = q->r;
    const int fn = q->fn, variant = q->variant;
    fmi2ValueReference vr[4];
    fmi2Real v[4] = {0, 0, 0, 0};
    fmi2Integer iv[4] = {0};
    fmi2Boolean bv[4] = {0};
    const unsigned n_of = fn == FN_GetReal      ? N_REALS
                          : fn == FN_GetInteger ? N_INTEGERS
                                                : N_BOOLEANS;
    size_t nvr = (size_t)rng_int(r, 0, 4);
    for (int n = 0; n < 4; n++) vr[n] = (fmi2ValueReference)rng_int(r, 0, (int)n_of - 1);
    const fmi2ValueReference *pv = vr;
    void *out = fn == FN_GetReal ? (void *)v : fn == FN_GetInteger ? (void *)iv : (void *)bv;
    if (variant == 0 && nvr)
        vr[rng_int(r, 0, (int)nvr - 1)] = n_of + (fmi2ValueReference)rng_int(r, 0, 1000000);
    if (variant == 1) vr[0] = 0xFFFFFFFFu, nvr = nvr ? nvr : 1;
    if (variant == 2) pv = NULL;
    if (variant == 3) out = NULL;
    for (size_t n = 0; n < nvr; n++) q->must |= vr[n] >= n_of;
    q->must |= nvr > 0 && (pv == NULL || out == NULL);
    if (fn == FN_GetReal) q->st = api.GetReal(q->s->c, pv, nvr, (fmi2Real *)out);
    else if (fn == FN_GetInteger) q->st = api.GetInteger(q->s->c, pv, nvr, (fmi2Integer *)out);
    else q->st = api.GetBoolean(q->s->c, pv, nvr, (fmi2Boolean *)out);
    snprintf(q->what, sizeof q->what, "%zu values, variant %d", nvr, variant);
    if (q->st == fmi2OK && fn == FN_GetReal && out)
        for (size_t n = 0; n < nvr; n++)
            if (!isfinite(v[n]))
                problem(q->x, "fmi2GetReal returned ok with %s not finite", REAL_NAMES[vr[n]], "");
}

/* GetString, SetString: the FMU has no String variables */
static void call_strings(Call *q) {
    fmi2ValueReference vr[1] = {0};
    fmi2String sv[4] = {"a", "b", NULL, NULL};
    const size_t nvr = q->variant < 5 ? 0 : (size_t)rng_int(q->r, 1, 2);
    const fmi2ValueReference *pv = q->variant == 9 ? NULL : vr;
    q->must |= nvr > 0;
    if (q->fn == FN_SetString) q->must |= q->ph == P_TERM || q->ph == P_ERROR;
    q->st = q->fn == FN_GetString ? api.GetString(q->s->c, pv, nvr, sv)
                                  : api.SetString(q->s->c, pv, nvr, sv);
    snprintf(q->what, sizeof q->what, "%zu strings", nvr);
}

/* A value reference for SetReal: a parameter or input, anything, or out of range. */
static fmi2ValueReference settable_vr(Rng *r, int pick) {
    fmi2ValueReference vr;
    if (pick < 6) {
        int tries = 0;
        do vr = (fmi2ValueReference)rng_int(r, 0, N_REALS - 1);
        while (REAL_KIND[vr] != HK_PARAMETER && REAL_KIND[vr] != HK_INPUT && ++tries < 100);
        return vr;
    }
    if (pick < 9) return (fmi2ValueReference)rng_int(r, 0, N_REALS - 1); /* states, outputs */
    return N_REALS + (fmi2ValueReference)rng_int(r, 0, 5);
}

static void call_set_real(Call *q) {
    Rng *r = q->r;
    const int variant = q->variant;
    fmi2ValueReference vr[4];
    fmi2Real v[4] = {0, 0, 0, 0};
    size_t nvr = (size_t)rng_int(r, 1, 3);
    const int pick = rng_int(r, 0, 9);
    for (size_t n = 0; n < nvr; n++) {
        vr[n] = settable_vr(r, pick);
        v[n] = vr[n] < N_REALS ? random_real(r, vr[n]) : 1.0;
        if (vr[n] == VR_H_INTERNAL && isfinite(v[n]) && v[n] > 0.0 && v[n] < 1e-4)
            v[n] = 1e-4; /* valid, but minutes per step */
    }
    const fmi2ValueReference *pv = variant == 0 ? NULL : vr;
    const fmi2Real *pval = variant == 1 ? NULL : v;
    if (variant == 2) nvr = 0, pv = NULL, pval = NULL; /* zero-length with NULL: fine */
    q->must |= q->ph == P_TERM || q->ph == P_ERROR;
    q->must |= nvr > 0 && (!pv || !pval);
    for (size_t n = 0; n < nvr && pv && pval; n++) {
        if (vr[n] >= N_REALS) {
            q->must = 1;
            continue;
        }
        const int kind = REAL_KIND[vr[n]];
        q->must |= kind != HK_PARAMETER && kind != HK_INPUT;
        q->must |= kind == HK_PARAMETER && running(q->s);
        q->must |= !isfinite(v[n]) || v[n] < REAL_MIN[vr[n]] || v[n] > REAL_MAX[vr[n]];
    }
    q->st = api.SetReal(q->s->c, pv, nvr, pval);
    snprintf(q->what, sizeof q->what, "%zu values, first %s = %g", nvr,
             nvr && vr[0] < N_REALS ? REAL_NAMES[vr[0]] : "(out of range)", v[0]);
}

static void call_set_integer(Call *q) {
    static const int values[] = {0, 1, 2, 3, -1, N_MAX_NODES, N_MAX_NODES + 1, -2147483647 - 1,
                                 2147483647};
    Rng *r = q->r;
    const int variant = q->variant;
    fmi2ValueReference vr[1];
    fmi2Integer iv[1];
    vr[0] = variant == 0 ? N_INTEGERS + (fmi2ValueReference)rng_int(r, 0, 10) : VR_N_NODES;
    iv[0] = values[rng_int(r, 0, 8)];
    if (iv[0] > 3 && iv[0] <= N_MAX_NODES && rng_chance(r, 0.7)) iv[0] = 3;
    const size_t nvr = variant == 1 ? 0 : 1;
    q->must |= q->ph == P_TERM || q->ph == P_ERROR;
    if (nvr) {
        q->must |= vr[0] >= N_INTEGERS;
        if (vr[0] < N_INTEGERS)
            q->must |= iv[0] < INTEGER_MIN[vr[0]] || iv[0] > INTEGER_MAX[vr[0]] ||
                       (INTEGER_KIND[vr[0]] == HK_PARAMETER && running(q->s));
    }
    q->st = api.SetInteger(q->s->c, variant == 2 ? NULL : vr, nvr, iv);
    if (variant == 2 && nvr) q->must = 1;
    snprintf(q->what, sizeof q->what, "vr %u = %d (n %zu)", vr[0], iv[0], nvr);
}

static void call_set_boolean(Call *q) {
    const size_t nvr = q->variant < 2 ? 0 : 1;
    fmi2ValueReference vr[1] = {(fmi2ValueReference)rng_int(q->r, 0, N_BOOLEANS + 2)};
    fmi2Boolean bv[1] = {fmi2True};
    q->must |= q->ph == P_TERM || q->ph == P_ERROR;
    if (nvr)
        q->must |= vr[0] >= N_BOOLEANS ||
                   (BOOLEAN_KIND[vr[0]] != HK_PARAMETER && BOOLEAN_KIND[vr[0]] != HK_INPUT);
    q->st = api.SetBoolean(q->s->c, vr, nvr, bv);
    snprintf(q->what, sizeof q->what, "vr %u (n %zu)", vr[0], nvr);
}

/* The functions this FMU does not provide: every call is rejected. */
static void call_not_provided(Call *q) {
    fmi2Component c = q->s->c;
    fmi2ValueReference vr[1] = {0};
    fmi2Real v[4] = {0, 0, 0, 0};
    fmi2Integer iv[1] = {1};
    fmi2Boolean bv[1] = {0};
    fmi2String sv[1] = {NULL};
    fmi2Status other;
    q->must = 1;
    switch (q->fn) {
        case FN_GetDirectionalDerivative:
            q->st = api.GetDirectionalDerivative(c, vr, 1, vr, 1, v, v + 1);
            return;
        case FN_SetRealInputDerivatives:
            vr[0] = VR_MOTOR_TAU(0);
            q->st = api.SetRealInputDerivatives(c, vr, 1, iv, v);
            return;
        case FN_GetRealOutputDerivatives:
            vr[0] = VR_PLATFORM_R(0);
            q->st = api.GetRealOutputDerivatives(c, vr, 1, iv, v);
            return;
        case FN_CancelStep: q->st = api.CancelStep(c); return;
        case FN_GetStatus: q->st = api.GetStatus(c, fmi2DoStepStatus, &other); return;
        case FN_GetIntegerStatus:
            q->st = api.GetIntegerStatus(c, fmi2LastSuccessfulTime, iv);
            return;
        case FN_GetBooleanStatus: q->st = api.GetBooleanStatus(c, fmi2Terminated, bv); return;
        default: q->st = api.GetStringStatus(c, fmi2PendingStatus, sv); return;
    }
}

static void call_get_real_status(Call *q) {
    fmi2Real v[1] = {0};
    const fmi2StatusKind kind = q->variant < 3 ? fmi2DoStepStatus : fmi2LastSuccessfulTime;
    const int null = q->variant == 9;
    q->must |= !q->cs || kind != fmi2LastSuccessfulTime || null;
    q->st = api.GetRealStatus(q->s->c, kind, null ? NULL : v);
}

static void call_do_step(Call *q) {
    static const double hs[] = {1e-3, -1e-3, 0.0, NAN, INFINITY, -INFINITY, 5e-324, 1e300, 1e-2,
                                1e-3};
    Slot *s = q->s;
    const double h = hs[q->variant];
    const int tv = rng_int(q->r, 0, 5);
    const double t = tv < 3 ? s->time : tv == 3 ? s->time - 1.0 : tv == 4 ? s->time + 1.0 : NAN;
    q->must |= !q->cs || q->ph != P_STEP || !(h > 0.0) || !isfinite(h) ||
               !(fabs(t - s->time) < 1e-6);
    q->st = api.DoStep(s->c, t, h, (fmi2Boolean)rng_int(q->r, 0, 1));
    snprintf(q->what, sizeof q->what, "t = %g (FMU %g), h = %g", t, s->time, h);
    if (q->st == fmi2OK) s->time = t + h, stats.steps_ok++;
}

/* Model Exchange's modes: EnterEventMode, NewDiscreteStates, EnterContinuousTimeMode,
 * CompletedIntegratorStep, SetTime */
static void call_mode(Call *q) {
    Slot *s = q->s;
    const HPhase ph = q->ph;
    const int variant = q->variant, cs = q->cs;
    fmi2EventInfo info;
    fmi2Boolean a = 0, b = 0;
    switch (q->fn) {
        case FN_EnterEventMode:
            q->must |= cs || (ph != P_EVENT && ph != P_CONT);
            q->st = api.EnterEventMode(s->c);
            if (q->st == fmi2OK) s->phase = P_EVENT;
            return;
        case FN_NewDiscreteStates:
            q->must |= cs || ph != P_EVENT || variant == 0;
            q->st = api.NewDiscreteStates(s->c, variant == 0 ? NULL : &info);
            return;
        case FN_EnterContinuousTimeMode:
            q->must |= cs || ph != P_EVENT;
            q->st = api.EnterContinuousTimeMode(s->c);
            if (q->st == fmi2OK) s->phase = P_CONT, s->me_stage = 0;
            return;
        case FN_CompletedIntegratorStep:
            q->must |= cs || ph != P_CONT || variant < 2;
            q->st = api.CompletedIntegratorStep(s->c, fmi2True, variant == 0 ? NULL : &a,
                                                variant == 1 ? NULL : &b);
            return;
        default: {
            const double t = variant < 3   ? special(q->r)
                             : variant < 6 ? s->time - rng_uniform(q->r) /* backwards: fine */
                                           : s->time + 1e-3;
            q->must |= cs || (ph != P_EVENT && ph != P_CONT) || !isfinite(t);
            q->st = api.SetTime(s->c, t);
            snprintf(q->what, sizeof q->what, "t = %g", t);
            if (q->st == fmi2OK) s->time = t;
        }
    }
}

/* SetContinuousStates, GetDerivatives, GetContinuousStates, GetNominalsOfContinuousStates */
static void call_continuous_states(Call *q) {
    static fmi2Real big[N_STATES + 8];
    Slot *s = q->s;
    Rng *r = q->r;
    const HPhase ph = q->ph;
    const int fn = q->fn, variant = q->variant;
    size_t nx = N_STATES;
    fmi2Real *p = big;
    if (variant == 0) nx = 0;
    if (variant == 1) nx = N_STATES - 1;
    if (variant == 2) nx = N_STATES + (size_t)rng_int(r, 1, 8);
    if (variant == 3) p = NULL;
    q->must |= q->cs || nx != N_STATES || !p;
    if (fn == FN_SetContinuousStates) {
        memcpy(big, s->x, sizeof s->x);
        if (variant == 4) big[rng_int(r, 0, N_STATES - 1)] = special(r);
        if (variant == 5) big[rng_int(r, 0, N_STATES - 1)] *= 1.0 + 1e-3 * rng_uniform(r);
        if (variant == 6) big[rng_int(r, 0, N_STATES - 1)] = extreme(r);
        q->must |= (ph != P_EVENT && ph != P_CONT) || variant == 4;
        q->st = api.SetContinuousStates(s->c, p, nx);
        if (q->st == fmi2OK) memcpy(s->x, big, sizeof s->x);
    } else if (fn == FN_GetDerivatives) {
        q->must |= ph != P_EVENT && ph != P_CONT && ph != P_TERM && ph != P_ERROR;
        q->st = api.GetDerivatives(s->c, p, nx);
        if (q->st == fmi2OK)
            for (size_t n = 0; n < nx; n++)
                if (!isfinite(big[n])) {
                    problem(q->x, "fmi2GetDerivatives returned ok with %s not finite",
                            REAL_NAMES[DERIVATIVE_VR[n]], "");
                    break;
                }
    } else if (fn == FN_GetContinuousStates) {
        q->st = api.GetContinuousStates(s->c, p, nx);
    } else {
        q->st = api.GetNominalsOfContinuousStates(s->c, p, nx);
    }
    snprintf(q->what, sizeof q->what, "nx %zu%s variant %d", nx, p ? "" : " NULL", variant);
}

static void call_event_indicators(Call *q) {
    fmi2Real v[4] = {0, 0, 0, 0};
    const size_t nz = q->variant < 5 ? 0 : (size_t)rng_int(q->r, 1, 3);
    q->must |= q->cs || nz != 0;
    q->st = api.GetEventIndicators(q->s->c, q->variant == 9 ? NULL : v, nz);
}

/* The maker of each function's random calls; NULL: no call of its own (no component, or the
 * FMU state functions, whose calls act_state makes). */
static void (*const CALLS[FN_COUNT])(Call *q) = {
    [FN_SetDebugLogging] = call_debug_logging,
    [FN_SetupExperiment] = call_setup_experiment,
    [FN_EnterInitializationMode] = call_phase_change,
    [FN_ExitInitializationMode] = call_phase_change,
    [FN_Terminate] = call_phase_change,
    [FN_Reset] = call_phase_change,
    [FN_GetReal] = call_get_values,
    [FN_GetInteger] = call_get_values,
    [FN_GetBoolean] = call_get_values,
    [FN_GetString] = call_strings,
    [FN_SetString] = call_strings,
    [FN_SetReal] = call_set_real,
    [FN_SetInteger] = call_set_integer,
    [FN_SetBoolean] = call_set_boolean,
    [FN_GetDirectionalDerivative] = call_not_provided,
    [FN_SetRealInputDerivatives] = call_not_provided,
    [FN_GetRealOutputDerivatives] = call_not_provided,
    [FN_CancelStep] = call_not_provided,
    [FN_GetStatus] = call_not_provided,
    [FN_GetIntegerStatus] = call_not_provided,
    [FN_GetBooleanStatus] = call_not_provided,
    [FN_GetStringStatus] = call_not_provided,
    [FN_GetRealStatus] = call_get_real_status,
    [FN_DoStep] = call_do_step,
    [FN_EnterEventMode] = call_mode,
    [FN_NewDiscreteStates] = call_mode,
    [FN_EnterContinuousTimeMode] = call_mode,
    [FN_CompletedIntegratorStep] = call_mode,
    [FN_SetTime] = call_mode,
    [FN_SetContinuousStates] = call_continuous_states,
    [FN_GetDerivatives] = call_continuous_states,
    [FN_GetContinuousStates] = call_continuous_states,
    [FN_GetNominalsOfContinuousStates] = call_continuous_states,
    [FN_GetEventIndicators] = call_event_indicators,
};

/* One call of a random function with random, mostly wrong arguments. Returns 1 if the call was
 * eligible for the "rejected changes nothing" check (a single call on the slot). */
static int act_random(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Call q = new_call(x, k);
    q.fn = rng_int(q.r, FN_SetDebugLogging, FN_COUNT - 1);
    q.variant = rng_int(q.r, 0, 9);
    begin(x, s);
    if (q.fn >= FN_GetFMUstate && q.fn <= FN_DeSerializeFMUstate) {
        act_state(x, k, q.fn - FN_GetFMUstate);
        return 0;
    }
    if (!CALLS[q.fn]) return 0;
    CALLS[q.fn](&q);
    record(x, q.fn, s, q.st, q.must, q.what);
    return 1;
}

/* ------------------------------------------------------------------ the plan */

static int misbehave(Fuzz *x, int k, int u) {
    if (u < 4) {
        fuzz_free(x, k);
        act_instantiate(x, k, 1); /* mostly bad arguments */
    } else if (u < 12) {
        fuzz_dead_call(x);
    } else if (u < 14) {
        fuzz_free(x, k);
    } else if (u < 30) {
        act_state(x, k, rng_int(&x->rng, 0, 5));
    } else {
        return 0;
    }
    return 1;
}

/* Frees (or leaves to FreeInstance) the states of slot k at the end of a case. */
static void clean_up_states(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    if (!rng_chance(&x->rng, 0.5)) return;
    for (int n = 0; n < MAX_STATES; n++)
        if (o.st[n].s && o.st[n].owner == k) {
            begin(x, s);
            fmi2FMUstate h = o.st[n].s;
            record(x, FN_FreeFMUstate, s, api.FreeFMUstate(s->c, &h), s->phase == P_FATAL,
                   "clean-up");
            push_dead(x, o.st[n].s);
            o.st[n].s = NULL;
        }
}

const FuzzPlan FUZZ_PLAN = {
    .p_happy_min = 0.35, .p_happy_span = 0.6, .calls_min = 20, .calls_max = 140,
    .slots = MAX_SLOTS, .foreign_stream = 0xF0F0, .first_instance_fn = FN_SetDebugLogging,
    .reset = reset, .parameters = make_parameters, .happy = act_happy, .misbehave = misbehave,
    .random_call = act_random, .read_values = read_values, .values_size = sizeof(Values),
    .bad_handle = bad_handle, .forget_states = forget_states, .clean_up_states = clean_up_states,
};
