/* The state of one FMU instance, shared by the FMI 2 and FMI 3 wrappers (fmi2.c, fmi3.c).
   Real variables live in one array indexed by value reference (see model_config.h,
   which the exporter generates): time, inputs, outputs, real parameters, real discrete
   states, states, derivatives, event indicators; integer parameters and then the model's
   modes (integer discrete states) follow in their own array. */
#ifndef COSIM_INSTANCE_H
#define COSIM_INSTANCE_H

#include <stddef.h>
#include "model_config.h"
#include "model.h"
#include "solver.h"

#define POSITIVE(n) ((n) > 0 ? (n) : 1)
#define HAS_EVENTS (NMODES > 0 || TIME_EVENTS)  /* model_event is called at events */

enum { STATUS_OK = 0, STATUS_WARNING = 1, STATUS_DISCARD = 2, STATUS_ERROR = 3 };
enum { COMPUTED_Y = 1, COMPUTED_DX = 2, COMPUTED_Z = 4, COMPUTED_ALL = 7 };

typedef enum {
    MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_EVENT, MODE_CONTINUOUS, MODE_STEP, MODE_TERMINATED
} Mode;

/* Everything that makes up the FMU state (copied by get/set FMU state). */
typedef struct {
    double r[N_REAL_VR];
    int ip[POSITIVE(NIP + NMODES)];
    int computed;        /* COMPUTED_* flags: which of outputs, derivatives, event indicators are up to date */
    int state_computed;  /* states hold model_initial_state of the current parameters */
    Mode mode;
    double step_size;    /* CS: the integrator's next step proposal (s) */
    double first_step;   /* CS: the proposal after the first step of the last doStep that began
                            with an input jump (s), 0: none */
    double u_end[POSITIVE(NU)];  /* CS: the inputs the last doStep ended with */
    double tolerance;    /* CS: relative and absolute tolerance of the integrator */
    double next_time;    /* the next time event (s), INFINITY: none */
    double du[POSITIVE(NU)];  /* CS: first derivatives of the inputs (per s), set by the importer */
    double t_input;      /* CS: the time the inputs U hold for (the last communication point) */
    int ramp;            /* CS: some du is not zero: inside doStep u(t) = U + du (t - t_input) */
    /* CS: the integrator's work spaces, with the Jacobian it keeps across doSteps
       (part of the FMU state, so that a step from a restored state repeats exactly) */
    double work[SOLVER_WORK_SIZE(POSITIVE(NX))];
    int iwork[SOLVER_IWORK_SIZE(POSITIVE(NX))];
} ModelData;

struct Instance;
typedef void (*LogFunction)(struct Instance *inst, int status, const char *category, const char *message);

typedef struct Instance {
    ModelData d;
    char *name;
    int co_simulation;
    int logging_on;
    LogFunction log;
    const void *callbacks;     /* FMI 2: the fmi2CallbackFunctions */
    void *environment;         /* FMI 3: instance environment and log callback */
    void (*log_message)(void);
    double *x_start, *x_mid, *z_start, *z_mid;  /* event location in doStep */
    double *u_step;      /* the inputs at a time inside doStep (NU) */
    double *r_plus, *r_minus;  /* directional derivatives: the real array moved along the seed */
    double *jac;         /* HAS_JACOBIAN: model_jacobian at jac_key's values, when jac_valid */
    double *jac_key;     /* the real array (N_REAL_VR) jac was computed at */
    int *jac_ip_key;     /* and the integer parameters and modes */
    int jac_valid;
    int stepping;        /* inside doStep */
    /* FMI 3 intermediate update: called inside doStep at each new time the integrator
       evaluates the model at, so that the importer sets the inputs for that time */
    void (*intermediate)(struct Instance *inst, double t);
    void (*intermediate_callback)(void);  /* FMI 3: the importer's fmi3IntermediateUpdateCallback */
    double t_intermediate;
} Instance;

Instance *instance_new(const char *name, int co_simulation, LogFunction log, int logging_on);
void instance_free(Instance *inst);
void instance_log_derivatives(Instance *inst);  /* at instantiation: exact partials or differences */
void instance_reset(Instance *inst);
void instance_log(Instance *inst, int status, const char *category, const char *format, ...);

int instance_get_real(Instance *inst, unsigned vr, double *value);
int instance_set_real(Instance *inst, unsigned vr, double value);
int instance_get_integer(Instance *inst, unsigned vr, int *value);
int instance_set_integer(Instance *inst, unsigned vr, int value);

int instance_enter_initialization(Instance *inst, double start_time, int tolerance_defined, double tolerance);
int instance_exit_initialization(Instance *inst);
void instance_set_time(Instance *inst, double t);
void instance_set_states(Instance *inst, const double *x);
void instance_update(Instance *inst);  /* outputs, derivatives, event indicators (all of them) */
int instance_event_update(Instance *inst);  /* at an event: 1 | 2 if modes (or discrete states) | states changed */
int instance_do_step(Instance *inst, double t, double h);
int instance_set_input_derivative(Instance *inst, unsigned vr, int order, double value);

/* Directional derivative (directional.c): sensitivity[i] = sum_j d unknown_i / d known_j seed[j]
   at the current time, states and inputs; knowns: states and inputs, unknowns: outputs,
   derivatives and states. */
int instance_directional_derivative(Instance *inst, const unsigned *unknowns, size_t n_unknowns,
                                    const unsigned *knowns, size_t n_knowns, const double *seed,
                                    double *sensitivity);
/* HAS_JACOBIAN: the model's partials at the instance's current values (computed when any of
   time, inputs, parameters, discrete states, states or modes changed): (NY + NX) x (NX + NU),
   row-major, rows [y, dx], columns [x, u]. */
const double *instance_jacobian(Instance *inst);
/* The first time derivatives of outputs (or states) vrs along the current trajectory. */
int instance_output_derivatives(Instance *inst, const unsigned *vrs, size_t n, double *values);

#endif
