/* The FMI 3.0 calls of the fuzz campaign (fuzz.c): parameter sets (valid, extreme, NaN/inf, out
 * of range), the happy path of Co-Simulation and Model Exchange, FMU state round trips, and every
 * fmi3 instance function with random, mostly wrong arguments (NULL arrays, wrong nValues and
 * counts, value references of the wrong type or out of range, bad times and step sizes, foreign
 * FMU states), each checked against what FMI 3.0 allows. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3.h"
#include "fuzz.h"

#define SLOTS 2
#define NF (N_REALS + 1) /* the Reals and time */

struct Values {
    fmi3Float64 r[NF];
    fmi3Int32 i[N_INTEGERS];
    fmi3Boolean b[N_BOOLEANS];
};

/* The FMI 3.0 campaign's own part of a case: its parameters. */
static struct {
    int nodes;
    fmi3ValueReference pvr[6];
    double pval[6];
    int n_param;
    Values a, b;
} o;

static fmi3ValueReference all_f[NF], all_i[N_INTEGERS], all_b[N_BOOLEANS];

static void reset(Fuzz *x) {
    memset(&o, 0, sizeof o);
    x->a = &o.a;
    x->b = &o.b;
    for (unsigned n = 0; n < NF; n++) all_f[n] = n;
    for (unsigned n = 0; n < N_INTEGERS; n++) all_i[n] = FMI3_VR_INTEGER_BASE + n;
    for (unsigned n = 0; n < N_BOOLEANS; n++) all_b[n] = FMI3_VR_BOOLEAN_BASE + n;
}

static int settable_phase(const Slot *s) {
    return s->phase == P_INST || s->phase == P_INIT || running(s);
}

static int read_values(Fuzz *x, Slot *s, Values *v) {
    begin(x, s);
    if (record(x, FN_GetFloat64, s, api.GetFloat64(s->c, all_f, NF, v->r, NF), 0, "all"))
        return 0;
    for (int n = 0; n < NF; n++)
        if (!isfinite(v->r[n])) {
            problem(x, "fmi3GetFloat64 returned ok with %s not finite",
                    n < N_REALS ? REAL_NAMES[n] : "time", "");
            return 0;
        }
    begin(x, s);
    if (record(x, FN_GetInt32, s, api.GetInt32(s->c, all_i, N_INTEGERS, v->i, N_INTEGERS), 0,
               "all"))
        return 0;
    begin(x, s);
    return !record(x, FN_GetBoolean, s, api.GetBoolean(s->c, all_b, N_BOOLEANS, v->b, N_BOOLEANS),
                   0, "all");
}

/* A handle that is not a live instance: freed, foreign or NULL. The FMU allocates with calloc,
 * so a freed instance's address can come back as a new one: such a handle is live again. */
static void *bad_handle(Fuzz *x, FmuState *state) {
    *state = NULL;
    const int k = rng_int(&x->rng, 0, 3);
    if (k <= 1 && x->n_dead) {
        void *h = x->dead[rng_int(&x->rng, 0, x->n_dead - 1)];
        int reused = 0;
        for (int n = 0; n < SLOTS; n++) reused |= x->slot[n].c == h;
        if (!reused) return h;
    }
    if (k == 2) return NULL;
    return foreign + 64 * rng_int(&x->rng, 0, 32);
}

static double odd_value(Rng *r, fmi3ValueReference vr) {
    static const double extreme[] = {1e300, -1e300, 1e-300, 0.0, -1.0, NAN, INFINITY, -INFINITY};
    const int k = rng_int(r, 0, 9);
    if (k < 5) return REAL_START[vr] != 0.0 ? REAL_START[vr] * (0.8 + 0.45 * rng_uniform(r)) : 0.1;
    if (k == 5 && isfinite(REAL_MAX[vr])) return REAL_MAX[vr] + 1.0;
    return extreme[rng_int(r, 0, 7)];
}

static int value_bad(fmi3ValueReference vr, double v) {
    return !isfinite(v) || v < REAL_MIN[vr] || v > REAL_MAX[vr];
}

