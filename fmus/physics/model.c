/* CablePlatform physics: a point-mass platform hung from four heavy elastic cables.
 *
 * Each cable i runs from its pulley exit point A_i (node 0, fixed) through N interior lumped
 * masses (nodes 1..N) to the platform (node N+1). Its N+1 segments share the unstretched length
 * L0 = L0_start - (r_w/n) phi set by the winch; each is a unilateral Kelvin-Voigt spring
 * (stiffness EA/l_s, damping c, no compression). Interior nodes carry rho*l_s, the platform end
 * carries the half segment rho*l_s/2 (the pulley-end half rests on the pulley). Across the
 * cable the nodes are damped too (transverse_damping: a structural part cable.zeta_t and still
 * air's drag cable.C_d).
 *
 * The equations follow from the Lagrangian with the motor angles as coordinates of the varying
 * node masses (m_j = m_j(phi)): d/dt(m_j v_j) = F_j, and the motor feels the mean segment tension
 * plus the gravity and kinetic terms of the mass it reels. This keeps
 *   E_mech - W_motor - W_ext + E_dissipated
 * constant (the cable material's potential is counted from its pulley's height, where it enters
 * and leaves the span, so the result does not depend on a datum). In statics the motor torque is
 * exactly (r_w/n) times the pulley-end tension of the catenary.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "statics.h"

#define V_ABSURD 1.0e3 /* m/s: a node or platform faster than this has diverged */
#define R_ABSURD 1.0e5 /* m */
#define L0_MIN 1.0e-3  /* m: shortest admissible unstretched span */
#define PI 3.14159265358979323846
/* Most RK4 sub-steps one doStep may take (h / h_internal); beyond it the step is refused. A
 * valid but tiny h_internal would otherwise keep one fmi2DoStep busy for minutes or hours: 1e6
 * steps take about 0.3 s at N_nodes = 0 and 20 s at 50 nodes (one core, 2020s x86-64). */
#define MAX_INTERNAL_STEPS 1000000L

typedef struct {
    int N;
    double m, g, EA, rho, c, Tmin, Tmax;
    double zeta_t, drag; /* transverse damping ratio; drag = rho_air C_d d / 2 per unit length */
    double A[N_CABLES], C[N_CABLES], rwn[N_CABLES], tau_min[N_CABLES], tau_max[N_CABLES];
    double tau_c[N_CABLES], omega_c; /* Coulomb friction tau_c tanh(omega / omega_c) */
    double pulley[N_CABLES][3];
    double L0_start[N_CABLES];
} Params;

typedef struct {
    double T_platform[N_CABLES], T_pulley[N_CABLES], T_low[N_CABLES], L0[N_CABLES];
    double tau_friction[N_CABLES]; /* viscous plus Coulomb, along omega */
    int slack[N_CABLES];
    double energy;
    double F_transverse[3]; /* on the platform, from the structural transverse damping */
} Aux;

#define R(vr) (m->r[(vr)])

static void load_params(const ModelData *m, Params *p) {
    p->N = m->i[VR_N_NODES];
    p->m = R(VR_PLATFORM_M);
    p->g = R(VR_G);
    p->EA = R(VR_CABLE_EA);
    p->rho = R(VR_CABLE_RHO);
    p->c = R(VR_CABLE_C);
    p->zeta_t = R(VR_CABLE_ZETA_T);
    p->drag = 0.5 * R(VR_AIR_RHO) * R(VR_CABLE_C_D) * R(VR_CABLE_D);
    p->Tmin = R(VR_CABLE_T_MIN);
    p->Tmax = R(VR_CABLE_T_MAX);
    p->omega_c = R(VR_MOTOR_OMEGA_COULOMB);
    for (int i = 0; i < N_CABLES; i++) {
        p->A[i] = R(VR_MOTOR_A(i));
        p->C[i] = R(VR_MOTOR_C(i));
        p->rwn[i] = R(VR_MOTOR_R_W(i)) / R(VR_MOTOR_N(i));
        p->tau_min[i] = R(VR_MOTOR_TAU_MIN(i));
        p->tau_max[i] = R(VR_MOTOR_TAU_MAX(i));
        p->tau_c[i] = R(VR_MOTOR_TAU_COULOMB(i));
        p->L0_start[i] = R(VR_CABLE_L0_START(i));
        for (int k = 0; k < 3; k++) p->pulley[i][k] = R(VR_PULLEY_R(i, k));
    }
}

static int nx_of(const Params *p) { return X_NODES + 6 * N_CABLES * p->N; }
static int x_node_r(const Params *p, int i, int j) { return X_NODES + i * 6 * p->N + 3 * j; }
static int x_node_v(const Params *p, int i, int j) {
    return X_NODES + i * 6 * p->N + 3 * p->N + 3 * j;
}

