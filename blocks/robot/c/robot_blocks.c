/* The robot's blocks (blocks/robot/): ReferenceGenerator, JointController,
   ForwardKinematics and the FlexibleRobot plant, on top of the generated dynamics
   (fmus/robot/robot_dynamics.c). See blocks/c/block.h. */
#include <math.h>

#include "block.h"
#include "robot_dynamics.h"

/* ReferenceGenerator (seed 5.1-5.4): p = [alpha (s), qa_ref0 (3, rad), robot parameters
   (ROBOT_NP)]; x = w = [w1 (3), w2 (3), z = n qm_ref (3)]; u = qa_ref; y = [qm_ref, qad_ref,
   qadd_ref] (as refgen_outputs and refgen_derivatives of blocks/robot/dynamics.py) */
#define REFGEN_ROBOT 4

void reference_generator_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)n; (void)ip; (void)d0;
    const double *rp = p + REFGEN_ROBOT, *qa0 = p + 1;
    double G[3];
    robot_gravity(qa0, rp, G);
    for (int j = 0; j < 3; j++) {
        x0[j] = qa0[j];
        x0[3 + j] = 0.0;
        x0[6 + j] = qa0[j] + G[j] / rp[ROBOT_P_K1 + j];
    }
}

void reference_generator_outputs(BLOCK_ARGS, double *y) {
    (void)n; (void)ip; (void)t; (void)d;
    const double *rp = p + REFGEN_ROBOT;
    double alpha = p[0];
    for (int j = 0; j < 3; j++) {
        double qad = (u[j] - x[j]) / alpha;
        y[j] = x[6 + j] / rp[ROBOT_P_n1 + j];
        y[3 + j] = qad;
        y[6 + j] = (qad - x[3 + j]) / alpha;
    }
}

void reference_generator_derivatives(BLOCK_ARGS, double *dx) {
    const double *rp = p + REFGEN_ROBOT;
    double y[9], M[9], C[3], G[3];
    reference_generator_outputs(n, p, ip, t, x, d, u, y);
    robot_rigid_terms(u, y + 3, rp, M, C, G);
    for (int j = 0; j < 3; j++) {
        double torque = C[j] + G[j] + rp[ROBOT_P_K1 + j] * u[j] + rp[ROBOT_P_D1 + j] * y[3 + j];
        for (int k = 0; k < 3; k++) torque += M[3 * j + k] * y[6 + k];
        dx[j] = y[3 + j];
        dx[3 + j] = y[6 + j];
        dx[6 + j] = (torque - rp[ROBOT_P_K1 + j] * x[6 + j]) / rp[ROBOT_P_D1 + j];
    }
}

/* rows [y (9), dx (9)], columns [x (9), qa_ref (3)] (as refgen_jacobian of dynamics.py) */
void reference_generator_jacobian(BLOCK_ARGS, double *A) {
    const double *rp = p + REFGEN_ROBOT;
    double alpha = p[0], a2 = p[0] * p[0];
    double y[9], M[9], C[3], G[3], dM[27], dC_dqa[9], dC_dqad[9], dG[9];
    reference_generator_outputs(n, p, ip, t, x, d, u, y);
    robot_rigid_terms(u, y + 3, rp, M, C, G);
    robot_rigid_partials(u, y + 3, rp, dM, dC_dqa, dC_dqad, dG);
#define AR(r, c) A[(r) * 12 + (c)]
    for (int j = 0; j < 3; j++) {
        AR(j, 6 + j) = 1.0 / rp[ROBOT_P_n1 + j];                        /* qm_ref = z / n */
        AR(3 + j, j) = -1.0 / alpha;                                     /* qad_ref */
        AR(3 + j, 9 + j) = 1.0 / alpha;
        AR(6 + j, j) = -1.0 / a2;                                        /* qadd_ref */
        AR(6 + j, 3 + j) = -1.0 / alpha;
        AR(6 + j, 9 + j) = 1.0 / a2;
        for (int c = 0; c < 12; c++) {
            AR(9 + j, c) = AR(3 + j, c);                                 /* w1' = qad_ref */
            AR(12 + j, c) = AR(6 + j, c);                                /* w2' = qadd_ref */
        }
    }
    for (int j = 0; j < 3; j++) {
        double D = rp[ROBOT_P_D1 + j];
        for (int l = 0; l < 3; l++) {
            double t_qa = dC_dqa[3 * j + l] + dG[3 * j + l];
            for (int k = 0; k < 3; k++) t_qa += dM[9 * l + 3 * j + k] * y[6 + k];
            if (l == j) t_qa += rp[ROBOT_P_K1 + j];
            double t_qad = dC_dqad[3 * j + l] + (l == j ? D : 0.0), t_qadd = M[3 * j + l];
            AR(15 + j, 9 + l) = (t_qa + t_qad / alpha + t_qadd / a2) / D;
            AR(15 + j, l) = (-t_qad / alpha - t_qadd / a2) / D;
            AR(15 + j, 3 + l) = -t_qadd / alpha / D;
        }
        AR(15 + j, 6 + j) = -rp[ROBOT_P_K1 + j] / D;
    }
#undef AR
}