static void make_parameters(Fuzz *x) {
    Rng *r = &x->rng;
    o.nodes = rng_chance(r, 0.5) ? 0 : rng_int(r, 1, 3); /* small chains keep a case fast */
    o.n_param = 0;
    const int extra = rng_int(r, 0, 4);
    for (int n = 0; n < extra; n++) {
        fmi3ValueReference vr = (fmi3ValueReference)rng_int(r, 0, N_REALS - 1);
        if ((REAL_KIND[vr] != HK_PARAMETER && REAL_KIND[vr] != HK_INPUT) || vr == VR_H_INTERNAL)
            continue; /* tiny internal steps are valid but slow */
        o.pvr[o.n_param] = vr;
        o.pval[o.n_param++] = odd_value(r, vr);
    }
}

/* ------------------------------------------------------------------ the happy path */

static void instantiate(Fuzz *x, int k, int bad) {
    Slot *s = &x->slot[k];
    Rng *r = &x->rng;
    clear_slot(s);
    s->me = rng_chance(r, 0.3);
    const int variant = bad ? rng_int(r, 0, 5) : -1;
    s->has_logger = variant != 5;
    const char *name = variant == 0 ? "" : "fuzz", *token = variant == 1 ? "{bad}" : MODEL_GUID;
    const int event_mode = variant == 2 && !s->me;
    const size_t n_required = variant == 3 && !s->me ? 1 : 0;
    const fmi3ValueReference required = 0;
    const int must = variant == 0 || variant == 1 || event_mode || n_required;
    fmi3LogMessageCallback log = s->has_logger ? checked_logger : NULL;
    begin(x, s);
    Instance c = s->me ? api.InstantiateModelExchange(name, token, "", 0, rng_chance(r, 0.2),
                                                      &s->log, log)
                       : api.InstantiateCoSimulation(name, token, "", 0, rng_chance(r, 0.2),
                                                     event_mode, rng_chance(r, 0.5), &required,
                                                     n_required, &s->log, log, NULL);
    record_instantiate(x, s->me ? FN_InstantiateModelExchange : FN_InstantiateCoSimulation, s, c,
                       must, 0, bad ? "bad arguments" : "valid");
}

static void setup(Fuzz *x, Slot *s) {
    const fmi3ValueReference n_vr = FMI3_VR_INTEGER_BASE + VR_N_NODES;
    begin(x, s);
    if (record(x, FN_SetInt32, s, api.SetInt32(s->c, &n_vr, 1, &o.nodes, 1), 0, "N_nodes")) return;
    for (int n = 0; n < o.n_param && s->phase == P_INST; n++) {
        begin(x, s);
        record(x, FN_SetFloat64, s, api.SetFloat64(s->c, &o.pvr[n], 1, &o.pval[n], 1),
               value_bad(o.pvr[n], o.pval[n]), REAL_NAMES[o.pvr[n]]);
    }
    if (s->phase != P_INST) return;
    const double start = rng_chance(&x->rng, 0.8) ? 0.0 : rng_uniform(&x->rng);
    begin(x, s);
    if (!record(x, FN_EnterInitializationMode, s,
                api.EnterInitializationMode(s->c, 0, 0.0, start, 1, start + 1.0), 0, "setup")) {
        s->phase = P_INIT;
        s->time = start;
    }
}

/* Step mode: the holding torques, torques near them, a step of 1 ms. */
static void happy_step(Fuzz *x, Slot *s) {
    fmi3ValueReference hold_vr[N_CABLES], tau_vr[N_CABLES];
    fmi3Float64 tau[N_CABLES], last;
    fmi3Boolean b[3];
    for (int i = 0; i < N_CABLES; i++) {
        hold_vr[i] = VR_MOTOR_TAU_HOLD(i);
        tau_vr[i] = VR_MOTOR_TAU(i);
    }
    begin(x, s);
    if (record(x, FN_GetFloat64, s, api.GetFloat64(s->c, hold_vr, N_CABLES, tau, N_CABLES), 0,
               "hold"))
        return;
    for (int i = 0; i < N_CABLES; i++) tau[i] *= 1.0 + 0.05 * (rng_uniform(&x->rng) - 0.5);
    begin(x, s);
    if (record(x, FN_SetFloat64, s, api.SetFloat64(s->c, tau_vr, N_CABLES, tau, N_CABLES), 0,
               "tau"))
        return;
    begin(x, s);
    if (record(x, FN_DoStep, s, api.DoStep(s->c, s->time, 1e-3, 1, b, b + 1, b + 2, &last), 0,
               "happy"))
        return;
    s->time += 1e-3;
    stats.steps_ok++;
    if (fabs(last - s->time) > 1e-12 || b[0] || b[1] || b[2])
        problem(x, "fmi3DoStep: wrong lastSuccessfulTime or flags%s%s", "", "");
}