/* Compact state <-> variables (inactive node slots are not touched). */
static void gather(const ModelData *m, const Params *p, double *x) {
    for (int k = 0; k < 3; k++) {
        x[X_PR + k] = R(VR_PLATFORM_R(k));
        x[X_PV + k] = R(VR_PLATFORM_V(k));
    }
    for (int i = 0; i < N_CABLES; i++) {
        x[X_PHI + i] = R(VR_MOTOR_PHI(i));
        x[X_OMEGA + i] = R(VR_MOTOR_OMEGA(i));
        for (int j = 0; j < p->N; j++)
            for (int k = 0; k < 3; k++) {
                x[x_node_r(p, i, j) + k] = R(VR_CABLE_NODE_R(i, j, k));
                x[x_node_v(p, i, j) + k] = R(VR_CABLE_NODE_V(i, j, k));
            }
    }
    x[X_MOTOR_WORK] = R(VR_ENERGY_MOTOR_WORK);
    x[X_EXTERNAL_WORK] = R(VR_ENERGY_EXTERNAL_WORK);
    x[X_DISSIPATED] = R(VR_ENERGY_DISSIPATED);
}

static void scatter(ModelData *m, const Params *p, const double *x) {
    for (int k = 0; k < 3; k++) {
        R(VR_PLATFORM_R(k)) = x[X_PR + k];
        R(VR_PLATFORM_V(k)) = x[X_PV + k];
    }
    for (int i = 0; i < N_CABLES; i++) {
        R(VR_MOTOR_PHI(i)) = x[X_PHI + i];
        R(VR_MOTOR_OMEGA(i)) = x[X_OMEGA + i];
        for (int j = 0; j < p->N; j++)
            for (int k = 0; k < 3; k++) {
                R(VR_CABLE_NODE_R(i, j, k)) = x[x_node_r(p, i, j) + k];
                R(VR_CABLE_NODE_V(i, j, k)) = x[x_node_v(p, i, j) + k];
            }
    }
    R(VR_ENERGY_MOTOR_WORK) = x[X_MOTOR_WORK];
    R(VR_ENERGY_EXTERNAL_WORK) = x[X_EXTERNAL_WORK];
    R(VR_ENERGY_DISSIPATED) = x[X_DISSIPATED];
}

static double saturate(double tau, double lo, double hi) {
    return tau < lo ? lo : (tau > hi ? hi : tau);
}

static void read_inputs(const ModelData *m, const Params *p, double tau[N_CABLES], double F[3]) {
    for (int i = 0; i < N_CABLES; i++)
        tau[i] = saturate(R(VR_MOTOR_TAU(i)), p->tau_min[i], p->tau_max[i]);
    for (int k = 0; k < 3; k++) F[k] = R(VR_PLATFORM_F_EXT(k));
}

/* The forces across cable i that the segment law leaves out, added to the node forces in dx
 * (before the division by the node mass) and the platform force Fp; returns their dissipated
 * power (>= 0). Both act on each node's velocity normal to the local tangent t (the chord of
 * its two neighbours):
 * - structural damping against the motion relative to the straight chord, w = v_j - s_j v_p
 *   (s_j = j/(N+1) of the way from the pulley), so a cable that swings as a rigid line with the
 *   platform is not damped: force -c_n l_s w_n on the node, the reaction s_j c_n l_s w_n on the
 *   platform (momentum kept, power -c_n l_s |w_n|^2). c_n = 2 zeta_t rho omega_1 per unit
 *   length with omega_1 = (pi/L) sqrt(T/rho), the taut-string fundamental of the chord L under
 *   the mean tension T: every transverse mode decays at zeta_t omega_1, the fundamental with
 *   damping ratio zeta_t;
 * - aerodynamic drag of still air, -(rho_air C_d d / 2) l_s |v_n| v_n (no reaction: the air
 *   takes it), power -(rho_air C_d d / 2) l_s |v_n|^3.
 * Both vanish at rest, so the statics and the holding torques are unchanged. */
static double transverse_damping(const Params *p, const double *x, int i, const double *A,
                                 const double *rp, const double *vp, double T_mean, double ls,
                                 double *dx, double Fp[3], double *F_reaction) {
    const int N = p->N;
    double span = 0.0;
    for (int k = 0; k < 3; k++) span += (rp[k] - A[k]) * (rp[k] - A[k]);
    span = sqrt(span);
    const double c_n = span > 0.0 && T_mean > 0.0
                           ? 2.0 * p->zeta_t * PI * sqrt(T_mean * p->rho) / span * ls
                           : 0.0; /* per node (c_n l_s) */
    const double drag = p->drag * ls;
    double power = 0.0;
    for (int j = 0; j < N; j++) {
        const double *prev = j == 0 ? A : x + x_node_r(p, i, j - 1);
        const double *next = j == N - 1 ? rp : x + x_node_r(p, i, j + 1);
        const double *v = x + x_node_v(p, i, j);
        const double s = (double)(j + 1) / (N + 1);
        double t[3], tn = 0.0;
        for (int k = 0; k < 3; k++) {
            t[k] = next[k] - prev[k];
            tn += t[k] * t[k];
        }
        tn = sqrt(tn);
        if (!(tn > 0.0)) continue;
        double w[3], wt = 0.0, vt = 0.0;
        for (int k = 0; k < 3; k++) {
            t[k] /= tn;
            w[k] = v[k] - s * vp[k];
            wt += w[k] * t[k];
            vt += v[k] * t[k];
        }
        double wn[3], vn[3], w2 = 0.0, v2 = 0.0;
        for (int k = 0; k < 3; k++) {
            wn[k] = w[k] - wt * t[k];
            vn[k] = v[k] - vt * t[k];
            w2 += wn[k] * wn[k];
            v2 += vn[k] * vn[k];
        }
        const double speed = sqrt(v2);
        double *a = dx + x_node_v(p, i, j);
        for (int k = 0; k < 3; k++) {
            a[k] -= c_n * wn[k] + drag * speed * vn[k];
            Fp[k] += s * c_n * wn[k];
            if (F_reaction) F_reaction[k] += s * c_n * wn[k];
        }
        power += c_n * w2 + drag * speed * v2;
    }
    return power;
}

