"""Small FMI 2.0 / 3.0 test FMUs written in C against fmpy's FMI headers, built with gcc.

One generic wrapper per FMI version (Model Exchange and Co-Simulation in one binary)
keeps every variable in arrays indexed by value reference (r: Float64/Real, f: Float32,
i: integers, b: Boolean; an array variable takes consecutive slots from its value
reference).  A model is a few C hooks (see HOOKS) and a list of Var; `build` writes the
model description, compiles and zips the FMU.  The wrapper enforces the standard's rule
that discrete inputs are set only in initialization and event mode (a set in
continuous-time mode fails with a logged message), as a strict third-party FMU would.
"""
import inspect
import re
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy
from fmpy.fmi3 import FMU3Model, FMU3Slave

HOOKS = """the model's C code defines NX, NZ and
    static void m_start(M *m)             start values (at instantiation)
    static void m_init(M *m)              at exitInitializationMode (x from parameters/inputs)
    static void m_eval(M *m)              outputs from time, x and inputs (before every get)
    static void m_der(M *m, double *dx)   derivatives (ME)
    static void m_ind(M *m, double *z)    event indicators (ME)
    static void m_event(M *m)             one event iteration: sets changed, next_defined,
                                          next_time, terminate
    static void m_step(M *m, double t, double h)   CS doStep: sets time (<= t + h), terminate
    static int m_size(unsigned vr)        elements of the variable at vr (1 for a scalar)
    static int m_discrete_input(unsigned vr)       1 for an input of discrete variability
(NO_STATES_NO_EVENTS defines all but m_start, m_init and m_eval for scalars without states
or events) and, with #define M_COMPLETED, static int m_completed(M *m):
completedIntegratorStep's terminateSimulation; with #define M_DER_FAILS (FMI 2), static int m_der_fails(M *m):
getDerivatives fails after m_der when it returns 1; with #define M_DIRECTIONAL the model
defines fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative itself (build with
directional=True to declare it); with #define M_CHECK_SET, static int m_check_set(M *m,
unsigned vr, double v): 1 refuses the set of v at vr (after logging why)"""

NO_STATES_NO_EVENTS = r"""
#define NX 0
#define NZ 0
static void m_der(M *m, double *dx) {}
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""       # the hooks of a model of scalars without states or events: it adds m_start, m_init, m_eval

def gain(k):
    """(model C, variables) of y = k u, a model of scalars without states or events (vrs: k 0,
    u 1, y 2), k's start value given."""
    source = NO_STATES_NO_EVENTS + (
        f"static void m_start(M *m) {{ m->r[0] = {float(k)!r}; }}\n"
        "static void m_init(M *m) {}\n"
        "static void m_eval(M *m) { m->r[2] = m->r[0] * m->r[1]; }\n")
    return source, [Var("k", "Float64", 0, "parameter", "fixed", float(k)),
                    Var("u", "Float64", 1, "input", "continuous", 0.0),
                    Var("y", "Float64", 2, "output", "continuous")]


