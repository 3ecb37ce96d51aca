"""A subsystem gives the same result as its inlined diagram, defined inline or in its own file."""
import textwrap

import numpy as np
import pytest

import cosim
from cosim.errors import DiagramError

SIM = """
[simulation]
t_end = 3.0
rtol = 1e-9
atol = 1e-12
output_interval = 0.05
fast = false
"""

PLANT = """
[blocks.ref]
type = "Step"
step_time = 0.2

[blocks.plant]
type = "TransferFunction"
num = [2.0]
den = [1.0, 1.2, 2.0]
"""

CONTROLLER_BLOCKS = """
[{prefix}blocks.err]
type = "Sum"
signs = "+-"

[{prefix}blocks.pid]
type = "PID"
kp = 1.0
ki = 0.8
kd = 0.2
N = 50.0
"""

FLAT_HEAD = """
connections = ["ref.y -> err.u1", "plant.y -> err.u2", "err.y -> pid.e", "pid.y -> pid_gain.u",
               "pid_gain.y -> plant.u"]
log = ["plant.y", "pid_gain.y"]
"""

FLAT = FLAT_HEAD + SIM + PLANT + CONTROLLER_BLOCKS.format(prefix="") + """
[blocks.pid_gain]
type = "Gain"
k = 1.5
"""

SUB_HEAD = """
connections = ["ref.y -> ctrl.r", "plant.y -> ctrl.y", "ctrl.u -> plant.u"]
log = ["plant.y", "ctrl.u"]
"""

INNER = """
inputs = {r = "err.u1", y = "err.u2"}
outputs = {u = "gain.y"}
connections = ["err.y -> pid.e", "pid.y -> gain.u"]
"""


def write(path, text):
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def flat_result(tmp_path):
    return cosim.load(write(tmp_path / "flat.toml", FLAT)).simulate()


def compare(result, flat_result):
    np.testing.assert_allclose(result.time, flat_result.time)
    np.testing.assert_allclose(result["plant.y"], flat_result["plant.y"], rtol=1e-12, atol=1e-14)
    u = result[[c for c in result.columns if c != "plant.y"][0]]
    np.testing.assert_allclose(u, flat_result["pid_gain.y"], rtol=1e-12, atol=1e-14)


def test_inline_subsystem_equals_the_flat_diagram(tmp_path, flat_result):
    text = SUB_HEAD + SIM + PLANT + """
[blocks.ctrl]
type = "Subsystem"
diagram = "pi"
set = {"gain.k" = 1.5}

[subsystems.pi]
""" + INNER + CONTROLLER_BLOCKS.format(prefix="subsystems.pi.") + """
[subsystems.pi.blocks.gain]
type = "Gain"
"""
    diagram = cosim.load(write(tmp_path / "inline.toml", text))
    assert sorted(diagram.check().blocks) == ["ctrl/err", "ctrl/gain", "ctrl/pid", "plant", "ref"]
    compare(diagram.simulate(), flat_result)


def test_subsystem_from_a_file_equals_the_flat_diagram(tmp_path, flat_result):
    (tmp_path / "parts").mkdir()
    write(tmp_path / "parts" / "pi.toml", INNER + CONTROLLER_BLOCKS.format(prefix="") + """
[blocks.gain]
type = "Gain"
k = 1.5
""")
    text = SUB_HEAD + SIM + PLANT + """
[blocks.ctrl]
type = "Subsystem"
file = "parts/pi.toml"
"""
    compare(cosim.load(write(tmp_path / "top.toml", text)).simulate(), flat_result)


def test_inner_parameter_override_with_a_path(tmp_path, flat_result):
    write(tmp_path / "pi.toml", INNER + CONTROLLER_BLOCKS.format(prefix="") + """
[blocks.gain]
type = "Gain"
k = 99.0
""")
    text = SUB_HEAD + SIM + PLANT + """
[blocks.ctrl]
type = "Subsystem"
file = "pi.toml"
"""
    diagram = cosim.load(write(tmp_path / "top.toml", text), {"ctrl/gain.k": 1.5})
    compare(diagram.simulate(), flat_result)


def test_python_subsystem_equals_its_inlined_blocks():
    from blocks.continuous import Integrator
    from blocks.math import Gain, Sum
    from blocks.sources import Sine

    def add_inner(d, prefix=""):
        d.add(Sum(prefix + "s", signs="+-"))
        d.add(Integrator(prefix + "i"))
        d.add(Gain(prefix + "k", k=3.0))
        d.connect(prefix + "s.y", prefix + "k.u")
        d.connect(prefix + "k.y", prefix + "i.u")
        d.connect(prefix + "i.y", prefix + "s.u2")

    inner = cosim.Diagram("lag")
    add_inner(inner)
    inner.inport("u", "s.u1")
    inner.outport("y", "i.y")
    nested = cosim.Diagram("nested")
    nested.add(cosim.Subsystem("lag", inner))
    nested.inport("u", "lag.u")
    nested.outport("y", "lag.y")
    top = cosim.Diagram("top")
    top.add(Sine("src", frequency=0.5))
    top.add(cosim.Subsystem("outer", nested))
    top.connect("src.y", "outer.u")
    top.log("outer.y")
    flat = cosim.Diagram("flat")
    flat.add(Sine("src", frequency=0.5))
    add_inner(flat, "in_")
    flat.connect("src.y", "in_s.u1")
    flat.log("in_i.y")
    a = top.simulate(2.0, output_interval=0.1, fast=False)
    b = flat.simulate(2.0, output_interval=0.1, fast=False)
    assert a.columns == ["outer/lag/i.y"]
    np.testing.assert_allclose(a["outer/lag/i.y"], b["in_i.y"], rtol=1e-12, atol=1e-14)


def test_a_subsystem_including_itself_is_an_error(tmp_path):
    write(tmp_path / "self.toml", """
inputs = {u = "g.u"}
outputs = {y = "g.y"}
[blocks.g]
type = "Gain"
[blocks.again]
type = "Subsystem"
file = "self.toml"
""")
    with pytest.raises(DiagramError, match="subsystem 'again' includes itself"):
        cosim.load(tmp_path / "self.toml")
