"""The Co-Simulation master (cosim.fmi.master) on the two-mass oscillator, two FMUs built
with the project's exporter and coupled force/displacement, against the exact solution."""
import logging
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.errors import DiagramError
from cosim.fmi.coupling import Coupling, parse
from tests.fmi import two_mass

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
TIGHT = {"rtol": 1e-6, "atol": 1e-9}
AMPLITUDE = two_mass.P["x10"]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return two_mass.build(tmp_path_factory.mktemp("two_mass"))


def run(fmus, step, coupling, t_end=2.0, **options):
    r = two_mass.diagram(fmus, step).simulate(t_end=t_end, coupling=coupling, **(TIGHT | options))
    return r, float(np.max(np.abs(r["mass1.x1"] - two_mass.reference(r.time))))


def test_explicit_master_reads_feedthrough_outputs_at_the_communication_point(fmus):
    """The master sets the inputs of a communication point first, then reads the outputs
    (mass 2's force kc (x2 - x1) = -100 N at t = 0), and reports one pass per macro step."""
    held = two_mass.diagram(fmus, 1e-2).simulate(t_end=0.5, **TIGHT)
    master = two_mass.diagram(fmus, 1e-2).simulate(t_end=0.5, coupling="explicit", **TIGHT)
    assert master["mass2.F"][0] == pytest.approx(-two_mass.P["kc"] * AMPLITUDE)
    assert master.info["macro_steps"] == 50 == master.info["coupling_iterations"]
    assert master.info["rollbacks"] == 0 and master.info["rejected_steps"] == 0
    assert "macro_steps" not in held.info


def test_explicit_diverges_where_implicit_is_stable_and_accurate(fmus):
    """At a 5 ms step (stiff coupling: 45 rad/s) the explicit schemes with constant
    extrapolation blow up, the hold (Jacobi) and Gauss-Seidel alike; the implicit one stays
    within 3 % of the amplitude, by fixed-point iteration and by Newton (fewer passes), each
    step iterated to the residual tolerance."""
    _, hold = run(fmus, 5e-3, None)
    _, jacobi = run(fmus, 5e-3, "explicit")
    _, seidel = run(fmus, 5e-3, {"scheme": "explicit", "order": "gauss-seidel"})
    fixed, fixed_err = run(fmus, 5e-3, "implicit")
    newton, newton_err = run(fmus, 5e-3, {"scheme": "implicit", "iteration": "newton"})
    assert hold > 10 * AMPLITUDE and jacobi > 10 * AMPLITUDE
    assert seidel > 0.5 * AMPLITUDE
    assert fixed_err < 0.03 * AMPLITUDE and newton_err < 0.03 * AMPLITUDE
    assert abs(fixed_err - newton_err) < 1e-4 * AMPLITUDE          # the same fixed point
    for r in (fixed, newton):
        info = r.info
        assert info["macro_steps"] == 400 and info["unconverged_steps"] == 0
        assert info["coupling_iterations"] == info["macro_steps"] + info["rollbacks"]
        assert info["coupling_residual"] < 1e-5
    assert newton.info["coupling_iterations"] < fixed.info["coupling_iterations"]


def test_implicit_error_is_second_order_in_the_step(fmus):
    _, coarse = run(fmus, 1e-2, {"scheme": "implicit", "iteration": "newton"}, t_end=1.0)
    _, fine = run(fmus, 5e-3, {"scheme": "implicit", "iteration": "newton"}, t_end=1.0)
    assert 3.0 < coarse / fine < 5.0


def test_feedthrough_outputs_at_the_nodes_cut_the_implicit_error(fmus):
    """With outputs = "nodes" mass 2 (force from mass 1's x1, v1: direct feedthrough) steps
    node to node and mass 1 sees the force there, the iterated pass reusing the last pass's
    shape (measured at 10 ms: 2.6e-3 m against 3.7e-3 m)."""
    newton = {"scheme": "implicit", "iteration": "newton"}
    _, ends = run(fmus, 1e-2, newton, t_end=0.5)
    r, nodes = run(fmus, 1e-2, newton | {"outputs": "nodes"}, t_end=0.5)
    assert nodes < 0.8 * ends
    assert r.info["unconverged_steps"] == 0 and r.info["macro_steps"] == 50
    assert "feedthrough outputs at the nodes" in r.info["coupling"]


