/* The FlexibleRobot plant as a block fragment (blocks/c/block.h): the functions of the
   robot's own FMU model (fmus/robot/robot_model.c, shipped as robot_model.inc) under
   the prefix flexible_robot_. p = [robot parameters (ROBOT_NP), qa0 (3, rad)];
   ip = [motor_form, friction_model, slip[1..3]]; x = y = [qa, qad, qm, qmd]; u = tau. */
#define model_initial_state flexible_robot_model_initial_state
#define model_derivatives flexible_robot_model_derivatives
#define model_outputs flexible_robot_model_outputs
#define model_event_indicators flexible_robot_model_event_indicators
#define model_event flexible_robot_model_event
#define model_time_event flexible_robot_model_time_event
#define model_jacobian flexible_robot_model_jacobian
#include "robot_model.inc"

#include "block.h"

void flexible_robot_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)n; (void)d0;
    model_initial_state(p, ip, x0);
}

void flexible_robot_outputs(BLOCK_ARGS, double *y) {
    (void)n; (void)d;
    model_outputs(t, x, u, p, ip, y);
}

void flexible_robot_derivatives(BLOCK_ARGS, double *dx) {
    (void)n; (void)d;
    model_derivatives(t, x, u, p, ip, dx);
}

void flexible_robot_zero_crossings(BLOCK_ARGS, double *z) {
    (void)n; (void)d;
    model_event_indicators(t, x, u, p, ip, z);
}

int flexible_robot_event(BLOCK_EVENT_ARGS) {
    (void)n; (void)d;
    return model_event(t, x, u, p, ip);
}

void flexible_robot_jacobian(BLOCK_ARGS, double *A) {
    (void)n; (void)d;
    model_jacobian(t, x, u, p, ip, A);
}
