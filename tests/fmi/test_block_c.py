"""Every shipped block's C fragment (blocks/c, blocks/robot/c) against its Python block, block by
block: the fragments compiled once into a shared library, called through ctypes with the
same time, states, discrete states and inputs; outputs, derivatives, event indicators,
event actions and sample updates agree within 1e-12 relative."""
import ctypes
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

import cosim
import cosim_blocks
import cosim_blocks.robot
from cosim.fmi.export import model_h
from cosim_blocks.continuous import PID, Derivative, Integrator, StateSpace, TransferFunction
from cosim_blocks.discrete import DiscretePID, UnitDelay, ZeroOrderHold
from cosim_blocks.equations import Equations
from cosim_blocks.logic import Compare, DataTypeConversion, Logic
from cosim_blocks.math import Demux, Gain, Mux, Product, Saturation, Sum
from cosim_blocks.robot.controller import JointController
from cosim_blocks.robot.kinematics import ForwardKinematics
from cosim_blocks.robot.planner import TrajectoryPlanner
from cosim_blocks.robot.plant import FlexibleRobot
from cosim_blocks.robot.refgen import ReferenceGenerator
from cosim_blocks.sources import Constant, FromTable, Ramp, Sine, Step

from ..equations.test_blocks import ROOT, VECTOR, inertia_block, pendulum

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
RTOL, ATOL = 1e-12, 1e-13
TIMES = (0.0, 0.3, 0.7, 1.6)

