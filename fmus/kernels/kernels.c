/* The loop elements' per-step arithmetic (see kernels.h). */
#include "kernels.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

PK_API int pk_abi_version(void) { return PK_ABI_VERSION; }

static double det3(const double a[3], const double b[3], const double c[3]) {
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - b[0] * (a[1] * c[2] - a[2] * c[1])
           + c[0] * (a[1] * b[2] - a[2] * b[1]);
}

PK_API void pk_geometry(const double A[12], const double X[3], double out[PK_GEOMETRY]) {
    double *L = out, *U = out + 4, *h = out + 16;
    for (int i = 0; i < 4; i++) {
        double dx = A[3 * i] - X[0], dy = A[3 * i + 1] - X[1], dz = A[3 * i + 2] - X[2];
        double n = sqrt(dx * dx + dy * dy + dz * dz);
        L[i] = n;
        U[3 * i] = dx / n;
        U[3 * i + 1] = dy / n;
        U[3 * i + 2] = dz / n;
    }
    h[0] = det3(U + 3, U + 6, U + 9);
    h[1] = -det3(U, U + 6, U + 9);
    h[2] = det3(U, U + 3, U + 9);
    h[3] = -det3(U, U + 3, U + 6);
    double norm = sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2] + h[3] * h[3]);
    if (h[0] < 0) norm = -norm;
    for (int i = 0; i < 4; i++) h[i] /= norm;
}

/* T0 = W^T (W W^T)^-1 f, Cramer's rule on the symmetric 3x3 */
static void minimum_norm(const double U[12], const double f[3], double T0[4]) {
    double m[3][3];
    for (int r = 0; r < 3; r++)
        for (int c = r; c < 3; c++)
            m[r][c] = U[r] * U[c] + U[3 + r] * U[3 + c] + U[6 + r] * U[6 + c]
                      + U[9 + r] * U[9 + c];
    double c00 = m[1][1] * m[2][2] - m[1][2] * m[1][2], c01 = m[0][2] * m[1][2] - m[0][1] * m[2][2];
    double c02 = m[0][1] * m[1][2] - m[0][2] * m[1][1], c11 = m[0][0] * m[2][2] - m[0][2] * m[0][2];
    double c12 = m[0][1] * m[0][2] - m[0][0] * m[1][2], c22 = m[0][0] * m[1][1] - m[0][1] * m[0][1];
    double det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    double y0 = (c00 * f[0] + c01 * f[1] + c02 * f[2]) / det;
    double y1 = (c01 * f[0] + c11 * f[1] + c12 * f[2]) / det;
    double y2 = (c02 * f[0] + c12 * f[1] + c22 * f[2]) / det;
    for (int i = 0; i < 4; i++) T0[i] = U[3 * i] * y0 + U[3 * i + 1] * y1 + U[3 * i + 2] * y2;
}

static int distribute(const double U[12], const double h[4], const double f[3],
                      const double lower[4], const double upper[4], int method,
                      const double *previous, double out[PK_TENSIONS]) {
    double *T = out, *T0 = out + 4;
    minimum_norm(U, f, T0);
    double lo = -INFINITY, hi = INFINITY, biggest = 0.0;
    int flat = 0;
    for (int i = 0; i < 4; i++) {
        double a, b;
        if (h[i] > 1e-12) {
            a = (lower[i] - T0[i]) / h[i];
            b = (upper[i] - T0[i]) / h[i];
        } else if (h[i] < -1e-12) {
            a = (upper[i] - T0[i]) / h[i];
            b = (lower[i] - T0[i]) / h[i];
        } else { /* a cable orthogonal to the null space must already be within its limits */
            flat = flat || !(lower[i] <= T0[i] && T0[i] <= upper[i]);
            continue;
        }
        if (a > lo) lo = a;
        if (b < hi) hi = b;
    }
    for (int i = 0; i < 4; i++)
        if (fabs(T0[i]) > biggest) biggest = fabs(T0[i]);
    int feasible = !flat && lo <= hi + 1e-9 * (1 + biggest);
    double lam;
    if (!feasible) {
        lam = 0.5 * (lo + hi);
    } else {
        double target = 0.0;
        if (method == PK_CENTRED) {
            target = 0.5 * (lo + hi);
        } else if (method == PK_CLOSEST && previous != NULL) {
            target = 0.0;
            for (int i = 0; i < 4; i++) target += (previous[i] - T0[i]) * h[i];
        }
        /* clip to [lo, max(lo, hi)]: lo when the interval is empty within the tolerance */
        double cap = hi > lo ? hi : lo;
        lam = lo > target ? lo : target;
        if (cap < lam) lam = cap;
    }
    if (!isfinite(lam)) lam = 0.0;
    for (int i = 0; i < 4; i++) T[i] = T0[i] + lam * h[i];
    out[8] = lam;
    out[9] = lo;
    out[10] = hi;
    return feasible;
}

