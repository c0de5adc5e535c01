/* The host's run, registry and threads modes, over the FMI-version adapter (host.h).
 *
 * run STEPS REPEAT: what a plain co-simulation host does, REPEAT times in one process (for
 * valgrind memcheck): instantiate, set up, initialize, STEPS steps of 1 ms with varying torques
 * (with an FMU state taken, serialized, deserialized, restored and freed half-way), terminate,
 * free; under FMI 3.0 then a Model Exchange instance through initialization, event and
 * continuous-time mode with a few explicit Euler steps on the FMU's derivatives (fmi2_host's run
 * stays the Co-Simulation its memcheck test counts). The FMU allocates with calloc/free, as with
 * most hosts.
 *
 * registry: freed, foreign and NULL handles and FMU states through every entry point, double
 * frees of instances and states, states of the other interface type, refused instantiations
 * (the FMU's registry makes all of these safe and answerable).
 *
 * threads T LOOPS (FMI 2.0): T threads instantiating, stepping and freeing their own instances at
 * once, calling each freed handle again; the registry is shared, so this exercises its lock. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host.h"

static const double H = 1e-3;

/* ------------------------------------------------------------------ run */

static int check(int st, const char *what, long *failures) {
    if (st == ST_OK) return 0;
    fprintf(stderr, "%s run: %s%s returned %s\n", FMI.host, FMI.prefix, what, status_name(st));
    ++*failures;
    return 1;
}

static int all_finite(const double *v, long *failures) {
    for (unsigned n = 0; n < FMI.n_floats; n++)
        if (!isfinite(v[n])) {
            fprintf(stderr, "%s run: %s is not finite\n", FMI.host,
                    n < N_REALS ? REAL_NAMES[n] : "time");
            ++*failures;
            return 0;
        }
    return 1;
}

/* Takes a state, serializes, deserializes and restores it, frees both. */
static int state_round_trip(Instance c, long *f) {
    FmuState s = NULL, back = NULL;
    size_t size = 0;
    int bad = check(fmi_get_state(c, &s), "GetFMUstate", f) ||
              check(fmi_state_size(c, s, &size), "SerializedFMUstateSize", f);
    unsigned char *bytes = bad ? NULL : (unsigned char *)malloc(size);
    if (!bad && bytes)
        bad = check(fmi_serialize(c, s, bytes, size), "SerializeFMUstate", f) ||
              check(fmi_deserialize(c, bytes, size, &back), "DeserializeFMUstate", f) ||
              check(fmi_set_state(c, back), "SetFMUstate", f);
    free(bytes);
    if (s) check(fmi_free_state(c, &s), "FreeFMUstate", f);
    if (back) check(fmi_free_state(c, &back), "FreeFMUstate", f);
    return bad;
}

static void torque_vrs(unsigned hold_vr[N_CABLES], unsigned tau_vr[N_CABLES]) {
    for (int i = 0; i < N_CABLES; i++) {
        hold_vr[i] = VR_MOTOR_TAU_HOLD(i);
        tau_vr[i] = VR_MOTOR_TAU(i);
    }
}

/* One Co-Simulation run; its finite checks counted, the platform's end position in r_end. 1 when
 * there was no instance. */
static int run_cosimulation(long steps, LogEnv *log, long *f, long *finite_checks,
                             double r_end[N_AXES]) {
    static double all[N_REALS + 1];
    static unsigned all_vr[N_REALS + 1];
    for (unsigned n = 0; n < FMI.n_floats; n++) all_vr[n] = n;
    Instance c = fmi_instantiate("run", 0, NULL, log, CB_QUIET);
    if (!c) {
        fprintf(stderr, "%s run: instantiation failed\n", FMI.host);
        return 1;
    }
    unsigned hold_vr[N_CABLES], tau_vr[N_CABLES], r_vr[N_AXES];
    double hold[N_CABLES], tau[N_CABLES], last = 0.0;
    int flags = 0;
    torque_vrs(hold_vr, tau_vr);
    for (int k = 0; k < N_AXES; k++) r_vr[k] = VR_PLATFORM_R(k);
    int bad = check(fmi_enter_init(c, 0.0, 1, (double)steps * H), "EnterInitializationMode", f) ||
              check(fmi_exit_init(c), "ExitInitializationMode", f) ||
              check(fmi_get_floats(c, hold_vr, N_CABLES, hold), "Get (holding torques)", f);
    double t = 0.0;
    for (long k = 0; k < steps && !bad; k++) {
        for (int i = 0; i < N_CABLES; i++) /* small torque changes around the hold */
            tau[i] = hold[i] * (1.0 + 0.02 * sin(6.283185307179586 * (0.5 + 0.3 * i) * t));
        bad = check(fmi_set_floats(c, tau_vr, N_CABLES, tau), "Set (torques)", f) ||
              check(fmi_do_step(c, t, H, &flags, &last), "DoStep", f);
        t += H;
        if (!bad && (flags || fabs(last - t) > 1e-12)) {
            fprintf(stderr, "%s run: DoStep flags %d, lastSuccessfulTime %g at t = %g\n",
                    FMI.host, flags, last, t);
            ++*f;
            bad = 1;
        }
        if (!bad && k % 10 == 0) {
            bad = check(fmi_get_floats(c, all_vr, FMI.n_floats, all), "Get (all)", f) ||
                  !all_finite(all, f);
            ++*finite_checks;
        }
        if (!bad && k == steps / 2) bad = state_round_trip(c, f);
    }
    if (!bad) bad = check(fmi_get_floats(c, r_vr, N_AXES, r_end), "Get (position)", f);
    if (!bad) check(fmi_terminate(c), "Terminate", f);
    fmi_free(c);
    return 0;
}

