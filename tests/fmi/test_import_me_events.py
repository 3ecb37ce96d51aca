"""Events of Model Exchange FMUs: a bouncing ball written here in C against the FMI 2.0 and
3.0 headers that fmpy ships (the project's exporter has event indicators but no event
actions), compiled with gcc once per session.

The ball falls from h0 under gravity g and bounces on h = 0 with restitution e (a state
event: the event indicator is h; the event resets v).  At t_kick a time event adds `kick`
to its velocity; every `step_event_every` completed integrator steps it asks for a step
event.  Outputs: h (m), v (m/s), bounces, steps (completedIntegratorStep calls) and
events (enterEventMode calls), all three Integer."""
import inspect
import logging
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi3 import FMU3Model

from cosim_blocks.discrete import ZeroOrderHold
from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim.fmi.errors import FMUError

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

BALL_CORE = r"""
#include <float.h>
#include <string.h>
#include <stdlib.h>

enum { H, DER_H, V, DER_V, G, E, H0, T_KICK, KICK, NR };       /* reals by value reference */
enum { BOUNCES, STEPS, EVENTS, EVERY, NI };                    /* integers, from INT_VR0 */

typedef struct Ball {
    double r[NR];
    int i[NI];
    double time;
    int kicked;
    void (*log)(struct Ball *b, int status, const char *message);
    const void *env;
    const void *logger;
    char name[64];
} Ball;

static Ball *ball_new(const char *name) {
    Ball *b = calloc(1, sizeof(Ball));
    strncpy(b->name, name, sizeof b->name - 1);
    b->r[G] = 9.81; b->r[E] = 0.8; b->r[H0] = 1.0; b->r[T_KICK] = 0.55; b->r[KICK] = 2.0;
    return b;
}

static void derivatives(Ball *b) { b->r[DER_H] = b->r[V]; b->r[DER_V] = -b->r[G]; }

static int ball_exit_init(Ball *b) {               /* 0: ok, else an error was logged */
    if (b->r[G] <= 0) { b->log(b, 3, "gravity g must be > 0"); return 1; }
    b->r[H] = b->r[H0]; b->r[V] = 0.0; b->kicked = 0;
    b->i[BOUNCES] = 0; b->i[STEPS] = 0; b->i[EVENTS] = 0;
    derivatives(b);
    b->log(b, 0, "ball initialized");
    return 0;
}

/* the event iteration: returns whether the states changed; the next time event in *next */
static int ball_event(Ball *b, int *next_defined, double *next) {
    int changed = 0;
    if (b->r[H] <= 0 && b->r[V] < 0) {            /* state event: the bounce */
        b->r[H] = DBL_MIN;                        /* just above the floor, as the Reference FMUs do */
        b->r[V] = -b->r[E] * b->r[V];
        b->i[BOUNCES]++;
        changed = 1;
    }
    if (!b->kicked && b->time >= b->r[T_KICK]) {   /* time event: the kick */
        b->r[V] += b->r[KICK];
        b->kicked = 1;
        changed = 1;
    }
    *next_defined = !b->kicked;
    *next = b->r[T_KICK];
    return changed;
}

static int ball_step_completed(Ball *b) {          /* returns: enter event mode (a step event) */
    b->i[STEPS]++;
    return b->i[EVERY] > 0 && b->i[STEPS] % b->i[EVERY] == 0;
}

static int ball_get_real(Ball *b, unsigned vr, double *v) {
    derivatives(b);
    if (vr >= NR) return 1;
    *v = b->r[vr];
    return 0;
}
static int ball_set_real(Ball *b, unsigned vr, double v) {
    if (vr < G || vr >= NR) return 1;
    b->r[vr] = v;
    return 0;
}
static int ball_get_int(Ball *b, unsigned vr, int *v) {
    if (vr < INT_VR0 || vr >= INT_VR0 + NI) return 1;
    *v = b->i[vr - INT_VR0];
    return 0;
}
static int ball_set_int(Ball *b, unsigned vr, int v) {
    if (vr != INT_VR0 + EVERY) return 1;
    b->i[EVERY] = v;
    return 0;
}
"""

