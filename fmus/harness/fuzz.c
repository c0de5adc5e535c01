/* The fuzz campaign: seeded random FMI call sequences, in allowed and forbidden orders, on random
 * parameter sets, for either FMI version (the calls are the version's, fmi2_fuzz.c and
 * fmi3_fuzz.c, plugged in through FUZZ_PLAN).
 *
 * Per case: up to MAX_SLOTS instances, a parameter set and a sequence of calls that follows the
 * happy path with probability p_happy and is otherwise drawn from every function with random,
 * mostly wrong arguments (dead and foreign handles, NULL and zero-length arrays, wrong counts,
 * garbage FMU states and serialized buffers, bad step sizes and times).
 *
 * The host keeps its own model of each instance's FMI phase and time, and checks per call:
 *  - a call that FMI (or this FMU's documented contract) forbids must be rejected;
 *  - only ok, error or fatal are answered;
 *  - a rejected call on a live instance logs at least one error message during the call;
 *  - a call on a dead, foreign or NULL handle returns error and logs nothing;
 *  - a rejected call changes no variable, and every value read is finite;
 *  - an FMU state restored (directly or through serialize/deserialize) gives back exactly the
 *    values read when it was taken;
 *  - the FMU frees every block it allocated by FreeInstance, and nothing twice (FMI 2.0, whose
 *    allocator callbacks let the host see it; under FMI 3.0 leaks are the sanitizers').
 * The summary is one JSON object on stdout; the exit code is 1 when any check failed. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fuzz.h"

const char *const PHASE_NAMES[] = {"none",  "instantiated", "init",       "step", "event",
                                   "continuous", "terminated", "error", "fatal"};

Stats stats;
unsigned char foreign[4096];
static Fuzz fuzz_storage;
static double trace_clock;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------------ bookkeeping */

void problem(Fuzz *x, const char *fmt, const char *a, const char *b) {
    char text[200];
    snprintf(text, sizeof text, fmt, a, b);
    stats.inconsistencies++;
    if (stats.n_problems < MAX_PROBLEMS)
        snprintf(stats.problems[stats.n_problems++], sizeof stats.problems[0],
                 "case %ld call %ld: %s", x->case_no, x->call_index, text);
    if (x->trace)
        fprintf(stderr, "PROBLEM case %ld call %ld: %s\n", x->case_no, x->call_index, text);
}

void begin(Fuzz *x, Slot *s) {
    x->log_before = host_logger_calls;
    x->errors_before = s ? s->log.errors : 0;
    x->bad_before = s ? s->log.bad_calls : 0;
}

/* Counts one call by function and status. */
static void count_call(Fuzz *x, int fn, int st, int must) {
    x->call_index++;
    stats.calls++;
    stats.status[(unsigned)st <= ST_PENDING ? st : 6]++;
    if (st == ST_ERROR || st == ST_FATAL)
        stats.fn_rejected[fn]++;
    else
        stats.fn_ok[fn]++;
    if (must) stats.must_reject++;
}

/* Counts a rejection on live slot s by how the host heard of it: a message, or no logger. */
static void count_rejection(Fuzz *x, int fn, const Slot *s, int unreachable, const char *what) {
    stats.rejected++;
    if (unreachable || !s->has_logger)
        stats.unreachable++;
    else if (s->log.errors > x->errors_before)
        stats.with_message++;
    else {
        stats.without_message++;
        problem(x, "%s rejected without a log message (%s)", FMI.fn_names[fn], what);
    }
}

