/* Continuous blocks (blocks/continuous.py): Integrator, StateSpace, TransferFunction,
   Derivative, PID. See block.h. */
#include <math.h>

#include "block.h"

/* Integrator: n = [width, limited]; p = [x0 (n), lower (n), upper (n)]; held at a limit;
   indicators x - lower, x - upper (when limited); an event clips x into the limits */
void integrator_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)ip; (void)d0;
    for (int i = 0; i < n[0]; i++) x0[i] = p[i];
}

void integrator_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)d; (void)u;
    const double *lo = p + n[0], *hi = p + 2 * n[0];
    for (int i = 0; i < n[0]; i++) y[i] = fmin(fmax(x[i], lo[i]), hi[i]);
}

void integrator_derivatives(BLOCK_ARGS, double *dx) {
    (void)ip; (void)t; (void)d;
    const double *lo = p + n[0], *hi = p + 2 * n[0];
    for (int i = 0; i < n[0]; i++)
        dx[i] = (x[i] >= hi[i] && u[i] > 0.0) || (x[i] <= lo[i] && u[i] < 0.0) ? 0.0 : u[i];
}

/* rows [y, dx], columns [x, u]: y = clip(x) has slope 1 within the limits, dx = u while not held */
void integrator_jacobian(BLOCK_ARGS, double *A) {
    (void)ip; (void)t; (void)d;
    int w = n[0], c = 2 * n[0];
    const double *lo = p + n[0], *hi = p + 2 * n[0];
    for (int i = 0; i < w; i++) {
        A[i * c + i] = lo[i] <= x[i] && x[i] <= hi[i] ? 1.0 : 0.0;
        if (!((x[i] >= hi[i] && u[i] > 0.0) || (x[i] <= lo[i] && u[i] < 0.0))) A[(w + i) * c + w + i] = 1.0;
    }
}

void integrator_zero_crossings(BLOCK_ARGS, double *z) {
    (void)ip; (void)t; (void)d; (void)u;
    const double *lo = p + n[0], *hi = p + 2 * n[0];
    for (int i = 0; i < n[0]; i++) {
        z[i] = x[i] - lo[i];
        z[n[0] + i] = x[i] - hi[i];
    }
}

int integrator_event(BLOCK_EVENT_ARGS) {
    (void)ip; (void)t; (void)d; (void)u;
    const double *lo = p + n[0], *hi = p + 2 * n[0];
    int changed = 0;
    for (int i = 0; i < n[0]; i++) {
        double clipped = fmin(fmax(x[i], lo[i]), hi[i]);
        if (clipped != x[i]) { x[i] = clipped; changed = 2; }
    }
    return changed;
}

/* StateSpace: n = [states, inputs, outputs]; p = [A (n x n), B (n x m), C (q x n),
   D (q x m), x0 (n)], row-major */
void state_space_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)ip; (void)d0;
    int ns = n[0], m = n[1], q = n[2];
    const double *start = p + ns * ns + ns * m + q * ns + q * m;
    for (int i = 0; i < ns; i++) x0[i] = start[i];
}

void state_space_derivatives(BLOCK_ARGS, double *dx) {
    (void)ip; (void)t; (void)d;
    int ns = n[0], m = n[1];
    const double *A = p, *B = p + ns * ns;
    for (int i = 0; i < ns; i++) {
        double acc = 0.0;
        for (int j = 0; j < ns; j++) acc += A[i * ns + j] * x[j];
        for (int j = 0; j < m; j++) acc += B[i * m + j] * u[j];
        dx[i] = acc;
    }
}

void state_space_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)d;
    int ns = n[0], m = n[1], q = n[2];
    const double *C = p + ns * ns + ns * m, *D = C + q * ns;
    for (int i = 0; i < q; i++) {
        double acc = 0.0;
        for (int j = 0; j < ns; j++) acc += C[i * ns + j] * x[j];
        for (int j = 0; j < m; j++) acc += D[i * m + j] * u[j];
        y[i] = acc;
    }
}

/* rows [y (q), dx (n)], columns [x (n), u (m)]: [[C, D], [A, B]] */
void state_space_jacobian(BLOCK_ARGS, double *J) {
    (void)ip; (void)t; (void)x; (void)d; (void)u;
    int ns = n[0], m = n[1], q = n[2], c = ns + m;
    const double *A = p, *B = p + ns * ns, *C = B + ns * m, *D = C + q * ns;
    for (int i = 0; i < q; i++) {
        for (int j = 0; j < ns; j++) J[i * c + j] = C[i * ns + j];
        for (int j = 0; j < m; j++) J[i * c + ns + j] = D[i * m + j];
    }
    for (int i = 0; i < ns; i++) {
        for (int j = 0; j < ns; j++) J[(q + i) * c + j] = A[i * ns + j];
        for (int j = 0; j < m; j++) J[(q + i) * c + ns + j] = B[i * m + j];
    }
}

/* TransferFunction: n = [len(den)]; p = [num (padded in front to len(den)), den],
   descending powers of s; the controllable canonical form of scipy.signal.tf2ss:
   x1' = (u - a1 x1 - ... - an xn), x(i+1)' = xi; y = sum (b(i) - b0 a(i)) xi + b0 u,
   with a = den / den[0], b = num / den[0] */
void transfer_function_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)p; (void)ip; (void)d0;
    for (int i = 0; i < n[0] - 1 || i == 0; i++) x0[i] = 0.0;  /* den of length 1: one state, x' = 0 */
}

void transfer_function_derivatives(BLOCK_ARGS, double *dx) {
    (void)ip; (void)t; (void)d;
    int ns = n[0] - 1;
    const double *den = p + n[0];
    if (ns == 0) { dx[0] = 0.0; return; }
    double acc = 0.0;
    for (int j = 0; j < ns; j++) acc += -(den[j + 1] / den[0]) * x[j];
    dx[0] = acc + u[0];
    for (int i = 1; i < ns; i++) dx[i] = x[i - 1];
}

