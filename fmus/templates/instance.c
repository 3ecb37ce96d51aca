/* See instance.h. */
#include "instance.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "solver.h"

#define TIME (inst->d.r[VR_TIME])
#define U (inst->d.r + VR_U)
#define Y (inst->d.r + VR_Y)
#define RP (inst->d.r + VR_RP)
#define X (inst->d.r + VR_X)
#define DX (inst->d.r + VR_DX)
#define Z (inst->d.r + VR_Z)

void instance_log(Instance *inst, int status, const char *category, const char *format, ...) {
    if (!inst->log || (!inst->logging_on && status < STATUS_ERROR)) return;
    char message[1024];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->log(inst, status, category, message);
}

void instance_reset(Instance *inst) {
    memset(&inst->d, 0, sizeof inst->d);
    for (int i = 0; i < NU; i++) U[i] = U_START[i];
    for (int i = 0; i < NRP; i++) RP[i] = RP_START[i];
    for (int i = 0; i < NIP; i++) inst->d.ip[i] = IP_START[i];
    inst->d.mode = MODE_INSTANTIATED;
    inst->d.tolerance = DEFAULT_TOLERANCE;
    inst->d.next_time = INFINITY;
}

Instance *instance_new(const char *name, int co_simulation, LogFunction log, int logging_on) {
    Instance *inst = calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->name = malloc(strlen(name ? name : "") + 1);
    inst->x_start = calloc(POSITIVE(NX), sizeof(double));
    inst->x_mid = calloc(POSITIVE(NX), sizeof(double));
    inst->z_start = calloc(POSITIVE(NZ), sizeof(double));
    inst->z_mid = calloc(POSITIVE(NZ), sizeof(double));
    inst->u_step = calloc(POSITIVE(NU), sizeof(double));
    inst->r_plus = calloc(N_REAL_VR, sizeof(double));
    inst->r_minus = calloc(N_REAL_VR, sizeof(double));
    inst->jac = calloc(POSITIVE((NY + NX) * (NX + NU)), sizeof(double));
    inst->jac_key = calloc(N_REAL_VR, sizeof(double));
    inst->jac_ip_key = calloc(POSITIVE(NIP + NMODES), sizeof(int));
    if (!inst->name || !inst->x_start || !inst->x_mid || !inst->z_start ||
        !inst->z_mid || !inst->u_step || !inst->r_plus || !inst->r_minus || !inst->jac || !inst->jac_key ||
        !inst->jac_ip_key) {
        instance_free(inst);
        return NULL;
    }
    strcpy(inst->name, name ? name : "");
    inst->co_simulation = co_simulation;
    inst->log = log;
    inst->logging_on = logging_on;
    instance_reset(inst);
    return inst;
}

void instance_log_derivatives(Instance *inst) {
    instance_log(inst, STATUS_OK, "logInfo", "%s: directional derivatives and the Co-Simulation integrator's "
                 "Jacobian from %s", inst->name,
                 HAS_JACOBIAN ? "the model's exact partials" : "differences of the model's C functions");
}

void instance_free(Instance *inst) {
    if (!inst) return;
    free(inst->name);
    free(inst->x_start);
    free(inst->x_mid);
    free(inst->z_start);
    free(inst->z_mid);
    free(inst->u_step);
    free(inst->r_plus);
    free(inst->r_minus);
    free(inst->jac);
    free(inst->jac_key);
    free(inst->jac_ip_key);
    free(inst);
}

/* The inputs at time t: U outside doStep; inside it, after the importer's intermediate
   update at t (FMI 3), U + du (t - t_input) (FMI 2 input derivatives). */
static const double *inputs_at(Instance *inst, double t) {
    if (!inst->stepping) return U;
    if (inst->intermediate && t != inst->t_intermediate) {
        inst->t_intermediate = t;
        inst->intermediate(inst, t);
    }
    if (!inst->d.ramp) return U;
    for (int i = 0; i < NU; i++) inst->u_step[i] = U[i] + inst->d.du[i] * (t - inst->d.t_input);
    return inst->u_step;
}

int instance_set_input_derivative(Instance *inst, unsigned vr, int order, double value) {
    if (vr < VR_U || vr >= VR_U + NU) {
        instance_log(inst, STATUS_ERROR, "logStatusError", "%s: value reference %u is not an input", inst->name, vr);
        return STATUS_ERROR;
    }
    if (order != 1) {
        instance_log(inst, STATUS_ERROR, "logStatusError", "%s: input derivative of order %d: only order 1 is "
                     "supported", inst->name, order);
        return STATUS_ERROR;
    }
    inst->d.du[vr - VR_U] = value;
    inst->d.ramp = 0;
    for (int i = 0; i < NU; i++) inst->d.ramp |= inst->d.du[i] != 0.0;
    return STATUS_OK;
}

