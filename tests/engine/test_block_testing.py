"""cosim.testing: run_block (one block alone) and check_declarations (on mis-declared blocks)."""
import numpy as np
import pytest

import cosim
from cosim_blocks.continuous import Integrator, TransferFunction
from cosim_blocks.discrete import ZeroOrderHold
from cosim_blocks.math import Gain, Sum
from cosim_blocks.sources import Constant, Sine
from cosim.block import Block, Discrete
from cosim.errors import DiagramError
from cosim.testing import check_declarations, run_block

T = np.linspace(0.0, 1.0, 11)


# -- run_block ---------------------------------------------------------------------------

def test_inputs_by_name_in_order_or_single():
    s = Sum("s", signs="+-")
    by_name = run_block(s, T, {"u1": lambda t: 2 * t, "u2": np.ones(T.size)})
    in_order = run_block(s, T, [lambda t: 2 * t, np.ones(T.size)])
    np.testing.assert_allclose(by_name["y"], 2 * T - 1)
    np.testing.assert_array_equal(by_name["y"], in_order["y"])
    single = run_block(Gain("g", k=3.0), T, T ** 2)
    np.testing.assert_allclose(single["y"], 3 * T ** 2)


def test_array_signals_are_interpolated_between_their_samples():
    # an integrator of u sampled on t: linear interpolation makes the integral exact for u = t
    run = run_block(Integrator("i"), T, T.copy())
    np.testing.assert_allclose(run["y"], T ** 2 / 2, atol=1e-10)


def test_vector_signal_arrays_and_outputs():
    u = np.column_stack([T, -T])
    run = run_block(Gain("g", k=[[1.0, 1.0], [1.0, -1.0], [2.0, 0.0]]), T, u)
    assert run["y"].shape == (T.size, 3)
    np.testing.assert_allclose(run["y"], np.column_stack([0 * T, 2 * T, 2 * T]))


def test_states_and_x0_override():
    run = run_block(Integrator("i", x0=1.0), T, lambda t: 1.0, x0=[5.0])
    np.testing.assert_allclose(run.states[:, 0], 5.0 + T)
    assert run.discrete.shape == (T.size, 0)


def test_breaks_make_a_jumping_input_integrate_exactly():
    def u(t):
        return 1.0 if t < 0.35 else -2.0

    exact = np.where(T < 0.35, T, 0.35 - 2.0 * (T - 0.35))
    with_break = run_block(Integrator("i"), T, u, breaks=[0.35])
    np.testing.assert_allclose(with_break["y"], exact, atol=1e-12)
    stepped_over = run_block(Integrator("i"), T, u, rtol=1e-3, atol=1e-6)
    assert np.max(np.abs(stepped_over["y"] - exact)) > 1e-9


def test_time_events_of_the_block_are_left_limits():
    class StepIntegrator(Integrator):
        """x' = u + a unit step at 0.35 s, told as a time event."""

        def derivative(self, t, x, d, u):
            return u[0] + (1.0 if t >= 0.35 else 0.0)

        def next_time_event(self, t):
            return 0.35 if t < 0.35 else np.inf

        def kernel(self):
            return None

        def output(self, t, x, d, u):
            return (x.copy(),)

    run = run_block(StepIntegrator("si"), T, lambda t: 0.0)
    np.testing.assert_allclose(run["y"], np.maximum(T - 0.35, 0.0), atol=1e-12)


def test_run_block_agrees_with_the_engine():
    tf = dict(num=[1.0, 3.0], den=[1.0, 2.0, 5.0])
    run = run_block(TransferFunction("tf", **tf), T, lambda t: np.sin(2 * np.pi * 1.5 * t))
    d = cosim.Diagram()
    d.add(Sine("src", frequency=1.5))
    d.add(TransferFunction("tf", **tf))
    d.connect("src.y", "tf.u")
    result = d.simulate(1.0, rtol=1e-10, atol=1e-12, output_interval=0.1, fast=False)
    np.testing.assert_allclose(run["y"], result["tf.y"], atol=1e-8)


def test_sampled_and_constant_blocks():
    run = run_block(ZeroOrderHold("z", period=0.3), T, lambda t: t)
    np.testing.assert_allclose(run["y"], 0.3 * np.floor(T / 0.3 + 1e-9))
    const = run_block(Constant("c", value=[1.0, 2.0]), T)
    assert np.all(const["y"] == [1.0, 2.0])


