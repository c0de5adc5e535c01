/* Statics, the interval: the most robust point of the family and the ends of the feasible
 * interval; see statics_internal.h. */
#include "statics_internal.h"

#include <math.h>

#define SCAN_POINTS 121   /* cold search of the best point over [-4, 4] force scales */

/* The largest smallest margin of the linear model min_j (g_j + s_j delta) over delta in
 * [dlo, dhi] (dlo <= 0 <= dhi, may be infinite; trust bounds an unbounded step): the walk from
 * delta = 0 uphill along the active line to the next crossing, until the slope changes sign. */
static double model_best(const Eval *e, double dlo, double dhi, double trust) {
    int j = 0;
    for (int k = 1; k < N_LIMITS; k++)
        if (e->g[k] < e->g[j]) j = k;
    const double tie = 1e-12 * (fabs(e->g[j]) + 1.0);
    double smin = INFINITY, smax = -INFINITY; /* slopes of the lines active at delta = 0 */
    for (int k = 0; k < N_LIMITS; k++)
        if (e->g[k] <= e->g[j] + tie) {
            if (e->s[k] < smin) smin = e->s[k];
            if (e->s[k] > smax) smax = e->s[k];
        }
    const double dir = smin > 0.0 ? 1.0 : (smax < 0.0 ? -1.0 : 0.0);
    if (dir == 0.0) return 0.0; /* a kink (or a flat top) at delta = 0 */
    const double bound = dir > 0 ? dhi : -dlo;
    /* in the direction dir, with t = dir * delta >= 0, line k is g_k + (dir s_k) t; the
     * active line is the one that rises slowest */
    for (int k = 0; k < N_LIMITS; k++)
        if (e->g[k] <= e->g[j] + tie && dir * e->s[k] < dir * e->s[j]) j = k;
    double t = 0.0;
    for (int step = 0; step < N_LIMITS + 1; step++) {
        const double vj = e->g[j] + e->s[j] * dir * t, sj = dir * e->s[j];
        if (!(sj > 0.0)) break;
        double tn = INFINITY;
        int kn = -1;
        for (int k = 0; k < N_LIMITS; k++) {
            const double sk = dir * e->s[k];
            if (!(sk < sj)) continue;
            const double vk = e->g[k] + e->s[k] * dir * t;
            const double tk = t + (vk - vj) / (sj - sk);
            if (tk < tn || (tk == tn && kn >= 0 && sk < dir * e->s[kn])) {
                tn = tk;
                kn = k;
            }
        }
        if (kn < 0 || !isfinite(tn)) { /* uphill without end */
            t = isfinite(bound) ? bound : t + trust;
            break;
        }
        if (tn < t) tn = t;
        if (tn >= bound) {
            t = bound;
            break;
        }
        t = tn;
        j = kn;
    }
    if (t > bound) t = bound;
    return dir * t;
}

/* Linear-model step towards where the smallest margin is eps, on the side dir (-1: the lower
 * end): from inside (margin >= eps) the nearest root of the model's smallest margin; from
 * outside, the largest correction of the violated lines back inwards. NaN if the model has
 * none. */
static double model_end(const Eval *e, double eps, double dir) {
    double best = NAN;
    if (e->margin >= eps) {
        for (int k = 0; k < N_LIMITS; k++) {
            const double sk = dir * e->s[k];
            if (!(sk < 0.0)) continue; /* only lines falling towards dir bound that side */
            const double t = (e->g[k] - eps) / -sk;
            if (isnan(best) || t < best) best = t;
        }
    } else {
        for (int k = 0; k < N_LIMITS; k++) {
            if (!(e->g[k] < eps)) continue;
            const double sk = dir * e->s[k];
            if (!(sk < 0.0)) return NAN; /* a violated line that does not recover inwards */
            const double t = (e->g[k] - eps) / -sk; /* negative: move back */
            if (isnan(best) || t < best) best = t;
        }
    }
    return isnan(best) ? NAN : dir * best;
}

/* Refines the best point from the solved state (lam, e) within the bracket [a, b]; each trial
 * by continuation from the best point so far. W is left at the result. */
