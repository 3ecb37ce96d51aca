/* Typed-signal blocks (blocks/logic.py): DataTypeConversion, Compare, Logic (TypedConstant and
   TypedStep use the Constant and Step fragments). Every value is a double; Booleans are 0 or 1.
   See block.h. */
#include <math.h>

#include "block.h"

/* output dtype codes of DataTypeConversion (n[1]) and their ranges */
enum { TO_FLOAT64, TO_FLOAT32, TO_BOOL, TO_INT, TO_INT8, TO_UINT8, TO_INT16, TO_UINT16, TO_UINT32, TO_INT64,
       TO_UINT64 };
static const double RANGE[][2] = {
    {0, 0}, {0, 0}, {0, 1}, {-2147483648.0, 2147483647.0}, {-128.0, 127.0}, {0.0, 255.0},
    {-32768.0, 32767.0}, {0.0, 65535.0}, {0.0, 4294967295.0}, {-9223372036854775808.0, 9223372036854775807.0},
    {0.0, 18446744073709551615.0}};

/* rounding codes (ip[0]): 0 round (half away from zero), 1 floor, 2 ceil, 3 fix, 4 nearest even */
static double round_by(int rounding, double v) {
    switch (rounding) {
    case 0: return v >= 0.0 ? floor(v + 0.5) : ceil(v - 0.5);
    case 1: return floor(v);
    case 2: return ceil(v);
    case 3: return trunc(v);
    default: return nearbyint(v);
    }
}

/* DataTypeConversion: n = [size, output dtype code]; ip = [rounding] */
void data_type_conversion_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) {
        double v = u[i];
        switch (n[1]) {
        case TO_FLOAT64: y[i] = v; break;
        case TO_FLOAT32: y[i] = (double)(float)v; break;
        case TO_BOOL: y[i] = v != 0.0; break;
        default: y[i] = fmin(fmax(round_by(ip[0], v), RANGE[n[1]][0]), RANGE[n[1]][1]);
        }
    }
}

/* Compare: n = [size, op (0 <, 1 <=, 2 ==, 3 !=, 4 >=, 5 >), with threshold]; p = threshold
   (size) when n[2]; indicators u1 - u2 */
void compare_outputs(BLOCK_ARGS, double *y) {
    (void)ip; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) {
        double a = u[i], b = n[2] ? p[i] : u[n[0] + i];
        int r = 0;
        switch (n[1]) {
        case 0: r = a < b; break;
        case 1: r = a <= b; break;
        case 2: r = a == b; break;
        case 3: r = a != b; break;
        case 4: r = a >= b; break;
        default: r = a > b;
        }
        y[i] = r;
    }
}

void compare_zero_crossings(BLOCK_ARGS, double *z) {
    (void)ip; (void)t; (void)x; (void)d;
    for (int i = 0; i < n[0]; i++) z[i] = u[i] - (n[2] ? p[i] : u[n[0] + i]);
}

/* Logic: n = [size, inputs, op (0 and, 1 or, 2 xor, 3 not)] */
void logic_outputs(BLOCK_ARGS, double *y) {
    (void)p; (void)ip; (void)t; (void)x; (void)d;
    int w = n[0];
    for (int i = 0; i < w; i++) {
        int count = 0;
        for (int j = 0; j < n[1]; j++) count += u[j * w + i] != 0.0;
        switch (n[2]) {
        case 0: y[i] = count == n[1]; break;
        case 1: y[i] = count > 0; break;
        case 2: y[i] = count % 2; break;
        default: y[i] = count == 0;
        }
    }
}
