/* fmi2_host run, registry and threads modes.
 *
 * run STEPS REPEAT: what a plain co-simulation host does, REPEAT times in one process (for
 * valgrind memcheck): instantiate, set up, initialize, STEPS steps of 1 ms with varying torques
 * (with an FMU state taken, serialized, deserialized, restored and freed half-way), terminate,
 * free. Uses calloc/free directly, as most hosts do.
 *
 * registry: freed, foreign and NULL handles and FMU states through every entry point, double
 * frees of instances and states (the FMU's registry makes all of these safe and answerable).
 *
 * threads T LOOPS: T threads instantiating, stepping and freeing their own instances at once,
 * calling each freed handle again; the registry is shared, so this exercises its lock. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host.h"

static const double H = 1e-3;

static void quiet_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    (void)category;
    if (env) ++*(long *)env;
    if (status >= fmi2Warning)
        fprintf(stderr, "fmi2_host: [%s] %s: %s\n", status_name(status), name, message);
}

/* ------------------------------------------------------------------ run */

static int check(fmi2Status st, const char *what, long *failures) {
    if (st == fmi2OK) return 0;
    fprintf(stderr, "fmi2_host run: %s returned %s\n", what, status_name(st));
    ++*failures;
    return 1;
}

int mode_run(const Api *api, long steps, long repeat) {
    long failures = 0, messages = 0, finite_checks = 0;
    double r_end[N_AXES] = {0};
    static fmi2Real all[N_REALS];
    static fmi2ValueReference all_vr[N_REALS];
    for (unsigned n = 0; n < N_REALS; n++) all_vr[n] = n;
    for (long rep = 0; rep < repeat; rep++) {
        const fmi2CallbackFunctions cb = {quiet_logger, calloc, free, NULL, &messages};
        fmi2Component c = api->Instantiate("run", fmi2CoSimulation, MODEL_GUID, "file:///nowhere/",
                                           &cb, fmi2False, fmi2False);
        if (!c) {
            fprintf(stderr, "fmi2_host run: fmi2Instantiate failed\n");
            return 1;
        }
        fmi2ValueReference hold_vr[N_CABLES], tau_vr[N_CABLES], r_vr[N_AXES];
        fmi2Real hold[N_CABLES], tau[N_CABLES];
        for (int i = 0; i < N_CABLES; i++) {
            hold_vr[i] = VR_MOTOR_TAU_HOLD(i);
            tau_vr[i] = VR_MOTOR_TAU(i);
        }
        for (int k = 0; k < N_AXES; k++) r_vr[k] = VR_PLATFORM_R(k);
        long *f = &failures;
        int bad = check(api->SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, (double)steps * H),
                        "fmi2SetupExperiment", f) ||
                  check(api->EnterInitializationMode(c), "fmi2EnterInitializationMode", f) ||
                  check(api->ExitInitializationMode(c), "fmi2ExitInitializationMode", f) ||
                  check(api->GetReal(c, hold_vr, N_CABLES, hold), "fmi2GetReal", f);
        double t = 0.0;
        for (long k = 0; k < steps && !bad; k++) {
            for (int i = 0; i < N_CABLES; i++) /* small torque changes around the hold */
                tau[i] = hold[i] * (1.0 + 0.02 * sin(6.283185307179586 * (0.5 + 0.3 * i) * t));
            bad = check(api->SetReal(c, tau_vr, N_CABLES, tau), "fmi2SetReal", &failures) ||
                  check(api->DoStep(c, t, H, fmi2True), "fmi2DoStep", &failures);
            t += H;
            if (!bad && k % 10 == 0) {
                bad = check(api->GetReal(c, all_vr, N_REALS, all), "fmi2GetReal (all)", &failures);
                for (unsigned n = 0; n < N_REALS && !bad; n++)
                    if (!isfinite(all[n])) {
                        fprintf(stderr, "fmi2_host run: %s is not finite\n", REAL_NAMES[n]);
                        failures++;
                        bad = 1;
                    }
                finite_checks++;
            }
            if (!bad && k == steps / 2) { /* state round trip through serialization */
                fmi2FMUstate s = NULL, back = NULL;
                size_t size = 0;
                bad = check(api->GetFMUstate(c, &s), "fmi2GetFMUstate", f) ||
                      check(api->SerializedFMUstateSize(c, s, &size),
                            "fmi2SerializedFMUstateSize", f);
                fmi2Byte *bytes = bad ? NULL : (fmi2Byte *)malloc(size);
                if (!bad && bytes)
                    bad = check(api->SerializeFMUstate(c, s, bytes, size),
                                "fmi2SerializeFMUstate", f) ||
                          check(api->DeSerializeFMUstate(c, bytes, size, &back),
                                "fmi2DeSerializeFMUstate", f) ||
                          check(api->SetFMUstate(c, back), "fmi2SetFMUstate", f);
                free(bytes);
                if (s) check(api->FreeFMUstate(c, &s), "fmi2FreeFMUstate", f);
                if (back) check(api->FreeFMUstate(c, &back), "fmi2FreeFMUstate", f);
            }
        }
        if (!bad) bad = check(api->GetReal(c, r_vr, N_AXES, r_end), "fmi2GetReal", &failures);
        if (!bad) check(api->Terminate(c), "fmi2Terminate", &failures);
        api->FreeInstance(c);
    }
    printf("{\"mode\": \"run\", \"steps\": %ld, \"repeat\": %ld, \"failures\": %ld, "
           "\"finite_checks\": %ld, \"messages\": %ld, \"platform_r\": [%.9g, %.9g, %.9g]}\n",
           steps, repeat, failures, finite_checks, messages, r_end[0], r_end[1], r_end[2]);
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
    fprintf(stderr, "fmi2_host registry: FAILED %s\n", what);
}