#define MAX_MODE_ITERATIONS 20
#define EVENT_TIME_TOLERANCE 1e-12  /* a time event this close (relative) is due now, as in the model */

/* The model's time events due at TIME (sample hits; initial: start values of the discrete
   states first), then its modes iterated to a fixed point. */
static int event_update(Instance *inst, int initial) {
    int changed = 0;
#if TIME_EVENTS
    double before = inst->d.next_time;
    inst->d.next_time = model_time_event(TIME, initial, X, inputs_at(inst, TIME), RP, inst->d.ip);
    if (inst->d.next_time != before) changed |= 1;
#else
    (void)initial;
#endif
#if HAS_EVENTS
    for (int k = 0; k < MAX_MODE_ITERATIONS; k++) {
        int flags = model_event(TIME, X, inputs_at(inst, TIME), RP, inst->d.ip);
        changed |= flags;
        if (!(flags & 1)) break;
        if (k == MAX_MODE_ITERATIONS - 1)
            instance_log(inst, STATUS_WARNING, "logStatusWarning", "%s: modes did not settle at t=%g s", inst->name, TIME);
    }
#endif
    if (changed) {
        inst->d.computed = 0;
        solver_forget(inst->d.work, NX);
        instance_log(inst, STATUS_OK, "logEvents", "%s: event at t=%.17g s: %s", inst->name, TIME,
                     (changed & 2) ? "modes and states changed" : "modes changed");
    }
    return changed;
}

int instance_event_update(Instance *inst) { return event_update(inst, 0); }

static void compute_initial_state(Instance *inst) {
    if (!inst->d.state_computed) {
        model_initial_state(RP, inst->d.ip, X);
        solver_forget(inst->d.work, NX);
        for (int k = 0; k < NMODES; k++) inst->d.ip[NIP + k] = 0;
        inst->d.state_computed = 1;
        inst->d.computed = 0;
        event_update(inst, 1);
    }
}

/* The parts of `parts` (COMPUTED_*) not yet up to date, after the initial state where it is not
   known yet: each is computed only when read (a Co-Simulation importer that reads the outputs
   after doStep does not pay for the derivatives). */
static void update(Instance *inst, int parts) {
    if (inst->d.mode == MODE_INSTANTIATED || inst->d.mode == MODE_INITIALIZATION) compute_initial_state(inst);
    int missing = parts & ~inst->d.computed;
    if (missing & COMPUTED_Y) model_outputs(TIME, X, U, RP, inst->d.ip, Y);
    if (missing & COMPUTED_DX) model_derivatives(TIME, X, U, RP, inst->d.ip, DX);
    if (NZ > 0 && (missing & COMPUTED_Z)) model_event_indicators(TIME, X, U, RP, inst->d.ip, Z);
    inst->d.computed |= parts;
}

void instance_update(Instance *inst) { update(inst, COMPUTED_ALL); }

static int is_parameter(unsigned vr) { return vr >= VR_RP && vr < VR_RP + NRP; }

/* The parts a real variable's value needs (0: none, or only the initial state). */
static int parts_of(unsigned vr) {
    if (vr >= VR_Y && vr < VR_Y + NY) return COMPUTED_Y;
    if (vr >= VR_DX && vr < VR_DX + NX) return COMPUTED_DX;
    if (vr >= VR_Z && vr < VR_Z + NZ) return COMPUTED_Z;
    return 0;
}

int instance_get_real(Instance *inst, unsigned vr, double *value) {
    if (vr >= N_REAL_VR) {
        instance_log(inst, STATUS_ERROR, "logStatusError", "%s: no Float64 variable with value reference %u", inst->name, vr);
        return STATUS_ERROR;
    }
    if (vr >= VR_Y && !is_parameter(vr)) update(inst, parts_of(vr));
    *value = inst->d.r[vr];
    return STATUS_OK;
}

int instance_set_real(Instance *inst, unsigned vr, double value) {
    Mode mode = inst->d.mode;
    if (vr >= VR_U && vr < VR_U + NU) {
        U[vr - VR_U] = value;
        inst->d.computed = 0;
        return STATUS_OK;
    }
    if (is_parameter(vr)) {
        int initializing = mode == MODE_INSTANTIATED || mode == MODE_INITIALIZATION;
        if (!initializing && !RP_TUNABLE[vr - VR_RP]) {
            instance_log(inst, STATUS_ERROR, "logStatusError",
                         "%s: fixed parameter (value reference %u) set after initialization", inst->name, vr);
            return STATUS_ERROR;
        }
        RP[vr - VR_RP] = value;
        inst->d.computed = 0;
        solver_forget(inst->d.work, NX);
        if (initializing) inst->d.state_computed = 0;  /* a tunable one changes no state */
        return STATUS_OK;
    }
    instance_log(inst, STATUS_ERROR, "logStatusError", "%s: Float64 variable with value reference %u cannot be set",
                 inst->name, vr);
    return STATUS_ERROR;
}

