/* Statics of the discrete heavy chains: the plant's equilibrium for a platform position.
 *
 * One source of truth for the plant FMU (model_initialize) and, compiled alone into
 * libcablestatics, for controllers (cosim/robot/cable_statics.py through ctypes). No FMI and no
 * ModelData here: plain structs in, plain structs out, no allocation, no global state.
 *
 * The model (as the FMU's, see model.c): cable i runs from its pulley exit point A_i through
 * n_nodes interior lumped masses to the platform at P. Its n_nodes + 1 segments share the
 * unstretched length l = L0 / (n_nodes + 1), stretch by T / EA, interior nodes weigh w = rho g l,
 * and each end carries half a node (the platform half rides with the platform, the pulley half
 * rests on the pulley). n_nodes = 0 is the massless straight elastic cable (rho is ignored).
 *
 * In its vertical plane a cable is described from the platform end: segment s (0 = at the
 * platform) carries the tension vector (H, V0 + s w); H > 0 is the horizontal tension. The force
 * of cable i on the platform is (H_i uh_i, V0_i - w_i / 2) (half node included), uh_i the
 * horizontal unit vector from the platform towards the pulley.
 *
 * The four horizontal tensions balancing the horizontal external force form a 2-D affine family
 * H = Hp + lambda d + mu q (d, q orthonormal, both in the null space of the horizontal balance;
 * d is the horizontal part of the massless structure matrix's null vector, sign: d_1 > 0). The
 * vertical balance fixes mu for each lambda: a 1-D family of equilibria with the null-space
 * coordinate lambda (N). Limits: T_min <= tension along the whole cable <= T_max and the
 * holding torque within [tau_min, tau_max]; the set of lambda meeting them is an interval.
 *
 * Thread safety: every function is reentrant; a cs_warm belongs to one caller at a time. */
#ifndef CABLEPLATFORM_STATICS_H
#define CABLEPLATFORM_STATICS_H

#include <stddef.h>

#if defined(CS_SHARED_LIBRARY) && defined(__GNUC__)
#define CS_API __attribute__((visibility("default")))
#else
#define CS_API
#endif

#define CS_CABLES 4
#define CS_MAX_NODES 2000 /* interior nodes per cable the library accepts (the FMU: 50) */
#define CS_ABI_VERSION 5  /* bump when a struct below changes (the Python side checks) */

/* Return codes. */
enum {
    CS_OK = 0,
    CS_BAD_ROBOT = 1,     /* robot data invalid (cs_check_robot says which) */
    CS_BAD_INPUT = 2,     /* a non-finite position, force or lambda */
    CS_OUTSIDE_HULL = 3,  /* position outside the horizontal hull of the pulleys */
    CS_NOT_BELOW = 4,     /* position not below a pulley, or straight under it */
    CS_NO_TAUT = 5,       /* no equilibrium with taut cables (at this lambda, or at any) */
    CS_INFEASIBLE = 6,    /* equilibria exist, but none within the limits (empty interval) */
    CS_NOT_CONVERGED = 7  /* a solver gave up (should not happen; report it) */
};

/* Which limit sets the smallest margin. */
enum { CS_LIMIT_NONE = 0, CS_LIMIT_T_MIN = 1, CS_LIMIT_T_MAX = 2, CS_LIMIT_TAU_MAX = 3,
       CS_LIMIT_TAU_MIN = 4 };

/* The robot (SI units; cable i = 0..3 is the FMU's cable i+1). */
typedef struct {
    int n_nodes;                /* interior lumped masses per cable, 0..CS_MAX_NODES */
    double m;                   /* platform mass (kg) */
    double g;                   /* gravity (m/s2) */
    double EA;                  /* axial stiffness (N) */
    double rho;                 /* cable mass per unstretched length (kg/m) */
    double T_min, T_max;        /* tension limits along the whole cable (N) */
    double pulley[CS_CABLES][3];
    double rwn[CS_CABLES];      /* winch radius / reduction r_w / n (m/rad) */
    double tau_min[CS_CABLES], tau_max[CS_CABLES]; /* motor torque limits (N m) */
} cs_robot;

