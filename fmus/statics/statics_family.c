/* Statics along the family in lambda: continuation, the solve at a lambda and the limit
 * margins there; see statics_internal.h. */
#include "statics_internal.h"

#include <math.h>

/* Slopes d/dlambda along the family at the solved state (dmu from the vertical balance). */
void slopes(Work *W) {
    double num = 0.0, den = 0.0;
    for (int i = 0; i < NC; i++) {
        const Chain *c = &W->chain[i];
        const double a = c->dV0 - 0.5 * c->wl * c->dl;
        num += a * W->d[i];
        den += a * W->q[i];
    }
    W->dmu = fabs(den) > 0.0 && isfinite(num / den) ? -num / den : 0.0;
    for (int i = 0; i < NC; i++) W->dH[i] = W->d[i] + W->q[i] * W->dmu;
}

/* Continuation in lambda from the solved state to target: first-order predictor along the
 * family's tangent, newton_full as corrector, the step halved when the corrector fails or
 * lands far from the prediction (a jump to another branch), doubled after a success. W is
 * unchanged on failure. 0 = reached. */
static int continue_to(Work *W, double target) {
    if (!W->solved || !isfinite(target)) return 1;
    if (W->lam == target) return 0;
    Snapshot start;
    save(W, &start);
    double h = target - W->lam;
    for (int steps = 0; W->lam != target; steps++) {
        if (steps > 400 || !(fabs(h) > 1e-12 * W->scale)) {
            restore(W, &start);
            return 1;
        }
        double lam1 = W->lam + h;
        if ((h > 0.0 && lam1 >= target) || (h < 0.0 && lam1 <= target)) lam1 = target;
        Snapshot here;
        slopes(W);
        save(W, &here);
        const double dl = lam1 - W->lam;
        double L0p[NC];
        W->mu += W->dmu * dl;
        for (int i = 0; i < NC; i++) {
            Chain *c = &W->chain[i];
            const double dH = W->dH[i] * dl;
            const double V1 = c->V0 + c->dV0 * dH, l1 = c->l + c->dl * dH;
            if (l1 > 0.0 && isfinite(V1)) {
                c->V0 = V1;
                c->l = l1;
            }
            L0p[i] = c->l;
        }
        int ok = !newton_full(W, lam1, 8, 3); /* a good predictor needs no line search */
        for (int i = 0; ok && i < NC; i++)
            if (fabs(W->chain[i].l - L0p[i]) > 0.05 * here.chain[i].l) ok = 0;
        if (!ok) {
            restore(W, &here);
            h *= 0.5;
            continue;
        }
        h *= 2.0;
    }
    slopes(W);
    return 0;
}

/* The equilibrium at lambda: by continuation from the solved state, else from the start state
 * (Newton at the target, else at the start's lambda and continuation), else (allow_cold) the
 * nested solve. 0 = solved. */
int solve_at(Work *W, double lam, int allow_cold) {
    W->evaluations++;
    if (!isfinite(lam)) return 1;
    if (W->solved) {
        if (!continue_to(W, lam)) return 0;
    } else if (W->has_start) {
        if (!newton_full(W, lam, 15, 30)) {
            slopes(W);
            return 0;
        }
        if (W->start_lam != lam && !newton_full(W, W->start_lam, 15, 30) && !continue_to(W, lam))
            return 0;
    }
    if (!allow_cold) return 1;
    W->solved = W->has_start = 0;
    for (int i = 0; i < NC; i++) W->chain[i].l = W->chain[i].Hs = 0.0; /* cold guesses */
    if (solve_mu(W, lam)) return 1;
    slopes(W);
    return 0;
}

/* The walk along one solved cable: tensions, holding torque and sag, and with dH =
 * dH/dlambda the slopes of the tensions and the torque. */
