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
    assert result.columns == ["plant.y", "ctrl.u"]        # a subsystem output keeps its name
    np.testing.assert_allclose(result["ctrl.u"], flat_result["pid_gain.y"], rtol=1e-12, atol=1e-14)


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
    from cosim_blocks.continuous import Integrator
    from cosim_blocks.math import Gain, Sum
    from cosim_blocks.sources import Sine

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
    top.log("outer/lag/i.y")
    a = top.simulate(2.0, output_interval=0.1, fast=False)
    b = flat.simulate(2.0, output_interval=0.1, fast=False)
    assert a.columns == ["outer.y", "outer/lag/i.y"]
    np.testing.assert_allclose(a["outer.y"], b["in_i.y"], rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(a["outer/lag/i.y"], a["outer.y"])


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


TWO_INSTANCES = """
connections = ["src.y -> a.u", "src.y -> b.u"]
log = ["a.y", "b.y"]

[blocks.src]
type = "Constant"
value = 2.0

[blocks.a]
type = "Subsystem"
diagram = "scale"
set = {"k.k" = 3.0}

[blocks.b]
type = "Subsystem"
diagram = "scale"

[subsystems.scale]
inputs = {u = "k.u"}
outputs = {y = "k.y"}

[subsystems.scale.blocks.k]
type = "Gain"
k = 5.0
"""


def test_two_instances_of_one_subsystem_are_independent(tmp_path):
    result = cosim.load(write(tmp_path / "two.toml", TWO_INSTANCES)).simulate(0.1, fast=False)
    assert result["a.y"][-1] == 6.0 and result["b.y"][-1] == 10.0


def test_a_command_line_override_beats_the_subsystems_set(tmp_path):
    diagram = cosim.load(write(tmp_path / "two.toml", TWO_INSTANCES), {"a/k.k": 0.5, "b/k.k": 1.0})
    result = diagram.simulate(0.1, fast=False)
    assert result["a.y"][-1] == 1.0 and result["b.y"][-1] == 2.0


def test_subsystem_outputs_are_logged_under_their_own_names():
    from cosim_blocks.math import Gain
    from cosim_blocks.sources import Constant
    inner = cosim.Diagram("inner")
    inner.add(Gain("g", k=[1.0, 2.0, 3.0], output_unit="m"))
    inner.inport("u", "g.u")
    inner.outport("y", "g.y")
    inner.outport("second", "g.y[2]")
    d = cosim.Diagram()
    d.add(Constant("c", value=[1.0, 1.0, 1.0]))
    d.add(cosim.Subsystem("sub", inner))
    d.connect("c.y", "sub.u")
    d.log("sub.y", "sub.second", "sub.y[3]", "sub/g.y[1]")
    r = d.simulate(0.1, fast=False)
    assert r.columns == ["sub.y[1]", "sub.y[2]", "sub.y[3]", "sub.second", "sub/g.y[1]"]
    np.testing.assert_array_equal(r["sub.y"][-1], [1.0, 2.0, 3.0])
    assert r["sub.second"][-1] == 2.0 and r["sub/g.y[1]"][-1] == 1.0
    assert r.units["sub.y"] == "m" and r.units["sub.second"] == "m"


def test_an_error_inside_a_subsystem_file_names_both_files(tmp_path):
    write(tmp_path / "inner.toml", """
inputs = {e = "kx.u"}
outputs = {u = "k.y"}
[blocks.k]
type = "Gain"
""")
    write(tmp_path / "outer.toml", """
[blocks.ctrl]
type = "Subsystem"
file = "inner.toml"
""")
    with pytest.raises(DiagramError) as info:
        cosim.load(tmp_path / "outer.toml")
    assert str(info.value) == (f"{tmp_path / 'outer.toml'}:2: {tmp_path / 'inner.toml'}: "
                               f"unknown block 'kx' in 'kx.u'")
