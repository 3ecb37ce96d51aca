"""The FMU exporter on a small test model (tests/fmi/models.py): real FMUs built with gcc,
checked by fmpy's validation, simulated by fmpy and compared with scipy."""
import dataclasses
from concurrent.futures import ThreadPoolExecutor
import shutil
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.build import build_platform_binary
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

import cosim
from cosim import cli
from cosim.errors import CosimError, ParameterError
from cosim.fmi.cmodel import CModel, IntegerParameter, RealParameter, Signal
from cosim.fmi.export import ExportError, base_unit, block_c_model, export_fmu
from tests.fmi.models import OSCILLATOR_C, oscillator_model, oscillator_rhs

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
BUILDS = [(fmi, interface) for fmi in (2, 3) for interface in ("me", "cs", "both")]
PLATFORM = {2: "linux64", 3: "x86_64-linux"}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Every (FMI version, interface) build of the oscillator, once per session."""
    out = tmp_path_factory.mktemp("oscillator_fmus")
    build = lambda key: str(export_fmu(oscillator_model(), out / f"osc_{key[0]}_{key[1]}.fmu", *key))
    with ThreadPoolExecutor(2) as pool:
        return dict(zip(BUILDS, pool.map(build, BUILDS)))


@pytest.mark.parametrize("fmi, interface", BUILDS)
def test_fmu_passes_fmpy_validation(fmus, fmi, interface):
    assert validate_fmu(fmus[(fmi, interface)]) == []
    md = fmpy.read_model_description(fmus[(fmi, interface)])
    assert (md.modelExchange is not None) == (interface in ("me", "both"))
    assert (md.coSimulation is not None) == (interface in ("cs", "both"))


@pytest.mark.parametrize("fmi", (2, 3))
def test_binary_and_sources_are_in_the_fmu(fmus, fmi):
    with zipfile.ZipFile(fmus[(fmi, "both")]) as z:
        names = set(z.namelist())
        assert f"binaries/{PLATFORM[fmi]}/oscillator.so" in names
        for source in (f"fmi{fmi}.c", "instance.c", "solver.c", "directional.c", "oscillator.c", "model.h",
                       "model_config.h", f"fmi{fmi}Functions.h"):
            assert f"sources/{source}" in names
    md = fmpy.read_model_description(fmus[(fmi, "both")])
    (config,) = md.buildConfigurations
    assert config.modelIdentifier == "oscillator"
    assert config.sourceFileSets[0].sourceFiles == [f"fmi{fmi}.c", "instance.c", "solver.c", "directional.c",
                                                    "oscillator.c"]


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
@pytest.mark.parametrize("fmi", (2, 3))
def test_the_sources_alone_build_the_fmu_with_fmpy(fmus, fmi, tmp_path):
    """Another platform's route: fmpy compiles the FMU from sources/ (its own CMake project)."""
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fmus[(fmi, "cs")]) as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")
    assert (unzipped / "binaries" / PLATFORM[fmi] / "oscillator.so").exists()
    rebuilt = fmpy.simulate_fmu(str(unzipped), start_values={"F[1]": 1.0}, stop_time=0.5)
    original = fmpy.simulate_fmu(fmus[(fmi, "cs")], start_values={"F[1]": 1.0}, stop_time=0.5)
    np.testing.assert_allclose(rebuilt["pos"], original["pos"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("fmi", (2, 3))
def test_description_is_what_the_cmodel_says(fmus, fmi):
    md = fmpy.read_model_description(fmus[(fmi, "both")])
    v = {var.name: var for var in md.modelVariables}
    assert [var.name for var in md.modelVariables] == ["time"] * (fmi == 3) + [
        "F[1]", "F[2]", "acc", "m", "c", "k", "b[1]", "b[2]", "pos0", "vel0", "pos", "vel",
        "der(pos)", "der(vel)", "z[1]", "damping_law"]
    assert len({var.valueReference for var in md.modelVariables}) == len(md.modelVariables)
    units = {name: var.unit for name, var in v.items()}
    assert units == {**({"time": "s"} if fmi == 3 else {}), "F[1]": "N", "F[2]": "N", "acc": "m/s2", "m": "kg", "c": "N.s/m", "k": "N/m",
                     "b[1]": None, "b[2]": None, "pos0": "m", "vel0": "m/s", "pos": "m", "vel": "m/s",
                     "der(pos)": "m/s", "der(vel)": "m/s2", "z[1]": None, "damping_law": None}
    assert [v[n].causality for n in ("F[1]", "acc", "pos", "vel", "m", "damping_law", "der(pos)")] == [
        "input", "output", "output", "output", "parameter", "parameter", "local"]
    assert float(v["b[2]"].start) == 0.5 and float(v["k"].start) == 50.0
    assert v["damping_law"].type == ("Integer" if fmi == 2 else "Int32")
    assert (int(v["damping_law"].min), int(v["damping_law"].max)) == (0, 1)
    assert v["der(vel)"].derivative is v["vel"]
    assert [u.variable.name for u in md.derivatives] == ["der(pos)", "der(vel)"]
    assert [u.variable.name for u in md.outputs] == ["acc", "pos", "vel"]
    outputs = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert outputs == {"acc": ["F[1]", "F[2]", "pos", "vel"], "pos": ["pos"], "vel": ["vel"]}
    assert md.numberOfEventIndicators == 1 and md.numberOfContinuousStates == 2
    e = md.defaultExperiment
    assert (float(e.startTime), float(e.stopTime), float(e.stepSize), float(e.tolerance)) == (0.0, 2.0, 1e-3, 1e-8)
    definitions = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (definitions["N.s/m"].kg, definitions["N.s/m"].s, definitions["N.s/m"].m) == (1, -1, 0)
    assert (definitions["m/s2"].m, definitions["m/s2"].s) == (1, -2)


def test_base_units():
    assert base_unit("N.m.s/rad") == (1.0, {"m": 2, "kg": 1, "s": -1, "rad": -1})
    assert base_unit("N.m/(rad.s)") == (1.0, {"m": 2, "kg": 1, "s": -3, "rad": -1})
    scale, dims = base_unit("deg/s")
    assert scale == pytest.approx(np.pi / 180) and dims == {"rad": 1, "s": -1}


def _reference(rhs, t, x0=(0.1, 0.0)):
    sol = solve_ivp(rhs, (t[0], t[-1]), x0, method="DOP853", t_eval=t, rtol=1e-11, atol=1e-13,
                    max_step=0.01)
    return sol.y


@pytest.mark.parametrize("fmi", (2, 3))
def test_model_exchange_with_cvode_matches_scipy(fmus, fmi):
    """Constant inputs: fmpy's CVode loop updates inputs only between its steps."""
    start = {"F[1]": 4.0, "F[2]": -2.0, "pos0": -0.05, "vel0": 1.0}
    result = fmpy.simulate_fmu(fmus[(fmi, "me")], fmi_type="ModelExchange", solver="CVode", start_values=start,
                               relative_tolerance=1e-10, output_interval=0.01, stop_time=2.0,
                               record_events=False)
    t = result["time"]
    pos, vel = _reference(oscillator_rhs(lambda t: (4.0, -2.0)), t, x0=(-0.05, 1.0))
    np.testing.assert_allclose(result["pos"], pos, atol=1e-6)
    np.testing.assert_allclose(result["vel"], vel, atol=1e-5)
    acc = (4.0 + 0.5 * -2.0 - 0.8 * vel - 50.0 * pos) / 2.0
    np.testing.assert_allclose(result["acc"], acc, atol=1e-4)


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("damping_law", (0, 1))
def test_co_simulation_matches_scipy(fmus, fmi, damping_law):
    start = {"F[1]": 3.0, "F[2]": -1.0, "damping_law": damping_law, "vel0": 0.5, "c": 1.5}
    result = fmpy.simulate_fmu(fmus[(fmi, "cs")], fmi_type="CoSimulation", start_values=start,
                               output_interval=2e-3, stop_time=2.0)
    t = result["time"]
    rhs = oscillator_rhs(lambda t: (3.0, -1.0), damping_law=damping_law, c=1.5)
    pos, vel = _reference(rhs, t, x0=(0.1, 0.5))
    np.testing.assert_allclose(result["pos"], pos, atol=1e-6)
    np.testing.assert_allclose(result["vel"], vel, atol=1e-5)


@pytest.mark.parametrize("fmi", (2, 3))
def test_both_interfaces_in_one_fmu_agree(fmus, fmi):
    runs = [fmpy.simulate_fmu(fmus[(fmi, "both")], fmi_type=kind, start_values={"F[1]": 1.0},
                              relative_tolerance=1e-9, output_interval=0.01, stop_time=1.0, record_events=False)
            for kind in ("ModelExchange", "CoSimulation")]
    np.testing.assert_allclose(runs[0]["pos"], runs[1]["pos"], atol=1e-6)


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_disallowed_integer_value_is_refused_with_the_fmus_message(fmus, fmi):
    messages = []
    if fmi == 2:
        def logger(env, name, status, category, message):
            messages.append(message.decode())
    else:
        def logger(env, status, category, message):
            messages.append(message.decode())
    with pytest.raises(Exception):
        fmpy.simulate_fmu(fmus[(fmi, "cs")], start_values={"damping_law": 7}, logger=logger, validate=False)
    assert any("value 7 not allowed for integer parameter damping_law" in m for m in messages)


def _slave(path, fmi, tmp_path):
    md = fmpy.read_model_description(path)
    unzipped = fmpy.extract(path, str(tmp_path / f"unzipped{fmi}"))
    cls = FMU2Slave if fmi == 2 else FMU3Slave
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="osc")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


# fmpy's method names per FMI version: get state, set state, serialize, deserialize, get reals
STATE_API = {2: ("getFMUstate", "setFMUstate", "serializeFMUstate", "deSerializeFMUstate", "getReal"),
             3: ("getFMUState", "setFMUState", "serializeFMUState", "deserializeFMUState", "getFloat64")}


@pytest.mark.parametrize("fmi", (2, 3))
def test_get_set_and_serialize_fmu_state(fmus, fmi, tmp_path):
    fmu, vr = _slave(fmus[(fmi, "cs")], fmi, tmp_path)
    get_state, set_state, serialize, deserialize, get_real = (getattr(fmu, n) for n in STATE_API[fmi])
    fmu.instantiate()
    if fmi == 2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr["F[1]"]], [2.0])
    else:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vr["F[1]"]], [2.0])
    fmu.exitInitializationMode()

    def run(t0, steps, h=0.01):
        for k in range(steps):
            fmu.doStep(currentCommunicationPoint=t0 + k * h, communicationStepSize=h)
        return get_real([vr["pos"], vr["vel"]])

    run(0.0, 30)
    state = get_state()
    serialized = serialize(state)
    first = run(0.3, 40)
    set_state(state)
    assert run(0.3, 40) == first
    set_state(deserialize(serialized))
    assert run(0.3, 40) == first
    fmu.terminate()
    fmu.freeInstance()