/* One Model Exchange run of 10 explicit Euler steps; 1 when a call failed. */
static int run_model_exchange(LogEnv *log, long *f) {
    static double x[N_STATES], dx[N_STATES];
    Instance c = fmi_instantiate("me", 1, NULL, log, CB_QUIET);
    if (!c) {
        fprintf(stderr, "%s run: Model Exchange instantiation failed\n", FMI.host);
        return 1;
    }
    unsigned tau_vr[N_CABLES], hold_vr[N_CABLES];
    double hold[N_CABLES];
    size_t nx = 0;
    torque_vrs(hold_vr, tau_vr);
    int bad = check(fmi_set_nodes(c, 2), "Set (N_nodes)", f) ||
              check(fmi_enter_init(c, 0.0, 0, 0.0), "EnterInitializationMode", f) ||
              check(fmi_exit_init(c), "ExitInitializationMode", f) ||
              check(fmi_enter_continuous(c), "EnterContinuousTimeMode", f) ||
              check(fmi_n_states(c, &nx), "GetNumberOfContinuousStates", f) ||
              check(fmi_get_floats(c, hold_vr, N_CABLES, hold), "Get (holding torques)", f) ||
              check(fmi_set_floats(c, tau_vr, N_CABLES, hold), "Set (torques)", f) ||
              check(fmi_get_states(c, x, N_STATES), "GetContinuousStates", f);
    if (!bad && nx != N_STATES) {
        fprintf(stderr, "%s run: %zu continuous states, not %d\n", FMI.host, nx, N_STATES);
        ++*f;
        bad = 1;
    }
    double t = 0.0;
    for (int k = 0; k < 10 && !bad; k++) {
        bad = check(fmi_get_derivatives(c, dx, N_STATES), "GetDerivatives", f);
        for (int n = 0; n < N_STATES && !bad; n++) x[n] += 1e-5 * dx[n];
        t += 1e-5;
        bad = bad || check(fmi_set_time(c, t), "SetTime", f) ||
              check(fmi_set_states(c, x, N_STATES), "SetContinuousStates", f) ||
              check(fmi_completed_step(c), "CompletedIntegratorStep", f);
    }
    if (!bad) check(fmi_terminate(c), "Terminate", f);
    fmi_free(c);
    return bad;
}

int mode_run(long steps, long repeat) {
    long failures = 0, finite_checks = 0;
    double r_end[N_AXES] = {0};
    LogEnv log;
    memset(&log, 0, sizeof log);
    for (long rep = 0; rep < repeat; rep++) {
        if (run_cosimulation(steps, &log, &failures, &finite_checks, r_end)) return 1;
        if (FMI.run_model_exchange && run_model_exchange(&log, &failures) == 0) finite_checks++;
    }
    printf("{\"mode\": \"run\", \"fmi_version\": %d, \"steps\": %ld, \"repeat\": %ld, "
           "\"failures\": %ld, \"finite_checks\": %ld, \"messages\": %ld, "
           "\"platform_r\": [%.9g, %.9g, %.9g]}\n",
           FMI.version, steps, repeat, failures, finite_checks, log.messages, r_end[0], r_end[1],
           r_end[2]);
    return failures ? 1 : 0;
}

/* ------------------------------------------------------------------ registry */

typedef struct {
    long checks, failures;
} Tally;

static void expect(Tally *t, int ok, const char *what) {
    t->checks++;
    if (ok) return;
    t->failures++;
    fprintf(stderr, "%s registry: FAILED %s\n", FMI.host, what);
}

