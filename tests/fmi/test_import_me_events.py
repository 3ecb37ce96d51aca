"""Events of Model Exchange FMUs: a bouncing ball written here in C against the FMI 2.0
headers that fmpy ships (the project's exporter has event indicators but no event actions),
compiled with gcc once per session.

The ball falls from h0 under gravity g and bounces on h = 0 with restitution e (a state
event: the event indicator is h; the event resets v).  At t_kick a time event adds `kick`
to its velocity; every `step_event_every` completed integrator steps it asks for a step
event.  Outputs: h (m), v (m/s), bounces, steps (completedIntegratorStep calls) and
events (enterEventMode calls), all three Integer."""
import logging
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim.fmi.errors import FMUError

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

BALL_C = r"""
#include <float.h>
#include <string.h>
#include <stdlib.h>
#include "fmi2Functions.h"

enum { H, DER_H, V, DER_V, G, E, H0, T_KICK, KICK, NR };
enum { BOUNCES, STEPS, EVENTS, EVERY, NI };

typedef struct {
    double r[NR];
    int i[NI];
    double time;
    int kicked;
    const fmi2CallbackFunctions *cb;
    char name[64];
} Ball;

static void say(Ball *b, fmi2Status status, const char *message) {
    if (b->cb && b->cb->logger) b->cb->logger(b->cb->componentEnvironment, b->name, status, "logAll", message);
}

static void derivatives(Ball *b) { b->r[DER_H] = b->r[V]; b->r[DER_V] = -b->r[G]; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2ModelExchange || strcmp(guid, "{ball-me-0001}") != 0) return NULL;
    Ball *b = calloc(1, sizeof(Ball));
    b->cb = cb;
    strncpy(b->name, name, sizeof b->name - 1);
    b->r[G] = 9.81; b->r[E] = 0.8; b->r[H0] = 1.0; b->r[T_KICK] = 0.55; b->r[KICK] = 2.0;
    return b;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDefined, fmi2Real stop) { ((Ball *)c)->time = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Ball *b = c;
    if (b->r[G] <= 0) { say(b, fmi2Error, "gravity g must be > 0"); return fmi2Error; }
    b->r[H] = b->r[H0]; b->r[V] = 0.0; b->kicked = 0; b->i[BOUNCES] = 0; b->i[STEPS] = 0; b->i[EVENTS] = 0;
    derivatives(b);
    say(b, fmi2OK, "ball initialized");
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Ball *b = c; derivatives(b);
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NR) return fmi2Error; v[k] = b->r[vr[k]]; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Ball *b = c;
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NI) return fmi2Error; v[k] = b->i[vr[k]]; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Ball *b = c;
    for (size_t k = 0; k < n; k++) { if (vr[k] < G || vr[k] >= NR) return fmi2Error; b->r[vr[k]] = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Ball *b = c;
    for (size_t k = 0; k < n; k++) { if (vr[k] != EVERY) return fmi2Error; b->i[EVERY] = v[k]; }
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
    Ball *b = c;
    memset(info, 0, sizeof *info);
    if (b->r[H] <= 0 && b->r[V] < 0) {            /* state event: the bounce */
        b->r[H] = DBL_MIN;                        /* just above the floor, as the Reference FMUs do */
        b->r[V] = -b->r[E] * b->r[V];
        b->i[BOUNCES]++;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (!b->kicked && b->time >= b->r[T_KICK]) {   /* time event: the kick */
        b->r[V] += b->r[KICK];
        b->kicked = 1;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    info->nextEventTimeDefined = !b->kicked;
    info->nextEventTime = b->r[T_KICK];
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *stop) {
    Ball *b = c;
    b->i[STEPS]++;
    *enter = b->i[EVERY] > 0 && b->i[STEPS] % b->i[EVERY] == 0;   /* a step event */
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

BALL_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BallME" guid="{ball-me-0001}"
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


@pytest.fixture(scope="module")
def ball_fmu(tmp_path_factory):
    """The bouncing ball ME FMU, compiled with gcc against fmpy's FMI 2 headers."""
    out = tmp_path_factory.mktemp("ball_me")
    (out / "ball.c").write_text(BALL_C)
    library = out / "BallME.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-I", str(headers), str(out / "ball.c"),
                    "-o", str(library)], check=True, capture_output=True)
    fmu = out / "BallME.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", BALL_XML)
        z.write(library, "binaries/linux64/BallME.so")
    return str(fmu)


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
    with pytest.raises(FMUError, match="start value of 'e' \\(Real\\) = 1.5 is outside \\[0, 1\\]"):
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