GAIN_C = r"""
#include "model.h"
void model_initial_state(const double *rp, const int *ip, double *x0) { (void)rp; (void)ip; (void)x0; }
void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)dx;
}
void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)x; (void)ip; y[0] = rp[0] * u[0];
}
void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
"""


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_model_without_states_exports_and_runs(fmi, tmp_path):
    gain = CModel("gain", "y = k u", [("gain.c", GAIN_C)], inputs=[Signal("u", 1, "rad")],
                  outputs=[Signal("y", 1, "rad")], real_parameters=[RealParameter("k", 2.0)])
    path = str(export_fmu(gain, tmp_path / "gain.fmu", fmi))
    assert validate_fmu(path) == []
    for kind in ("ModelExchange", "CoSimulation"):
        result = fmpy.simulate_fmu(path, fmi_type=kind, start_values={"u": 1.5, "k": 3.0}, stop_time=0.1)
        np.testing.assert_array_equal(result["y"], 4.5)


STIFF_C = r"""
#include <math.h>
#include "model.h"
/* dx/dt = lambda (x - cos t) - sin t, x(0) = x0: x = cos t + (x0 - 1) exp(lambda t) */
void model_initial_state(const double *rp, const int *ip, double *x0) { (void)ip; x0[0] = rp[1]; }
void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    (void)u; (void)ip; dx[0] = rp[0] * (x[0] - cos(t)) - sin(t);
}
void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)u; (void)rp; (void)ip; y[0] = x[0];
}
void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
"""