void walk(const Work *W, int i, double H, double dH, CableEval *e) {
    const Chain *c = &W->chain[i];
    const int N = c->N;
    const double l = c->l, V0 = c->V0, dV0 = c->dV0 * dH, dl = c->dl * dH;
    const double w = c->wl * l, dw = c->wl * dl, iEA = 1.0 / c->EA;
    double Tlow = INFINITY, dTlow = 0.0, sumT = 0.0, dsumT = 0.0;
    double x = 0.0, z = 0.0, dz = 0.0, depth = 0.0, ddepth = 0.0, sag = 0.0;
    for (int s = 0; s <= N; s++) {
        const double V = V0 + s * w, dV = dV0 + s * dw;
        const double T = sqrt(H * H + V * V), dT = (H * dH + V * dV) / T;
        if (T < Tlow) {
            Tlow = T;
            dTlow = dT;
        }
        sumT += T + 0.5 * T * T * iEA;
        dsumT += (1.0 + T * iEA) * dT;
        if (s < N) { /* node s + 1 from the platform */
            const double str = l * (1.0 + T * iEA), dstr = dl * (1.0 + T * iEA) + l * dT * iEA;
            x += str * H / T;
            z += str * V / T;
            dz += dstr * V / T + str * (dV * T - V * dT) / (T * T);
            depth += z - c->Z;
            ddepth += dz;
            const double below = c->Z * x / c->D - z;
            if (below > sag) sag = below;
        }
    }
    depth -= 0.5 * c->Z; /* the platform's half node, 0.5 (P_z - A_z) */
    const double Vt = V0 + (N + 0.5) * w, dVt = dV0 + (N + 0.5) * dw;
    const double Vp = V0 - 0.5 * w, dVp = dV0 - 0.5 * dw;
    e->Tlow = Tlow;
    e->dTlow = dTlow;
    e->Vtop = Vt;
    e->Ttop = sqrt(H * H + Vt * Vt);
    e->dTtop = (H * dH + Vt * dVt) / e->Ttop;
    e->Vplat = Vp;
    e->dVplat = dVp;
    e->Tplat = sqrt(H * H + Vp * Vp);
    e->dTplat = (H * dH + Vp * dVp) / e->Tplat;
    /* the drum load at rest (model.c's rhs with zero velocities): the segment tensions and the
     * strain energy of the reeled material, less the weight of the node masses it lifts */
    const double beta = W->r->rwn[i] / (N + 1);
    e->tau = beta * (sumT - c->wl * depth);
    e->dtau = beta * (dsumT - c->wl * ddepth);
    e->sag = sag;
}

/* The 16 margins and their slopes at the solved state. */
void margins(const Work *W, Eval *e) {
    const cs_robot *r = W->r;
    double margin = INFINITY;
    e->limiting = -1;
    e->limit = CS_LIMIT_NONE;
    for (int i = 0; i < NC; i++) {
        CableEval ce;
        walk(W, i, W->H[i], W->dH[i], &ce);
        double *g = e->g + 4 * i, *s = e->s + 4 * i;
        g[0] = ce.Tlow - r->T_min;
        s[0] = ce.dTlow;
        g[1] = r->T_max - ce.Ttop;
        s[1] = -ce.dTtop;
        g[2] = (r->tau_max[i] - ce.tau) / r->rwn[i];
        s[2] = -ce.dtau / r->rwn[i];
        g[3] = (ce.tau - r->tau_min[i]) / r->rwn[i];
        s[3] = ce.dtau / r->rwn[i];
        for (int n = 0; n < 4; n++)
            if (g[n] < margin) {
                margin = g[n];
                e->limiting = i;
                e->limit = n + 1;
            }
    }
    e->ok = 1;
    e->margin = margin;
}

int evaluate(Work *W, double lam, Eval *e, int allow_cold) {
    e->ok = 0;
    e->margin = -INFINITY;
    e->limiting = -1;
    e->limit = CS_LIMIT_NONE;
    if (solve_at(W, lam, allow_cold)) return 1;
    margins(W, e);
    return 0;
}
