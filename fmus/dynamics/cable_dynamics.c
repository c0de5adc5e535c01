/* The heavy cables' inverse dynamics along a prescribed platform path (see cable_dynamics.h
 * and cosim/robot/cable_dynamics.py for the algorithm). The physics is model.c's: every
 * sub-step writes the state into the model's variables and calls model_outputs, which runs the
 * FMU's own right-hand side and tensions; nothing of the equations is repeated here except the
 * platform-end segment law, inverted for its rest length. */
#include "cable_dynamics.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#define NC N_CABLES
#define L0_MIN 1.0e-3 /* m: model.c's shortest admissible span */

_Static_assert(N_CABLES == 4, "the kernel's interface has four cables");

struct cd_model {
    ModelData m;
    int started, N;
    double ls[NC], ls_dot[NC]; /* segment rest lengths and their rates */
    double L0_start[NC], lever[NC];
    char message[512];
};

#define R(vr) (k->m.r[(vr)])

int cd_abi_version(void) { return CD_ABI_VERSION; }
size_t cd_step_size(void) { return sizeof(cd_step); }

cd_model *cd_new(void) {
    cd_model *k = calloc(1, sizeof *k);
    if (k) model_reset(&k->m);
    return k;
}

void cd_free(cd_model *k) { free(k); }

const char *cd_message(const cd_model *k) { return k ? k->message : "no model"; }

/* The message from a format with up to two %g (unused arguments are ignored). */
static int fail(cd_model *k, int code, const char *fmt, double a, double b) {
    snprintf(k->message, sizeof k->message, fmt, a, b);
    return code;
}

int cd_set_real(cd_model *k, unsigned vr, double value) {
    if (!k) return CD_BAD_INPUT;
    if (vr >= N_REALS || (REAL_KIND[vr] != KIND_PARAMETER && REAL_KIND[vr] != KIND_INPUT))
        return fail(k, CD_BAD_INPUT, "value reference %g is no Real parameter or input", vr, 0);
    if (model_check_real(vr, value, k->message, sizeof k->message)) return CD_BAD_INPUT;
    k->m.r[vr] = value;
    k->started = k->m.initialized = 0;
    return CD_OK;
}

int cd_retune(cd_model *k, unsigned vr, double value) {
    if (!k) return CD_BAD_INPUT;
    if (vr != VR_PLATFORM_M && vr != VR_CABLE_RHO) /* the equations read these every call */
        return fail(k, CD_BAD_INPUT, "value reference %g cannot change while the model runs",
                    vr, 0);
    if (model_check_real(vr, value, k->message, sizeof k->message)) return CD_BAD_INPUT;
    if (vr == VR_CABLE_RHO && k->N > 0 && !(value > 0.0))
        return fail(k, CD_BAD_INPUT, "cable density %g: the cable model's nodes need mass",
                    value, 0);
    k->m.r[vr] = value;
    return CD_OK;
}

int cd_set_integer(cd_model *k, unsigned vr, int value) {
    if (!k) return CD_BAD_INPUT;
    if (vr >= N_INTEGERS || INTEGER_KIND[vr] != KIND_PARAMETER)
        return fail(k, CD_BAD_INPUT, "value reference %g is no Integer parameter", vr, 0);
    if (value < INTEGER_MIN[vr] || value > INTEGER_MAX[vr]) {
        snprintf(k->message, sizeof k->message, "%s = %d is outside its range [%d, %d]",
                 INTEGER_NAMES[vr], value, INTEGER_MIN[vr], INTEGER_MAX[vr]);
        return CD_BAD_INPUT;
    }
    k->m.i[vr] = value;
    k->started = k->m.initialized = 0;
    return CD_OK;
}

static void log_error(void *ctx, int is_error, const char *message) {
    cd_model *k = ctx;
    if (is_error) snprintf(k->message, sizeof k->message, "%s", message);
}

int cd_start(cd_model *k, double time, double L0_start[4]) {
    if (!k || !L0_start) return CD_BAD_INPUT;
    k->message[0] = '\0';
    k->started = 0;
    k->N = k->m.i[VR_N_NODES];
    if (k->N < 1)
        return fail(k, CD_BAD_INPUT, "N_nodes = %g: the cable dynamics need at least one node",
                    k->N, 0);
    k->m.time = time;
    if (model_initialize(&k->m, log_error, k)) return CD_FAILED;
    for (int i = 0; i < NC; i++) {
        k->L0_start[i] = L0_start[i] = R(VR_CABLE_L0_START(i));
        k->lever[i] = R(VR_MOTOR_R_W(i)) / R(VR_MOTOR_N(i));
        k->ls[i] = k->L0_start[i] / (k->N + 1);
        k->ls_dot[i] = 0.0;
    }
    k->started = 1;
    return CD_OK;
}