def test_the_co_simulation_integrator_takes_long_steps_on_a_stiff_model(tmp_path):
    """ROS34PW2 is L-stable: a 1e6 /s decay is integrated in communication steps of 0.1 s."""
    stiff = CModel("stiff", "stiff decay onto cos t", [("stiff.c", STIFF_C)], outputs=[Signal("x")],
                   real_parameters=[RealParameter("lam", -1e6, "1/s"), RealParameter("x0", 2.0)], states=["x"])
    path = str(export_fmu(stiff, tmp_path / "stiff.fmu", 3, "cs"))
    result = fmpy.simulate_fmu(path, stop_time=10.0, output_interval=0.1)
    t = result["time"]
    np.testing.assert_allclose(result["x"][1:], np.cos(t[1:]), atol=1e-5)


COUNTING_C = r"""
#include "model.h"
/* x' = u - x; the outputs: x and how often the derivatives were evaluated */
static int calls;
void model_initial_state(const double *rp, const int *ip, double *x0) { (void)rp; (void)ip; x0[0] = 1.0; }
void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    (void)t; (void)rp; (void)ip; calls++; dx[0] = u[0] - x[0];
}
void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)u; (void)rp; (void)ip; y[0] = x[0]; y[1] = calls;
}
void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
"""


@pytest.mark.parametrize("fmi", [2, 3])
def test_after_do_step_the_derivatives_are_evaluated_when_read(fmi, tmp_path):
    """doStep leaves outputs, derivatives and event indicators to be computed when read, each
    part on its own: reading the outputs does not evaluate the derivatives; reading one does,
    once, with the inputs as they are then."""
    model = CModel("counting", "x' = u - x", [("counting.c", COUNTING_C)], inputs=[Signal("u")],
                   outputs=[Signal("y"), Signal("calls")], states=["x"])
    path = str(export_fmu(model, tmp_path / "counting.fmu", fmi, "cs"))
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = (FMU2Slave if fmi == 2 else FMU3Slave)(guid=md.guid, unzipDirectory=fmpy.extract(path),
                                                   modelIdentifier="counting", instanceName="c")
    get = slave.getReal if fmi == 2 else slave.getFloat64
    put = slave.setReal if fmi == 2 else slave.setFloat64
    slave.instantiate()
    if fmi == 2:
        slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    put([vr["u"]], [2.0])
    slave.doStep(0.0, 0.1)
    calls = get([vr["calls"]])[0]
    assert get([vr["y"], vr["calls"]])[1] == calls            # the outputs again: nothing evaluated
    x = get([vr["y"]])[0]
    put([vr["u"]], [3.0])
    assert get([vr["der(x)"]]) == [3.0 - x]
    assert get([vr["calls"]]) == [calls + 1]
    slave.terminate()
    slave.freeInstance()