/* JointController (seed 5.4-5.7): p = [P (3), I (3), D (3), N, torque_limit, kb, derivative_weight c,
   qa_ref0 (3, rad), robot parameters (ROBOT_NP)]; ip = [feed_forward (0/1), anti_windup (0 none,
   1 clamping, 2 back-calculation), feed_forward_terms (0 gravity, 1 model)]; x = [integrals (3),
   derivative filters (3), with c < 1 the reference filters (3, rad)]; u = [qa_ref (3), qm_ref (3),
   qm (3), with the model's feed-forward qad_ref (3, rad/s), qadd_ref (3, rad/s2)]; y = tau (3, N.m) */
enum { C_P = 0, C_I = 3, C_D = 6, C_N = 9, C_LIM = 10, C_KB = 11, C_CW = 12, C_QA0 = 13, C_ROBOT = 16 };

static void controller_raw(const double *p, const int *ip, const double *x, const double *u, double *raw) {
    double ff[3] = {0.0, 0.0, 0.0};
    if (ip[0] != 0 && ip[2] == 1) {        /* n (M qadd_ref + C + G), as blocks/robot/feedforward.py */
        double M[9], C[3], G[3];
        robot_rigid_terms(u, u + 9, p + C_ROBOT, M, C, G);
        for (int j = 0; j < 3; j++) {
            double torque = C[j] + G[j];
            for (int k = 0; k < 3; k++) torque += M[3 * j + k] * u[12 + k];
            ff[j] = p[C_ROBOT + ROBOT_P_n1 + j] * torque;
        }
    } else if (ip[0] != 0) {
        double G[3];
        robot_gravity(u, p + C_ROBOT, G);
        for (int j = 0; j < 3; j++) ff[j] = p[C_ROBOT + ROBOT_P_n1 + j] * G[j];
    }
    for (int j = 0; j < 3; j++) {
        double e = u[3 + j] - u[6 + j];
        raw[j] = p[C_P + j] * e + x[j] + p[C_D + j] * p[C_N] * (e - x[3 + j]) + ff[j];
        if (p[C_CW] != 1.0) raw[j] -= (1.0 - p[C_CW]) * p[C_D + j] * p[C_N] * (u[3 + j] - x[6 + j]);
    }
}

void joint_controller_initial(const int *n, const double *p, const int *ip, double *x0, double *d0) {
    (void)n; (void)ip; (void)d0;
    for (int j = 0; j < 6; j++) x0[j] = 0.0;
    if (p[C_CW] != 1.0) {          /* the reference filters at rest at qm_ref(0) = (qa_ref0 + G / K) / n */
        const double *rp = p + C_ROBOT, *qa0 = p + C_QA0;
        double G[3];
        robot_gravity(qa0, rp, G);
        for (int j = 0; j < 3; j++) x0[6 + j] = (qa0[j] + G[j] / rp[ROBOT_P_K1 + j]) / rp[ROBOT_P_n1 + j];
    }
}

void joint_controller_outputs(BLOCK_ARGS, double *y) {
    (void)n; (void)t; (void)d;
    double raw[3], lim = p[C_LIM];
    controller_raw(p, ip, x, u, raw);
    for (int j = 0; j < 3; j++) y[j] = fmin(fmax(raw[j], -lim), lim);
}

void joint_controller_derivatives(BLOCK_ARGS, double *dx) {
    (void)n; (void)t; (void)d;
    double raw[3], lim = p[C_LIM];
    controller_raw(p, ip, x, u, raw);
    for (int j = 0; j < 3; j++) {
        double e = u[3 + j] - u[6 + j], push = p[C_I + j] * e;
        dx[3 + j] = p[C_N] * (e - x[3 + j]);
        if (p[C_CW] != 1.0) dx[6 + j] = p[C_N] * (u[3 + j] - x[6 + j]);
        if (ip[1] == 1) dx[j] = (raw[j] > lim && push > 0.0) || (raw[j] < -lim && push < 0.0) ? 0.0 : push;
        else if (ip[1] == 2) dx[j] = push + p[C_KB] * (fmin(fmax(raw[j], -lim), lim) - raw[j]);
        else dx[j] = push;
    }
}

/* rows [tau (3), integrals' (3), filters' (3), reference filters' (3) when c < 1], columns
   [x (6 or 9), u (9, or 15 with the model's feed-forward)] (as _controller_jacobian of
   controller.py, fixed gains) */
