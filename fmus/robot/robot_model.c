/* The FlexibleRobot plant as an exportable model (the model_* functions of
   cosim/fmi/cmodel.py) on top of robot_dynamics.c.
   rp = [robot parameters (ROBOT_NP, order of blocks/robot/parameters.py), qa0 (3, rad)];
   ip = [motor_form, friction_model, slip[1..3]]; x = [qa, qad, qm, qmd]; u = tau (3, N.m); y = x.

   Coulomb friction (friction_model 1, seed 6.1) sticks and slips, with one mode per motor:
   slip[j] = 0 while motor j sticks (qmdd_j = 0), +1 / -1 while it slips forward / backward.
   While slipping, the Coulomb term is a_j slip[j] (robot_plant_derivatives' a_j sign(qmd_j), or
   its clamp at zero speed, is replaced), so the equations are smooth between events. Events: a stuck motor starts to slip, in the direction of the torque,
   when the link-side torque its friction must hold (robot_stick_torque) exceeds a_j (to
   within AT_LIMIT, relative: a root an importer locates just before the crossing is the
   crossing; a stuck motor held there would stop it again and again); a
   slipping motor whose speed reaches zero sticks if |that torque| is below that limit, and otherwise
   slips on in the torque's direction. Event indicators: |torque_j| - a_j while stuck,
   slip_j qmd_j + STICK_SPEED while slipping: the offset keeps the indicator of a motor that
   just started to slip (qmd_j = 0) off zero, so that an importer does not find the root again
   right after the event (CVODE stops there); a motor whose mode does not change at its
   speed event is set to rest (qmd_j = 0), which moves its indicator off zero too. The
   viscous friction models have no events (indicators constant 1). */
#include <math.h>

#include "model.h"
#include "robot_dynamics.h"

#define STICK_SPEED 1e-6  /* rad/s: a slipping motor this slow (or reversed) at an event has stopped */
#define AT_LIMIT 1e-12    /* relative: a torque this close below a_j at an event is not held (an importer's
                             located root lies on either side of the crossing) */
#define COULOMB 1
#define MOTOR_SEED 0

enum { MOTOR_FORM, FRICTION_MODEL, SLIP };

static double sign(double v) { return (v > 0.0) - (v < 0.0); }

/* qmdd_j per unit of link-side motor torque (as _motor_gain in blocks/robot/dynamics.py). */
static double motor_gain(const double *rp, int motor_form, int j) {
    double n = rp[ROBOT_P_n1 + j];
    return (motor_form == MOTOR_SEED ? n * n : n) / rp[ROBOT_P_Imzz1 + j];
}

void model_initial_state(const double *rp, const int *ip, double *x0) {
    (void)ip;
    robot_equilibrium(rp + ROBOT_NP, rp, x0);
}

void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    double stuck[3];
    (void)t;
    for (int j = 0; j < 3; j++) stuck[j] = ip[SLIP + j] == 0;
    robot_plant_derivatives(x, u, rp, ip[MOTOR_FORM], ip[FRICTION_MODEL], stuck, dx);
    if (ip[FRICTION_MODEL] != COULOMB) return;
    double torque[3];
    int at_rest = 0;
    for (int j = 0; j < 3; j++) at_rest |= ip[SLIP + j] != 0 && x[9 + j] == 0.0;
    if (at_rest) robot_stick_torque(x, u, rp, ip[FRICTION_MODEL], torque);
    for (int j = 0; j < 3; j++) {
        /* replace the plant's Coulomb term (a sign(n qmd), or Karnopp's clamp at zero speed)
           by a slip[j] */
        if (ip[SLIP + j] != 0) {
            double a = rp[ROBOT_P_a1 + j], v = rp[ROBOT_P_n1 + j] * x[9 + j];
            double plant = v != 0.0 ? a * sign(v) : fmin(fmax(torque[j], -a), a);
            dx[9 + j] += motor_gain(rp, ip[MOTOR_FORM], j) * (plant - a * ip[SLIP + j]);
        }
    }
}

void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)u; (void)rp; (void)ip;
    for (int i = 0; i < 12; i++) y[i] = x[i];
}

/* Rows [y (12), dx (12)], columns [x (12), tau (3)], row-major, into the zeroed J: y = x, and
   the plant's partials within the current modes (a slipping motor's Coulomb term a slip[j]
   is constant; a stuck motor's acceleration is 0). */
void model_jacobian(double t, const double *x, const double *u, const double *rp, const int *ip, double *J) {
    double stuck[3];
    (void)t;
    for (int i = 0; i < 12; i++) J[i * 15 + i] = 1.0;
    for (int j = 0; j < 3; j++) stuck[j] = ip[SLIP + j] == 0;
    robot_plant_jacobian(x, u, rp, ip[MOTOR_FORM], ip[FRICTION_MODEL], stuck, J + 12 * 15, 15);
}

void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    double torque[3];
    (void)t;
    if (ip[FRICTION_MODEL] != COULOMB) {
        for (int j = 0; j < 3; j++) z[j] = 1.0;
        return;
    }
    robot_stick_torque(x, u, rp, ip[FRICTION_MODEL], torque);
    for (int j = 0; j < 3; j++)
        z[j] = ip[SLIP + j] == 0 ? fabs(torque[j]) - rp[ROBOT_P_a1 + j]
                                 : ip[SLIP + j] * x[9 + j] + STICK_SPEED;
}

int model_event(double t, double *x, const double *u, const double *rp, int *ip) {
    double torque[3];
    int changed = 0;
    (void)t;
    if (ip[FRICTION_MODEL] != COULOMB) return 0;
    robot_stick_torque(x, u, rp, ip[FRICTION_MODEL], torque);
    for (int j = 0; j < 3; j++) {
        int slip = ip[SLIP + j];
        int held = fabs(torque[j]) <= rp[ROBOT_P_a1 + j] * (1.0 - AT_LIMIT);
        if (slip == 0 && !held) {
            ip[SLIP + j] = (int)sign(torque[j]);
            changed |= 1;
        } else if (slip != 0 && x[9 + j] * slip <= STICK_SPEED) {
            int next = held ? 0 : (int)sign(torque[j]);
            if (next != slip) { ip[SLIP + j] = next; changed |= 1; }
            if ((held || next == slip) && x[9 + j] != 0.0) { x[9 + j] = 0.0; changed |= 2; }
        }
    }
    return changed;
}
