"""The robot plant exported as a native FMU: validated by fmpy, simulated by fmpy (Model
Exchange with CVode, Co-Simulation at 1 ms) and by libcosim, compared with scipy on the
numba plant of blocks/robot/dynamics.py; Coulomb friction (6.1) with stick/slip events
against an event-driven scipy solution of the same rule (fmus/robot/robot_model.c)."""
import ctypes
import shutil
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim_blocks.robot import dynamics as dy
from cosim_blocks.robot.parameters import PARAM_INDEX, PARAM_NAMES, load_parameters
from cosim.errors import ParameterError
from cosim.fmi.export import export_fmu
from cosim_blocks.robot.plant import FlexibleRobot
from cosim_blocks.sources import Constant
from cosim.diagram import Diagram
from cosim_fmus.robot.robot_cmodel import robot_c_model, robot_c_model_from

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
PARAMETERS = load_parameters()
TAU = (0.05, 0.3, -0.05)   # constant motor torques (N.m)
QA0 = (0.2, 0.5, -0.3)     # start angles of the exported FMU (rad)
# (motor_form, friction_model, start values beyond tau): the FMU's defaults, and other switches,
# another start position and link 2 25 % heavier, all set as start values
CASES = {
    "defaults": (0, 0, {}),
    "changed": (1, 2, {"motor_form": 1, "friction_model": 2, "qa0[1]": -0.4, "qa0[2]": 0.9, "qa0[3]": 0.6,
                       "m2": 1.25 * PARAMETERS["m2"]}),
}
STATES = [f"{s}[{j}]" for s in ("qa", "qad", "qm", "qmd") for j in (1, 2, 3)]


@pytest.fixture(scope="module")
def robot_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("robot_fmus")
    model = robot_c_model_from(PARAMETERS, qa0=QA0)
    with ThreadPoolExecutor(2) as pool:
        paths = pool.map(lambda fmi: str(export_fmu(model, out / f"robot{fmi}.fmu", fmi, "both")), (2, 3))
        return dict(zip((2, 3), paths))


@pytest.fixture(scope="module")
def coulomb_fmus(tmp_path_factory):
    """The plant exported with Coulomb friction: three event indicators."""
    out = tmp_path_factory.mktemp("coulomb_fmus")
    model = robot_c_model_from(PARAMETERS, qa0=QA0, friction_model="coulomb")
    with ThreadPoolExecutor(2) as pool:
        paths = pool.map(lambda fmi: str(export_fmu(model, out / f"robot{fmi}.fmu", fmi, "both")), (2, 3))
        return dict(zip((2, 3), paths))


@lru_cache(maxsize=None)
def reference(case):
    """scipy (Radau, analytic Jacobian) on the numba plant over 1 s: (t, x(t)) on a 1 ms grid."""
    motor_form, friction_model, start = CASES[case]
    p = PARAMETERS.with_changes(overrides={k: v for k, v in start.items() if k in PARAMETERS.values}).vector
    qa0 = np.array([start.get(f"qa0[{j}]", QA0[j - 1]) for j in (1, 2, 3)])
    tau, stick = np.array(TAU), np.zeros(3)
    x0 = np.empty(12)
    dy.equilibrium(qa0, p, x0)

    def rhs(t, x):
        dx = np.empty(12)
        dy.plant_derivatives(x, tau, p, motor_form, friction_model, stick, dx)
        return dx

    def jac(t, x):
        J = np.empty((12, 12))
        dy.plant_jacobian(x, tau, p, motor_form, friction_model, stick, J)
        return J

    t = np.linspace(0.0, 1.0, 1001)
    sol = solve_ivp(rhs, (0.0, 1.0), x0, method="Radau", jac=jac, t_eval=t, rtol=1e-10, atol=1e-12)
    assert sol.success
    return t, sol.y


TAU_COULOMB = (0.2, -0.3, 0.05)   # N.m: motors 1 and 2 slip at once, motor 3 sticks and slips
STICK_SPEED = 1e-6                # rad/s, as in robot_model.c