/* half of each cable's weight on its chord, delta_i = w L_i u_z,i (w = rho g / 2) */
static void half_weights(const double geo[PK_GEOMETRY], double w, double delta[4]) {
    for (int i = 0; i < 4; i++) delta[i] = w * geo[i] * geo[4 + 3 * i + 2];
}

/* the distribution with the heavy-cable correction: the platform end also carries half of each
 * cable's weight (f), the limits apply to the platform-end (lower) and the pulley-end (upper)
 * tension T -/+ delta; w = 0 is the massless cable */
static int distribute_weighted(const double geo[PK_GEOMETRY], const double f[3],
                               const double lower[4], const double upper[4], double w,
                               int method, const double *previous, double out[PK_TENSIONS]) {
    if (w == 0.0) return distribute(geo + 4, geo + 16, f, lower, upper, method, previous, out);
    const double *L = geo;
    double fw[3] = {f[0], f[1], f[2] + w * (L[0] + L[1] + L[2] + L[3])}, delta[4], lo[4], hi[4];
    half_weights(geo, w, delta);
    for (int i = 0; i < 4; i++) {
        lo[i] = lower[i] + delta[i];
        hi[i] = upper[i] - delta[i];
    }
    return distribute(geo + 4, geo + 16, fw, lo, hi, method, previous, out);
}

PK_API int pk_distribute(const double A[12], const double X[3], const double f[3],
                         const double lower[4], const double upper[4], double w, int method,
                         const double *previous, double out[PK_TENSIONS]) {
    double geo[PK_GEOMETRY];
    pk_geometry(A, X, geo);
    return distribute_weighted(geo, f, lower, upper, w, method, previous, out);
}

PK_API int pk_feedforward(const double robot[PK_FF_ROBOT], const double in[PK_FF_INPUT],
                          double out[PK_FF_OUTPUT]) {
    const double *A = robot, *motor_A = robot + 17, *motor_C = robot + 21, *lever = robot + 25;
    double mass = robot[12], g = robot[13], rho = robot[14], T_min = robot[15], T_max = robot[16];
    double Kw = robot[29], w = robot[30] != 0.0 ? 0.5 * rho * g : 0.0;
    const double *X = in, *V = in + 3, *a = in + 6, *omega = in + 9, *T_prev = in + 13;
    double geo[PK_GEOMETRY];
    pk_geometry(A, X, geo);
    const double *L = geo, *U = geo + 4, *h = geo + 16;
    double f[3] = {mass * a[0], mass * a[1], mass * (a[2] + g)}; /* m (a - g), g = (0, 0, -g) */
    double lower[4] = {T_min, T_min, T_min, T_min}, upper[4] = {T_max, T_max, T_max, T_max};
    double delta[4] = {0.0, 0.0, 0.0, 0.0};
    if (w != 0.0) {
        /* the cables' inertia (eq. 5's P(X) M_c): dragged by the platform from a fixed pulley, a
         * cable moves with a linear velocity profile, so a third of its mass accelerates along */
        double inertia = rho * (L[0] + L[1] + L[2] + L[3]) / 3.0;
        for (int k = 0; k < 3; k++) f[k] += inertia * a[k];
        half_weights(geo, w, delta);
    }
    double d[PK_TENSIONS];
    int feasible = distribute_weighted(geo, f, lower, upper, w, PK_CLOSEST, T_prev, d);
    double vv = V[0] * V[0] + V[1] * V[1] + V[2] * V[2];
    for (int i = 0; i < 4; i++) {
        const double *u = U + 3 * i;
        double T = d[i] < T_min ? T_min : d[i] > T_max ? T_max : d[i];
        double pulley_T = T + delta[i]; /* the pulley end carries half the cable's weight more */
        double uv = u[0] * V[0] + u[1] * V[1] + u[2] * V[2];
        double ua = u[0] * a[0] + u[1] * a[1] + u[2] * a[2];
        double L_dot = -uv, L_ddot = -ua + (vv - uv * uv) / L[i]; /* of the chord */
        /* eq. 6 (phi: the reeled-in motor angle) plus the winch damping on the rigid rate */
        double phi_dot = -L_dot / lever[i];
        out[i] = motor_A[i] * (-L_ddot / lever[i]) + motor_C[i] * phi_dot + lever[i] * pulley_T
                 + Kw * (phi_dot - omega[i]);
        out[4 + i] = pulley_T;
        out[8 + i] = T;
        out[12 + i] = h[i];
    }
    return feasible;
}