int record(Fuzz *x, int fn, Slot *s, int st, int must, const char *what) {
    count_call(x, fn, st, must);
    const int rejected = st == ST_ERROR || st == ST_FATAL;
    if (x->trace) {
        const double t = now();
        fprintf(stderr, "  #%ld %s [%s] %s%s -> %s (%.1f ms)\n", x->call_index, FMI.fn_names[fn],
                s ? PHASE_NAMES[s->phase] : "dead", what, must ? " (must reject)" : "",
                status_name(st), 1e3 * (t - trace_clock));
        trace_clock = t;
    }
    if (st != ST_OK && !rejected)
        problem(x, "%s returned %s (this FMU only answers ok, error or fatal)", FMI.fn_names[fn],
                status_name(st));
    if (!s) {
        stats.dead_handle_calls++;
        if (st != ST_ERROR) problem(x, "%s on a dead handle returned %s", FMI.fn_names[fn],
                                     status_name(st));
        if (host_logger_calls != x->log_before)
            problem(x, "%s on a dead handle called a logger (%s)", FMI.fn_names[fn], what);
        if (rejected) {
            stats.rejected++;
            stats.unreachable++;
        }
        return rejected;
    }
    if (s->log.bad_calls != x->bad_before)
        problem(x, "%s: bad logger call (wrong instance name, NULL string or '%%'): %s",
                FMI.fn_names[fn], s->log.last);
    if (rejected) {
        count_rejection(x, fn, s, 0, what);
        s->phase = st == ST_FATAL ? P_FATAL : (s->phase == P_FATAL ? P_FATAL : P_ERROR);
    } else if (must) {
        problem(x, "%s accepted a forbidden call: %s", FMI.fn_names[fn], what);
    }
    return rejected;
}

int running(const Slot *s) {
    return s->phase == P_STEP || s->phase == P_EVENT || s->phase == P_CONT;
}

void record_instantiate(Fuzz *x, int fn, Slot *s, Instance c, int must, int unreachable,
                        const char *what) {
    count_call(x, fn, c ? ST_OK : ST_ERROR, must);
    if (x->trace)
        fprintf(stderr, "  #%ld %s %s -> %s\n", x->call_index, FMI.fn_names[fn], what,
                c ? "instance" : "NULL");
    if (!c) {
        count_rejection(x, fn, s, unreachable, what);
        clear_slot(s);
        return;
    }
    if (must) problem(x, "%s accepted bad arguments (%s)", FMI.fn_names[fn], what);
    if (s->log.bad_calls) problem(x, "%s: bad logger call%s", FMI.fn_names[fn], "");
    s->c = c;
    s->phase = P_INST;
}

int readable(const Slot *s) {
    return s->c && s->has_logger && s->phase != P_INIT && s->phase != P_FATAL && s->phase != P_NONE;
}

int same_values(const Values *a, const Values *b) {
    return memcmp(a, b, FUZZ_PLAN.values_size) == 0;
}

void push_dead(Fuzz *x, void *p) {
    if (x->n_dead < MAX_DEAD)
        x->dead[x->n_dead++] = p;
    else
        x->dead[rng_int(&x->rng, 0, MAX_DEAD - 1)] = p;
}

Call new_call(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    return (Call){x, s, &x->rng, 0, 0, !s->me, s->phase == P_FATAL, s->phase, ST_OK, ""};
}

void clear_slot(Slot *s) {
    memset(s, 0, sizeof *s);
    s->phase = P_NONE;
}

/* A call that answers nothing (FreeInstance), counted as ok. */
static void record_free(Fuzz *x, int dead) {
    count_call(x, FMI.fn_free_instance, ST_OK, 0);
    if (dead) stats.dead_handle_calls++;
}

void fuzz_free(Fuzz *x, int k) {
    Slot *s = &x->slot[k];
    if (!s->c) return;
    fmi_free(s->c);
    record_free(x, 0);
    if (x->trace)
        fprintf(stderr, "  #%ld %sFreeInstance slot %d\n", x->call_index, FMI.prefix, k);
    push_dead(x, s->c);
    if (FUZZ_PLAN.forget_states) FUZZ_PLAN.forget_states(x, k);
    clear_slot(s);
}

void fuzz_dead_call(Fuzz *x) {
    FmuState state = NULL;
    void *h = FUZZ_PLAN.bad_handle(x, &state);
    const int fn = rng_int(&x->rng, FUZZ_PLAN.first_instance_fn, FMI.n_functions - 1);
    begin(x, NULL);
    const int st = fmi_dead_call(fn, h, state);
    if (st < 0) return; /* takes no instance */
    if (fn == FMI.fn_free_instance) { /* double free / free of a foreign pointer: a no-op */
        record_free(x, 1);
        if (host_logger_calls != x->log_before)
            problem(x, "%sFreeInstance of a dead handle called a logger%s", FMI.prefix, "");
        return;
    }
    record(x, fn, NULL, st, 1, "dead or foreign handle");
}

