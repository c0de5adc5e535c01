/* Statics, the platform at one lambda: the pose's geometry, the null space, the nested solve
 * (solve_mu) and the coupled Newton (newton_full); see statics_internal.h. */
#include "statics_internal.h"

#include <math.h>

#define MIN_DISTANCE 1e-3 /* m: a pulley must be this far above and beside the platform */

/* Twice the signed area of (a, b, P) in the horizontal plane: > 0 with P left of a -> b. */
static double side(const double a[3], const double b[3], const double P[3]) {
    return (b[0] - a[0]) * (P[1] - a[1]) - (b[1] - a[1]) * (P[0] - a[0]);
}

/* P strictly inside the horizontal convex hull of the pulleys: no pulley pair leaves every
 * other pulley strictly on one side and P on the other side or on that edge. (Testing the
 * triangles of three pulleys strictly would refuse a point on a diagonal, the centre of a
 * rectangle among them.) */
static int inside_hull(const cs_robot *r, const double P[3]) {
    int edges = 0;
    for (int a = 0; a < NC; a++)
        for (int b = 0; b < NC; b++) {
            if (a == b) continue;
            int hull_edge = 1;
            for (int c = 0; c < NC && hull_edge; c++)
                if (c != a && c != b) hull_edge = side(r->pulley[a], r->pulley[b], r->pulley[c]) > 0;
            if (!hull_edge) continue;
            edges++;
            if (!(side(r->pulley[a], r->pulley[b], P) > 0)) return 0;
        }
    return edges >= 3; /* a degenerate hull (collinear pulleys) has no inside */
}

/* Massless null-space data: d (horizontal part of the null vector of the 3x4 structure matrix)
 * and q (horizontal part of the min-norm tension for a unit upward load, orthogonal to d). */
static int null_space(Work *W) {
    double e[NC][3];
    for (int i = 0; i < NC; i++) {
        double L = 0.0;
        for (int k = 0; k < 3; k++) {
            e[i][k] = W->r->pulley[i][k] - W->P[k];
            L += e[i][k] * e[i][k];
        }
        L = sqrt(L);
        for (int k = 0; k < 3; k++) e[i][k] /= L;
    }
    /* h_i = (-1)^i det(W without column i) */
    double h[NC], hn = 0.0;
    for (int i = 0; i < NC; i++) {
        int c[3], n = 0;
        for (int j = 0; j < NC; j++)
            if (j != i) c[n++] = j;
        const double det = e[c[0]][0] * (e[c[1]][1] * e[c[2]][2] - e[c[2]][1] * e[c[1]][2]) -
                           e[c[1]][0] * (e[c[0]][1] * e[c[2]][2] - e[c[2]][1] * e[c[0]][2]) +
                           e[c[2]][0] * (e[c[0]][1] * e[c[1]][2] - e[c[1]][1] * e[c[0]][2]);
        h[i] = (i % 2 ? -1.0 : 1.0) * det;
        hn += h[i] * h[i];
    }
    hn = sqrt(hn);
    /* min-norm T for f = (0,0,1): T = W^T (W W^T)^-1 f */
    double M[3][3] = {{0}}, inv[3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            for (int i = 0; i < NC; i++) M[a][b] += e[i][a] * e[i][b];
    const double det = M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) -
                       M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
                       M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
    if (!(fabs(det) > 0.0) || !(hn > 0.0)) return 1;
    inv[0] = (M[0][1] * M[1][2] - M[0][2] * M[1][1]) / det;
    inv[1] = (M[0][2] * M[1][0] - M[0][0] * M[1][2]) / det;
    inv[2] = (M[0][0] * M[1][1] - M[0][1] * M[1][0]) / det;
    double dn = 0.0, qn = 0.0;
    for (int i = 0; i < NC; i++) {
        const double cos_t = hypot(e[i][0], e[i][1]);
        const double Tq = e[i][0] * inv[0] + e[i][1] * inv[1] + e[i][2] * inv[2];
        W->d[i] = h[i] / hn * cos_t;
        W->q[i] = Tq * cos_t;
        dn += W->d[i] * W->d[i];
    }
    dn = sqrt(dn);
    if (W->d[0] < 0.0) dn = -dn; /* raising lambda raises cable 1 */
    for (int i = 0; i < NC; i++) W->d[i] /= dn;
    /* make q orthogonal to d (both stay in the null space of the horizontal balance) */
    double qd = 0.0;
    for (int i = 0; i < NC; i++) qd += W->q[i] * W->d[i];
    for (int i = 0; i < NC; i++) {
        W->q[i] -= qd * W->d[i];
        qn += W->q[i] * W->q[i];
    }
    qn = sqrt(qn);
    if (!(qn > 0.0) || !isfinite(qn) || !isfinite(dn)) return 1;
    for (int i = 0; i < NC; i++) W->q[i] /= qn;
    return 0;
}