BALL_FMI2_C = r"""
#include "fmi2Functions.h"
#define INT_VR0 0
""" + BALL_CORE + r"""
static void log2(Ball *b, int status, const char *message) {
    const fmi2CallbackFunctions *cb = b->logger;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, b->name, (fmi2Status)status, "logAll", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2ModelExchange || strcmp(guid, "{ball-me-0002}") != 0) return NULL;
    Ball *b = ball_new(name);
    b->log = log2;
    b->logger = cb;
    return b;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDefined, fmi2Real stop) { ((Ball *)c)->time = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return ball_exit_init(c) ? fmi2Error : fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (ball_get_real(c, vr[k], &v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) if (ball_get_int(c, vr[k], &v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (ball_set_real(c, vr[k], v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) if (ball_set_int(c, vr[k], v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return n ? fmi2Error : fmi2OK; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }

fmi2Status fmi2EnterEventMode(fmi2Component c) { ((Ball *)c)->i[EVENTS]++; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    int defined;
    memset(info, 0, sizeof *info);
    info->valuesOfContinuousStatesChanged = ball_event(c, &defined, &info->nextEventTime);
    info->nextEventTimeDefined = defined;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *stop) {
    *enter = ball_step_completed(c);
    *stop = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Ball *)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Ball *b = c; if (nx != 2) return fmi2Error;
    b->r[H] = x[0]; b->r[V] = x[1];
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Ball *b = c; if (nx != 2) return fmi2Error;
    derivatives(b); dx[0] = b->r[DER_H]; dx[1] = b->r[DER_V];
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    if (nz != 1) return fmi2Error;
    z[0] = ((Ball *)c)->r[H];
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Ball *b = c; if (nx != 2) return fmi2Error;
    x[0] = b->r[H]; x[1] = b->r[V];
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    for (size_t k = 0; k < nx; k++) x[k] = 1.0;
    return fmi2OK;
}
"""

BALL_FMI3_C = r"""
#include "fmi3Functions.h"
#define INT_VR0 20                  /* FMI 3 value references are unique over all types */
#define TIME_VR 30
#define INDICATOR_VR 31
""" + BALL_CORE + r"""
static void log3(Ball *b, int status, const char *message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)b->logger;
    if (logger) logger((fmi3InstanceEnvironment)b->env, (fmi3Status)status, "logAll", message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                          fmi3Boolean logging, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logger) {
    if (strcmp(token, "{ball-me-0003}") != 0) return NULL;
    Ball *b = ball_new(name);
    b->log = log3;
    b->env = env;
    b->logger = (const void *)logger;
    return b;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean stopDefined, fmi3Float64 stop) {
    ((Ball *)c)->time = t0;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return ball_exit_init(c) ? fmi3Error : fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { ((Ball *)c)->i[EVENTS]++; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Ball *b = c;
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == TIME_VR) v[k] = b->time;
        else if (vr[k] == INDICATOR_VR) v[k] = b->r[H];
        else if (ball_get_real(b, vr[k], &v[k])) return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (ball_set_real(c, vr[k], v[k])) return fmi3Error;
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (ball_get_int(c, vr[k], &v[k])) return fmi3Error;
    return fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (ball_set_int(c, vr[k], v[k])) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *again, fmi3Boolean *stop, fmi3Boolean *nominals,
                                    fmi3Boolean *changed, fmi3Boolean *next_defined, fmi3Float64 *next) {
    int defined;
    *changed = ball_event(c, &defined, next);
    *next_defined = defined;
    *again = fmi3False; *stop = fmi3False; *nominals = fmi3False;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean *enter, fmi3Boolean *stop) {
    *enter = ball_step_completed(c);
    *stop = fmi3False;
    return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((Ball *)c)->time = t; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    Ball *b = c; if (nx != 2) return fmi3Error;
    b->r[H] = x[0]; b->r[V] = x[1];
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    Ball *b = c; if (nx != 2) return fmi3Error;
    derivatives(b); dx[0] = b->r[DER_H]; dx[1] = b->r[DER_V];
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) {
    if (nz != 1) return fmi3Error;
    z[0] = ((Ball *)c)->r[H];
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    Ball *b = c; if (nx != 2) return fmi3Error;
    x[0] = b->r[H]; x[1] = b->r[V];
    return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    for (size_t k = 0; k < nx; k++) x[k] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { *n = 1; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { *n = 2; return fmi3OK; }
"""