CASES = {
    "Constant": lambda: Constant("c", value=[1.5, -2.0]),
    "Step": lambda: Step("s", step_time=0.5, initial=[0.0, 1.0], final=[2.0, -3.0]),
    "Constant-int": lambda: Constant("c", value=[3, -2], dtype="int"),
    "Constant-bool": lambda: Constant("c", value=True, dtype="bool"),
    "Step-uint8": lambda: Step("s", step_time=0.5, initial=[0, 7], final=[255, 3], dtype="uint8"),
    "Step-bool": lambda: Step("s", step_time=0.5, initial=False, final=True, dtype="bool"),
    "Step-float32": lambda: Step("s", step_time=0.5, initial=0.3, final=0.1, dtype="float32"),
    **{f"DataTypeConversion-int16-{r}": (lambda r=r: DataTypeConversion("c", dtype="int16", rounding=r, size=8))
       for r in ("round", "floor", "ceil", "fix", "nearest_even")},
    **{f"DataTypeConversion-{t}": (lambda t=t: DataTypeConversion("c", dtype=t, input_dtype="float64", size=8))
       for t in ("int", "int8", "uint8", "uint16", "uint32", "int64", "uint64", "bool", "float32", "float64")},
    "DataTypeConversion-int-to-float": lambda: DataTypeConversion("c", dtype="float64", input_dtype="int", size=8),
    **{f"Compare-{name}": (lambda op=op: Compare("c", op=op, size=8)) for name, op in
       (("lt", "<"), ("le", "<="), ("eq", "=="), ("ne", "!="), ("ge", ">="), ("gt", ">"))},
    **{f"Compare-threshold-{name}": (lambda op=op: Compare("c", op=op, threshold=[0.5, 1.0, -1.0, 0.0] * 2, size=8))
       for name, op in (("lt", "<"), ("eq", "=="), ("ge", ">="))},
    **{f"Logic-{op}": (lambda op=op: Logic("l", op=op, n=3, size=8)) for op in ("and", "or", "xor")},
    "Logic-not": lambda: Logic("l", op="not", size=8),
    "Ramp": lambda: Ramp("r", slope=[2.0, -1.0], start_time=0.2, initial=0.5),
    "Sine": lambda: Sine("s", amplitude=[1.0, 2.0], frequency=[0.7, 3.0], phase=[0.1, 1.0], bias=[0.0, -1.0]),
    "FromTable-linear": lambda: FromTable("f", time=[0.0, 0.5, 1.0, 1.5], values=[[0, 1], [1, 3], [4, 2], [2, 2]]),
    "FromTable-hold": lambda: FromTable("f", time=[0.0, 0.5, 1.0], values=[1.0, 2.0, -1.0], interpolation="hold"),
    "FromTable-cubic": lambda: FromTable("f", time=[0.0, 0.4, 1.0, 1.5, 2.0], values=[0.0, 1.0, 0.5, 2.0, 1.0],
                                         interpolation="cubic"),
    "FromCSV": lambda: _from_csv(),
    "Gain-scalar": lambda: Gain("g", k=2.5, n=3),
    "Gain-vector": lambda: Gain("g", k=[1.0, -2.0, 0.5]),
    "Gain-matrix": lambda: Gain("g", k=[[1.0, 2.0, 3.0], [-1.0, 0.5, 4.0]]),
    "Sum": lambda: Sum("s", signs="+-+", n=2),
    "Product": lambda: Product("p", ops="*/*", n=2),
    "Saturation": lambda: Saturation("s", lower=[-1.0, -0.2], upper=[0.5, 2.0], n=2),
    "Mux": lambda: Mux("m", sizes=[2, 1, 3]),
    "Demux": lambda: Demux("d", sizes=[1, 3]),
    "Integrator": lambda: Integrator("i", x0=[0.1, -0.2], lower=[-0.5, -1.0], upper=[0.5, 0.0]),
    "StateSpace": lambda: StateSpace("ss", A=[[0.0, 1.0], [-2.0, -0.5]], B=[[0.0, 1.0], [1.0, 0.0]],
                                     C=[[1.0, 0.0], [0.5, 2.0]], D=[[0.0, 0.1], [0.0, 0.0]], x0=[0.3, -0.1]),
    "TransferFunction": lambda: TransferFunction("tf", num=[2.0, 1.0, 3.0], den=[1.5, 2.0, 4.0, 1.0]),
    "Derivative": lambda: Derivative("d", a=0.05, n=2, x0=[0.2, -0.1]),
    "PID-clamping": lambda: PID("p", kp=[2.0, 1.0], ki=[3.0, 0.5], kd=[0.1, 0.2], lower=-1.0, upper=1.0, n=2),
    "PID-backcalc": lambda: PID("p", kp=2.0, ki=4.0, kd=0.3, lower=-0.5, upper=0.5, anti_windup="backcalc",
                                kb=2.0, n=2, e0=0.3),
    "PID-none": lambda: PID("p", kp=1.0, ki=2.0, kd=0.5, N=50.0, anti_windup="none"),
    "ZeroOrderHold": lambda: ZeroOrderHold("z", period=0.1, n=2),
    "UnitDelay": lambda: UnitDelay("u", period=0.1, x0=[1.0, 2.0]),
    "DiscretePID": lambda: DiscretePID("p", kp=[40.0, 2.0], ki=[20.0, 1.0], kd=[8.0, 0.5], lower=-10.0,
                                       upper=[10.0, 0.3], n=2, period=0.01),
    "ReferenceGenerator": lambda: ReferenceGenerator("rg", alpha=0.02, qa_ref0=[0.1, 0.4, -0.3],
                                                     scales={"m2": 1.2}),
    "JointController-clamping": lambda: JointController("c", P=[1.0, 2.0, 3.0], I=[0.5, 1.0, 2.0], D=0.1,
                                                        feed_forward=True, torque_limit=2.0),
    "JointController-backcalc": lambda: JointController("c", I=1.0, feed_forward=True, anti_windup="backcalc",
                                                        torque_limit=1.0, overrides={"L2": 0.3}),
    "JointController-none": lambda: JointController("c", I=1.0, anti_windup="none"),
    "JointController-derivative-weight": lambda: JointController("c", P=2.0, I=1.0, D=[0.1, 0.2, 0.05],
                                                                 derivative_weight=0.25, qa_ref0=[0.3, 1.1, -0.6],
                                                                 feed_forward=True, scales={"m3": 1.2}),
    "JointController-model-feed-forward": lambda: JointController("c", P=[1.0, 2.0, 3.0], I=1.0, D=0.1,
                                                                  feed_forward=True, feed_forward_terms="model",
                                                                  torque_limit=3.0, scales={"m2": 0.8}),
    "ForwardKinematics": lambda: ForwardKinematics("fk", lengths=[0.2, 0.3, 0.1]),
    "OperatorReference": lambda: _operator_with_a_plan(),
    "TrajectoryPlanner-joint": lambda: TrajectoryPlanner("tp", mode="joint", q_target=[0.5, 0.8, -0.4], N=50),
    "TrajectoryPlanner-line": lambda: TrajectoryPlanner("tp", N=40, interpolation="linear"),
    "FlexibleRobot-seed": lambda: FlexibleRobot("robot", qa0=[0.1, 0.5, -0.2]),
    "FlexibleRobot-consistent": lambda: FlexibleRobot("robot", motor_form="consistent", friction="viscous",
                                                      scales={"K2": 0.5}),
    "FlexibleRobot-coulomb": lambda: FlexibleRobot("robot", friction="coulomb"),
    "Equations-pendulum": lambda: pendulum(),
    "Equations-vector": lambda: Equations("v", **VECTOR),
    "Equations-implicit": lambda: inertia_block(),
    "Equations-ball": lambda: _example_block("bouncing_ball", "ball"),
    "Equations-sampled": lambda: _example_block("msd_discrete_equations", "pid"),
}


