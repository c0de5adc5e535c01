/* CablePlatform: the FMI glue both interface versions share (fmi2.c: FMI 2.0, fmi3.c: FMI 3.0).
 *
 * The instance registry, the state machine, argument checks, logging, value access and FMU
 * states live here once, free of FMI types; each version file maps its entry points onto these
 * functions and owns only what differs (callbacks, signatures, version-only functions). Status
 * numbers are those of fmi2Status and fmi3Status (OK 0, Warning 1, Discard 2, Error 3, Fatal 4),
 * interface types those of fmi2Type (Model Exchange 0, Co-Simulation 1).
 *
 * Every function taking `fn` names the FMI entry point in its messages ("fmi3GetFloat64: ...");
 * its first four characters ("fmi2"/"fmi3") prefix the names of other entry points it cites. */
#ifndef CABLEPLATFORM_GLUE_H
#define CABLEPLATFORM_GLUE_H

#include <stddef.h>
#include <stdint.h>

#include "model.h"

enum { GLUE_OK = 0, GLUE_WARNING = 1, GLUE_DISCARD = 2, GLUE_ERROR = 3, GLUE_FATAL = 4 };
enum { GLUE_ME = 0, GLUE_COSIM = 1 };

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2, /* Co-Simulation (FMI 3.0: Step Mode) */
    ST_EVENT = 1 << 3,         /* Model Exchange */
    ST_CONTINUOUS = 1 << 4,    /* Model Exchange */
    ST_TERMINATED = 1 << 5,
    ST_ERROR = 1 << 6,
    ST_FATAL = 1 << 7
} Phase;

#define ST_RUNNING (ST_STEP_COMPLETE | ST_EVENT | ST_CONTINUOUS)
#define ST_ANY_BUT_FATAL (~ST_FATAL)

struct Instance;
/* Hands one finished message to the host's logger (the version's callback convention). */
typedef void (*GlueEmit)(const struct Instance *c, int status, const char *category,
                         const char *text);
typedef void *(*GlueAlloc)(size_t nobj, size_t size);
typedef void (*GlueRelease)(void *p);

