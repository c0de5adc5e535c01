/* Statics of the discrete heavy chains: what its layers share (statics.h has the model and the
 * public API; this header is the statics' own, no caller includes it).
 *
 * Layers, bottom up, one file each:
 *   statics_chain.c        chain_solve: one cable for a given horizontal tension H: Newton on
 *                          (V0, l) from a warm start, the inextensible catenary for H or the
 *                          chord; d(V0, l)/dH from the converged Jacobian;
 *   statics_equilibrium.c  the platform at one lambda: the pose's geometry and null space;
 *                          solve_mu, the cold start: the vertical balance at lambda by a
 *                          safeguarded Newton on mu (bracket of taut cables, bisection), each
 *                          iterate one chain_solve per cable; newton_full, the coupled system
 *                          (V0_i, l_i, mu) at lambda from a nearby state: the fast path (2-3
 *                          iterations at 1 kHz), and unlike the nested solve it goes through a
 *                          fold of a chain's V0(H) (a heavy chain hanging deeper than its segment
 *                          length has several equilibria for one H), so the family in lambda
 *                          stays one branch;
 *   statics_family.c       continue_to: continuation in lambda (tangent predictor, newton_full
 *                          corrector, step control), used for every move along the family;
 *                          margins: the 16 limit margins at the solved state and their slopes
 *                          d/dlambda;
 *   statics_interval.c     find_interval: the most robust point (max of the smallest margin: a
 *                          walk on the piecewise-linear model of the margins, safeguarded by a
 *                          bracket) and both ends (Newton on the margin, bisection), from the
 *                          warm start's three states or a scan;
 *   statics_api.c          the results and the cs_* functions of statics.h.
 * Every solver keeps a bracket or a fallback, so a poor warm start costs iterations, never the
 * answer (except where heavy chains have several branches: then a warm start stays on its). */
#ifndef CABLEPLATFORM_STATICS_INTERNAL_H
#define CABLEPLATFORM_STATICS_INTERNAL_H

#include <string.h>

#include "statics.h"

#define NC CS_CABLES
#define N_LIMITS (4 * NC)

/* ------------------------------------------------------------------ one chain */

/* One cable in its vertical plane, from the platform end: horizontal distance D and rise Z to
 * the pulley, wl = rho g per unstretched length (0 for massless cables). */
typedef struct {
    double D, Z, EA, wl;
    int N;
    double V0, l;   /* solution (and warm start); l <= 0: none */
    double dV0, dl; /* d V0 / d H and d l / d H at the solution */
    double Hs;      /* the H of the solution */
} Chain;

/* ------------------------------------------------------------------ the platform */

typedef struct {
    const cs_robot *r;
    double P[3], F[3];
    double uh[NC][2]; /* horizontal unit vectors platform -> pulley */
    Chain chain[NC];
    double Hp[NC], d[NC], q[NC];
    double scale; /* force scale (N): m g + |F| + the cables' weights */
    double hmin;  /* smallest admissible H (N) */
    /* the state: with solved, the solution at lam (chains, mu, their derivatives); with
     * has_start, a start taken from a warm state of another pose at start_lam */
    double lam, mu, H[NC], dmu, dH[NC], start_lam;
    int solved, has_start;
    int evaluations;
    int local; /* an infeasible warm best point is final (no cold search for another) */
} Work;

typedef struct {
    double Tlow, dTlow, Ttop, dTtop, Tplat, dTplat, tau, dtau, sag, Vtop, Vplat, dVplat;
} CableEval;

typedef struct {
    int ok;
    double margin;
    int limiting, limit;
    double g[N_LIMITS], s[N_LIMITS]; /* margins and their slopes d/dlambda */
} Eval;

typedef struct {
    Chain chain[NC];
    double lam, mu, H[NC], dmu, dH[NC];
    int solved;
} Snapshot;

/* save and restore are on every continuation step: inline, as they were in one file. */
static inline void save(const Work *W, Snapshot *s) {
    memcpy(s->chain, W->chain, sizeof s->chain);
    s->lam = W->lam;
    s->mu = W->mu;
    s->dmu = W->dmu;
    memcpy(s->H, W->H, sizeof s->H);
    memcpy(s->dH, W->dH, sizeof s->dH);
    s->solved = W->solved;
}

static inline void restore(Work *W, const Snapshot *s) {
    memcpy(W->chain, s->chain, sizeof s->chain);
    W->lam = s->lam;
    W->mu = s->mu;
    W->dmu = s->dmu;
    memcpy(W->H, s->H, sizeof W->H);
    memcpy(W->dH, s->dH, sizeof W->dH);
    W->solved = s->solved;
}

/* The layers' functions used by the layers above: hidden, also where an importer compiles the
 * FMU's sources without -fvisibility=hidden (as static functions were in one file), so no
 * other library can interpose them. */
#if defined(__GNUC__)
#pragma GCC visibility push(hidden)
#endif

/* statics_chain.c: one chain */
void chain_residual(const Chain *c, double H, double V0, double l, double F[2], double J[2][2],
                    double G[2]);
int chain_solve(Chain *c, double H);

/* statics_equilibrium.c: the platform at one lambda */
int state_usable(const cs_state *s, int n_nodes, const cs_warm *w);
void load_start(Work *W, const cs_state *s);
void store_state(const Work *W, cs_state *s);
int setup(Work *W, const cs_robot *r, const double P[3], const double F[3]);
int solve_mu(Work *W, double lam);
int newton_full(Work *W, double lam, int max_it, int max_bt);

/* statics_family.c: along the family in lambda */
void slopes(Work *W);
int solve_at(Work *W, double lam, int allow_cold);
void walk(const Work *W, int i, double H, double dH, CableEval *e);
void margins(const Work *W, Eval *e);
int evaluate(Work *W, double lam, Eval *e, int allow_cold);

/* statics_interval.c: the feasible interval */
int search_best(Work *W, const cs_warm *w, Eval *e, Snapshot *snap, int *cold);
int find_interval(Work *W, cs_warm *w, cs_interval *out);

#if defined(__GNUC__)
#pragma GCC visibility pop
#endif

#endif