def _broken(**changes):
    return dataclasses.replace(oscillator_model("broken"), **changes)


def test_gcc_errors_are_one_line_with_gccs_first_error(tmp_path):
    bad = OSCILLATOR_C.replace("dx[0] = x[1];", "dx[0] = x[1]")
    with pytest.raises(ExportError, match=r"^gcc failed to build FMU broken: oscillator.c:\d+:\d+: error: ") as e:
        export_fmu(_broken(c_sources=[("oscillator.c", bad)]), tmp_path / "broken.fmu")
    assert "\n" not in str(e.value)
    assert not (tmp_path / "broken.fmu").exists()


def test_a_missing_model_function_is_a_link_error(tmp_path):
    without = OSCILLATOR_C[:OSCILLATOR_C.index("void model_event_indicators")]
    with pytest.raises(ExportError, match="undefined reference to `model_event_indicators'"):
        export_fmu(_broken(c_sources=[("oscillator.c", without)]), tmp_path / "broken.fmu")


def test_bad_models_and_options_are_clear_errors(tmp_path):
    model = oscillator_model()
    with pytest.raises(ExportError, match="FMI version 1 not supported"):
        export_fmu(model, tmp_path / "x.fmu", fmi_version=1)
    with pytest.raises(ExportError, match="interface 'hybrid' not supported"):
        export_fmu(model, tmp_path / "x.fmu", interface="hybrid")
    with pytest.raises(ExportError, match="unknown unit 'furlong'"):
        export_fmu(_broken(inputs=[Signal("F", 2, "furlong")]), tmp_path / "x.fmu")
    with pytest.raises(ExportError, match="variable names used twice: k"):
        export_fmu(_broken(real_parameters=model.real_parameters + [RealParameter("k", 1.0)]), tmp_path / "x.fmu")
    with pytest.raises(ExportError, match="output acc depends on 'nothing'"):
        export_fmu(_broken(outputs=model.outputs[:2] + [Signal("acc", 1, "m/s2", depends_on=("nothing",))]),
                   tmp_path / "x.fmu")
    with pytest.raises(ParameterError, match="damping_law of broken: value 3 not among the allowed"):
        _broken(integer_parameters=[IntegerParameter("damping_law", 3, "", {0: "a", 1: "b"})])
    with pytest.raises(CosimError, match="no .c source"):
        CModel("x", "", c_sources=[("x.h", "")])