/* One solved state of the four chains (a warm start). */
typedef struct {
    double V0[CS_CABLES], l[CS_CABLES]; /* chain unknowns */
    double mu, lam;                     /* vertical and null-space coordinates */
    int valid;
} cs_state;

/* Warm start, owned by the caller: the last solution and the last interval with the states at
 * its ends and best point (so each is followed along its own branch). Zero it (cs_warm_reset)
 * for a cold start; pass the same one to successive calls along a path. */
typedef struct {
    cs_state cur, lo_state, best_state, hi_state;
    cs_state prev_best;  /* cs_regulate's best point a step before best_state (a trend) */
    double lo, best, hi; /* last interval */
    int has_interval;
    int n_nodes;         /* the states' node count (a change makes them invalid) */
    long evaluations;    /* equilibrium solves so far (a diagnostic) */
} cs_warm;

/* One equilibrium. */
typedef struct {
    int status;    /* CS_OK or why not (then the fields below are not meaningful) */
    int feasible;  /* margin >= 0 */
    int limiting;  /* 0-based cable of the smallest margin, -1 if none */
    int limit;     /* CS_LIMIT_* of the smallest margin */
    double lam, mu;
    double margin; /* smallest margin to all limits (N; torque margins divided by r_w/n) */
    double P[3], F[3];
    double uh[CS_CABLES][2];            /* horizontal unit vectors platform -> pulley */
    double D[CS_CABLES], Z[CS_CABLES];  /* horizontal distance and rise platform -> pulley */
    double H[CS_CABLES], V0[CS_CABLES], l[CS_CABLES]; /* chain unknowns (see above) */
    double L0[CS_CABLES];               /* unstretched length pulley - platform (m) */
    double T_platform[CS_CABLES];       /* tension at the platform end, half node included */
    double T_pulley[CS_CABLES];         /* tension at the pulley end, half node included */
    double T_low[CS_CABLES];            /* lowest segment tension */
    double u_platform[CS_CABLES][3];    /* unit force of the cable on the platform */
    double u_pulley[CS_CABLES][3];      /* unit force of the cable on the pulley (into the span) */
    double weight[CS_CABLES];           /* modelled weight of the span rho g L0 (0 if massless) */
    double sag[CS_CABLES];              /* largest node distance below the chord (m) */
    double tau_hold[CS_CABLES];         /* motor torque holding the cable at rest (N m) */
    double null_direction[CS_CABLES];   /* d T_platform / d lambda along the family */
    double dT_pulley[CS_CABLES];        /* d T_pulley / d lambda */
    double dL0[CS_CABLES];              /* d L0 / d lambda */
    double dmu;                         /* d mu / d lambda */
    double residual;                    /* largest force imbalance at the platform (N) */
} cs_solution;

/* The feasible interval of lambda and its most robust point. */
typedef struct {
    int status;      /* CS_OK, CS_INFEASIBLE, CS_NO_TAUT, ... */
    int limiting;    /* at the best point: 0-based cable of the smallest margin (-1: none) */
    int limit;       /* CS_LIMIT_* there */
    double lo, best, hi;
    double margin;   /* smallest margin at best (negative: infeasible by that much) */
    double margin_lo, margin_hi; /* margins at the ends (a small positive number) */
    int evaluations; /* equilibrium solves this call took */
    int cold;        /* 1 if it searched from scratch */
} cs_interval;

/* Library version of the structs above (CS_ABI_VERSION) and their sizes (which: 0 cs_robot,
 * 1 cs_warm, 2 cs_solution, 3 cs_interval), for foreign-function callers to check. */
CS_API int cs_abi_version(void);
CS_API size_t cs_sizeof(int which);

/* Names of the CS_* codes and of the limits (static strings). */
CS_API const char *cs_status_name(int status);
CS_API const char *cs_limit_name(int limit);

/* CS_OK or CS_BAD_ROBOT with a message naming the bad field. */
CS_API int cs_check_robot(const cs_robot *r, char *msg, size_t n);

/* CS_OK, CS_BAD_INPUT, CS_OUTSIDE_HULL or CS_NOT_BELOW (*cable: 0-based offending pulley). */
CS_API int cs_check_pose(const cs_robot *r, const double P[3], int *cable);

CS_API void cs_warm_reset(cs_warm *w);

