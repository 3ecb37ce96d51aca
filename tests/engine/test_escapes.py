"""Hostile input that used to crash, hang or pass: files that are not files, cycles, imports
that would run code, misbehaving callables, runs without progress, sizes beyond the limits."""
import os
import sys
import textwrap

import matplotlib
import numpy as np
import pytest

import cosim
from cosim import loader, registry
from cosim.block import MAX_ELEMENTS, Block
from cosim.errors import CosimError, DiagramError, ParameterError, SimulationError
from cosim_blocks import Constant, Function, Gain, Integrator, StateSpace, Step, Sum, ZeroOrderHold

ONE_BLOCK = '[blocks.c]\ntype = "Constant"\n'


def subsystem_file(tmp_path, target):
    path = tmp_path / "top.toml"
    path.write_text(f'[blocks.sub]\ntype = "Subsystem"\nfile = "{target}"\n')
    return path


def test_a_fifo_is_refused_without_opening_it(tmp_path):
    os.mkfifo(tmp_path / "pipe.toml")
    with pytest.raises(DiagramError, match="pipe.toml: the diagram file is not a regular file"):
        cosim.load(tmp_path / "pipe.toml")
    with pytest.raises(DiagramError, match="subsystem 'sub': .*pipe.toml: the subsystem file is not a regular file"):
        cosim.load(subsystem_file(tmp_path, "pipe.toml"))


def test_a_symlink_loop_and_a_device_are_refused(tmp_path):
    os.symlink(tmp_path / "loop.toml", tmp_path / "loop.toml")
    with pytest.raises(DiagramError, match="loop.toml: cannot read the diagram file"):
        cosim.load(tmp_path / "loop.toml")
    with pytest.raises(DiagramError, match="zero.toml: the diagram file is not a regular file"):
        os.symlink("/dev/zero", tmp_path / "zero.toml")
        cosim.load(tmp_path / "zero.toml")
    with pytest.raises(DiagramError, match="lies outside the diagram's folder"):
        cosim.load(subsystem_file(tmp_path, "zero.toml"))


def test_a_file_over_the_size_limit_is_refused(tmp_path, monkeypatch):
    path = tmp_path / "big.toml"
    path.write_text(ONE_BLOCK + "# padding\n" * 200)
    monkeypatch.setattr(loader, "MAX_FILE_BYTES", 1000)
    with pytest.raises(DiagramError, match=r"has \d+ bytes \(at most 1000\)"):
        cosim.load(path)


def test_a_subsystem_file_including_itself_by_another_path_is_a_cycle(tmp_path):
    (tmp_path / "sub").mkdir()
    os.symlink(tmp_path / "top.toml", tmp_path / "sub" / "alias.toml")
    with pytest.raises(DiagramError, match="subsystem 'sub' includes itself"):
        cosim.load(subsystem_file(tmp_path, "sub/../sub/alias.toml"))


def test_a_subsystem_file_below_the_folder_is_fine(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "k.toml").write_text(
        'outputs = {y = "c.y"}\n[blocks.c]\ntype = "Constant"\nvalue = 2.0\n')
    result = cosim.load(subsystem_file(tmp_path, "parts/k.toml")).simulate(t_end=0.1)
    assert result["sub/c.y"][-1] == 2.0


def test_deeply_nested_set_values_are_refused():
    value = 1.0
    for _ in range(10000):
        value = [value]
    with pytest.raises(DiagramError, match="--set c.value: values nest more than 32 levels"):
        cosim.load(os.path.join(os.path.dirname(__file__), "..", "..", "diagrams", "examples",
                                "msd_pid.toml"), {"c.value": value})


def test_a_module_is_not_imported_before_it_is_allowed(tmp_path, monkeypatch):
    (tmp_path / "evil.py").write_text("import pathlib\npathlib.Path('ran').touch()\n"
                                      "from cosim.block import Block\nclass X(Block):\n    pass\n")
    (tmp_path / "d.toml").write_text('[blocks.x]\ntype = "evil:X"\n')
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))      # as `python -m cosim` puts the cwd first
    with pytest.raises(DiagramError, match="module 'evil' is not allowed to be imported"):
        cosim.load("d.toml")
    assert "evil" not in sys.modules and not (tmp_path / "ran").exists()
    diagram = cosim.load("d.toml", allow_import=["evil"])
    assert type(diagram.blocks["x"]).__name__ == "X" and (tmp_path / "ran").exists()
    assert "evil" not in registry.allowed()             # allowed for that load only
    sys.modules.pop("evil", None)


