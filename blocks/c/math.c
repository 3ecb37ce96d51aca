/* Algebraic blocks (blocks/math.py): Gain, Sum, Product, Saturation, Mux, Demux. See block.h.
   (Function runs Python code and has no C fragment.) */
#include <math.h>

#include "block.h"

/* Gain: n = [kind (0 scalar k, 1 elementwise vector k, 2 matrix k), rows, cols]; p = k
   (row-major for a matrix) */
void gain_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)x; (void)d;
    int rows = n[1], cols = n[2];
    for (int i = 0; i < rows; i++) {
        if (n[0] == 0) { y[i] = p[0] * u[i]; continue; }
        if (n[0] == 1) { y[i] = p[i] * u[i]; continue; }
        double acc = 0.0;
        for (int j = 0; j < cols; j++) acc += p[i * cols + j] * u[j];
        y[i] = acc;
    }
}

void gain_jacobian(BLOCK_ARGS, double *A) {
    (void)ip; (void)t; (void)x; (void)d; (void)u;
    int rows = n[1], cols = n[2];
    for (int i = 0; i < rows; i++) {
        if (n[0] != 2) { A[i * rows + i] = n[0] == 0 ? p[0] : p[i]; continue; }
        for (int j = 0; j < cols; j++) A[i * cols + j] = p[i * cols + j];
    }
}

/* Sum: n = [width, inputs, sign of each input (+1 / -1)] */
void sum_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)ip; (void)t; (void)x; (void)d;
    int w = n[0];
    for (int i = 0; i < w; i++) {
        double acc = 0.0;
        for (int j = 0; j < n[1]; j++) acc += n[2 + j] * u[j * w + i];
        y[i] = acc;
    }
}

void sum_jacobian(BLOCK_ARGS, double *A) {
    (void)p; (void)ip; (void)t; (void)x; (void)d; (void)u;
    int w = n[0], m = n[0] * n[1];
    for (int i = 0; i < w; i++)
        for (int j = 0; j < n[1]; j++) A[i * m + j * w + i] = n[2 + j];
}

/* Product: n = [width, inputs, +1 multiply / -1 divide per input] */
void product_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)ip; (void)t; (void)x; (void)d;
    int w = n[0];
    for (int i = 0; i < w; i++) {
        double acc = 1.0;
        for (int j = 0; j < n[1]; j++) acc = n[2 + j] > 0 ? acc * u[j * w + i] : acc / u[j * w + i];
        y[i] = acc;
    }
}

/* Saturation: n = [width]; p = [lower (n), upper (n)]; indicators u - lower, u - upper */
void saturation_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) y[i] = fmin(fmax(u[i], p[i]), p[n[0] + i]);
}

void saturation_jacobian(BLOCK_ARGS, double *A) {
    (void)ip; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) A[i * n[0] + i] = p[i] <= u[i] && u[i] <= p[n[0] + i] ? 1.0 : 0.0;
}

void saturation_zero_crossings(BLOCK_ARGS, double *z) {
    (void)ip; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) {
        z[i] = u[i] - p[i];
        z[n[0] + i] = u[i] - p[n[0] + i];
    }
}

/* Mux and Demux: n = [total width]; y = u */
void copy_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)ip; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) y[i] = u[i];
}

void copy_jacobian(BLOCK_ARGS, double *A) {
    (void)p; (void)ip; (void)t; (void)x; (void)d; (void)u;
    for (int i = 0; i < n[0]; i++) A[i * n[0] + i] = 1.0;
}
