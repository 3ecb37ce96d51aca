/* Directional derivatives of an exported model (fmi2GetDirectionalDerivative,
   fmi3GetDirectionalDerivative) and the first time derivatives of its outputs
   (fmi2GetRealOutputDerivatives). With HAS_JACOBIAN the model's exact partials
   (model_jacobian, kept while time, inputs, parameters, states and modes stay the same, so
   that one Jacobian serves a column per call); otherwise the model's outputs and state
   derivatives differentiated along a direction by central differences of model_outputs and
   model_derivatives (the same C code the FMU runs; error about 1e-10 relative on smooth
   models). The modes and discrete states stay as they are: the derivative within the
   current mode. See instance.h. */
#include "instance.h"

#include <float.h>
#include <math.h>
#include <string.h>

#define TIME (inst->d.r[VR_TIME])

static int is_known(unsigned vr) { return (vr >= VR_U && vr < VR_U + NU) || (vr >= VR_X && vr < VR_X + NX); }
static int is_unknown(unsigned vr) {
    return (vr >= VR_Y && vr < VR_Y + NY) || (vr >= VR_DX && vr < VR_DX + NX) || (vr >= VR_X && vr < VR_X + NX);
}

#if !HAS_JACOBIAN
/* Outputs and derivatives into r (the real array's layout) at r's states and inputs. */
static void evaluate(Instance *inst, double *r) {
    model_outputs(TIME, r + VR_X, r + VR_U, r + VR_RP, inst->d.ip, r + VR_Y);
    model_derivatives(TIME, r + VR_X, r + VR_U, r + VR_RP, inst->d.ip, r + VR_DX);
}
#endif

#if HAS_JACOBIAN
#define N_JAC ((NY + NX) * (NX + NU))

/* Is the Jacobian kept for the time, inputs, parameters, discrete states, states and modes
   the instance holds now? */
static int jacobian_current(const Instance *inst) {
    const double *r = inst->d.r, *key = inst->jac_key;
    return inst->jac_valid && r[VR_TIME] == key[VR_TIME]
        && memcmp(r + VR_U, key + VR_U, sizeof(double) * NU) == 0
        && memcmp(r + VR_RP, key + VR_RP, sizeof(double) * (VR_X + NX - VR_RP)) == 0
        && memcmp(inst->d.ip, inst->jac_ip_key, sizeof inst->d.ip) == 0;
}

const double *instance_jacobian(Instance *inst) {
    if (jacobian_current(inst)) return inst->jac;
    memset(inst->jac, 0, sizeof(double) * N_JAC);
    model_jacobian(TIME, inst->d.r + VR_X, inst->d.r + VR_U, inst->d.r + VR_RP, inst->d.ip, inst->jac);
    memcpy(inst->jac_key, inst->d.r, sizeof inst->d.r);
    memcpy(inst->jac_ip_key, inst->d.ip, sizeof inst->d.ip);
    inst->jac_valid = 1;
    return inst->jac;
}
#endif

