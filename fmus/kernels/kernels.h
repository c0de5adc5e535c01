/* The loop elements' per-step arithmetic: one platform pose of the four-cable robot on straight
 * massless cables (the geometry, the tension distribution T = T0 + lambda h, the paper's
 * feed-forward step of eqs. 6 and 10) and the disturbance observer's filters and step.
 *
 * Compiled alone into libcablekernels (cosim/robot/kernels.py loads it through ctypes): the
 * elements run these few dozen operations at every communication step, where Python's
 * per-operation cost is a hundred times the arithmetic. Plain arrays in, plain arrays out, no
 * allocation, no global state: every function is reentrant. Bad numbers (a pose on a pulley,
 * NaN) give NaN results, never a crash.
 *
 * Conventions (cosim/robot/camera_robot.py): u_i is the unit vector from the platform X to the
 * pulley A_i, W = [u_1 .. u_4] maps tensions to the force on the platform, W T = f; h is the unit
 * null vector of W (cofactors, h_1 > 0); T0 = W^T (W W^T)^-1 f by Cramer's rule. */
#ifndef CABLECAM_KERNELS_H
#define CABLECAM_KERNELS_H

#if defined(PK_SHARED_LIBRARY) && defined(__GNUC__)
#define PK_API __attribute__((visibility("default")))
#else
#define PK_API
#endif

#define PK_ABI_VERSION 3 /* bump when an array layout or a function below changes (Python checks) */

/* The layouts of the arrays, in doubles. */
#define PK_GEOMETRY 20     /* L[4], U[4][3], h[4] */
#define PK_TENSIONS 11     /* T[4], T0[4], lambda, lo, hi */
#define PK_FF_ROBOT 31     /* pulleys[4][3], mass, g, rho, T_min, T_max, A[4], C[4], lever[4],
                              Kw, cable weight (0 or 1) */
#define PK_FF_INPUT 17     /* X[3], V[3], a[3] (commanded acceleration), omega[4], T_prev[4] */
#define PK_FF_OUTPUT 16    /* tau[4], pulley-end T[4], chord T[4] (the next T_prev), h[4] */

enum pk_method { PK_MIN_NORM = 0, PK_CENTRED = 1, PK_CLOSEST = 2 };

PK_API int pk_abi_version(void);

/* Chords, unit vectors and null vector at X for the pulleys A (4 rows x, y, z). */
PK_API void pk_geometry(const double A[12], const double X[3], double out[PK_GEOMETRY]);

/* T = T0 + lambda h with lambda on the exact interval where lower <= T <= upper, chosen by
 * method (closest: to previous, which may be NULL otherwise). w = rho g / 2 > 0 adds the
 * heavy-cable correction: the platform end also carries half of each cable's weight (added to
 * f) and the limits apply to the platform-end (lower) and pulley-end (upper) tensions
 * T -/+ w L_i u_z,i; w = 0: massless cables. Returns 1 when feasible; an infeasible pose gets
 * the middle of the empty interval (0 where that is not finite). */
PK_API int pk_distribute(const double A[12], const double X[3], const double f[3],
                         const double lower[4], const double upper[4], double w, int method,
                         const double *previous, double out[PK_TENSIONS]);

/* The paper controller's step after its PD law: the cable force m (a - g) plus the cables'
 * inertia (a third of their mass) when cable weight is on, distributed closest to T_prev with
 * the heavy-cable limits, clipped to [T_min, T_max]; the drive torques of eq. 6 for the chord's
 * rates plus the winch damping Kw (phi_dot_ref - omega). Returns the feasibility. */
PK_API int pk_feedforward(const double robot[PK_FF_ROBOT], const double in[PK_FF_INPUT],
                          double out[PK_FF_OUTPUT]);

/* The disturbance observer's filters: one step of a bank of discrete filters b(q)/a(q) in
 * direct form II transposed, channels x (2 order + 1) coefficients per channel (b_0 .. b_n,
 * a_1 .. a_n; a_0 = 1) and channels x order states z, updated in place. Each channel rounds as
 * the textbook recursion does, one multiply or add at a time. */
PK_API void pk_filter(int channels, int order, const double *coef, double *z, const double *x,
                      double *y);

/* The observer of eqs. (11)-(13) on four drives (cosim/control/observer.py):
 * d_hat = Q [sat(u) - lever T_prev] - (Q/Gn) [omega], tau2 = (I - h h^T) d_hat when project,
 * u = tau1 + tau2 (tau2 = 0 when not enabled). in: omega[4], T_known[4], tau1[4], h[4] (unit);
 * drive: tau_min[4], tau_max[4], lever[4]; state: u[4], T_prev[4], started (0 or 1: the first
 * step sees no load); Q and Q/Gn as pk_filter's banks of four channels of the same order.
 * out: tau[4] (= u), tau2[4], d_hat[4]. The projection's dot product is a chain of fused
 * multiply-adds (as numpy's OpenBLAS dot on CPUs with FMA). */
