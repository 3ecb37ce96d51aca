"""Evaluation order: a topological sort over direct-feedthrough edges, declaration order otherwise."""
import numpy as np

import cosim
from cosim_blocks.continuous import Integrator
from cosim_blocks.discrete import UnitDelay
from cosim_blocks.math import Gain, Sum
from cosim_blocks.sources import Constant


def order(diagram):
    return [e.name for e in diagram.compile(fast=False).entries]


def reversed_chain():
    d = cosim.Diagram("chain")
    d.add(Gain("g3", k=5.0))
    d.add(Gain("g2", k=3.0))
    d.add(Gain("g1", k=2.0))
    d.add(Constant("c", value=1.0))
    d.connect("g2.y", "g3.u")
    d.connect("g1.y", "g2.u")
    d.connect("c.y", "g1.u")
    return d


def test_feedthrough_chain_is_sorted_from_its_source():
    assert order(reversed_chain()) == ["c", "g1", "g2", "g3"]


def test_sorted_chain_has_its_values_from_the_first_sample():
    result = reversed_chain().simulate(0.1, fast=False)
    assert np.all(result["g3.y"] == 30.0)


def test_blocks_without_dependencies_keep_declaration_order():
    d = cosim.Diagram()
    for name in ("b", "a", "c"):
        d.add(Constant(name, value=1.0))
    assert order(d) == ["b", "a", "c"]


def test_output_without_feedthrough_is_computed_before_its_input():
    # the integrator's output depends on its state only, so it may come before its driver
    d = cosim.Diagram()
    d.add(Integrator("i", x0=2.0))
    d.add(Gain("g", k=-1.0))
    d.add(Sum("s", signs="++"))
    d.add(Constant("c", value=1.0))
    d.connect("i.y", "g.u")
    d.connect("g.y", "s.u1")
    d.connect("c.y", "s.u2")
    d.connect("s.y", "i.u")
    names = order(d)
    assert names.index("i") < names.index("g") < names.index("s")
    assert names.index("c") < names.index("s")
    result = d.simulate(1.0, rtol=1e-9, atol=1e-12, output_interval=0.25, fast=False)
    # x' = 1 - x, x(0) = 2
    np.testing.assert_allclose(result["i.y"], 1.0 + np.exp(-result.time), atol=1e-8)


def test_a_unit_delay_in_a_loop_is_not_an_algebraic_loop():
    # y[k] = u[k-1] with u = y + 1: y counts the samples
    d = cosim.Diagram()
    d.add(UnitDelay("z", period=0.1))
    d.add(Sum("s", signs="++"))
    d.add(Constant("one", value=1.0))
    d.connect("z.y", "s.u1")
    d.connect("one.y", "s.u2")
    d.connect("s.y", "z.u")
    d.log("z.y")
    result = d.simulate(1.0, output_interval=0.1, fast=False)
    np.testing.assert_allclose(result["z.y"], np.arange(11.0), atol=1e-12)


def test_subsystem_blocks_are_ordered_by_path():
    inner = cosim.Diagram("inner")
    inner.add(Gain("k", k=2.0))
    inner.inport("u", "k.u")
    inner.outport("y", "k.y")
    d = cosim.Diagram()
    d.add(Gain("after", k=1.0))
    d.add(cosim.Subsystem("sub", inner))
    d.add(Constant("c", value=1.0))
    d.connect("sub.y", "after.u")
    d.connect("c.y", "sub.u")
    assert order(d) == ["c", "sub/k", "after"]