int instance_get_integer(Instance *inst, unsigned vr, int *value) {
    if (vr < VR_IP || vr >= VR_IP + NIP + NMODES) {
        instance_log(inst, STATUS_ERROR, "logStatusError", "%s: no Int32 variable with value reference %u", inst->name, vr);
        return STATUS_ERROR;
    }
    if (vr >= VR_IP + NIP) instance_update(inst);  /* a mode: known once the initial state is */
    *value = inst->d.ip[vr - VR_IP];
    return STATUS_OK;
}

int instance_set_integer(Instance *inst, unsigned vr, int value) {
    if (vr < VR_IP || vr >= VR_IP + NIP) {
        instance_log(inst, STATUS_ERROR, "logStatusError", "%s: no Int32 variable with value reference %u", inst->name, vr);
        return STATUS_ERROR;
    }
    if (inst->d.mode != MODE_INSTANTIATED && inst->d.mode != MODE_INITIALIZATION) {
        instance_log(inst, STATUS_ERROR, "logStatusError",
                     "%s: fixed parameter (value reference %u) set after initialization", inst->name, vr);
        return STATUS_ERROR;
    }
    if (!integer_parameter_allowed((int)(vr - VR_IP), value)) {
        instance_log(inst, STATUS_ERROR, "logStatusError", "%s: value %d not allowed for integer parameter %s",
                     inst->name, value, IP_NAMES[vr - VR_IP]);
        return STATUS_ERROR;
    }
    inst->d.ip[vr - VR_IP] = value;
    inst->d.computed = inst->d.state_computed = 0;
    solver_forget(inst->d.work, NX);
    return STATUS_OK;
}

int instance_enter_initialization(Instance *inst, double start_time, int tolerance_defined, double tolerance) {
    TIME = start_time;
    if (tolerance_defined && tolerance > 0.0) inst->d.tolerance = tolerance;
    inst->d.mode = MODE_INITIALIZATION;
    inst->d.computed = 0;
    return STATUS_OK;
}

int instance_exit_initialization(Instance *inst) {
    if (ND > 0 || TIME_EVENTS) inst->d.state_computed = 0;  /* sample at t0 the inputs as they are now */
    compute_initial_state(inst);
    instance_event_update(inst);  /* the modes with the inputs as they are now */
    inst->d.mode = inst->co_simulation ? MODE_STEP : MODE_EVENT;
    instance_update(inst);
    for (int i = 0; i < NX; i++) {
        if (!isfinite(X[i])) {
            instance_log(inst, STATUS_ERROR, "logStatusError", "%s: initial state %s is not finite",
                         inst->name, STATE_NAMES[i]);
            return STATUS_ERROR;
        }
    }
    return STATUS_OK;
}

void instance_set_time(Instance *inst, double t) {
    TIME = t;
    inst->d.computed = 0;
}

void instance_set_states(Instance *inst, const double *x) {
    memcpy(X, x, sizeof(double) * NX);
    solver_forget(inst->d.work, NX);
    inst->d.state_computed = 1;
    inst->d.computed = 0;
}

static void rhs(void *context, double t, const double *x, double *dx) {
    Instance *inst = context;
    model_derivatives(t, x, inputs_at(inst, t), RP, inst->d.ip, dx);
}

#if HAS_JACOBIAN
/* J = d(dx)/dx at (t, x) and the inputs at t: the model's partials (inst->jac as scratch) */
static void rhs_jacobian(void *context, double t, const double *x, double *J) {
    Instance *inst = context;
    const double *u = inputs_at(inst, t);
    memset(inst->jac, 0, sizeof(double) * (NY + NX) * (NX + NU));
    model_jacobian(t, x, u, RP, inst->d.ip, inst->jac);
    inst->jac_valid = 0;
    for (int i = 0; i < NX; i++)
        memcpy(J + i * NX, inst->jac + (NY + i) * (NX + NU), sizeof(double) * NX);
}
#define RHS_JACOBIAN rhs_jacobian
#else
#define RHS_JACOBIAN NULL
#endif

static int crossed(const double *z0, const double *z1) {
    for (int i = 0; i < NZ; i++)
        if (z0[i] * z1[i] < 0.0 || (z1[i] == 0.0 && z0[i] != 0.0)) return 1;
    return 0;
}

/* After a step from (t0, x_start) to (TIME, X) in which an event indicator changed sign: move
   (TIME, X) to just after the first crossing, by bisection on re-integrations from t0. */
