"""The simulation loop: solvers, time events, results, and where a failing run stopped."""
import numpy as np
import pytest

import cosim
from cosim_blocks.continuous import Integrator, StateSpace
from cosim_blocks.math import Function, Gain
from cosim_blocks.sources import Constant, FromTable, Sine, Step
from cosim.errors import CosimError, SimulationError

from ..blocks import functions


def oscillator():
    d = cosim.Diagram("oscillator")
    d.add(StateSpace("osc", A=[[0.0, 1.0], [-4.0, 0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]],
                     x0=[1.0, 0.0]))
    d.add(Constant("zero", value=0.0))
    d.connect("zero.y", "osc.u")
    d.log("osc.y")
    return d


@pytest.mark.parametrize("solver", ["RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"])
def test_every_solver_is_accurate(solver):
    r = oscillator().simulate(2.0, solver=solver, rtol=1e-8, atol=1e-10, output_interval=0.1,
                              fast=False)
    assert r.info["solver"] == solver
    np.testing.assert_allclose(r["osc.y"], np.cos(2 * r.time), atol=2e-6)


def test_auto_picks_a_stiff_solver_for_a_stiff_diagram():
    d = cosim.Diagram("stiff")
    d.add(StateSpace("fast", A=[[-1e5, 0.0], [0.0, -1.0]], B=[[1.0], [1.0]], C=[[1.0, 1.0]]))
    d.add(Constant("one", value=1.0))
    d.connect("one.y", "fast.u")
    r = d.simulate(1.0, fast=False)
    assert r.info["solver"] == "LSODA" and r.info["fastest_mode"] == pytest.approx(1e5, rel=1e-3)
    assert oscillator().simulate(1.0, fast=False).info["solver"] == "RK45"


def test_max_step_bounds_the_steps():
    r = oscillator().simulate(1.0, max_step=0.01, fast=False)
    assert np.max(np.diff(r.time)) <= 0.01 + 1e-12


def test_time_events_make_a_held_table_integrate_exactly():
    # the integral of a piecewise constant table is exact only if the solver stops at its times
    d = cosim.Diagram()
    d.add(FromTable("u", time=[0.0, 0.3, 0.7], values=[1.0, -2.0, 0.5], interpolation="hold"))
    d.add(Integrator("i"))
    d.connect("u.y", "i.u")
    r = d.simulate(1.0, fast=False)          # default tolerances: rtol 1e-3
    assert r.at("i.y", 0.3) == pytest.approx(0.3, abs=1e-12)
    assert r.at("i.y", 0.7) == pytest.approx(0.3 - 0.8, abs=1e-12)
    assert r["i.y"][-1] == pytest.approx(-0.5 + 0.15, abs=1e-12)


@pytest.mark.parametrize("fast", [False, True], ids=["generic", "fused"])
def test_a_step_is_integrated_exactly(fast):
    # the interval ending at the step time must see the value before the step
    d = cosim.Diagram()
    d.add(Step("u", step_time=0.3, initial=1.0, final=-2.0))
    d.add(Integrator("i"))
    d.connect("u.y", "i.u")
    r = d.simulate(1.0, fast=fast)
    assert r.at("i.y", 0.3) == pytest.approx(0.3, abs=1e-12)
    assert r["i.y"][-1] == pytest.approx(0.3 - 1.4, abs=1e-12)


def nan_diagram(log):
    d = cosim.Diagram("nan")
    d.add(Constant("one", value=1.0))
    d.add(Function("f", function=functions.not_finite_after_half_second))
    d.add(Integrator("i"))
    d.connect("one.y", "f.u")
    d.connect("f.y", "i.u")
    d.log(*log)
    return d


def test_a_not_finite_signal_names_the_block_and_time():
    d = cosim.Diagram("nan")
    d.add(Constant("one", value=1.0))
    d.add(Function("f", function=functions.not_finite_after_half_second))
    d.connect("one.y", "f.u")
    with pytest.raises(SimulationError) as info:
        d.simulate(1.0, output_interval=0.1, fast=False)
    assert "signal 'f.y' is not finite at t = 0.6 s (block 'f')" in str(info.value)
    partial = info.value.partial
    assert partial.time[-2] == pytest.approx(0.5) and partial["f.y"][-2] == 1.0


