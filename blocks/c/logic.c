/* Typed signals (blocks/logic.py): DataTypeConversion, Compare, Logic; values are doubles
   (integers whole numbers, Booleans 0 or 1). The typed Constant and Step are the sources'
   fragments (sources.c). See block.h. */
#include <math.h>

#include "block.h"

/* the ranges of the integer dtypes, by their index in logic.DTYPES (float64, float32, int,
   int8, uint8, int16, uint16, uint32, int64, uint64, bool) */
static const double LOWEST[] = {0.0, 0.0, -2147483648.0, -128.0, 0.0, -32768.0, 0.0, 0.0,
                                -9223372036854775808.0, 0.0, 0.0};
static const double HIGHEST[] = {0.0, 0.0, 2147483647.0, 127.0, 255.0, 32767.0, 65535.0, 4294967295.0,
                                 9223372036854775807.0, 18446744073709551615.0, 1.0};

static double rounded(double v, int mode) {   /* round (half away from zero), floor, ceil, fix, nearest_even */
    switch (mode) {
    case 0: return v >= 0.0 ? floor(v + 0.5) : ceil(v - 0.5);
    case 1: return floor(v);
    case 2: return ceil(v);
    case 3: return trunc(v);
    default: return rint(v);
    }
}

/* DataTypeConversion: n = [width]; ip = [dtype (index in DTYPES), rounding] */
void conversion_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)t; (void)x; (void)d;
    int dtype = ip[0];
    for (int i = 0; i < n[0]; i++) {
        double v = u[i];
        if (dtype == 10) y[i] = v != 0.0;
        else if (dtype >= 2) {
            double r = rounded(v, ip[1]);
            y[i] = r < LOWEST[dtype] ? LOWEST[dtype] : (r > HIGHEST[dtype] ? HIGHEST[dtype] : r);
        }
        else if (dtype == 1) y[i] = (double)(float)v;
        else y[i] = v;
    }
}

/* Compare: n = [width, 1: against p = threshold (width), 0: u = [u1, u2]];
   ip = [op: <, <=, ==, !=, >=, >] */
void compare_outputs(BLOCK_ARGS, double *y) {
    (void)t; (void)x; (void)d;
    int w = n[0];
    const double *b = n[1] ? p : u + w;
    for (int i = 0; i < w; i++) {
        double a = u[i], c = b[i];
        switch (ip[0]) {
        case 0: y[i] = a < c; break;
        case 1: y[i] = a <= c; break;
        case 2: y[i] = a == c; break;
        case 3: y[i] = a != c; break;
        case 4: y[i] = a >= c; break;
        default: y[i] = a > c;
        }
    }
}

void compare_zero_crossings(BLOCK_ARGS, double *z) {
    (void)ip; (void)t; (void)x; (void)d;
    int w = n[0];
    const double *b = n[1] ? p : u + w;
    for (int i = 0; i < w; i++) z[i] = u[i] - b[i];
}

/* Logic: n = [width, inputs]; ip = [op: and, or, xor, not]; u = [u1, ..., un] */
void logic_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)t; (void)x; (void)d;
    int w = n[0];
    for (int i = 0; i < w; i++) {
        int r = u[i] != 0.0;
        if (ip[0] == 3) r = !r;
        for (int k = 1; k < n[1]; k++) {
            int b = u[k * w + i] != 0.0;
            r = ip[0] == 0 ? (r && b) : (ip[0] == 1 ? (r || b) : (r != b));
        }
        y[i] = r;
    }
}
