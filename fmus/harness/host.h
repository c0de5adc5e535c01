/* The C test host of the CablePlatform FMU: one program for both FMI versions (fmi2_host,
 * fmi3_host) that loads the FMU binary with dlopen and drives it: fuzzing, a plain run for
 * valgrind, the registry with dead handles, threads.
 *
 * Everything here is version-free; what differs between FMI 2.0 and 3.0 is behind the adapter
 * below, implemented once per version (fmi2.c, fmi3.c; their fuzz calls in fmi2_fuzz.c,
 * fmi3_fuzz.c). The host is compiled against the FMU's own generated variables.h / variables.c,
 * so names, value references, kinds and ranges have one source. */
#ifndef CABLEPLATFORM_HOST_H
#define CABLEPLATFORM_HOST_H

#include <stddef.h>
#include <stdint.h>

#include "rng.h"
#include "variables.h"

/* Kinds of variables as in the FMU's model.h (the generated REAL_KIND uses these numbers). */
enum { HK_PARAMETER = 0, HK_CALCULATED = 1, HK_INPUT = 2, HK_STATE = 3, HK_COMPUTED = 4 };

/* Statuses by the numbers fmi2Status and fmi3Status share (FMI 3.0 has no pending). */
enum { ST_OK, ST_WARNING, ST_DISCARD, ST_ERROR, ST_FATAL, ST_PENDING };
const char *status_name(int status);

typedef void *Instance;
typedef void *FmuState;

/* ------------------------------------------------------------------ logging */

/* Per-instance logger environment: counts what the FMU reported. */
typedef struct {
    const char *name; /* the instance name the FMU must pass back (FMI 2.0) */
    long messages;    /* all logger calls */
    long errors;      /* logger calls with status >= error */
    long bad_calls;   /* wrong instance name, NULL strings, unescaped '%' */
    char last[256];   /* last message (for reports) */
} LogEnv;

/* Logger calls through the checking logger (to see that a dead handle logged nothing); the
 * quiet logger of run and threads leaves it alone (threads must share no counter). */
extern long host_logger_calls;
/* Counts a message in e and keeps its text (NULL: the last stays); status >= error counts as an
 * error. */
void log_count(LogEnv *e, int status, const char *text);
/* Echoes a message to stderr when the environment variable FMIn_HOST_LOG is set (always for
 * status >= warning when loud). */
void log_show(int status, const char *who, const char *text, int loud);

/* ------------------------------------------------------------------ tracked allocator */

/* Every block the FMU allocates through the host (FMI 2.0's callbacks) is recorded. A freed block
 * is poisoned (under AddressSanitizer) or filled with a pattern and kept until
 * alloc_release_all(), so a stale pointer never aliases a new allocation within one fuzz case,
 * and any later access is reported. */
void *alloc_tracked(size_t nobj, size_t size);
void alloc_free_tracked(void *p);
/* From now on every k-th allocation fails (0 = none fail). */
void alloc_inject_failures(long every);
long alloc_live_blocks(void);
/* Problems seen by the allocator (foreign or double frees by the FMU). */
long alloc_problems(void);
const char *alloc_last_problem(void);
void alloc_release_all(void);
/* A free that keeps the block until alloc_release_kept() (thread-safe): freed handles of the
 * threads run never alias another thread's new instance. */
void alloc_keep(void *p);
void alloc_release_kept(void);

/* ------------------------------------------------------------------ the FMI-version adapter */

typedef struct {
    const char *host;          /* program name: "fmi2_host" */
    const char *prefix;        /* of the function names: "fmi2" */
    int version;               /* 2 or 3 */
    int n_functions;           /* entries of fn_names, the FN_* numbers of the version */
    const char *const *fn_names;
    int fn_free_instance, fn_terminate; /* their FN_* numbers */
    unsigned n_floats;         /* float value references 0..n_floats-1: the Reals (and time) */
    int tracks_memory;         /* the FMU allocates through the host's callbacks */
    int run_model_exchange;    /* run adds a Model Exchange run to its Co-Simulation */
} FmiInfo;

extern const FmiInfo FMI;

/* How an instance calls back: the checking logger and the tracked allocator (fuzz, registry),
 * or a quiet logger with calloc/free (run) or calloc/alloc_keep (threads). */
typedef enum { CB_CHECKED, CB_QUIET, CB_KEEP } Callbacks;

