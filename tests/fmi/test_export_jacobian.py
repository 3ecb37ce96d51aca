"""Exact partials in exported FMUs: the blocks' C Jacobians (blocks/c/*.c, the robot's from its
generated dynamics) chained by the composition (cosim/fmi/compose_jacobian.py) give
fmi2/fmi3GetDirectionalDerivative. Checked against the fused plan's Jacobian, chained from the
blocks' numba kernels (1e-10), against central differences through the FMI API (1e-6), FMI 2
and 3, Model Exchange and Co-Simulation; an FMU with a block without a C Jacobian says that it
takes differences."""
import os
import shutil

import fmpy
import numpy as np
import pytest

import cosim
from cosim.fmi.export import block_c_model, export_blocks, export_fmu
from tests.fmi.test_export_derivatives import Instance

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
JOINT = os.path.join(ROOT, "diagrams", "joint_step_ff.toml")
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

# a closed loop through every block type with a C Jacobian (no FMU inputs: the FMU's state
# Jacobian is the plan's)
LINEAR_LOOP = """
connections = ["ref.y -> err.u1", "tf.y -> err.u2", "err.y -> pid.e", "pid.y -> k.u", "k.y -> mux.u1",
               "integ.y -> mux.u2", "mux.y -> km.u", "km.y -> lim.u", "lim.y -> kv.u", "kv.y -> plant.u",
               "plant.y -> demux.u",
               "demux.y1 -> tf.u", "demux.y2 -> der.u", "der.y -> integ.u"]
log = ["plant.y", "integ.y"]

[simulation]
t_end = 1.0

[blocks.ref]
type = "Sine"
amplitude = 1.0
frequency = 0.5

[blocks.err]
type = "Sum"
signs = "+-"

[blocks.pid]
type = "PID"
kp = 2.0
ki = 0.5
kd = 0.1
lower = -4.0
upper = 4.0
anti_windup = "backcalc"

[blocks.k]
type = "Gain"
k = 3.0

[blocks.mux]
type = "Mux"
sizes = [1, 1]

[blocks.km]
type = "Gain"
k = [[1.0, 0.5], [-0.25, 2.0]]

[blocks.lim]
type = "Saturation"
n = 2
lower = -5.0
upper = 5.0

[blocks.kv]
type = "Gain"
k = [2.0, -1.5]

[blocks.plant]
type = "StateSpace"
A = [[0.0, 1.0, 0.0], [-2.0, -0.5, 0.3], [0.1, 0.0, -1.0]]
B = [[0.0, 0.0], [1.0, 0.2], [0.0, 1.0]]
C = [[1.0, 0.0, 0.5], [0.0, 1.0, 0.0]]
D = [[0.0, 0.0], [0.0, 0.0]]
x0 = [0.1, -0.2, 0.3]

[blocks.demux]
type = "Demux"
sizes = [1, 1]

[blocks.tf]
type = "TransferFunction"
num = [0.5, 1.0]
den = [1.0, 0.7, 2.0]

[blocks.der]
type = "Derivative"
a = 0.05

[blocks.integ]
type = "Integrator"
lower = -2.0
upper = 2.0
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("jacobian")
    loop = out / "linear_loop.toml"
    loop.write_text(LINEAR_LOOP)
    paths = {}
    for fmi in (2, 3):
        paths[("loop", fmi)] = str(export_blocks(cosim.load(str(loop)), None, out / f"loop{fmi}.fmu", fmi=str(fmi)))
    robot = cosim.load(JOINT).blocks["robot"]
    paths[("robot", 2)] = str(export_fmu(block_c_model(robot, "robot"), out / "robot2.fmu", 2))
    paths["loop_toml"] = str(loop)
    paths[("joint", 3)] = str(export_blocks(cosim.load(JOINT), None, out / "joint3.fmu", fmi="3"))
    return paths


def _moved(inst, amount):
    """Move the instance's states off their start (so that no partial is trivially zero): set
    them (ME) or step (CS, `amount` s); the states."""
    if inst.interface == "cs":
        inst.fmu.doStep(0.0, amount)
        return np.array(inst.get(inst.states))
    x = np.array(inst.get(inst.states))
    x = x + amount * np.sin(np.arange(x.size) + 1.0)
    inst.set_point(x, np.array(inst.get(inst.inputs)))
    return x


def _plan_order(plan, path):
    """order[i]: the plan's index of the FMU's state i (the FMU numbers them in the plan's block
    order, the plan in its own)."""
    md = fmpy.read_model_description(path)
    names = [s.variable.derivative.name for s in md.derivatives]
    slots = {e.name: list(range(e.xs.start, e.xs.stop)) for e in plan.stateful}
    return [slots[n.split(".")[0]].pop(0) for n in names]


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_composed_partials_are_the_plans_chained_kernels(fmus, fmi):
    """The loop's FMU state Jacobian equals the fused plan's (numba kernels chained) to 1e-10, ME
    and CS, and central differences through the FMI API to 1e-6."""
    plan = cosim.load(fmus["loop_toml"]).compile()
    for interface in ("me", "cs"):
        inst = Instance(fmus[("loop", fmi)], fmi, interface)
        assert not inst.inputs and len(inst.states) == plan.n_states == 9
        x = _moved(inst, 0.3)
        fmu = inst.directional()[len(inst.outputs):]
        order = _plan_order(plan, fmus[("loop", fmi)])
        xp = np.empty_like(x)
        xp[order] = x
        exact = plan.jacobian(0.3 if interface == "cs" else 0.0, xp)[np.ix_(order, order)]
        assert np.max(np.abs(fmu - exact)) < 1e-10 * max(1.0, np.max(np.abs(exact)))
        assert np.count_nonzero(exact) > 15
        if interface == "me":
            reference = inst.differences()
            full = inst.directional()
            assert np.all(np.abs(full - reference) <= 1e-6 * np.maximum(1.0, np.abs(reference)))


def test_the_whole_joint_steps_partials_are_the_plans(fmus):
    """Figure 30's loop exported whole (planner, reference generator, controller with gravity
    feed-forward, robot, kinematics): its state Jacobian is the fused plan's to 1e-10, its
    outputs' (the kinematics too) central differences to 1e-6."""
    assert fmpy.read_model_description(fmus[("joint", 3)]).description.endswith("exact partials")
    plan = cosim.load(JOINT).compile()
    inst = Instance(fmus[("joint", 3)], 3, "me")
    x = _moved(inst, 0.02)
    order = _plan_order(plan, fmus[("joint", 3)])
    xp = np.empty_like(x)
    xp[order] = x
    exact = plan.jacobian(0.0, xp)[np.ix_(order, order)]
    fmu = inst.directional()[len(inst.outputs):]
    assert np.max(np.abs(fmu - exact) / np.maximum(1.0, np.abs(exact))) < 1e-10
    reference, full = inst.differences(), inst.directional()
    assert np.all(np.abs(full - reference) <= 1e-6 * np.maximum(1.0, np.abs(reference)))


