"""Parameters in diagram files: units converted to SI, plain arithmetic, --set overrides."""
import math
import textwrap

import numpy as np
import pytest

import cosim
from cosim.errors import DiagramError

BASE = """
connections = ["step.y -> g.u"]

[blocks.step]
type = "Step"
{step}

[blocks.g]
type = "Gain"
{gain}
"""


def load(tmp_path, step="", gain="", overrides=None):
    path = tmp_path / "d.toml"
    path.write_text(textwrap.dedent(BASE.format(step=step, gain=gain)))
    return cosim.load(path, overrides)


def test_degrees_are_converted_to_radians(tmp_path):
    d = load(tmp_path, step='final = {value = 50, unit = "deg"}')
    assert d.blocks["step"].final == pytest.approx(math.radians(50.0))


def test_vector_value_with_a_unit(tmp_path):
    d = load(tmp_path, step='final = {value = [50, 20, 40], unit = "deg"}', gain="n = 3")
    np.testing.assert_allclose(d.blocks["step"].final, np.radians([50.0, 20.0, 40.0]))


def test_unit_converted_to_the_parameter_unit(tmp_path):
    d = load(tmp_path, step='step_time = {value = 250, unit = "ms"}')
    assert d.blocks["step"].step_time == pytest.approx(0.25)
    result = d.simulate(0.5, output_interval=0.05, fast=False)
    np.testing.assert_array_equal(result["g.y"], np.where(result.time < 0.25 - 1e-9, 0.0, 1.0))


def test_unit_of_the_wrong_dimension_names_the_block_and_key(tmp_path):
    with pytest.raises(DiagramError) as info:
        load(tmp_path, step='step_time = {value = 2, unit = "m"}')
    message = str(info.value)
    assert "d.toml:6:" in message
    assert "block 'step'" in message and "parameter 'step_time'" in message
    assert "cannot convert 'm' to 's'" in message


def test_arithmetic_strings(tmp_path):
    d = load(tmp_path, step='final = "2*pi/3"', gain='k = ["sqrt(2)", "-1/4", "radians(90)"]')
    assert d.blocks["step"].final == pytest.approx(2 * math.pi / 3)
    np.testing.assert_allclose(d.blocks["g"].k, [math.sqrt(2), -0.25, math.pi / 2])


def test_arithmetic_strings_in_matrix_rows(tmp_path):
    d = load(tmp_path, gain='k = [["pi/2", 1.0], ["2**3", "-sqrt(4)"]]')
    np.testing.assert_allclose(d.blocks["g"].k, [[math.pi / 2, 1.0], [8.0, -2.0]])


def test_arithmetic_strings_never_run_code(tmp_path):
    with pytest.raises(DiagramError, match="is not plain arithmetic") as info:
        load(tmp_path, gain='k = "__import__(\'os\').getcwd()"')
    assert "parameter 'k'" in str(info.value)


def test_set_overrides_a_parameter(tmp_path):
    d = load(tmp_path, gain="k = 2.0", overrides={"g.k": 5.0, "step.final": "pi"})
    assert d.blocks["g"].k == 5.0
    assert d.blocks["step"].final == pytest.approx(math.pi)


def test_set_override_with_a_unit(tmp_path):
    d = load(tmp_path, overrides={"step.final": {"value": 90, "unit": "deg"}})
    assert d.blocks["step"].final == pytest.approx(math.pi / 2)


def test_set_of_an_unknown_parameter_or_block(tmp_path):
    with pytest.raises(DiagramError, match=r"--set g\.kk: block 'g' \(Gain\) has no parameter 'kk'"):
        load(tmp_path, overrides={"g.kk": 1.0})
    with pytest.raises(DiagramError, match=r"--set nope\.k: no such block parameter"):
        load(tmp_path, overrides={"nope.k": 1.0})


def test_simulation_settings_are_read(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent("""
        [simulation]
        t_end = 2.5
        solver = "DOP853"
        rtol = 1e-7
        output_interval = 0.5
        [blocks.c]
        type = "Constant"
        value = 1.0
        """))
    d = cosim.load(path)
    assert (d.settings.t_end, d.settings.solver, d.settings.rtol) == (2.5, "DOP853", 1e-7)
    result = d.simulate(fast=False)
    np.testing.assert_allclose(result.time, [0.0, 0.5, 1.0, 1.5, 2.0, 2.5])


FILE_BLOCK = """
[blocks.f]
type = "tests.engine.custom_blocks:FileConstant"
path = "data/values.txt"
{extra}
"""


def load_file_block(tmp_path, extra=""):
    (tmp_path / "data").mkdir(exist_ok=True)
    (tmp_path / "data" / "values.txt").write_text("1.5\n-2.0\n")
    path = tmp_path / "f.toml"
    path.write_text(FILE_BLOCK.format(extra=extra))
    return cosim.load(path, allow_import=["tests.engine"])


def test_path_parameters_are_relative_to_the_diagram_file(tmp_path, monkeypatch):
    monkeypatch.chdir("/")
    d = load_file_block(tmp_path, "scale = 2.0")
    assert d.blocks["f"].path == str(tmp_path / "data" / "values.txt")
    np.testing.assert_array_equal(d.simulate(0.1, fast=False)["f.y"][-1], [3.0, -4.0])


@pytest.mark.parametrize("extra, words", [
    ("scale = -1.0", ["parameter 'scale'", "must be >= 0.0, got -1.0"]),
    ("enabled = 1", ["parameter 'enabled'", "must be true or false"]),
    ("offsets = [1.0, 2.0, 3.0]", ["parameter 'offsets'", "needs 2 values, got 3"]),
    ("scale = true", ["parameter 'scale'", "must be a number"]),
])
def test_parameter_checks_name_the_file_line_block_and_key(tmp_path, extra, words):
    with pytest.raises(DiagramError) as info:
        load_file_block(tmp_path, extra)
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'f.toml'}:5: block 'f'")
    for word in words:
        assert word in message