/* The right-hand side dx = f(x). Returns 0, or the 1-based index of a cable whose unstretched
 * length fell below L0_MIN. aux (optional) receives tensions and the mechanical energy; the
 * energy sums are only made then (the solver's stages need none of it). */
static int rhs(const Params *p, const double *x, const double tau[N_CABLES], const double F[3],
               double *dx, Aux *aux) {
    const int N = p->N;
    const double *rp = x + X_PR, *vp = x + X_PV;
    double Fp[3] = {F[0], F[1], F[2]};
    double mass = p->m, mass_dot = 0.0, power_diss = 0.0, energy = 0.0;
    int bad = 0;
    if (aux) aux->F_transverse[0] = aux->F_transverse[1] = aux->F_transverse[2] = 0.0;

    for (int i = 0; i < N_CABLES; i++) {
        const double *A = p->pulley[i];
        const double omega = x[X_OMEGA + i];
        const double L0 = p->L0_start[i] - p->rwn[i] * x[X_PHI + i];
        const double beta = p->rwn[i] / (N + 1); /* -d l_s / d phi */
        const double ls = L0 / (N + 1), ls_dot = -beta * omega;
        const double mn = N > 0 ? p->rho * ls : 0.0, mn_dot = N > 0 ? p->rho * ls_dot : 0.0;
        double Qphi = 0.0, Tlow = INFINITY, f_first = 0.0, f_last = 0.0;
        double u_first[3] = {0, 0, 0}, u_last[3] = {0, 0, 0};
        double sum_depth = 0.0, sum_v2 = 0.0, sum_Tel = 0.0;
        int slack = 0;
        if (L0 < L0_MIN && !bad) bad = i + 1;

        if (N > 0)
            for (int j = 0; j < N; j++) {
                double *a = dx + x_node_v(p, i, j);
                const double *xv = x + x_node_v(p, i, j);
                memcpy(dx + x_node_r(p, i, j), xv, 3 * sizeof(double));
                a[0] = a[1] = 0.0;
                a[2] = -p->g * mn;
            }
        for (int s = 0; s <= N; s++) {
            /* segment s joins node s (0 = pulley) and node s+1 (N+1 = platform) */
            const double *x0 = s == 0 ? A : x + x_node_r(p, i, s - 1);
            const double *x1 = s == N ? rp : x + x_node_r(p, i, s);
            static const double zero[3] = {0, 0, 0};
            const double *v0 = s == 0 ? zero : x + x_node_v(p, i, s - 1);
            const double *v1 = s == N ? vp : x + x_node_v(p, i, s);
            double d[3], u[3] = {0, 0, 0}, len = 0.0, len_dot = 0.0;
            for (int k = 0; k < 3; k++) {
                d[k] = x1[k] - x0[k];
                len += d[k] * d[k];
            }
            len = sqrt(len);
            if (len > 1e-12)
                for (int k = 0; k < 3; k++) {
                    u[k] = d[k] / len;
                    len_dot += u[k] * (v1[k] - v0[k]);
                }
            const double e = len - ls, e_dot = len_dot - ls_dot;
            double f = 0.0, Tel = 0.0, fd = 0.0;
            if (e > 0.0) {
                Tel = p->EA * e / ls;
                fd = p->c * e_dot;
                f = Tel + fd;
                if (f < 0.0) { /* a cable pushes nothing, not even through its damper */
                    f = 0.0;
                    fd = -Tel;
                }
                if (aux) energy += 0.5 * p->EA * e * e / ls;
            }
            if (f <= 0.0) slack = 1;
            if (f < Tlow) Tlow = f;
            sum_Tel += Tel;
            power_diss += fd * e_dot;
            Qphi -= beta * (f + 0.5 * Tel * e / ls);
            if (s > 0) {
                double *a = dx + x_node_v(p, i, s - 1);
                for (int k = 0; k < 3; k++) a[k] += f * u[k];
            }
            if (s < N) {
                double *a = dx + x_node_v(p, i, s);
                for (int k = 0; k < 3; k++) a[k] -= f * u[k];
            } else {
                for (int k = 0; k < 3; k++) Fp[k] -= f * u[k];
            }
            if (s == 0) {
                f_first = f;
                memcpy(u_first, u, sizeof u);
            }
            if (s == N) {
                f_last = f;
                memcpy(u_last, u, sizeof u);
            }
        }
        if (N > 0 && (p->zeta_t > 0.0 || p->drag > 0.0))
            power_diss += transverse_damping(p, x, i, A, rp, vp, sum_Tel / (N + 1), ls, dx, Fp,
                                             aux ? aux->F_transverse : NULL);
        if (N > 0) {
            for (int j = 0; j < N; j++) {
                double *a = dx + x_node_v(p, i, j);
                const double *xr = x + x_node_r(p, i, j), *xv = x + x_node_v(p, i, j);
                const double v2 = xv[0] * xv[0] + xv[1] * xv[1] + xv[2] * xv[2];
                for (int k = 0; k < 3; k++) a[k] = (a[k] - mn_dot * xv[k]) / mn;
                sum_depth += xr[2] - A[2];
                sum_v2 += v2;
                if (aux) energy += 0.5 * mn * v2 + mn * p->g * (xr[2] - A[2]);
            }
            const double vp2 = vp[0] * vp[0] + vp[1] * vp[1] + vp[2] * vp[2];
            sum_depth += 0.5 * (rp[2] - A[2]);
            sum_v2 += 0.5 * vp2;
            if (aux) energy += 0.25 * mn * vp2 + 0.5 * mn * p->g * (rp[2] - A[2]);
            mass += 0.5 * mn;
            mass_dot += 0.5 * mn_dot;
            /* gravity and kinetic terms of the reeled mass (d m_j / d phi = -rho beta) */
            Qphi += p->rho * beta * p->g * sum_depth - 0.5 * p->rho * beta * sum_v2;
        }
        /* drive friction: viscous C omega and a smooth Coulomb torque tau_c tanh(omega/omega_c)
         * (zero at rest, so the holding torques are unchanged); both dissipate. With tau_c = 0
         * nothing is added, so the results are bit for bit those without the term. */
        double tf = 0.0;
        if (p->tau_c[i] > 0.0) {
            tf = p->tau_c[i] * tanh(omega / p->omega_c);
            power_diss += tf * omega;
        }
        dx[X_PHI + i] = omega;
        dx[X_OMEGA + i] = (tau[i] - p->C[i] * omega - tf + Qphi) / p->A[i];
        power_diss += p->C[i] * omega * omega;
        if (aux) {
            energy += 0.5 * p->A[i] * omega * omega;
            const double mh = 0.5 * mn;
            double up[3], dn[3];
            for (int k = 0; k < 3; k++) {
                up[k] = f_first * u_first[k];
                dn[k] = -f_last * u_last[k];
            }
            up[2] -= mh * p->g;
            dn[2] -= mh * p->g;
            aux->T_pulley[i] = sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]);
            aux->T_platform[i] = sqrt(dn[0] * dn[0] + dn[1] * dn[1] + dn[2] * dn[2]);
            aux->T_low[i] = Tlow;
            aux->slack[i] = slack;
            aux->L0[i] = L0;
            aux->tau_friction[i] = p->C[i] * omega + tf;
        }
    }
    Fp[2] -= mass * p->g;
    for (int k = 0; k < 3; k++) {
        dx[X_PR + k] = vp[k];
        dx[X_PV + k] = (Fp[k] - mass_dot * vp[k]) / mass;
    }
    double power_motor = 0.0;
    for (int i = 0; i < N_CABLES; i++) power_motor += tau[i] * x[X_OMEGA + i];
    dx[X_MOTOR_WORK] = power_motor;
    dx[X_EXTERNAL_WORK] = F[0] * vp[0] + F[1] * vp[1] + F[2] * vp[2];
    dx[X_DISSIPATED] = power_diss;
    if (aux)
        aux->energy = energy + 0.5 * p->m * (vp[0] * vp[0] + vp[1] * vp[1] + vp[2] * vp[2]) +
                      p->m * p->g * rp[2];
    return bad;
}

