"""The FMU block with Model Exchange (and Co-Simulation) FMUs of the project's exporter
(the damped oscillator of tests/fmi/models.py), FMI 2.0 and 3.0, compared with scipy on
the same equations."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim_blocks.continuous import Integrator
from cosim_blocks.math import Gain
from cosim_blocks.sources import Constant, Sine
from cosim.block import Continuous, Discrete
from cosim.diagram import Diagram
from cosim.errors import DiagramError
from cosim.fmi.block import FMU
from tests.fmi.models import DEFAULTS, oscillator_rhs

FMI = (2, 3)
AMPLITUDE, FREQUENCY = np.array([1.0, 2.0]), 1.5       # N, Hz


def force(t):
    return AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * t)


def driven(fmu_block):
    d = Diagram("driven")
    d.add(fmu_block)
    d.add(Sine("F", amplitude=AMPLITUDE.tolist(), frequency=FREQUENCY, unit="N"))
    d.connect("F.y", f"{fmu_block.name}.F")
    return d


def reference(t, damping_law=0, x0=(DEFAULTS["pos0"], DEFAULTS["vel0"]), **params):
    rhs = oscillator_rhs(force, damping_law, **params)
    sol = solve_ivp(rhs, (0, t[-1]), list(x0), t_eval=t, rtol=1e-11, atol=1e-13, method="DOP853")
    return sol.y


@pytest.mark.parametrize("fmi", FMI)
def test_ports_states_and_feedthrough_from_the_description(oscillator_fmus, fmi):
    osc = FMU("osc", path=oscillator_fmus[fmi], interface="me")
    assert osc.kind == "me" and osc.sample_time == Continuous()
    assert [(p.name, p.size, p.unit, p.dtype) for p in osc.inputs] == [("F", 2, "N", "float64")]
    assert [(p.name, p.size, p.unit) for p in osc.outputs] == [
        ("acc", 1, "m/s2"), ("pos", 1, "m"), ("vel", 1, "m/s")]
    feed = {p.name: p.feedthrough for p in osc.outputs}
    assert feed == {"acc": ("F",), "pos": (), "vel": ()}
    assert osc.n_states == 2 and osc.state_names == ["pos", "vel"]
    np.testing.assert_array_equal(osc.x0, [DEFAULTS["pos0"], DEFAULTS["vel0"]])
    assert osc.n_zero_crossings == 1 + 1


@pytest.mark.parametrize("fmi", FMI)
def test_model_exchange_matches_scipy(oscillator_fmus, fmi):
    osc = FMU("osc", path=oscillator_fmus[fmi], interface="me")
    r = driven(osc).simulate(t_end=2.0, rtol=1e-10, atol=1e-12, output_interval=0.01)
    pos, vel = reference(r.time)
    np.testing.assert_allclose(r["osc.pos"], pos, atol=1e-7)
    np.testing.assert_allclose(r["osc.vel"], vel, atol=1e-6)
    b = np.array(DEFAULTS["b"])
    acc = (np.sin(2 * np.pi * FREQUENCY * r.time) * (AMPLITUDE @ b) - DEFAULTS["c"] * vel - DEFAULTS["k"] * pos) / DEFAULTS["m"]
    np.testing.assert_allclose(r["osc.acc"], acc, atol=1e-5)


@pytest.mark.parametrize("fmi", FMI)
def test_start_values_real_vector_and_integer(oscillator_fmus, fmi):
    """b as a vector start value, pos0 with a unit, the Integer (FMI 3: Int32) damping_law."""
    start = {"b": [0.5, 1.5], "pos0": {"value": 20.0, "unit": "cm"}, "damping_law": 1, "k": 30.0}
    osc = FMU("osc", path=oscillator_fmus[fmi], interface="me", start=start)
    np.testing.assert_allclose(osc.x0, [0.2, 0.0])
    r = driven(osc).simulate(t_end=1.5, rtol=1e-10, atol=1e-12, output_interval=0.01)
    pos, vel = reference(r.time, damping_law=1, x0=(0.2, 0.0), b=(0.5, 1.5), k=30.0)
    np.testing.assert_allclose(r["osc.pos"], pos, atol=1e-7)


@pytest.mark.parametrize("fmi", FMI)
def test_state_events_of_the_event_indicator_are_located(oscillator_fmus, fmi):
    """The indicator is the velocity: each of its zeros is an event, recorded where vel = 0."""
    d = Diagram("free")
    d.add(FMU("osc", path=oscillator_fmus[fmi], interface="me"))
    d.add(Constant("F", value=[0.0, 0.0], unit="N"))
    d.connect("F.y", "osc.F")
    r = d.simulate(t_end=2.0, rtol=1e-10, atol=1e-12)
    m, c, k = DEFAULTS["m"], DEFAULTS["c"], DEFAULTS["k"]
    wd = np.sqrt(k / m - (c / (2 * m)) ** 2)
    zeros = np.pi / wd * np.arange(1, 10)                 # the velocity's zeros (free decay)
    zeros = zeros[zeros < 2.0]
    assert zeros.size == 3
    for tz in zeros:
        i = np.argmin(np.abs(r.time - tz))
        assert abs(r.time[i] - tz) < 1e-8 and abs(r["osc.vel"][i]) < 1e-7


@pytest.mark.parametrize("fmi", FMI)
def test_a_feedback_loop_through_native_blocks(oscillator_fmus, fmi):
    """acc -> Integrator -> Gain(-g) -> F[1], F[2] = 0: the integrator's state is vel, so
    the loop adds damping, c' = c + g b1; FMU and native states are integrated together."""
    g = 3.0
    d = Diagram("loop")
    d.add(FMU("osc", path=oscillator_fmus[fmi], interface="me"))
    d.add(Integrator("speed", x0=0.0, unit="m/s"))
    d.add(Gain("damper", k=-g))
    d.add(Constant("zero", value=0.0, unit="N"))
    d.connect("osc.acc", "speed.u")
    d.connect("speed.y", "damper.u")
    d.connect("damper.y", "osc.F[1]")
    d.connect("zero.y", "osc.F[2]")
    r = d.simulate(t_end=1.0, rtol=1e-10, atol=1e-12, output_interval=0.01)
    rhs = oscillator_rhs(lambda t: (0.0, 0.0), c=DEFAULTS["c"] + g * DEFAULTS["b"][0])
    ref = solve_ivp(rhs, (0, 1.0), [DEFAULTS["pos0"], 0.0], t_eval=r.time, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(r["osc.pos"], ref.y[0], atol=1e-7)
    np.testing.assert_allclose(r["speed.y"], ref.y[1], atol=1e-6)


def test_a_loop_through_a_feedthrough_output_is_an_algebraic_loop(oscillator_fmus):
    d = Diagram("algebraic")
    d.add(FMU("osc", path=oscillator_fmus[2], interface="me"))
    d.add(Gain("g", k=1.0))
    d.add(Constant("zero", value=0.0))
    d.connect("osc.acc", "g.u")
    d.connect("g.y", "osc.F[1]")
    d.connect("zero.y", "osc.F[2]")
    with pytest.raises(DiagramError, match="algebraic loop"):
        d.compile()


def test_units_of_the_ports_are_checked(oscillator_fmus):
    d = Diagram("units")
    d.add(FMU("osc", path=oscillator_fmus[3], interface="me"))
    d.add(Constant("F", value=[0.0, 0.0], unit="rad"))
    d.connect("F.y", "osc.F")
    with pytest.raises(DiagramError, match="unit mismatch: 'F.y' is in 'rad' but 'osc.F' expects 'N'"):
        d.compile()


@pytest.mark.parametrize("fmi", FMI)
def test_co_simulation_of_the_same_fmu(oscillator_fmus, fmi):
    """interface = "auto" picks Co-Simulation; the step defaults to the default experiment's
    (1 ms); the exporter's integrator is accurate, the input is held over each step."""
    osc = FMU("osc", path=oscillator_fmus[fmi])
    assert osc.kind == "cs" and osc.sample_time == Discrete(1e-3)
    assert all(p.feedthrough == () for p in osc.outputs)
    d = Diagram("cs")
    d.add(osc)
    d.add(Constant("F", value=[1.0, 2.0], unit="N"))
    d.connect("F.y", "osc.F")
    r = d.simulate(t_end=1.0)
    rhs = oscillator_rhs(lambda t: (1.0, 2.0))
    ref = solve_ivp(rhs, (0, 1.0), [DEFAULTS["pos0"], 0.0], t_eval=r.time, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(r["osc.pos"], ref.y[0], atol=1e-5)
    np.testing.assert_allclose(r["osc.vel"], ref.y[1], atol=1e-4)