PK_API void pk_filter(int channels, int order, const double *coef, double *z, const double *x,
                      double *y) {
    for (int c = 0; c < channels; c++) {
        const double *b = coef + c * (2 * order + 1), *a = b + order; /* a[k]: a_k, k >= 1 */
        double *s = z + c * order, xc = x[c];
        if (order == 0) {
            y[c] = b[0] * xc;
            continue;
        }
        double yc = b[0] * xc + s[0];
        for (int k = 0; k < order - 1; k++) s[k] = b[k + 1] * xc - a[k + 1] * yc + s[k + 1];
        s[order - 1] = b[order] * xc - a[order] * yc;
        y[c] = yc;
    }
}

PK_API void pk_observer(const double drive[12], int order, const double *q_coef, double *q_z,
                        const double *g_coef, double *g_z, const double in[16], double state[9],
                        int project, int enabled, double out[12]) {
    const double *omega = in, *T_known = in + 4, *tau1 = in + 8, *h = in + 12;
    const double *tau_min = drive, *tau_max = drive + 4, *lever = drive + 8;
    double *u = state, *T_prev = state + 4, load[4] = {0.0, 0.0, 0.0, 0.0}, q[4], g[4];
    double *tau = out, *tau2 = out + 4, *d_hat = out + 8;
    /* u was applied over the last step (saturated by the drive) with the tension known then;
     * the first step starts from rest in equilibrium: no disturbance seen yet */
    if (state[8] != 0.0)
        for (int i = 0; i < 4; i++) {
            double applied = u[i] < tau_min[i]   ? tau_min[i]
                             : u[i] > tau_max[i] ? tau_max[i]
                                                 : u[i];
            load[i] = applied - lever[i] * T_prev[i];
        }
    for (int i = 0; i < 4; i++) T_prev[i] = T_known[i];
    state[8] = 1.0;
    pk_filter(4, order, q_coef, q_z, load, q);
    pk_filter(4, order, g_coef, g_z, omega, g);
    for (int i = 0; i < 4; i++) d_hat[i] = q[i] - g[i];
    double along = 0.0;
    if (project)
        along = fma(h[3], d_hat[3], fma(h[2], d_hat[2], fma(h[1], d_hat[1], h[0] * d_hat[0])));
    for (int i = 0; i < 4; i++) {
        tau2[i] = !enabled ? 0.0 : project ? d_hat[i] - h[i] * along : d_hat[i];
        u[i] = tau[i] = tau1[i] + tau2[i];
    }
}