/* Event mode: update the discrete states, on to continuous-time mode. */
static void happy_event(Fuzz *x, Slot *s) {
    fmi3Boolean b[5];
    fmi3Float64 t_next;
    begin(x, s);
    if (record(x, FN_UpdateDiscreteStates, s,
               api.UpdateDiscreteStates(s->c, b, b + 1, b + 2, b + 3, b + 4, &t_next), 0, ""))
        return;
    begin(x, s);
    if (!record(x, FN_EnterContinuousTimeMode, s, api.EnterContinuousTimeMode(s->c), 0, ""))
        s->phase = P_CONT;
}

/* Continuous-time mode: one explicit Euler step of 10 us. */
static void happy_continuous(Fuzz *x, Slot *s) {
    static fmi3Float64 xs[N_STATES], dx[N_STATES];
    fmi3Boolean b[2];
    begin(x, s);
    if (record(x, FN_GetContinuousStates, s, api.GetContinuousStates(s->c, xs, N_STATES), 0, ""))
        return;
    begin(x, s);
    if (record(x, FN_GetContinuousStateDerivatives, s,
               api.GetContinuousStateDerivatives(s->c, dx, N_STATES), 0, ""))
        return;
    for (int n = 0; n < N_STATES; n++) xs[n] += 1e-5 * dx[n];
    begin(x, s);
    if (record(x, FN_SetTime, s, api.SetTime(s->c, s->time + 1e-5), 0, "")) return;
    s->time += 1e-5;
    begin(x, s);
    if (record(x, FN_SetContinuousStates, s, api.SetContinuousStates(s->c, xs, N_STATES), 0, ""))
        return;
    begin(x, s);
    if (!record(x, FN_CompletedIntegratorStep, s, api.CompletedIntegratorStep(s->c, 1, b, b + 1),
                0, ""))
        stats.me_steps_ok++;
}

/* The next calls of a well-behaved host. */
static void happy(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    switch (s->phase) {
        case P_NONE: instantiate(x, k, rng_chance(&x->rng, 0.1)); return;
        case P_INST: setup(x, s); return;
        case P_INIT:
            begin(x, s);
            if (!record(x, FN_ExitInitializationMode, s, api.ExitInitializationMode(s->c), 0, ""))
                s->phase = s->me ? P_EVENT : P_STEP, stats.inits_ok++;
            return;
        case P_STEP: happy_step(x, s); return;
        case P_EVENT: happy_event(x, s); return;
        case P_CONT: happy_continuous(x, s); return;
        case P_TERM:
        case P_ERROR:
            begin(x, s);
            if (!record(x, FN_Reset, s, api.Reset(s->c), 0, "")) s->phase = P_INST, s->time = 0.0;
            return;
        case P_FATAL: fuzz_free(x, k); return;
    }
}

/* ------------------------------------------------------------------ FMU states */

