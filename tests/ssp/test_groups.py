"""The seed's Figure 30 loop (diagrams/joint_step_ff.toml, the first 0.5 s) exported with the
planner, reference generator and controller as one composed FMU 'ctrl' beside the robot and
the forward kinematics: as Model Exchange in cosim it is the native diagram (1e-5 rad); as
co-simulation at 1 ms in cosim, fmpy.ssp and libcosim it stays within 0.05 rad of it during
the step transient (measured 0.021, 0.006, 0.033 rad on the three joints: the saturated torque
reaches the plant one step late; 0.0031 rad at 0.1 ms) and ends where it does; `cosim run
--coupling` puts the Co-Simulation master on it: within 1e-2 rad (explicit Gauss-Seidel with
linear extrapolation 3.8e-3, 4.4e-3, 8.0e-3 rad; implicit 3.8e-3, 4.5e-3, 8.7e-3 rad), and
within 1e-3 rad with the controller's outputs at the nodes (outputs = "nodes")."""
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

import cosim
from cosim.cli import main
from cosim.result import Result
from cosim.ssp.exporter import export_ssp
from cosim.ssp.model import schema

DIAGRAM = Path(__file__).resolve().parents[2] / "diagrams" / "joint_step_ff.toml"
T_END = 0.5
J = (1, 2, 3)
CS_TOLERANCE = 0.05
MASTER_TOLERANCE = 1e-2     # rad, the master at 1 ms (the hold: 0.033)


@pytest.fixture(scope="module")
def archive(fmus, tmp_path_factory):      # fmus: needs gcc, as the export does
    diagram = cosim.load(DIAGRAM)
    diagram.settings.t_end = T_END
    return str(export_ssp(diagram, tmp_path_factory.mktemp("ssp_groups") / "ff.ssp",
                          {"ctrl": ["planner", "refgen", "controller"]}))


@pytest.fixture(scope="module")
def native():
    return cosim.load(DIAGRAM).simulate(t_end=T_END, rtol=1e-6, atol=1e-8, output_interval=1e-3)


def test_groups_become_components_of_a_valid_archive(archive):
    with zipfile.ZipFile(archive) as z:
        assert schema("SystemStructureDescription.xsd").validate(etree.fromstring(z.read("SystemStructure.ssd")))
        assert {n for n in z.namelist() if n.endswith(".fmu")} == {"resources/ctrl.fmu", "resources/robot.fmu",
                                                                  "resources/fk.fmu"}
    ctrl = cosim.load(archive).blocks["ctrl"]
    assert [p.name for p in ctrl.inputs] == ["controller.qm"] and ctrl.input("controller.qm").unit == "rad"


def test_model_exchange_run_is_the_native_diagram(archive, native):
    me = {f"{c}.interface": "me" for c in ("ctrl", "robot", "fk")}
    result = cosim.load(archive, me).simulate(rtol=1e-6, atol=1e-8, output_interval=1e-3)
    for j in J:
        assert np.max(np.abs(result[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"])) < 1e-5


def test_three_co_simulation_masters_near_the_native_diagram(archive, native):
    from fmpy.ssp.simulation import simulate_ssp
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    ours = cosim.load(archive).simulate()
    rows = simulate_ssp(archive, stop_time=T_END, step_size=1e-3)       # row t: values at t + 1 ms
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(archive)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    robot = execution.slave_index_from_instance_name("robot")
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(robot)}
    theirs = []
    for k in range(1, 11):
        assert execution.simulate_until(target_time=k * 50_000_000)
        theirs.append(observer.last_real_values(robot, [refs[f"qa[{j}]"] for j in J]))
    theirs = np.array(theirs)
    for j in J:
        reference = native[f"robot.qa[{j}]"]
        assert np.max(np.abs(ours[f"robot.qa[{j}]"] - reference)) < CS_TOLERANCE
        assert np.max(np.abs(rows[f"robot.qa[{j}]"] - reference[1:])) < CS_TOLERANCE
        assert np.max(np.abs(theirs[:, j - 1] - reference[50::50])) < CS_TOLERANCE
        assert abs(theirs[-1, j - 1] - ours[f"robot.qa[{j}]"][-1]) < 1e-3


@pytest.mark.parametrize("coupling", ['{scheme = "explicit", order = "gauss-seidel", extrapolation = "linear"}',
                                      '{scheme = "implicit", iteration = "newton"}'], ids=["explicit", "implicit"])
def test_cosim_run_couples_the_archive_with_the_master(archive, native, tmp_path, coupling):
    out = tmp_path / "run.csv"
    assert main(["run", archive, "--coupling", coupling, "--out", str(out), "--rtol", "1e-6", "--atol", "1e-8",
                 "--output-interval", "1e-3", "--quiet"]) == 0
    result = Result.from_csv(out)
    np.testing.assert_allclose(result.time, native.time, rtol=0, atol=1e-12)
    for j in J:
        assert np.max(np.abs(result[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"])) < MASTER_TOLERANCE


@pytest.mark.parametrize("coupling", [{"scheme": "explicit", "order": "gauss-seidel", "extrapolation": "linear"},
                                      {"scheme": "implicit", "iteration": "newton"}], ids=["explicit", "implicit"])
def test_the_controllers_outputs_at_the_nodes_bring_the_archive_within_1e3_rad(archive, native, coupling):
    """The controller's torque (direct feedthrough, saturated, its reference ramping within the
    first millisecond) reaches the robot as a line between the step's ends: 3.7e-3, 4.4e-3,
    8.0e-3 rad.  Stepped node to node (outputs = "nodes") it reaches it as it is there:
    measured explicit 1.5e-4, 5.3e-4, 5.9e-4 rad; implicit 1.5e-4, 5.2e-4, 1.3e-4 rad."""
    errors = {}
    for outputs in ("ends", "nodes") if coupling["scheme"] == "explicit" else ("nodes",):
        result = cosim.load(archive).simulate(rtol=1e-6, atol=1e-8, output_interval=1e-3,
                                              coupling=coupling | {"outputs": outputs})
        errors[outputs] = [np.max(np.abs(result[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"])) for j in J]
    assert max(errors.get("ends", [1.0])) > 3e-3
    assert max(errors["nodes"]) < 1e-3


def test_the_master_couples_co_simulation_fmus_with_a_model_exchange_one(archive, native):
    result = cosim.load(archive, {"ctrl.interface": "me"}).simulate(
        t_end=0.1, rtol=1e-4, atol=1e-8, output_interval=1e-3,
        coupling={"scheme": "explicit", "order": "gauss-seidel", "extrapolation": "linear", "step_control": True})
    for j in J:       # the controller integrated with the native part (measured 1.7e-5 rad on joint 1)
        assert np.max(np.abs(result[f"robot.qa[{j}]"] - native[f"robot.qa[{j}]"][:101])) < 1e-4