@lru_cache(maxsize=None)
def coulomb_reference():
    """scipy (LSODA with events) on the numba plant with Coulomb friction, stick/slip per motor:
    slip[j] = 0 stuck, +1/-1 slipping forward/backward with the Coulomb term a_j slip[j]."""
    p = PARAMETERS.vector
    tau = np.array(TAU_COULOMB)
    a = p[PARAM_INDEX["a1"]:PARAM_INDEX["a1"] + 3]
    n = p[PARAM_INDEX["n1"]:PARAM_INDEX["n1"] + 3]
    gain = n * n / p[PARAM_INDEX["Imzz1"]:PARAM_INDEX["Imzz1"] + 3]   # seed motor form
    torque = np.empty(3)

    def hold(x):
        dy.stick_torque(x, tau, p, dy.FRICTION_COULOMB, torque)
        return torque.copy()

    def update(x, slip, started=()):
        """The event rule; `started`: motors whose torque has just crossed a_j."""
        for _ in range(20):
            T, changed = hold(x), False
            for j in range(3):
                held = abs(T[j]) <= a[j] and j not in started
                if slip[j] == 0 and not held:
                    slip[j], changed = int(np.sign(T[j])), True
                elif slip[j] != 0 and x[9 + j] * slip[j] <= STICK_SPEED:
                    after = 0 if held else int(np.sign(T[j]))
                    changed |= after != slip[j]
                    slip[j] = after
                    if held:
                        x[9 + j] = 0.0
            if not changed:
                return

    def rhs(t, x, slip):
        dx = np.empty(12)
        dy.plant_derivatives(x, tau, p, dy.MOTOR_SEED, dy.FRICTION_COULOMB, (slip == 0).astype(float), dx)
        v = n * x[9:12]
        plant = np.where(v != 0.0, a * np.sign(v), np.clip(hold(x), -a, a))   # the plant's Coulomb term
        dx[9:12] += np.where(slip != 0, gain * (plant - a * slip), 0.0)
        return dx

    def jac(t, x, slip):
        J = np.empty((12, 12))
        dy.plant_jacobian(x, tau, p, dy.MOTOR_SEED, dy.FRICTION_COULOMB, (slip == 0).astype(float), J)
        return J

    def events(slip):
        out = []
        for j in range(3):
            if slip[j] == 0:
                event = lambda t, x, *_, j=j: abs(hold(x)[j]) - a[j]
                event.direction = 1.0
            else:
                event = lambda t, x, *_, j=j: x[9 + j]
                event.direction = -float(slip[j])
            event.terminal = True
            out.append(event)
        return out

    x = np.empty(12)
    dy.equilibrium(np.array(QA0), p, x)
    slip = np.zeros(3, dtype=int)
    update(x, slip)
    grid, t, pieces, history = np.linspace(0.0, 1.0, 1001), 0.0, [], []
    while len(grid):
        before = slip.copy()
        sol = solve_ivp(rhs, (t, 1.0), x, method="LSODA", args=(before,), events=events(before), jac=jac,
                        dense_output=True, rtol=1e-9, atol=1e-11)
        inside = grid <= sol.t[-1]
        if inside.any():
            pieces.append(sol.sol(grid[inside]))
        grid = grid[~inside]
        t, x = sol.t[-1], sol.y[:, -1].copy()
        if sol.status == 1:
            update(x, slip, started=[j for j in range(3) if before[j] == 0 and sol.t_events[j].size])
            history.append(tuple(slip))
    return np.concatenate(pieces, axis=1), history


def simulate(path, kind, case=None, torques=TAU, **start_values):
    start = {f"tau[{j}]": torques[j - 1] for j in (1, 2, 3)} | (CASES[case][2] if case else {}) | start_values
    return fmpy.simulate_fmu(path, fmi_type=kind, start_values=start, stop_time=1.0, output_interval=1e-3,
                             relative_tolerance=1e-9 if kind == "ModelExchange" else None, record_events=False,
                             output=STATES + ["slip[1]", "slip[2]", "slip[3]"])


@pytest.mark.parametrize("fmi", (2, 3))
def test_robot_fmu_passes_fmpy_validation(robot_fmus, fmi):
    assert validate_fmu(robot_fmus[fmi]) == []