def test_jacobi_and_gauss_seidel_iterations_reach_the_same_solution(fmus):
    r_gs, _ = run(fmus, 2e-3, "implicit", t_end=0.2)
    r_j, _ = run(fmus, 2e-3, {"scheme": "implicit", "order": "jacobi", "max_iterations": 50},
                 t_end=0.2)
    assert r_j.info["macro_steps"] == r_gs.info["macro_steps"] == 100
    np.testing.assert_allclose(r_j["mass1.x1"], r_gs["mass1.x1"], atol=1e-7)
    assert r_j.info["coupling_iterations"] > r_gs.info["coupling_iterations"]


def test_step_control_rejects_resizes_and_meets_the_tolerance(fmus):
    """From a too-large first step (50 ms) the master rolls back, shrinks, and keeps the
    coupling error estimate under rtol; more steps for a tighter rtol."""
    loose, loose_err = run(fmus, 5e-2, {"scheme": "implicit", "iteration": "newton",
                                        "step_control": True, "extrapolation": "quadratic",
                                        "min_step": 1e-4}, t_end=0.5, rtol=1e-3, atol=1e-6)
    tight, tight_err = run(fmus, 5e-2, {"scheme": "implicit", "iteration": "newton",
                                        "step_control": True, "extrapolation": "quadratic",
                                        "min_step": 1e-4}, t_end=0.5, rtol=1e-4, atol=1e-7)
    assert loose.info["rejected_steps"] > 0
    assert tight.info["macro_steps"] > loose.info["macro_steps"]
    assert tight_err < loose_err and tight_err < 0.02 * AMPLITUDE
    steps = np.diff(tight.time)
    assert steps.max() > 1.5 * steps.min()          # it resized


def _declaring(path, tmp_path, attribute):
    """A copy of the FMU whose model description declares `attribute` false."""
    out = tmp_path / f"{attribute}_{Path(path).name}"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(f'{attribute}="true"'.encode(), f'{attribute}="false"'.encode())
            dst.writestr(item, data)
    return str(out)


def test_an_fmu_without_state_get_and_set_falls_back_to_explicit_with_a_notice(fmus, tmp_path,
                                                                               caplog):
    """The same mass 2 FMU, its model description saying canGetAndSetFMUstate="false"."""
    paths = dict(fmus, mass2=_declaring(fmus["mass2"], tmp_path, "canGetAndSetFMUstate"))
    with caplog.at_level(logging.WARNING, logger="cosim"):
        r = two_mass.diagram(paths, 1e-3).simulate(t_end=0.1, coupling="implicit", **TIGHT)
    assert any("mass2" in m and "canGetAndSetFMUstate" in m for m in caplog.messages)
    mixed = two_mass.diagram(fmus, 1e-3)
    mixed.blocks["mass2"].coupling = "explicit"
    expected = mixed.simulate(t_end=0.1, coupling="implicit", **TIGHT)
    np.testing.assert_allclose(r["mass1.x1"], expected["mass1.x1"], rtol=1e-12)


def test_step_control_needs_variable_steps(fmus, tmp_path, caplog):
    paths = dict(fmus, mass1=_declaring(fmus["mass1"], tmp_path,
                                        "canHandleVariableCommunicationStepSize"))
    with caplog.at_level(logging.WARNING, logger="cosim"):
        r = two_mass.diagram(paths, 1e-2).simulate(
            t_end=0.2, coupling={"scheme": "implicit", "step_control": True}, **TIGHT)
    assert any("step control needs" in m for m in caplog.messages)
    assert r.info["macro_steps"] == 20 and r.info["rejected_steps"] == 0