COMMON = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#define NVR 64
enum { INSTANTIATED, INIT, EVENT, CONTINUOUS, STEP };
typedef struct M {
    double r[NVR]; float f[NVR]; long long i[NVR]; int b[NVR];
    double x[16]; double time, tolerance;     /* tolerance: setupExperiment's, -1 if none */
    int mode, cs, terminate, next_defined, changed, events;
    double next_time;
    const void *env, *logger; char name[64];
} M;
static void mlog(M *m, int status, const char *message);
"""

FMI2 = r"""
#include "fmi2Functions.h"
""" + COMMON + "@MODEL@" + r"""
static void mlog(M *m, int status, const char *message) {
    const fmi2CallbackFunctions *cb = m->logger;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, m->name, (fmi2Status)status, "logAll", message);
}
static int refuse_set(M *m, unsigned vr, double v) {
    char text[128];
#ifdef M_CHECK_SET
    if (m_check_set(m, vr, v)) return 1;
#endif
    if (m->mode != CONTINUOUS || !m_discrete_input(vr)) return 0;
    snprintf(text, sizeof text, "discrete input (value reference %u) set in continuous-time mode", vr);
    mlog(m, 3, text);
    return 1;
}
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    M *m = calloc(1, sizeof(M));
    strncpy(m->name, name, sizeof m->name - 1);
    m->logger = cb; m->cs = type == fmi2CoSimulation;
    m_start(m);
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd,
                               fmi2Real stop) {
    ((M *)c)->time = t0; ((M *)c)->tolerance = td ? tol : -1.0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ((M *)c)->mode = INIT; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    M *m = c; m_init(m); m->mode = m->cs ? STEP : EVENT; return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    m_eval(c); for (size_t k = 0; k < n; k++) v[k] = ((M *)c)->r[vr[k]]; return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    m_eval(c); for (size_t k = 0; k < n; k++) v[k] = (fmi2Integer)((M *)c)->i[vr[k]]; return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    m_eval(c); for (size_t k = 0; k < n; k++) v[k] = ((M *)c)->b[vr[k]]; return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) { if (refuse_set(c, vr[k], v[k])) return fmi2Error; ((M *)c)->r[vr[k]] = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) { if (refuse_set(c, vr[k], v[k])) return fmi2Error; ((M *)c)->i[vr[k]] = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    for (size_t k = 0; k < n; k++) { if (refuse_set(c, vr[k], v[k])) return fmi2Error; ((M *)c)->b[vr[k]] = v[k] != 0; }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {      /* a copy of the instance */
    if (!*s) *s = malloc(sizeof(M));
    memcpy(*s, c, sizeof(M)); return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { memcpy(c, s, sizeof(M)); return fmi2OK; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
#ifndef M_DIRECTIONAL
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
    const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }
#endif
fmi2Status fmi2EnterEventMode(fmi2Component c) { M *m = c; m->mode = EVENT; m->events++; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    M *m = c;
    m->changed = 0; m->terminate = 0;
    m_event(m);
    memset(info, 0, sizeof *info);
    info->valuesOfContinuousStatesChanged = m->changed;
    info->nextEventTimeDefined = m->next_defined;
    info->nextEventTime = m->next_time;
    info->terminateSimulation = m->terminate;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ((M *)c)->mode = CONTINUOUS; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean ns, fmi2Boolean *enter, fmi2Boolean *stop) {
    *enter = fmi2False; *stop = fmi2False;
#ifdef M_COMPLETED
    *stop = m_completed(c);
#endif
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((M *)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    memcpy(((M *)c)->x, x, nx * sizeof(double)); return nx == NX ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    m_der(c, dx);
#ifdef M_DER_FAILS
    if (m_der_fails(c)) return fmi2Error;
#endif
    return nx == NX ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    m_ind(c, z); return nz == NZ ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    memcpy(x, ((M *)c)->x, nx * sizeof(double)); return nx == NX ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    for (size_t k = 0; k < nx; k++) x[k] = 1.0; return fmi2OK;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    M *m = c;
    m->terminate = 0;
    m_step(m, t, h);
    return m->terminate ? fmi2Discard : fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Error;
    *v = ((M *)c)->time; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s != fmi2Terminated) return fmi2Error;
    *v = ((M *)c)->terminate; return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }
"""

_FMI3_INTS = ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")

FMI3 = r"""
#include "fmi3Functions.h"
""" + COMMON + "@MODEL@" + r"""
static void mlog(M *m, int status, const char *message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)m->logger;
    if (logger) logger((fmi3InstanceEnvironment)m->env, (fmi3Status)status, "logAll", message);
}
static int refuse_set(M *m, unsigned vr, double v) {
    char text[128];
#ifdef M_CHECK_SET
    if (m_check_set(m, vr, v)) return 1;
#endif
    if (m->mode != CONTINUOUS || !m_discrete_input(vr)) return 0;
    snprintf(text, sizeof text, "discrete input (value reference %u) set in continuous-time mode", vr);
    mlog(m, 3, text);
    return 1;
}
static M *new_instance(fmi3String name, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger, int cs) {
    M *m = calloc(1, sizeof(M));
    strncpy(m->name, name, sizeof m->name - 1);
    m->env = env; m->logger = (const void *)logger; m->cs = cs;
    m_start(m);
    return m;
}
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
    fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
    return new_instance(name, env, logger, 0);
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
    fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean early, const fmi3ValueReference req[], size_t nreq,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback logger, fmi3IntermediateUpdateCallback update) {
    return new_instance(name, env, logger, 1);
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s) {      /* a copy of the instance */
    if (!*s) *s = malloc(sizeof(M));
    memcpy(*s, c, sizeof(M)); return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) { memcpy(c, s, sizeof(M)); return fmi3OK; }
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) { free(*s); *s = NULL; return fmi3OK; }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean sd, fmi3Float64 stop) {
    M *m = c; m->time = t0; m->tolerance = td ? tol : -1.0; m->mode = INIT; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { M *m = c; m_init(m); m->mode = m->cs ? STEP : EVENT; return fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { M *m = c; m->mode = EVENT; m->events++; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { ((M *)c)->mode = STEP; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }

static size_t count(const fmi3ValueReference vr[], size_t n) {
    size_t total = 0; for (size_t k = 0; k < n; k++) total += m_size(vr[k]); return total;
}
#define ACCESS(NAME, TYPE, ARRAY) \
fmi3Status fmi3Get##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t n, TYPE v[], size_t nv) { \
    M *m = c; size_t j = 0; m_eval(m); if (count(vr, n) != nv) return fmi3Error; \
    for (size_t k = 0; k < n; k++) for (int e = 0; e < m_size(vr[k]); e++) v[j++] = (TYPE)m->ARRAY[vr[k] + e]; \
    return fmi3OK; } \
fmi3Status fmi3Set##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const TYPE v[], size_t nv) { \
    M *m = c; size_t j = 0; if (count(vr, n) != nv) return fmi3Error; \
    for (size_t k = 0; k < n; k++) { if (refuse_set(m, vr[k], (double)v[j])) return fmi3Error; \
        for (int e = 0; e < m_size(vr[k]); e++) m->ARRAY[vr[k] + e] = v[j++]; } \
    return fmi3OK; }
ACCESS(Float64, fmi3Float64, r)
ACCESS(Float32, fmi3Float32, f)
ACCESS(Boolean, fmi3Boolean, b)
@INTS@
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *again, fmi3Boolean *stop, fmi3Boolean *nominals,
                                    fmi3Boolean *changed, fmi3Boolean *next_defined, fmi3Float64 *next) {
    M *m = c;
    m->changed = 0; m->terminate = 0;
    m_event(m);
    *again = fmi3False; *nominals = fmi3False;
    *stop = m->terminate; *changed = m->changed; *next_defined = m->next_defined; *next = m->next_time;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { ((M *)c)->mode = CONTINUOUS; return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean ns, fmi3Boolean *enter, fmi3Boolean *stop) {
    *enter = fmi3False; *stop = fmi3False;
#ifdef M_COMPLETED
    *stop = m_completed(c);
#endif
    return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((M *)c)->time = t; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    memcpy(((M *)c)->x, x, nx * sizeof(double)); return nx == NX ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    m_der(c, dx); return nx == NX ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) {
    m_ind(c, z); return nz == NZ ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    memcpy(x, ((M *)c)->x, nx * sizeof(double)); return nx == NX ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    for (size_t k = 0; k < nx; k++) x[k] = 1.0; return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { *n = NZ; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { *n = NX; return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *event,
                      fmi3Boolean *stop, fmi3Boolean *early, fmi3Float64 *last) {
    M *m = c;
    m->terminate = 0;
    m_step(m, t, h);
    *event = fmi3False; *stop = m->terminate; *early = m->time < t + h; *last = m->time;
    return fmi3OK;
}
"""

XML_TYPE2 = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}


@dataclass
class Var:
    """One model variable: name, FMI 3 type name (FMI 2: Float64 -> Real, Int32 ->
    Integer), value reference, causality, variability, start, dims (FMI 3 arrays)."""
    name: str
    type: str
    vr: int
    causality: str = "local"
    variability: str = "continuous"
    start: object = None
    dims: tuple = ()
    derivative: int | None = None       # the vr of the state this is the derivative of
    unit: str | None = None
    aliases: tuple = ()                 # FMI 3 <Alias> names (FMI 2: give a second Var, same vr)
    extra: str = ""                     # more attributes of the type element, as XML text
    dim_vrs: tuple = ()                 # FMI 3: dimensions sized by these structural parameters

    @property
    def initial(self):
        if self.causality in ("parameter", "input"):
            return None
        return "exact" if self.start is not None else "calculated"


def _attrs(v, fmi):
    text = f'name="{v.name}" valueReference="{v.vr}" causality="{v.causality}" variability="{v.variability}"'
    if v.initial:
        text += f' initial="{v.initial}"'
    return text


def _start(v):
    text = (f' unit="{v.unit}"' if v.unit else "") + (f" {v.extra}" if v.extra else "")
    if v.start is None:
        return text
    values = v.start if isinstance(v.start, (list, tuple)) else [v.start]
    return text + ' start="' + " ".join(str(int(s)).lower() if isinstance(s, bool) else str(s)
                                        for s in values) + '"'


def model_description(fmi, name, variables, nz=0, me=True, cs=True, experiment="",
                      directional=False, units="", state=False):
    """modelDescription.xml of a test model (outputs and derivatives declared in the structure;
    directional: Model Exchange provides directional derivatives; units: the
    <UnitDefinitions> element, as XML text; state: Co-Simulation gets and sets its state)."""
    saves = ' canGetAndSetFMUstate="true"' if state else ""
    outputs = [v for v in variables if v.causality == "output"]
    ders = [v for v in variables if v.derivative is not None]
    kinds = ""
    if fmi == 2:
        if me:
            provides = ' providesDirectionalDerivative="true"' if directional else ""
            kinds += f'<ModelExchange modelIdentifier="{name}"{provides}/>'
        if cs:
            kinds += (f'<CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize'
                      f'="true"{saves}/>')
        index = {id(v): k + 1 for k, v in enumerate(variables)}
        body = "".join(
            f'<ScalarVariable {_attrs(v, 2)}><{XML_TYPE2[v.type]}{_start(v)}'
            + (f' derivative="{index[id(next(s for s in variables if s.vr == v.derivative and s.type == "Float64"))]}"'
               if v.derivative is not None else "") + "/></ScalarVariable>\n" for v in variables)
        structure = ("<Outputs>" + "".join(f'<Unknown index="{index[id(v)]}"/>' for v in outputs) + "</Outputs>"
                     + ("<Derivatives>" + "".join(f'<Unknown index="{index[id(v)]}"/>' for v in ders)
                        + "</Derivatives>" if ders else "")
                     + "<InitialUnknowns>" + "".join(f'<Unknown index="{index[id(v)]}"/>' for v in outputs + ders
                                                      if v.initial == "calculated") + "</InitialUnknowns>")
        head = (f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{{name}}}" '
                f'numberOfEventIndicators="{nz}" variableNamingConvention="structured">')
    else:
        if me:
            provides = ' providesDirectionalDerivatives="true"' if directional else ""
            kinds += (f'<ModelExchange modelIdentifier="{name}" needsCompletedIntegratorStep="true"'
                      f'{provides}/>')
        if cs:
            kinds += (f'<CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize'
                      f'="true"{saves.replace("state", "State")}/>')
        body = '<Float64 name="time" valueReference="63" causality="independent" variability="continuous"/>\n'
        for v in variables:
            dims = "".join(f'<Dimension start="{d}"/>' for d in v.dims) + "".join(
                f'<Dimension valueReference="{d}"/>' for d in v.dim_vrs)
            dims += "".join(f'<Alias name="{a}"/>' for a in v.aliases)
            der = f' derivative="{v.derivative}"' if v.derivative is not None else ""
            body += f'<{v.type} {_attrs(v, 3)}{_start(v)}{der}>{dims}</{v.type}>\n'
        structure = ("".join(f'<Output valueReference="{v.vr}"/>' for v in outputs)
                     + "".join(f'<ContinuousStateDerivative valueReference="{v.vr}"/>' for v in ders)
                     + "".join(f'<InitialUnknown valueReference="{v.vr}"/>' for v in outputs + ders
                               if v.initial == "calculated")
                     + "".join(f'<EventIndicator valueReference="{62 - k}"/>' for k in range(nz)))
        body += "".join(f'<Float64 name="z{k}" valueReference="{62 - k}" causality="local" '
                        f'variability="continuous" initial="calculated"/>\n' for k in range(nz))
        head = (f'<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{{{name}}}" '
                f'variableNamingConvention="structured">')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n{head}\n{kinds}\n{units}'
            f'{experiment}<ModelVariables>\n{body}</ModelVariables>\n'
            f'<ModelStructure>{structure}</ModelStructure>\n</fmiModelDescription>\n')


def _fmi3_stubs(implemented):
    names = {n for cls in (FMU3Model, FMU3Slave) for n, _ in inspect.getmembers(cls) if n.startswith("fmi3")}
    return "".join(f"int {n}(void) {{ return 3; }}\n" for n in sorted(names)
                   if not re.search(rf"\b{n}\(", implemented) and not (n[4:7] in ("Get", "Set") and f"ACCESS({n[7:]}," in implemented))


def build(out, name, fmi, model_c, variables, nz=0, me=True, cs=True, experiment="",
          directional=False, units="", description=None, state=False):
    """Compile the model with the FMI `fmi` wrapper into out/name.fmu; returns its path.
    description: the modelDescription.xml text (default: written from the variables); state:
    Co-Simulation declares it gets and sets its state (a copy of the instance)."""
    out = Path(out)
    if fmi == 2:
        source = FMI2.replace("@MODEL@", model_c)
    else:
        ints = "\n".join(f"ACCESS({t}, fmi3{t}, i)" for t in _FMI3_INTS)
        source = FMI3.replace("@MODEL@", model_c).replace("@INTS@", ints)
    files = [out / f"{name}.c"]
    files[0].write_text(source)
    if fmi == 3:
        files.append(out / f"{name}_stubs.c")
        files[1].write_text(_fmi3_stubs(source))
    library = out / f"{name}.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    result = subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-I", str(headers), *map(str, files),
                             "-o", str(library)], capture_output=True, text=True)
    if result.returncode:
        raise RuntimeError(result.stderr[:3000])
    path = out / f"{name}.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", description or
                   model_description(fmi, name, variables, nz, me, cs, experiment, directional, units,
                                     state))
        z.write(library, f"binaries/{'linux64' if fmi == 2 else 'x86_64-linux'}/{name}.so")
    return str(path)


def fmpy_rows(result, names):
    """fmpy's result as {time: row of `names`}, the last row at each time (after its events)."""
    rows = {}
    for rec in result:
        rows[float(rec["time"])] = [rec[n] for n in names]
    return rows