/* The platform-end segment of cable i: unit vector u (last node -> platform), length and
 * length rate, for the platform at r with velocity v. */
static void end_segment(const cd_model *k, int i, const double r[3], const double v[3],
                        double u[3], double *length, double *length_dot) {
    const int j = k->N - 1;
    double d[3], len = 0.0, rate = 0.0;
    for (int a = 0; a < 3; a++) {
        d[a] = r[a] - R(VR_CABLE_NODE_R(i, j, a));
        len += d[a] * d[a];
    }
    len = sqrt(len);
    for (int a = 0; a < 3; a++) {
        u[a] = d[a] / len;
        rate += u[a] * (v[a] - R(VR_CABLE_NODE_V(i, j, a)));
    }
    *length = len;
    *length_dot = rate;
}

int cd_end_tensions(const cd_model *k, double T[4]) {
    if (!k || !T) return CD_BAD_INPUT;
    if (!k->started) return CD_NOT_STARTED;
    double r[3], v[3];
    for (int a = 0; a < 3; a++) {
        r[a] = R(VR_PLATFORM_R(a));
        v[a] = R(VR_PLATFORM_V(a));
    }
    const double EA = R(VR_CABLE_EA), c = R(VR_CABLE_C);
    for (int i = 0; i < NC; i++) {
        double u[3], len, len_dot;
        end_segment(k, i, r, v, u, &len, &len_dot);
        const double e = len - k->ls[i], f = EA * e / k->ls[i] + c * (len_dot - k->ls_dot[i]);
        T[i] = e > 0.0 ? fmax(f, 0.0) : 0.0;
    }
    return CD_OK;
}

int cd_motors(const cd_model *k, double phi[4], double omega[4]) {
    if (!k || !phi || !omega) return CD_BAD_INPUT;
    for (int i = 0; i < NC; i++) {
        phi[i] = R(VR_MOTOR_PHI(i));
        omega[i] = R(VR_MOTOR_OMEGA(i));
    }
    return CD_OK;
}

static double det3(const double a[3], const double b[3], const double c[3]) {
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
           a[2] * (b[0] * c[1] - b[1] * c[0]);
}

/* End-segment tensions f that give the platform (at r, v) the acceleration a, with the
 * null-direction component of target: the least-norm solution of sum_i f_i u_i = need plus
 * the null direction (the cofactors of [u_1..u_4]). Returns 1 when the directions are
 * degenerate. */