/* Every function that takes an instance, with handle h, must answer error and log nothing. */
static void all_rejected(Tally *t, void *h, FmuState state, const char *what) {
    char text[160];
    for (int fn = 0; fn < FMI.n_functions; fn++) {
        if (!fmi_takes_instance(fn)) continue;
        const long before = host_logger_calls;
        const int st = fmi_dead_call(fn, h, state);
        snprintf(text, sizeof text, "%s with %s returns error (got %s)", FMI.fn_names[fn], what,
                 status_name(st));
        expect(t, st == ST_ERROR, text);
        snprintf(text, sizeof text, "%s with %s logs nothing", FMI.fn_names[fn], what);
        expect(t, host_logger_calls == before, text);
    }
}

/* A call on a live instance that must be rejected with a message; the instance is reset. */
static void rejected_with_message(Tally *t, Instance c, LogEnv *log, int st, long errors_before,
                                  const char *what) {
    char text[200];
    snprintf(text, sizeof text, "%s returns error (got %s)", what, status_name(st));
    expect(t, st == ST_ERROR, text);
    snprintf(text, sizeof text, "%s logs an error", what);
    expect(t, log->errors > errors_before, text);
    expect(t, fmi_reset(c) == ST_OK, "a reset after an error");
}

/* Dead, foreign and freed states on live instance b (Model Exchange): rejected with a message,
 * b stays usable. sa is a freed instance's state, sb one of b's; local is a foreign object. */
static void dead_states(Tally *t, Instance b, LogEnv *lb, FmuState sa, FmuState sb, void *local) {
    long e = lb->errors;
    rejected_with_message(t, b, lb, fmi_set_state(b, sa), e, "SetFMUstate of a freed state");
    e = lb->errors;
    FmuState dead = sa;
    rejected_with_message(t, b, lb, fmi_free_state(b, &dead), e, "FreeFMUstate of a freed state");
    expect(t, dead == sa, "a rejected FreeFMUstate leaves the pointer alone");
    e = lb->errors;
    rejected_with_message(t, b, lb, fmi_set_state(b, b), e, "SetFMUstate of an instance");
    e = lb->errors;
    FmuState garbage = local;
    rejected_with_message(t, b, lb, fmi_get_state(b, &garbage), e,
                          "GetFMUstate into a foreign *state");
    /* double free of a state */
    FmuState copy = sb;
    expect(t, fmi_free_state(b, &sb) == ST_OK && sb == NULL, "FreeFMUstate of a live state");
    e = lb->errors;
    rejected_with_message(t, b, lb, fmi_free_state(b, &copy), e, "a second FreeFMUstate");
    e = lb->errors;
    rejected_with_message(t, b, lb, fmi_set_state(b, copy), e, "SetFMUstate of a freed state");
    FmuState none = NULL;
    expect(t, fmi_free_state(b, &none) == ST_OK, "FreeFMUstate of *state NULL is fine");
}