void joint_controller_jacobian(BLOCK_ARGS, double *A) {
    (void)n; (void)t; (void)d;
    const double *rp = p + C_ROBOT;
    int model = ip[0] != 0 && ip[2] == 1, o = p[C_CW] != 1.0 ? 9 : 6, w = o + (model ? 15 : 9);
    double raw[3], ff[27] = {0}, draw[3][24] = {{0}}, lim = p[C_LIM], nf = p[C_N];
    double cw = (1.0 - p[C_CW]) * nf;      /* the reference filter's weight in the derivative */
    controller_raw(p, ip, x, u, raw);
    if (ip[0] != 0) {                      /* d tau_ff / d [qa_ref, qad_ref, qadd_ref] (3 x 9) */
        double M[9], C[3], G[3], dM[27], dC_dqa[9], dC_dqad[9], dG[9], still[3] = {0.0, 0.0, 0.0};
        const double *qad = model ? u + 9 : still;
        robot_rigid_terms(u, qad, rp, M, C, G);
        robot_rigid_partials(u, qad, rp, dM, dC_dqa, dC_dqad, dG);
        for (int j = 0; j < 3; j++) {
            double nj = rp[ROBOT_P_n1 + j];
            for (int l = 0; l < 3; l++) {
                double d_qa = dG[3 * j + l];
                if (model) {
                    d_qa += dC_dqa[3 * j + l];
                    for (int k = 0; k < 3; k++) d_qa += dM[9 * l + 3 * j + k] * u[12 + k];
                    ff[9 * j + 3 + l] = nj * dC_dqad[3 * j + l];
                    ff[9 * j + 6 + l] = nj * M[3 * j + l];
                }
                ff[9 * j + l] = nj * d_qa;
            }
        }
    }
    for (int j = 0; j < 3; j++) {
        double P = p[C_P + j], D = p[C_D + j];
        draw[j][j] = 1.0;
        draw[j][3 + j] = -D * nf;
        draw[j][o + 3 + j] = P + D * (nf - cw);
        draw[j][o + 6 + j] = -(P + D * nf);
        if (o > 6) draw[j][6 + j] = D * cw;
        for (int k = 0; k < 3; k++) {
            draw[j][o + k] = ff[9 * j + k];
            if (model) {
                draw[j][o + 9 + k] = ff[9 * j + 3 + k];
                draw[j][o + 12 + k] = ff[9 * j + 6 + k];
            }
        }
    }
    for (int j = 0; j < 3; j++) {
        double inside = -lim <= raw[j] && raw[j] <= lim ? 1.0 : 0.0, I = p[C_I + j];
        double e = u[3 + j] - u[6 + j], push = I * e;
        int outward = (raw[j] > lim && push > 0.0) || (raw[j] < -lim && push < 0.0);
        for (int c = 0; c < w; c++) A[j * w + c] = inside * draw[j][c];
        A[(6 + j) * w + 3 + j] = -nf;
        A[(6 + j) * w + o + 3 + j] = nf;
        A[(6 + j) * w + o + 6 + j] = -nf;
        if (o > 6) {
            A[(9 + j) * w + 6 + j] = -nf;
            A[(9 + j) * w + o + 3 + j] = nf;
        }
        if (!(ip[1] == 1 && outward)) {
            A[(3 + j) * w + o + 3 + j] = I;
            A[(3 + j) * w + o + 6 + j] = -I;
        }
        if (ip[1] == 2)
            for (int c = 0; c < w; c++) A[(3 + j) * w + c] += p[C_KB] * (inside - 1.0) * draw[j][c];
    }
}

/* ForwardKinematics (4.13): p = lengths L1, L2, L3 (m); u = q (rad); y = tool position (m) */
void forward_kinematics_outputs(BLOCK_ARGS, double *y) {
    (void)n; (void)ip; (void)t; (void)x; (void)d;
    double l1 = p[0], l2 = p[1], l3 = p[2];
    double c2 = cos(u[1]), s2 = sin(u[1]), c3 = cos(u[2]), s3 = sin(u[2]);
    double reach = c2 * (l3 * c3 + l2) - l3 * s2 * s3;
    y[0] = cos(u[0]) * reach;
    y[1] = sin(u[0]) * reach;
    y[2] = l3 * c2 * s3 + s2 * (l3 * c3 + l2) + l1;
}

/* d tool position / d q (3 x 3); reach = L2 cos q2 + L3 cos(q2 + q3) */
void forward_kinematics_jacobian(BLOCK_ARGS, double *A) {
    (void)n; (void)ip; (void)t; (void)x; (void)d;
    double l2 = p[1], l3 = p[2], c1 = cos(u[0]), s1 = sin(u[0]);
    double reach = l2 * cos(u[1]) + l3 * cos(u[1] + u[2]);
    double d2 = -l2 * sin(u[1]) - l3 * sin(u[1] + u[2]), d3 = -l3 * sin(u[1] + u[2]);
    A[0] = -s1 * reach; A[1] = c1 * d2; A[2] = c1 * d3;
    A[3] = c1 * reach;  A[4] = s1 * d2; A[5] = s1 * d3;
    A[6] = 0.0;         A[7] = reach;   A[8] = l3 * cos(u[1] + u[2]);
}