/* Take a state, serialize and deserialize it, go on, restore it: the values come back. */
static void round_trip(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    if (!readable(s) || !read_values(x, s, x->a)) return;
    const HPhase phase = s->phase;
    const double time = s->time;
    fmi3FMUState taken = NULL, back = NULL;
    size_t size = 0;
    begin(x, s);
    if (record(x, FN_GetFMUState, s, api.GetFMUState(s->c, &taken), 0, "round trip")) return;
    begin(x, s);
    if (record(x, FN_SerializedFMUStateSize, s, api.SerializedFMUStateSize(s->c, taken, &size), 0,
               ""))
        return;
    unsigned char *bytes = (unsigned char *)malloc(size);
    if (!bytes) return;
    begin(x, s);
    int bad = record(x, FN_SerializeFMUState, s, api.SerializeFMUState(s->c, taken, bytes, size), 0,
                     "");
    if (!bad && rng_chance(&x->rng, 0.3)) { /* a damaged copy must be refused */
        bytes[rng_int(&x->rng, 0, (int)size - 1)] ^= 0x5A;
        begin(x, s);
        fmi3FMUState junk = NULL;
        record(x, FN_DeserializeFMUState, s, api.DeserializeFMUState(s->c, bytes, size, &junk), 1,
               "damaged");
        free(bytes);
        return; /* the instance is in error now; the state stays for fmi3FreeInstance */
    }
    begin(x, s);
    bad = bad || record(x, FN_DeserializeFMUState, s,
                        api.DeserializeFMUState(s->c, bytes, size, &back), 0, "");
    free(bytes);
    if (bad) return;
    happy(x, k); /* move on */
    begin(x, s);
    if (record(x, FN_SetFMUState, s, api.SetFMUState(s->c, back), 0, "restore")) return;
    s->phase = phase;
    s->time = time;
    if (read_values(x, s, x->b)) {
        stats.restores_checked++;
        if (!same_values(x->a, x->b))
            problem(x, "a restored FMU state gave other values (phase %s)%s", PHASE_NAMES[phase],
                    "");
    }
    begin(x, s);
    record(x, FN_FreeFMUState, s, api.FreeFMUState(s->c, &taken), 0, "");
    if (rng_chance(&x->rng, 0.5)) { /* else left to fmi3FreeInstance */
        begin(x, s);
        record(x, FN_FreeFMUState, s, api.FreeFMUState(s->c, &back), 0, "");
    }
}

/* ------------------------------------------------------------------ random calls */

static const int NEVER_OK[] = {
    FN_GetNumberOfVariableDependencies, FN_GetVariableDependencies, FN_GetDirectionalDerivative,
    FN_GetAdjointDerivative, FN_EnterConfigurationMode, FN_ExitConfigurationMode,
    FN_GetIntervalDecimal, FN_GetIntervalFraction, FN_GetShiftDecimal, FN_GetShiftFraction,
    FN_SetIntervalDecimal, FN_SetIntervalFraction, FN_SetShiftDecimal, FN_SetShiftFraction,
    FN_EvaluateDiscreteStates, FN_EnterStepMode, FN_GetOutputDerivatives,
    FN_ActivateModelPartition};

static int never_ok(int fn) {
    for (size_t n = 0; n < sizeof NEVER_OK / sizeof NEVER_OK[0]; n++)
        if (NEVER_OK[n] == fn) return 1;
    return 0;
}

/* GetFloat64, SetFloat64 */
static void call_floats(Call *q) {
    Rng *r = q->r;
    const int variant = q->variant;
    fmi3Float64 v[4] = {0};
    fmi3ValueReference vr[2];
    const size_t nvr = variant == 0 ? 0 : 1 + (variant == 1);
    const size_t nval = variant == 2 ? nvr + 1 : nvr;
    for (size_t n = 0; n < 2; n++)
        vr[n] = variant == 3 ? FMI3_VR_INTEGER_BASE : (fmi3ValueReference)rng_int(r, 0, NF - 1);
    q->must |= nval != nvr || (nvr && vr[0] >= (fmi3ValueReference)NF);
    if (q->fn == FN_GetFloat64) {
        q->st = api.GetFloat64(q->s->c, vr, nvr, v, nval);
    } else {
        for (size_t n = 0; n < nvr && vr[n] < N_REALS; n++) v[n] = odd_value(r, vr[n]);
        q->must |= !settable_phase(q->s);
        for (size_t n = 0; n < nvr; n++) {
            if (vr[n] >= (fmi3ValueReference)N_REALS) {
                q->must = 1;
                continue;
            }
            const int kind = REAL_KIND[vr[n]];
            q->must |= (kind != HK_PARAMETER && kind != HK_INPUT) || value_bad(vr[n], v[n]) ||
                       (kind == HK_PARAMETER && running(q->s));
        }
        q->st = api.SetFloat64(q->s->c, vr, nvr, v, nval);
    }
    snprintf(q->what, sizeof q->what, "vr %u n %zu/%zu", vr[0], nvr, nval);
}