/* Particular horizontal solution for the external horizontal force: min-norm Hp with
 * sum Hp_i uh_i = -F_h. */
static int horizontal_particular(Work *W) {
    double M[2][2] = {{0}};
    for (int i = 0; i < NC; i++)
        for (int a = 0; a < 2; a++)
            for (int b = 0; b < 2; b++) M[a][b] += W->uh[i][a] * W->uh[i][b];
    const double det = M[0][0] * M[1][1] - M[0][1] * M[1][0];
    if (!(fabs(det) > 0.0)) return 1;
    const double f0 = -W->F[0], f1 = -W->F[1];
    const double y0 = (M[1][1] * f0 - M[0][1] * f1) / det, y1 = (-M[1][0] * f0 + M[0][0] * f1) / det;
    for (int i = 0; i < NC; i++) W->Hp[i] = W->uh[i][0] * y0 + W->uh[i][1] * y1;
    return 0;
}

int cs_check_pose(const cs_robot *r, const double P[3], int *cable) {
    if (cable) *cable = -1;
    for (int k = 0; k < 3; k++)
        if (!isfinite(P[k])) return CS_BAD_INPUT;
    if (!inside_hull(r, P)) return CS_OUTSIDE_HULL;
    for (int i = 0; i < NC; i++) {
        const double D = hypot(r->pulley[i][0] - P[0], r->pulley[i][1] - P[1]);
        const double Z = r->pulley[i][2] - P[2];
        if (!(Z > MIN_DISTANCE) || !(D > MIN_DISTANCE)) {
            if (cable) *cable = i;
            return CS_NOT_BELOW;
        }
    }
    return CS_OK;
}

int state_usable(const cs_state *s, int n_nodes, const cs_warm *w) {
    if (!s || !s->valid || !w || w->n_nodes != n_nodes) return 0;
    if (!isfinite(s->mu) || !isfinite(s->lam)) return 0;
    for (int i = 0; i < NC; i++)
        if (!(s->l[i] > 0.0) || !isfinite(s->l[i]) || !isfinite(s->V0[i])) return 0;
    return 1;
}

/* Takes a warm state (of another pose, as a rule) as the start of the next solve. */
void load_start(Work *W, const cs_state *s) {
    for (int i = 0; i < NC; i++) {
        Chain *c = &W->chain[i];
        c->V0 = s->V0[i];
        c->l = s->l[i];
        c->dV0 = c->dl = c->Hs = 0.0;
    }
    W->mu = s->mu;
    W->start_lam = W->lam = s->lam;
    W->has_start = 1;
    W->solved = 0;
}

void store_state(const Work *W, cs_state *s) {
    for (int i = 0; i < NC; i++) {
        s->V0[i] = W->chain[i].V0;
        s->l[i] = W->chain[i].l;
    }
    s->mu = W->mu;
    s->lam = W->lam;
    s->valid = W->solved;
}

/* The geometry of a pose (no start). */
int setup(Work *W, const cs_robot *r, const double P[3], const double F[3]) {
    memset(W, 0, sizeof *W);
    W->r = r;
    const int status = cs_check_pose(r, P, NULL);
    if (status) return status;
    for (int k = 0; k < 3; k++) {
        if (!isfinite(F[k])) return CS_BAD_INPUT;
        W->P[k] = P[k];
        W->F[k] = F[k];
    }
    const double wl = r->n_nodes > 0 ? r->rho * r->g : 0.0;
    double scale = r->m * r->g + sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2]);
    for (int i = 0; i < NC; i++) {
        const double dx = r->pulley[i][0] - P[0], dy = r->pulley[i][1] - P[1];
        const double D = hypot(dx, dy), Z = r->pulley[i][2] - P[2];
        W->uh[i][0] = dx / D;
        W->uh[i][1] = dy / D;
        W->chain[i] = (Chain){D, Z, r->EA, wl, r->n_nodes, 0.0, 0.0, 0.0, 0.0, 0.0};
        scale += wl * hypot(D, Z);
    }
    W->scale = scale > 1.0 ? scale : 1.0;
    W->hmin = 1e-9 * (r->T_max > 0 ? r->T_max : 1.0);
    if (null_space(W) || horizontal_particular(W)) return CS_BAD_INPUT;
    return CS_OK;
}

static double H_of(const Work *W, int i, double lam, double mu) {
    return W->Hp[i] + lam * W->d[i] + mu * W->q[i];
}

/* Chains at (lambda, mu): *R = vertical force balance at the platform, *dR = dR/dmu.
 * Returns 0, or 1 + the cable that failed (its H too small or no closure). */
