"""A loop through a block with one state output and one feedthrough output is not algebraic:
the block is evaluated early for its state output, then again for all its outputs."""
import numpy as np
import pytest

import cosim
from cosim_blocks.math import Gain
from cosim.block import Block
from cosim.errors import DiagramError


class Oscillator(Block):
    """x'' = -x + F; outputs pos (a state, no feedthrough) and acc (feedthrough from F)."""

    def setup(self):
        self.add_input("F")
        self.add_output("pos", feedthrough=False)
        self.add_output("acc", feedthrough=["F"])
        self.add_states(2, [1.0, 0.0])

    def output(self, t, x, d, u):
        return (x[:1].copy(), -x[:1] + u[0])

    def derivative(self, t, x, d, u):
        return np.array([x[1], -x[0] + u[0][0]])


def loop(through):
    d = cosim.Diagram("loop")
    d.add(Oscillator("o"))
    d.add(Gain("k", k=-0.5))
    d.connect(f"o.{through}", "k.u")
    d.connect("k.y", "o.F")
    d.log("o.pos", "o.acc")
    return d


def test_loop_through_the_state_output_runs_and_is_exact():
    result = loop("pos").simulate(t_end=2.0, rtol=1e-10, atol=1e-12, output_interval=0.25)
    w = np.sqrt(1.5)                      # x'' = -1.5 x
    np.testing.assert_allclose(result["o.pos"], np.cos(w * result.time), atol=1e-8)
    np.testing.assert_allclose(result["o.acc"], -1.5 * np.cos(w * result.time), atol=1e-8)


def test_the_block_is_evaluated_early_then_in_full():
    plan = loop("pos").compile()
    passes = [(e.name, e.only) for e in plan.order]
    assert passes.index(("o", (0,))) < passes.index(("k", None)) < passes.index(("o", None))
    assert [e.name for e in plan.entries].count("o") == 1        # one block, one state layout


def test_loop_through_the_feedthrough_output_is_still_algebraic():
    with pytest.raises(DiagramError, match="algebraic loop.*o -> k -> o|algebraic loop.*k -> o -> k"):
        loop("acc").compile()