def test_a_signal_not_finite_on_a_whole_lsoda_segment_keeps_the_rows_up_to_it():
    """LSODA steps a whole segment in ODEPACK; its grid rows are computed afterwards. The
    states stay finite (x = e^(1000 t)) while y = x^2 overflows after t = 0.355 s."""
    from cosim_blocks.math import Product
    d = cosim.Diagram("overflow")
    d.add(Integrator("i", x0=1.0))
    d.add(Gain("k", k=1000.0))
    d.add(Product("sq"))
    d.connect("i.y", "k.u")
    d.connect("k.y", "i.u")
    d.connect("i.y", "sq.u1")
    d.connect("i.y", "sq.u2")
    d.log("sq.y")
    with pytest.raises(SimulationError) as info:
        d.simulate(0.5, solver="LSODA", output_interval=0.1, rtol=1e-10)
    assert "signal 'sq.y' is not finite at t = 0.4 s (block 'sq')" in str(info.value)
    partial = info.value.partial
    np.testing.assert_allclose(partial.time, [0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(partial["sq.y"][:4], np.exp(2000 * partial.time[:4]), rtol=1e-3)
    assert partial["sq.y"][4] == np.inf


@pytest.mark.parametrize("log", [["f.y", "i.y"], ["i.y"]])
def test_a_solver_failure_names_the_time_and_the_block_with_a_not_finite_signal(log):
    with pytest.raises(SimulationError) as info:
        nan_diagram(log).simulate(1.0, output_interval=0.1, fast=False, solver="RK45")
    message = str(info.value)
    assert "failed at t = 0.5 s" in message
    assert "signal 'f.y' is not finite there: block 'f'" in message
    assert info.value.partial["i.y"][-1] == pytest.approx(0.5)


def test_a_segment_gone_not_finite_is_stepped_again_to_say_where():
    """LSODA in ODEPACK's loop over a whole segment only sees the grid; the segment is then
    stepped, so the message has the step where the state went not finite, and why."""
    with pytest.raises(SimulationError) as info:
        nan_diagram(["f.y", "i.y"]).simulate(1.0, output_interval=0.1, fast=False,
                                             solver="LSODA")
    message = str(info.value)
    assert info.value.partial.info["solver"] == "LSODA"
    assert "state of block 'i' is not finite at t = 0.6" in message
    assert "(signal 'f.y' is not finite there: block 'f')" in message
    assert 0.0 < info.value.partial.time[-1] < 0.6         # the rows before that step


def test_bad_simulation_options():
    with pytest.raises(CosimError, match="unknown simulation option 'tol'"):
        oscillator().simulate(1.0, tol=1e-3)
    with pytest.raises(CosimError, match="unknown solver 'Euler'"):
        oscillator().simulate(1.0, solver="Euler")
    with pytest.raises(CosimError, match="'t_end' must be a finite number > 0"):
        oscillator().simulate(0.0)


def test_result_access_and_csv_round_trip(tmp_path):
    d = cosim.Diagram()
    d.add(Sine("s", amplitude=[1.0, 2.0], frequency=[1.0, 2.0]))
    d.add(Gain("g", k=[[1.0, 1.0]]))
    d.connect("s.y", "g.u")
    r = d.simulate(0.5, output_interval=0.05, fast=False)
    assert r.columns == ["s.y[1]", "s.y[2]", "g.y"]
    assert r["s.y"].shape == (11, 2) and r["g.y"].shape == (11,)
    np.testing.assert_allclose(r["s.y[2]"], 2.0 * np.sin(4 * np.pi * r.time), atol=1e-12)
    np.testing.assert_allclose(r["g.y"], r["s.y[1]"] + r["s.y[2]"])
    with pytest.raises(KeyError, match="no signal 'x.y'"):
        r["x.y"]
    r.to_csv(tmp_path / "r.csv")
    back = cosim.Result.from_csv(tmp_path / "r.csv")
    assert back.columns == r.columns
    np.testing.assert_array_equal(back.time, r.time)
    np.testing.assert_array_equal(back.data, r.data)


def test_subsystem_ports_on_single_elements():
    inner = cosim.Diagram("pick")
    inner.add(Gain("g", k=[10.0, 100.0]))
    inner.add(Constant("c", value=1.0))
    inner.connect("c.y", "g.u[1]")
    inner.inport("u", "g.u[2]")
    inner.outport("y", "g.y[2]")
    d = cosim.Diagram()
    d.add(Constant("src", value=[3.0, 4.0]))
    d.add(cosim.Subsystem("sub", inner))
    d.add(Gain("after"))
    d.connect("src.y[2]", "sub.u")
    d.connect("sub.y", "after.u")
    d.log("after.y", "sub/g.y", "sub.y")
    r = d.simulate(0.1, fast=False)
    assert r["after.y"][-1] == 400.0 and r["sub.y"][-1] == 400.0
    np.testing.assert_array_equal(r["sub/g.y"][-1], [10.0, 400.0])


def test_logging_an_inner_signal_that_is_not_there():
    inner = cosim.Diagram("inner")
    inner.add(Gain("g"))
    inner.inport("u", "g.u")
    inner.outport("y", "g.y")
    d = cosim.Diagram()
    d.add(Constant("src", value=1.0))
    d.add(cosim.Subsystem("sub", inner))
    d.connect("src.y", "sub.u")
    d.log("src/g.y")
    with pytest.raises(cosim.DiagramError, match="'src/g.y': 'src' is not a subsystem"):
        d.compile(fast=False)
    d.logged.clear()
    d.log("sub/h.y")
    with pytest.raises(cosim.DiagramError, match="unknown block 'h' in 'h.y'"):
        d.compile(fast=False)


def test_a_plan_run_twice_gives_the_same_result():
    from cosim_blocks.discrete import ZeroOrderHold
    from cosim.simulate import simulate
    d = cosim.Diagram()
    d.add(Constant("c", value=2.0))
    d.add(Integrator("i"))
    d.add(ZeroOrderHold("z", period=0.1, offset=0.05))
    d.connect("c.y", "i.u")
    d.connect("i.y", "z.u")
    plan = d.compile(fast=False)
    first = simulate(d, 0.3, plan=plan, output_interval=0.01)
    second = simulate(d, 0.3, plan=plan, output_interval=0.01)
    np.testing.assert_array_equal(first.data, second.data)
    assert np.all(first["z.y"][first.time < 0.05 - 1e-9] == 0.0)


def test_an_output_grid_that_does_not_divide_t_end_ends_at_t_end():
    r = oscillator().simulate(0.25, output_interval=0.1, fast=False)
    np.testing.assert_allclose(r.time, [0.0, 0.1, 0.2, 0.25])


def test_a_diagram_run_again_reuses_its_plan_and_rereads_the_parameters():
    d = oscillator()
    first = d.simulate(1.0, output_interval=0.1)
    plan = d._last_plan[1]
    again = d.simulate(1.0, output_interval=0.1)
    assert d._last_plan[1] is plan                     # nothing changed: the same plan
    np.testing.assert_array_equal(first.data, again.data)
    c = slice(3 + 4 + 2, 3 + 4 + 2 + 2)       # [n, m, q, A (2 x 2), B (2 x 1), C (1 x 2), D]
    d.blocks["osc"]._kernel.params[c] *= 2.0          # changed in place: read again
    doubled = d.simulate(1.0, output_interval=0.1)
    assert d._last_plan[1] is plan and plan.fused.params_version == 1
    np.testing.assert_allclose(doubled["osc.y"], 2.0 * first["osc.y"])


def test_a_changed_diagram_or_a_failed_run_gets_a_new_plan():
    d = oscillator()
    d.simulate(0.5)
    plan = d._last_plan[1]
    d.add(Gain("g", k=2.0))
    d.connect("osc.y", "g.u")
    d.log("g.y")
    r = d.simulate(0.5)
    assert d._last_plan[1] is not plan and "g.y" in r
    d.blocks["g"] = Gain("g", k=3.0)                   # a block replaced: a new plan
    plan = d._last_plan[1]
    np.testing.assert_allclose(d.simulate(0.5)["g.y"], 1.5 * r["g.y"])
    assert d._last_plan[1] is not plan
    bad = cosim.Diagram("nan")
    bad.add(Constant("one", value=1.0))
    bad.add(Function("f", function=functions.not_finite_after_half_second))
    bad.connect("one.y", "f.u")
    with pytest.raises(SimulationError):
        bad.simulate(1.0, output_interval=0.1)
    assert "_last_plan" not in bad.__dict__             # not kept after a failure


def test_recording_keeps_rows_in_order_grows_and_truncates():
    from cosim.recording import Recording
    rec = Recording(2, capacity=2)
    rec.append(0.0, np.array([1.0, 2.0]))
    at, rows = rec.space(3)                 # beyond the capacity: the buffer grows
    assert len(rec) == 1                    # rows count once committed, not before
    at[:], rows[:] = [0.1, 0.2, 0.3], np.arange(6.0).reshape(3, 2)
    rec.commit(3)
    rec.append(0.4, np.array([9.0, 9.0]))
    assert len(rec) == 5 and rec.last_time() == 0.4
    times, data = rec.arrays()
    np.testing.assert_array_equal(times, [0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(data[:, 0], [1.0, 0.0, 2.0, 4.0, 9.0])
    rec.truncate(3)
    times, data = rec.arrays()
    np.testing.assert_array_equal(times, [0.0, 0.1, 0.2])
    assert len(rec) == 3 and rec.last_time() == 0.2
    rec.truncate(0)
    assert len(rec) == 0 and rec.arrays()[1].shape == (0, 2)


def test_a_wire_changed_in_place_gets_a_new_plan():
    d = cosim.Diagram()
    d.add(Constant("one", value=1.0))
    d.add(Constant("two", value=2.0))
    d.add(Integrator("i"))
    d.connect("one.y", "i.u")
    d.log("i.y")
    assert d.simulate(1.0)["i.y"][-1] == pytest.approx(1.0)
    d.connections[0].src = cosim.diagram.Ref.parse("two.y")      # the same Connection object
    assert d.simulate(1.0)["i.y"][-1] == pytest.approx(2.0)
