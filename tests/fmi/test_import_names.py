"""FMUs from other tools, the model-description side (issue 23 items 1, 3-8, 10): aliases,
mixed arrays, the FMU's own names, schema errors that do not matter, units of the FMU's
own <UnitDefinitions>, unconnected inputs, logging any variable, arrays sized by structural
parameters; each small C FMU (tests/fmi/cfmu.py) run here and by fmpy.simulate_fmu, row by row."""
import logging
import shutil

import fmpy
import numpy as np
import pytest

from cosim import units
from cosim.diagram import Diagram
from cosim.errors import DiagramError
from cosim.fmi.block import FMU
from cosim_blocks.math import Gain
from cosim_blocks.sources import Constant
from tests.fmi.cfmu import NO_STATES_NO_EVENTS, Var, build, fmpy_rows

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
TYPES = {"me": "ModelExchange", "cs": "CoSimulation"}


def same_as_fmpy(path, result, names, interface, block="c", inputs=None, atol=1e-9, **options):
    """Every row of the result against fmpy's row at that time; columns `block.name`."""
    ref = fmpy.simulate_fmu(path, fmi_type=TYPES[interface], stop_time=result.time[-1],
                            output_interval=0.1, output=names, validate=False, input=inputs,
                            relative_tolerance=1e-10, **options)
    rows = fmpy_rows(ref, names)
    assert len(result.time) > 5
    for k, t in enumerate(result.time):
        key = min(rows, key=lambda s: abs(s - t))
        assert abs(key - t) < 1e-9, f"fmpy has no row at t = {t}"
        np.testing.assert_allclose([result[f"{block}.{n}"][k] for n in names], rows[key],
                                   atol=atol, err_msg=f"t = {t}")


def constant_input(name, value, t_end=1.0):
    return np.array([(0.0, value), (t_end, value)], dtype=[("time", float), (name, float)])


