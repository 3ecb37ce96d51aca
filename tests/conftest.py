"""Fixtures for every test."""
import os
import shutil

import pytest

import cosim  # noqa: F401  (first: it points numba's cache at the sources' folder, cosim._cache,
#                           before a test module imports numba itself)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def _fmi2_log_proxy_alive():
    """fmpy's FMI 2 log proxy at a logger that lives: tests instantiate fmpy's FMUs with its
    default callbacks after fmpy.simulate_fmu has pointed the proxy at a callback it freed
    (cosim.fmi.instance.point_fmi2_proxy); a message then crashed the test process."""
    from cosim.fmi.instance import point_fmi2_proxy
    point_fmi2_proxy()
    yield


@pytest.fixture(scope="session")
def joint_step_robot_fmu(tmp_path_factory):
    """diagrams/joint_step_ff.toml's robot exported as `cosim export-fmu` does (FMI 2.0, ME and
    CS), built once for the drawing and FMU-swap tests (they only read it)."""
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    import cosim
    from cosim.fmi.export import block_c_model, export_fmu
    diagram = cosim.load(os.path.join(ROOT, "diagrams", "joint_step_ff.toml"))
    model = block_c_model(diagram.blocks["robot"], "robot")
    return str(export_fmu(model, tmp_path_factory.mktemp("joint_step_robot") / "robot.fmu"))
