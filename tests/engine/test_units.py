"""Unit strings: parsing, comparison, conversion (with hypothesis round trips)."""
import math

import pytest
from hypothesis import given, strategies as st

from cosim import expr, units
from cosim.errors import UnitError

SAME_DIMENSION = [["rad", "deg", "rev"], ["m", "mm", "cm"], ["s", "ms", "min"],
                  ["rad/s", "deg/s", "rpm"], ["N.m", "J", "kg.m2/s2"], ["kg", "g"]]


def test_parse_compound_units():
    assert units.parse("N.m")[1] == units.parse("kg.m2/s2")[1]
    assert units.parse("m/s2") == (1.0, (1, 0, -2, 0, 0, 0))
    assert units.parse("1") == (1.0, (0, 0, 0, 0, 0, 0))
    assert units.parse("N.m.s/rad")[1] == (2, 1, -1, 0, 0, -1)


def test_rad_per_s_is_not_rad():
    assert not units.same("rad/s", "rad")
    with pytest.raises(UnitError, match="dimensions differ"):
        units.conversion("rad/s", "rad")


def test_scale_differs_for_deg_and_rad():
    assert not units.same("deg", "rad")
    assert units.conversion("deg", "rad") == pytest.approx(math.pi / 180)
    assert units.conversion("rpm", "rad/s") == pytest.approx(2 * math.pi / 60)


@pytest.mark.parametrize("text", ["furlong", "m//s", "m/s/s", "", "N m"])
def test_bad_unit_strings(text):
    with pytest.raises(UnitError):
        units.parse(text)


@given(group=st.sampled_from(SAME_DIMENSION), data=st.data())
def test_conversion_round_trip(group, data):
    a = data.draw(st.sampled_from(group))
    b = data.draw(st.sampled_from(group))
    value = data.draw(st.floats(-1e6, 1e6, allow_nan=False))
    there = value * units.conversion(a, b)
    assert there * units.conversion(b, a) == pytest.approx(value, rel=1e-12, abs=1e-12)


@given(a=st.sampled_from([u for g in SAME_DIMENSION for u in g]),
       b=st.sampled_from([u for g in SAME_DIMENSION for u in g]),
       c=st.sampled_from([u for g in SAME_DIMENSION for u in g]))
def test_conversion_chains_multiply(a, b, c):
    try:
        direct = units.conversion(a, c)
    except UnitError:
        return
    if units.parse(a)[1] == units.parse(b)[1]:
        assert units.conversion(a, b) * units.conversion(b, c) == pytest.approx(direct, rel=1e-12)


@given(x=st.floats(-1e3, 1e3), y=st.floats(-1e3, 1e3), z=st.floats(0.5, 1e3))
def test_arithmetic_matches_python(x, y, z):
    assert expr.evaluate(f"{x!r} * {y!r} - {x!r} / {z!r} + ({y!r})**2") == \
        pytest.approx(x * y - x / z + y ** 2, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("text", ["x + 1", "open('f')", "[i for i in (1,)]", "1 if 1 else 2",
                                  "().__class__", "lambda: 1", "2 ** 'a'"])
def test_arithmetic_rejects_anything_else(text):
    with pytest.raises((ValueError, TypeError)):
        expr.evaluate(text)


@pytest.mark.parametrize("text, reason", [("1/0", "division by zero"), ("10**400", "too large"),
                                          ("9**9**9", "too large")])
def test_arithmetic_errors_are_value_errors_and_quick(text, reason):
    with pytest.raises(ValueError, match=reason):
        expr.evaluate(text)