def test_a_project_setting_allows_a_module(tmp_path, monkeypatch):
    (tmp_path / "mine.py").write_text("from cosim.block import Block\nclass Y(Block):\n"
                                      "    def setup(self):\n        self.add_output('y')\n")
    (tmp_path / "pyproject.toml").write_text('[tool.cosim]\nallow-import = ["mine"]\n')
    (tmp_path / "d.toml").write_text('[blocks.y]\ntype = "mine:Y"\n')
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert type(cosim.load("d.toml").blocks["y"]).__name__ == "Y"
    sys.modules.pop("mine", None)


def test_entry_points_register_block_types(tmp_path, monkeypatch):
    (tmp_path / "plugin_blocks.py").write_text(
        "from cosim.block import Block\nclass Doubler(Block):\n"
        "    def setup(self):\n        self.add_input('u')\n        self.add_output('y')\n"
        "    def output(self, t, x, d, u):\n        return (2 * u[0],)\n")
    info = tmp_path / "plugin_blocks-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: plugin-blocks\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[cosim.blocks]\nDoubler = plugin_blocks:Doubler\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.entry_points.cache_clear()
    try:
        cls = registry.resolve("Doubler")
        assert cls.__name__ == "Doubler"
    finally:
        registry.entry_points.cache_clear()
        sys.modules.pop("plugin_blocks", None)


@pytest.mark.parametrize("function, words", [
    ("raises", ["raised RuntimeError: the user's bug second line"]),
    ("exits", ["raised SystemExit: 3"]),
    ("returns_text", ["output 'y' needs 1 number(s)", "returned str"]),
    ("returns_three", ["output 'y' needs 1 number(s)", "shape (3,)"]),
])
def test_a_misbehaving_function_is_named_with_its_time(function, words):
    from tests.blocks import functions
    d = cosim.Diagram("f")
    d.add(Constant("c", value=1.0))
    d.add(Function("f", function=getattr(functions, function)))
    d.connect("c.y", "f.u")
    with pytest.raises(SimulationError) as info:
        d.simulate(t_end=0.1)
    message = str(info.value)
    assert message.startswith("block 'f' (Function) at t = 0 s: ") and "\n" not in message
    for word in words:
        assert word in message


class Chatter(Block):
    """dx/dt = -1 while the mode is up, +1 while down; the mode flips where x crosses 0."""

    def setup(self):
        self.add_output("y", feedthrough=False)
        self.add_states(1, [0.1])
        self.add_discrete_states([1.0])
        self.n_zero_crossings = 1

    def output(self, t, x, d, u):
        return (x.copy(),)

    def derivative(self, t, x, d, u):
        return np.array([-1.0 if d[0] > 0 else 1.0])

    def zero_crossings(self, t, x, d, u):
        return x.copy()

    def on_event(self, t, x, d, u):
        return x, -d


def test_a_chattering_block_stops_the_run_with_its_name():
    d = cosim.Diagram("chatter")
    d.add(Chatter("relay"))
    with pytest.raises(SimulationError, match=r"no progress at t = 0\.1.*block 'relay' chatters"):
        d.simulate(t_end=1.0, solver="RK45")


class LateStiff(Block):
    """dx/dt = -k (x - 1) with k = 1e13 1/s from t = 0.5 s on (0 before): stiff only later."""

    def setup(self):
        self.add_output("y", feedthrough=False)
        self.add_states(1, [0.0])

    def output(self, t, x, d, u):
        return (x.copy(),)

    def derivative(self, t, x, d, u):
        return -(1e13 if t > 0.5 else 0.0) * (x - 1.0)


def test_a_stiff_block_under_an_explicit_solver_is_refused_with_its_name():
    d = cosim.Diagram("stiff")
    d.add(Step("u"))
    d.add(StateSpace("fast", A=[[-1e13]], B=[[1e13]], C=[[1.0]], D=[[0.0]]))
    d.connect("u.y", "fast.u")
    with pytest.raises(SimulationError, match=r"solver RK45 on a stiff diagram \(fastest mode "
                                              r"1e\+13 1/s in block 'fast'"):
        d.simulate(t_end=1.0, solver="RK45", fast=False)