/* ------------------------------------------------------------------ outputs */

static double cable_sag(const ModelData *m, const Params *p, int i) {
    const double *A = p->pulley[i];
    double P[3], sag = 0.0;
    for (int k = 0; k < 3; k++) P[k] = R(VR_PLATFORM_R(k));
    const double hx = P[0] - A[0], hy = P[1] - A[1], h2 = hx * hx + hy * hy;
    if (h2 < 1e-12) return 0.0;
    for (int j = 0; j < p->N; j++) {
        const double x = R(VR_CABLE_NODE_R(i, j, 0)), y = R(VR_CABLE_NODE_R(i, j, 1));
        const double z = R(VR_CABLE_NODE_R(i, j, 2));
        const double t = ((x - A[0]) * hx + (y - A[1]) * hy) / h2;
        const double below = A[2] + t * (P[2] - A[2]) - z;
        if (below > sag) sag = below;
    }
    return sag;
}

void model_outputs(ModelData *m) {
    Params p;
    double x[NX_MAX], dx[NX_MAX], tau[N_CABLES], F[3];
    Aux aux;
    load_params(m, &p);
    read_inputs(m, &p, tau, F);
    gather(m, &p, x);
    rhs(&p, x, tau, F, dx, &aux);
    for (int k = 0; k < 3; k++) {
        R(VR_PLATFORM_A(k)) = dx[X_PV + k];
        R(VR_PLATFORM_F_TRANSVERSE(k)) = aux.F_transverse[k];
    }
    for (int i = 0; i < N_CABLES; i++) {
        const double *A = p.pulley[i];
        double L = 0.0;
        for (int k = 0; k < 3; k++) {
            const double d = R(VR_PLATFORM_R(k)) - A[k];
            L += d * d;
        }
        R(VR_CABLE_L_CHORD(i)) = sqrt(L);
        R(VR_CABLE_T_PLATFORM(i)) = aux.T_platform[i];
        R(VR_CABLE_T_PULLEY(i)) = aux.T_pulley[i];
        R(VR_CABLE_T_LOW(i)) = aux.T_low[i];
        R(VR_CABLE_L0(i)) = aux.L0[i];
        R(VR_CABLE_SAG(i)) = cable_sag(m, &p, i);
        R(VR_MOTOR_TAU_APPLIED(i)) = tau[i];
        R(VR_MOTOR_TAU_FRICTION(i)) = aux.tau_friction[i];
        R(VR_MOTOR_ALPHA(i)) = dx[X_OMEGA + i];
        m->b[VR_CABLE_SLACK(i)] = aux.slack[i];
        m->b[VR_MOTOR_SATURATED(i)] = tau[i] != R(VR_MOTOR_TAU(i));
        for (int j = 0; j < p.N; j++)
            for (int k = 0; k < 3; k++)
                R(VR_CABLE_NODE_A(i, j, k)) = dx[x_node_v(&p, i, j) + k];
    }
    R(VR_ENERGY_MECHANICAL) = aux.energy;
    R(VR_ENERGY_MOTOR_POWER) = dx[X_MOTOR_WORK];
    R(VR_ENERGY_EXTERNAL_POWER) = dx[X_EXTERNAL_WORK];
    R(VR_ENERGY_DISSIPATION_POWER) = dx[X_DISSIPATED];
    R(VR_ENERGY_BALANCE) = aux.energy - R(VR_ENERGY_MOTOR_WORK) - R(VR_ENERGY_EXTERNAL_WORK) +
                           R(VR_ENERGY_DISSIPATED);
    m->outputs_valid = 1;
}