static int solve_chains(Work *W, double lam, double mu, double *R, double *dR) {
    double sum = W->F[2] - W->r->m * W->r->g, dsum = 0.0;
    for (int i = 0; i < NC; i++) {
        Chain *c = &W->chain[i];
        const double H = H_of(W, i, lam, mu);
        W->H[i] = H;
        if (!(H > W->hmin) || chain_solve(c, H)) return i + 1;
        sum += c->V0 - 0.5 * c->wl * c->l; /* the force at the platform end, half node included */
        dsum += (c->dV0 - 0.5 * c->wl * c->dl) * W->q[i];
    }
    *R = sum;
    *dR = dsum;
    return 0;
}

/* Cold: the vertical balance at lambda by a safeguarded Newton on mu (the bracket of taut
 * cables, bisection), each iterate one chain solve per cable. 0 = solved. */
int solve_mu(Work *W, double lam) {
    W->solved = 0;
    if (!isfinite(lam)) return 1;
    double lo = -INFINITY, hi = INFINITY;
    for (int i = 0; i < NC; i++) {
        const double base = W->Hp[i] + lam * W->d[i];
        if (fabs(W->q[i]) < 1e-14) {
            if (base <= W->hmin) return 1;
            continue;
        }
        const double bound = (W->hmin - base) / W->q[i];
        if (W->q[i] > 0 && bound > lo) lo = bound;
        if (W->q[i] < 0 && bound < hi) hi = bound;
    }
    if (!(lo < hi)) return 1;
    /* start: straight cables carrying half their weight at the platform (linear in mu) */
    double a0 = W->F[2] - W->r->m * W->r->g, b0 = 0.0;
    for (int i = 0; i < NC; i++) {
        const Chain *c = &W->chain[i];
        a0 += (W->Hp[i] + lam * W->d[i]) * c->Z / c->D - 0.5 * c->wl * hypot(c->D, c->Z);
        b0 += W->q[i] * c->Z / c->D;
    }
    double mu = b0 > 0.0 ? -a0 / b0 : 0.0;
    if (!(mu > lo && mu < hi)) {
        if (isfinite(lo) && isfinite(hi))
            mu = 0.5 * (lo + hi);
        else if (isfinite(lo))
            mu = lo + W->scale;
        else if (isfinite(hi))
            mu = hi - W->scale;
        else
            mu = 0.0;
    }
    const double tol = 1e-12 * W->scale;
    double a = lo, b = hi; /* R < 0 at or below a, R >= 0 at or above b (or the limits) */
    for (int it = 0; it < 200; it++) {
        double R = 0.0, dR = 0.0;
        const int bad = solve_chains(W, lam, mu, &R, &dR);
        if (bad) { /* a cable with q > 0 fails at small mu: too little force; q < 0: too much */
            if (W->q[bad - 1] > 0) a = mu; else b = mu;
        } else {
            if (fabs(R) <= tol) {
                W->lam = lam;
                W->mu = mu;
                W->solved = 1;
                return 0;
            }
            if (R < 0.0) a = mu; else b = mu;
        }
        double next = !bad && dR > 0.0 ? mu - R / dR : NAN; /* Newton, inside the bracket */
        if (!(next > a && next < b)) {
            if (isfinite(a) && isfinite(b))
                next = 0.5 * (a + b);
            else if (isfinite(a))
                next = mu + fmax(2.0 * (mu - a), W->scale);
            else if (isfinite(b))
                next = mu - fmax(2.0 * (b - mu), W->scale);
            else
                return 1;
        }
        if (isfinite(a) && isfinite(b) && !(b - a > 1e-15 * (fabs(a) + fabs(b) + W->scale)))
            return 1; /* the bracket collapsed on a failure (or a jump between chain branches) */
        if (!(next > a && next < b)) next = 0.5 * (a + b);
        if (!isfinite(next)) return 1;
        mu = next;
    }
    return 1;
}

/* Residuals of the coupled system at (lambda, mu, V0, l): chain closures F (J, G = dF/dH) and
 * the vertical balance R; *phi = the scaled squared norm. 1 if some H <= hmin or not finite. */
static int full_residual(const Work *W, double lam, double mu, const double V0[NC],
                         const double l[NC], double F[NC][2], double J[NC][2][2],
                         double G[NC][2], double *R, double *phi, double *err, double *errR) {
    double sum = W->F[2] - W->r->m * W->r->g, p = 0.0, e = 0.0;
    for (int i = 0; i < NC; i++) {
        const Chain *c = &W->chain[i];
        const double H = H_of(W, i, lam, mu);
        if (!(H > W->hmin) || !(l[i] > 0.0)) return 1;
        chain_residual(c, H, V0[i], l[i], F[i], J[i], G[i]);
        const double chord = hypot(c->D, c->Z);
        const double ei = hypot(F[i][0], F[i][1]) / chord;
        p += ei * ei;
        if (ei > e) e = ei;
        sum += V0[i] - 0.5 * c->wl * l[i];
    }
    *R = sum;
    *errR = fabs(sum) / W->scale;
    *err = e;
    *phi = p + *errR * *errR;
    return !isfinite(*phi);
}

