/* Statics, the results and the API of statics.h (the cs_* functions). */
#include "statics_internal.h"

#include <math.h>
#include <stdio.h>

static const char *const LIMIT_NAMES[] = {
    "no equilibrium with taut cables", "tension below cable.T_min", "tension above cable.T_max",
    "holding torque above motor.tau_max", "holding torque below motor.tau_min"};

static const char *const STATUS_NAMES[] = {
    "ok", "invalid robot data", "non-finite input", "outside the horizontal hull of the pulleys",
    "not below every pulley (or straight under one)", "no equilibrium with taut cables",
    "no equilibrium within the tension and torque limits", "a solver did not converge"};

/* ------------------------------------------------------------------ results */

static void keep_warm(const Work *W, cs_warm *w) {
    if (!w) return;
    w->evaluations += W->evaluations;
    if (!W->solved) return;
    if (w->n_nodes != W->r->n_nodes) {
        w->lo_state.valid = w->best_state.valid = w->hi_state.valid = w->has_interval = 0;
        w->prev_best.valid = 0;
        w->n_nodes = W->r->n_nodes;
    }
    store_state(W, &w->cur);
}

/* The warm state nearest to lam (the one most likely on the same branch). */
static const cs_state *nearest_state(const cs_warm *w, int n_nodes, double lam) {
    if (!w) return NULL;
    const cs_state *cand[4] = {&w->cur, &w->best_state, &w->lo_state, &w->hi_state};
    const cs_state *best = NULL;
    for (int k = 0; k < 4; k++) {
        if (k > 0 && !w->has_interval) break;
        if (!state_usable(cand[k], n_nodes, w)) continue;
        if (!best || fabs(cand[k]->lam - lam) < fabs(best->lam - lam)) best = cand[k];
    }
    return best;
}

static void fill(const Work *W, cs_solution *out) {
    const cs_robot *r = W->r;
    memset(out, 0, sizeof *out);
    out->status = CS_OK;
    out->lam = W->lam;
    out->mu = W->mu;
    out->dmu = W->dmu;
    memcpy(out->P, W->P, sizeof out->P);
    memcpy(out->F, W->F, sizeof out->F);
    double margin = INFINITY, force[3] = {W->F[0], W->F[1], W->F[2] - r->m * r->g};
    out->limiting = -1;
    out->limit = CS_LIMIT_NONE;
    for (int i = 0; i < NC; i++) {
        const Chain *c = &W->chain[i];
        const double H = W->H[i], dH = W->dH[i];
        CableEval ce;
        walk(W, i, H, dH, &ce);
        out->uh[i][0] = W->uh[i][0];
        out->uh[i][1] = W->uh[i][1];
        out->D[i] = c->D;
        out->Z[i] = c->Z;
        out->H[i] = H;
        out->V0[i] = c->V0;
        out->l[i] = c->l;
        out->L0[i] = (c->N + 1) * c->l;
        out->dL0[i] = (c->N + 1) * c->dl * dH;
        out->T_platform[i] = ce.Tplat;
        out->T_pulley[i] = ce.Ttop;
        out->T_low[i] = ce.Tlow;
        out->null_direction[i] = ce.dTplat;
        out->dT_pulley[i] = ce.dTtop;
        out->weight[i] = c->wl * out->L0[i];
        out->sag[i] = ce.sag;
        out->tau_hold[i] = ce.tau;
        for (int k = 0; k < 2; k++) {
            out->u_platform[i][k] = H * W->uh[i][k] / ce.Tplat;
            out->u_pulley[i][k] = -H * W->uh[i][k] / ce.Ttop;
            force[k] += H * W->uh[i][k];
        }
        out->u_platform[i][2] = ce.Vplat / ce.Tplat;
        out->u_pulley[i][2] = -ce.Vtop / ce.Ttop;
        force[2] += ce.Vplat;
        const double g[4] = {ce.Tlow - r->T_min, r->T_max - ce.Ttop,
                             (r->tau_max[i] - ce.tau) / r->rwn[i],
                             (ce.tau - r->tau_min[i]) / r->rwn[i]};
        for (int n = 0; n < 4; n++)
            if (g[n] < margin) {
                margin = g[n];
                out->limiting = i;
                out->limit = n + 1;
            }
    }
    out->margin = margin;
    out->feasible = margin >= 0.0;
    out->residual = fmax(fabs(force[0]), fmax(fabs(force[1]), fabs(force[2])));
}