/* ------------------------------------------------------------------ parameter checks */

int model_check_real(unsigned vr, double value, char *msg, size_t n) {
    const char *name = REAL_NAMES[vr];
    if (!isfinite(value)) {
        snprintf(msg, n, "%s = %g is not a finite number", name, value);
        return 1;
    }
    if (value < REAL_MIN[vr] || value > REAL_MAX[vr]) {
        snprintf(msg, n, "%s = %g is outside its range [%g, %g]", name, value, REAL_MIN[vr],
                 REAL_MAX[vr]);
        return 1;
    }
    int positive = vr == VR_PLATFORM_M || vr == VR_CABLE_E || vr == VR_CABLE_D ||
                   vr == VR_MOTOR_OMEGA_COULOMB;
    for (unsigned i = 0; i < N_CABLES; i++)
        positive |= vr == VR_MOTOR_A(i) || vr == VR_MOTOR_N(i) || vr == VR_MOTOR_R_W(i);
    if (positive && !(value > 0.0)) {
        snprintf(msg, n, "%s = %g must be positive", name, value);
        return 1;
    }
    return 0;
}

static void logf_(ModelLog log, void *ctx, int is_error, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

static void logf_(ModelLog log, void *ctx, int is_error, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (log) log(ctx, is_error, buf);
}

static int check_parameters(const ModelData *m, const Params *p, ModelLog log, void *ctx) {
    char msg[512];
    for (unsigned vr = 0; vr < N_REALS; vr++)
        if ((REAL_KIND[vr] == KIND_PARAMETER || REAL_KIND[vr] == KIND_INPUT) &&
            model_check_real(vr, m->r[vr], msg, sizeof msg)) {
            logf_(log, ctx, 1, "%s", msg);
            return 1;
        }
    if (!isfinite(p->EA) || !(p->EA > 0.0)) { /* E and d are each fine, their product not */
        logf_(log, ctx, 1,
              "cable.EA = cable.E pi cable.d^2 / 4 = %g (cable.E = %g, cable.d = %g) must be "
              "finite and positive", p->EA, R(VR_CABLE_E), R(VR_CABLE_D));
        return 1;
    }
    if (p->N < 0 || p->N > N_MAX_NODES) {
        logf_(log, ctx, 1, "N_nodes = %d is outside 0..%d", p->N, N_MAX_NODES);
        return 1;
    }
    if (p->N > 0 && !(p->rho > 0.0)) {
        logf_(log, ctx, 1,
              "cable.rho = %g with N_nodes = %d: lumped nodes need mass; use N_nodes = 0 for "
              "massless cables", p->rho, p->N);
        return 1;
    }
    if (!(p->Tmin < p->Tmax)) {
        logf_(log, ctx, 1, "cable.T_min = %g must be below cable.T_max = %g", p->Tmin, p->Tmax);
        return 1;
    }
    for (int i = 0; i < N_CABLES; i++)
        if (!(p->tau_min[i] < p->tau_max[i])) {
            logf_(log, ctx, 1, "motor[%d].tau_min = %g must be below motor[%d].tau_max = %g",
                  i + 1, p->tau_min[i], i + 1, p->tau_max[i]);
            return 1;
        }
    return 0;
}

/* ------------------------------------------------------------------ statics (fmus/statics/) */

_Static_assert(N_CABLES == CS_CABLES, "statics.h and the variable table disagree on cables");
_Static_assert(N_MAX_NODES <= CS_MAX_NODES, "the statics accept fewer nodes than the FMU");

static void robot_of(const Params *p, cs_robot *r) {
    memset(r, 0, sizeof *r);
    r->n_nodes = p->N;
    r->m = p->m;
    r->g = p->g;
    r->EA = p->EA;
    r->rho = p->rho;
    r->T_min = p->Tmin;
    r->T_max = p->Tmax;
    for (int i = 0; i < N_CABLES; i++) {
        r->rwn[i] = p->rwn[i];
        r->tau_min[i] = p->tau_min[i];
        r->tau_max[i] = p->tau_max[i];
        for (int k = 0; k < 3; k++) r->pulley[i][k] = p->pulley[i][k];
    }
}

int model_initialize(ModelData *m, ModelLog log, void *ctx) {
    Params pp;
    R(VR_CABLE_EA) = R(VR_CABLE_E) * PI * R(VR_CABLE_D) * R(VR_CABLE_D) / 4.0;
    load_params(m, &pp);
    if (check_parameters(m, &pp, log, ctx)) return 1;
    cs_robot robot;
    char msg[512];
    robot_of(&pp, &robot);
    if (cs_check_robot(&robot, msg, sizeof msg)) { /* check_parameters lets nothing through */
        logf_(log, ctx, 1, "statics: %s", msg);
        return 1;
    }
    double P[3], F[3];
    for (int k = 0; k < 3; k++) {
        P[k] = R(VR_PLATFORM_R_START(k));
        F[k] = R(VR_PLATFORM_F_EXT(k));
    }
    /* the start position must lie below every pulley and inside their horizontal hull */
    int cable = -1;
    const int where = cs_check_pose(&robot, P, &cable);
    if (where == CS_OUTSIDE_HULL || where == CS_BAD_INPUT) {
        logf_(log, ctx, 1,
              "platform.r_start = [%g, %g, %g] lies outside the horizontal hull of the pulleys",
              P[0], P[1], P[2]);
        return 1;
    }
    if (where == CS_NOT_BELOW) {
        const double *A = pp.pulley[cable];
        logf_(log, ctx, 1,
              "platform.r_start = [%g, %g, %g] must lie below pulley %d at [%g, %g, %g] "
              "and not straight under it",
              P[0], P[1], P[2], cable + 1, A[0], A[1], A[2]);
        return 1;
    }

    /* the feasible interval of lambda and its most robust point (largest smallest margin) */
    cs_warm warm;
    cs_interval iv;
    cs_warm_reset(&warm);
    const int found = cs_find_interval(&robot, P, F, &warm, &iv);
    if (found == CS_INFEASIBLE) {
        logf_(log, ctx, 1,
              "no static equilibrium with feasible tensions at platform.r_start = [%g, %g, "
              "%g]: whatever the tension split, cable %d has %s by %.3g N at best",
              P[0], P[1], P[2], iv.limiting + 1, cs_limit_name(iv.limit), -iv.margin);
        return 1;
    }
    if (found != CS_OK) {
        logf_(log, ctx, 1, "no static equilibrium at platform.r_start = [%g, %g, %g]: %s", P[0],
              P[1], P[2], cs_status_name(found));
        return 1;
    }
    /* 0 and 1 are the ends of the feasible interval, 0.5 the most robust point (largest
     * smallest margin), linear in between on either side */
    const double split = R(VR_TENSION_SPLIT);
    const double lambda = split <= 0.5 ? iv.lo + 2.0 * split * (iv.best - iv.lo)
                                       : iv.best + (2.0 * split - 1.0) * (iv.hi - iv.best);
    cs_solution sol;
    const int solved = cs_solve(&robot, P, F, lambda, &warm, &sol);
    if (solved != CS_OK || !sol.feasible) {
        logf_(log, ctx, 1, "tension_split = %g gives no feasible equilibrium (%s, cable %d)",
              split, solved != CS_OK ? cs_status_name(solved) : cs_limit_name(sol.limit),
              sol.limiting + 1);
        return 1;
    }
    logf_(log, ctx, 0,
          "statics at [%g, %g, %g]: feasible null-space interval [%g, %g] N, most robust at %g, "
          "lambda = %g, smallest margin %g N (cable %d, %s)",
          P[0], P[1], P[2], iv.lo, iv.hi, iv.best, lambda, sol.margin, sol.limiting + 1,
          cs_limit_name(sol.limit));

    /* states of the equilibrium */
    memset(m->r + VR_CABLE_NODE_R(0, 0, 0), 0, sizeof(double) * N_CABLES * N_MAX_NODES * 3);
    memset(m->r + VR_CABLE_NODE_V(0, 0, 0), 0, sizeof(double) * N_CABLES * N_MAX_NODES * 3);
    for (int k = 0; k < 3; k++) {
        R(VR_PLATFORM_R(k)) = P[k];
        R(VR_PLATFORM_V(k)) = 0.0;
    }
    for (int i = 0; i < N_CABLES; i++) {
        double nodes[3 * N_MAX_NODES];
        cs_node_positions(&robot, &sol, i, nodes);
        for (int j = 0; j < pp.N; j++)
            for (int k = 0; k < 3; k++) R(VR_CABLE_NODE_R(i, j, k)) = nodes[3 * j + k];
        R(VR_CABLE_L0_START(i)) = sol.L0[i];
        R(VR_MOTOR_PHI(i)) = 0.0;
        R(VR_MOTOR_OMEGA(i)) = 0.0;
    }
    R(VR_ENERGY_MOTOR_WORK) = R(VR_ENERGY_EXTERNAL_WORK) = R(VR_ENERGY_DISSIPATED) = 0.0;

    /* holding torques: the torques that zero the motor accelerations at rest */
    double x[NX_MAX], dx[NX_MAX], tau0[N_CABLES] = {0};
    load_params(m, &pp);
    gather(m, &pp, x);
    rhs(&pp, x, tau0, F, dx, NULL);
    double worst = 0.0; /* largest platform or node acceleration: the residual of the statics */
    for (int k = 0; k < 3; k++) worst = fmax(worst, fabs(dx[X_PV + k]));
    for (int i = 0; i < N_CABLES; i++)
        for (int j = 0; j < pp.N; j++)
            for (int k = 0; k < 3; k++) worst = fmax(worst, fabs(dx[x_node_v(&pp, i, j) + k]));
    for (int i = 0; i < N_CABLES; i++) {
        const double hold = -pp.A[i] * dx[X_OMEGA + i];
        R(VR_MOTOR_TAU_HOLD(i)) = hold;
        if (hold > pp.tau_max[i] || hold < pp.tau_min[i]) {
            logf_(log, ctx, 1,
                  "holding torque of motor %d is %g N m, beyond [motor[%d].tau_min, "
                  "motor[%d].tau_max] = [%g, %g]",
                  i + 1, hold, i + 1, i + 1, pp.tau_min[i], pp.tau_max[i]);
            return 1;
        }
    }
    logf_(log, ctx, 0, "equilibrium residual: largest acceleration %g m/s2", worst);
    m->initialized = 1;
    model_outputs(m);
    return 0;
}

/* ------------------------------------------------------------------ time integration */

int model_derivatives(ModelData *m, char *msg, size_t n) {
    Params p;
    double x[NX_MAX], dx[NX_MAX], tau[N_CABLES], F[3];
    load_params(m, &p);
    read_inputs(m, &p, tau, F);
    gather(m, &p, x);
    const int bad = rhs(&p, x, tau, F, dx, NULL);
    if (bad) {
        snprintf(msg, n, "cable %d is reeled in completely (L0 < %g m) at t = %g", bad, L0_MIN,
                 m->time);
        return 1;
    }
    /* states far outside the model's domain (an integrator's wild trial point) can overflow */
    const int nx = nx_of(&p);
    for (int q = 0; q < nx; q++)
        if (!isfinite(dx[q])) {
            snprintf(msg, n, "the derivatives are not finite at t = %g (states outside the "
                     "model's domain)", m->time);
            return 1;
        }
    /* derivative variables (v and omega are states themselves); inactive slots get zero */
    for (int k = 0; k < 3; k++) {
        R(VR_PLATFORM_A(k)) = dx[X_PV + k];
    }
    for (int i = 0; i < N_CABLES; i++) {
        R(VR_MOTOR_ALPHA(i)) = dx[X_OMEGA + i];
        for (int j = 0; j < N_MAX_NODES; j++)
            for (int k = 0; k < 3; k++)
                R(VR_CABLE_NODE_A(i, j, k)) = j < p.N ? dx[x_node_v(&p, i, j) + k] : 0.0;
    }
    R(VR_ENERGY_MOTOR_POWER) = dx[X_MOTOR_WORK];
    R(VR_ENERGY_EXTERNAL_POWER) = dx[X_EXTERNAL_WORK];
    R(VR_ENERGY_DISSIPATION_POWER) = dx[X_DISSIPATED];
    return 0;
}

/* Largest eigenvalue magnitude estimate of the linearized chain: sets the automatic step. */
static double stiffest_rate(const Params *p, const double *x) {
    double lam2 = 0.0, k_sum = 0.0;
    for (int i = 0; i < N_CABLES; i++) {
        const double L0 = p->L0_start[i] - p->rwn[i] * x[X_PHI + i];
        const double ls = L0 / (p->N + 1), k = p->EA / ls;
        if (p->N > 0) {
            const double mn = p->rho * ls;
            const double rate = 2.0 * sqrt(k / mn) + 4.0 * p->c / mn;
            if (rate * rate > lam2) lam2 = rate * rate;
        }
        const double km = p->rwn[i] * p->rwn[i] * p->EA / L0 / p->A[i];
        if (km > lam2) lam2 = km;
        /* drive friction damps the rotor at up to (C + tau_c/omega_c)/A (the Coulomb slope at
         * rest): a real mode, and |lambda| <= max(sqrt(km), that rate) for the motor mode */
        const double friction = (p->C[i] + p->tau_c[i] / p->omega_c) / p->A[i];
        if (friction * friction > lam2) lam2 = friction * friction;
        k_sum += p->EA / L0;
    }
    if (k_sum / p->m > lam2) lam2 = k_sum / p->m;
    return sqrt(lam2);
}

static int state_ok(const Params *p, const double *x) {
    const int nx = nx_of(p);
    for (int n = 0; n < nx; n++)
        if (!isfinite(x[n])) return 0;
    for (int k = 0; k < 3; k++)
        if (fabs(x[X_PV + k]) > V_ABSURD || fabs(x[X_PR + k]) > R_ABSURD) return 0;
    for (int i = 0; i < N_CABLES; i++)
        for (int j = 0; j < p->N; j++)
            for (int k = 0; k < 3; k++)
                if (fabs(x[x_node_v(p, i, j) + k]) > V_ABSURD ||
                    fabs(x[x_node_r(p, i, j) + k]) > R_ABSURD)
                    return 0;
    return 1;
}

int model_do_step(ModelData *m, double h, char *msg, size_t n) {
    Params p;
    double x[NX_MAX], k1[NX_MAX], k2[NX_MAX], k3[NX_MAX], k4[NX_MAX], xt[NX_MAX];
    double tau[N_CABLES], F[3];
    load_params(m, &p);
    read_inputs(m, &p, tau, F);
    gather(m, &p, x);
    const int nx = nx_of(&p);
    for (int i = 0; i < N_CABLES; i++)
        if (p.L0_start[i] - p.rwn[i] * x[X_PHI + i] < L0_MIN) {
            snprintf(msg, n, "cable %d is reeled in completely (L0 < %g m) at t = %.6g s", i + 1,
                     L0_MIN, m->time);
            return 1;
        }
    const double h_set = R(VR_H_INTERNAL);
    const double h_int = h_set > 0.0 ? h_set : 1.0 / stiffest_rate(&p, x);
    /* count in double first: converting an out-of-range double to long is undefined */
    double steps = ceil(h / h_int - 1e-9);
    if (steps < 1.0) steps = 1.0; /* a step shorter than h_internal is one RK4 step */
    if (!(steps <= (double)MAX_INTERNAL_STEPS)) { /* also NaN */
        if (h_set > 0.0)
            snprintf(msg, n,
                     "h_internal = %g s with communication step %g s needs %.7g internal RK4 "
                     "steps, beyond the cap of %ld per doStep: raise h_internal or shorten the "
                     "communication step", h_set, h, steps, MAX_INTERNAL_STEPS);
        else
            snprintf(msg, n,
                     "h_internal = 0 (automatic) picks %g s from the stiffest mode: communication "
                     "step %g s needs %.7g internal RK4 steps, beyond the cap of %ld per doStep: "
                     "shorten the communication step or soften the stiffest mode (a large "
                     "motor tau_coulomb over a small motor.omega_coulomb, very stiff or light "
                     "cable segments)", h_int, h, steps, MAX_INTERNAL_STEPS);
        return 1;
    }
    const long nsub = (long)steps;
    const double dt = h / (double)nsub;
    for (long s = 0; s < nsub; s++) {
        int bad = rhs(&p, x, tau, F, k1, NULL);
        for (int q = 0; q < nx; q++) xt[q] = x[q] + 0.5 * dt * k1[q];
        bad = bad ? bad : rhs(&p, xt, tau, F, k2, NULL);
        for (int q = 0; q < nx; q++) xt[q] = x[q] + 0.5 * dt * k2[q];
        bad = bad ? bad : rhs(&p, xt, tau, F, k3, NULL);
        for (int q = 0; q < nx; q++) xt[q] = x[q] + dt * k3[q];
        bad = bad ? bad : rhs(&p, xt, tau, F, k4, NULL);
        if (bad) {
            snprintf(msg, n, "cable %d is reeled in completely (L0 < %g m) at t = %.6g s", bad,
                     L0_MIN, m->time + s * dt);
            return 1;
        }
        for (int q = 0; q < nx; q++) xt[q] = x[q] + dt / 6.0 * (k1[q] + 2.0 * (k2[q] + k3[q]) + k4[q]);
        if (!state_ok(&p, xt)) {
            snprintf(msg, n,
                     "the state diverged (non-finite value or a speed above %g m/s) at t = %.6g s "
                     "with internal step %g s; reduce h_internal or add cable damping",
                     V_ABSURD, m->time + (s + 1) * dt, dt);
            return 1;
        }
        memcpy(x, xt, sizeof(double) * nx);
    }
    scatter(m, &p, x);
    R(VR_SOLVER_H) = dt;
    m->outputs_valid = 0;
    return 0;
}

void model_reset(ModelData *m) {
    memset(m, 0, sizeof *m);
    for (unsigned vr = 0; vr < N_REALS; vr++) m->r[vr] = REAL_START[vr];
    for (unsigned vr = 0; vr < N_INTEGERS; vr++) m->i[vr] = INTEGER_START[vr];
}
