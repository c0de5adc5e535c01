/* CablePlatform: the physics core's interface (no FMI types here; the glue is glue.c). */
#ifndef CABLEPLATFORM_MODEL_H
#define CABLEPLATFORM_MODEL_H

#include <stddef.h>
#include "variables.h"

/* Kinds of variables (generated REAL_KIND etc. use these numbers: fmus/build/codegen.py KIND). */
enum { KIND_PARAMETER = 0, KIND_CALCULATED = 1, KIND_INPUT = 2, KIND_STATE = 3, KIND_COMPUTED = 4 };

/* Size of the compact state vector: platform r, v (6), motor phi, omega (8), the three energy
 * integrals (3), then per cable the N active nodes' positions and velocities (6 N). */
#define X_PR 0
#define X_PV 3
#define X_PHI 6
#define X_OMEGA 10
#define X_MOTOR_WORK 14
#define X_EXTERNAL_WORK 15
#define X_DISSIPATED 16
#define X_NODES 17
#define NX_MAX (X_NODES + 6 * N_CABLES * N_MAX_NODES)

/* Everything the model is: values of all variables (by value reference) and the time.
 * Fixed size and pointer-free, so an FMU state is a plain copy. */
typedef struct {
    double r[N_REALS];
    int i[N_INTEGERS];
    int b[N_BOOLEANS];
    double time;
    int initialized;   /* the static equilibrium has been solved for the current parameters */
    int outputs_valid; /* outputs match the current states and inputs */
} ModelData;

/* Message sink for the model (the glue forwards it to the FMI logger). */
typedef void (*ModelLog)(void *ctx, int is_error, const char *message);

void model_reset(ModelData *m);
/* Checks one parameter or input value before it is stored; 0 = ok, else msg is filled. */
int model_check_real(unsigned vr, double value, char *msg, size_t n);
/* Validates all parameters, solves the static equilibrium at platform.r_start and sets states,
 * calculated parameters, holding torques and outputs. 0 = ok. */
int model_initialize(ModelData *m, ModelLog log, void *ctx);
/* Model Exchange: derivative variables from the state variables (and inputs). 0 = ok. */
int model_derivatives(ModelData *m, char *msg, size_t n);
/* Co-Simulation: advances the state by h with fixed-step RK4 sub-steps. 0 = ok; on failure the
 * state is left as it was before the call. */
int model_do_step(ModelData *m, double h, char *msg, size_t n);
/* Outputs (tensions, sag, energy, ...) from the current states and inputs. */
void model_outputs(ModelData *m);

#endif
