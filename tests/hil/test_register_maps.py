"""The HIL block speaks any register map: a one-axis drive (maps/drive.toml, served by
drive.py in this process) next to the NI axes; broken maps are refused with file and line."""
import math
import os
import pathlib
import re

import numpy as np
import pytest

from cosim_blocks.sources import Constant, Step
from cosim.diagram import Diagram
from cosim.errors import CosimError, DiagramError, ParameterError, SimulationError
from cosim.hil.block import HIL
from cosim.hil.regmap import load_map
from cosim_blocks.robot.axes import NI_AXES_MAP
from cosim_blocks.robot.axes.process import free_port

from .drive import Drive, DriveServer

HERE = pathlib.Path(__file__).parent
DRIVE_MAP = HERE / "maps" / "drive.toml"
BROKEN = HERE.parent / "data" / "broken" / "hil_maps"


@pytest.fixture
def drive():
    server = DriveServer(free_port(), Drive(x0=0.001))
    yield server
    server.stop()


def drive_diagram(port, source, **hil):
    d = Diagram("drive")
    d.add(source)
    d.add(Constant("fan", value=1.0))
    d.add(HIL("hil", map=str(DRIVE_MAP), port=port, rate=50.0, **hil))
    d.connect("ref.y", "hil.x_ref")
    d.connect("fan.y", "hil.fan")
    d.log("hil.x", "hil.v", "hil.temperature", "hil.ready", "hil.limit", "hil.period", "hil.missed", "ref.y")
    return d


def test_the_block_takes_its_ports_and_units_from_the_map():
    block = HIL("hil", map=str(DRIVE_MAP))
    assert [(p.name, p.size, p.unit) for p in block.inputs] == [("x_ref", 1, "m"), ("fan", 1, None)]
    assert [(p.name, p.unit) for p in block.outputs] == [("x", "m"), ("v", "m/s"), ("temperature", "K"),
                                                         ("ready", None), ("limit", None), ("period", "s"),
                                                         ("late", "1"), ("missed", "1")]
    axes = HIL("hil", map=NI_AXES_MAP)
    assert [(p.name, p.size, p.unit) for p in axes.inputs] == [("qm_ref", 3, "rad")]
    assert [p.name for p in axes.outputs][:2] == ["qm", "qmd"]


def test_a_step_on_the_one_axis_drive(drive):
    source = Step("ref", step_time=0.2, initial=0.001, final=0.011, unit="m")
    result = drive_diagram(drive.port, source).simulate(t_end=0.8)
    x = result["hil.x"]
    at = np.searchsorted(result.time, 0.18)
    assert x[at] == pytest.approx(0.001, abs=2e-6)
    assert x[-1] == pytest.approx(0.011, abs=2e-5)           # 0.6 s = 12 time constants later
    assert result["hil.v"].max() > 0.05                         # 0.01 m / 0.05 s at the step
    assert result["hil.temperature"][-1] == pytest.approx(293.15)   # 200 * 0.1 + 273.15 K
    assert result["hil.ready"][0] == 0 and result["hil.ready"][-1] == 1  # a bit of the status word
    assert result["hil.limit"][0] == 0 and result["hil.limit"][-1] == 1  # a coil, read
    assert drive.drive.fan                                               # a coil, written
    # the map's sequences: start (fault_reset, shutdown), enable (switch_on), finish (shutdown)
    assert drive.drive.commands == [128, 6, 15, 6]
    assert drive.drive.refused == 0 and drive.drive.heartbeat < 256   # heartbeat modulo 256 wrapped


def test_the_safe_start_refuses_a_far_first_setpoint_on_the_drive(drive):
    source = Constant("ref", value=0.05, unit="m")
    with pytest.raises(SimulationError) as err:
        drive_diagram(drive.port, source).simulate(t_end=0.5)
    message = str(err.value)
    assert "will not enable at t = 0 s" in message and "x_ref[1] = 0.05 m is 0.049 m" in message
    assert "start_tolerance 0.002 m" in message and "joint move" in message and "\n" not in message
    assert 15 not in drive.drive.commands                       # never enabled


def test_a_value_the_register_cannot_hold_is_refused_before_it_is_sent(drive):
    source = Step("ref", step_time=0.1, initial=0.001, final=5000.0, unit="m")   # > int32 um
    with pytest.raises(SimulationError, match=r"TARGET = 5000 m does not fit a int32"):
        drive_diagram(drive.port, source, start_tolerance=math.inf).simulate(t_end=0.5)
    assert drive.drive.refused == 0


def test_the_ni_map_file_gives_the_emulators_registers():
    from cosim_blocks.robot.axes import registers as R
    regmap = load_map(NI_AXES_MAP)
    assert [(r.name, r.address) for r in R.REGISTERS] == sorted(
        ((r.name, r.address) for r in regmap.registers.values()), key=lambda item: item[1])
    assert regmap.encode(regmap.registers["QM_REF[1]"], 1.0) == [0x3F80, 0x0000]
    drive = load_map(DRIVE_MAP)
    words = drive.encode(drive.registers["TARGET"], 0.070000)          # 70000 um, low word first
    assert words == [70000 & 0xFFFF, 70000 >> 16]
    assert drive.decode(drive.registers["TARGET"], words) == pytest.approx(0.07)


def broken_maps():
    for path in sorted(BROKEN.glob("*.toml")):
        expected = re.search(r"^# expect: (.*)$", path.read_text(), re.M).group(1)
        yield pytest.param(path, expected, id=path.stem)


@pytest.mark.parametrize("path, expected", list(broken_maps()))
def test_a_broken_map_is_refused_with_file_and_line(path, expected):
    with pytest.raises(DiagramError) as err:
        load_map(path)
    assert str(err.value) == f"{path}:{expected}"


def test_a_broken_map_in_a_diagram_is_one_error_line(tmp_path):
    import subprocess
    import sys
    diagram = tmp_path / "d.toml"
    diagram.write_text(f'connections = ["ref.y -> hil.x_ref"]\n[blocks.ref]\ntype = "Constant"\nvalue = 0.0\n'
                       f'[blocks.hil]\ntype = "HIL"\nmap = "{BROKEN / "overlap.toml"}"\n')
    run = subprocess.run([sys.executable, "-m", "cosim", "check", str(diagram)], capture_output=True, text=True)
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert f"{BROKEN / 'overlap.toml'}:" in run.stderr and "overlaps" in run.stderr


@pytest.mark.parametrize("values, match", [
    ({"timeout": math.inf}, "'timeout': must be a finite number"),
    ({"max_stall": math.inf}, "'max_stall'"),
    ({}, "'map': give the device's register map"),
    ({"map": NI_AXES_MAP, "start_tolerance": "far"}, "'start_tolerance'"),
])
def test_bad_parameters_are_named(values, match):
    with pytest.raises((ParameterError, CosimError), match=match):
        HIL("hil", **values)


@pytest.mark.parametrize("kind", ["fifo", "device", "huge"])
def test_a_map_that_is_a_fifo_a_device_or_too_large(tmp_path, kind):
    """A FIFO or /dev/zero as the register map was read for ever; any size was read whole."""
    path = {"device": "/dev/zero"}.get(kind, str(tmp_path / "map.toml"))
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "huge":
        with open(path, "wb") as fh:
            fh.truncate(2**20 + 1)
    message = "has 1048577 bytes (at most 1048576)" if kind == "huge" else "is not a regular file"
    with pytest.raises(DiagramError, match=re.escape(f"{path}: the register map {message}")):
        load_map(path)
