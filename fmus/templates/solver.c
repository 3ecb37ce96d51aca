/* ROS34PW2 (Rang & Angermann 2005), a Rosenbrock-W method, with the model's Jacobian or a
   finite-difference one, kept across steps. See solver.h. */
#include "solver.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#define STAGES 4
#define GAMMA 0.435866521508459
#define ORDER_ERROR 3.0
#define FAC_MIN 0.2
#define FAC_MAX 6.0
#define FAC_SAFE 0.9
#define FAC_REJECT 0.1
#define MAX_STEPS 500000
#define MAX_AGE 20          /* steps a Jacobian is kept at most */
#define SAME_STEP 1e-9      /* relative: a step this close to the factored one reuses its LU */

/* The tableau in the transformed form (Hairer & Wanner IV.7) of alpha, Gamma, b, b^ of Rang &
   Angermann: stage s solves (1/(GAMMA h) - W) K_s = f(t + ALPHA_s h, x + sum A_sj K_j)
   + sum C_sj / h K_j; x_new = x + sum M_s K_s (stiffly accurate: the last stage's point plus
   K_4); error = sum E_s K_s (embedded order 2). Order 3 for any matrix W, so W's time column is
   zero (no df/dt) and W is a Jacobian kept from an earlier step. */
static const double A[STAGES][STAGES] = {
    {0}, {2.0}, {1.4192173174557652, -0.25923221167296978},
    {4.1847604823191613, -0.28519201735549599, 2.2942803602790423}};
static const double C[STAGES][STAGES] = {
    {0}, {-4.5885607205580836}, {-4.1847604823191613, 0.28519201735549599},
    {-6.3681792001283597, -6.7956209444668367, 2.8700986043310550}};
static const double M[STAGES] = {4.1847604823191613, -0.28519201735549599, 2.2942803602790423, 1.0};
static const double E[STAGES] = {0.27774994764796860, -1.4032398951759992, 1.7726301276675510, 0.5};
static const double ALPHA[STAGES] = {0.0, 0.87173304301691800, 0.73157995778885238, 1.0};

/* the work's tail: the step size the LU holds, the age of the Jacobian (steps), whether it is set */
enum { H_LU, AGE, KEPT, TAIL };

size_t solver_work_size(int n) {
    /* J, LU matrix, K (4 stages), f0, fcn, ynew, yerr, tmp, then the tail */
    return (size_t)SOLVER_WORK_SIZE(n);
}

size_t solver_iwork_size(int n) {
    /* the pivots, then the factors' pattern (lu_pattern) */
    return (size_t)SOLVER_IWORK_SIZE(n);
}

void solver_forget(double *work, int n) { work[(size_t)n * n * 2 + (size_t)n * (STAGES + 5) + KEPT] = 0.0; }

/* The nonzeros of the factors of lu, row by row, into pattern (after ipiv's n ints): L's
   columns of row i at col[lrow[i]..lrow[i+1]), then U's (right of the diagonal) at
   col[urow[i]..urow[i+1]); n^2 + n + 2 ints. A model's matrix is sparse, and a sum is a chain
   of dependent subtractions (their latency, not their count, is the cost): the solves run
   over these lists, without a branch per entry. */
static void lu_pattern(int n, const double *lu, int *pattern) {
    int *lrow = pattern, *urow = lrow + n + 1, *col = urow + n + 1, k = 0;
    for (int i = 0; i < n; i++) {
        lrow[i] = k;
        for (int j = 0; j < i; j++)
            if (lu[i * n + j] != 0.0) col[k++] = j;
    }
    lrow[n] = k;
    for (int i = 0; i < n; i++) {
        urow[i] = k;
        for (int j = i + 1; j < n; j++)
            if (lu[i * n + j] != 0.0) col[k++] = j;
    }
    urow[n] = k;
}

/* LU decomposition with partial pivoting of the n x n row-major a, in place; the diagonal holds
   the reciprocals of U's; ipiv: the pivots (n) and the factors' pattern (lu_pattern). 0: ok. */
