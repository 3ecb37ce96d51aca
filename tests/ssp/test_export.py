"""SSP export of the closed loop robot + joint PD: the archive follows the SSP 1.0 schemas,
declares every connector with its type and unit and every parameter in an .ssv, and runs in
three co-simulation masters (cosim, fmpy.ssp, libcosim); at a 1 ms step they stay within
6e-3 rad of the native diagram (the torque reaches the plant one step late), and cosim
running the same FMUs as Model Exchange matches the native diagram within 1e-5 rad."""
import zipfile

import numpy as np
import pytest
from lxml import etree

import cosim
from cosim.cli import main
from cosim.result import Result
from cosim.ssp.exporter import export_ssp
from cosim.ssp.model import NS, schema

from .conftest import STEP, T_END, loop_diagram

J = (1, 2, 3)
CS_TOLERANCE = 6e-3     # rad: the co-simulation's one-step torque delay at 1 ms (measured 3.5e-3)


@pytest.fixture(scope="module")
def exported(fmus, tmp_path_factory):       # fmus: needs gcc, as the export does
    return str(export_ssp(loop_diagram(), tmp_path_factory.mktemp("ssp_export") / "loop.ssp", step=STEP))


@pytest.fixture(scope="module")
def cs_run(exported):
    return cosim.load(exported).simulate()


def test_the_archive_follows_the_ssp_schemas(exported):
    with zipfile.ZipFile(exported) as z:
        names = sorted(z.namelist())
        assert names == ["SystemStructure.ssd", "resources/pd.fmu", "resources/pd.ssv", "resources/robot.fmu",
                         "resources/robot.ssv"]
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
        assert schema("SystemStructureDescription.xsd").validate(ssd)
        for name in ("resources/pd.ssv", "resources/robot.ssv"):
            assert schema("SystemStructureParameterValues.xsd").validate(etree.fromstring(z.read(name)))
        ssv = etree.fromstring(z.read("resources/pd.ssv"))
    from fmpy.ssp.ssd import read_ssd      # fmpy's reader validates too
    assert [c.name for c in read_ssd(exported).system.elements] == ["pd", "robot"]
    units = {u.get("name") for u in ssd.iterfind("ssd:Units/ssc:Unit", NS)}
    connectors = {(c.getparent().getparent().get("name"), c.get("name")): (c.get("kind"), c[0].get("unit"))
                  for c in ssd.iterfind(".//ssd:Connector", NS)}
    assert connectors[("pd", "qmd[2]")] == ("input", "rad/s") and connectors[("robot", "tau[3]")] == ("input", "N.m")
    assert {u for _, u in connectors.values()} <= units
    wires = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in ssd.iterfind(".//ssd:Connection", NS)}
    assert len(wires) == 9 and ("robot", "qm[1]", "pd", "qm[1]") in wires and ("pd", "tau[2]", "robot", "tau[2]") in wires
    experiment = ssd.find("ssd:DefaultExperiment", NS)
    assert float(experiment.get("stopTime")) == T_END
    values = {p.get("name"): float(p[0].get("value")) for p in ssv.iterfind(".//ssv:Parameter", NS)}
    assert values["P[2]"] == 1.0 and values["q_ref[3]"] == -0.4 and len(values) == 9