def test_the_robot_fmus_partials_are_the_kernels_to_rounding(fmus):
    """Outputs and derivatives of the robot FMU with respect to states and torques: the block's
    numba Jacobian kernel to 1e-10 (both from the same generated partials), away from rest."""
    block = cosim.load(JOINT).blocks["robot"]
    kernel = block.kernel()
    for interface in ("me", "cs"):
        inst = Instance(fmus[("robot", 2)], 2, interface)
        x = _moved(inst, 0.05)
        tau = np.array(inst.get(inst.inputs))
        A = np.zeros((24, 15))
        kernel.jacobian(0.0, x, block.d0.copy(), tau, kernel.params, A)
        fmu = inst.directional()
        assert fmu.shape == (12, 15)
        assert np.max(np.abs(fmu - A[12:]) / np.maximum(1.0, np.abs(A[12:]))) < 1e-10
        inst.unknowns = inst.states                   # the outputs qa, qad, qm, qmd are the states
        assert np.array_equal(inst.directional(), A[:12])


def test_the_fmu_says_where_its_partials_come_from(fmus, tmp_path):
    """The model description's description names exact partials or differences: a Product block
    has no C Jacobian, so its loop takes differences."""
    exact = fmpy.read_model_description(fmus[("robot", 2)]).description
    assert exact.endswith("directional derivatives: exact partials")
    loop = fmpy.read_model_description(fmus[("loop", 2)]).description
    assert loop.endswith("directional derivatives: exact partials")
    text = LINEAR_LOOP.replace('type = "Gain"\nk = 3.0', 'type = "Product"\nops = "**"').replace(
        '"pid.y -> k.u"', '"pid.y -> k.u1", "pid.y -> k.u2"')
    path = tmp_path / "product.toml"
    path.write_text(text)
    fmu = export_blocks(cosim.load(str(path)), None, tmp_path / "product.fmu", fmi="2")
    description = fmpy.read_model_description(str(fmu)).description
    assert description.endswith("directional derivatives: central differences of the model's C functions")
