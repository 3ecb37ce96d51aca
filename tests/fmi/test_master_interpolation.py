"""The master and an FMU that interpolates its inputs (canInterpolateInputs): an integrator
x' = u(t) written here in C against fmpy's FMI 2.0 headers, u(t) = u + du (t - t_k) over a
step from fmi2SetRealInputDerivatives, integrated exactly; it reports the du it was given."""
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim_blocks.math import Gain
from cosim_blocks.sources import Sine

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

SOURCE = r"""
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct { double x, u, du, x0, t; } State;      /* value references 0 to 3 */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2CoSimulation || strcmp(guid, "{ramp-cs-0001}") != 0) return NULL;
    return calloc(1, sizeof(State));
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDefined, fmi2Real stop) { ((State *)c)->t = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((State *)c)->x = ((State *)c)->x0; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    State *s = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] > 3) return fmi2Error;
        v[k] = vr[k] == 0 ? s->x : vr[k] == 1 ? s->u : vr[k] == 2 ? s->du : s->x0;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 1) ((State *)c)->u = v[k];
        else if (vr[k] == 3) ((State *)c)->x0 = v[k];
        else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    if (!*s) *s = malloc(sizeof(State));
    memcpy(*s, c, sizeof(State));
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { memcpy(c, s, sizeof(State)); return fmi2OK; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) { if (vr[k] != 1 || order[k] != 1) return fmi2Error; ((State *)c)->du = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    State *s = c;
    s->x += s->u * h + 0.5 * s->du * h * h;
    s->t = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) { return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Discard; }
"""

XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Ramp" guid="{ramp-cs-0001}"
    variableNamingConvention="structured">
  <CoSimulation modelIdentifier="Ramp" canGetAndSetFMUstate="true" canInterpolateInputs="true"
      canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="exact">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="du" valueReference="2" causality="output" variability="continuous" initial="exact">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="3" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/><Unknown index="3" dependencies=""/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture(scope="module")
def ramp_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("ramp")
    (out / "Ramp.c").write_text(SOURCE)
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-I", str(headers), str(out / "Ramp.c"),
                    "-o", str(out / "Ramp.so")], check=True, capture_output=True)
    with zipfile.ZipFile(out / "Ramp.fmu", "w") as z:
        z.writestr("modelDescription.xml", XML)
        z.write(out / "Ramp.so", "binaries/linux64/Ramp.so")
    return str(out / "Ramp.fmu")


def driven(path, h, coupling, t_end=3.0):
    d = Diagram("ramp")
    d.add(Sine("src", frequency=0.5 / np.pi))             # u = sin t
    d.add(FMU("ramp", path=path, step=h))
    d.connect("src.y", "ramp.u")
    return d.simulate(t_end=t_end, coupling=coupling, rtol=1e-9, atol=1e-12)


def test_the_fmu_gets_the_best_linear_fit_of_its_input_over_each_step(ramp_fmu):
    """Gauss-Seidel: sin t sampled over each step; the FMU gets its mean (so x = 1 - cos t
    up to Boole's rule) and its slope, about cos t at the step's middle."""
    h = 0.1
    r = driven(ramp_fmu, h, {"scheme": "explicit", "order": "gauss-seidel"})
    t = r.time
    np.testing.assert_allclose(r["ramp.x"], 1 - np.cos(t), atol=1e-8)
    np.testing.assert_allclose(r["ramp.du"][1:], np.cos(t[1:] - h / 2), atol=1e-3)
    assert np.ptp(r["ramp.du"]) > 1.9


def test_the_hold_gives_no_input_derivative(ramp_fmu):
    """Jacobi with constant extrapolation: the input at the step's start, slope 0."""
    h = 0.1
    r = driven(ramp_fmu, h, "explicit")
    assert np.all(np.abs(r["ramp.du"]) < 1e-14)
    x = np.concatenate([[0.0], np.cumsum(np.sin(r.time[:-1]) * h)])
    np.testing.assert_allclose(r["ramp.x"], x, atol=1e-12)


def test_implicit_feedback_through_an_interpolating_fmu(ramp_fmu):
    """x' = -x with the gain a native block: the implicit scheme iterates value and slope
    of u = -x over each step to the trapezoidal rule, x[k] = ((1 - h/2) / (1 + h/2))^k."""
    d = Diagram("decay")
    d.add(FMU("ramp", path=ramp_fmu, step=0.1, start={"x0": 1.0}))
    d.add(Gain("fb", k=-1.0))
    d.connect("ramp.x", "fb.u")
    d.connect("fb.y", "ramp.u")
    r = d.simulate(t_end=2.0, coupling="implicit", rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r["ramp.x"], (0.95 / 1.05) ** np.arange(r.time.size), rtol=1e-8)
    np.testing.assert_allclose(r["ramp.x"], np.exp(-r.time), atol=4e-4)
    assert r.info["rollbacks"] > 0 and r.info["unconverged_steps"] == 0
