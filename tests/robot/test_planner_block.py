"""The ForwardKinematics and TrajectoryPlanner blocks, alone and in a diagram."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim_blocks.robot.kinematics import ForwardKinematics, _forward_kinematics_out, forward_kinematics, nearest_branch
from cosim_blocks.robot.planner import TrajectoryPlanner
from cosim_blocks.sources import table_output
from cosim_blocks.robot.trajectory import line_move
from cosim import loader, registry
from cosim.diagram import Diagram
from cosim.errors import ParameterError

DEG = np.pi / 180
A = np.array([0.15, -0.10, 0.25])  # m, the seed's (6.12)
B = np.array([0.25, 0.15, 0.40])  # m, the seed's (6.13)
Q_AT_A = nearest_branch(A, [0.0, 60 * DEG, -130 * DEG])

angles = st.tuples(*(st.floats(-4.0, 4.0) for _ in range(3))).map(np.array)


def test_block_types_are_registered():
    assert registry.resolve("ForwardKinematics") is ForwardKinematics
    assert registry.resolve("TrajectoryPlanner") is TrajectoryPlanner


def test_forward_kinematics_block_ports():
    fk = ForwardKinematics("fk")
    assert [(p.name, p.size, p.unit) for p in fk.inputs] == [("q", 3, "rad")]
    assert [(p.name, p.size, p.unit, p.feedthrough) for p in fk.outputs] == [("p", 3, "m", ("q",))]


@settings(max_examples=50, deadline=None)
@given(angles)
def test_forward_kinematics_block_computes_4_13(q):
    fk = ForwardKinematics("fk")
    (p,) = fk.output(0.0, None, None, (q,))
    assert np.allclose(p, forward_kinematics(q), atol=1e-15)
    y = np.empty(3)
    _forward_kinematics_out(0.0, np.zeros(0), np.zeros(0), q, fk.kernel().params, y)
    assert np.allclose(y, p, atol=1e-15)


def test_forward_kinematics_block_takes_other_link_lengths_with_units():
    fk = ForwardKinematics("fk", lengths={"value": [10, 20, 30], "unit": "cm"})
    (p,) = fk.output(0.0, None, None, (np.zeros(3),))
    assert np.allclose(p, [0.5, 0.0, 0.1])
    with pytest.raises(ParameterError, match="block 'fk'.*lengths"):
        ForwardKinematics("fk", lengths=[0.1, 0.2])


def seed_planner(**overrides):
    values = dict(mode="line", q0=Q_AT_A, B=B, speed=0.10, t_start=0.5, N=300)
    values.update(overrides)
    return TrajectoryPlanner("planner", **values)


def outputs_at(block, t):
    q_ref, p_ref = block.output(t, np.zeros(0), np.zeros(0), ())
    return q_ref, p_ref


def test_planner_ports_have_no_inputs_and_no_feedthrough():
    planner = seed_planner()
    assert planner.inputs == [] and planner.n_states == 0
    assert [(p.name, p.size, p.unit, p.feedthrough) for p in planner.outputs] == [
        ("q_ref", 3, "rad", ()),
        ("p_ref", 3, "m", ()),
    ]


def test_planner_line_move_holds_before_and_after_and_follows_the_plan():
    planner = seed_planner()
    plan = line_move(Q_AT_A, B, 0.10, n=300)
    t_end = 0.5 + np.linalg.norm(B - A) / 0.10
    assert np.isclose(planner.time[-1], t_end) and np.isclose(t_end, 0.5 + 3.08, atol=0.005)
    for t in (0.0, 0.25, 0.5):
        q_ref, p_ref = outputs_at(planner, t)
        assert np.allclose(q_ref, Q_AT_A) and np.allclose(p_ref, A)
    for t in (t_end, t_end + 1.0):
        q_ref, p_ref = outputs_at(planner, t)
        assert np.allclose(q_ref, plan.q[-1]) and np.array_equal(p_ref, B)
    for k in (1, 77, 150, 299):
        q_ref, p_ref = outputs_at(planner, 0.5 + plan.time[k])
        assert np.allclose(q_ref, plan.q[k]) and np.allclose(p_ref, plan.p[k])


@settings(max_examples=50, deadline=None)
@given(st.floats(-1.0, 5.0))
def test_planner_interpolates_its_samples_linearly(t):
    planner = seed_planner(N=40, interpolation="linear")
    q_ref, p_ref = outputs_at(planner, t)
    for j in range(3):
        assert np.isclose(q_ref[j], np.interp(t, planner.time, planner.q[:, j]), atol=1e-14)
        assert np.isclose(p_ref[j], np.interp(t, planner.time, planner.p[:, j]), atol=1e-14)
    y = np.empty(6)
    table_output(t, np.zeros(0), np.zeros(0), np.zeros(0), planner.kernel().params, y)
    assert np.array_equal(y, np.concatenate([q_ref, p_ref]))


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 5.0))
def test_planner_spline_passes_through_its_samples_and_is_smooth(t):
    """The default cubic spline: exact at the samples, close to the linear table in between,
    at rest at both ends of the move, so the reference generator sees no corners."""
    planner = seed_planner(N=40)
    linear = seed_planner(N=40, interpolation="linear")
    k = int(np.clip(np.searchsorted(planner.time, t), 0, len(planner.time) - 1))
    q_k, _ = outputs_at(planner, planner.time[k])
    np.testing.assert_allclose(q_k, planner.q[k], atol=1e-12)
    q_t, p_t = outputs_at(planner, t)
    q_lin, p_lin = outputs_at(linear, t)
    np.testing.assert_allclose(q_t, q_lin, atol=2e-3)
    np.testing.assert_allclose(p_t, p_lin, atol=2e-4)
    h = 1e-6
    for edge in planner.time[[0, -1]]:
        slope = (np.array(outputs_at(planner, edge + h)[0]) - outputs_at(planner, edge - h)[0]) / (2 * h)
        np.testing.assert_allclose(slope, 0.0, atol=1e-4)


def test_planner_reports_the_corners_of_the_move_as_time_events():
    planner = seed_planner()
    t_end = planner.time[-1]
    assert planner.next_time_event(0.0) == 0.5
    assert planner.next_time_event(0.5) == t_end
    assert planner.next_time_event(t_end) == np.inf


def test_planner_joint_move_respects_the_joint_speed():
    planner = TrajectoryPlanner(
        "planner", mode="joint", q_target={"value": [50, 20, 40], "unit": "deg"}, profile="trapezoid", N=400
    )
    speeds = np.diff(planner.q, axis=0) / np.diff(planner.time)[:, None]
    assert np.isclose(np.abs(speeds).max(), 60 * DEG)
    q_ref, p_ref = outputs_at(planner, 10.0)
    assert np.allclose(q_ref, np.array([50, 20, 40]) * DEG)
    assert np.allclose(p_ref, forward_kinematics(q_ref))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(B=[0.40, 0.0, 0.30]), r"line move stopped at t = .* s \(from its start\): the point .* cm = .* m cannot be reached"),
        (dict(q0=[0.0, -0.7, 0.5]), r"start angles .* q2 = -40.11 deg outside \[-30, 210\] deg"),
        (dict(speed=0.0), r"speed = 0.0 m/s must be positive"),
        (dict(mode="joint", q_target=[0.0, 0.0, 2.5]), r"target angles .* q3 = 143.2 deg outside"),
    ],
)
def test_planner_errors_at_setup_name_the_block(overrides, message):
    with pytest.raises(ParameterError, match=r"^block 'planner' \(TrajectoryPlanner\): .*" + message):
        seed_planner(**overrides)


def test_planner_drives_forward_kinematics_in_a_diagram():
    diagram = Diagram("line move")
    diagram.add(seed_planner())
    diagram.add(ForwardKinematics("fk"))
    diagram.connect("planner.q_ref", "fk.q")
    diagram.log("planner.p_ref", "fk.p")
    assert diagram.compile().fused is not None  # both blocks run on their numba kernels
    result = diagram.simulate(t_end=4.0, output_interval=0.01)
    assert np.allclose(result["fk.p"], result["planner.p_ref"], atol=1e-5)
    assert np.allclose(result["fk.p"][-1], B, atol=1e-12)
    slow = diagram.simulate(t_end=4.0, output_interval=0.01, fast=False)
    assert np.allclose(slow["fk.p"], result["fk.p"], atol=1e-14)


def test_the_seeds_line_move_from_a_diagram_file(tmp_path):
    path = tmp_path / "ab.toml"
    path.write_text(
        """
name = "line move A to B"
connections = ["planner.q_ref -> fk.q"]
log = ["planner.q_ref", "planner.p_ref", "fk.p"]
[simulation]
t_end = 4.0
output_interval = 0.01
[blocks.planner]
type = "TrajectoryPlanner"
q0 = %s
B = {value = [25, 15, 40], unit = "cm"}
speed = {value = 10, unit = "cm/s"}
t_start = 0.5
[blocks.fk]
type = "ForwardKinematics"
"""
        % Q_AT_A.tolist()
    )
    result = loader.load(str(path)).simulate()
    assert np.allclose(result["fk.p"][0], A, atol=1e-12)
    assert np.allclose(result["fk.p"][-1], B, atol=1e-12)
    speed = np.linalg.norm(np.diff(result["planner.p_ref"], axis=0), axis=1) / np.diff(result.time)
    assert np.isclose(speed.max(), 15 / 8 * 0.10, rtol=1e-2)
