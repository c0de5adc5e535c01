/* The heavy cables' inverse dynamics along a prescribed platform path, for controllers
 * (cosim/robot/cable_dynamics.py through ctypes; compiled with physics/model.c, statics/ and
 * the generated variables.c into libcabledynamics by fmus/build/libraries.py).
 *
 * A cd_model holds one instance of the plant's model (a ModelData, parameters set by value
 * reference from the variable table) whose platform is prescribed to move along a reference;
 * the interior nodes move freely under model.c's own right-hand side (semi-implicit Euler), and
 * at every sub-step each cable's unstretched length is chosen so that its platform-end segment
 * pulls with the force the platform's motion needs (the segment law of model.c inverted). The
 * algorithm is described in cosim/robot/cable_dynamics.py. No allocation after cd_new, no
 * global state: one cd_model per caller. */
#ifndef CABLEPLATFORM_CABLE_DYNAMICS_H
#define CABLEPLATFORM_CABLE_DYNAMICS_H

#include <stddef.h>

#include "statics.h"

#if defined(CD_SHARED_LIBRARY) && defined(__GNUC__)
#define CD_API __attribute__((visibility("default")))
#else
#define CD_API
#endif

#define CD_ABI_VERSION 4 /* bump when cd_step, cd_control or a signature below changes */

/* Return codes. */
enum { CD_OK = 0, CD_BAD_INPUT = 1, CD_NOT_STARTED = 2, CD_FAILED = 3, CD_VELOCITY_JUMP = 4 };

typedef struct cd_model cd_model;

/* The feed-forward over one controller step (per cable). */
typedef struct {
    double phi[4];      /* motor angles at the end of the step (rad) */
    double omega[4];    /* motor speeds at the end of the step (rad/s) */
    double phi_ddot[4]; /* mean motor acceleration over the step (rad/s2) */
    double tau[4];      /* drive torques for that motion on the nominal drive (N m) */
    double load[4];     /* mean drum load as a pulley tension: tau = A phi_ddot + C omega +
                         * (r_w/n) load (N) */
    double T_pulley[4]; /* pulley-end tensions, mean over the step (N) */
    double residual;    /* largest platform-acceleration mismatch of the model (m/s2) */
    double substeps;    /* sub-steps taken */
} cd_step;

CD_API int cd_abi_version(void);
CD_API size_t cd_step_size(void);
/* A model with the table's start values (NULL when out of memory); cd_free(NULL) is a no-op. */
CD_API cd_model *cd_new(void);
CD_API void cd_free(cd_model *k);
/* The last error message (empty when none). */
CD_API const char *cd_message(const cd_model *k);
/* A Real parameter or an Integer (N_nodes) by value reference, checked as the FMU checks it. */
CD_API int cd_set_real(cd_model *k, unsigned vr, double value);
CD_API int cd_set_integer(cd_model *k, unsigned vr, int value);
/* A new platform mass or cable density for a started model (the equations read both at every
 * evaluation; its state stays as it is): the controller's model taking an estimate. */
CD_API int cd_retune(cd_model *k, unsigned vr, double value);
/* model_initialize: the static equilibrium at platform.r_start; needs N_nodes >= 1. Writes the
 * unstretched lengths at motor angle 0 into L0_start. */
CD_API int cd_start(cd_model *k, double time, double L0_start[4]);
/* The platform-end segments' tensions now (N). */
CD_API int cd_end_tensions(const cd_model *k, double T[4]);
/* Motor angles and speeds now. */
CD_API int cd_motors(const cd_model *k, double phi[4], double omega[4]);
/* One controller step of length h with the platform on X + V t + A t^2/2 (in: X, V, A, then
 * the target end tensions, 13 doubles), the end tensions' null-direction component taken from
 * the target; substeps 0: as many as the stiffest segment needs. On failure the state is left
 * as it was and cd_message says why. */
CD_API int cd_advance(cd_model *k, const double in[13], double h, int substeps, cd_step *out);
/* The state for a rollback: platform, motors, nodes and segment rest lengths and rates. */
CD_API size_t cd_state_size(const cd_model *k);
CD_API int cd_save(const cd_model *k, double *state, size_t n);
CD_API int cd_restore(cd_model *k, const double *state, size_t n);

/* The heavy-cable controller's dynamic step (cosim/control/heavy_cable.py), all of it in one
 * call: the reference's velocity-jump check, the regulated internal tension (cs_regulate on the
 * caller's statics, following its branch), the cable model's advance along the reference with
 * the end tensions' null component from those statics, and the winch servos toward the model's
 * motor angles and speeds. Reads the element's inputs and writes its outputs in place. */
typedef struct {
    /* the caller's statics, libcablestatics structs of the same layout (cd_statics_sizeof) */
    const cs_robot *robot;
    cs_warm *warm;
    cs_interval *interval;
    cs_solution *solution;
    const double *in; /* the element's inputs and outputs, never reallocated */
    double *out;
    /* where each signal starts in in[] and out[] */
    int at_X_d, at_V_d, at_A_d, at_X, at_V, at_phi, at_omega;
    int at_tau, at_T_cmd, at_X_est, at_T_null, at_T_model;
    int substeps;                /* of the cable model per step (0: as it needs) */
    double mass;                 /* platform plus the share of cable mass moving with it (kg) */
    double tension_rate;         /* largest rate of lambda (N/s) */
    double velocity_jump;        /* largest velocity change not explained by A (m/s) */
    double correction_bandwidth; /* of the slow correction of the reference by X (rad/s) */
    double Kp_w[4], Kd_w[4];     /* winch servo gains (N m/rad, N m s/rad) */
    /* the tracker feedback: dx = Kp e + Ki int(e) + Kv e_v (e = X_d - X, e_v = V_d - V) moves
     * the servos' length references by J dx (J = dL/dX at X_d), their rates by
     * J (Kp e_v + Ki e); all 0: none */
    double feedback_gain, feedback_rate, feedback_velocity; /* Kp, Ki (1/s), Kv (s) */
    double target_offset[4];     /* model's end tensions less the statics' at the start (N) */
    /* state (a rollback saves and restores these, from lam to null_direction) */
    double lam, V_prev[3], A_prev[3], correction[3], integral[3], T_platform[4],
        null_direction[4];
    double jump[3]; /* the velocity jump of a step refused with CD_VELOCITY_JUMP (m/s) */
} cd_control;

#define CD_CONTROL_STATE 21 /* doubles from lam to null_direction */

CD_API size_t cd_control_size(void);
/* cs_sizeof of the statics compiled into this library (which as cs_sizeof's). */
CD_API size_t cd_statics_sizeof(int which);
/* One controller step of length h. CD_VELOCITY_JUMP (c->jump says how large; nothing changed)
 * when the reference's velocity changes by more than velocity_jump beyond what its
 * acceleration explains; CD_FAILED when the cable model fails (cd_message; the model and c's
 * state are left as they were; the statics' warm start has moved). Where no tensions within
 * the limits give the reference's acceleration the last ones are held. */
CD_API int cd_control_step(cd_model *k, cd_control *c, double h);

#endif
