/* ROS34PW2: a stiffly accurate Rosenbrock-W method of order 3 (embedded order 2, L-stable with
   the exact Jacobian) with step-size control and the model's Jacobian (or a finite-difference
   one), kept in the work space across steps while the step size stays and refreshed after a
   rejected step and every 20 steps. Used by the Co-Simulation interface of the exported FMUs to
   integrate a possibly stiff plant over one communication step. */
#ifndef COSIM_SOLVER_H
#define COSIM_SOLVER_H

#include <stddef.h>

/* dx = f(t, x) */
typedef void (*solver_rhs)(void *context, double t, const double *x, double *dx);
/* J = df/dx (n x n, row-major) at (t, x); NULL: one-sided differences of f */
typedef void (*solver_jac)(void *context, double t, const double *x, double *J);

/* Number of doubles of work space solver_integrate needs for n states (the Jacobian it keeps
   is in it: a copy of the work space copies that too). */
#define SOLVER_WORK_SIZE(n) (2 * (n) * (n) + 9 * (n) + 3)
size_t solver_work_size(int n);
/* Number of ints of integer work space (the LU's pivots and the pattern of its nonzeros). */
#define SOLVER_IWORK_SIZE(n) ((n) * (n) + 2 * (n) + 2)
size_t solver_iwork_size(int n);

/* Drop the Jacobian kept in work (the model, its states or modes changed). */
void solver_forget(double *work, int n);

/* One accepted step from *t towards t_end (never past it); arguments as solver_integrate. */
int solver_step(solver_rhs f, solver_jac jac, void *context, int n, double *t, double t_end, double *x,
                double *h, double rtol, double atol, double *work, int *iwork,
                char *message, size_t message_size);

/* Integrate x from *t to t_end (in place). *h: proposed step size in, next proposal out
   (<= 0: choose one). rtol, atol: local error tolerances. work: solver_work_size(n)
   doubles (zeroed at first: no Jacobian kept), iwork: solver_iwork_size(n) ints. Returns 0 on success; otherwise writes a reason into message. */
int solver_integrate(solver_rhs f, solver_jac jac, void *context, int n, double *t, double t_end, double *x,
                     double *h, double rtol, double atol, double *work, int *iwork,
                     char *message, size_t message_size);

#endif