static int lu_factor(int n, double *a, int *ipiv) {
    for (int k = 0; k < n; k++) {
        int p = k;
        double big = fabs(a[k * n + k]);
        for (int i = k + 1; i < n; i++) {
            if (fabs(a[i * n + k]) > big) { big = fabs(a[i * n + k]); p = i; }
        }
        if (big == 0.0) return -1;
        ipiv[k] = p;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double s = a[k * n + j]; a[k * n + j] = a[p * n + j]; a[p * n + j] = s;
            }
        }
        double inv = 1.0 / a[k * n + k];
        for (int i = k + 1; i < n; i++) {
            double l = a[i * n + k] * inv;
            a[i * n + k] = l;
            if (l != 0.0)
                for (int j = k + 1; j < n; j++) a[i * n + j] -= l * a[k * n + j];
        }
        a[k * n + k] = inv;
    }
    lu_pattern(n, a, ipiv + n);
    return 0;
}

/* b = scale (LU)^-1 b over the nonzeros in pattern (sums kept in registers: b and lu may not
   alias); the same operations in the same order as over the full rows with the zeros skipped */
static void lu_solve(int n, const double *restrict lu, const int *restrict ipiv, double *restrict b,
                     double scale) {
    const int *lrow = ipiv + n, *urow = lrow + n + 1, *col = urow + n + 1;
    for (int k = 0; k < n; k++) {
        if (ipiv[k] != k) { double s = b[k]; b[k] = b[ipiv[k]]; b[ipiv[k]] = s; }
    }
    for (int i = 0; i < n; i++) {
        const double *row = lu + i * n;
        double s = b[i];
        for (int p = lrow[i]; p < lrow[i + 1]; p++) s -= row[col[p]] * b[col[p]];
        b[i] = s;
    }
    for (int i = n - 1; i >= 0; i--) {
        const double *row = lu + i * n;
        double s = b[i];
        for (int p = urow[i]; p < urow[i + 1]; p++) s -= row[col[p]] * b[col[p]];
        b[i] = s * row[i];
    }
    if (scale != 1.0)
        for (int i = 0; i < n; i++) b[i] *= scale;
}

/* J = df/dx at (t, x) (from jac, or by one-sided differences; f0 = f(t, x) given). */
static void jacobian(solver_rhs f, solver_jac jac, void *ctx, int n, double t, double *x, const double *f0,
                     double *J, double *tmp) {
    const double sqeps = sqrt(DBL_EPSILON);
    if (jac) { jac(ctx, t, x, J); return; }
    for (int j = 0; j < n; j++) {
        double xj = x[j];
        /* perturb away from zero, so that a switch at x_j = 0 (a friction sign) is not crossed */
        double d = xj < 0.0 ? -sqeps * fmax(1.0, -xj) : sqeps * fmax(1.0, xj);
        x[j] = xj + d;
        d = x[j] - xj;
        f(ctx, t, x, tmp);
        x[j] = xj;
        for (int i = 0; i < n; i++) J[i * n + j] = (tmp[i] - f0[i]) / d;
    }
}

static double error_norm(int n, const double *y, const double *ynew, const double *yerr,
                         double rtol, double atol) {
    double s = 0.0;
    for (int i = 0; i < n; i++) {
        double scale = atol + rtol * fmax(fabs(y[i]), fabs(ynew[i]));
        double e = yerr[i] / scale;
        s += e * e;
    }
    return n > 0 ? sqrt(s / n) : 0.0;
}