def _from_csv():
    """A FromCSV block of a file with a step at 0.5 s and a held integer column."""
    from cosim_blocks.files import FromCSV
    with tempfile.TemporaryDirectory(prefix="cosim_csv_") as folder:     # read when the block is made
        path = Path(folder) / "in.csv"
        path.write_text("time,u[1],u[2],k\n0,0,1,1\n0.5,1,3,2\n0.5,2,3,2\n1.0,-1,2,5\n")
        return FromCSV("f", file=str(path), dtypes={"k": "int"})


def _example_block(example, name):
    return cosim.load(os.path.join(ROOT, "diagrams", "examples", example + ".toml")).blocks[name]


def _sources():
    """Every C fragment of the block library, by file name."""
    files = {}
    for case in CASES.values():
        for name, text in case().c_code().sources:
            files[name] = text
    return files


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """The fragments of every block compiled into one shared library, loaded with ctypes."""
    out = tmp_path_factory.mktemp("fragments")
    files = _sources()
    files["model.h"] = model_h(FlexibleRobot("robot").c_model())
    for name, text in files.items():
        (out / name).write_text(text)
    lib = out / "fragments.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-std=c99", "-I", str(out),
                    *[str(out / n) for n in files if n.endswith(".c")], "-o", str(lib), "-lm"],
                   check=True, capture_output=True, text=True)
    return ctypes.CDLL(str(lib))


def _arr(values, ctype=ctypes.c_double):
    values = list(values) or [0]
    return (ctype * len(values))(*values)