# -- aliases, locals, states, derivatives: x' = u - x, y = 2 u + x, w = k x -----------------
ALIAS_C = r"""
#define NX 1
#define NZ 0
enum { U = 0, Y = 1, K = 2, W = 3, X = 4, DX = 5 };
static void m_start(M *m) { m->r[U] = 0.5; m->r[K] = 3.0; }
static void m_init(M *m) { m->x[0] = 1.0; }
static void m_eval(M *m) {
    m->r[X] = m->x[0]; m->r[DX] = m->r[U] - m->x[0];
    m->r[W] = m->r[K] * m->x[0]; m->r[Y] = 2.0 * m->r[U] + m->x[0];
}
static void m_der(M *m, double *dx) { m_eval(m); dx[0] = m->r[DX]; }
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) {
    for (int k = 0; k < 100; k++) { m_eval(m); m->x[0] += h / 100 * m->r[DX]; }
    m->time = t + h;
}
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""


def alias_vars(fmi):
    """FMI 3: <Alias> elements; FMI 2: second variables with the same value reference."""
    aliases = fmi == 3
    out = [Var("u", "Float64", 0, "input", "continuous", 0.5, aliases=("u_alias",) if aliases else ()),
           Var("y", "Float64", 1, "output", aliases=("y_alias",) if aliases else ()),
           Var("k", "Float64", 2, "parameter", "fixed", 3.0),
           Var("w", "Float64", 3, "local"),
           Var("x", "Float64", 4, "local", start=1.0),
           Var("der(x)", "Float64", 5, "local", derivative=4)]
    if not aliases:
        out[1:1] = [Var("u_alias", "Float64", 0, "input", "continuous", 0.5)]
        out += [Var("y_alias", "Float64", 1, "output")]
    return out


@pytest.fixture(scope="module")
def alias_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("alias")
    return {fmi: build(out, f"Alias{fmi}", fmi, ALIAS_C, alias_vars(fmi)) for fmi in (2, 3)}


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("interface", ("me", "cs"))
def test_an_alias_is_another_name_of_one_port(alias_fmus, fmi, interface):
    """Item 1: u_alias is no second input (it fed u before: u stayed unconnected); item 7:
    the state, its derivative, a local and a parameter are logged by their own names."""
    fmu = FMU("c", path=alias_fmus[fmi], interface=interface, step=0.1)
    assert [p.name for p in fmu.inputs] == ["u"] and [p.name for p in fmu.outputs] == ["y"]
    d = Diagram("alias")
    d.add(fmu)
    d.add(Constant("u0", value=2.0))
    d.connect("u0.y", "c.u_alias")
    d.log("c.y", "c.y_alias", "c.w", "c.x", "c.'der(x)'", "c.k")
    r = d.simulate(t_end=1.0, output_interval=0.1, rtol=1e-10, atol=1e-12)
    assert r.columns == ["c.y", "c.y_alias", "c.w", "c.x", "c.der(x)", "c.k"]
    np.testing.assert_array_equal(r["c.y"], r["c.y_alias"])
    same_as_fmpy(alias_fmus[fmi], r, ["y", "y_alias", "w", "x", "der(x)", "k"], interface,
                 inputs=constant_input("u", 2.0), atol=1e-7 if interface == "me" else 1e-12)


@pytest.mark.parametrize("fmi", (2, 3))
def test_an_unconnected_input_keeps_its_start_value(alias_fmus, fmi, caplog):
    """Item 6: u stays at its start 0.5, as in fmpy, with a warning naming it."""
    d = Diagram("free")
    d.add(FMU("c", path=alias_fmus[fmi], interface="me"))
    assert any("unconnected inputs keep their start values: c.u " in w for w in d.check().warnings)
    r = d.simulate(t_end=1.0, output_interval=0.1, rtol=1e-10, atol=1e-12)
    assert r.columns == ["c.y"]
    same_as_fmpy(alias_fmus[fmi], r, ["y"], "me", atol=1e-7)
    d.settings.unconnected_inputs = "error"
    with pytest.raises(DiagramError, match="input 'c.u' is not connected"):
        d.check()


def test_a_start_value_given_to_an_unconnected_input_is_kept(alias_fmus):
    d = Diagram("free")
    d.add(FMU("c", path=alias_fmus[3], interface="cs", step=0.1, start={"u": 2.0}))
    r = d.simulate(t_end=1.0)
    same_as_fmpy(alias_fmus[3], r, ["y"], "cs", start_values={"u": 2.0}, atol=1e-12)


def test_an_unknown_variable_is_named_in_the_error(alias_fmus):
    d = Diagram("bad")
    d.add(FMU("c", path=alias_fmus[2], interface="me"))
    d.log("c.nope")
    with pytest.raises(DiagramError, match="block 'c' \\(FMU\\) has no output 'nope' \\(its outputs: y\\)"):
        d.check()


def test_the_unconnected_inputs_setting_in_a_diagram_file(alias_fmus, tmp_path):
    from cosim.loader import load
    path = tmp_path / "d.toml"
    path.write_text(f'[simulation]\nunconnected_inputs = "error"\n[blocks.c]\ntype = "FMU"\n'
                    f'path = "{alias_fmus[2]}"\ninterface = "me"\n')
    with pytest.raises(DiagramError, match="input 'c.u' is not connected"):
        load(path).check()
    path.write_text('[simulation]\nunconnected_inputs = "sometimes"\n')
    with pytest.raises(DiagramError, match="'unconnected_inputs' must be \"start\" or \"error\""):
        load(path)


# -- names as the FMU writes them, mixed-unit arrays ---------------------------------------
MIXED_C = NO_STATES_NO_EVENTS + r"""
enum { U = 0, O1 = 1, O2 = 2, W = 3, F = 4, Q1 = 5, Q2 = 6 };
static void m_start(M *m) { m->r[U] = 1.0; }
static void m_init(M *m) {}
static void m_eval(M *m) {
    double u = m->r[U] + m->time;
    m->r[O1] = u; m->r[O2] = 20.0 + u; m->r[W] = 2.0 * u; m->r[F] = u / 10.0;
    m->r[Q1] = u; m->r[Q2] = -u;
}
"""
MIXED_VARS = [Var("u", "Float64", 0, "input", "continuous", 1.0),
              Var("outputs[1]", "Float64", 1, "output"),
              Var("outputs[2]", "Float64", 2, "output", unit="degC"),
              Var("J1.w", "Float64", 3, "output", unit="rad/s"),
              Var("clutch3.f_normalized", "Float64", 4, "output"),
              Var("q[1]", "Float64", 5, "output", unit="rad"),
              Var("q[2]", "Float64", 6, "output", unit="rad")]
MIXED_UNITS = ('<UnitDefinitions><Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>'
               '<Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit><Unit name="rad">'
               '<BaseUnit rad="1"/></Unit></UnitDefinitions>\n')


@pytest.mark.parametrize("fmi", (2, 3))
def test_mixed_arrays_and_the_fmus_own_names(fmi, tmp_path):
    """Items 3 and 8: outputs[1] (no unit) beside outputs[2] (degC) are two ports named as
    the FMU names them; q[1], q[2] agree: one vector port; `J1.w` wires as written; the
    result's columns are fmpy's names after `c.`."""
    path = build(tmp_path, f"Mixed{fmi}", fmi, MIXED_C, MIXED_VARS, units=MIXED_UNITS)
    fmu = FMU("c", path=path, interface="me")
    assert [(p.name, p.size, p.unit) for p in fmu.outputs] == [
        ("outputs[1]", 1, None), ("outputs[2]", 1, "degC"), ("J1.w", 1, "rad/s"),
        ("clutch3.f_normalized", 1, None), ("q", 2, "rad")]
    d = Diagram("mixed")
    d.add(fmu)
    d.add(Constant("u0", value=1.5))
    d.add(Gain("g", k=2.0))
    d.connect("u0.y", "c.u")
    d.connect("c.J1.w", "g.u")
    d.log("c.outputs[1]", "c.outputs[2]", "c.J1.w", "c.clutch3.f_normalized", "c.q", "g.y")
    r = d.simulate(t_end=1.0, output_interval=0.1)
    names = ["outputs[1]", "outputs[2]", "J1.w", "clutch3.f_normalized", "q[1]", "q[2]"]
    assert r.columns == [f"c.{n}" for n in names] + ["g.y"]
    same_as_fmpy(path, r, names, "me", inputs=constant_input("u", 1.5))
    np.testing.assert_allclose(r["g.y"], 2 * r["c.J1.w"])
    flat = FMU("c", path=path, interface="me", vectors=False)
    assert [p.name for p in flat.outputs][-2:] == ["q[1]", "q[2]"]


def test_cosim_check_shows_names_as_references_write_them(tmp_path, capsys):
    from cosim.cli import main
    path = build(tmp_path, "Mixed2", 2, MIXED_C, MIXED_VARS + [
        Var("der(v)", "Float64", 7, "output")], units=MIXED_UNITS)
    diagram = tmp_path / "d.toml"
    diagram.write_text(f'connections = ["c.J1.w -> g.u"]\n[blocks.c]\ntype = "FMU"\n'
                       f'path = "{path}"\ninterface = "me"\n[blocks.g]\ntype = "Gain"\n')
    assert main(["check", str(diagram)]) == 0
    out = capsys.readouterr().out
    assert "out: outputs[1][1] -, outputs[2][1] degC, J1.w[1] rad/s" in out
    assert "'der(v)'[1] -" in out and "c.u:start.y -> c.u  [-]" in out
    assert "c.J1.w -> g.u  [rad/s]" in out


# -- a schema error that does not matter, units -----------------------------------------
UNITS_C = NO_STATES_NO_EVENTS + r"""
enum { U = 0, A = 1, B = 2, C = 3 };
static void m_start(M *m) { m->r[U] = 1.0; }
static void m_init(M *m) {}
static void m_eval(M *m) { m->r[A] = 9.81 * m->r[U]; m->r[B] = m->time; m->r[C] = 2.0 * m->time; }
"""
UNITS = ('<UnitDefinitions><Unit name="m/s²"><BaseUnit m="1" s="-2"/></Unit>'
         '<Unit name="deg"><BaseUnit rad="1"/></Unit></UnitDefinitions>\n')


@pytest.mark.parametrize("fmi", (2, 3))
def test_units_from_the_fmus_unit_definitions(fmi, tmp_path, caplog):
    """Item 5: `m/s²` (SimulationX's spelling) means m/s2 by its <BaseUnit>; `furlong²`,
    defined nowhere, and `deg`, defined as 1 rad, leave their ports without a unit (with
    a warning each), also where nothing is wired to them."""
    variables = [Var("u", "Float64", 0, "input", "continuous", 1.0),
                 Var("a", "Float64", 1, "output", unit="m/s²"),
                 Var("b", "Float64", 2, "output", unit="furlong²"),
                 Var("c", "Float64", 3, "output", unit="deg")]
    path = build(tmp_path, f"Units{fmi}", fmi, UNITS_C, variables, units=UNITS)
    with caplog.at_level(logging.WARNING, logger="cosim"):
        fmu = FMU("c", path=path, interface="cs", step=0.1)
    assert [(p.name, p.unit) for p in fmu.outputs] == [("a", "m/s²"), ("b", None), ("c", None)]
    assert units.same("m/s²", "m/s2")
    assert "variable 'b': 'furlong²' is not a unit string" in caplog.text
    assert "variable 'c': unit 'deg' is declared as 1 x angle, but 'deg' means 0.0174532925 x angle" \
        in caplog.text
    d = Diagram("units")
    d.add(fmu)
    r = d.simulate(t_end=1.0)
    same_as_fmpy(path, r, ["a", "b", "c"], "cs", atol=1e-12)


@pytest.mark.parametrize("validate", (True, False))
def test_a_schema_error_that_does_not_matter_is_a_warning(tmp_path, caplog, validate):
    """Item 4: an attribute the FMI 3 schema does not allow (`order`, as Dymola writes it)."""
    variables = [Var("u", "Float64", 0, "input", "continuous", 1.0),
                 Var("a", "Float64", 1, "output", extra='order="1"'),
                 Var("b", "Float64", 2, "output"), Var("c", "Float64", 3, "output")]
    path = build(tmp_path, "Order3", 3, UNITS_C, variables)
    with pytest.raises(fmpy.model_description.ValidationError):
        fmpy.read_model_description(path)                   # fmpy refuses it by default
    with caplog.at_level(logging.WARNING, logger="cosim"):
        d = Diagram("order")
        d.add(FMU("c", path=path, interface="me", validate=validate))
        r = d.simulate(t_end=1.0, output_interval=0.1)
    found = "The attribute 'order' is not allowed. (FMI schema)" in caplog.text
    assert found == validate
    same_as_fmpy(path, r, ["a", "b", "c"], "me", inputs=constant_input("u", 1.0))


# -- FMI 3 arrays sized by a structural parameter: y[n] = 2 u[n] + t ------------------------
SIZED_C = r"""
#define NX 0
#define NZ 0
enum { U = 0, Y = 20, N = 40 };
static M *current;
static void m_start(M *m) { current = m; m->i[N] = 3; for (int k = 0; k < 8; k++) m->r[U + k] = k + 1; }
static void m_init(M *m) {}
static void m_eval(M *m) { for (int k = 0; k < m->i[N]; k++) m->r[Y + k] = 2.0 * m->r[U + k] + m->time; }
static void m_der(M *m, double *dx) {}
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->time = t + h; }
static int m_size(unsigned vr) { return vr == U || vr == Y ? (int)current->i[N] : 1; }
static int m_discrete_input(unsigned vr) { return 0; }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return fmi3OK; }
"""
SIZED_VARS = [Var("n", "UInt64", 40, "structuralParameter", "fixed", 3),
              Var("u", "Float64", 0, "input", "continuous", [1.0, 2.0, 3.0], dim_vrs=(40,)),
              Var("y", "Float64", 20, "output", dim_vrs=(40,))]


@pytest.fixture(scope="module")
def sized_fmu(tmp_path_factory):
    return build(tmp_path_factory.mktemp("sized"), "Sized3", 3, SIZED_C, SIZED_VARS)


@pytest.mark.parametrize("interface", ("me", "cs"))
def test_arrays_sized_by_a_structural_parameter(sized_fmu, interface):
    """Item 10: u[n] and y[n], n = 3 from the structural parameter's start value."""
    fmu = FMU("c", path=sized_fmu, interface=interface, step=0.1)
    assert [(p.name, p.size) for p in fmu.inputs + fmu.outputs] == [("u", 3), ("y", 3)]
    d = Diagram("sized")
    d.add(fmu)
    d.add(Constant("u0", value=[1.0, -1.0, 0.5]))
    d.connect("u0.y", "c.u")
    r = d.simulate(t_end=1.0, output_interval=0.1 if interface == "me" else None)
    signals = np.array([(0.0, (1.0, -1.0, 0.5)), (1.0, (1.0, -1.0, 0.5))],
                       dtype=[("time", float), ("u", float, (3,))])
    ref = fmpy.simulate_fmu(sized_fmu, fmi_type=TYPES[interface], stop_time=1.0,
                            output_interval=0.1, input=signals)
    rows = fmpy_rows(ref, ["y"])
    for k, t in enumerate(r.time):
        np.testing.assert_allclose([r[f"c.y[{i}]"][k] for i in (1, 2, 3)],
                                   rows[min(rows, key=lambda s: abs(s - t))][0], atol=1e-12)


def test_a_structural_parameter_set_resizes_the_arrays(sized_fmu):
    """Its value set in `start` (in configuration mode) sizes u and y."""
    d = Diagram("sized")
    d.add(FMU("c", path=sized_fmu, interface="cs", step=0.25, start={"n": 2}))
    d.add(Constant("u0", value=[1.0, -1.0]))
    d.connect("u0.y", "c.u")
    r = d.simulate(t_end=1.0)
    np.testing.assert_allclose(r["c.y[1]"], 2.0 + r.time)
    np.testing.assert_allclose(r["c.y[2]"], -2.0 + r.time)
    assert "c.y[3]" not in r.columns
