"""The FMU block with Co-Simulation FMUs that PythonFMU builds (Dahlquist, Van der Pol, a
bouncing ball), compared with analytic solutions and scipy."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim_blocks.math import Gain
from cosim import loader
from cosim.block import Discrete
from cosim.diagram import Diagram
from cosim.fmi.block import FMU


def _single(block, t_end):
    d = Diagram("fmu")
    d.add(block)
    return d.simulate(t_end=t_end)


def test_dahlquist_is_stepped_exactly_at_its_communication_points(python_fmus):
    """Free decay x = x0 exp(-k t), with start values for k and x0; a constant input u
    held by the FMU shifts the rest point to u/k."""
    fmu = FMU("dq", path=python_fmus["Dahlquist"], step=0.05, start={"k": 2.0, "x0": 3.0})
    assert fmu.sample_time == Discrete(0.05)
    assert [p.name for p in fmu.inputs] == ["u"] and [p.name for p in fmu.outputs] == ["x"]
    assert fmu.outputs[0].feedthrough == ()        # a CS output is the FMU's state after its step
    d = Diagram("dq")
    d.add(fmu)
    d.add(Gain("zero", k=0.0))
    d.connect("dq.x", "zero.u")
    d.connect("zero.y", "dq.u")
    r = d.simulate(t_end=1.0)
    t = r.time
    assert np.allclose(t, np.arange(21) * 0.05)
    np.testing.assert_allclose(r["dq.x"], 3.0 * np.exp(-2.0 * t), rtol=1e-12)


def test_a_loop_through_the_fmu_and_a_native_block(python_fmus):
    """x -> Gain(-g) -> u: the sampled loop x[n+1] = a x[n] + (1 - a)/k u[n], u[n] = -g x[n]
    (a = exp(-k h)) holds exactly, and is close to the continuous x0 exp(-(k + g) t)."""
    k, g, h, x0 = 1.0, 2.0, 0.01, 1.0
    d = Diagram("loop")
    d.add(FMU("dq", path=python_fmus["Dahlquist"], step=h, start={"k": k, "x0": x0}))
    d.add(Gain("fb", k=-g))
    d.connect("dq.x", "fb.u")
    d.connect("fb.y", "dq.u")
    r = d.simulate(t_end=2.0)
    a = np.exp(-k * h)
    expected = x0 * (a - (1 - a) / k * g) ** np.arange(r.time.size)
    np.testing.assert_allclose(r["dq.x"], expected, rtol=1e-10)
    np.testing.assert_allclose(r["fb.y"], -g * expected, rtol=1e-10)
    np.testing.assert_allclose(r["dq.x"], x0 * np.exp(-(k + g) * r.time), atol=0.02)


def test_van_der_pol_matches_scipy(python_fmus):
    """Vector output x[1], x[2] grouped into one port; mu set as a start value."""
    mu = 1.5
    fmu = FMU("vdp", path=python_fmus["VanDerPol"], step=0.02, start={"mu": mu, "substeps": 10})
    assert [(p.name, p.size, p.dtype) for p in fmu.outputs] == [("x", 2, "float64")]
    r = _single(fmu, 5.0)

    def rhs(t, x):
        return [x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]]
    ref = solve_ivp(rhs, (0, 5.0), [2.0, 0.0], t_eval=r.time, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(r["vdp.x"], ref.y.T, atol=1e-6)


def _ball_reference(t, h0, g, e):
    """Height, velocity and bounce count of the ideal bouncing ball at times t (s)."""
    t_hit, v = np.sqrt(2 * h0 / g), np.sqrt(2 * g * h0)
    hits = [t_hit]
    while hits[-1] < t.max():
        v *= e
        hits.append(hits[-1] + 2 * v / g)
    hits = np.array(hits)
    n = np.searchsorted(hits, t, side="right")
    since = t - np.where(n > 0, hits[np.maximum(n - 1, 0)], 0.0)
    v_up = np.sqrt(2 * g * h0) * e ** n
    height = np.where(n == 0, h0 - g * t ** 2 / 2, v_up * since - g * since ** 2 / 2)
    velocity = np.where(n == 0, -g * t, v_up - g * since)
    return height, velocity, n


def test_bouncing_ball_from_a_toml_file_with_integer_and_boolean_outputs(python_fmus, tmp_path):
    """Diagram file with a relative FMU path; start values from the file; outputs bounces
    (dtype int) and rising (dtype bool) carried as float64 numbers."""
    fmu_path = tmp_path / "ball.fmu"
    fmu_path.write_bytes(open(python_fmus["BouncingBall"], "rb").read())
    (tmp_path / "ball.toml").write_text(
        '[simulation]\nt_end = 3.0\n\n'
        '[blocks.ball]\ntype = "FMU"\npath = "ball.fmu"\nstep = 0.01\n'
        'start = {e = 0.7, h0 = 2.0, g = 9.81}\n')
    d = loader.load(tmp_path / "ball.toml")
    ball = d.blocks["ball"]
    assert [(p.name, p.dtype) for p in ball.outputs] == [
        ("h", "float64"), ("v", "float64"), ("bounces", "int"), ("rising", "bool")]
    r = d.simulate()
    height, velocity, bounces = _ball_reference(r.time, 2.0, 9.81, 0.7)
    np.testing.assert_allclose(r["ball.h"], height, atol=1e-9)
    np.testing.assert_allclose(r["ball.v"], velocity, atol=1e-9)
    np.testing.assert_array_equal(r["ball.bounces"], bounces)
    assert r["ball.bounces"][-1] >= 4
    rising = r["ball.rising"]
    assert set(np.unique(rising)) <= {0.0, 1.0}
    np.testing.assert_array_equal(rising == 1.0, velocity > 0)


def test_the_block_runs_again_after_a_simulation(python_fmus):
    """finalize() frees the instance; a second run re-instantiates and gives the same result."""
    d = Diagram("twice")
    d.add(FMU("vdp", path=python_fmus["VanDerPol"], step=0.1))
    first = d.simulate(t_end=1.0)["vdp.x"]
    second = d.simulate(t_end=1.0)["vdp.x"]
    np.testing.assert_array_equal(first, second)


def test_default_step_from_the_default_experiment_or_a_clear_error(python_fmus):
    with pytest.raises(Exception, match="set parameter 'step'"):
        FMU("dq", path=python_fmus["Dahlquist"])