/* The equilibrium at platform position P, external force F on the platform (N) and null-space
 * coordinate lam. Returns out->status: CS_OK whenever the chains are taut there (also outside
 * the feasible interval: see out->feasible), else CS_NO_TAUT etc. w may be NULL (cold). */
CS_API int cs_solve(const cs_robot *r, const double P[3], const double F[3], double lam,
                    cs_warm *w, cs_solution *out);

/* The feasible interval and its most robust point (the largest smallest margin), searched from
 * w's previous interval when it has one (else from scratch; also the fallback). Returns
 * out->status: CS_OK, or CS_INFEASIBLE with the best margin, limiting cable and limit, or
 * CS_NO_TAUT when no lambda gives taut cables. */
CS_API int cs_find_interval(const cs_robot *r, const double P[3], const double F[3], cs_warm *w,
                            cs_interval *out);

/* cs_find_interval, but a warm search that finds its best point infeasible, or no taut state
 * on its branch (CS_NO_TAUT), stops there (no cold scan for another local maximum or branch):
 * for a caller that follows one branch and holds its last tensions meanwhile (a cold scan
 * costs milliseconds, up to a quarter of a second where no taut equilibrium exists at all). */
CS_API int cs_find_interval_local(const cs_robot *r, const double P[3], const double F[3],
                                  cs_warm *w, cs_interval *out);

/* One step of a regulated internal tension: for the first of the n forces F[3 n] (the wanted
 * one, then fallbacks) whose feasible interval at P is not empty, lambda moved from *lam toward
 * the interval's most robust point by at most step, clamped into the interval, and the
 * equilibrium there in out; *used = the force's index, *lam the new lambda. When no force has
 * one, out and *lam are left as they were, w is put back as it was before the call (its last
 * feasible interval stays the warm start) and the status of the last try is returned. local:
 * cs_find_interval_local instead of cs_find_interval (stay on the warm branch: no cold scan
 * for another, which costs milliseconds). From a warm
 * interval the ends are searched only when the step does not land clearly inside it (then
 * iv->lo and iv->hi are NaN: not needed); the solution equals cs_solve's to round-off. The
 * search for the best point starts from its state extrapolated linearly from the last two
 * calls (w->prev_best, w->best_state): along a path sampled at 1 kHz 2.0 solves per call
 * instead of 2.5-2.7; the result moves within the Newton tolerance (4e-12 relative). */
CS_API int cs_regulate(const cs_robot *r, const double P[3], const double *F, int n,
                       double *lam, double step, int local, cs_warm *w, cs_interval *iv,
                       cs_solution *out, int *used);

/* cs_find_interval, then cs_solve at the most robust point (iv may be NULL). Returns the
 * solution's status, or the interval's when that failed. */
CS_API int cs_solve_best(const cs_robot *r, const double P[3], const double F[3], cs_warm *w,
                         cs_interval *iv, cs_solution *out);

/* Positions of the n_nodes interior nodes of cable i of a solution, in the FMU's order (node 0
 * next to the pulley), into xyz[3 * n_nodes]. Returns CS_OK or CS_BAD_INPUT. */
CS_API int cs_node_positions(const cs_robot *r, const cs_solution *s, int cable, double *xyz);

/* Rates of the unstretched lengths along a moving reference, by central differences of warm
 * solves on the path X(t) = P + V t + A t^2/2 with force F + Fdot t + Fddot t^2/2, at t = -dt,
 * 0, dt (A, Fdot, Fddot may be NULL: zero; for the d'Alembert force F = -m a pass Fdot = -m
 * jerk and Fddot = -m snap). lam: the null-space coordinate held along the path, or NaN for the
 * most robust point at each pose. out: the solution at t = 0; L0_dot, L0_ddot (4 each), with
 * errors O(dt^2). The warm start is left at t = 0. Returns out->status (or the failing pose's;
 * with lam = NaN, CS_INFEASIBLE for the least violating points of an empty interval). */
CS_API int cs_rates(const cs_robot *r, const double P[3], const double V[3], const double A[3],
                    const double F[3], const double Fdot[3], const double Fddot[3], double lam,
                    double dt, cs_warm *w, cs_solution *out, double L0_dot[CS_CABLES],
                    double L0_ddot[CS_CABLES]);

#endif