static void fail(cs_solution *out, int status, const double P[3], const double F[3], double lam) {
    memset(out, 0, sizeof *out);
    out->status = status;
    out->limiting = -1;
    out->lam = lam;
    out->mu = out->margin = NAN;
    for (int k = 0; k < 3; k++) {
        out->P[k] = P ? P[k] : NAN;
        out->F[k] = F ? F[k] : NAN;
    }
}

/* ------------------------------------------------------------------ API */

int cs_abi_version(void) { return CS_ABI_VERSION; }

size_t cs_sizeof(int which) {
    switch (which) {
    case 0: return sizeof(cs_robot);
    case 1: return sizeof(cs_warm);
    case 2: return sizeof(cs_solution);
    case 3: return sizeof(cs_interval);
    default: return 0;
    }
}

const char *cs_status_name(int status) {
    if (status < 0 || status >= (int)(sizeof STATUS_NAMES / sizeof *STATUS_NAMES))
        return "unknown status";
    return STATUS_NAMES[status];
}

const char *cs_limit_name(int limit) {
    if (limit < 0 || limit >= (int)(sizeof LIMIT_NAMES / sizeof *LIMIT_NAMES))
        return "unknown limit";
    return LIMIT_NAMES[limit];
}

int cs_check_robot(const cs_robot *r, char *msg, size_t n) {
    char local[8];
    if (!msg || n == 0) {
        msg = local;
        n = sizeof local;
    }
    msg[0] = '\0';
    if (!r) {
        snprintf(msg, n, "no robot data");
        return CS_BAD_ROBOT;
    }
    if (r->n_nodes < 0 || r->n_nodes > CS_MAX_NODES) {
        snprintf(msg, n, "n_nodes = %d is outside 0..%d", r->n_nodes, CS_MAX_NODES);
        return CS_BAD_ROBOT;
    }
    const struct { const char *name; double value; int positive; } scalars[] = {
        {"platform mass m", r->m, 1}, {"gravity g", r->g, 0}, {"EA", r->EA, 1},
        {"cable density rho", r->rho, 0}, {"T_min", r->T_min, 0}, {"T_max", r->T_max, 0}};
    for (size_t k = 0; k < sizeof scalars / sizeof *scalars; k++) {
        const double v = scalars[k].value;
        if (!isfinite(v) || (scalars[k].positive ? !(v > 0.0) : !(v >= 0.0))) {
            snprintf(msg, n, "%s = %g must be finite and %s", scalars[k].name, v,
                     scalars[k].positive ? "positive" : "non-negative");
            return CS_BAD_ROBOT;
        }
    }
    if (!(r->T_min < r->T_max)) {
        snprintf(msg, n, "T_min = %g must be below T_max = %g", r->T_min, r->T_max);
        return CS_BAD_ROBOT;
    }
    for (int i = 0; i < NC; i++) {
        for (int k = 0; k < 3; k++)
            if (!isfinite(r->pulley[i][k])) {
                snprintf(msg, n, "pulley %d coordinate %d = %g is not finite", i + 1, k + 1,
                         r->pulley[i][k]);
                return CS_BAD_ROBOT;
            }
        if (!isfinite(r->rwn[i]) || !(r->rwn[i] > 0.0)) {
            snprintf(msg, n, "r_w / n of motor %d = %g must be finite and positive", i + 1,
                     r->rwn[i]);
            return CS_BAD_ROBOT;
        }
        if (!isfinite(r->tau_min[i]) || !isfinite(r->tau_max[i]) ||
            !(r->tau_min[i] < r->tau_max[i])) {
            snprintf(msg, n, "motor %d: tau_min = %g must be below tau_max = %g (both finite)",
                     i + 1, r->tau_min[i], r->tau_max[i]);
            return CS_BAD_ROBOT;
        }
    }
    return CS_OK;
}