def unsupported_fmi3_functions(implemented):
    """C definitions, returning fmi3Error (3), of every other FMI 3 function that fmpy's
    FMU3Model loads (a separate file, without the header: these take no look at arguments)."""
    names = [name for name, _ in inspect.getmembers(FMU3Model) if name.startswith("fmi3")]
    return "".join(f"int {name}(void) {{ return 3; }}\n" for name in names
                   if not re.search(rf"\b{name}\(", implemented))


BALL_FMI2_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BallME" guid="{ball-me-0002}"
    numberOfEventIndicators="1" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="BallME"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Height"><Real unit="m"/></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="h" valueReference="0" causality="output" variability="continuous" initial="calculated">
      <Real declaredType="Height"/></ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="1" causality="local" variability="continuous" initial="calculated">
      <Real unit="m/s" derivative="1"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="2" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous" initial="calculated">
      <Real unit="m/s2" derivative="3"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="4" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" start="9.81"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="5" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.8" min="0" max="1"/></ScalarVariable>
    <ScalarVariable name="h0" valueReference="6" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="1.0"/></ScalarVariable>
    <ScalarVariable name="t_kick" valueReference="7" causality="parameter" variability="fixed" initial="exact">
      <Real unit="s" start="0.55"/></ScalarVariable>
    <ScalarVariable name="kick" valueReference="8" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="2.0"/></ScalarVariable>
    <ScalarVariable name="bounces" valueReference="0" causality="output" variability="discrete" initial="calculated">
      <Integer/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="1" causality="output" variability="discrete" initial="calculated">
      <Integer/></ScalarVariable>
    <ScalarVariable name="events" valueReference="2" causality="output" variability="discrete" initial="calculated">
      <Integer/></ScalarVariable>
    <ScalarVariable name="step_event_every" valueReference="3" causality="parameter" variability="fixed" initial="exact">
      <Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies=""/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="1" dependencies="7"/>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="4" dependencies="5"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


BALL_FMI3_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="BallME3" instantiationToken="{ball-me-0003}"
    variableNamingConvention="structured">
  <ModelExchange modelIdentifier="BallME3" needsCompletedIntegratorStep="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <Float64Type name="Height" unit="m"/>
  </TypeDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="30" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="h" valueReference="0" causality="output" variability="continuous" initial="calculated"
             declaredType="Height"/>
    <Float64 name="der(h)" valueReference="1" causality="local" variability="continuous" initial="calculated"
             unit="m/s" derivative="0"/>
    <Float64 name="v" valueReference="2" causality="output" variability="continuous" initial="calculated"
             unit="m/s"/>
    <Float64 name="der(v)" valueReference="3" causality="local" variability="continuous" initial="calculated"
             unit="m/s2" derivative="2"/>
    <Float64 name="g" valueReference="4" causality="parameter" variability="fixed" unit="m/s2" start="9.81"/>
    <Float64 name="e" valueReference="5" causality="parameter" variability="fixed" min="0" max="1" start="0.8"/>
    <Float64 name="h0" valueReference="6" causality="parameter" variability="fixed" unit="m" start="1.0"/>
    <Float64 name="t_kick" valueReference="7" causality="parameter" variability="fixed" unit="s" start="0.55"/>
    <Float64 name="kick" valueReference="8" causality="parameter" variability="fixed" unit="m/s" start="2.0"/>
    <Int32 name="bounces" valueReference="20" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="steps" valueReference="21" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="events" valueReference="22" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="step_event_every" valueReference="23" causality="parameter" variability="fixed" start="0"/>
    <Float64 name="z" valueReference="31" causality="local" variability="continuous" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="0"/>
    <Output valueReference="2"/>
    <Output valueReference="20"/>
    <Output valueReference="21"/>
    <Output valueReference="22"/>
    <ContinuousStateDerivative valueReference="1"/>
    <ContinuousStateDerivative valueReference="3"/>
    <EventIndicator valueReference="31"/>
  </ModelStructure>