def test_blocks_without_c_code_are_refused():
    class NoC:
        pass

    with pytest.raises(ExportError, match="no block named 'robot'"):
        block_c_model(None, "robot")
    with pytest.raises(ExportError, match=r"block 'gain' \(NoC\) cannot be exported: it gives no C code"):
        block_c_model(NoC(), "gain")


DIAGRAM = """
name = "oscillator under constant forces"
connections = ["force.y -> osc.F"]
log = ["osc.pos", "osc.vel"]

[simulation]
t_end = 1.0
rtol = 1e-10
atol = 1e-12
output_interval = 0.01

[blocks.force]
type = "Constant"
value = [1.0, 2.0]
unit = "N"

[blocks.osc]
type = "tests.fmi.models:Oscillator"
k = 20.0
pos0 = -0.2
"""


@pytest.fixture(scope="module")
def diagram_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("diagram") / "oscillator.toml"
    path.write_text(DIAGRAM)
    return str(path)


def test_cli_exports_a_diagram_block_that_runs_like_the_engine(diagram_file, tmp_path, capsys):
    out = tmp_path / "build" / "osc.fmu"
    out.parent.mkdir()                    # a given --out is in an existing folder
    code = cli.main(["export-fmu", diagram_file, "--block", "osc", "--out", str(out), "--fmi", "3",
                     "--interface", "me", "--set", "osc.c=2.0"])
    assert code == 0
    assert f"wrote {out} (FMI 3.0, Model Exchange, model osc)" in capsys.readouterr().out
    assert validate_fmu(str(out)) == []
    md = fmpy.read_model_description(str(out))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert (starts["k"], starts["c"], starts["pos0"]) == (20.0, 2.0, -0.2)
    fmu = fmpy.simulate_fmu(str(out), start_values={"F[1]": 1.0, "F[2]": 2.0}, stop_time=1.0,
                            relative_tolerance=1e-10, output_interval=0.01, record_events=False)
    engine = cosim.load(diagram_file, {"osc.c": 2.0}).simulate(progress=False)
    for name in ("pos", "vel"):
        np.testing.assert_allclose(fmu[name], engine[f"osc.{name}"].ravel(), atol=1e-6)