def test_cosim_runs_the_archive_as_model_exchange_like_the_native_diagram(exported, native):
    result = cosim.load(exported, {"robot.interface": "me", "pd.interface": "me"}).simulate(
        rtol=1e-6, atol=1e-8, output_interval=STEP)
    for j in J:
        assert np.max(np.abs(result[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"])) < 1e-5


def test_cosim_runs_the_archive_as_co_simulation_near_the_native_diagram(cs_run, native):
    assert len(cs_run.time) == len(native.time)
    errors = [np.max(np.abs(cs_run[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"])) for j in J]
    moved = [np.max(np.abs(native[f"robot.qa[{j}]"])) for j in J]
    assert max(errors) < CS_TOLERANCE and min(moved) > 0.1, (errors, moved)


def test_fmpy_ssp_runs_the_archive_near_the_native_diagram(exported, native):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv
    from fmpy.ssp.ssd import ParameterSet
    values = ParameterSet(name="all")
    for name in ("pd", "robot"):     # fmpy's simulator takes one set of "component.variable" names
        for p in read_ssv(exported, f"resources/{name}.ssv").parameters:
            p.name = f"{name}.{p.name}"
            values.parameters.append(p)
    rows = simulate_ssp(exported, stop_time=T_END, step_size=STEP, parameter_set=values)
    # fmpy's row at t holds the values after the step from t (its connectors start at 0, so the
    # plant gets no torque in the first step, where cosim's and libcosim's get the PD's output)
    assert len(rows) == round(T_END / STEP)
    for j in J:
        error = np.max(np.abs(rows[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"][1:]))
        assert error < CS_TOLERANCE, (j, error)


def test_libcosim_runs_the_archive_like_cosim(exported, cs_run, native):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(exported)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    robot = execution.slave_index_from_instance_name("robot")
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(robot)}
    for t_ms in (100, 200, 300):
        assert execution.simulate_until(target_time=t_ms * 1_000_000)
        values = observer.last_real_values(robot, [refs[f"qa[{j}]"] for j in J])
        row = round(t_ms * 1e-3 / STEP)
        assert cs_run.time[row] == pytest.approx(t_ms / 1000)
        np.testing.assert_allclose(values, [cs_run[f"robot.qa[{j}]"][row] for j in J], rtol=0, atol=1e-4)
        np.testing.assert_allclose(values, [native[f"robot.qa[{j}]"][row] for j in J], rtol=0, atol=CS_TOLERANCE)


def test_export_ssp_command(tmp_path, capsys, fmus):
    diagram = tmp_path / "loop.toml"
    diagram.write_text('connections = ["robot.qm -> pd.qm", "robot.qmd -> pd.qmd", "pd.tau -> robot.tau"]\n'
                       '[simulation]\nt_end = 0.1\n[blocks.pd]\ntype = "tests.ssp.models:JointPD"\n'
                       '[blocks.robot]\ntype = "FlexibleRobot"\n')
    out = tmp_path / "system.ssp"
    assert main(["export-ssp", str(diagram), "--out", str(out), "--set", "pd.q_ref=[0.1, 0.2, 0.3]"]) == 0
    assert "wrote" in capsys.readouterr().out
    result = cosim.load(out).simulate()
    assert result.time[-1] == pytest.approx(0.1)
    assert cosim.load(out).blocks["pd"].start_values[-1][1] == 0.3       # q_ref[3] from the .ssv


def test_a_block_without_c_code_is_refused_by_name(tmp_path, capsys):
    diagram = tmp_path / "d.toml"
    diagram.write_text('connections = ["step.y -> f.u"]\n[blocks.step]\ntype = "Step"\n'
                       '[blocks.f]\ntype = "Function"\nfunction = "numpy:tanh"\n')
    assert main(["export-ssp", str(diagram), "--out", str(tmp_path / "x.ssp"), "--allow-import", "numpy"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "'f'" in err and "C code" in err, err
    assert not (tmp_path / "x.ssp").exists()


def test_cosim_run_coupling_overrides_the_diagram_file(tmp_path, fmus, native):
    diagram = tmp_path / "loop.toml"
    diagram.write_text('connections = ["robot.qm -> pd.qm", "robot.qmd -> pd.qmd", "pd.tau -> robot.tau"]\n'
                       f'[simulation]\nt_end = {T_END}\noutput_interval = {STEP}\ncoupling = "explicit"\n'
                       f'[blocks.pd]\ntype = "FMU"\npath = "{fmus["pd"]}"\ninterface = "cs"\nstep = {STEP}\n'
                       f'[blocks.robot]\ntype = "FMU"\npath = "{fmus["robot"]}"\ninterface = "cs"\nstep = {STEP}\n')
    out = tmp_path / "run.csv"
    assert main(["run", str(diagram), "--coupling", '{scheme = "implicit", iteration = "newton"}',
                 "--out", str(out), "--quiet"]) == 0
    result = Result.from_csv(out)
    implicit = cosim.load(diagram).simulate(coupling={"scheme": "implicit", "iteration": "newton"})
    explicit = cosim.load(diagram).simulate()
    assert "implicit" in implicit.info["coupling"] and "implicit" not in explicit.info["coupling"]
    for j in J:
        np.testing.assert_allclose(result[f"robot.qa[{j}]"], implicit[f"robot.qa[{j}]"], rtol=0, atol=1e-9)
        assert np.max(np.abs(result[f"robot.qa[{j}]"] - explicit[f"robot.qa[{j}]"])) > 1e-6
        assert np.max(np.abs(result[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"])) < CS_TOLERANCE


def test_step_control_on_the_archive_meets_its_tolerance_on_the_grid(exported, native):
    """Both components Co-Simulation FMUs, step control from the 1 ms step: every row of the
    1 ms grid (most inside a macro step) within the tolerance's reach of the native diagram,
    and closer than the fixed step it starts from. (The grid points inside macro steps were
    filled with the final values before: 0.1 rad off.)"""
    coupling = {"scheme": "explicit", "order": "gauss-seidel", "extrapolation": "linear"}
    tol = {"rtol": 1e-4, "atol": 1e-6, "output_interval": STEP}
    fixed = cosim.load(exported).simulate(coupling=coupling, **tol)
    controlled = cosim.load(exported).simulate(coupling=coupling | {"step_control": True}, **tol)
    assert len(controlled.time) == len(native.time) and controlled.info["macro_steps"] != fixed.info["macro_steps"]
    for j in J:
        err = np.max(np.abs(controlled[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"]))
        assert err < 1e-3 and err <= np.max(np.abs(fixed[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"]))