</fmiModelDescription>
"""


def _gcc(sources, library):
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-I", str(headers), *map(str, sources),
                    "-o", str(library)], check=True, capture_output=True)


@pytest.fixture(scope="module")
def ball_fmus(tmp_path_factory):
    """The bouncing ball ME FMUs, FMI 2 and 3, compiled with gcc against fmpy's headers."""
    out = tmp_path_factory.mktemp("ball_me")
    built = {}
    for fmi, name, source, xml, platform in (
            (2, "BallME", BALL_FMI2_C, BALL_FMI2_XML, "linux64"),
            (3, "BallME3", BALL_FMI3_C, BALL_FMI3_XML, "x86_64-linux")):
        sources = [out / f"{name}.c"]
        sources[0].write_text(source)
        if fmi == 3:
            sources.append(out / f"{name}_unsupported.c")
            sources[1].write_text(unsupported_fmi3_functions(source))
        _gcc(sources, out / f"{name}.so")
        built[fmi] = out / f"{name}.fmu"
        with zipfile.ZipFile(built[fmi], "w") as z:
            z.writestr("modelDescription.xml", xml)
            z.write(out / f"{name}.so", f"binaries/{platform}/{name}.so")
    return {fmi: str(path) for fmi, path in built.items()}


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def ball_fmu(request, ball_fmus):
    """Each test of the ball runs with the FMI 2 and the FMI 3 FMU."""
    return ball_fmus[request.param]


def ball_reference(t, h0=1.0, g=9.81, e=0.8, t_kick=0.55, kick=2.0):
    """Exact h(t) and the event times of the ball (flights between bounces and the kick)."""
    events, t0, h, v, kicked = [], 0.0, h0, 0.0, False
    pieces = []                            # (start time, h, v) of each flight
    while t0 < t.max():
        pieces.append((t0, h, v))
        s_floor = (v + np.sqrt(v * v + 2 * g * h)) / g
        if not kicked and t0 + s_floor > t_kick:
            s = t_kick - t0
            h, v = h + v * s - g * s * s / 2, v - g * s + kick
            kicked = True
        else:
            s = s_floor
            h, v = 0.0, -e * (v - g * s)
        t0 += s
        events.append(t0)
    starts = np.array([p[0] for p in pieces])
    k = np.searchsorted(starts, t, side="right") - 1
    s = t - starts[k]
    hk = np.array([p[1] for p in pieces])[k]
    vk = np.array([p[2] for p in pieces])[k]
    return hk + vk * s - g * s * s / 2, np.array(events)


def test_ports_states_and_units_of_the_ball(ball_fmu):
    ball = FMU("ball", path=ball_fmu)
    assert ball.fmi == (3 if "BallME3" in ball_fmu else 2) and ball.kind == "me"
    assert ball.n_states == 2 and ball.state_names == ["h", "v"]
    np.testing.assert_array_equal(ball.x0, [1.0, 0.0])
    assert ball.n_zero_crossings == 2                 # h, and the time-event indicator
    assert [(p.name, p.unit, p.dtype) for p in ball.outputs] == [
        ("h", "m", "float64"), ("v", "m/s", "float64"), ("bounces", None, "int"),
        ("steps", None, "int"), ("events", None, "int")]
    assert all(p.feedthrough == () for p in ball.outputs)


def test_state_and_time_events_match_the_exact_solution(ball_fmu):
    d = Diagram("ball")
    d.add(FMU("ball", path=ball_fmu, start={"h0": "3/2"}))       # arithmetic, as parameters
    r = d.simulate(t_end=2.5, rtol=1e-9, atol=1e-12, max_step=0.01)
    height, events = ball_reference(r.time, h0=1.5)
    np.testing.assert_allclose(r["ball.h"], height, atol=1e-7)
    n_bounces = sum(1 for te in events if te < 2.5) - 1      # one event is the kick
    assert r["ball.bounces"][-1] == n_bounces >= 3
    assert r["ball.events"][-1] == n_bounces + 1            # no spurious event iteration
    for te in events[events < 2.5]:                  # every event is a recorded point
        assert np.min(np.abs(r.time - te)) < 1e-9
    assert r["ball.h"].min() > -1e-9
    assert r["ball.steps"][-1] >= 240                # completedIntegratorStep after every step


def test_events_with_an_output_grid(ball_fmu):
    """With output_interval the result holds just the grid, computed from dense output."""
    d = Diagram("ball")
    d.add(FMU("ball", path=ball_fmu))
    r = d.simulate(t_end=2.0, rtol=1e-9, atol=1e-12, output_interval=0.01)
    np.testing.assert_allclose(r.time, np.linspace(0.0, 2.0, 201), atol=1e-12)
    height, _ = ball_reference(r.time)
    np.testing.assert_allclose(r["ball.h"], height, atol=1e-7)