void cs_warm_reset(cs_warm *w) {
    if (w) memset(w, 0, sizeof *w);
}

static const double ZERO3[3] = {0.0, 0.0, 0.0};

int cs_solve(const cs_robot *r, const double P[3], const double F[3], double lam, cs_warm *w,
             cs_solution *out) {
    if (!out) return CS_BAD_INPUT;
    if (!F) F = ZERO3;
    if (!r || cs_check_robot(r, NULL, 0)) {
        fail(out, CS_BAD_ROBOT, P, F, lam);
        return CS_BAD_ROBOT;
    }
    if (!P) {
        fail(out, CS_BAD_INPUT, P, F, lam);
        return CS_BAD_INPUT;
    }
    Work W;
    int status = setup(&W, r, P, F);
    if (!status && !isfinite(lam)) status = CS_BAD_INPUT;
    if (!status) {
        const cs_state *start = nearest_state(w, r->n_nodes, lam);
        if (start) load_start(&W, start);
        if (solve_at(&W, lam, 1)) status = CS_NO_TAUT;
    }
    if (status) {
        fail(out, status, P, F, lam);
        if (w) w->evaluations += W.evaluations;
        return status;
    }
    fill(&W, out);
    keep_warm(&W, w);
    return CS_OK;
}

static int find_interval_api(const cs_robot *r, const double P[3], const double F[3],
                             cs_warm *w, cs_interval *out, int local);

int cs_find_interval(const cs_robot *r, const double P[3], const double F[3], cs_warm *w,
                     cs_interval *out) {
    return find_interval_api(r, P, F, w, out, 0);
}

int cs_find_interval_local(const cs_robot *r, const double P[3], const double F[3], cs_warm *w,
                           cs_interval *out) {
    return find_interval_api(r, P, F, w, out, 1);
}

static int find_interval_api(const cs_robot *r, const double P[3], const double F[3],
                             cs_warm *w, cs_interval *out, int local) {
    if (!out) return CS_BAD_INPUT;
    memset(out, 0, sizeof *out);
    out->lo = out->best = out->hi = out->margin = NAN;
    out->limiting = -1;
    if (!r || cs_check_robot(r, NULL, 0)) return out->status = CS_BAD_ROBOT;
    if (!P) return out->status = CS_BAD_INPUT;
    Work W;
    const int status = setup(&W, r, P, F ? F : ZERO3);
    if (status) return out->status = status;
    W.local = local;
    find_interval(&W, w, out);
    keep_warm(&W, w);
    if (out->status != CS_OK && w) w->has_interval = 0;
    return out->status;
}

int cs_solve_best(const cs_robot *r, const double P[3], const double F[3], cs_warm *w,
                  cs_interval *iv, cs_solution *out) {
    if (!out) return CS_BAD_INPUT;
    cs_interval local;
    if (!iv) iv = &local;
    memset(iv, 0, sizeof *iv);
    iv->lo = iv->best = iv->hi = iv->margin = NAN;
    iv->limiting = -1;
    if (!F) F = ZERO3;
    if (!r || cs_check_robot(r, NULL, 0)) {
        fail(out, CS_BAD_ROBOT, P, F, NAN);
        return iv->status = CS_BAD_ROBOT;
    }
    if (!P) {
        fail(out, CS_BAD_INPUT, P, F, NAN);
        return iv->status = CS_BAD_INPUT;
    }
    Work W;
    int status = setup(&W, r, P, F);
    if (status) {
        fail(out, status, P, F, NAN);
        return iv->status = status;
    }
    status = find_interval(&W, w, iv);
    if (status != CS_OK && status != CS_INFEASIBLE) {
        fail(out, status, P, F, iv->best);
        if (w) {
            w->has_interval = 0;
            w->evaluations += W.evaluations;
        }
        return status;
    }
    /* the state is at the best point (also when infeasible: the least violating one) */
    fill(&W, out);
    keep_warm(&W, w);
    if (status == CS_INFEASIBLE && w) w->has_interval = 0;
    return status;
}