/* GetInt32, SetInt32 */
static void call_int32(Call *q) {
    static const int values[] = {0, 1, 2, -1, N_MAX_NODES + 1, 2147483647};
    Slot *s = q->s;
    fmi3ValueReference vr[1];
    fmi3Int32 iv[1];
    vr[0] = q->variant < 3 ? FMI3_VR_INTEGER_BASE + VR_N_NODES
                           : (fmi3ValueReference)rng_int(q->r, 0, NF + 3);
    iv[0] = values[rng_int(q->r, 0, 5)];
    q->must |= !(vr[0] >= FMI3_VR_INTEGER_BASE && vr[0] < FMI3_VR_INTEGER_BASE + N_INTEGERS);
    if (q->fn == FN_GetInt32) {
        q->st = api.GetInt32(s->c, vr, 1, iv, 1);
    } else {
        q->must |= !settable_phase(s) || iv[0] < 0 || iv[0] > N_MAX_NODES || running(s);
        q->st = api.SetInt32(s->c, vr, 1, iv, 1);
    }
    snprintf(q->what, sizeof q->what, "vr %u = %d", vr[0], iv[0]);
}

/* GetBoolean, SetBoolean: every Boolean is an output */
static void call_booleans(Call *q) {
    fmi3ValueReference vr[1] = {FMI3_VR_BOOLEAN_BASE +
                                (fmi3ValueReference)rng_int(q->r, 0, N_BOOLEANS + 1)};
    fmi3Boolean bv[1] = {fmi3True};
    q->must |= vr[0] >= FMI3_VR_BOOLEAN_BASE + N_BOOLEANS || q->fn == FN_SetBoolean;
    q->st = q->fn == FN_GetBoolean ? api.GetBoolean(q->s->c, vr, 1, bv, 1)
                                   : api.SetBoolean(q->s->c, vr, 1, bv, 1);
}

/* EnterInitializationMode, ExitInitializationMode, Terminate, Reset, SetDebugLogging */
static void call_phase_change(Call *q) {
    Slot *s = q->s;
    const HPhase ph = q->ph;
    const int variant = q->variant;
    switch (q->fn) {
        case FN_EnterInitializationMode: {
            const double start = variant < 2 ? NAN : variant < 4 ? 1.0 : 0.0;
            const double stop = variant == 4 ? -1.0 : 10.0;
            q->must |= ph != P_INST || !isfinite(start) || stop < start;
            q->st = api.EnterInitializationMode(s->c, 0, 0.0, start, 1, stop);
            if (q->st == fmi3OK) s->phase = P_INIT, s->time = start;
            return;
        }
        case FN_ExitInitializationMode:
            q->must |= ph != P_INIT;
            q->st = api.ExitInitializationMode(s->c);
            if (q->st == fmi3OK) s->phase = q->cs ? P_STEP : P_EVENT, stats.inits_ok++;
            return;
        case FN_Terminate:
            q->must |= ph != P_STEP && ph != P_EVENT && ph != P_CONT && ph != P_ERROR;
            q->st = api.Terminate(s->c);
            if (q->st == fmi3OK) s->phase = P_TERM;
            return;
        case FN_Reset:
            q->st = api.Reset(s->c);
            if (q->st == fmi3OK) s->phase = P_INST, s->time = 0.0;
            return;
        default:
            q->must |= variant == 0;
            q->st = api.SetDebugLogging(s->c, variant & 1, variant == 0 ? 2 : 0, NULL);
    }
}

/* Model Exchange's modes: EnterEventMode, UpdateDiscreteStates, EnterContinuousTimeMode,
 * CompletedIntegratorStep, SetTime */
static void call_mode(Call *q) {
    Slot *s = q->s;
    const HPhase ph = q->ph;
    const int variant = q->variant, cs = q->cs;
    fmi3Float64 v[4] = {0};
    fmi3Boolean bv[6];
    switch (q->fn) {
        case FN_EnterEventMode:
            q->must |= cs || (ph != P_EVENT && ph != P_CONT);
            q->st = api.EnterEventMode(s->c);
            if (q->st == fmi3OK) s->phase = P_EVENT;
            return;
        case FN_UpdateDiscreteStates:
            q->must |= cs || ph != P_EVENT || variant == 0;
            q->st = api.UpdateDiscreteStates(s->c, variant == 0 ? NULL : bv, bv + 1, bv + 2,
                                             bv + 3, bv + 4, v);
            return;
        case FN_EnterContinuousTimeMode:
            q->must |= cs || ph != P_EVENT;
            q->st = api.EnterContinuousTimeMode(s->c);
            if (q->st == fmi3OK) s->phase = P_CONT;
            return;
        case FN_CompletedIntegratorStep:
            q->must |= cs || ph != P_CONT || variant == 0;
            q->st = api.CompletedIntegratorStep(s->c, 1, variant == 0 ? NULL : bv, bv + 1);
            return;
        default: {
            const double t = variant < 3 ? NAN : s->time + 1e-3;
            q->must |= cs || (ph != P_EVENT && ph != P_CONT) || !isfinite(t);
            q->st = api.SetTime(s->c, t);
            if (q->st == fmi3OK) s->time = t;
        }
    }
}