PK_API void pk_observer(const double drive[12], int order, const double *q_coef, double *q_z,
                        const double *g_coef, double *g_z, const double in[16], double state[9],
                        int project, int enabled, double out[12]);

/* Where a loop element's kernel finds its ports: offsets (in doubles) into the element's value
 * array (its inputs, then its outputs, each stem's scalars in a row), -1 for a port not read.
 * Each layout is one table of slots (identifier, name, size in doubles; size 0: an integer
 * switch, not an offset) from which both its enum and the names pk_layout returns are made, so
 * the Python side binds ports to slots by name and checks them at load (cosim/control/
 * compiled_step.py). */
#define PK_OBSERVER_SLOTS(SLOT)                                                                 \
    SLOT(PK_OBS_ORDER, order, 0)       /* the order of the Q and Q/Gn filters */               \
    SLOT(PK_OBS_PROJECT, project, 0)   /* 1: remove the null-space component of tau2 */        \
    SLOT(PK_OBS_ENABLED, enabled, 0)   /* 0: tau2 = 0 (still estimating d_hat) */              \
    SLOT(PK_OBS_OMEGA, omega, 4)                                                               \
    SLOT(PK_OBS_TAU1, tau1, 4)                                                                 \
    SLOT(PK_OBS_KNOWN, known, 4)       /* the known tension (T_cmd or T_meas) */               \
    SLOT(PK_OBS_MEASURED, measured, 4) /* with MODEL: known = (KNOWN + MEASURED) - MODEL */    \
    SLOT(PK_OBS_MODEL, model, 4)                                                               \
    SLOT(PK_OBS_NULL, null, 4)         /* a null direction, normalized here, or -1 */          \
    SLOT(PK_OBS_X, X, 3)               /* the straight-cable null vector there (NULL -1 or 0) */ \
    SLOT(PK_OBS_OUT, out, 12)          /* tau[4], tau2[4], d_hat[4] in a row */

#define PK_FEEDFORWARD_SLOTS(SLOT)                                                              \
    SLOT(PK_FF_X_D, X_d, 3) SLOT(PK_FF_V_D, V_d, 3) SLOT(PK_FF_A_D, A_d, 3)                     \
    SLOT(PK_FF_X, X, 3) SLOT(PK_FF_V, V, 3) SLOT(PK_FF_OMEGA, omega, 4) /* inputs */            \
    SLOT(PK_FF_TAU, tau, 4) SLOT(PK_FF_T_CMD, T_cmd, 4) SLOT(PK_FF_X_EST, X_est, 3)             \
    SLOT(PK_FF_T_NULL, T_null, 4) SLOT(PK_FF_T_MODEL, T_model, 4) /* outputs */

#define PK_SLOT_ENUM(id, name, size) id,
#define PK_SLOT_TEXT(id, name, size) #name ":" #size " "

enum pk_observer_layout { PK_OBSERVER_SLOTS(PK_SLOT_ENUM) PK_OBS_LAYOUT };
enum pk_feedforward_layout { PK_FEEDFORWARD_SLOTS(PK_SLOT_ENUM) PK_FF_LAYOUT };

/* The slots of the layout of the kernel named (e.g. "pk_observer_element"), in order, as
 * "name:size name:size ..."; NULL for a kernel without a layout. */
PK_API const char *pk_layout(const char *kernel);

/* pk_observer reading its inputs from and writing its outputs into a loop element's value
 * array (cosim/control/observer.py): one call per step. config: drive[12] as pk_observer's,
 * then the pulleys[12] (4 rows x, y, z) for the straight-cable null vector. A given null
 * direction n is n / sqrt(n.n) with the dot product a chain of fused multiply-adds (numpy's
 * OpenBLAS dot on CPUs with FMA). */
PK_API void pk_observer_element(const double config[24], const int layout[PK_OBS_LAYOUT],
                                const double *q_coef, double *q_z, const double *g_coef,
                                double *g_z, double *values, double state[9]);

/* The paper controller's whole step on a loop element's value array (cosim/control/
 * feedforward.py, tracker measurement): the PD acceleration a = A_d + Kp (X_d - X) + Kd (V_d - V)
 * (gains: Kp, Kd), then pk_feedforward from state[0:4] = the last chord tensions, which it
 * replaces (state[4] = 1: started). Writes tau, T_cmd = T_model (pulley end), X_est = X and the
 * null vector T_null; returns the feasibility. */
PK_API int pk_feedforward_element(const double robot[PK_FF_ROBOT], const double gains[2],
                                  const int layout[PK_FF_LAYOUT], double *values,
                                  double state[5]);

#endif
