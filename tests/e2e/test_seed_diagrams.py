"""The seed's experiments of section 6.2, run from the diagram files, against its numbers."""
import json
import os

import numpy as np
import pytest

import cosim
from cosim.cli import main
from cosim_blocks.robot.kinematics import forward_kinematics
from cosim.metrics import compute

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DIAGRAMS = os.path.join(ROOT, "diagrams")


def run(name, **options):
    diagram = cosim.load(os.path.join(DIAGRAMS, name))
    result = diagram.simulate(**options)
    return diagram, result, compute(result, diagram.metrics)


@pytest.fixture(scope="module")
def figure29():
    return run("joint_step_noff.toml")


def stationary(metrics):
    return [j["stationary_error_pct"] for j in metrics["joints"]]


def test_figure29_stationary_errors_are_the_seeds(figure29):
    """Seed: 0 %, 130 %, 2.2 % without feed-forward (gravity pulls joints 2 and 3 down)."""
    e1, e2, e3 = stationary(figure29[2])
    assert e1 < 0.1
    assert e2 == pytest.approx(130.0, abs=3.0)
    assert e3 == pytest.approx(2.2, abs=0.3)


def test_figure29_joint2_sags_below_its_start(figure29):
    """Joint 2 leaves its initial 0 deg downwards and settles there (section 7.2)."""
    _, result, _ = figure29
    assert result["robot.qa[2]"][-1] < 0.0


def test_figure30_feed_forward_removes_the_stationary_error():
    _, _, metrics = run("joint_step_ff.toml")
    assert max(stationary(metrics)) < 0.1
    assert metrics["joints"][1]["overshoot_pct"] < 1.0       # joint 2 reaches 20 deg cleanly


def test_figure31_model_error_leaves_a_small_error_on_joint_2():
    """A 25 % heavier link 2 in the feed-forward pushes joint 2 up; I = 0.5 pulls it back."""
    _, result, metrics = run("joint_step_ff_mass_error.toml")
    e1, e2, e3 = stationary(metrics)
    assert e1 < 0.1 and e3 < 0.1
    assert 0.1 < e2 < 5.0
    # without the integral action the error is larger: the feed-forward alone overshoots
    diagram = cosim.load(os.path.join(DIAGRAMS, "joint_step_ff_mass_error.toml"),
                         {"controller.I": [0.0, 0.0, 0.0]})
    plain = compute(diagram.simulate(), diagram.metrics)
    assert stationary(plain)[1] > e2


@pytest.fixture(scope="module")
def line_move():
    return run("trajectory_ab.toml")


def test_line_move_starts_at_a_in_one_configuration(line_move):
    diagram = line_move[0]
    q0 = diagram.blocks["planner"].q0
    np.testing.assert_allclose(forward_kinematics(q0), [0.15, -0.10, 0.25], atol=1e-12)
    np.testing.assert_array_equal(diagram.blocks["robot"].qa0, q0)
    np.testing.assert_array_equal(diagram.blocks["refgen"].qa_ref0, q0)


def test_line_move_ends_at_b_and_follows_the_line(line_move):
    _, result, metrics = line_move
    np.testing.assert_allclose(result["fk.p"][-1], [0.25, 0.15, 0.40], atol=1e-3)
    assert metrics["path"]["final_error_m"] < 1e-3
    assert metrics["path"]["max_error_m"] < 0.02            # within 2 cm of the moving reference
    # the reference itself is the straight line A-B
    ref = result["planner.p_ref"]
    a, b = np.array([0.15, -0.10, 0.25]), np.array([0.25, 0.15, 0.40])
    s = (ref - a) @ (b - a) / np.dot(b - a, b - a)
    np.testing.assert_allclose(ref, a + np.outer(s, b - a), atol=1e-9)


def test_line_move_speed_peaks_as_the_quintic_says(line_move):
    """t_f = |AB| / v: 10 cm/s is the mean speed, the quintic's peak is 15/8 of it."""
    assert line_move[2]["path"]["peak_speed_m_s"] == pytest.approx(0.1875, rel=0.06)


def test_cli_prints_the_metrics_as_json(tmp_path, capsys, monkeypatch):
    """In this process (its compiled plan of Figure 29 reused): `python -m cosim` as a process
    is tested in tests/cli."""
    out = tmp_path / "fig29.csv"
    png = tmp_path / "fig29.png"
    monkeypatch.chdir(ROOT)
    code = main(["run", os.path.join(DIAGRAMS, "joint_step_noff.toml"), "--metrics-json", "--quiet",
                 "--out", str(out), "--plot", str(png)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    metrics = json.loads(captured.out)
    assert metrics["joints"][1]["stationary_error_pct"] == pytest.approx(130.0, abs=3.0)
    header = out.read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "robot.qa[2]" in header and "controller.tau[3]" in header
    assert png.stat().st_size > 10_000