typedef struct Instance {
    ModelData d;
    ModelData scratch; /* initialization runs here and is committed only when it succeeds */
    GlueEmit emit;
    void (*host_logger)(void); /* the host's logger, cast back to its type by emit */
    void *env;                 /* componentEnvironment / instanceEnvironment */
    GlueAlloc alloc;
    GlueRelease release;
    char *name; /* exactly the instanceName given, passed back to the logger */
    int type;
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

typedef struct FmuState {
    Payload p;
    Instance *owner;     /* freed with its owner at the latest; compared, never read */
    GlueRelease release; /* the owner's release, kept so freeing needs no owner */
    struct FmuState *next; /* registry */
} FmuState;

/* Defined by the version file: FMU states of one FMI version are foreign to the other. */
extern const uint32_t GLUE_FMU_STATE_MAGIC;
#define SERIALIZED_SIZE (sizeof(Payload) + sizeof(uint64_t))

/* ------------------------------------------------------------------ registry */

/* The instance behind comp if it is live, else NULL (comp itself is never dereferenced). */
Instance *glue_live(const void *comp);
/* A new instance, zeroed, allocated with alloc (freed with release); NULL = out of memory. */
Instance *glue_new(GlueAlloc alloc, GlueRelease release);
/* Copies the instance name into memory of its own; nonzero = out of memory. */
int glue_set_name(Instance *c, const char *name);
/* Model reset, phase instantiated, then registered (live from now on). */
void glue_register(Instance *c, int type, int logging);
/* Unregisters and frees comp with the FMU states it still owns; unknown pointers: no-op. */
void glue_free_instance(const void *comp);

/* ------------------------------------------------------------------ logging and checks */

int glue_fail(Instance *c, int status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* Checks that the call is allowed in the current phase; logs and returns nonzero if not. */
int glue_not_allowed(Instance *c, const char *fn, int allowed);
/* Model Exchange functions on a Co-Simulation instance and vice versa. */
int glue_wrong_type(Instance *c, const char *fn, int needed);
int glue_null_array(Instance *c, const char *fn, const void *p, size_t n);
/* Initialization (when pending in initialization mode) and outputs, before values are read. */
int glue_ensure_outputs(Instance *c);
int glue_ensure_initialized(Instance *c);

#define GLUE_ME_ONLY(c, fn) (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL) || glue_wrong_type(c, fn, GLUE_ME))
#define GLUE_COSIM_ONLY(c, fn) (glue_not_allowed(c, fn, ST_ANY_BUT_FATAL) || glue_wrong_type(c, fn, GLUE_COSIM))

/* ------------------------------------------------------------------ life cycle */

int glue_set_debug_logging(Instance *c, const char *fn, int on, const void *categories, size_t n);
/* Start and stop time (FMI 2.0 fmi2SetupExperiment, FMI 3.0 fmi3EnterInitializationMode). */
int glue_setup(Instance *c, const char *fn, double start, int stop_defined, double stop);
int glue_enter_initialization(Instance *c, const char *fn);
int glue_exit_initialization(Instance *c, const char *fn);
int glue_terminate(Instance *c, const char *fn);
int glue_reset(Instance *c, const char *fn);

/* ------------------------------------------------------------------ values
 * Real value references 0..N_REALS-1 are the table's; with_time = the independent variable time
 * has value reference N_REALS (FMI 3.0). Integer and Boolean value references start at `base`. */

int glue_get_reals(Instance *c, const char *fn, const unsigned vr[], size_t nvr, double value[],
                   int with_time);
int glue_get_integers(Instance *c, const char *fn, const unsigned vr[], size_t nvr, int value[],
                      unsigned base);
/* Checks a Boolean read and brings the outputs up to date; the caller copies d.b. */
int glue_check_get_booleans(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                            const void *value, unsigned base);
int glue_set_reals(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                   const double value[], int with_time);
int glue_set_integers(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                      const int value[], unsigned base);
int glue_set_booleans(Instance *c, const char *fn, const unsigned vr[], size_t nvr,
                      const void *value, unsigned base);
/* A type the model has none of: fine for nvr = 0, else an error naming the type. */
int glue_no_variables(Instance *c, const char *fn, int allowed, const unsigned vr[], size_t nvr,
                      const char *type);

/* ------------------------------------------------------------------ FMU states */

int glue_get_state(Instance *c, const char *fn, void **state);
int glue_set_state(Instance *c, const char *fn, const void *state);
int glue_free_state(Instance *c, const char *fn, void **state);
int glue_serialized_size(Instance *c, const char *fn, const void *state, size_t *size);
int glue_serialize(Instance *c, const char *fn, const void *state, unsigned char data[],
                   size_t size);
int glue_deserialize(Instance *c, const char *fn, const unsigned char data[], size_t size,
                     void **state);

/* ------------------------------------------------------------------ Model Exchange */

int glue_enter_event_mode(Instance *c, const char *fn);
/* Event update (fmi2NewDiscreteStates, fmi3UpdateDiscreteStates): allowed? (no discrete states) */
int glue_check_event_update(Instance *c, const char *fn);
int glue_enter_continuous_time_mode(Instance *c, const char *fn);
int glue_check_completed_integrator_step(Instance *c, const char *fn, const void *a,
                                         const void *b);
int glue_set_time(Instance *c, const char *fn, double time);
int glue_set_continuous_states(Instance *c, const char *fn, const double x[], size_t nx);
int glue_get_derivatives(Instance *c, const char *fn, double dx[], size_t nx);
int glue_get_event_indicators(Instance *c, const char *fn, size_t nz);
int glue_get_continuous_states(Instance *c, const char *fn, double x[], size_t nx);
int glue_get_nominals(Instance *c, const char *fn, double x_nominal[], size_t nx);

/* ------------------------------------------------------------------ Co-Simulation */

/* One communication step from t to t + h (RK4 sub-steps); the state is kept on failure. */
int glue_do_step(Instance *c, const char *fn, double t, double h);

#endif
