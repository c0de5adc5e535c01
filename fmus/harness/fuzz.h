/* The fuzz campaign (fuzz.c) and what each FMI version's calls (fmi2_fuzz.c, fmi3_fuzz.c) plug
 * into it: the instances the host models, the checks of every call, the statistics. */
#ifndef CABLEPLATFORM_FUZZ_H
#define CABLEPLATFORM_FUZZ_H

#include "host.h"

#define MAX_SLOTS 3
#define MAX_DEAD 32
#define MAX_PROBLEMS 12

typedef enum { P_NONE, P_INST, P_INIT, P_STEP, P_EVENT, P_CONT, P_TERM, P_ERROR, P_FATAL } HPhase;
extern const char *const PHASE_NAMES[];

/* The host's model of one instance: its FMI phase and time (and the happy path's progress). */
typedef struct {
    Instance c;
    int me, has_logger;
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

/* Every variable's value as read, compared with memcmp; defined by the version. */
typedef struct Values Values;

typedef struct {
    Rng rng;
    long case_no, call_index;
    int trace;
    int n_slots; /* instances this case uses */
    Slot slot[MAX_SLOTS];
    void *dead[MAX_DEAD]; /* freed instances and states */
    int n_dead;
    double p_happy;
    Values *a, *b; /* before and after a call */
    /* per call */
    long log_before, errors_before, bad_before;
} Fuzz;

typedef struct {
    long cases, calls, status[7];
    long rejected, with_message, without_message, unreachable;
    long must_reject, inconsistencies;
    long fn_ok[HOST_MAX_FUNCTIONS], fn_rejected[HOST_MAX_FUNCTIONS];
    long dead_handle_calls, steps_ok, inits_ok, me_steps_ok, restores_checked, unchanged_checked;
    long alloc_failures_injected, leaks;
    double max_case_seconds;
    long slowest_case;
    int n_problems;
    char problems[MAX_PROBLEMS][240];
} Stats;

extern Stats stats;

/* One random call on a live slot: its draws and verdict (must = FMI forbids it), for the
 * versions' makers of each function's calls. */
typedef struct {
    Fuzz *x;
    Slot *s;
    Rng *r;
    int fn, variant, cs, must;
    HPhase ph;
    int st;
    char what[200];
} Call;

/* A call on slot k, not drawn yet (must: the slot is fatal, so anything is forbidden). */
Call new_call(Fuzz *x, int k);
extern unsigned char foreign[4096]; /* a pointer no FMU function may take for one of its own */

/* What a version plugs in. */
typedef struct {
    double p_happy_min, p_happy_span; /* a case's probability of a well-behaved call */
    int calls_min, calls_max;         /* calls per case */
    int slots;                        /* instances a case may use (one in most cases) */
    uint64_t foreign_stream;          /* of the foreign bytes */
    int first_instance_fn;            /* the random calls are drawn from here to the last */
    void (*reset)(Fuzz *x);           /* before each case and after the last one */
    void (*parameters)(Fuzz *x);
    void (*happy)(Fuzz *x, int k);
    /* u in [0, 100): a misbehaving action for small u, 0 = none (make a random call) */
    int (*misbehave)(Fuzz *x, int k, int u);
    /* one random call with mostly wrong arguments: 1 if it was a single call on slot k */
    int (*random_call)(Fuzz *x, int k);
    int (*read_values)(Fuzz *x, Slot *s, Values *v); /* 1 = every read succeeded */
    size_t values_size;
    void *(*bad_handle)(Fuzz *x, FmuState *state);   /* not a live instance */
    void (*forget_states)(Fuzz *x, int k);           /* of a freed instance */
    void (*clean_up_states)(Fuzz *x, int k);         /* before the case's last free */
} FuzzPlan;

extern const FuzzPlan FUZZ_PLAN; /* the version's */

void problem(Fuzz *x, const char *fmt, const char *a, const char *b);
/* Before a call on slot s (NULL: a dead handle): what its logger has counted so far. */
void begin(Fuzz *x, Slot *s);
/* Records the outcome of one call. s = the live slot called, or NULL for a dead, foreign or NULL
 * handle; must = FMI forbids the call (it has to be rejected). Returns 1 if it was rejected. */
int record(Fuzz *x, int fn, Slot *s, int st, int must, const char *what);
/* Records an instantiation (c NULL = refused); unreachable = no logger to report through. */
void record_instantiate(Fuzz *x, int fn, Slot *s, Instance c, int must, int unreachable,
                        const char *what);
int running(const Slot *s);
/* Values can be read without side effects in every phase but initialization mode (where a read
 * solves the statics) and fatal. */
int readable(const Slot *s);
int same_values(const Values *a, const Values *b);
void push_dead(Fuzz *x, void *p);
void clear_slot(Slot *s);
/* Frees slot k's instance (a valid call) and forgets it. */
void fuzz_free(Fuzz *x, int k);
/* A random function that takes an instance, called with a handle that is not a live one. */
void fuzz_dead_call(Fuzz *x);

#endif
