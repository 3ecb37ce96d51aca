/* The FlexibleRobot plant as an exportable model (the model_* functions of
   cosim/fmi/cmodel.py) on top of robot_dynamics.c.
   rp = [robot parameters (ROBOT_NP, order of blocks/robot/parameters.py), qa0 (3, rad)];
   ip = [motor_form, friction_model]; x = [qa, qad, qm, qmd]; u = tau (3, N.m);
   y = x. Coulomb friction (friction_model 1) is refused by the exporter: its
   stick/slip modes would need discrete states, so every motor slips here. */
#include "model.h"
#include "robot_dynamics.h"

enum { MOTOR_FORM, FRICTION_MODEL };

static const double SLIPPING[3] = {0.0, 0.0, 0.0};

void model_initial_state(const double *rp, const int *ip, double *x0) {
    (void)ip;
    robot_equilibrium(rp + ROBOT_NP, rp, x0);
}

void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    (void)t;
    robot_plant_derivatives(x, u, rp, ip[MOTOR_FORM], ip[FRICTION_MODEL], SLIPPING, dx);
}

void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)u; (void)rp; (void)ip;
    for (int i = 0; i < 12; i++) y[i] = x[i];
}

void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