int cs_node_positions(const cs_robot *r, const cs_solution *s, int cable, double *xyz) {
    if (!r || !s || !xyz || cable < 0 || cable >= NC || s->status != CS_OK) return CS_BAD_INPUT;
    const int N = r->n_nodes;
    if (N < 0 || N > CS_MAX_NODES || !(r->EA > 0.0)) return CS_BAD_INPUT;
    const double H = s->H[cable], l = s->l[cable];
    const double w = (N > 0 ? r->rho * r->g : 0.0) * l;
    double pos[3] = {s->P[0], s->P[1], s->P[2]};
    for (int seg = 0; seg < N; seg++) { /* walk from the platform up to node 1 */
        const double V = s->V0[cable] + seg * w, T = sqrt(H * H + V * V);
        const double stretched = l * (1.0 + T / r->EA);
        pos[0] += stretched * H / T * s->uh[cable][0];
        pos[1] += stretched * H / T * s->uh[cable][1];
        pos[2] += stretched * V / T;
        for (int k = 0; k < 3; k++) xyz[3 * (N - 1 - seg) + k] = pos[k];
    }
    return CS_OK;
}

int cs_rates(const cs_robot *r, const double P[3], const double V[3], const double A[3],
             const double F[3], const double Fdot[3], const double Fddot[3], double lam,
             double dt, cs_warm *w, cs_solution *out, double L0_dot[CS_CABLES],
             double L0_ddot[CS_CABLES]) {
    if (!out) return CS_BAD_INPUT;
    if (!r || !P || !V || !L0_dot || !L0_ddot || !(dt > 0.0) || !isfinite(dt)) {
        fail(out, r ? CS_BAD_INPUT : CS_BAD_ROBOT, P, F, lam);
        return out->status;
    }
    if (!A) A = ZERO3;
    if (!F) F = ZERO3;
    if (!Fdot) Fdot = ZERO3;
    if (!Fddot) Fddot = ZERO3;
    for (int k = 0; k < 3; k++)
        if (!isfinite(V[k]) || !isfinite(A[k]) || !isfinite(Fdot[k]) || !isfinite(Fddot[k])) {
            fail(out, CS_BAD_INPUT, P, F, lam);
            return CS_BAD_INPUT;
        }
    cs_warm local;
    if (!w) {
        cs_warm_reset(&local);
        w = &local;
    }
    const int best = isnan(lam);
    /* with the most robust point, an empty interval gives the least violating point */
    const int centre_status =
        best ? cs_solve_best(r, P, F, w, NULL, out) : cs_solve(r, P, F, lam, w, out);
    if (centre_status && !(best && centre_status == CS_INFEASIBLE)) return centre_status;
    int status;
    const cs_warm centre = *w;
    double L0[2][CS_CABLES];
    for (int side = 0; side < 2; side++) {
        const double t = side ? dt : -dt;
        double Pt[3], Ft[3];
        for (int k = 0; k < 3; k++) {
            Pt[k] = P[k] + V[k] * t + 0.5 * A[k] * t * t;
            Ft[k] = F[k] + Fdot[k] * t + 0.5 * Fddot[k] * t * t;
        }
        cs_solution s;
        *w = centre;
        status = best ? cs_solve_best(r, Pt, Ft, w, NULL, &s) : cs_solve(r, Pt, Ft, lam, w, &s);
        if (status && !(best && status == CS_INFEASIBLE)) {
            *w = centre;
            out->status = status;
            return status;
        }
        memcpy(L0[side], s.L0, sizeof L0[side]);
    }
    const long evaluations = w->evaluations;
    *w = centre;
    w->evaluations = evaluations;
    for (int i = 0; i < NC; i++) {
        L0_dot[i] = (L0[1][i] - L0[0][i]) / (2.0 * dt);
        L0_ddot[i] = (L0[1][i] - 2.0 * out->L0[i] + L0[0][i]) / (dt * dt);
    }
    return centre_status;
}