static int locate_event(Instance *inst, double t0, char *message, size_t size) {
    double lo = t0, hi = TIME;
    while (hi - lo > 1e-12 * fmax(1.0, fabs(hi))) {
        double mid = 0.5 * (lo + hi), t = t0, h = mid - t0;
        memcpy(inst->x_mid, inst->x_start, sizeof(double) * NX);
        if (solver_integrate(rhs, RHS_JACOBIAN, inst, NX, &t, mid, inst->x_mid, &h, inst->d.tolerance,
                             inst->d.tolerance, inst->d.work, inst->d.iwork, message, size) != 0)
            return -1;
        model_event_indicators(mid, inst->x_mid, inputs_at(inst, mid), RP, inst->d.ip, inst->z_mid);
        if (crossed(inst->z_start, inst->z_mid)) {
            hi = mid;
            memcpy(X, inst->x_mid, sizeof(double) * NX);
        } else {
            lo = mid;
        }
    }
    TIME = hi;
    return 0;
}

static int step_to(Instance *inst, double t_end);

int instance_do_step(Instance *inst, double t, double h) {
    if (!(h >= 0.0)) {
        instance_log(inst, STATUS_ERROR, "logStatusError", "%s: doStep with step size %g s < 0", inst->name, h);
        return STATUS_ERROR;
    }
    if (fabs(t - TIME) > 1e-9 * fmax(1.0, fabs(t))) {
        instance_log(inst, STATUS_ERROR, "logStatusError",
                     "%s: doStep from t=%.17g s but the FMU is at t=%.17g s", inst->name, t, TIME);
        return STATUS_ERROR;
    }
    double t_end = t + h;
    TIME = t;
    inst->d.t_input = t;
    inst->stepping = 1;
    inst->t_intermediate = NAN;
    int status = step_to(inst, t_end);
    inst->stepping = 0;
    if (status != STATUS_OK) return status;
    if (inst->d.ramp)  /* the inputs go on along their ramp: U holds u(t_end) */
        for (int i = 0; i < NU; i++) U[i] += inst->d.du[i] * h;
    memcpy(inst->d.u_end, U, sizeof(double) * NU);
    inst->d.t_input = t_end;
    TIME = t_end;
    inst->d.computed = 0;
    return STATUS_OK;
}

/* The internal steps of doStep from TIME to t_end (time events and event indicators). After an
   input jump (inputs set to other values than the last doStep ended with) the first step is at
   most the size that followed the first step after the last jump: the proposal at the end of
   the last doStep has grown as the transient of that jump died away, and a step of that size
   over a new jump is rejected (and with a kept Jacobian taken again with a new one). */
static int step_to(Instance *inst, double t_end) {
    char message[256];
    int jump = 0;
    for (int i = 0; i < NU; i++) jump |= U[i] != inst->d.u_end[i];
    if (jump && inst->d.first_step > 0.0) inst->d.step_size = fmin(inst->d.step_size, inst->d.first_step);
    for (long steps = 0; TIME < t_end; steps++) {
        if (inst->d.next_time - TIME <= EVENT_TIME_TOLERANCE * fmax(1.0, fabs(TIME))) instance_event_update(inst);
        double t0 = TIME, t_stop = fmin(t_end, inst->d.next_time);  /* internal steps end at time events */
        if (NZ > 0 && HAS_EVENTS) {
            memcpy(inst->x_start, X, sizeof(double) * NX);
            model_event_indicators(t0, X, inputs_at(inst, t0), RP, inst->d.ip, inst->z_start);
        }
        int status = solver_step(rhs, RHS_JACOBIAN, inst, NX, &TIME, t_stop, X, &inst->d.step_size,
                                 inst->d.tolerance, inst->d.tolerance, inst->d.work, inst->d.iwork, message,
                                 sizeof message);
        if (steps == 0 && jump) inst->d.first_step = inst->d.step_size;
        if (status == 0 && NZ > 0 && HAS_EVENTS) {
            model_event_indicators(TIME, X, inputs_at(inst, TIME), RP, inst->d.ip, inst->z_mid);
            if (crossed(inst->z_start, inst->z_mid)) {
                status = locate_event(inst, t0, message, sizeof message);
                if (status == 0) instance_event_update(inst);
            }
        }
        if (status == 0 && inst->d.next_time - TIME <= EVENT_TIME_TOLERANCE * fmax(1.0, fabs(TIME)))
            instance_event_update(inst);
        if (status != 0 || steps > 10000000) {
            instance_log(inst, STATUS_ERROR, "logStatusError", "%s: %s", inst->name,
                         status != 0 ? message : "too many steps");
            return STATUS_ERROR;
        }
    }
    return STATUS_OK;
}
