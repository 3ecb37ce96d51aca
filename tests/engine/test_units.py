"""Unit strings: parsing, comparison, conversion (with hypothesis round trips)."""
import math
import os
import subprocess
import sys

import pytest
from hypothesis import given, strategies as st

from cosim import expr, units
from cosim.errors import UnitError

SAME_DIMENSION = [["rad", "deg", "rev"], ["m", "mm", "cm"], ["s", "ms", "min"],
                  ["rad/s", "deg/s", "rpm"], ["N.m", "J", "kg.m2/s2"], ["kg", "g"]]


def test_parse_compound_units():
    assert units.parse("N.m")[1] == units.parse("kg.m2/s2")[1]
    assert units.parse("m/s2") == (1.0, (1, 0, -2, 0, 0, 0, 0, 0))
    assert units.parse("1") == (1.0, (0, 0, 0, 0, 0, 0, 0, 0))
    assert units.parse("N.m.s/rad")[1] == (2, 1, -1, 0, 0, -1, 0, 0)
    assert units.same("N.m/(rad.s)", "kg.m2/(s3.rad)")
    assert units.same("1/(s.K)", "s-1.K-1")


@pytest.mark.parametrize("unit, scale, same_as", [
    ("kN", 1e3, "N"), ("mA", 1e-3, "A"), ("mrad", 1e-3, "rad"), ("us", 1e-6, "s"),
    ("km", 1e3, "m"), ("H", 1.0, "Wb/A"), ("Pa", 1.0, "N/m2"), ("Wb", 1.0, "V.s"),
    ("kPa", 1e3, "N/m2"), ("Ohm", 1.0, "V/A"), ("kOhm", 1e3, "V/A"), ("MHz", 1e6, "1/s"),
    ("rpm", 2 * math.pi / 60, "rev/min"), ("h", 3600.0, "s"), ("l", 1e-3, "m3")])
def test_prefixes_and_derived_units(unit, scale, same_as):
    assert units.parse(unit)[0] == pytest.approx(scale, rel=1e-12)
    assert units.parse(unit)[1] == units.parse(same_as)[1]


def test_offset_units_convert_with_their_offset():
    assert units.convert(20.0, "degC", "K") == pytest.approx(293.15)
    assert units.convert(212.0, "degF", "degC") == pytest.approx(100.0)
    with pytest.raises(UnitError, match="needs an offset"):
        units.conversion("degC", "K")
    with pytest.raises(UnitError, match="cannot be combined"):
        units.parse("degC/s")


def test_rad_is_a_dimension_of_its_own():
    assert not units.same("rad/s", "1/s")
    assert not units.same("rad", "1")


def test_convertible_units_say_how():
    assert "Gain with k = 0.001" in units.how_to_convert("Pa", "kPa")
    assert "offset" in units.how_to_convert("degC", "K")
    assert units.how_to_convert("m", "s") is None


def test_rad_per_s_is_not_rad():
    assert not units.same("rad/s", "rad")
    with pytest.raises(UnitError, match="dimensions differ"):
        units.conversion("rad/s", "rad")


def test_scale_differs_for_deg_and_rad():
    assert not units.same("deg", "rad")
    assert units.conversion("deg", "rad") == pytest.approx(math.pi / 180)
    assert units.conversion("rpm", "rad/s") == pytest.approx(2 * math.pi / 60)


@pytest.mark.parametrize("text", ["furlong", "m//s", "m/s/s", "", "N m", "meters", "m/s.kg",
                                  "(m", "2", "m99", "Ym24", "x" * 300])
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


def test_a_resolved_unit_is_remembered_so_a_later_process_needs_no_pint(tmp_path):
    script = ("import sys, cosim.units as u; print(u.info('N.m/rad'), u.info('kPa'), "
              "'pint' in sys.modules)")
    env = dict(os.environ, COSIM_CACHE=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                           text=True, timeout=120, check=True).stdout.split(") ") for _ in range(2)]
    first, second = runs
    assert first[-1].strip() == "True" and second[-1].strip() == "False"
    assert first[:-1] == second[:-1]                      # the same scales and dimensions
    assert units.info("kPa") == (1000.0, (-1, 1, -2, 0, 0, 0, 0, 0), 0.0)