class Fragment:
    """The C functions of one block's fragment, called like the Python block's methods."""

    def __init__(self, lib, block, modes=()):
        self.lib, self.block, self.code = lib, block, block.c_code()
        self.n = _arr(self.code.dims, ctypes.c_int)
        self.p = _arr([v for r in self.code.real_parameters for v in r.values])
        self.ip = _arr([q.value for q in self.code.integer_parameters] + list(modes), ctypes.c_int)

    def _fn(self, name, restype=None):
        fn = getattr(self.lib, f"{self.code.prefix}_{name}")
        fn.restype = restype
        return fn

    def call(self, name, size, t, x, d, u):
        out, xa, da = _arr(np.zeros(size)), _arr(x), _arr(d)
        self._fn(name)(self.n, self.p, self.ip, ctypes.c_double(t), xa, da, _arr(u), out)
        return np.array(out[:size])

    def initial(self, nx, nd):
        x0, d0 = _arr(np.zeros(nx)), _arr(np.zeros(nd))
        self._fn("initial")(self.n, self.p, self.ip, x0, d0)
        return np.array(x0[:nx]), np.array(d0[:nd])

    def event(self, t, x, d, u):
        xa, da = _arr(x), _arr(d)
        flags = self._fn("event", ctypes.c_int)(self.n, self.p, self.ip, ctypes.c_double(t), xa, da, _arr(u))
        return flags, np.array(xa[:len(x)]), np.array(da[:len(d)])

    def update(self, t, x, d, u):
        da = _arr(d)
        self._fn("update")(self.n, self.p, self.ip, ctypes.c_double(t), _arr(x), da, _arr(u))
        return np.array(da[:len(d)])

    def next_event(self, t):
        return self._fn("next_event", ctypes.c_double)(self.n, self.p, self.ip, ctypes.c_double(t))


def _inputs(block, rng):
    if isinstance(block, (JointController, ReferenceGenerator, ForwardKinematics)):
        return [rng.uniform(-1.0, 1.0, p.size) for p in block.inputs]
    if isinstance(block, FlexibleRobot):
        return [rng.uniform(-3.0, 3.0, 3)]
    if isinstance(block, (DataTypeConversion, Compare, Logic)):   # halves, zeros, ties, beyond the ranges
        values = (-2.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.5, 0.1, 300.0, -4e4, 7e4, 5e9, -1e19, 1e20)
        return [rng.choice(values, p.size) for p in block.inputs]
    return [rng.uniform(-2.0, 2.0, p.size) + (3.0 if isinstance(block, Product) else 0.0) for p in block.inputs]


def _state(block, rng):
    x = block.x0 + rng.uniform(-0.3, 0.3, block.n_states)
    if isinstance(block, FlexibleRobot):
        x[9:] = rng.uniform(0.2, 1.0, 3) * rng.choice([-1.0, 1.0], 3)   # slipping motors: nonzero speeds
    return x


def _discrete(block, rng):
    d = block.d0.copy()
    if isinstance(block, DiscretePID):
        d = rng.uniform(-1.0, 1.0, d.size)
        d[-1] = 1.0          # started: the filtered derivative is in use
    if isinstance(block, FlexibleRobot):
        d = np.zeros(3)      # Python's Coulomb mode: slipping
    return d


def _operator_with_a_plan():
    """The console's set-point block holding a joint move planned from q0."""
    from cosim_blocks.robot.console.reference import OperatorReference
    from cosim_blocks.robot.trajectory import joint_move
    block = OperatorReference("op", q0=[0.1, 0.9, -1.2], capacity=60)
    plan = joint_move(block.q0, [0.4, 1.1, -1.0], n=50)
    block._kernel.params[:] = block.plan_params(plan.time + 0.2, plan.q, plan.p)
    return block


ROBOT_STICK_SPEED = 1e-6     # rad/s, fmus/robot/robot_model.c's STICK_SPEED


def _modes(block, x):
    """The C plant's slip modes for the Python block's slipping motors (speed signs)."""
    if isinstance(block, FlexibleRobot):
        return [int(np.sign(v)) for v in block.p_robot[3:6] * x[9:12]]
    return []