int instance_directional_derivative(Instance *inst, const unsigned *unknowns, size_t n_unknowns,
                                    const unsigned *knowns, size_t n_knowns, const double *seed,
                                    double *sensitivity) {
    for (size_t j = 0; j < n_knowns; j++) {
        if (knowns[j] >= N_REAL_VR || !is_known(knowns[j])) {
            instance_log(inst, STATUS_ERROR, "logStatusError", "%s: directional derivative with respect to value "
                         "reference %u: only states and inputs are knowns", inst->name, knowns[j]);
            return STATUS_ERROR;
        }
    }
    for (size_t i = 0; i < n_unknowns; i++) {
        if (unknowns[i] >= N_REAL_VR || !is_unknown(unknowns[i])) {
            instance_log(inst, STATUS_ERROR, "logStatusError", "%s: directional derivative of value reference %u: "
                         "only outputs, state derivatives and states are unknowns", inst->name, unknowns[i]);
            return STATUS_ERROR;
        }
    }
    instance_update(inst);           /* the initial state and modes, where not yet known */
#if HAS_JACOBIAN
    const double *J = instance_jacobian(inst);
    for (size_t i = 0; i < n_unknowns; i++) {
        unsigned vr = unknowns[i];
        double acc = 0.0;
        for (size_t j = 0; j < n_knowns; j++) {
            unsigned k = knowns[j];
            if (vr >= VR_X && vr < VR_X + NX) {        /* a state: d x_i / d x_j = 1 when i = j */
                acc += k == vr ? seed[j] : 0.0;
                continue;
            }
            int row = vr >= VR_DX ? NY + (int)(vr - VR_DX) : (int)(vr - VR_Y);
            int col = k >= VR_X ? (int)(k - VR_X) : NX + (int)(k - VR_U);
            acc += J[row * (NX + NU) + col] * seed[j];
        }
        sensitivity[i] = acc;
    }
    return STATUS_OK;
#else
    double scale = 0.0, size = 0.0;
    for (size_t j = 0; j < n_knowns; j++) {
        scale = fmax(scale, fabs(inst->d.r[knowns[j]]));
        size = fmax(size, fabs(seed[j]));
    }
    if (size == 0.0) {
        for (size_t i = 0; i < n_unknowns; i++) sensitivity[i] = 0.0;
        return STATUS_OK;
    }
    double h = cbrt(DBL_EPSILON) * fmax(1.0, scale) / size;
    double *plus = inst->r_plus, *minus = inst->r_minus;
    memcpy(plus, inst->d.r, sizeof inst->d.r);
    memcpy(minus, inst->d.r, sizeof inst->d.r);
    for (size_t j = 0; j < n_knowns; j++) {
        plus[knowns[j]] += h * seed[j];
        minus[knowns[j]] -= h * seed[j];
    }
    evaluate(inst, plus);
    evaluate(inst, minus);
    for (size_t i = 0; i < n_unknowns; i++) {
        unsigned vr = unknowns[i];
        sensitivity[i] = (plus[vr] - minus[vr]) / (2.0 * h);
    }
    return STATUS_OK;
#endif
}

int instance_output_derivatives(Instance *inst, const unsigned *vrs, size_t n, double *values) {
    for (size_t i = 0; i < n; i++) {
        if (vrs[i] >= N_REAL_VR || !((vrs[i] >= VR_Y && vrs[i] < VR_Y + NY) || (vrs[i] >= VR_X && vrs[i] < VR_X + NX))) {
            instance_log(inst, STATUS_ERROR, "logStatusError", "%s: output derivative of value reference %u: "
                         "not an output", inst->name, vrs[i]);
            return STATUS_ERROR;
        }
    }
    instance_update(inst);
    /* along the trajectory: t, x + dx t, u + du t (du: the input derivatives, FMI 2) */
    double scale = fmax(1.0, fabs(TIME)), size = 1.0;
    for (int i = 0; i < NX; i++) {
        scale = fmax(scale, fabs(inst->d.r[VR_X + i]));
        size = fmax(size, fabs(inst->d.r[VR_DX + i]));
    }
    for (int i = 0; i < NU; i++) {
        scale = fmax(scale, fabs(inst->d.r[VR_U + i]));
        size = fmax(size, fabs(inst->d.du[i]));
    }
    double h = cbrt(DBL_EPSILON) * scale / size;
    double *plus = inst->r_plus, *minus = inst->r_minus;
    memcpy(plus, inst->d.r, sizeof inst->d.r);
    memcpy(minus, inst->d.r, sizeof inst->d.r);
    for (int i = 0; i < NX; i++) {
        plus[VR_X + i] += h * inst->d.r[VR_DX + i];
        minus[VR_X + i] -= h * inst->d.r[VR_DX + i];
    }
    for (int i = 0; i < NU; i++) {
        plus[VR_U + i] += h * inst->d.du[i];
        minus[VR_U + i] -= h * inst->d.du[i];
    }
    model_outputs(TIME + h, plus + VR_X, plus + VR_U, plus + VR_RP, inst->d.ip, plus + VR_Y);
    model_outputs(TIME - h, minus + VR_X, minus + VR_U, minus + VR_RP, inst->d.ip, minus + VR_Y);
    for (size_t i = 0; i < n; i++) {
        unsigned vr = vrs[i];
        values[i] = vr >= VR_X ? inst->d.r[VR_DX + (vr - VR_X)] : (plus[vr] - minus[vr]) / (2.0 * h);
    }
    return STATUS_OK;
}