/* Loads the shared library and every function; exits 2 with a message when one is missing. */
void fmi_load(const char *path);
/* Whether function number fn takes an instance (not the Instantiate functions, FreeInstance,
 * GetVersion, GetTypesPlatform). */
int fmi_takes_instance(int fn);
/* Calls function fn with handle h (and FMU state `state` where one is taken) and harmless other
 * arguments; returns its status, -1 when fn takes no instance. */
int fmi_dead_call(int fn, void *h, FmuState state);

/* A Co-Simulation (me = 0) or Model Exchange instance; token NULL = the right one. */
Instance fmi_instantiate(const char *name, int me, const char *token, LogEnv *log, Callbacks cb);
/* The k-th version-specific instantiation that must be refused (with a message to log): 1 if it
 * was, 0 if not, -1 when there is no k-th; *what says which. */
int fmi_refused(int k, LogEnv *log, const char **what);
void fmi_free(Instance c);
/* Sets up the experiment and enters initialization mode. */
int fmi_enter_init(Instance c, double start, int stop_defined, double stop);
int fmi_exit_init(Instance c);
int fmi_set_nodes(Instance c, int nodes);
int fmi_get_floats(Instance c, const unsigned *vr, size_t n, double *v);
int fmi_set_floats(Instance c, const unsigned *vr, size_t n, const double *v);
/* *flags: an event, termination or early return was signalled (FMI 3.0); *last: the
 * lastSuccessfulTime (FMI 2.0: t + h). */
int fmi_do_step(Instance c, double t, double h, int *flags, double *last);
int fmi_terminate(Instance c);
int fmi_reset(Instance c);
int fmi_get_state(Instance c, FmuState *s);
int fmi_set_state(Instance c, FmuState s);
int fmi_free_state(Instance c, FmuState *s);
int fmi_state_size(Instance c, FmuState s, size_t *size);
int fmi_serialize(Instance c, FmuState s, unsigned char *bytes, size_t size);
int fmi_deserialize(Instance c, const unsigned char *bytes, size_t size, FmuState *s);
/* Model Exchange: from event mode after initialization to continuous-time mode. */
int fmi_enter_continuous(Instance c);
int fmi_n_states(Instance c, size_t *n);
int fmi_get_states(Instance c, double *x, size_t n);
int fmi_get_derivatives(Instance c, double *dx, size_t n);
int fmi_set_time(Instance c, double t);
int fmi_set_states(Instance c, const double *x, size_t n);
int fmi_completed_step(Instance c);

/* For the adapters' loaders: opens the library (exits 2 when it cannot), then loads each symbol
 * `name` into the function pointer at dst (size bytes; exits 2 when one is missing). */
void host_open(const char *path);
void host_symbol(const char *name, void *dst, size_t size);
void host_close(void);

/* Upper bound of any version's function count (per-function statistics). */
#define HOST_MAX_FUNCTIONS 96

/* An adapter's typed function table from its list LIST(X) of function names: FN_<name> numbers,
 * FN_COUNT, the struct Api of pointers of type FMI_PREFIX<name>TYPE, its instance api, and the
 * loader's and names' items. */
#define HOST_CAT_(a, b, c) a##b##c
#define HOST_CAT(a, b, c) HOST_CAT_(a, b, c)
#define HOST_STR_(a) #a
#define HOST_STR(a) HOST_STR_(a)
#define HOST_FN_ID(name) FN_##name,
#define HOST_FN_FIELD(name) HOST_CAT(FMI_PREFIX, name, TYPE) *name;
#define HOST_FN_NAME(name) HOST_STR(FMI_PREFIX) #name,
#define HOST_FN_LOAD(name) host_symbol(HOST_STR(FMI_PREFIX) #name, &api.name, sizeof api.name);
#define HOST_API(LIST)                                                                         \
    enum { LIST(HOST_FN_ID) FN_COUNT };                                                        \
    _Static_assert(FN_COUNT <= HOST_MAX_FUNCTIONS, "raise HOST_MAX_FUNCTIONS");               \
    typedef struct {                                                                           \
        LIST(HOST_FN_FIELD)                                                                    \
    } Api;                                                                                     \
    extern Api api

/* ------------------------------------------------------------------ modes */

int mode_fuzz(uint64_t seed, long first, long cases, int trace);
int mode_run(long steps, long repeat);
int mode_registry(void);
int mode_threads(int threads, long loops);

#endif
