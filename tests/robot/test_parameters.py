"""Appendix C's parameters: file, vector order, overrides and scales."""
import numpy as np
import pytest

from cosim.errors import ParameterError

from cosim_blocks.robot.parameters import (NP, PARAM_INDEX, PARAM_NAMES, RobotParameters,
                                     default_vector, load_parameters)


def test_file_holds_every_parameter_with_a_unit():
    params = load_parameters()
    assert set(params.values) == set(PARAM_NAMES)
    assert set(params.units) == set(PARAM_NAMES)
    assert params.units["m2"] == "kg" and params.units["Ixz2"] == "kg.m2"
    assert params.units["K1"] == "N.m/rad" and params.units["a1"] == "N.m"


def test_values_are_appendix_c_and_section_6_1():
    p = load_parameters()
    assert (p["m1"], p["m2"], p["m3"]) == (0.790, 1.06, 0.197)
    assert (p["n1"], p["n2"], p["n3"]) == (0.5, 0.5, 0.5)
    assert (p["Gx2"], p["Gy2"], p["Gz2"]) == (0.121, -0.0008, -0.0235)
    assert (p["Ixz1"], p["Ixy2"], p["Iyz3"]) == (-0.000399, -2.36e-5, -9.17e-8)
    assert (p["L1"], p["L2"], p["L3"]) == (0.17, 0.255, 0.15)
    assert p["Imzz2"] == 6.38e-5
    assert (p["K1"], p["K2"], p["K3"]) == (100.0, 1000.0, 1000.0)
    assert (p["D1"], p["D2"], p["D3"]) == (1.0, 0.1, 0.1)
    assert (p["Ffric1"], p["Ffric2"], p["Ffric3"]) == (0.08, 0.33, 0.05)
    assert (p["a1"], p["b2"], p["c3"]) == (0.29196, 0.19194, 0.053467)
    assert p["g"] == 9.81


def test_vector_follows_param_names():
    p = load_parameters()
    vector = p.vector
    assert vector.dtype == np.float64 and vector.shape == (NP,)
    for name in PARAM_NAMES:
        assert vector[PARAM_INDEX[name]] == p[name]
    # Appendix C's own order for its first 39 entries
    assert PARAM_NAMES[:6] == ("m1", "m2", "m3", "n1", "n2", "n3")
    assert PARAM_NAMES[33:39] == ("L1", "L2", "L3", "Imzz1", "Imzz2", "Imzz3")
    np.testing.assert_array_equal(default_vector(), vector)


def test_override_and_scale():
    base = load_parameters()
    changed = base.with_changes(overrides={"L2": 0.3}, scales={"m2": 1.25})
    assert changed["L2"] == 0.3
    assert changed["m2"] == pytest.approx(1.06 * 1.25)
    assert base["m2"] == 1.06  # frozen original unchanged
    loaded = load_parameters(scales={"m2": 1.25})
    assert loaded.vector[PARAM_INDEX["m2"]] == pytest.approx(1.325)


@pytest.mark.parametrize("kwargs", [{"overrides": {"mass2": 1.0}}, {"scales": {"m4": 2.0}}])
def test_unknown_name_is_an_error_naming_it(kwargs):
    name = next(iter(next(iter(kwargs.values()))))
    with pytest.raises(ParameterError, match=f"unknown parameter '{name}'"):
        load_parameters(**kwargs)


def test_non_number_is_an_error_naming_it():
    with pytest.raises(ParameterError, match="'m2' must be a number"):
        load_parameters(overrides={"m2": "heavy"})


def test_bad_file_entries(tmp_path):
    bad = tmp_path / "p.toml"
    bad.write_text('[mass]\nm1 = 0.79\n')
    with pytest.raises(ParameterError, match=r"\[mass\] m1 must be"):
        load_parameters(bad)
    bad.write_text('[mass]\nm1 = {value = 0.79, unit = "kg"}\n')
    with pytest.raises(ParameterError, match="missing m2"):
        load_parameters(bad)
    with pytest.raises(ParameterError, match="unknown parameter 'x'"):
        RobotParameters({**load_parameters().values, "x": 1.0})


def test_documented_indices():
    assert NP == 58
    expected = {"m1": 0, "n1": 3, "Gx1": 6, "Gz3": 14, "Ixx1": 15, "Izz1": 21, "Ixy1": 24, "Ixz1": 27,
                "Iyz3": 32, "L1": 33, "Imzz1": 36, "K1": 39, "D1": 42, "Ffric1": 45, "a1": 48,
                "b1": 51, "c1": 54, "g": 57}
    assert {name: PARAM_INDEX[name] for name in expected} == expected