int solver_step(solver_rhs f, solver_jac jac, void *ctx, int n, double *t, double t_end, double *x,
                double *h, double rtol, double atol, double *work, int *iwork,
                char *message, size_t message_size) {
    double *J = work, *lu = J + n * n, *K = lu + n * n;
    double *f0 = K + STAGES * n, *fcn = f0 + n;
    double *ynew = fcn + n, *yerr = ynew + n, *tmp = yerr + n, *tail = tmp + n;
    double span = t_end - *t;
    if (span <= 0.0) return 0;
    if (n == 0) { *t = t_end; return 0; }
    double hh = *h > 0.0 ? *h : fmin(span, 1e-3 * fmax(1.0, fabs(t_end)));
    hh = fmax(hh, 1e-6 * span);
    double h_proposal = hh;
    if (hh < span) hh = span / ceil(span / hh - 1e-9);  /* equal steps to t_end: one LU for all */
    int last = 0, rejected_last = 0, fresh = 0;
    if (*t + hh >= t_end || t_end - (*t + hh) < 1e-12 * fabs(t_end)) { hh = t_end - *t; last = 1; }

    f(ctx, *t, x, f0);
    if (tail[KEPT] == 0.0 || tail[AGE] >= MAX_AGE) {
        jacobian(f, jac, ctx, n, *t, x, f0, J, tmp);
        fresh = 1;
        tail[KEPT] = 1.0;
        tail[AGE] = 0.0;
        tail[H_LU] = 0.0;
    }

    for (;;) {  /* try steps of size hh until one is accepted */
        if (hh < 1e-14 * fmax(1.0, fabs(*t))) {
            snprintf(message, message_size, "ROS34PW2: step size %g s too small at t=%g s", hh, *t);
            return -1;
        }
        if (fabs(hh - tail[H_LU]) > SAME_STEP * hh) {  /* the LU of 1/(GAMMA hh) - J */
            double ghinv = 1.0 / (GAMMA * hh);
            for (int i = 0; i < n * n; i++) lu[i] = -J[i];
            for (int i = 0; i < n; i++) lu[i * n + i] += ghinv;
            if (lu_factor(n, lu, iwork) != 0) {
                tail[KEPT] = 0.0;
                snprintf(message, message_size, "ROS34PW2: singular iteration matrix at t=%g s", *t);
                return -1;
            }
            tail[H_LU] = hh;
        }
        /* the LU at a step size within rounding of hh: W = (h_lu / hh) J, solved exactly */
        double scale = hh / tail[H_LU];
        for (int s = 0; s < STAGES; s++) {
            double *Ks = K + s * n;
            if (s == 0) {
                memcpy(fcn, f0, sizeof(double) * n);
            } else {
                memcpy(ynew, x, sizeof(double) * n);
                for (int j = 0; j < s; j++)
                    for (int i = 0; i < n; i++) ynew[i] += A[s][j] * K[j * n + i];
                f(ctx, *t + ALPHA[s] * hh, ynew, fcn);
            }
            memcpy(Ks, fcn, sizeof(double) * n);
            for (int j = 0; j < s; j++)
                for (int i = 0; i < n; i++) Ks[i] += C[s][j] / hh * K[j * n + i];
            lu_solve(n, lu, iwork, Ks, scale);
        }
        int finite = 1;
        for (int i = 0; i < n; i++) {
            ynew[i] = x[i];
            yerr[i] = 0.0;
            for (int s = 0; s < STAGES; s++) {
                ynew[i] += M[s] * K[s * n + i];
                yerr[i] += E[s] * K[s * n + i];
            }
            if (!isfinite(ynew[i])) finite = 0;
        }
        double err = finite ? error_norm(n, x, ynew, yerr, rtol, atol) : INFINITY;
        double fac = err > 0.0 ? FAC_SAFE / pow(err, 1.0 / ORDER_ERROR) : FAC_MAX;
        fac = fmin(FAC_MAX, fmax(FAC_MIN, fac));
        if (err <= 1.0) {
            memcpy(x, ynew, sizeof(double) * n);
            *t = last ? t_end : *t + hh;
            if (rejected_last) fac = fmin(fac, 1.0);
            tail[AGE] += 1.0;
            /* a step shortened to hit t_end does not shrink the next proposal */
            *h = last ? fmax(h_proposal, hh * fac) : hh * fac;
            return 0;
        }
        if (!fresh) {  /* rejected with a kept Jacobian: a new one at (t, x), the same step again */
            jacobian(f, jac, ctx, n, *t, x, f0, J, tmp);
            fresh = 1;
            tail[AGE] = 0.0;
            tail[H_LU] = 0.0;
            continue;
        }
        hh *= rejected_last ? FAC_REJECT : fac;
        rejected_last = 1;
        last = 0;
    }
}

int solver_integrate(solver_rhs f, solver_jac jac, void *ctx, int n, double *t, double t_end, double *x,
                     double *h, double rtol, double atol, double *work, int *iwork,
                     char *message, size_t message_size) {
    for (int steps = 0; *t < t_end; steps++) {
        if (steps >= MAX_STEPS) {
            snprintf(message, message_size, "ROS34PW2: more than %d steps between t=%g s and t=%g s",
                     MAX_STEPS, *t, t_end);
            return -1;
        }
        if (solver_step(f, jac, ctx, n, t, t_end, x, h, rtol, atol, work, iwork, message, message_size) != 0)
            return -1;
    }
    return 0;
}