/* Every component function with handle h must answer fmi2Error and log nothing. */
static void all_rejected(const Api *api, Tally *t, void *h, fmi2FMUstate state, const char *what) {
    char text[160];
    for (int fn = 0; fn < FN_COUNT; fn++) {
        if (fn == FN_Instantiate || fn == FN_FreeInstance) continue;
        const long before = host_logger_calls;
        const int st = dead_call(api, fn, h, state);
        if (st < 0) continue;
        snprintf(text, sizeof text, "%s with %s returns fmi2Error (got %s)", FN_NAMES[fn], what,
                 status_name((fmi2Status)st));
        expect(t, st == fmi2Error, text);
        snprintf(text, sizeof text, "%s with %s logs nothing", FN_NAMES[fn], what);
        expect(t, host_logger_calls == before, text);
    }
}

/* A call on a live instance that must be rejected with a message. */
static void rejected_with_message(Tally *t, LogEnv *log, fmi2Status st, long errors_before,
                                  const char *what) {
    char text[200];
    snprintf(text, sizeof text, "%s returns fmi2Error (got %s)", what, status_name(st));
    expect(t, st == fmi2Error, text);
    snprintf(text, sizeof text, "%s logs an error", what);
    expect(t, log->errors > errors_before, text);
}

int mode_registry(const Api *api) {
    Tally t = {0, 0};
    LogEnv la = {"a", 0, 0, 0, ""}, lb = {"b", 0, 0, 0, ""};
    fmi2CallbackFunctions ca = {host_logger, alloc_tracked, alloc_free_tracked, NULL, &la};
    fmi2CallbackFunctions cbb = ca;
    cbb.componentEnvironment = &lb;
    const fmi2ValueReference n_vr = VR_N_NODES;
    const fmi2Integer zero = 0;

    fmi2Component a = api->Instantiate("a", fmi2CoSimulation, MODEL_GUID, "", &ca, 0, 0);
    fmi2Component b = api->Instantiate("b", fmi2CoSimulation, MODEL_GUID, "", &cbb, 0, 0);
    expect(&t, a && b, "two instances");
    if (!a || !b) return 1;
    expect(&t, api->SetInteger(a, &n_vr, 1, &zero) == fmi2OK &&
                   api->EnterInitializationMode(a) == fmi2OK &&
                   api->ExitInitializationMode(a) == fmi2OK && api->DoStep(a, 0.0, H, 1) == fmi2OK,
           "instance a initializes and steps");
    fmi2FMUstate sa = NULL, sb = NULL;
    expect(&t, api->GetFMUstate(a, &sa) == fmi2OK && sa, "a state of a");

    /* use after free: a's handle and its state (freed with it) are dead now */
    api->FreeInstance(a);
    all_rejected(api, &t, a, sa, "a freed instance");
    const long allocator_problems = alloc_problems();
    api->FreeInstance(a); /* double free */
    expect(&t, alloc_problems() == allocator_problems, "a double fmi2FreeInstance frees nothing");
    api->FreeInstance(NULL);

    /* foreign handles: a stack object, a live FMU state, NULL */
    double local[64] = {0};
    all_rejected(api, &t, local, sa, "a foreign pointer");
    all_rejected(api, &t, NULL, sa, "NULL");
    expect(&t, api->GetFMUstate(b, &sb) == fmi2OK && sb, "a state of b");
    all_rejected(api, &t, sb, sb, "an FMU state as the instance");

    /* dead and foreign states on a live instance: rejected with a message, b stays usable */
    long e = lb.errors;
    rejected_with_message(&t, &lb, api->SetFMUstate(b, sa), e, "fmi2SetFMUstate of a freed state");
    expect(&t, api->Reset(b) == fmi2OK, "fmi2Reset after an error");
    e = lb.errors;
    fmi2FMUstate dead = sa;
    rejected_with_message(&t, &lb, api->FreeFMUstate(b, &dead), e,
                          "fmi2FreeFMUstate of a freed state");
    expect(&t, dead == sa, "a rejected fmi2FreeFMUstate leaves the pointer alone");
    api->Reset(b);
    e = lb.errors;
    rejected_with_message(&t, &lb, api->SetFMUstate(b, b), e, "fmi2SetFMUstate of an instance");
    api->Reset(b);
    e = lb.errors;
    fmi2FMUstate garbage = local;
    rejected_with_message(&t, &lb, api->GetFMUstate(b, &garbage), e,
                          "fmi2GetFMUstate into a foreign *state");
    api->Reset(b);

    /* double free of a state */
    fmi2FMUstate copy = sb;
    expect(&t, api->FreeFMUstate(b, &sb) == fmi2OK && sb == NULL,
           "fmi2FreeFMUstate of a live state");
    e = lb.errors;
    rejected_with_message(&t, &lb, api->FreeFMUstate(b, &copy), e, "a second fmi2FreeFMUstate");
    api->Reset(b);
    e = lb.errors;
    rejected_with_message(&t, &lb, api->SetFMUstate(b, copy), e,
                          "fmi2SetFMUstate of a freed state");
    api->Reset(b);
    fmi2FMUstate none = NULL;
    expect(&t, api->FreeFMUstate(b, &none) == fmi2OK, "fmi2FreeFMUstate of *state NULL is fine");

    /* a state left to fmi2FreeInstance is freed with its instance */
    fmi2FMUstate left = NULL;
    expect(&t, api->GetFMUstate(b, &left) == fmi2OK, "a state left for fmi2FreeInstance");
    api->FreeInstance(b);
    api->FreeInstance(b);
    all_rejected(api, &t, b, left, "a freed instance (second)");
    expect(&t, alloc_live_blocks() == 0, "every block the FMU allocated is freed");
    expect(&t, alloc_problems() == 0, "no block freed twice or foreign");
    expect(&t, la.bad_calls == 0 && lb.bad_calls == 0, "logger calls well formed");
    alloc_release_all();
    printf("{\"mode\": \"registry\", \"checks\": %ld, \"failures\": %ld}\n", t.checks, t.failures);
    return t.failures ? 1 : 0;
}

