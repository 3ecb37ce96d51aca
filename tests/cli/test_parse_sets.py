"""--set BLOCK.PARAM=VALUE items: TOML literals, else plain arithmetic strings."""
import math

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