@pytest.mark.parametrize("case", sorted(CASES))
def test_fragment_matches_the_python_block(library, case):
    rng = np.random.default_rng(abs(hash(case)) % 2**32)
    block = CASES[case]()
    code = block.c_code()
    assert len(code.state_names) == block.n_states
    ny = sum(p.size for p in block.outputs)
    for t in TIMES:
        x, d, u = _state(block, rng), _discrete(block, rng), _inputs(block, rng)
        frag = Fragment(library, block, _modes(block, x))
        y = np.concatenate(block.output(t, x, d, u))
        np.testing.assert_allclose(frag.call("outputs", ny, t, x, d, np.concatenate(u or [[]])), y,
                                   rtol=RTOL, atol=ATOL, err_msg=f"{case} outputs at t={t}")
        flat_u = np.concatenate(u) if u else np.zeros(0)
        if block.n_states:
            np.testing.assert_allclose(frag.call("derivatives", block.n_states, t, x, d, flat_u),
                                       block.derivative(t, x, d, u), rtol=RTOL, atol=ATOL,
                                       err_msg=f"{case} derivatives at t={t}")
        if block.n_zero_crossings:
            z = frag.call("zero_crossings", code.n_zero_crossings, t, x, d, flat_u)
            if isinstance(block, FlexibleRobot):   # the C model's slipping motors: slip qmd + STICK_SPEED
                slip = np.array(_modes(block, x), dtype=float)
                np.testing.assert_allclose(z, slip * x[9:12] + ROBOT_STICK_SPEED, rtol=RTOL)
            else:
                np.testing.assert_allclose(z, block.zero_crossings(t, x, d, u), rtol=RTOL, atol=ATOL)
        if "update" in code.functions:
            np.testing.assert_allclose(frag.update(t, x, d, flat_u), block.update(t, x, d.copy(), u),
                                       rtol=RTOL, atol=ATOL, err_msg=f"{case} update at t={t}")
        if "next_event" in code.functions:
            assert frag.next_event(t) == block.next_time_event(t)


@pytest.mark.parametrize("case", sorted(c for c in CASES if CASES[c]().n_states or CASES[c]().d0.size))
def test_fragment_start_values_match(library, case):
    block = CASES[case]()
    code = block.c_code()
    if "initial" not in code.functions:
        assert not np.any(block.x0) and not np.any(block.d0)
        return
    x0, d0 = Fragment(library, block).initial(block.n_states, code.n_discrete)
    np.testing.assert_allclose(x0, block.x0, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(d0, block.d0[:code.n_discrete], rtol=RTOL, atol=ATOL)


def test_typed_sources_values_are_fixed_fmu_parameters():
    """A tuned value could leave an integer or bool dtype's whole numbers: fixed; floats stay tunable."""
    assert not any(q.tunable for q in CASES["Step-uint8"]().c_code().real_parameters)
    assert not CASES["Constant-bool"]().c_code().real_parameters[0].tunable
    assert CASES["Constant"]().c_code().real_parameters[0].tunable
    assert [q.tunable for q in CASES["Step-float32"]().c_code().real_parameters] == [False, True, True]


def test_integrator_event_clips_into_the_limits_as_on_event(library):
    block = CASES["Integrator"]()
    x, d, u = np.array([0.7, -1.3]), np.zeros(0), [np.array([1.0, -1.0])]
    flags, x_new, _ = Fragment(library, block).event(0.0, x, d, u[0])
    assert flags == 2
    np.testing.assert_array_equal(x_new, block.on_event(0.0, x, d, u)[0])


def test_equations_when_clause_resets_as_on_event(library):
    block = CASES["Equations-ball"]()
    x, d = np.array([-1e-9, -3.1]), np.zeros(1)
    fragment = Fragment(library, block, modes=[0])
    flags, x_new, _ = fragment.event(0.45, x, d, np.zeros(0))
    assert flags == 3 and list(fragment.ip[:1]) == [1]          # x changed, the clause's mode set
    np.testing.assert_array_equal(x_new, block.on_event(0.45, x, d, [])[0])


def test_every_library_block_but_function_has_c_code():
    """Every built-in block type gives C code, except Function (Python code), FMU and HIL."""
    from cosim import registry
    without = {name for name, cls in registry.available().items() if not hasattr(cls, "c_code")}
    assert without <= {"Function", "FMU", "HIL"}, without
    tested = {type(case()).__name__ for case in CASES.values()}
    assert set(registry.available()) - without <= tested
