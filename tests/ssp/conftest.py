"""Fixtures of the SSP tests: the robot plant and a joint PD (tests/ssp/models.py) as native
FMUs, built once per session with the project's exporter (gcc), and the closed loop of both
as a native diagram."""
import shutil
from concurrent.futures import ThreadPoolExecutor

import pytest

from cosim.diagram import Diagram

T_END = 0.3        # s: long enough for the PD to move every joint by about 0.1 rad
STEP = 1e-3        # s: the co-simulation step


def loop_diagram(t_end=T_END):
    """pd.tau -> robot.tau, robot.qm/qmd -> pd: the native closed loop."""
    from cosim_blocks.robot.plant import FlexibleRobot
    from tests.ssp.models import JointPD
    d = Diagram("pd_loop")
    d.add(JointPD("pd"))
    d.add(FlexibleRobot("robot"))
    d.connect("robot.qm", "pd.qm")
    d.connect("robot.qmd", "pd.qmd")
    d.connect("pd.tau", "robot.tau")
    d.settings.t_end = t_end
    return d


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """{"robot": path, "pd": path}: FMI 2.0 FMUs (Model Exchange and Co-Simulation)."""
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    from cosim.fmi.export import export_fmu
    out = tmp_path_factory.mktemp("ssp_fmus")
    blocks = loop_diagram().blocks
    with ThreadPoolExecutor(2) as pool:
        paths = pool.map(lambda name: str(export_fmu(blocks[name].c_model(), out / f"{name}.fmu", 2, "both")),
                         ("robot", "pd"))
        return dict(zip(("robot", "pd"), paths))


@pytest.fixture(scope="session")
def native():
    """The native closed loop on the 1 ms grid (scipy RK45, rtol 1e-6)."""
    return loop_diagram().simulate(rtol=1e-6, atol=1e-8, output_interval=STEP)