/* ------------------------------------------------------------------ threads */

/* Freed blocks are kept until the end, so a freed handle can never alias another thread's new
 * instance (which would make the stale-handle call a legitimate call on someone else's). */
static pthread_mutex_t keep_lock = PTHREAD_MUTEX_INITIALIZER;
static void **kept;
static size_t n_kept, cap_kept;

static void keep_free(void *p) {
    if (!p) return;
    pthread_mutex_lock(&keep_lock);
    if (n_kept == cap_kept) {
        cap_kept = cap_kept ? 2 * cap_kept : 256;
        void **grown = (void **)realloc(kept, cap_kept * sizeof *kept);
        if (!grown) abort();
        kept = grown;
    }
    kept[n_kept++] = p;
    pthread_mutex_unlock(&keep_lock);
}

typedef struct {
    const Api *api;
    long loops, failures, calls;
    int id;
} Worker;

static void *worker(void *arg) {
    Worker *w = (Worker *)arg;
    const Api *api = w->api;
    long messages = 0;
    const fmi2CallbackFunctions cb = {quiet_logger, calloc, keep_free, NULL, &messages};
    const fmi2ValueReference n_vr = VR_N_NODES;
    const fmi2Integer zero = 0;
    char name[32];
    snprintf(name, sizeof name, "thread%d", w->id);
    for (long k = 0; k < w->loops; k++) {
        const fmi2Type type = k % 3 == 2 ? fmi2ModelExchange : fmi2CoSimulation;
        fmi2Component c = api->Instantiate(name, type, MODEL_GUID, "", &cb, 0, 0);
        if (!c) {
            w->failures++;
            continue;
        }
        fmi2FMUstate s = NULL;
        int ok = api->SetInteger(c, &n_vr, 1, &zero) == fmi2OK &&
                 api->EnterInitializationMode(c) == fmi2OK &&
                 api->ExitInitializationMode(c) == fmi2OK && api->GetFMUstate(c, &s) == fmi2OK;
        w->calls += 4;
        for (int q = 0; ok && type == fmi2CoSimulation && q < 3; q++, w->calls++)
            ok = api->DoStep(c, q * H, H, fmi2True) == fmi2OK;
        if (ok && k % 2) ok = api->FreeFMUstate(c, &s) == fmi2OK, w->calls++;
        if (!ok) w->failures++;
        api->FreeInstance(c);
        api->FreeInstance(c);
        w->calls += 3;
        if (api->DoStep(c, 0.0, H, fmi2True) != fmi2Error) w->failures++;
    }
    return NULL;
}

int mode_threads(const Api *api, int threads, long loops) {
    enum { MAX_THREADS = 64 };
    if (threads < 1 || threads > MAX_THREADS) {
        fprintf(stderr, "fmi2_host threads: 1..%d threads, not %d\n", MAX_THREADS, threads);
        return 2;
    }
    pthread_t id[MAX_THREADS];
    Worker w[MAX_THREADS];
    for (int n = 0; n < threads; n++) {
        w[n] = (Worker){api, loops, 0, 0, n};
        if (pthread_create(&id[n], NULL, worker, &w[n])) {
            fprintf(stderr, "fmi2_host threads: pthread_create failed\n");
            return 2;
        }
    }
    long failures = 0, calls = 0;
    for (int n = 0; n < threads; n++) {
        pthread_join(id[n], NULL);
        failures += w[n].failures;
        calls += w[n].calls;
    }
    for (size_t n = 0; n < n_kept; n++) free(kept[n]);
    free(kept);
    printf("{\"mode\": \"threads\", \"threads\": %d, \"loops\": %ld, \"calls\": %ld, "
           "\"failures\": %ld}\n",
           threads, loops, calls, failures);
    return failures ? 1 : 0;
}