void transfer_function_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)d;
    int ns = n[0] - 1;
    const double *num = p, *den = p + n[0];
    double b0 = num[0] / den[0], acc = 0.0;
    for (int j = 0; j < ns; j++) acc += (num[j + 1] / den[0] - b0 * (den[j + 1] / den[0])) * x[j];
    y[0] = acc + b0 * u[0];
}

/* rows [y, dx (ns)], columns [x (ns), u]; with no state (den of length 1) dx = 0 of one state */
void transfer_function_jacobian(BLOCK_ARGS, double *J) {
    (void)ip; (void)t; (void)x; (void)d; (void)u;
    int ns = n[0] - 1, c = (ns > 0 ? ns : 1) + 1;
    const double *num = p, *den = p + n[0];
    double b0 = num[0] / den[0];
    if (ns == 0) { J[1] = b0; return; }
    for (int j = 0; j < ns; j++) {
        J[j] = num[j + 1] / den[0] - b0 * (den[j + 1] / den[0]);
        J[c + j] = -(den[j + 1] / den[0]);
    }
    J[ns] = b0;
    J[c + ns] = 1.0;
    for (int i = 1; i < ns; i++) J[(1 + i) * c + i - 1] = 1.0;
}

/* Derivative: n = [width]; p = [a (s), x0 (n)]; y = x' = (u - x) / a */
void derivative_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)ip; (void)d0;
    for (int i = 0; i < n[0]; i++) x0[i] = p[1 + i];
}

void derivative_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)d;
    for (int i = 0; i < n[0]; i++) y[i] = (u[i] - x[i]) / p[0];
}

void derivative_derivatives(BLOCK_ARGS, double *dx) {
    (void)ip; (void)t; (void)d;
    for (int i = 0; i < n[0]; i++) dx[i] = (u[i] - x[i]) / p[0];
}

void derivative_jacobian(BLOCK_ARGS, double *A) {
    (void)ip; (void)t; (void)x; (void)d; (void)u;
    int w = n[0], c = 2 * n[0];
    for (int i = 0; i < w; i++) {
        A[i * c + i] = A[(w + i) * c + i] = -1.0 / p[0];
        A[i * c + w + i] = A[(w + i) * c + w + i] = 1.0 / p[0];
    }
}

/* PID: n = [width]; p = [kp, ki, kd, N, lower, upper, kb, e0] (n each); ip = [anti_windup:
   0 none, 1 clamping, 2 back-calculation]; x = [integrals (n), derivative filters (n)] */
enum { KP, KI, KD, NF, LO, HI, KB, E0 };
#define PID(k, i) p[(k) * n[0] + (i)]

static double pid_raw(const int *n, const double *p, const double *x, const double *u, int i) {
    return PID(KP, i) * u[i] + PID(KI, i) * x[i] + PID(KD, i) * PID(NF, i) * (u[i] - x[n[0] + i]);
}

void pid_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)ip; (void)d0;
    for (int i = 0; i < n[0]; i++) {
        x0[i] = 0.0;
        x0[n[0] + i] = PID(E0, i);
    }
}

void pid_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)d;
    for (int i = 0; i < n[0]; i++) y[i] = fmin(fmax(pid_raw(n, p, x, u, i), PID(LO, i)), PID(HI, i));
}

void pid_derivatives(BLOCK_ARGS, double *dx) {
    (void)t; (void)d;
    for (int i = 0; i < n[0]; i++) {
        double e = u[i], raw = pid_raw(n, p, x, u, i), lo = PID(LO, i), hi = PID(HI, i);
        double sat = fmin(fmax(raw, lo), hi);
        dx[n[0] + i] = PID(NF, i) * (e - x[n[0] + i]);
        if (ip[0] == 1) dx[i] = (raw > hi && e > 0.0) || (raw < lo && e < 0.0) ? 0.0 : e;
        else if (ip[0] == 2) dx[i] = e + PID(KB, i) * (sat - raw);
        else dx[i] = e;
    }
}

/* rows [y (n), integrals' (n), filters' (n)], columns [integrals (n), filters (n), e (n)] */
void pid_jacobian(BLOCK_ARGS, double *A) {
    (void)t; (void)d;
    int w = n[0], c = 3 * n[0];
    for (int i = 0; i < w; i++) {
        double e = u[i], raw = pid_raw(n, p, x, u, i), lo = PID(LO, i), hi = PID(HI, i), nf = PID(NF, i);
        double inside = lo <= raw && raw <= hi ? 1.0 : 0.0;
        double g_int = PID(KI, i), g_filt = -PID(KD, i) * nf, g_e = PID(KP, i) + PID(KD, i) * nf;
        A[i * c + i] = inside * g_int;
        A[i * c + w + i] = inside * g_filt;
        A[i * c + 2 * w + i] = inside * g_e;
        A[(2 * w + i) * c + w + i] = -nf;
        A[(2 * w + i) * c + 2 * w + i] = nf;
        if (ip[0] == 1) {
            if (!((raw > hi && e > 0.0) || (raw < lo && e < 0.0))) A[(w + i) * c + 2 * w + i] = 1.0;
        } else if (ip[0] == 2) {
            double kb = PID(KB, i) * (inside - 1.0);
            A[(w + i) * c + i] = kb * g_int;
            A[(w + i) * c + w + i] = kb * g_filt;
            A[(w + i) * c + 2 * w + i] = 1.0 + kb * g_e;
        } else {
            A[(w + i) * c + 2 * w + i] = 1.0;
        }
    }
}