/* cs_regulate's fast path for one force, from a warm interval: the best point (as
 * find_interval), then the rate-limited step from lam; when that lands on the best point or
 * clearly inside the interval (margin >= 1.5 eps, where the clamp into [lo, hi] cannot act) the
 * ends are not needed: the warm ends stay the last ones (a later search starts from them) and
 * the solution is the best point's state or continued from it. 1 = done (out, *next, w), 0 =
 * take the full path (w untouched). */
static int regulate_fast(Work *W, cs_warm *w, double lam, double step, cs_interval *iv,
                         cs_solution *out, double *next) {
    if (!w->has_interval) return 0;
    memset(iv, 0, sizeof *iv);
    iv->lo = iv->hi = NAN;
    W->local = 1; /* an infeasible best point goes to the full path, which scans */
    /* the search starts from the best point's state extrapolated along the path from the last
     * two steps (off by O(h^2) instead of O(h): fewer Newton iterations) */
    cs_warm from = *w;
    const cs_state *a = &w->prev_best, *b = &w->best_state;
    if (state_usable(a, W->r->n_nodes, w) && state_usable(b, W->r->n_nodes, w)) {
        cs_state *x = &from.best_state;
        for (int i = 0; i < NC; i++) {
            x->V0[i] = 2.0 * b->V0[i] - a->V0[i];
            x->l[i] = 2.0 * b->l[i] - a->l[i];
        }
        x->mu = 2.0 * b->mu - a->mu;
        x->lam = 2.0 * b->lam - a->lam;
        if (state_usable(x, W->r->n_nodes, w)) from.best = x->lam;
        else from.best_state = *b;
    }
    Eval e;
    Snapshot best;
    int cold = 0;
    if (search_best(W, &from, &e, &best, &cold) || cold || !(e.margin >= 0.0)) return 0;
    const double at_best = W->lam + 0.0, eps = 1e-9 * W->scale;
    const double to = lam + fmin(fmax(at_best - lam, -step), step);
    if (to != at_best) {
        Eval en;
        if (!(e.margin >= 1.5 * eps) || evaluate(W, to, &en, 0) || !(en.margin >= 1.5 * eps))
            return 0;
    }
    iv->status = CS_OK;
    iv->best = at_best;
    iv->margin = e.margin;
    iv->limiting = e.limiting;
    iv->limit = e.limit;
    iv->evaluations = W->evaluations;
    Snapshot here;
    save(W, &here);
    restore(W, &best);
    w->prev_best = w->best_state;
    store_state(W, &w->best_state);
    w->best = at_best;
    restore(W, &here);
    fill(W, out);
    keep_warm(W, w);
    *next = to;
    return 1;
}

int cs_regulate(const cs_robot *r, const double P[3], const double *F, int n, double *lam,
                double step, int local, cs_warm *w, cs_interval *iv, cs_solution *out,
                int *used) {
    if (!lam || !w || !iv || !out || !used || !F || n < 1 || !isfinite(*lam) || !(step >= 0.0))
        return CS_BAD_INPUT;
    *used = -1;
    if (cs_check_robot(r, NULL, 0)) return CS_BAD_ROBOT;
    const cs_warm before = *w;
    int status = CS_BAD_INPUT;
    for (int k = 0; k < n; k++) {
        Work W;
        double next;
        if (!setup(&W, r, P, F + 3 * k) && regulate_fast(&W, w, *lam, step, iv, out, &next)) {
            *lam = next;
            *used = k;
            return CS_OK;
        }
        status = (local ? cs_find_interval_local : cs_find_interval)(r, P, F + 3 * k, w, iv);
        if (status == CS_OK) {
            const double next = fmin(fmax(*lam + fmin(fmax(iv->best - *lam, -step), step),
                                          iv->lo), iv->hi);
            status = cs_solve(r, P, F + 3 * k, next, w, out);
            if (status == CS_OK) {
                *lam = next;
                *used = k;
                return CS_OK;
            }
        }
        *w = before; /* the last feasible interval stays the warm start */
    }
    return status;
}
