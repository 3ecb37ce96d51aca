/* FMI 3.0 interface (Model Exchange and Co-Simulation) of an exported model: wraps the
   model_* functions through instance.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "instance.h"

#define INST ((Instance *)instance)
#define CHECK_INSTANCE if (!instance) return fmi3Error

static void log_fmi3(Instance *inst, int status, const char *category, const char *message) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)inst->log_message;
    if (log) log(inst->environment, (fmi3Status)status, category, message);
}

static Instance *instantiate(fmi3String name, fmi3String token, int cs, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage) {
    Instance tmp = {0};
    tmp.name = (char *)(name ? name : MODEL_NAME);
    tmp.environment = environment;
    tmp.log_message = (void (*)(void))logMessage;
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        log_fmi3(&tmp, fmi3Error, "logStatusError", "wrong instantiation token: this binary is " MODEL_GUID);
        return NULL;
    }
    if ((cs && !PROVIDES_CS) || (!cs && !PROVIDES_ME)) {
        log_fmi3(&tmp, fmi3Error, "logStatusError", cs ? "this FMU has no Co-Simulation interface"
                                                       : "this FMU has no Model Exchange interface");
        return NULL;
    }
    Instance *inst = instance_new(name, cs, log_fmi3, loggingOn);
    if (inst) {
        inst->environment = environment;
        inst->log_message = (void (*)(void))logMessage;
        instance_log_derivatives(inst);
    }
    return inst;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    CHECK_INSTANCE;
    INST->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, 0, loggingOn, instanceEnvironment, logMessage);
}

/* Inside doStep, at each new time t the integrator evaluates the model at: the importer sets
   the inputs for t (intermediateVariableSetRequested; no outputs offered, no early return). */
static void intermediate_fmi3(Instance *inst, double t) {
    fmi3IntermediateUpdateCallback update = (fmi3IntermediateUpdateCallback)inst->intermediate_callback;
    fmi3Boolean early = fmi3False;
    fmi3Float64 early_time = t;
    update(inst->environment, t, fmi3True, fmi3False, fmi3False, fmi3False, &early, &early_time);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed;
    Instance *inst = instantiate(instanceName, instantiationToken, 1, loggingOn, instanceEnvironment, logMessage);
    int inputs = 0;
    for (size_t i = 0; i < nRequiredIntermediateVariables; i++)
        inputs |= requiredIntermediateVariables[i] >= VR_U && requiredIntermediateVariables[i] < VR_U + NU;
    if (inst && intermediateUpdate && inputs) {
        inst->intermediate_callback = (void (*)(void))intermediateUpdate;
        inst->intermediate = intermediate_fmi3;
    }
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    Instance tmp = {0};
    tmp.name = (char *)(instanceName ? instanceName : MODEL_NAME);
    tmp.environment = instanceEnvironment;
    tmp.log_message = (void (*)(void))logMessage;
    log_fmi3(&tmp, fmi3Error, "logStatusError", "this FMU has no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { instance_free(INST); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)stopTimeDefined; (void)stopTime;
    CHECK_INSTANCE;
    return (fmi3Status)instance_enter_initialization(INST, startTime, toleranceDefined, tolerance);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK_INSTANCE;
    return (fmi3Status)instance_exit_initialization(INST);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK_INSTANCE;
    INST->d.mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK_INSTANCE;
    INST->d.mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    CHECK_INSTANCE;
    instance_reset(INST);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    CHECK_INSTANCE;
    if (nValues != nValueReferences) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++)
        if (instance_get_real(INST, valueReferences[i], &values[i]) != STATUS_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    CHECK_INSTANCE;
    if (nValues != nValueReferences) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++)
        if (instance_set_real(INST, valueReferences[i], values[i]) != STATUS_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    CHECK_INSTANCE;
    if (nValues != nValueReferences) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++)
        if (instance_get_integer(INST, valueReferences[i], &values[i]) != STATUS_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    CHECK_INSTANCE;
    if (nValues != nValueReferences) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++)
        if (instance_set_integer(INST, valueReferences[i], values[i]) != STATUS_OK) return fmi3Error;
    return fmi3OK;
}

/* Types this FMU has no variables of: only empty requests succeed. */
static fmi3Status no_variables(fmi3Instance instance, size_t nValueReferences, const char *type) {
    CHECK_INSTANCE;
    if (nValueReferences == 0) return fmi3OK;
    instance_log(INST, STATUS_ERROR, "logStatusError", "%s: no %s variables", INST->name, type);
    return fmi3Error;
}