def test_a_step_that_does_not_converge_is_halved(fmus):
    """Five fixed-point passes are too few at 10 ms (and enough at 5 ms): steps are rolled
    back and halved, then grow back to the communication step."""
    r, err = run(fmus, 1e-2, {"scheme": "implicit", "max_iterations": 5}, t_end=0.2)
    assert r.info["rejected_steps"] > 0 and r.info["macro_steps"] > 20
    assert r.info["unconverged_steps"] == 0
    assert np.diff(r.time).max() == pytest.approx(1e-2)
    assert np.diff(r.time).min() == pytest.approx(5e-3)
    assert err < 0.03 * AMPLITUDE


def test_the_blocks_alone_can_ask_for_implicit_coupling(fmus):
    expected, _ = run(fmus, 5e-3, "implicit", t_end=0.2)
    d = two_mass.diagram(fmus, 5e-3)
    for name in ("mass1", "mass2"):
        d.blocks[name].coupling = "implicit"
    r = d.simulate(t_end=0.2, **TIGHT)
    np.testing.assert_allclose(r["mass1.x1"], expected["mass1.x1"], rtol=1e-12)
    assert r.info["coupling"].startswith("implicit fixed-point")


def test_coupling_settings_are_checked():
    assert parse("implicit") == Coupling(scheme="implicit")
    assert parse({"scheme": "implicit", "iteration": "newton"}).sweep == "gauss-seidel"
    assert parse("explicit").sweep == "jacobi"
    with pytest.raises(DiagramError, match="unknown coupling setting 'schem'"):
        parse({"schem": "implicit"})
    with pytest.raises(DiagramError, match="scheme must be one of"):
        parse("semi")
    with pytest.raises(DiagramError, match="max_iterations must be a whole number from 1 to 1000"):
        parse({"max_iterations": 0})
    assert parse({"outputs": "nodes"}).outputs == "nodes" and Coupling().outputs == "ends"
    with pytest.raises(DiagramError, match="outputs must be one of ends, nodes, got 'node'"):
        parse({"outputs": "node"})


@pytest.mark.parametrize("key, value, words", [
    ("tolerance", float("nan"), "from 1e-14 to below 1"),
    ("tolerance", float("inf"), "from 1e-14 to below 1"),
    ("tolerance", 1e-300, "from 1e-14 to below 1"),
    ("max_iterations", float("inf"), "from 1 to 1000"),
    ("max_iterations", float("nan"), "from 1 to 1000"),
    ("max_iterations", 1e9, "from 1 to 1000"),
    ("min_step", 1e-300, ">= 1e-12 s"),
    ("min_step", float("nan"), ">= 1e-12 s"),
    ("max_step", float("inf"), "finite number > 0 s"),
    ("relaxation", float("nan"), "in (0, 2]"),
])
def test_every_coupling_number_follows_one_rule(key, value, words, tmp_path):
    """Refused by name for the parser, the Python API and a diagram without FMUs alike (issue 24:
    NaN or inf tolerances hung the master, inf iterations were a traceback)."""
    for attempt in (lambda: parse({key: value}),
                    lambda: cosim.Diagram().simulate(t_end=1.0, coupling={key: value})):
        with pytest.raises(DiagramError) as info:
            attempt()
        assert f"coupling {key} must be" in str(info.value) and words in str(info.value)
        assert repr(value) in str(info.value)


def test_the_diagram_file_sets_the_coupling(fmus, tmp_path):
    text = f"""
connections = ["mass2.F -> mass1.F", "mass1.x1 -> mass2.x1", "mass1.v1 -> mass2.v1"]
[simulation]
t_end = 0.05
coupling = {{scheme = "implicit", iteration = "newton", tolerance = 1e-8}}
[blocks.mass1]
type = "FMU"
path = "{fmus['mass1']}"
step = 0.005
[blocks.mass2]
type = "FMU"
path = "{fmus['mass2']}"
step = 0.005
"""
    (tmp_path / "d.toml").write_text(text)
    r = cosim.load(str(tmp_path / "d.toml")).simulate()
    assert r.info["macro_steps"] == 10 and r.info["coupling"].startswith("implicit newton")
    (tmp_path / "bad.toml").write_text(text.replace("tolerance", "tolerence"))
    with pytest.raises(DiagramError, match=r"bad.toml:\d+.*unknown coupling setting 'tolerence'"):
        cosim.load(str(tmp_path / "bad.toml"))