@pytest.mark.parametrize("call, words", [
    (lambda: run_block(Gain("g"), T, {"v": T}), "no input 'v'"),
    (lambda: run_block(Sum("s"), T, {"u1": T}), "no signal for input 'u2'"),
    (lambda: run_block(Sum("s"), T, [T]), "1 signal(s) for 2 input(s)"),
    (lambda: run_block(Gain("g"), T, np.ones(3)), "len(t) x 1 values"),
    (lambda: run_block(Gain("g", k=1.0, n=2), T, lambda t: [1.0, 2.0, 3.0]), "3 values for 2"),
    (lambda: run_block(Gain("g"), T[::-1], T), "strictly increasing"),
    (lambda: run_block(Integrator("i"), T, T, x0=[1.0, 2.0]), "x0 has 2 values"),
])
def test_run_block_errors(call, words):
    with pytest.raises(DiagramError) as info:
        call()
    assert words in str(info.value)


# -- check_declarations on deliberately mis-declared blocks --------------------------------

class HiddenFeedthrough(Block):
    """Declares y without feedthrough, but y = x + u."""

    def setup(self):
        self.add_input("u")
        self.add_output("y", feedthrough=False)
        self.add_states(1)

    def output(self, t, x, d, u):
        return (x + u[0],)

    def derivative(self, t, x, d, u):
        return -x


class NeedlessFeedthrough(Block):
    """Declares y with feedthrough, but y = x only."""

    def setup(self):
        self.add_input("u")
        self.add_output("y", feedthrough=True)
        self.add_states(1, x0=[0.5])

    def output(self, t, x, d, u):
        return (2 * x,)

    def derivative(self, t, x, d, u):
        return u[0] - x


class PartlyDeclared(Block):
    """y is declared to depend on a only, but it uses b too; z uses nothing."""

    def setup(self):
        self.add_input("a")
        self.add_input("b", 2)
        self.add_output("y", feedthrough=["a"])
        self.add_output("z", feedthrough=False)

    def output(self, t, x, d, u):
        return (u[0] + u[1][1], np.array([1.0]))


class WrongSizes(Block):
    """Declares a 2-element output and one state, gives 3 elements and 2 derivatives."""

    def setup(self):
        self.add_input("u")
        self.add_output("y", 2, feedthrough=False)
        self.add_states(1)

    def output(self, t, x, d, u):
        return (np.zeros(3),)

    def derivative(self, t, x, d, u):
        return np.zeros(2)


class TooFewOutputs(Block):
    def setup(self):
        self.add_output("a", feedthrough=False)
        self.add_output("b", feedthrough=False)

    def output(self, t, x, d, u):
        return (np.zeros(1),)


class SampledPassThrough(Block):
    """A sampled block declared like a unit delay but giving its input at once (a ZOH)."""

    def setup(self):
        self.add_input("u")
        self.add_output("y", feedthrough=False)
        self.add_discrete_states([0.0])
        self.sample_time = Discrete(0.1)

    def output(self, t, x, d, u):
        return (u[0].copy(),)

    def update(self, t, x, d, u):
        return d


class BadUpdate(SampledPassThrough):
    def update(self, t, x, d, u):
        return np.zeros(2)


def test_hidden_feedthrough_is_an_error():
    report = check_declarations(HiddenFeedthrough("h"))
    assert not report.ok
    assert report.errors == ["block 'h' (HiddenFeedthrough): output 'y' is declared without direct "
                             "feedthrough from input 'u' but changes when only 'u' changes"]


def test_needless_feedthrough_is_a_warning():
    report = check_declarations(NeedlessFeedthrough("n"))
    assert report.ok
    assert len(report.warnings) == 1
    assert "output 'y' is declared with direct feedthrough from input 'u'" in report.warnings[0]


def test_feedthrough_per_input():
    report = check_declarations(PartlyDeclared("p"))
    assert len(report.errors) == 1 and "from input 'b'" in report.errors[0]
    assert report.warnings == []


def test_wrong_sizes_are_errors():
    report = check_declarations(WrongSizes("w"))
    assert any("output 'y' is declared with 2 element(s) but output() gave 3" in e
               for e in report.errors)
    assert any("derivative() gave 2 value(s) for 1 states" in e for e in report.errors)
    report = check_declarations(TooFewOutputs("few"))
    assert report.errors == ["block 'few' (TooFewOutputs): output() gave 1 value(s) for 2 "
                             "declared output(s)"]


def test_sampled_block_declarations():
    report = check_declarations(SampledPassThrough("s"))
    assert len(report.errors) == 1 and "declared without direct feedthrough" in report.errors[0]
    report = check_declarations(BadUpdate("b"))
    assert any("update() gave 2 value(s) for 1 discrete states" in e for e in report.errors)


def test_a_correct_block_passes_and_prints_so():
    report = check_declarations(Integrator("i"))
    assert report.ok and not report.warnings
    assert "agree" in str(report)