/* SetContinuousStates, GetContinuousStateDerivatives, GetContinuousStates,
 * GetNominalsOfContinuousStates, GetEventIndicators */
static void call_continuous_states(Call *q) {
    static fmi3Float64 big[N_STATES + 16];
    Slot *s = q->s;
    const HPhase ph = q->ph;
    const int fn = q->fn, variant = q->variant;
    if (fn == FN_GetEventIndicators) {
        const size_t nz = variant < 5 ? 0 : 1;
        q->must |= q->cs || nz != 0;
        q->st = api.GetEventIndicators(s->c, big, nz);
        return;
    }
    const size_t nx = variant == 0 ? 0 : variant == 1 ? N_STATES + 3 : N_STATES;
    fmi3Float64 *p = variant == 2 ? NULL : big;
    q->must |= q->cs || nx != N_STATES || !p;
    if (fn == FN_SetContinuousStates) {
        for (size_t n = 0; n < N_STATES; n++) big[n] = variant == 3 ? NAN : 0.0;
        q->must |= (ph != P_EVENT && ph != P_CONT) || variant == 3;
        q->st = api.SetContinuousStates(s->c, p, nx);
    } else if (fn == FN_GetContinuousStateDerivatives) {
        q->must |= ph != P_EVENT && ph != P_CONT && ph != P_TERM && ph != P_ERROR;
        q->st = api.GetContinuousStateDerivatives(s->c, p, nx);
    } else if (fn == FN_GetContinuousStates) {
        q->st = api.GetContinuousStates(s->c, p, nx);
    } else {
        q->st = api.GetNominalsOfContinuousStates(s->c, p, nx);
    }
    snprintf(q->what, sizeof q->what, "nx %zu%s", nx, p ? "" : " NULL");
}

/* GetNumberOfContinuousStates, GetNumberOfEventIndicators */
static void call_counts(Call *q) {
    const int variant = q->variant, fn = q->fn;
    size_t n = 0;
    q->must |= q->cs || variant == 0;
    q->st = fn == FN_GetNumberOfContinuousStates
                ? api.GetNumberOfContinuousStates(q->s->c, variant == 0 ? NULL : &n)
                : api.GetNumberOfEventIndicators(q->s->c, variant == 0 ? NULL : &n);
    if (q->st == fmi3OK && n != (fn == FN_GetNumberOfContinuousStates ? N_STATES : 0))
        problem(q->x, "%s: wrong count%s", FMI.fn_names[fn], "");
}

static void call_do_step(Call *q) {
    static const double hs[] = {1e-3, -1e-3, 0.0, NAN, INFINITY, 1e-3, 2e-3, 1e-3, 1e-3, 1e-3};
    Slot *s = q->s;
    const int variant = q->variant;
    fmi3Boolean bv[3];
    fmi3Float64 last = 0.0;
    const double h = hs[variant];
    const double t = variant == 7 ? s->time + 1.0 : s->time;
    q->must |= !q->cs || q->ph != P_STEP || !(h > 0.0) || !isfinite(h) || variant == 7 ||
               variant == 8;
    q->st = api.DoStep(s->c, t, h, 1, variant == 8 ? NULL : bv, bv + 1, bv + 2, &last);
    if (q->st == fmi3OK) s->time = t + h, stats.steps_ok++;
    snprintf(q->what, sizeof q->what, "t = %g (FMU %g), h = %g", t, s->time, h);
}

/* The FMU state functions, with foreign states only (freed ones may be reused memory; the
 * registry mode has them). */
