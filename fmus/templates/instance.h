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

#define POSITIVE(n) ((n) > 0 ? (n) : 1)
#define HAS_EVENTS (NMODES > 0 || TIME_EVENTS)  /* model_event is called at events */

enum { STATUS_OK = 0, STATUS_WARNING = 1, STATUS_DISCARD = 2, STATUS_ERROR = 3 };

typedef enum {
    MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_EVENT, MODE_CONTINUOUS, MODE_STEP, MODE_TERMINATED
} Mode;

/* Everything that makes up the FMU state (copied by get/set FMU state). */
typedef struct {
    double r[N_REAL_VR];
    int ip[POSITIVE(NIP + NMODES)];
    int computed;        /* outputs, derivatives and event indicators are up to date */
    int state_computed;  /* states hold model_initial_state of the current parameters */
    Mode mode;
    double step_size;    /* CS: the integrator's next step proposal (s) */
    double tolerance;    /* CS: relative and absolute tolerance of the integrator */
    double next_time;    /* the next time event (s), INFINITY: none */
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
    double *work;        /* integrator work space */
    int *ipiv;
    double *x_start, *x_mid, *z_start, *z_mid;  /* event location in doStep */
} Instance;

Instance *instance_new(const char *name, int co_simulation, LogFunction log, int logging_on);
void instance_free(Instance *inst);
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
void instance_update(Instance *inst);  /* outputs, derivatives, event indicators */
int instance_event_update(Instance *inst);  /* at an event: 1 | 2 if modes (or discrete states) | states changed */
int instance_do_step(Instance *inst, double t, double h);

#endif