PK_API void pk_observer_element(const double config[24], const int layout[PK_OBS_LAYOUT],
                                const double *q_coef, double *q_z, const double *g_coef,
                                double *g_z, double *values, double state[9]) {
    double in[16], *h = in + 12;
    const double *omega = values + layout[PK_OBS_OMEGA], *tau1 = values + layout[PK_OBS_TAU1];
    const double *known = values + layout[PK_OBS_KNOWN];
    int project = layout[PK_OBS_PROJECT];
    for (int i = 0; i < 4; i++) {
        in[i] = omega[i];
        in[8 + i] = tau1[i];
        h[i] = 0.0;
    }
    if (layout[PK_OBS_MEASURED] >= 0) { /* the model's load corrected by the load cells */
        const double *meas = values + layout[PK_OBS_MEASURED];
        const double *model = values + layout[PK_OBS_MODEL];
        for (int i = 0; i < 4; i++) in[4 + i] = (known[i] + meas[i]) - model[i];
    } else {
        for (int i = 0; i < 4; i++) in[4 + i] = known[i];
    }
    if (project) {
        double norm = 0.0;
        if (layout[PK_OBS_NULL] >= 0) {
            const double *n = values + layout[PK_OBS_NULL];
            /* summed in order without fused multiply-adds, as the Python hook does (numpy's
             * n @ n rounds as the CPU's SIMD kernel does: not the same on every machine) */
            norm = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] + n[3] * n[3]);
            if (norm > 0)
                for (int i = 0; i < 4; i++) h[i] = n[i] / norm;
        }
        if (!(norm > 0)) { /* no direction given (or a zero one): the straight-cable one at X */
            double geo[PK_GEOMETRY];
            pk_geometry(config + 12, values + layout[PK_OBS_X], geo);
            for (int i = 0; i < 4; i++) h[i] = geo[16 + i];
        }
    }
    pk_observer(config, layout[PK_OBS_ORDER], q_coef, q_z, g_coef, g_z, in, state, project,
                layout[PK_OBS_ENABLED], values + layout[PK_OBS_OUT]);
}

PK_API int pk_feedforward_element(const double robot[PK_FF_ROBOT], const double gains[2],
                                  const int layout[PK_FF_LAYOUT], double *values,
                                  double state[5]) {
    const double *X_d = values + layout[PK_FF_X_D], *V_d = values + layout[PK_FF_V_D];
    const double *A_d = values + layout[PK_FF_A_D], *X = values + layout[PK_FF_X];
    const double *V = values + layout[PK_FF_V], *omega = values + layout[PK_FF_OMEGA];
    double in[PK_FF_INPUT], out[PK_FF_OUTPUT], Kp = gains[0], Kd = gains[1];
    for (int k = 0; k < 3; k++) {
        in[k] = X[k];
        in[3 + k] = V[k];
        /* evaluated as written, one rounding per operation (no contraction under -std=c11) */
        double pd = A_d[k] + Kp * (X_d[k] - X[k]);
        in[6 + k] = pd + Kd * (V_d[k] - V[k]);
    }
    for (int i = 0; i < 4; i++) {
        in[9 + i] = omega[i];
        in[13 + i] = state[i];
    }
    int feasible = pk_feedforward(robot, in, out);
    double *tau = values + layout[PK_FF_TAU], *T_cmd = values + layout[PK_FF_T_CMD];
    double *X_est = values + layout[PK_FF_X_EST], *T_null = values + layout[PK_FF_T_NULL];
    double *T_model = values + layout[PK_FF_T_MODEL];
    for (int k = 0; k < 3; k++) X_est[k] = in[k];
    for (int i = 0; i < 4; i++) {
        tau[i] = out[i];
        T_cmd[i] = T_model[i] = out[4 + i];
        T_null[i] = out[12 + i];
        state[i] = out[8 + i];
    }
    state[4] = 1.0;
    return feasible;
}

PK_API const char *pk_layout(const char *kernel) {
    if (strcmp(kernel, "pk_observer_element") == 0) return PK_OBSERVER_SLOTS(PK_SLOT_TEXT);
    if (strcmp(kernel, "pk_feedforward_element") == 0) return PK_FEEDFORWARD_SLOTS(PK_SLOT_TEXT);
    return NULL;
}