#define UNSUPPORTED_GET(T, C) \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                          size_t nValueReferences, C values[], size_t nValues) { \
        (void)valueReferences; (void)values; (void)nValues; \
        return no_variables(instance, nValueReferences, #T); }
#define UNSUPPORTED_SET(T, C) \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                          size_t nValueReferences, const C values[], size_t nValues) { \
        (void)valueReferences; (void)values; (void)nValues; \
        return no_variables(instance, nValueReferences, #T); }
#define UNSUPPORTED(T, C) UNSUPPORTED_GET(T, C) UNSUPPORTED_SET(T, C)

UNSUPPORTED(Float32, fmi3Float32)
UNSUPPORTED(Int8, fmi3Int8)
UNSUPPORTED(UInt8, fmi3UInt8)
UNSUPPORTED(Int16, fmi3Int16)
UNSUPPORTED(UInt16, fmi3UInt16)
UNSUPPORTED(UInt32, fmi3UInt32)
UNSUPPORTED(Int64, fmi3Int64)
UNSUPPORTED(UInt64, fmi3UInt64)
UNSUPPORTED(Boolean, fmi3Boolean)
UNSUPPORTED(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, nValueReferences, "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, nValueReferences, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return no_variables(instance, 1, "dependency information for");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return no_variables(instance, 1, "dependency information for");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CHECK_INSTANCE;
    ModelData *s = *FMUState ? *FMUState : malloc(sizeof(ModelData));
    if (!s) return fmi3Error;
    *s = INST->d;
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    CHECK_INSTANCE;
    if (!FMUState) return fmi3Error;
    INST->d = *(ModelData *)FMUState;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CHECK_INSTANCE;
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)FMUState;
    CHECK_INSTANCE;
    *size = sizeof(ModelData);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    CHECK_INSTANCE;
    if (!FMUState || size < sizeof(ModelData)) return fmi3Error;
    memcpy(serializedState, FMUState, sizeof(ModelData));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    CHECK_INSTANCE;
    if (size != sizeof(ModelData)) {
        instance_log(INST, STATUS_ERROR, "logStatusError", "%s: serialized state has %zu bytes, expected %zu",
                     INST->name, size, sizeof(ModelData));
        return fmi3Error;
    }
    ModelData *s = malloc(sizeof(ModelData));
    if (!s) return fmi3Error;
    memcpy(s, serializedState, sizeof(ModelData));
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity) {
    CHECK_INSTANCE;
    if (nSeed != nKnowns || nSensitivity != nUnknowns) return fmi3Error;
    return (fmi3Status)instance_directional_derivative(INST, unknowns, nUnknowns, knowns, nKnowns, seed,
                                                       sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return no_variables(instance, 1, "adjoint derivatives of");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return no_variables(instance, 1, "structural parameters, so no configuration mode, for");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return no_variables(instance, 1, "structural parameters, so no configuration mode, for");
}


fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)intervals; (void)qualifiers;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)shifts;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)counters; (void)resolutions;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)intervals;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)counters; (void)resolutions;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)shifts;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)counters; (void)resolutions;
    return no_variables(instance, nValueReferences, "Clock");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    CHECK_INSTANCE;
    return fmi3OK;  /* modes change only in fmi3UpdateDiscreteStates */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    CHECK_INSTANCE;
    int changed = instance_event_update(INST);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;  /* modes iterated to a fixed point */
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged)  /* the states or the equations changed: an integrator restarts */
        *valuesOfContinuousStatesChanged = changed ? fmi3True : fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = isfinite(INST->d.next_time) ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = isfinite(INST->d.next_time) ? INST->d.next_time : 0.0;
    return fmi3OK;
}

/* ---- Model Exchange ---- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CHECK_INSTANCE;
    INST->d.mode = MODE_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_INSTANCE;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CHECK_INSTANCE;
    instance_set_time(INST, time);
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    CHECK_INSTANCE;
    if (nContinuousStates != NX) return fmi3Error;
    instance_set_states(INST, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    CHECK_INSTANCE;
    if (nContinuousStates != NX) return fmi3Error;
    instance_update(INST);
    memcpy(derivatives, INST->d.r + VR_DX, sizeof(double) * NX);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    CHECK_INSTANCE;
    if (nEventIndicators != NZ) return fmi3Error;
    instance_update(INST);
    memcpy(eventIndicators, INST->d.r + VR_Z, sizeof(double) * NZ);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    CHECK_INSTANCE;
    if (nContinuousStates != NX) return fmi3Error;
    instance_update(INST);
    memcpy(continuousStates, INST->d.r + VR_X, sizeof(double) * NX);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    CHECK_INSTANCE;
    if (nContinuousStates != NX) return fmi3Error;
    for (size_t i = 0; i < nContinuousStates; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    CHECK_INSTANCE;
    *nEventIndicators = NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    CHECK_INSTANCE;
    *nContinuousStates = NX;
    return fmi3OK;
}

/* ---- Co-Simulation ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK_INSTANCE;
    INST->d.mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)orders; (void)values; (void)nValues;
    return no_variables(instance, nValueReferences, "output derivatives of");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_INSTANCE;
    fmi3Status status = (fmi3Status)instance_do_step(INST, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = INST->d.r[VR_TIME];
    return status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return no_variables(instance, 1, "Clock");
}
