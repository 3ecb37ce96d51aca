"""--set BLOCK.PARAM=VALUE items: TOML literals, else plain arithmetic strings."""
import math
import re

import pytest

from cosim.cli import main, parse_sets
from cosim.errors import CosimError


def test_values_are_toml_literals_or_arithmetic_strings():
    sets = parse_sets(["pid.kp=2.5", "step.final=[1, 2]", 'step.final2={value = 50, unit = "deg"}',
                       "g.k=2*pi", "sub/pid.ki=3"])
    assert sets == {"pid.kp": 2.5, "step.final": [1, 2],
                    "step.final2": {"value": 50, "unit": "deg"}, "g.k": "2*pi", "sub/pid.ki": 3}


@pytest.mark.parametrize("item", ["pidkp=1", "pid.kp"])
def test_malformed_items(item):
    with pytest.raises(CosimError, match="write BLOCK.PARAM=VALUE"):
        parse_sets([item])


def test_an_arithmetic_override_reaches_the_block(tmp_path, capsys):
    path = tmp_path / "d.toml"
    path.write_text('[blocks.c]\ntype = "Constant"\nvalue = 1.0\n')
    assert main(["run", str(path), "--set", "c.value=pi/4", "--t-end", "0.1", "--quiet"]) == 0
    assert '"c.y": ' + repr(math.pi / 4) in capsys.readouterr().out
    assert main(["run", str(path), "--set", "c.value=pi/", "--quiet"]) == 2
    assert "error: " in capsys.readouterr().err


@pytest.mark.parametrize("value, why", [
    ("1e400", "the value overflows a double"), ("-1e400", "the value overflows a double"),
    ("[1, 1e400]", "the value overflows a double"), ("{value = 1e999}", "the value overflows"),
    ("1e308*10", "the value overflows a double"), ("nan", r"not a number \(NaN\)"),
    ("[0, -nan]", r"not a number \(NaN\)"), ("inf - inf", r"not a number \(NaN\)"),
    (str(2**63), "the integer does not fit in 64 bits")])
def test_an_override_that_overflows_or_is_nan_is_refused_naming_the_parameter(value, why):
    """Issue 24: --set pid.kp=1e400 was taken, and the run's error named the first logged
    column."""
    with pytest.raises(CosimError, match=rf"^--set pid\.kp={re.escape(value)}: {why}"):
        parse_sets([f"pid.kp={value}"])


def test_inf_spelled_out_and_big_finite_values_are_taken():
    assert parse_sets(["s.upper=inf", "s.lower=-inf", "g.k=1.7e308", f"n.n={2**63 - 1}",
                       "g.k2=2*inf"]) == {"s.upper": math.inf, "s.lower": -math.inf,
                                         "g.k": 1.7e308, "n.n": 2**63 - 1, "g.k2": "2*inf"}


def test_the_command_line_refuses_an_overflowing_override_in_one_line(tmp_path, capsys):
    path = tmp_path / "d.toml"
    path.write_text('log = ["c.y"]\n[blocks.c]\ntype = "Constant"\nvalue = 1.0\n')
    assert main(["run", str(path), "--set", "c.value=1e400", "--out", str(tmp_path / "o.csv"),
                 "--quiet"]) == 2
    assert capsys.readouterr().err == "error: --set c.value=1e400: the value overflows a double " \
                                      "(at most about 1.8e308)\n"
    assert not (tmp_path / "o.csv").exists()
