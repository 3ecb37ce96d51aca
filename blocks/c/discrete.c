/* Sampled blocks (blocks/discrete.py): ZeroOrderHold, UnitDelay, DiscretePID. The exporter
   calls their outputs and update at each sample hit t = offset + k period (time events in
   Model Exchange, the ends of internal steps in Co-Simulation) and holds the outputs in
   between. See block.h. */
#include <math.h>

#include "block.h"

/* ZeroOrderHold: n = [width]; p = [period, offset]; y = u at the hits */
void zero_order_hold_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)ip; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) y[i] = u[i];
}

/* UnitDelay: n = [width]; p = [period, offset, x0 (n)]; d = the previous input */
void unit_delay_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)ip; (void)x0;
    for (int i = 0; i < n[0]; i++) d0[i] = p[2 + i];
}

void unit_delay_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)ip; (void)t; (void)x; (void)u;
    for (int i = 0; i < n[0]; i++) y[i] = d[i];
}

void unit_delay_update(const int *n, const double *p, const int *ip, double t, const double *x, double *d,
                       const double *u) {
    (void)p; (void)ip; (void)t; (void)x;
    for (int i = 0; i < n[0]; i++) d[i] = u[i];
}

/* DiscretePID: n = [width]; p = [kp (n), ki (n), kd (n), N (n), period, offset, lower (n),
   upper (n)]; d = [integral (n), previous error (n), filtered derivative (n), started] */
static void discrete_pid_terms(const int *n, const double *p, const double *d, const double *e, int i,
                               double *raw, double *deriv) {
    int w = n[0];
    double kp = p[i], ki = p[w + i], kd = p[2 * w + i], nf = p[3 * w + i], period = p[4 * w];
    double tf = 1.0 / nf;
    *deriv = d[3 * w] > 0.0 ? (tf * d[2 * w + i] + (e[i] - d[w + i])) / (tf + period) : 0.0;
    *raw = kp * e[i] + ki * d[i] + kd * *deriv;
}

void discrete_pid_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)x;
    int w = n[0];
    for (int i = 0; i < w; i++) {
        double raw, deriv;
        discrete_pid_terms(n, p, d, u, i, &raw, &deriv);
        y[i] = fmin(fmax(raw, p[4 * w + 2 + i]), p[5 * w + 2 + i]);
    }
}

void discrete_pid_update(const int *n, const double *p, const int *ip, double t, const double *x, double *d,
                         const double *u) {
    (void)ip; (void)t; (void)x;
    int w = n[0];
    double period = p[4 * w];
    for (int i = 0; i < w; i++) {
        double raw, deriv, e = u[i];
        discrete_pid_terms(n, p, d, u, i, &raw, &deriv);
        int windup = (raw > p[5 * w + 2 + i] && e > 0.0) || (raw < p[4 * w + 2 + i] && e < 0.0);
        d[i] = d[i] + (windup ? 0.0 : period * e);
        d[w + i] = e;
        d[2 * w + i] = deriv;
    }
    d[3 * w] = 1.0;
}
