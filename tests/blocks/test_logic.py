"""Typed sources (Constant and Step with a dtype), DataTypeConversion, Compare and Logic in diagrams."""
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.errors import DiagramError, ParameterError
from cosim.registry import resolve
from cosim_blocks.logic import Compare, DataTypeConversion, Logic
from cosim_blocks.sources import Constant, Sine, Step


def _y(block, *u):
    return block.output(0.0, None, None, tuple(np.atleast_1d(np.asarray(v, dtype=float)) for v in u))[0]


@pytest.mark.parametrize("rounding, expected", [
    ("round", [-3, -2, 2, 3, 2]), ("floor", [-3, -3, 1, 2, 2]), ("ceil", [-2, -2, 2, 3, 2]),
    ("fix", [-2, -2, 1, 2, 2]), ("nearest_even", [-2, -2, 2, 2, 2])])
def test_float_to_int_rounding_modes(rounding, expected):
    conv = DataTypeConversion("c", dtype="int", rounding=rounding, size=5)
    np.testing.assert_array_equal(_y(conv, [-2.5, -2.2, 1.5, 2.5, 2.0]), expected)


def test_conversions_saturate_and_cast():
    np.testing.assert_array_equal(_y(DataTypeConversion("c", dtype="uint8", size=3), [-4, 300, 7.4]),
                                  [0, 255, 7])
    np.testing.assert_array_equal(_y(DataTypeConversion("c", dtype="bool", size=3), [0, -0.1, 2]), [0, 1, 1])
    assert _y(DataTypeConversion("c", dtype="float32"), 0.1)[0] == float(np.float32(0.1))
    to_float = DataTypeConversion("c", dtype="float64", input_dtype="int")
    assert to_float.inputs[0].dtype == "int" and to_float.outputs[0].dtype == "float64"


@pytest.mark.parametrize("op, expected", [("<", [1, 0, 0]), ("<=", [1, 1, 0]), ("==", [0, 1, 0]),
                                          ("!=", [1, 0, 1]), (">=", [0, 1, 1]), (">", [0, 0, 1])])
def test_compare(op, expected):
    np.testing.assert_array_equal(_y(Compare("c", op=op, size=3), [1, 2, 3], [2, 2, 2]), expected)
    np.testing.assert_array_equal(_y(Compare("c", op=op, threshold=2, size=3), [1, 2, 3]), expected)


@pytest.mark.parametrize("op, expected", [("and", [0, 0, 0, 1]), ("or", [0, 1, 1, 1]), ("xor", [0, 1, 1, 0])])
def test_logic(op, expected):
    np.testing.assert_array_equal(_y(Logic("l", op=op, size=4), [0, 1, 0, 1], [0, 0, 1, 1]), expected)
    np.testing.assert_array_equal(_y(Logic("l", op="not", size=2), [0, 1]), [1, 0])


def test_typed_sources_check_their_values():
    assert Constant("c", value=[True, False], dtype="bool").outputs[0].dtype == "bool"
    with pytest.raises(ParameterError, match="a int signal holds whole numbers"):
        Constant("c", value=1.5, dtype="int")
    with pytest.raises(ParameterError, match="'final': a uint8 signal holds whole numbers in \\[0, 255\\]"):
        Step("s", final=256, dtype="uint8")
    with pytest.raises(ParameterError, match="needs at least 2 inputs"):
        Logic("l", op="and", n=1)
    for name in ("DataTypeConversion", "Compare", "Logic"):
        assert resolve(name).__name__ == name


def test_constant_and_step_take_a_dtype_and_keep_float64_by_default():
    assert Constant("c", value=True, dtype="bool").y.tolist() == [1.0]
    with pytest.raises(ParameterError, match="parameter 'value': must be a number"):
        Constant("c", value=True)
    step = Step("s", step_time=1.0, initial=False, final=True, dtype="bool")
    assert step.outputs[0].dtype == "bool" and step.p.tolist() == [1.0, 0.0, 1.0]
    assert Step("s", final=0.1, dtype="float32").p[-1] == float(np.float32(0.1))
    plain = Step("s", final=0.1)
    assert plain.outputs[0].dtype == "float64" and plain.kernel() is not None and plain.p[-1] == 0.1
    assert Constant("c", value=[1.5, 2.0]).outputs[0].dtype == "float64"


def test_a_float_wired_to_an_int_port_names_the_conversion_block():
    d = Diagram("typed")
    d.add(Sine("s"))
    d.add(Logic("l", op="not"))
    d.connect("s.y", "l.u1")
    with pytest.raises(DiagramError, match="is float64 but 'l.u1' is bool .*DataTypeConversion"):
        d.simulate(t_end=1.0)


def test_a_comparison_switches_exactly_where_its_inputs_cross():
    """sin(2 pi t) > 0.5 from t = 1/12 to 5/12: the Compare's zero crossing stops the solver
    there, and an int step at t = 0.5 goes through a conversion and a logic block."""
    d = Diagram("logic")
    d.add(Sine("s", amplitude=1.0, frequency=1.0))
    d.add(Compare("c", op=">", threshold=0.5))
    d.add(Step("k", step_time=0.5, initial=0, final=3, dtype="int"))
    d.add(DataTypeConversion("b", input_dtype="int", dtype="bool"))
    d.add(Logic("l", op="or"))
    d.connect("s.y", "c.u")
    d.connect("k.y", "b.u")
    d.connect("c.y", "l.u1")
    d.connect("b.y", "l.u2")
    r = d.simulate(t_end=1.0, max_step=0.05)
    for te in (1 / 12, 5 / 12):
        assert np.min(np.abs(r.time - te)) < 1e-9
    t, y = r.time, r["l.y"]
    inside = (t > 1 / 12 + 1e-9) & (t < 5 / 12 - 1e-9)
    assert np.all(y[inside] == 1) and np.all(y[t >= 0.5] == 1)
    assert np.all(y[(t < 1 / 12 - 1e-9) | ((t > 5 / 12 + 1e-9) & (t < 0.5))] == 0)