@pytest.mark.parametrize("block, message", [
    ("nope", "no block named 'nope' in the diagram"),
])
def test_cli_errors_are_one_line(diagram_file, tmp_path, capsys, block, message):
    assert cli.main(["export-fmu", diagram_file, "--block", block, "--out", str(tmp_path / "x.fmu")]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {diagram_file}: {message}\n"
    assert not (tmp_path / "x.fmu").exists()


def _dynamic_symbols(fmu_path, fmi, tmp_path):
    """Names of the functions that the FMU's shared library exports."""
    import subprocess
    with zipfile.ZipFile(fmu_path) as z:
        name = next(n for n in z.namelist() if n.startswith(f"binaries/{PLATFORM[fmi]}/"))
        library = tmp_path / name.rsplit("/", 1)[1]
        library.write_bytes(z.read(name))
    out = subprocess.run(["nm", "-D", "--defined-only", str(library)], check=True, capture_output=True,
                         text=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.split()[-2:-1] == ["T"]}


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs nm")
@pytest.mark.parametrize("fmi", (2, 3))
def test_only_the_fmi_functions_are_exported(fmus, fmi, tmp_path):
    symbols = _dynamic_symbols(fmus[(fmi, "both")], fmi, tmp_path)
    assert symbols and all(s.startswith(f"fmi{fmi}") for s in symbols), sorted(symbols)
    assert f"fmi{fmi}DoStep" in symbols


@pytest.mark.parametrize("fmi", (2, 3))
def test_two_exported_fmus_loaded_globally_in_one_process(fmi, tmp_path):
    """Loading one exported FMU's library with RTLD_GLOBAL must not bind the next one's
    internal functions (model_derivatives, instance_*, solver_*) to the first's."""
    import subprocess
    import sys
    first = export_fmu(oscillator_model("first"), tmp_path / "first.fmu", fmi, "cs")
    second = export_fmu(dataclasses.replace(oscillator_model("second"), c_sources=[(
        "oscillator.c", OSCILLATOR_C.replace("dx[1] = acceleration(x, u, rp, ip);",
                                             "dx[1] = 2.0 * acceleration(x, u, rp, ip);"))]),
        tmp_path / "second.fmu", fmi, "cs")
    script = f"""
import ctypes, glob, sys, tempfile, fmpy
directory = fmpy.extract({str(first)!r}, tempfile.mkdtemp())
ctypes.CDLL(glob.glob(str(directory) + "/binaries/*/first.so")[0], mode=ctypes.RTLD_GLOBAL)
for path in ({str(first)!r}, {str(second)!r}):
    print(repr(float(fmpy.simulate_fmu(path, stop_time=0.5, output_interval=0.1)["pos"][-1])))
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    first_pos, second_pos = map(float, out.stdout.split())
    alone = fmpy.simulate_fmu(str(second), stop_time=0.5, output_interval=0.1)["pos"][-1]
    np.testing.assert_allclose(second_pos, alone, rtol=1e-9)
    assert abs(second_pos - first_pos) > 1e-3


@pytest.mark.parametrize("fmi", (2, 3))
def test_generation_tool_names_the_version(fmus, fmi):
    md = fmpy.read_model_description(fmus[(fmi, "both")])
    assert md.generationTool == f"cosim {cosim.__version__} export-fmu"