def test_step_events_run_the_event_iteration(ball_fmu):
    d = Diagram("ball")
    d.add(FMU("ball", path=ball_fmu, start={"step_event_every": 5}))
    r = d.simulate(t_end=1.0, rtol=1e-9, atol=1e-12, max_step=0.01)
    steps, events = r["ball.steps"][-1], r["ball.events"][-1]
    state_and_time_events = 2                       # the first bounce and the kick
    assert steps // 5 <= events - state_and_time_events <= steps // 5 + 1
    height, _ = ball_reference(r.time)
    np.testing.assert_allclose(r["ball.h"], height, atol=1e-7)


def test_a_failing_initialization_quotes_the_fmus_message(ball_fmu):
    with pytest.raises(FMUError, match="exitInitializationMode failed with status error: "
                                       "gravity g must be > 0"):
        FMU("ball", path=ball_fmu, start={"g": -1.0})


def test_start_value_outside_the_declared_range(ball_fmu):
    with pytest.raises(FMUError, match="start value of 'e' \\((Real|Float64)\\) = 1.5 is outside "
                                       "\\[0, 1\\]"):
        FMU("ball", path=ball_fmu, start={"e": 1.5})


def test_start_value_with_a_unit_is_converted(ball_fmu):
    ball = FMU("ball", path=ball_fmu, start={"h0": {"value": 150.0, "unit": "cm"}})
    np.testing.assert_allclose(ball.x0, [1.5, 0.0])


@pytest.mark.parametrize("logging_on", [True, False])
def test_logging_forwards_the_fmus_other_messages(ball_fmu, caplog, logging_on):
    with caplog.at_level(logging.INFO, logger="cosim"):
        FMU("ball", path=ball_fmu, logging=logging_on)
    infos = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert any("ball initialized" in m for m in infos) == logging_on


def test_two_instances_of_one_fmu_are_independent(ball_fmu):
    d = Diagram("two balls")
    d.add(FMU("low", path=ball_fmu, start={"h0": 0.5}))
    d.add(FMU("high", path=ball_fmu, start={"h0": 2.0}))
    r = d.simulate(t_end=2.0, rtol=1e-9, atol=1e-12, output_interval=0.01)
    for name, h0 in (("low", 0.5), ("high", 2.0)):
        height, _ = ball_reference(r.time, h0=h0)
        np.testing.assert_allclose(r[f"{name}.h"], height, atol=1e-7)


def test_a_time_event_at_a_sample_hit(ball_fmu):
    """The kick at t = 0.55 s falls on a hit of a block sampled every 0.05 s."""
    d = Diagram("sampled ball")
    d.add(FMU("ball", path=ball_fmu))
    d.add(ZeroOrderHold("zoh", period=0.05, unit="m"))
    d.connect("ball.h", "zoh.u")
    r = d.simulate(t_end=1.5, rtol=1e-9, atol=1e-12)
    height, events = ball_reference(r.time)
    np.testing.assert_allclose(r["ball.h"], height, atol=1e-7)
    assert r["ball.events"][-1] == np.sum(events < 1.5)
    hits = np.round(r.time / 0.05) * 0.05
    on_hits = np.abs(r.time - hits) < 1e-12
    np.testing.assert_allclose(r["zoh.y"][on_hits], ball_reference(hits[on_hits])[0], atol=1e-7)


@pytest.mark.parametrize("solver", ("RK45", "LSODA", "Radau"))
def test_a_time_event_on_a_grid_point_logs_the_value_after_it(ball_fmu, solver):
    """The kick at t = 0.55 s is a grid point: its row holds the state after the kick (the
    right limit), as fmpy's last row at that time does, with every solver."""
    d = Diagram("ball")
    d.add(FMU("ball", path=ball_fmu))
    r = d.simulate(t_end=1.0, rtol=1e-10, atol=1e-12, output_interval=0.05, solver=solver)
    k = int(np.argmin(np.abs(r.time - 0.55)))
    assert abs(r.time[k] - 0.55) < 1e-12 and r["ball.events"][k] == 2     # bounce, kick
    ref = fmpy.simulate_fmu(ball_fmu, stop_time=1.0, output_interval=0.05, relative_tolerance=1e-10)
    after = ref[np.abs(ref["time"] - 0.55) < 1e-12][-1]
    np.testing.assert_allclose(r["ball.v"][k], after["v"], atol=1e-6)
    assert r["ball.events"][k] == after["events"]