static void refine_best(Work *W, double a, double b, double trust, Eval *e, Snapshot *snap) {
    double lam = W->lam;
    const double tol = 1e-12 * W->scale;
    save(W, snap);
    for (int it = 0; it < 60 && b - a > tol; it++) {
        /* the bracket from the active slopes at lam (the margin is concave here in practice) */
        double smin = INFINITY, smax = -INFINITY;
        const double tie = 1e-12 * (fabs(e->margin) + 1.0);
        for (int k = 0; k < N_LIMITS; k++)
            if (e->g[k] <= e->margin + tie) {
                if (e->s[k] < smin) smin = e->s[k];
                if (e->s[k] > smax) smax = e->s[k];
            }
        if (smin > 0.0 && lam > a) a = lam;
        if (smax < 0.0 && lam < b) b = lam;
        const double delta = model_best(e, a - lam, b - lam, trust);
        if (fabs(delta) <= tol) break;
        double next = lam + delta;
        if (!(next > a && next < b) && isfinite(a) && isfinite(b)) next = 0.5 * (a + b);
        if (!isfinite(next) || next == lam) break;
        Eval en;
        const int bad = evaluate(W, next, &en, 0);
        if (bad || en.margin < e->margin) { /* no better: the maximum is not beyond next */
            if (next > lam) b = next; else a = next;
            restore(W, snap);
            continue;
        }
        lam = next;
        *e = en;
        save(W, snap);
    }
    restore(W, snap);
}

/* One end (dir -1: lower, +1: upper): the lambda where the smallest margin is eps (accepted
 * within [eps/2, 3 eps/2]) on the branch through the best point (state in best, margins eb).
 * start: the previous end's state (NULL: from the linear model at the best point). Each trial
 * continues from the last solved one, else from the inside end of the bracket. Returns the end,
 * its margin and its state in *at (W is left anywhere). */
static double find_end(Work *W, const Snapshot *best, const Eval *eb, double eps, double dir,
                       const cs_state *start, double trust, double *margin_out, Snapshot *at) {
    Snapshot in = *best;
    Eval e_in = *eb, e;
    double in_lam = best->lam, out = NAN, lam = NAN;
    restore(W, best);
    int have = 0; /* e holds the margins of the state in W */
    if (start && dir * (start->lam - best->lam) > 0.0) { /* the previous end, to this pose */
        load_start(W, start);
        W->evaluations++;
        if (!newton_full(W, start->lam, 15, 30)) {
            slopes(W);
            margins(W, &e);
            have = 1;
        } else {
            restore(W, best);
        }
    }
    if (!have) { /* step from the best point */
        e = e_in;
        have = 1;
    }
    for (int it = 0; it < 100; it++) {
        if (have) { /* classify the solved point and step from it */
            lam = W->lam;
            if (!(dir * (lam - in_lam) >= 0.0) ||
                (isfinite(out) && !(dir * (out - lam) > 0.0))) {
                restore(W, &in); /* outside the bracket (another side): from the inside end */
                e = e_in;
                lam = in_lam;
            } else if (e.margin >= 0.5 * eps && e.margin <= 1.5 * eps) {
                *margin_out = e.margin;
                save(W, at);
                return lam;
            } else if (e.margin > eps) {
                in_lam = lam;
                e_in = e;
                save(W, &in);
            } else {
                out = lam;
            }
            const double d = model_end(&e, eps, dir);
            lam = isfinite(d) ? lam + d : NAN;
        }
        if (isfinite(out) && !(fabs(out - in_lam) > 1e-15 * (fabs(in_lam) + W->scale))) break;
        /* keep the trial inside the bracket (in, out); grow outwards while out is unknown */
        if (isfinite(out)) {
            if (!(dir * (lam - in_lam) > 0.0 && dir * (out - lam) > 0.0)) lam = 0.5 * (in_lam + out);
        } else if (!(dir * (lam - in_lam) > 0.0)) {
            lam = in_lam + dir * trust;
            trust *= 2.0;
        }
        if (evaluate(W, lam, &e, 0)) { /* not from here: retry from the inside end */
            restore(W, &in);
            if (evaluate(W, lam, &e, 0)) {
                out = lam;
                restore(W, &in);
                have = 0;
                lam = NAN;
                continue;
            }
        }
        have = 1;
    }
    restore(W, &in);
    save(W, at);
    *margin_out = e_in.margin;
    return in_lam;
}

/* The most robust point. Warm: the local maximum the path is on, refined from the previous
 * best point (also when it is infeasible there: the least violating point). Cold: the best
 * sample of a scan over [-4, 4] force scales in SCAN_POINTS steps, swept by continuation from a
 * taut point near lambda = 0 outwards on both sides until the chains go slack, then refined. */