@pytest.mark.parametrize("fmi", (2, 3))
def test_robot_description_names_units_and_references(robot_fmus, fmi):
    md = fmpy.read_model_description(robot_fmus[fmi])
    v = {var.name: var for var in md.modelVariables}
    assert [(n, v[n].causality, v[n].unit) for n in ("tau[1]", "tau[2]", "tau[3]")] == [
        (f"tau[{j}]", "input", "N.m") for j in (1, 2, 3)]
    assert [u.variable.name for u in md.outputs] == STATES
    assert [v[s].unit for s in STATES] == ["rad"] * 3 + ["rad/s"] * 3 + ["rad"] * 3 + ["rad/s"] * 3
    assert [d.variable.name for d in md.derivatives] == [f"der({s})" for s in STATES]
    assert [d.variable.derivative.name for d in md.derivatives] == STATES
    assert [v[f"der({s})"].unit for s in STATES[3:6]] == ["rad/s2"] * 3
    for name in PARAM_NAMES:
        assert v[name].causality == "parameter" and v[name].unit == (
            None if PARAMETERS.units[name] == "1" else PARAMETERS.units[name])
        assert float(v[name].start) == PARAMETERS[name]
    assert v["K1"].unit == "N.m/rad" and v["Imzz2"].unit == "kg.m2"
    assert [float(v[f"qa0[{j}]"].start) for j in (1, 2, 3)] == list(QA0)
    assert int(v["motor_form"].start) == 0 and int(v["friction_model"].start) == 0
    # value references: tau, then outputs, parameters in declared order
    vrs = [v[n].valueReference for n in ["tau[1]", "tau[2]", "tau[3]", *PARAM_NAMES, "qa0[1]"]]
    assert vrs == sorted(vrs) and len(set(vrs)) == len(vrs)
    assert md.numberOfContinuousStates == 12 and md.numberOfEventIndicators == 0
    assert [(v[f"slip[{j}]"].type, v[f"slip[{j}]"].variability) for j in (1, 2, 3)] == [
        ("Integer" if fmi == 2 else "Int32", "discrete")] * 3
    assert float(md.defaultExperiment.stepSize) == 1e-3


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("fmi", (2, 3))
def test_model_exchange_matches_scipy_within_1e_4_rad(robot_fmus, fmi, case):
    result = simulate(robot_fmus[fmi], "ModelExchange", case)
    t, x = reference(case)
    np.testing.assert_allclose(result["time"], t, atol=1e-12)
    for i, name in enumerate(STATES[:3] + STATES[6:9]):
        row = i if i < 3 else i + 3
        assert np.max(np.abs(result[name] - x[row])) < 1e-4, name


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("fmi", (2, 3))
def test_co_simulation_at_1_ms_matches_scipy_within_1e_3_rad(robot_fmus, fmi, case):
    result = simulate(robot_fmus[fmi], "CoSimulation", case)
    t, x = reference(case)
    np.testing.assert_allclose(result["time"], t, atol=1e-12)
    for j in range(3):
        assert np.max(np.abs(result[f"qa[{j + 1}]"] - x[j])) < 1e-3
        assert np.max(np.abs(result[f"qm[{j + 1}]"] - x[6 + j])) < 1e-3