/* Newton on the coupled unknowns (V0_i, l_i, mu) at lambda from the state in W (block
 * elimination: each chain's 2x2 system with two right-hand sides, then mu), backtracking on
 * the scaled residual, one polishing step after convergence. Unlike the nested solve it goes
 * through a fold of a chain's V0(H) (where a heavy chain hangs deeper than its segment length),
 * so a warm start follows the branch it is on. W changes only on success. 0 = converged. */
int newton_full(Work *W, double lam, int max_it, int max_bt) {
    const double tol = 1e-12;
    double mu = W->mu, V0[NC], l[NC];
    if (!isfinite(lam) || !isfinite(mu)) return 1;
    for (int i = 0; i < NC; i++) {
        V0[i] = W->chain[i].V0;
        l[i] = W->chain[i].l;
        if (!(l[i] > 0.0) || !isfinite(V0[i])) return 1;
    }
    double F[NC][2], J[NC][2][2], G[NC][2], R, phi, err, errR;
    if (full_residual(W, lam, mu, V0, l, F, J, G, &R, &phi, &err, &errR)) return 1;
    int polished = 0, done = 0;
    for (int it = 0; it <= max_it && !done; it++) {
        const int conv = err <= tol && errR <= tol;
        if (conv && (polished || (err <= 1e-15 && errR <= 1e-15))) {
            done = 1;
            break;
        }
        if (it == max_it) break;
        double y[NC][2], z[NC][2], num = R, den = 0.0;
        for (int i = 0; i < NC; i++) {
            const double det = J[i][0][0] * J[i][1][1] - J[i][0][1] * J[i][1][0];
            if (!(fabs(det) > 0.0) || !isfinite(det)) return 1;
            const double g0 = G[i][0] * W->q[i], g1 = G[i][1] * W->q[i];
            y[i][0] = -(J[i][1][1] * F[i][0] - J[i][0][1] * F[i][1]) / det;
            y[i][1] = -(-J[i][1][0] * F[i][0] + J[i][0][0] * F[i][1]) / det;
            z[i][0] = -(J[i][1][1] * g0 - J[i][0][1] * g1) / det;
            z[i][1] = -(-J[i][1][0] * g0 + J[i][0][0] * g1) / det;
            const double wl = W->chain[i].wl;
            num += y[i][0] - 0.5 * wl * y[i][1];
            den += z[i][0] - 0.5 * wl * z[i][1];
        }
        if (!(fabs(den) > 0.0) || !isfinite(num / den)) return 1;
        const double dmu = -num / den;
        if (conv) polished = 1;
        int moved = 0;
        double step = 1.0;
        for (int bt = 0; bt < max_bt && !moved; bt++, step *= 0.5) {
            double V1[NC], l1[NC], F1[NC][2], J1[NC][2][2], G1[NC][2], R1, phi1, err1, errR1;
            const double mu1 = mu + step * dmu;
            for (int i = 0; i < NC; i++) {
                V1[i] = V0[i] + step * (y[i][0] + z[i][0] * dmu);
                l1[i] = l[i] + step * (y[i][1] + z[i][1] * dmu);
            }
            if (!full_residual(W, lam, mu1, V1, l1, F1, J1, G1, &R1, &phi1, &err1, &errR1) &&
                phi1 < phi) {
                mu = mu1;
                memcpy(V0, V1, sizeof V0);
                memcpy(l, l1, sizeof l);
                memcpy(F, F1, sizeof F);
                memcpy(J, J1, sizeof J);
                memcpy(G, G1, sizeof G);
                R = R1;
                phi = phi1;
                err = err1;
                errR = errR1;
                moved = 1;
            }
            if (polished) break; /* no gain from polishing: keep the converged point */
        }
        if (!moved) {
            if (conv) done = 1;
            else return 1;
        }
    }
    if (!done) return 1;
    for (int i = 0; i < NC; i++) { /* accept: the state and d(V0, l)/dH of each chain */
        Chain *c = &W->chain[i];
        const double det = J[i][0][0] * J[i][1][1] - J[i][0][1] * J[i][1][0];
        if (!(fabs(det) > 0.0) || !isfinite(det)) return 1;
        c->V0 = V0[i];
        c->l = l[i];
        c->Hs = W->H[i] = H_of(W, i, lam, mu);
        c->dV0 = -(J[i][1][1] * G[i][0] - J[i][0][1] * G[i][1]) / det;
        c->dl = -(-J[i][1][0] * G[i][0] + J[i][0][0] * G[i][1]) / det;
    }
    W->mu = mu;
    W->lam = lam;
    W->solved = 1;
    return 0;
}