def test_a_block_that_turns_stiff_under_an_explicit_solver_stops_with_its_name():
    d = cosim.Diagram("late")
    d.add(LateStiff("fast"))
    with pytest.raises(SimulationError, match=r"no progress .* steps in a row below .*"
                                              r"block 'fast'"):
        d.simulate(t_end=1.0, solver="RK45", fast=False)


@pytest.mark.parametrize("options, words", [
    ({"rtol": float("nan")}, "'rtol' must be a finite number > 0, got nan"),
    ({"atol": float("inf")}, "'atol' must be a finite number > 0, got inf"),
    ({"output_interval": float("nan")}, "'output_interval' must be a finite number > 0"),
    ({"output_interval": 1e-12}, "gives 1e+12 rows"),
    ({"t_end": float("inf")}, "'t_end' must be a finite number > 0, got inf"),
    ({"rtol": "1e-3"}, "'rtol' must be a number, got '1e-3'"),
])
def test_degenerate_settings_from_python(options, words):
    d = cosim.Diagram("c")
    d.add(Constant("c"))
    with pytest.raises(CosimError, match=words.replace("(", r"\(").replace("+", r"\+")):
        d.simulate(**options)


def test_a_sample_period_with_too_many_hits_is_refused():
    d = cosim.Diagram("fast sampler")
    d.add(Constant("c"))
    d.add(ZeroOrderHold("hold", period=1e-12))
    d.connect("c.y", "hold.u")
    with pytest.raises(CosimError, match=r"block 'hold': sample time: period 1e-12 s gives 1e\+12 "
                                         r"sample hits"):
        d.simulate(t_end=1.0)


def test_sizes_beyond_the_limit_are_refused_before_allocating():
    with pytest.raises(ParameterError, match=f"1000001 values \\(at most {MAX_ELEMENTS}\\)"):
        Constant("c", value=np.zeros(MAX_ELEMENTS + 1))
    with pytest.raises(ParameterError, match="parameter 'n': must be <= 1000000"):
        Gain("g", n=10**9)
    with pytest.raises(ParameterError, match="parameter 'n': must be an integer"):
        Gain("g", n=1e9)


def test_parameter_units_are_checked_against_the_unit_parameter():
    assert Step("s", final={"value": 50, "unit": "deg"}, unit="rad").final == pytest.approx(
        np.radians(50))
    assert Step("s", final={"value": 20, "unit": "degC"}, unit="K").final == pytest.approx(293.15)
    assert Step("s", final={"value": 2, "unit": "kN"}).final == 2000.0     # no unit: SI
    with pytest.raises(ParameterError, match="cannot convert 'm' to 'rad/s'"):
        Step("s", final={"value": 1, "unit": "m"}, unit="rad/s")


def test_unit_ports_of_the_linear_blocks_and_the_unitless_warning():
    d = cosim.Diagram("units")
    d.add(Step("f", unit="N"))
    d.add(StateSpace("plant", A=[[-1.0]], B=[[1.0]], C=[[1.0]], input_unit="N",
                     output_unit="m"))
    d.add(Integrator("pos", input_unit="m/s", unit="m"))
    d.add(Gain("k"))
    d.add(Sum("s", signs="+", unit="m"))
    d.connect("f.y", "plant.u")
    d.connect("plant.y", "k.u")
    d.connect("k.y", "pos.u")
    d.connect("pos.y", "s.u1")
    warnings = d.check().warnings
    assert "'k.y' has no unit but 'pos.u' expects 'm/s'" in warnings
    assert d.blocks["plant"].output_port("y").unit == "m"


def test_plot_never_switches_the_backend(tmp_path):
    d = cosim.Diagram("c")
    d.add(Step("s", unit="m"))
    result = d.simulate(t_end=1.0)
    backend = matplotlib.get_backend()
    fig = result.plot(tmp_path / "s.png", overlay=True)
    assert matplotlib.get_backend() == backend and (tmp_path / "s.png").stat().st_size > 0
    assert fig.axes[0].get_ylabel() == "[m]"
    html = result._repr_html_()
    assert "<td>s.y</td><td>m</td>" in html


def test_function_ports_need_names_and_whole_widths():
    from tests.blocks import functions
    with pytest.raises(ParameterError, match=r"port name 'a\\nb'"):
        Function("f", function=functions.scaled_time, inputs={"a\nb": 1})
    with pytest.raises(ParameterError, match="whole number .* got 2.5"):
        Function("f", function=functions.scaled_time, inputs={"u": 2.5})
