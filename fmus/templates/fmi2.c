/* FMI 2.0 interface (Model Exchange and Co-Simulation) of an exported model: wraps the
   model_* functions through instance.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "instance.h"

#define INST ((Instance *)c)
#define CHECK_INSTANCE if (!c) return fmi2Error

static void log_fmi2(Instance *inst, int status, const char *category, const char *message) {
    const fmi2CallbackFunctions *cb = inst->callbacks;
    if (!cb || !cb->logger) return;
    char escaped[2048];
    size_t k = 0;
    for (const char *p = message; *p && k + 2 < sizeof escaped; p++) {  /* the logger takes a format */
        if (*p == '%') escaped[k++] = '%';
        escaped[k++] = *p;
    }
    escaped[k] = '\0';
    cb->logger(cb->componentEnvironment, inst->name, (fmi2Status)status, category, escaped);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    CHECK_INSTANCE;
    INST->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible;
    int cs = fmuType == fmi2CoSimulation;
    Instance tmp = {0};
    tmp.name = (char *)(instanceName ? instanceName : MODEL_NAME);
    tmp.callbacks = functions;
    tmp.log = log_fmi2;
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_fmi2(&tmp, fmi2Error, "logStatusError", "wrong GUID: this binary is " MODEL_GUID);
        return NULL;
    }
    if ((cs && !PROVIDES_CS) || (!cs && !PROVIDES_ME)) {
        log_fmi2(&tmp, fmi2Error, "logStatusError", cs ? "this FMU has no Co-Simulation interface"
                                                       : "this FMU has no Model Exchange interface");
        return NULL;
    }
    Instance *inst = instance_new(instanceName, cs, log_fmi2, loggingOn);
    if (inst) {
        inst->callbacks = functions;
        instance_log_derivatives(inst);
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { instance_free(INST); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)stopTimeDefined; (void)stopTime;
    CHECK_INSTANCE;
    INST->d.r[VR_TIME] = startTime;
    if (toleranceDefined && tolerance > 0.0) INST->d.tolerance = tolerance;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE;
    return (fmi2Status)instance_enter_initialization(INST, INST->d.r[VR_TIME], 0, 0.0);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_INSTANCE;
    return (fmi2Status)instance_exit_initialization(INST);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE;
    INST->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_INSTANCE;
    instance_reset(INST);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    CHECK_INSTANCE;
    for (size_t i = 0; i < nvr; i++)
        if (instance_get_real(INST, vr[i], &value[i]) != STATUS_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    CHECK_INSTANCE;
    for (size_t i = 0; i < nvr; i++)
        if (instance_get_integer(INST, vr[i], &value[i]) != STATUS_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value;
    CHECK_INSTANCE;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    CHECK_INSTANCE;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    CHECK_INSTANCE;
    for (size_t i = 0; i < nvr; i++)
        if (instance_set_real(INST, vr[i], value[i]) != STATUS_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    CHECK_INSTANCE;
    for (size_t i = 0; i < nvr; i++)
        if (instance_set_integer(INST, vr[i], value[i]) != STATUS_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    CHECK_INSTANCE;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    CHECK_INSTANCE;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE;
    ModelData *s = *FMUstate ? *FMUstate : malloc(sizeof(ModelData));
    if (!s) return fmi2Error;
    *s = INST->d;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK_INSTANCE;
    if (!FMUstate) return fmi2Error;
    INST->d = *(ModelData *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    CHECK_INSTANCE;
    *size = sizeof(ModelData);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    CHECK_INSTANCE;
    if (!FMUstate || size < sizeof(ModelData)) return fmi2Error;
    memcpy(serializedState, FMUstate, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE;
    if (size != sizeof(ModelData)) {
        instance_log(INST, STATUS_ERROR, "logStatusError", "%s: serialized state has %zu bytes, expected %zu",
                     INST->name, size, sizeof(ModelData));
        return fmi2Error;
    }
    ModelData *s = malloc(sizeof(ModelData));
    if (!s) return fmi2Error;
    memcpy(s, serializedState, sizeof(ModelData));
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK_INSTANCE;
    return (fmi2Status)instance_directional_derivative(INST, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown,
                                                       dvUnknown);
}

/* ---- Model Exchange ---- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK_INSTANCE;
    INST->d.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    CHECK_INSTANCE;
    int changed = instance_event_update(INST);
    info->newDiscreteStatesNeeded = fmi2False;  /* the modes are iterated to a fixed point */
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;  /* states or equations */
    info->nextEventTimeDefined = isfinite(INST->d.next_time) ? fmi2True : fmi2False;
    info->nextEventTime = isfinite(INST->d.next_time) ? INST->d.next_time : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK_INSTANCE;
    INST->d.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_INSTANCE;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK_INSTANCE;
    instance_set_time(INST, time);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK_INSTANCE;
    if (nx != NX) return fmi2Error;
    instance_set_states(INST, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    CHECK_INSTANCE;
    if (nx != NX) return fmi2Error;
    instance_update(INST);
    memcpy(derivatives, INST->d.r + VR_DX, sizeof(double) * NX);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    CHECK_INSTANCE;
    if (ni != NZ) return fmi2Error;
    instance_update(INST);
    memcpy(eventIndicators, INST->d.r + VR_Z, sizeof(double) * NZ);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK_INSTANCE;
    if (nx != NX) return fmi2Error;
    instance_update(INST);
    memcpy(x, INST->d.r + VR_X, sizeof(double) * NX);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    CHECK_INSTANCE;
    if (nx != NX) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_INSTANCE;
    for (size_t i = 0; i < nvr; i++)
        if (instance_set_input_derivative(INST, vr[i], order[i], value[i]) != STATUS_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    CHECK_INSTANCE;
    for (size_t i = 0; i < nvr; i++) {
        if (order[i] != 1) {
            instance_log(INST, STATUS_ERROR, "logStatusError", "%s: output derivative of order %d: only order 1 "
                         "is provided (maxOutputDerivativeOrder)", INST->name, (int)order[i]);
            return fmi2Error;
        }
    }
    return (fmi2Status)instance_output_derivatives(INST, vr, nvr, value);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_INSTANCE;
    return (fmi2Status)instance_do_step(INST, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_INSTANCE;
    return fmi2Error;  /* doStep never returns fmi2Pending */
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    CHECK_INSTANCE;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = INST->d.r[VR_TIME];
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    CHECK_INSTANCE;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    CHECK_INSTANCE;
    return fmi2Discard;
}
