"""fmus/robot/robot_dynamics.c, compiled with gcc and loaded with ctypes, agrees with numba."""
import ctypes
import re
import shutil
import subprocess

import numpy as np
import pytest

from cosim_blocks.robot import codegen
from cosim_blocks.robot import dynamics as dy
from cosim_blocks.robot import dynamics_generated as gen
from cosim_blocks.robot.parameters import NP, PARAM_NAMES, default_vector

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
P = default_vector()
DOUBLE_P = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("robot_c") / "librobot.so"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC",
                    "-o", str(out), str(codegen.C_FILE), "-lm"], check=True)
    return ctypes.CDLL(str(out))


def _ptr(a):
    return a.ctypes.data_as(DOUBLE_P)


def test_header_names_and_size(lib):
    header = codegen.H_FILE.read_text()
    assert int(re.search(r"#define ROBOT_NP (\d+)", header).group(1)) == NP
    names = (ctypes.c_char_p * NP).in_dll(lib, "ROBOT_PARAM_NAMES")
    assert tuple(n.decode() for n in names) == PARAM_NAMES
    for signature in ("void robot_plant_derivatives(const double *x, const double *tau, const double *p,",
                      "void robot_equilibrium(const double *qa0, const double *p, double *x0);"):
        assert signature in header


def _states(rng, count=8):
    for _ in range(count):
        x = np.empty(12)
        dy.equilibrium(rng.uniform(-2, 2, 3), P, x)
        x[3:6] = rng.uniform(-3, 3, 3)
        x[6:9] += rng.uniform(-0.05, 0.05, 3)
        x[9:12] = rng.uniform(-3, 3, 3)
        yield x, rng.uniform(-5, 5, 3)


def test_generated_functions_agree(lib):
    rng = np.random.default_rng(11)
    for x, _ in _states(rng):
        qa, qad = x[0:3].copy(), x[3:6].copy()
        for name, sizes, with_speed in (("rigid_terms", (9, 3, 3), True),
                                        ("rigid_partials", (27, 9, 9, 9), True),
                                        ("coriolis_matrix", (9,), True),
                                        ("mass_matrix", (9,), False), ("gravity", (3,), False),
                                        ("potential_energy", (1,), False)):
            ours = [np.empty(n) for n in sizes]
            theirs = [np.empty(n) for n in sizes]
            args = (qa, qad, P) if with_speed else (qa, P)
            getattr(gen, name)(*args, *ours)
            getattr(lib, f"robot_{name}")(*map(_ptr, args), *map(_ptr, theirs))
            for a, b in zip(ours, theirs):
                np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("motor_form", [0, 1])
@pytest.mark.parametrize("friction", [0, 1, 2])
def test_plant_derivatives_agree(lib, motor_form, friction):
    rng = np.random.default_rng(5 + 3 * motor_form + friction)
    for stick in (np.zeros(3), np.array([1.0, 0.0, 1.0])):
        for k, (x, tau) in enumerate(_states(rng)):
            if k % 2:
                x[9:12] = 0.0   # motors at rest: the Karnopp branch of Coulomb friction
            ours, theirs = np.empty(12), np.empty(12)
            dy.plant_derivatives(x, tau, P, motor_form, friction, stick, ours)
            lib.robot_plant_derivatives(_ptr(x), _ptr(tau), _ptr(P), motor_form, friction,
                                        _ptr(stick), _ptr(theirs))
            np.testing.assert_allclose(theirs, ours, rtol=1e-10, atol=1e-9)
            held_ours, held_theirs = np.empty(3), np.empty(3)
            dy.stick_torque(x, tau, P, friction, held_ours)
            lib.robot_stick_torque(_ptr(x), _ptr(tau), _ptr(P), friction, _ptr(held_theirs))
            np.testing.assert_allclose(held_theirs, held_ours, rtol=1e-12, atol=1e-12)


def test_equilibrium_agrees(lib):
    qa0 = np.array([0.2, 0.9, -1.1])
    ours, theirs = np.empty(12), np.empty(12)
    dy.equilibrium(qa0, P, ours)
    lib.robot_equilibrium(_ptr(qa0), _ptr(P), _ptr(theirs))
    np.testing.assert_allclose(theirs, ours, rtol=1e-14, atol=0)