/* ------------------------------------------------------------------ one case */

/* A misbehaving call, and for a random call on a readable instance, the check that a rejected
 * one changed nothing. */
static void misbehave(Fuzz *x, int k, int u) {
    Slot *s = &x->slot[k];
    if (FUZZ_PLAN.misbehave(x, k, u)) return;
    const int check = readable(s);
    const HPhase before = s->phase;
    if (check && !FUZZ_PLAN.read_values(x, s, x->a)) return;
    const long rejected_before = stats.rejected;
    if (FUZZ_PLAN.random_call(x, k) && check && stats.rejected > rejected_before &&
        readable(s) && FUZZ_PLAN.read_values(x, s, x->b)) {
        stats.unchanged_checked++;
        if (!same_values(x->a, x->b))
            problem(x, "a rejected call changed values (phase before %s)%s", PHASE_NAMES[before],
                    "");
    }
}

/* Clean-up as a host would, sometimes sloppily (states left to FreeInstance), and the
 * allocator's verdict. */
static void clean_up(Fuzz *x) {
    Rng *r = &x->rng;
    for (int k = 0; k < MAX_SLOTS; k++) {
        Slot *s = &x->slot[k];
        if (!s->c) continue;
        if (FUZZ_PLAN.clean_up_states) FUZZ_PLAN.clean_up_states(x, k);
        if (running(s) && rng_chance(r, 0.7)) {
            begin(x, s);
            if (!record(x, FMI.fn_terminate, s, fmi_terminate(s->c), 0, "clean-up"))
                s->phase = P_TERM;
        }
        void *c = s->c;
        fuzz_free(x, k);
        if (rng_chance(r, 0.3)) { /* double free: must be a no-op */
            fmi_free(c);
            record_free(x, 1);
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

static void run_case(Fuzz *x) {
    Rng *r = &x->rng;
    FUZZ_PLAN.parameters(x);
    x->p_happy = FUZZ_PLAN.p_happy_min + FUZZ_PLAN.p_happy_span * rng_uniform(r);
    const int n_calls = rng_int(r, FUZZ_PLAN.calls_min, FUZZ_PLAN.calls_max);
    x->n_slots = rng_chance(r, 0.25) ? FUZZ_PLAN.slots : 1;
    for (int q = 0; q < n_calls; q++) {
        const int k = x->n_slots > 1 && rng_chance(r, 0.3) ? rng_int(r, 1, x->n_slots - 1) : 0;
        const int u = rng_int(r, 0, 99);
        if (!x->slot[k].c || rng_uniform(r) < x->p_happy)
            FUZZ_PLAN.happy(x, k);
        else
            misbehave(x, k, u);
    }
    clean_up(x);
}

static void print_summary(uint64_t seed, long first, double seconds) {
    printf("{\"mode\": \"fuzz\", \"fmi_version\": %d, \"seed\": %llu, \"first_case\": %ld, "
           "\"cases\": %ld, \"calls\": %ld, \"seconds\": %.3f,\n",
           FMI.version, (unsigned long long)seed, first, stats.cases, stats.calls, seconds);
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
    for (int f = 0; f < FMI.n_functions; f++)
        printf("%s\"%s\": [%ld, %ld]", f ? ", " : "", FMI.fn_names[f], stats.fn_ok[f],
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

int mode_fuzz(uint64_t seed, long first, long cases, int trace) {
    Fuzz *x = &fuzz_storage;
    Rng fr;
    rng_seed(&fr, seed, FUZZ_PLAN.foreign_stream);
    for (size_t q = 0; q < sizeof foreign; q++) foreign[q] = (unsigned char)rng_next(&fr);
    const double t_start = now();
    for (long c = first; c < first + cases; c++) {
        memset(x, 0, sizeof *x);
        FUZZ_PLAN.reset(x);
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
    FUZZ_PLAN.reset(x);
    print_summary(seed, first, now() - t_start);
    return stats.inconsistencies || stats.without_message ? 1 : 0;
}
