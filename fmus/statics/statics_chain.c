/* Statics, one chain: a cable for a given horizontal tension H (see statics_internal.h). */
#include "statics_internal.h"

#include <math.h>

/* Closure residual F (end point minus pulley), its Jacobian J by (V0, l) and G = dF/dH. */
void chain_residual(const Chain *c, double H, double V0, double l, double F[2],
                    double J[2][2], double G[2]) {
    const double w = c->wl * l, iEA = 1.0 / c->EA;
    double f0 = -c->D, f1 = -c->Z, j00 = 0.0, j01 = 0.0, j10 = 0.0, j11 = 0.0, g0 = 0.0, g1 = 0.0;
    for (int s = 0; s <= c->N; s++) {
        const double V = V0 + s * w, T2 = H * H + V * V, T = sqrt(T2), iT = 1.0 / T;
        const double iT3 = iT / T2;
        const double dH_dV = -H * V * iT3, dV_dV = H * H * iT3 + iEA;
        const double hx = H * iT + H * iEA, vz = V * iT + V * iEA;
        f0 += l * hx;
        f1 += l * vz;
        j00 += l * dH_dV;
        j10 += l * dV_dV;
        j01 += hx + l * dH_dV * s * c->wl;
        j11 += vz + l * dV_dV * s * c->wl;
        g0 += l * (V * V * iT3 + iEA);
        g1 += l * dH_dV;
    }
    F[0] = f0;
    F[1] = f1;
    J[0][0] = j00;
    J[0][1] = j01;
    J[1][0] = j10;
    J[1][1] = j11;
    G[0] = g0;
    G[1] = g1;
}

/* Newton with backtracking from (V0, l) (a first-order prediction from the last solution when
 * there is one, else the straight chord), then one polishing step; 0 = converged. */
static int chain_newton(Chain *c, double H, double V0, double l) {
    const double chord = sqrt(c->D * c->D + c->Z * c->Z), tol = 1e-12 * chord;
    double F[2], J[2][2], G[2];
    chain_residual(c, H, V0, l, F, J, G);
    double norm = hypot(F[0], F[1]);
    int polished = 0;
    for (int it = 0; it < 100; it++) {
        if (!isfinite(norm)) return 1;
        const double det = J[0][0] * J[1][1] - J[0][1] * J[1][0];
        if (norm < tol && (polished || norm < 1e-15 * chord)) break;
        if (!(fabs(det) > 0.0) || !isfinite(det)) {
            if (norm < tol) break;
            return 1;
        }
        const double dV = -(J[1][1] * F[0] - J[0][1] * F[1]) / det;
        const double dl = -(-J[1][0] * F[0] + J[0][0] * F[1]) / det;
        if (norm < tol) polished = 1; /* converged: this is the polishing step */
        double step = 1.0;
        int moved = 0;
        for (int bt = 0; bt < 40; bt++, step *= 0.5) {
            const double V1 = V0 + step * dV, l1 = l + step * dl;
            if (!(l1 > 0.0)) continue;
            double F1[2], J1[2][2], G1[2];
            chain_residual(c, H, V1, l1, F1, J1, G1);
            const double n1 = hypot(F1[0], F1[1]);
            if (n1 < norm) {
                V0 = V1;
                l = l1;
                norm = n1;
                memcpy(F, F1, sizeof F);
                memcpy(J, J1, sizeof J);
                memcpy(G, G1, sizeof G);
                moved = 1;
                break;
            }
            if (polished) break; /* no gain from polishing: keep the converged point */
        }
        if (!moved) {
            if (norm < tol) break;
            return 1;
        }
    }
    if (!(norm < tol)) return 1;
    const double det = J[0][0] * J[1][1] - J[0][1] * J[1][0];
    if (!(fabs(det) > 0.0) || !isfinite(det)) return 1;
    c->V0 = V0;
    c->l = l;
    c->Hs = H;
    c->dV0 = -(J[1][1] * G[0] - J[0][1] * G[1]) / det;
    c->dl = -(-J[1][0] * G[0] + J[0][0] * G[1]) / det;
    return 0;
}

/* A cold start for H: the inextensible catenary y = a cosh((x - x0)/a) + c, a = H/(rho g),
 * through both ends (unique for every H > 0), its length shared by the segments and its slope
 * at the platform; the straight chord for massless cables or a catenary too deep to evaluate. */
static void chain_guess(const Chain *c, double H, double *V0, double *l) {
    const double chord = sqrt(c->D * c->D + c->Z * c->Z);
    *l = chord / (c->N + 1);
    *V0 = H * c->Z / c->D - 0.5 * c->wl * chord + 0.5 * c->wl * *l;
    if (!(c->wl > 0.0) || c->N == 0) return;
    const double a = H / c->wl, u = 0.5 * c->D / a;
    if (!(u < 300.0)) return;
    const double x0 = 0.5 * c->D - a * asinh(c->Z / (2.0 * a * sinh(u)));
    const double L = a * (sinh((c->D - x0) / a) + sinh(x0 / a));
    const double Vp = -H * sinh(x0 / a); /* the vertical tension at the platform end */
    const double Tm = 0.5 * (sqrt(H * H + Vp * Vp) + sqrt(H * H + (Vp + c->wl * L) * (Vp + c->wl * L)));
    const double l1 = L / (1.0 + Tm / c->EA) / (c->N + 1);
    if (!(l1 > 0.0) || !isfinite(l1) || !isfinite(Vp)) return;
    *l = l1;
    *V0 = Vp + 0.5 * c->wl * l1;
}

int chain_solve(Chain *c, double H) {
    if (!(H > 0.0) || !isfinite(H)) return 1;
    if (c->l > 0.0) {
        double V0 = c->V0, l = c->l;
        if (c->Hs > 0.0 && isfinite(c->dV0) && isfinite(c->dl)) { /* first-order prediction */
            const double V1 = V0 + c->dV0 * (H - c->Hs), l1 = l + c->dl * (H - c->Hs);
            if (l1 > 0.0 && isfinite(V1)) {
                V0 = V1;
                l = l1;
            }
            if (!chain_newton(c, H, V0, l)) return 0;
        }
        if (!chain_newton(c, H, c->V0, c->l)) return 0; /* the unpredicted warm start */
    }
    double V0, l;
    chain_guess(c, H, &V0, &l);
    if (!chain_newton(c, H, V0, l)) return 0;
    /* the chord (the catenary guess can be poor for a coarse, very deep chain) */
    const double chord = sqrt(c->D * c->D + c->Z * c->Z);
    const double l0 = chord / (c->N + 1);
    return chain_newton(c, H, H * c->Z / c->D - 0.5 * c->wl * chord + 0.5 * c->wl * l0, l0);
}