int mode_registry(void) {
    Tally t = {0, 0};
    LogEnv la = {.name = "a"}, lb = {.name = "b"}, lc = {.name = "c"};
    int flags;
    double last;
    Instance a = fmi_instantiate("a", 0, NULL, &la, CB_CHECKED);
    Instance b = fmi_instantiate("b", 1, NULL, &lb, CB_CHECKED);
    expect(&t, a && b, "two instances");
    if (!a || !b) return 1;
    expect(&t, fmi_set_nodes(a, 0) == ST_OK && fmi_enter_init(a, 0.0, 0, 0.0) == ST_OK &&
                   fmi_exit_init(a) == ST_OK && fmi_do_step(a, 0.0, H, &flags, &last) == ST_OK,
           "instance a initializes and steps");
    FmuState sa = NULL, sb = NULL;
    expect(&t, fmi_get_state(a, &sa) == ST_OK && sa, "a state of a");

    /* use after free: a's handle and its state (freed with it) are dead now */
    fmi_free(a);
    all_rejected(&t, a, sa, "a freed instance");
    const long allocator_problems = alloc_problems();
    fmi_free(a); /* double free */
    if (FMI.tracks_memory)
        expect(&t, alloc_problems() == allocator_problems, "a double FreeInstance frees nothing");
    fmi_free(NULL);

    /* foreign handles: a stack object, a live FMU state, NULL */
    double local[64] = {0};
    all_rejected(&t, local, sa, "a foreign pointer");
    all_rejected(&t, NULL, sa, "NULL");
    expect(&t, fmi_get_state(b, &sb) == ST_OK && sb, "a state of b");
    all_rejected(&t, sb, sb, "an FMU state as the instance");
    dead_states(&t, b, &lb, sa, sb, local);

    /* a state of the other interface type; refused instantiations log a message */
    Instance c = fmi_instantiate("c", 0, NULL, &lc, CB_CHECKED);
    FmuState sc = NULL;
    expect(&t, c && fmi_get_state(c, &sc) == ST_OK, "a Co-Simulation state");
    long e = lb.errors;
    rejected_with_message(&t, b, &lb, fmi_set_state(b, sc), e,
                          "SetFMUstate of a Co-Simulation state on Model Exchange");
    e = lc.errors;
    expect(&t, !fmi_instantiate("c", 1, "{0}", &lc, CB_CHECKED) && lc.errors > e,
           "a wrong GUID / instantiationToken is refused with a message");
    const char *what = "";
    e = lc.errors;
    for (int k = 0, refused; (refused = fmi_refused(k, &lc, &what)) >= 0; k++, e = lc.errors)
        expect(&t, refused && lc.errors > e, what);

    /* a state left to FreeInstance is freed with its instance */
    FmuState left = NULL;
    expect(&t, fmi_get_state(b, &left) == ST_OK, "a state left for FreeInstance");
    fmi_free(b);
    fmi_free(b);
    fmi_free(c);
    all_rejected(&t, b, left, "a freed instance (second)");
    if (FMI.tracks_memory) {
        expect(&t, alloc_live_blocks() == 0, "every block the FMU allocated is freed");
        expect(&t, alloc_problems() == 0, "no block freed twice or foreign");
    }
    expect(&t, !la.bad_calls && !lb.bad_calls && !lc.bad_calls, "logger calls well formed");
    alloc_release_all();
    printf("{\"mode\": \"registry\", \"fmi_version\": %d, \"checks\": %ld, \"failures\": %ld}\n",
           FMI.version, t.checks, t.failures);
    return t.failures ? 1 : 0;
}

/* ------------------------------------------------------------------ threads */

typedef struct {
    long loops, failures, calls;
    int id;
} Worker;

static void *worker(void *arg) {
    Worker *w = (Worker *)arg;
    LogEnv log;
    char name[32];
    int flags;
    double last;
    memset(&log, 0, sizeof log);
    snprintf(name, sizeof name, "thread%d", w->id);
    log.name = name;
    for (long k = 0; k < w->loops; k++) {
        const int me = k % 3 == 2;
        Instance c = fmi_instantiate(name, me, NULL, &log, CB_KEEP);
        if (!c) {
            w->failures++;
            continue;
        }
        FmuState s = NULL;
        int ok = fmi_set_nodes(c, 0) == ST_OK && fmi_enter_init(c, 0.0, 0, 0.0) == ST_OK &&
                 fmi_exit_init(c) == ST_OK && fmi_get_state(c, &s) == ST_OK;
        w->calls += 4;
        for (int q = 0; ok && !me && q < 3; q++, w->calls++)
            ok = fmi_do_step(c, q * H, H, &flags, &last) == ST_OK;
        if (ok && k % 2) ok = fmi_free_state(c, &s) == ST_OK, w->calls++;
        if (!ok) w->failures++;
        fmi_free(c);
        fmi_free(c);
        w->calls += 3;
        if (fmi_do_step(c, 0.0, H, &flags, &last) != ST_ERROR) w->failures++;
    }
    return NULL;
}

int mode_threads(int threads, long loops) {
    enum { MAX_THREADS = 64 };
    if (!FMI.tracks_memory) { /* freed instances could come back as another thread's */
        fprintf(stderr, "%s has no threads mode: the registry's lock is shared glue, checked "
                        "by fmi2_host's\n", FMI.host);
        return 2;
    }
    if (threads < 1 || threads > MAX_THREADS) {
        fprintf(stderr, "%s threads: 1..%d threads, not %d\n", FMI.host, MAX_THREADS, threads);
        return 2;
    }
    pthread_t id[MAX_THREADS];
    Worker w[MAX_THREADS];
    for (int n = 0; n < threads; n++) {
        w[n] = (Worker){loops, 0, 0, n};
        if (pthread_create(&id[n], NULL, worker, &w[n])) {
            fprintf(stderr, "%s threads: pthread_create failed\n", FMI.host);
            return 2;
        }
    }
    long failures = 0, calls = 0;
    for (int n = 0; n < threads; n++) {
        pthread_join(id[n], NULL);
        failures += w[n].failures;
        calls += w[n].calls;
    }
    alloc_release_kept();
    printf("{\"mode\": \"threads\", \"threads\": %d, \"loops\": %ld, \"calls\": %ld, "
           "\"failures\": %ld}\n",
           threads, loops, calls, failures);
    return failures ? 1 : 0;
}