def test_libcosim_runs_the_co_simulation_fmu_like_fmpy(robot_fmus):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    path = robot_fmus[2]
    vr = {var.name: var.valueReference for var in fmpy.read_model_description(path).modelVariables}
    execution = CosimExecution.from_step_size(step_size=1_000_000)   # 1 ms in ns
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slave = execution.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="robot"))
    for j in (1, 2, 3):
        assert execution.real_initial_value(slave, vr[f"tau[{j}]"], TAU[j - 1])
    ours = simulate(path, "CoSimulation", "defaults")
    for t_ms in (250, 500, 1000):
        assert execution.simulate_until(target_time=t_ms * 1_000_000)
        values = observer.last_real_values(slave, [vr[s] for s in ("qa[1]", "qa[2]", "qa[3]", "qm[2]")])
        row = ours[t_ms]
        assert row["time"] == pytest.approx(t_ms / 1000)
        np.testing.assert_allclose(values, [row["qa[1]"], row["qa[2]"], row["qa[3]"], row["qm[2]"]],
                                   rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind, tolerance", [("ModelExchange", 1e-4), ("CoSimulation", 1e-3)])
@pytest.mark.parametrize("fmi", (2, 3))
def test_coulomb_stick_slip_matches_scipy_with_events(coulomb_fmus, fmi, kind, tolerance):
    result = simulate(coulomb_fmus[fmi], kind, torques=TAU_COULOMB, friction_model=1)
    x, history = coulomb_reference()
    assert len(history) >= 5   # the motors stick and slip several times
    for j in range(3):
        assert np.max(np.abs(result[f"qa[{j + 1}]"] - x[j])) < tolerance
        assert np.max(np.abs(result[f"qm[{j + 1}]"] - x[6 + j])) < tolerance
    assert tuple(int(result[f"slip[{j}]"][-1]) for j in (1, 2, 3)) == history[-1]
    stuck = result["slip[2]"] == 0
    assert stuck.any() and np.all(result["qmd[2]"][stuck] == 0.0)


@pytest.mark.parametrize("fmi", (2, 3))
def test_events_are_logged_through_the_callback_when_logging_is_on(coulomb_fmus, fmi):
    messages = []
    logger = ((lambda env, name, status, category, message: messages.append((category, message))) if fmi == 2
              else (lambda env, status, category, message: messages.append((category, message))))
    fmpy.simulate_fmu(coulomb_fmus[fmi], fmi_type="CoSimulation", stop_time=0.01, debug_logging=True, logger=logger,
                      start_values={"friction_model": 1} | {f"tau[{j}]": TAU_COULOMB[j - 1] for j in (1, 2, 3)})
    events = [m.decode() for c, m in messages if c == b"logEvents"]
    assert len(events) >= 3 and events[0].startswith("robot: event at t=")
    assert [m.decode() for c, m in messages if c == b"logInfo"] == [
        "robot: directional derivatives and the Co-Simulation integrator's Jacobian from the model's exact partials"]
    md = fmpy.read_model_description(coulomb_fmus[fmi])
    assert [c.name for c in md.logCategories] == ["logEvents", "logInfo", "logStatusWarning", "logStatusError"]


@pytest.mark.parametrize("fmi", (2, 3))
def test_an_unknown_friction_model_cannot_be_set_in_the_fmu(robot_fmus, fmi):
    messages = []
    logger = ((lambda env, name, status, category, message: messages.append(message.decode())) if fmi == 2
              else (lambda env, status, category, message: messages.append(message.decode())))
    with pytest.raises(Exception):
        fmpy.simulate_fmu(robot_fmus[fmi], start_values={"friction_model": 5}, logger=logger, stop_time=0.01)
    assert any("value 5 not allowed for integer parameter friction_model" in m for m in messages)


@pytest.mark.parametrize("fmi", (2, 3))
def test_event_indicators_are_declared_with_coulomb_friction_only(robot_fmus, coulomb_fmus, fmi):
    """A viscous export has no event indicators and refuses Coulomb friction; the Coulomb
    export has three and runs the viscous model like the viscous export when switched."""
    assert fmpy.read_model_description(coulomb_fmus[fmi]).numberOfEventIndicators == 3
    messages = []
    logger = ((lambda env, name, status, category, message: messages.append(message.decode())) if fmi == 2
              else (lambda env, status, category, message: messages.append(message.decode())))
    with pytest.raises(Exception):
        fmpy.simulate_fmu(robot_fmus[fmi], start_values={"friction_model": 1}, logger=logger, stop_time=0.01)
    assert any("value 1 not allowed for integer parameter friction_model" in m for m in messages)
    viscous = simulate(robot_fmus[fmi], "ModelExchange")
    switched = simulate(coulomb_fmus[fmi], "ModelExchange", friction_model=0)
    for name in STATES:
        np.testing.assert_allclose(switched[name], viscous[name], rtol=0, atol=1e-12)


def test_bad_robot_switches_are_refused_at_export():
    with pytest.raises(ParameterError, match="qa0 must have 3 angles"):
        robot_c_model_from(PARAMETERS, qa0=(0.0, 1.0))
    with pytest.raises(ParameterError, match="motor_form 'fast' unknown"):
        robot_c_model_from(PARAMETERS, motor_form="fast")
    assert robot_c_model_from(PARAMETERS, friction_model="coulomb").integer_parameters[1].value == 1


@pytest.mark.parametrize("params, tolerance", [
    ({"motor_form": "consistent", "friction": "viscous", "scales": {"m2": 1.25}}, 1e-4),
    # the block starts with all motors stuck and frees them only after its first solver step, which
    # delays motors 1 and 2 (2.5e-4 rad after 1 s; the FMU follows the event-driven scipy solution)
    ({"friction": "coulomb"}, 1e-3),
])
def test_the_fmu_of_a_flexible_robot_block_runs_like_the_block(params, tolerance, tmp_path):
    """The block's own parameters go into the FMU; fmpy (ME) and the engine agree."""
    robot = FlexibleRobot("robot", qa0=list(QA0), **params)
    path = str(export_fmu(robot_c_model(robot), tmp_path / "robot.fmu", 3, "me"))
    diagram = Diagram("robot under constant torques")
    diagram.add(Constant("tau", value=list(TAU_COULOMB)))
    diagram.add(robot)
    diagram.connect("tau.y", "robot.tau")
    diagram.log("robot.qa", "robot.qm")
    engine = diagram.simulate(t_end=1.0, solver="LSODA", rtol=1e-9, atol=1e-11, output_interval=1e-3)
    fmu = simulate(path, "ModelExchange", torques=TAU_COULOMB)
    np.testing.assert_allclose(fmu["time"], engine.time, atol=1e-12)
    for j in (1, 2, 3):
        assert np.max(np.abs(fmu[f"qa[{j}]"] - engine[f"robot.qa[{j}]"])) < tolerance
        assert np.max(np.abs(fmu[f"qm[{j}]"] - engine[f"robot.qm[{j}]"])) < tolerance


def test_no_event_indicator_sits_on_zero_after_an_event(coulomb_fmus, tmp_path):
    """Item 9: a CVODE-style importer (stop at a root, event iteration, go on) through the FMI
    2 API: right after every event iteration of a run through stick and slip, every event
    indicator is off zero, so that the importer does not find the same root again."""
    from fmpy.fmi2 import FMU2Model
    path = coulomb_fmus[2]
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Model(guid=md.guid, unzipDirectory=fmpy.extract(path, str(tmp_path)),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="robot")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr[f"tau[{j}]"] for j in (1, 2, 3)], list(TAU_COULOMB))
    fmu.setInteger([vr["friction_model"]], [1])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    nx, nz = md.numberOfContinuousStates, md.numberOfEventIndicators
    x, z, dx = np.zeros(nx), np.zeros(nz), np.zeros(nx)

    def event_iteration():
        while fmu.newDiscreteStates()[0]:
            pass
        fmu.enterContinuousTimeMode()
        fmu.getContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), nx)
        fmu.getEventIndicators(z.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), nz)
        return x.copy(), z.copy()

    def evaluate(t, state, out, get):
        fmu.setTime(t)
        fmu.setContinuousStates(np.ascontiguousarray(state).ctypes.data_as(ctypes.POINTER(ctypes.c_double)), nx)
        get(out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), out.size)
        return out.copy()

    state, after = event_iteration()
    t, modes, smallest = 0.0, set(), []
    for _ in range(100):
        events = [lambda s, y, k=k: evaluate(s, y, z, fmu.getEventIndicators)[k] for k in range(nz)]
        for e in events:
            e.terminal = True
        sol = solve_ivp(lambda s, y: evaluate(s, y, dx, fmu.getDerivatives), (t, 1.0), state, method="LSODA",
                        events=events, rtol=1e-9, atol=1e-11)
        t, state = sol.t[-1], sol.y[:, -1]
        if sol.status != 1 or t >= 1.0:
            break
        evaluate(t, state, z, fmu.getEventIndicators)
        fmu.enterEventMode()
        state, after = event_iteration()
        smallest.append(np.min(np.abs(after)))
        modes.add(tuple(int(v) for v in fmu.getInteger([vr[f"slip[{j}]"] for j in (1, 2, 3)])))
    fmu.terminate()
    fmu.freeInstance()
    assert len(smallest) >= 5 and any(0 in m for m in modes) and any(1 in m or -1 in m for m in modes)
    assert min(smallest) >= 1e-7, smallest