int search_best(Work *W, const cs_warm *w, Eval *e, Snapshot *snap, int *cold) {
    const double span = 4.0 * W->scale, step = 2.0 * span / (SCAN_POINTS - 1);
    if (w && w->has_interval && state_usable(&w->best_state, W->r->n_nodes, w) &&
        isfinite(w->best)) {
        const double width = isfinite(w->hi - w->lo) ? w->hi - w->lo : 0.0;
        const double trust = fmax(width, 0.05 * W->scale);
        load_start(W, &w->best_state);
        if (!evaluate(W, w->best, e, 0)) {
            refine_best(W, -INFINITY, INFINITY, trust, e, snap);
            *cold = 0;
            if (e->margin >= 0.0 || W->local) return 0;
            /* infeasible here: another local maximum may not be (a cold search decides) */
            Snapshot local = *snap;
            const Eval e_local = *e;
            int cold_too = 1;
            if (!search_best(W, NULL, e, snap, &cold_too) && e->margin > e_local.margin) {
                *cold = 1;
                return 0;
            }
            *e = e_local;
            *snap = local;
            restore(W, snap);
            return 0;
        }
        if (W->local) return CS_NO_TAUT; /* no taut state on the warm branch: no scan either */
    }
    *cold = 1;
    W->solved = W->has_start = 0;
    for (int i = 0; i < NC; i++) W->chain[i].l = W->chain[i].Hs = 0.0; /* cold guesses */
    /* a taut start: 0, +step, -step, +2 step, ... then further out geometrically */
    int found = 0;
    for (int n = 0; n < SCAN_POINTS && !found; n++)
        found = !evaluate(W, (n % 2 ? 1.0 : -1.0) * ((n + 1) / 2) * step, e, 1);
    for (double far = 2.0 * span; !found && far < 1e4 * span; far *= 2.0)
        for (int side = -1; side <= 1 && !found; side += 2) found = !evaluate(W, side * far, e, 1);
    if (!found) return CS_NO_TAUT;
    Snapshot start;
    save(W, &start);
    save(W, snap);
    double best = e->margin;
    const Eval e0 = *e;
    Eval en;
    for (int side = -1; side <= 1; side += 2) { /* the sweep, on the scan's grid */
        restore(W, &start);
        const double first = floor(start.lam / step) + (side > 0 ? 1.0 : 0.0);
        for (double k = first; fabs(k * step) <= span + 0.5 * step; k += side) {
            if (k * step == start.lam) continue;
            if (evaluate(W, k * step, &en, 0)) break; /* slack (or a fold) from here on */
            if (en.margin > best) {
                best = en.margin;
                *e = en;
                save(W, snap);
            }
        }
    }
    if (best == e0.margin) *e = e0;
    restore(W, snap);
    refine_best(W, -INFINITY, INFINITY, step, e, snap);
    return 0;
}

int find_interval(Work *W, cs_warm *w, cs_interval *out) {
    memset(out, 0, sizeof *out);
    out->lo = out->best = out->hi = NAN;
    out->limiting = -1;
    W->evaluations = 0;
    Eval e;
    Snapshot best, at_lo, at_hi;
    int cold = 0;
    const int status = search_best(W, w, &e, &best, &cold);
    out->cold = cold;
    if (status) {
        out->status = status;
        out->evaluations = W->evaluations;
        out->margin = -INFINITY;
        return status;
    }
    out->best = W->lam + 0.0; /* not -0 */
    out->margin = e.margin;
    out->limiting = e.limiting;
    out->limit = e.limit;
    if (!(e.margin >= 0.0)) {
        out->status = CS_INFEASIBLE;
        out->evaluations = W->evaluations;
        return CS_INFEASIBLE;
    }
    const double eps = 1e-9 * W->scale;
    if (e.margin <= 1.5 * eps) { /* a single point */
        out->lo = out->hi = out->best;
        out->margin_lo = out->margin_hi = e.margin;
        at_lo = at_hi = best;
    } else {
        const int warm = w && w->has_interval && !cold;
        const double trust = fmax(0.05 * W->scale, warm ? w->hi - w->lo : 0.0);
        const cs_state *s_lo = warm && state_usable(&w->lo_state, W->r->n_nodes, w)
                                   ? &w->lo_state : NULL;
        const cs_state *s_hi = warm && state_usable(&w->hi_state, W->r->n_nodes, w)
                                   ? &w->hi_state : NULL;
        out->lo = find_end(W, &best, &e, eps, -1.0, s_lo, trust, &out->margin_lo, &at_lo);
        out->hi = find_end(W, &best, &e, eps, 1.0, s_hi, trust, &out->margin_hi, &at_hi);
    }
    out->status = CS_OK;
    out->evaluations = W->evaluations;
    if (w) {
        w->lo = out->lo;
        w->best = out->best;
        w->hi = out->hi;
        w->has_interval = 1;
        w->n_nodes = W->r->n_nodes;
        restore(W, &at_lo);
        store_state(W, &w->lo_state);
        restore(W, &at_hi);
        store_state(W, &w->hi_state);
        restore(W, &best);
        store_state(W, &w->best_state);
        w->prev_best.valid = 0; /* no trend across a search */
    }
    restore(W, &best); /* leave the state at the best point */
    return CS_OK;
}