static void call_foreign_state(Call *q) {
    fmi3Instance c = q->s->c;
    void *bogus = foreign + 64 * q->variant;
    size_t size = 0;
    q->must = 1;
    switch (q->fn) {
        case FN_GetFMUState: q->st = api.GetFMUState(c, &bogus); return;
        case FN_SetFMUState: q->st = api.SetFMUState(c, bogus); return;
        case FN_FreeFMUState: q->st = api.FreeFMUState(c, &bogus); return;
        case FN_SerializedFMUStateSize: q->st = api.SerializedFMUStateSize(c, bogus, &size); return;
        case FN_SerializeFMUState: q->st = api.SerializeFMUState(c, bogus, foreign, 64); return;
        default:
            q->st = api.DeserializeFMUState(c, foreign, (size_t)rng_int(q->r, 0, 4000), &bogus);
    }
}

/* Types without variables (fmi_dead_call passes one value reference, none for String, Binary,
 * Clock), functions not provided. */
static void call_other(Call *q) {
    const int fn = q->fn;
    q->st = (fmi3Status)fmi_dead_call(fn, q->s->c, NULL);
    q->must |= never_ok(fn) || (fn != FN_GetString && fn != FN_SetString && fn != FN_GetBinary &&
                                fn != FN_SetBinary && fn != FN_GetClock && fn != FN_SetClock);
    if (fn == FN_SetString || fn == FN_SetBinary || fn == FN_SetClock)
        q->must |= !settable_phase(q->s);
}

/* The maker of each function's random calls; NULL: call_other. */
static void (*const CALLS[FN_COUNT])(Call *q) = {
    [FN_GetFloat64] = call_floats,
    [FN_SetFloat64] = call_floats,
    [FN_GetInt32] = call_int32,
    [FN_SetInt32] = call_int32,
    [FN_GetBoolean] = call_booleans,
    [FN_SetBoolean] = call_booleans,
    [FN_EnterInitializationMode] = call_phase_change,
    [FN_ExitInitializationMode] = call_phase_change,
    [FN_Terminate] = call_phase_change,
    [FN_Reset] = call_phase_change,
    [FN_SetDebugLogging] = call_phase_change,
    [FN_EnterEventMode] = call_mode,
    [FN_UpdateDiscreteStates] = call_mode,
    [FN_EnterContinuousTimeMode] = call_mode,
    [FN_CompletedIntegratorStep] = call_mode,
    [FN_SetTime] = call_mode,
    [FN_SetContinuousStates] = call_continuous_states,
    [FN_GetContinuousStateDerivatives] = call_continuous_states,
    [FN_GetContinuousStates] = call_continuous_states,
    [FN_GetNominalsOfContinuousStates] = call_continuous_states,
    [FN_GetEventIndicators] = call_continuous_states,
    [FN_GetNumberOfContinuousStates] = call_counts,
    [FN_GetNumberOfEventIndicators] = call_counts,
    [FN_DoStep] = call_do_step,
    [FN_GetFMUState] = call_foreign_state,
    [FN_SetFMUState] = call_foreign_state,
    [FN_FreeFMUState] = call_foreign_state,
    [FN_SerializedFMUStateSize] = call_foreign_state,
    [FN_SerializeFMUState] = call_foreign_state,
    [FN_DeserializeFMUState] = call_foreign_state,
};

/* One random call on slot k with mostly wrong arguments; 1 = a call was made. */
static int random_call(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    Call q = new_call(x, k);
    q.variant = rng_int(q.r, 0, 9);
    begin(x, s);
    do q.fn = rng_int(q.r, FN_SetDebugLogging, FN_COUNT - 1);
    while (!fmi_takes_instance(q.fn));
    (CALLS[q.fn] ? CALLS[q.fn] : call_other)(&q);
    record(x, q.fn, s, q.st, q.must, q.what);
    return 1;
}

/* ------------------------------------------------------------------ the plan */

static int misbehave(Fuzz *x, int k, int u) {
    if (u < 8)
        fuzz_dead_call(x);
    else if (u < 10)
        fuzz_free(x, k);
    else if (u < 22)
        round_trip(x, k);
    else
        return 0;
    return 1;
}

const FuzzPlan FUZZ_PLAN = {
    .p_happy_min = 0.4, .p_happy_span = 0.5, .calls_min = 20, .calls_max = 120, .slots = SLOTS,
    .foreign_stream = 0xF0F3, .first_instance_fn = FN_SetDebugLogging, .reset = reset,
    .parameters = make_parameters, .happy = happy, .misbehave = misbehave,
    .random_call = random_call, .read_values = read_values, .values_size = sizeof(Values),
    .bad_handle = bad_handle,
};