static int end_tensions_for(const cd_model *k, double u[NC][3], const double r[3],
                            const double v[3], const double a[3], const double target[NC],
                            double f[NC], double length[NC], double length_dot[NC]) {
    const double rho = R(VR_CABLE_RHO), g = R(VR_G);
    double mass = R(VR_PLATFORM_M), ls_sum = 0.0, ls_dot_sum = 0.0;
    for (int i = 0; i < NC; i++) {
        end_segment(k, i, r, v, u[i], &length[i], &length_dot[i]);
        ls_sum += 0.5 * rho * k->ls[i];
        ls_dot_sum += k->ls_dot[i];
    }
    mass += ls_sum;
    const double mass_dot = 0.5 * rho * ls_dot_sum;
    double need[3];
    /* the transverse damping's pull on the platform, as the last model_outputs left it (one
     * sub-step old: it changes with the nodes' slow relative motion only) */
    for (int b = 0; b < 3; b++)
        need[b] = -mass * (a[b] + (b == 2 ? g : 0.0)) - mass_dot * v[b] +
                  R(VR_PLATFORM_F_TRANSVERSE(b));
    /* (U^T U) y = need by the adjugate (symmetric 3x3), f = U y */
    double M[3][3] = {{0}};
    for (int i = 0; i < NC; i++)
        for (int p = 0; p < 3; p++)
            for (int q = 0; q < 3; q++) M[p][q] += u[i][p] * u[i][q];
    const double det = det3(M[0], M[1], M[2]);
    if (!(fabs(det) > 0.0) || !isfinite(det)) return 1;
    double y[3];
    for (int c = 0; c < 3; c++) {
        double col[3][3];
        memcpy(col, M, sizeof col);
        for (int p = 0; p < 3; p++) col[p][c] = need[p];
        y[c] = det3(col[0], col[1], col[2]) / det;
    }
    static const int minor[NC][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
    double n[NC], nn = 0.0, dot = 0.0;
    for (int i = 0; i < NC; i++) {
        n[i] = (i % 2 ? -1.0 : 1.0) * det3(u[minor[i][0]], u[minor[i][1]], u[minor[i][2]]);
        nn += n[i] * n[i];
        f[i] = u[i][0] * y[0] + u[i][1] * y[1] + u[i][2] * y[2];
    }
    nn = sqrt(nn);
    if (!(nn > 0.0)) return 1;
    for (int i = 0; i < NC; i++) {
        n[i] /= nn;
        dot += n[i] * (target[i] - f[i]);
    }
    for (int i = 0; i < NC; i++) f[i] += n[i] * dot;
    return 0;
}

int cd_advance(cd_model *k, const double in[13], double h, int substeps, cd_step *out) {
    if (!k || !in || !out) return CD_BAD_INPUT;
    if (!k->started) return fail(k, CD_NOT_STARTED, "the cable model is not started", 0, 0);
    if (!(h > 0.0) || !isfinite(h) || substeps < 0)
        return fail(k, CD_BAD_INPUT, "step h = %g s, substeps = %g: need h > 0, substeps >= 0",
                    h, substeps);
    for (int q = 0; q < 13; q++)
        if (!isfinite(in[q]))
            return fail(k, CD_BAD_INPUT, "input %g of the cable model is %g (not finite)", q,
                        in[q]);
    const double *X = in, *V = in + 3, *A = in + 6, *target = in + 9;
    const int N = k->N, segments = N + 1;
    const double EA = R(VR_CABLE_EA), c = R(VR_CABLE_C), T_min = R(VR_CABLE_T_MIN);
    double ls_min = k->ls[0];
    for (int i = 1; i < NC; i++) ls_min = fmin(ls_min, k->ls[i]);
    double n_sub = substeps;
    if (!substeps) {
        n_sub = ceil(h * 2.0 * sqrt(EA / R(VR_CABLE_RHO)) / ls_min);
        if (!(n_sub >= 1.0)) n_sub = 1.0;
        if (!(n_sub <= 1e6))
            return fail(k, CD_FAILED, "the cable model needs %g sub-steps for h = %g s", n_sub, h);
    }
    const int n = (int)n_sub;
    const double dt = h / n;
    double saved[NX_MAX + 2 * NC + 3]; /* cd_state_size at N_MAX_NODES */
    const size_t n_state = cd_state_size(k);
    cd_save(k, saved, n_state);
    double omega0[NC], load[NC] = {0}, pulley[NC] = {0}, residual = 0.0;
    for (int i = 0; i < NC; i++) omega0[i] = R(VR_MOTOR_OMEGA(i));
    for (int s = 0; s < n; s++) {
        const double t = s * dt;
        double r[3], v[3], u[NC][3], f[NC], length[NC], length_dot[NC];
        for (int a = 0; a < 3; a++) {
            r[a] = X[a] + V[a] * t + 0.5 * A[a] * t * t;
            v[a] = V[a] + A[a] * t;
            R(VR_PLATFORM_R(a)) = r[a];
            R(VR_PLATFORM_V(a)) = v[a];
        }
        if (end_tensions_for(k, u, r, v, A, target, f, length, length_dot)) {
            cd_restore(k, saved, n_state);
            return fail(k, CD_FAILED, "the cables' end segments are degenerate at t + %g s",
                        t, 0);
        }
        /* each segment law inverted for l_s, implicit in its rate: a quadratic in l_s */
        const double a2 = c / dt;
        for (int i = 0; i < NC; i++) {
            const double g = fmax(f[i], T_min), prev = k->ls[i];
            const double a1 = g + EA - c * length_dot[i] - c * prev / dt, a0 = -EA * length[i];
            double ls;
            if (a2 == 0.0) {
                ls = -a0 / a1;
            } else {
                const double disc = a1 * a1 - 4.0 * a2 * a0;
                ls = (-a1 + (disc >= 0.0 ? sqrt(disc) : NAN)) / (2.0 * a2);
            }
            if (!(ls * segments >= L0_MIN) || !isfinite(ls)) {
                cd_restore(k, saved, n_state);
                return fail(k, CD_FAILED, "cable %g: no unstretched length gives its end "
                            "tension %g N (reeled in completely or not finite)", i + 1, g);
            }
            k->ls[i] = ls;
            k->ls_dot[i] = (ls - prev) / dt;
            R(VR_MOTOR_PHI(i)) = (k->L0_start[i] - segments * ls) / k->lever[i];
            R(VR_MOTOR_OMEGA(i)) = -segments * k->ls_dot[i] / k->lever[i];
        }
        model_outputs(&k->m); /* the FMU's right-hand side and tensions, at tau = 0 */
        for (int a = 0; a < 3; a++) {
            const double mismatch = fabs(R(VR_PLATFORM_A(a)) - A[a]);
            residual = mismatch > residual ? mismatch : residual;
            if (!isfinite(mismatch)) residual = mismatch;
        }
        if (!isfinite(residual)) {
            cd_restore(k, saved, n_state);
            return fail(k, CD_FAILED, "the cable model diverged at t + %g s (sub-step %g)", t, s);
        }
        for (int i = 0; i < NC; i++) {
            /* the drive's load: A omega_dot = tau - C omega + Q (at tau = 0) */
            load[i] = load[i] - (R(VR_MOTOR_A(i)) * R(VR_MOTOR_ALPHA(i)) +
                                 R(VR_MOTOR_C(i)) * R(VR_MOTOR_OMEGA(i)));
            pulley[i] += R(VR_CABLE_T_PULLEY(i));
            for (int j = 0; j < N; j++)
                for (int a = 0; a < 3; a++) {
                    double *vel = &R(VR_CABLE_NODE_V(i, j, a));
                    *vel += dt * R(VR_CABLE_NODE_A(i, j, a));
                    R(VR_CABLE_NODE_R(i, j, a)) += dt * *vel;
                }
        }
    }
    for (int i = 0; i < NC; i++) {
        const double omega = R(VR_MOTOR_OMEGA(i));
        out->phi[i] = R(VR_MOTOR_PHI(i));
        out->omega[i] = omega;
        out->load[i] = load[i] / (n * k->lever[i]);
        out->phi_ddot[i] = (omega - omega0[i]) / h;
        out->tau[i] = R(VR_MOTOR_A(i)) * out->phi_ddot[i] + R(VR_MOTOR_C(i)) * omega +
                      k->lever[i] * out->load[i];
        out->T_pulley[i] = pulley[i] / n;
    }
    out->residual = residual;
    out->substeps = n;
    k->m.time += h;
    return CD_OK;
}

/* State layout: the platform's r and v interleaved by axis (6), then per cable phi, omega, its
 * nodes' r and v interleaved by node and axis (6 N), ls, ls_dot; last the transverse damping's
 * pull on the platform that the next sub-step uses (3). */
size_t cd_state_size(const cd_model *k) {
    return k ? (size_t)(14 + 6 * NC * k->N + 2 * NC + 3) : 0;
}

int cd_save(const cd_model *k, double *x, size_t n) {
    if (!k || !x || n != cd_state_size(k)) return CD_BAD_INPUT;
    for (int a = 0; a < 3; a++) {
        *x++ = R(VR_PLATFORM_R(a));
        *x++ = R(VR_PLATFORM_V(a));
    }
    for (int i = 0; i < NC; i++) {
        *x++ = R(VR_MOTOR_PHI(i));
        *x++ = R(VR_MOTOR_OMEGA(i));
        for (int j = 0; j < k->N; j++)
            for (int a = 0; a < 3; a++) {
                *x++ = R(VR_CABLE_NODE_R(i, j, a));
                *x++ = R(VR_CABLE_NODE_V(i, j, a));
            }
        *x++ = k->ls[i];
        *x++ = k->ls_dot[i];
    }
    for (int a = 0; a < 3; a++) *x++ = R(VR_PLATFORM_F_TRANSVERSE(a));
    return CD_OK;
}

int cd_restore(cd_model *k, const double *x, size_t n) {
    if (!k || !x || n != cd_state_size(k)) return CD_BAD_INPUT;
    for (int a = 0; a < 3; a++) {
        R(VR_PLATFORM_R(a)) = *x++;
        R(VR_PLATFORM_V(a)) = *x++;
    }
    for (int i = 0; i < NC; i++) {
        R(VR_MOTOR_PHI(i)) = *x++;
        R(VR_MOTOR_OMEGA(i)) = *x++;
        for (int j = 0; j < k->N; j++)
            for (int a = 0; a < 3; a++) {
                R(VR_CABLE_NODE_R(i, j, a)) = *x++;
                R(VR_CABLE_NODE_V(i, j, a)) = *x++;
            }
        k->ls[i] = *x++;
        k->ls_dot[i] = *x++;
    }
    for (int a = 0; a < 3; a++) R(VR_PLATFORM_F_TRANSVERSE(a)) = *x++;
    return CD_OK;
}

size_t cd_control_size(void) { return sizeof(cd_control); }

size_t cd_statics_sizeof(int which) { return cs_sizeof(which); }

int cd_control_step(cd_model *k, cd_control *c, double h) {
    if (!k || !c || !c->in || !c->out || !c->robot || !c->warm || !c->interval || !c->solution)
        return CD_BAD_INPUT;
    const double *in = c->in, *X_d = in + c->at_X_d, *V_d = in + c->at_V_d;
    const double *A_d = in + c->at_A_d, *X = in + c->at_X, *phi = in + c->at_phi;
    const double *omega = in + c->at_omega, *V = in + c->at_V;
    /* a velocity jump asks the cables for an infinite force */
    int jumps = 0;
    for (int a = 0; a < 3; a++) {
        c->jump[a] = V_d[a] - c->V_prev[a] - 0.5 * h * (A_d[a] + c->A_prev[a]);
        jumps |= fabs(c->jump[a]) > c->velocity_jump;
    }
    if (jumps) return CD_VELOCITY_JUMP;
    const cd_control before = *c; /* a failing model puts the state back */
    double X_ref[3], force[3];
    for (int a = 0; a < 3; a++) {
        if (c->correction_bandwidth > 0.0)
            c->correction[a] += c->correction_bandwidth * (X_d[a] - X[a]) * h;
        X_ref[a] = c->correction_bandwidth > 0.0 ? X_d[a] + c->correction[a] : X_d[a];
        force[a] = -c->mass * A_d[a];
    }
    /* lambda toward the most robust point; nothing feasible: hold the last tensions */
    int used;
    double lam = c->lam;
    if (cs_regulate(c->robot, X_ref, force, 1, &lam, c->tension_rate * h, 1, c->warm,
                    c->interval, c->solution, &used) == CS_OK) {
        c->lam = lam;
        memcpy(c->T_platform, c->solution->T_platform, sizeof c->T_platform);
        memcpy(c->null_direction, c->solution->null_direction, sizeof c->null_direction);
    }
    double model_in[13], phi_ref[NC], omega_ref[NC];
    for (int a = 0; a < 3; a++) {
        model_in[a] = X_ref[a];
        model_in[3 + a] = V_d[a];
        model_in[6 + a] = A_d[a];
    }
    for (int i = 0; i < NC; i++) {
        model_in[9 + i] = c->T_platform[i] + c->target_offset[i];
        phi_ref[i] = R(VR_MOTOR_PHI(i)); /* the servo's references: the model now */
        omega_ref[i] = R(VR_MOTOR_OMEGA(i));
    }
    cd_step ff;
    const int status = cd_advance(k, model_in, h, c->substeps, &ff);
    if (status) {
        *c = before;
        return status;
    }
    memcpy(c->V_prev, V_d, sizeof c->V_prev);
    memcpy(c->A_prev, A_d, sizeof c->A_prev);
    /* the tracker feedback: lengths longer by dL are motor angles smaller by dL / lever */
    double dL[NC] = {0}, dL_dot[NC] = {0};
    if (c->feedback_gain != 0.0 || c->feedback_rate != 0.0 || c->feedback_velocity != 0.0) {
        double dx[3], dx_dot[3];
        for (int a = 0; a < 3; a++) {
            const double e = X_d[a] - X[a], e_v = V_d[a] - V[a];
            c->integral[a] += c->feedback_rate * h * e;
            dx[a] = c->feedback_gain * e + c->integral[a] + c->feedback_velocity * e_v;
            dx_dot[a] = c->feedback_gain * e_v + c->feedback_rate * e;
        }
        for (int i = 0; i < NC; i++) {
            double u[3], n = 0.0; /* dL_i/dX: the unit vector from pulley i to X_d */
            for (int a = 0; a < 3; a++) {
                u[a] = X_d[a] - c->robot->pulley[i][a];
                n += u[a] * u[a];
            }
            n = sqrt(n);
            for (int a = 0; a < 3; a++) {
                dL[i] += u[a] / n * dx[a];
                dL_dot[i] += u[a] / n * dx_dot[a];
            }
        }
    }
    double *out = c->out;
    for (int i = 0; i < NC; i++) {
        const double phi_servo = phi_ref[i] - dL[i] / k->lever[i];
        const double omega_servo = omega_ref[i] - dL_dot[i] / k->lever[i];
        out[c->at_tau + i] = ff.tau[i] + c->Kp_w[i] * (phi_servo - phi[i]) +
                             c->Kd_w[i] * (omega_servo - omega[i]);
        out[c->at_T_cmd + i] = ff.load[i];
        out[c->at_T_null + i] = c->null_direction[i];
        out[c->at_T_model + i] = ff.T_pulley[i];
    }
    for (int a = 0; a < 3; a++) out[c->at_X_est + a] = X[a];
    return CD_OK;
}
